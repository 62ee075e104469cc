//! `jamming closure`: synthetic campaigns with a known truth on a preset's
//! design, analysed by the pipeline's stages; bias and coverage of Table I
//! and of every fit window, written to `reports/closure/<preset>/`.

use std::path::PathBuf;
use std::time::Instant;

use jamming::closure::{self, Design, Noise, Settings, output};
use jamming::forecast::Calibration;

use super::Global;
use super::common::bad;

#[derive(Debug, clap::Args)]
#[command(mut_arg("preset", |a| a.help("The preset whose design is synthesised (`smoke`, `laptop`, `paper`); default `laptop`")))]
pub struct Args {
    #[command(flatten)]
    pub campaign: super::common::CampaignArgs,
    /// Synthetic campaigns M.
    #[arg(long, default_value_t = closure::DEFAULT_CAMPAIGNS)]
    pub campaigns: usize,
    /// Seed: campaign k's noise comes from (seed, k) alone.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Drawn noise over the blocking error: the between-seed scatter/blocking ratio measured in the campaign's conditions.
    #[arg(long, default_value_t = closure::DEFAULT_SCATTER_RATIO)]
    pub scatter_ratio: f64,
    /// Correlation of the p and σ noise; default: measured from --corr-from.
    #[arg(long, allow_negative_numbers = true)]
    pub p_sigma_corr: Option<f64>,
    /// Averages CSV whose μ errors (jackknife) give the p–σ correlation when
    /// --p-sigma-corr is not given (its main N, the design's fit φ range).
    #[arg(long, default_value = "reports/tables/averages.csv")]
    pub corr_from: PathBuf,
    /// Factor on the stated errors only (0.5: deliberately halved, a negative control).
    #[arg(long, default_value_t = 1.0)]
    pub stated_err_scale: f64,
    /// Noise calibration and truth amplitudes (TOML); default: the shipped one.
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Output directory (default: <reports>/closure/<preset>).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(global: &Global, args: Args) -> anyhow::Result<()> {
    let config = args.campaign.load()?;
    let cal = match &args.calibration {
        None => Calibration::shipped()?,
        Some(p) => {
            let text = jamming::store::read_text(p).map_err(bad)?;
            Calibration::parse(&text, &p.display().to_string()).map_err(bad)?
        }
    };
    let design = Design::new(&config, &cal).map_err(bad)?;
    let (rho, corr_source) = match args.p_sigma_corr {
        Some(r) => (r, "given".to_string()),
        None => {
            let rows = jamming::store::csv::read_averages(&args.corr_from).map_err(bad)?;
            let w = design.windows.first();
            let (lo, hi) = w.map_or((0.0, 1.0), |w| (w.phi_min, w.phi_max));
            // The file's own main N: the real campaign's fit size, which
            // need not be the design's (the paper design has none there).
            let n = jamming::analysis::average::main_n(&rows).unwrap_or(0);
            let (r, used) = closure::synth::measured_correlation(&rows, n, lo, hi)
                .ok_or_else(|| {
                    bad(closure::ClosureError::Setting {
                        field: args.corr_from.display().to_string(),
                        reason: format!(
                            "no row at N = {n} with φ in [{lo}, {hi}] and finite p, σ and μ errors: pass --p-sigma-corr"
                        ),
                    })
                })?;
            (
                r,
                format!(
                    "the median over the {used} state points at N = {n} with φ in [{lo}, {hi}] (the design's fit \
                     range) of {}, from their jackknife μ errors",
                    args.corr_from.display()
                ),
            )
        }
    };
    let settings = Settings {
        campaigns: args.campaigns,
        seed: args.seed,
        noise: Noise {
            scatter_ratio: args.scatter_ratio,
            p_sigma_corr: rho,
            stated_scale: args.stated_err_scale,
        },
    };
    settings.noise.check().map_err(|reason| {
        bad(closure::ClosureError::Setting {
            field: "noise".into(),
            reason,
        })
    })?;
    let mut command = format!(
        "jamming closure --preset {} --campaigns {} --seed {} --scatter-ratio {} --p-sigma-corr {:?}",
        config.preset, settings.campaigns, settings.seed, settings.noise.scatter_ratio, rho
    );
    if args.stated_err_scale.to_bits() != 1.0f64.to_bits() {
        command.push_str(&format!(" --stated-err-scale {}", args.stated_err_scale));
    }
    if args.campaign.config.as_path() != std::path::Path::new("pipeline.toml") {
        command.push_str(&format!(" --config {}", args.campaign.config.display()));
    }
    if let Some(c) = &args.calibration {
        command.push_str(&format!(" --calibration {}", c.display()));
    }
    outln!(
        "closure of `{}`: {} campaigns of {} state points ({} runs), fits at N = {}, {} windows; \
         scatter {} × blocking errors, p–σ correlation {:.3} ({corr_source})",
        design.preset,
        settings.campaigns,
        design.points.len(),
        design.runs,
        design.fit_n,
        design.windows.len(),
        settings.noise.scatter_ratio,
        rho
    );
    let t0 = Instant::now();
    let campaigns = closure::run(&config, &design, &settings)?;
    let wall = t0.elapsed().as_secs_f64();
    let rows = closure::summarise(&design, &campaigns);
    let dir = args.out.clone().unwrap_or_else(|| {
        super::common::reports_root(global)
            .join("closure")
            .join(&design.preset)
    });
    let ctx = output::Context {
        command,
        corr_source,
        design: &design,
        settings: &settings,
    };
    let written = output::write(&dir, &rows, &campaigns, &ctx)?;
    let counts = closure::status_counts(&campaigns);
    outln!(
        "{} campaigns analysed in {wall:.1} s wall ({:.2} s each on {} threads); Table I status: {}",
        campaigns.len(),
        wall / campaigns.len().max(1) as f64,
        rayon::current_num_threads(),
        counts
            .iter()
            .map(|(k, v)| format!("{v} {k}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    outln!(
        "{:<12} {:>10} {:>4} {:>15} {:>15} {:>15} {:>10} {:>10} {:>10}",
        "quantity",
        "truth",
        "n",
        "mean pull",
        "cover 1σ",
        "cover 2σ",
        "scatter",
        "error",
        "forecast"
    );
    for r in rows
        .iter()
        .filter(|r| r.scope.starts_with("table1") && r.stats.n > 0)
    {
        let s = &r.stats;
        outln!(
            "{:<12} {:>10.5} {:>4} {:>7.2} ± {:<5.2} {:>7.3} ± {:<5.3} {:>7.3} ± {:<5.3} {:>10.3e} {:>10.3e} {:>10.3e}",
            if r.scope == "table1" {
                r.param.name().to_string()
            } else {
                format!("{} tot", r.param.name())
            },
            r.truth,
            s.n,
            s.mean_pull,
            s.mean_pull_err,
            s.cover1,
            s.cover1_err,
            s.cover2,
            s.cover2_err,
            s.value_sd,
            s.median_err,
            r.forecast_err
        );
    }
    outln!("{} files written to {}", written.len(), dir.display());
    Ok(())
}
