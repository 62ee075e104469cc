//! `jamming forecast`: predicted point errors and Table I errors of a
//! campaign before it runs; `--calibrate … --write …` regenerates the noise
//! calibration from measured runs.

use std::path::{Path, PathBuf};

use jamming::analysis::forecast::{PAPER_TABLE_I, QUANTITIES};
use jamming::error::BadInput;
use jamming::forecast::{self as fc, Calibration, Forecast, Variant};
use jamming::pipeline::config::Config;
use jamming::pipeline::{Options, Runner, Silent};
use jamming::store::Store;

use super::Global;
use super::common::threads;
use super::plan::{pad_left, pad_right};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub campaign: super::common::CampaignArgs,
    /// Noise calibration (TOML); default: the one shipped, made from the
    /// committed laptop campaign.
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Calibrate from measured runs instead of forecasting: an averages CSV
    /// (`reports/tables/averages.csv`) or a store directory (every averages
    /// table in it). Needs --write.
    #[arg(long, requires = "write")]
    pub calibrate: Option<PathBuf>,
    /// Where --calibrate writes the calibration.
    #[arg(long, requires = "calibrate")]
    pub write: Option<PathBuf>,
    /// What-if: multiply every run's strain.
    #[arg(long, default_value_t = 1.0)]
    pub scale_strain: f64,
    /// What-if: drop the k lowest γ̇ of the ladder.
    #[arg(long, default_value_t = 0)]
    pub drop_lowest_gdot: usize,
    /// What-if: every chain at this N.
    #[arg(long)]
    pub n: Option<u64>,
    /// Synthetic draws refitted per window to check the Fisher errors (0: none).
    #[arg(long, default_value_t = fc::DEFAULT_DRAWS)]
    pub draws: usize,
    /// Reference parameters from a finished campaign's fits instead of
    /// Table I: a directory with fits_plain.csv and fits_corrected.csv
    /// (e.g. reports/tables).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Refit-check every window (default: the two ends of the grid).
    #[arg(long)]
    pub check_all: bool,
    /// Seed of the synthetic draws.
    #[arg(long, default_value_t = 17)]
    pub seed: u64,
    /// Also scan the standard variants (strain ×¼…×4, N ÷16…×4, lowest γ̇
    /// dropped): cost against the best β and ω/z errors.
    #[arg(long)]
    pub budget: bool,
    /// Directory for the tables (default: <reports>/forecast).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn bad(e: fc::ForecastFileError) -> anyhow::Error {
    anyhow::Error::new(BadInput::wrap(e))
}

/// The calibration: `--calibration FILE` or the shipped one, with where it
/// was read from (its `source` is where it was made from, which for the
/// shipped one is a table of the campaign it was made on, not a file read
/// now).
fn calibration(path: Option<&Path>) -> anyhow::Result<(Calibration, String)> {
    match path {
        None => Ok((
            fc::Calibration::shipped()?,
            "the calibration shipped with the program".to_string(),
        )),
        Some(p) => {
            let text =
                jamming::store::read_text(p).map_err(|e| anyhow::Error::new(BadInput::wrap(e)))?;
            let c = Calibration::parse(&text, &p.display().to_string()).map_err(bad)?;
            Ok((c, format!("the calibration in {}", p.display())))
        }
    }
}

fn run_calibrate(src: &Path, dest: &Path, trim: f64) -> anyhow::Result<()> {
    let runs = if src.is_dir() {
        fc::runs_from_store(&Store::open(src), trim).map_err(bad)?
    } else {
        fc::runs_from_csv(src, trim).map_err(bad)?
    };
    let cal = fc::calibrate(&runs, trim, &src.display().to_string()).map_err(bad)?;
    let text = cal.to_toml()?;
    jamming::store::atomic::write_atomic(dest, text.as_bytes())
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", dest.display()))?;
    print_calibration(&cal, "just computed");
    outln!("calibration written to {}", dest.display());
    Ok(())
}

fn print_calibration(c: &Calibration, origin: &str) {
    outln!(
        "noise calibration ({origin}): made from {} runs of {}, {} fitted (steady, with a blocking plateau); left out: {} unsteady (drift test failed: the error holds the drift), {} without a blocking plateau (the error is a lower bound), {} both; x with φ_J = {}, 1/zν = {}, degree {}",
        c.runs,
        c.source,
        c.reliable_runs,
        c.excluded.not_steady,
        c.excluded.no_plateau,
        c.excluded.both,
        c.exponents[0],
        c.exponents[2],
        c.degree
    );
    for (name, t) in [("p", &c.p), ("σ", &c.sigma)] {
        outln!(
            "  τ({name}): ln τ = {:.3} {:+.3}·ln γ̇ + poly(x), scatter of ln(err) {:.3} (factor {:.2}) at kept strain {:.2}, ∝ 1/√strain; x ∈ [{:.2}, {:.2}], γ̇ ∈ [{:.0e}, {:.0e}], N ∈ [{}, {}]",
            t.coeffs[0],
            t.coeffs[1],
            t.scatter / 2.0,
            (t.scatter / 2.0).exp(),
            t.strain_ref,
            t.x_range[0],
            t.x_range[1],
            t.gdot_range[0],
            t.gdot_range[1],
            t.n_range[0],
            t.n_range[1]
        );
    }
    let v = &c.validation;
    outln!(
        "  held-out validation (calibrate on alternate half of the fitted runs, predict the other): {}/{} = {:.0} % within ×{} (the model's own uncertainty expects {:.0} %); median |ln ratio| {:.2}; {} random halvings: mean {:.0} % (expected {:.0} %), min {:.0} %, 10th percentile {:.0} %, median {:.0} %, 90th {:.0} %, max {:.0} %; a perfect model limited by the scatter of a 16-block blocking error alone: {:.0} %; runs not fitted, predicted for the record: {:.0} % within",
        v.within,
        v.compared,
        100.0 * v.fraction,
        v.factor,
        100.0 * v.expected,
        v.median_abs_ln,
        v.random_splits,
        100.0 * v.random_mean,
        100.0 * v.random_expected,
        100.0 * v.random_min,
        100.0 * v.random_p10,
        100.0 * v.random_median,
        100.0 * v.random_p90,
        100.0 * v.random_max,
        100.0 * v.blocking_floor_fraction,
        100.0 * v.fraction_excluded_runs
    );
    for (name, s) in [("p", &c.shape_p), ("σ", &c.shape_sigma)] {
        outln!(
            "  reference shapes ({name}, exponents held at Table I, {} runs with |x| ≤ {}): χ²_dof plain {:.2}, corrected {:.2}",
            s.n_points,
            fc::REFERENCE_X_MAX,
            s.plain_chi2_dof,
            s.corrected_chi2_dof
        );
    }
    let st = &c.stated;
    outln!(
        "  stated/blocking error (median): single runs p {:.2}, σ {:.2}; points of ≥ {} seeds p {:.2}, σ {:.2} (forecast errors are the blocking prediction times these)",
        st.single_p,
        st.single_sigma,
        st.pooled_min_seeds,
        st.pooled_p,
        st.pooled_sigma
    );
}

fn e(v: Option<f64>) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{v:.2e}"),
        _ => "—".into(),
    }
}

/// Prints a forecast: points, Table I per window, refit check, drift.
pub fn print_forecast(f: &Forecast, config: &Config) {
    let campaign = if config.preset.is_empty() {
        format!("{}", config.path.display())
    } else {
        format!("preset `{}`", config.preset)
    };
    let variant = f.variant.label();
    let variant = if variant == "preset" {
        String::new()
    } else {
        format!(" ({variant})")
    };
    outln!(
        "forecast: {campaign}{variant} — {} state points, {} core-hours",
        f.points.len(),
        super::plan::core_hours(f.core_hours)
    );
    outln!(
        "{:>8} {:>9} {:>7} {:>8} {:>7} {:>10} {:>8} {:>10} {:>8}  note",
        "phi",
        "gdot",
        "N",
        "strain",
        "x",
        "p_err",
        "p_rel",
        "sigma_err",
        "s_rel"
    );
    let absolute = |v: Option<f64>| v.map_or_else(|| "—".to_string(), |v| format!("{v:.3e}"));
    for p in &f.points {
        let mut note = Vec::new();
        if p.extrapolated {
            note.push("extrapolated".to_string());
        }
        if p.no_reference {
            note.push(format!("no reference (|x| > {})", fc::REFERENCE_X_MAX));
        }
        outln!(
            "{:>8.5} {:>9.2e} {:>7} {:>8.3} {:>7.3} {:>10} {:>8.4} {:>10} {:>8.4}  {}",
            p.planned.phi,
            p.planned.gdot,
            p.planned.n,
            p.planned.strain_kept,
            p.x,
            absolute(p.p.map(|v| v * p.p_rel)),
            p.p_rel,
            absolute(p.sigma.map(|v| v * p.sigma_rel)),
            p.sigma_rel,
            note.join(", ")
        );
    }
    let unref = f.points.iter().filter(|p| p.no_reference).count();
    if unref > 0 {
        outln!(
            "  {unref} of {} points have |x| > {}, beyond the reference shapes' fitted range: their relative errors stand, their absolute ones are not given",
            f.points.len(),
            fc::REFERENCE_X_MAX
        );
    }
    let extr = f.points.iter().filter(|p| p.extrapolated).count();
    if extr > 0 {
        outln!(
            "  {extr} of {} points lie outside the calibrated (x, γ̇, N) range: τ frozen at the x edge, power law in γ̇; their errors are extrapolations",
            f.points.len()
        );
    }
    outln!();
    outln!(
        "predicted Table I errors (Fisher at the reference), per window; n: planned points at the fits' N, ~fit: of those expected to pass the steady-state check (as many of the calibration's runs did; the errors are for all n, ×√(n/~fit) for the fitted ones):"
    );
    let head: Vec<String> = QUANTITIES.iter().map(|q| format!("{q:>9}")).collect();
    outln!(
        "{:<10} {:<5} {:>8} {:>5} {:>4} {:>5} {}  refit/Fisher",
        "model",
        "obs",
        "gdot_max",
        "x_max",
        "n",
        "~fit",
        head.join(" ")
    );
    for w in &f.windows {
        let errs: Vec<String> = w.errors.iter().map(|v| format!("{:>9}", e(*v))).collect();
        let chk = match (&w.check, &w.failure) {
            (_, Some(why)) => format!("no forecast: {why}"),
            (Some(c), None) => {
                let ratios: Vec<String> = c
                    .fisher
                    .iter()
                    .zip(&c.scatter)
                    .filter_map(|(f, s)| match (f, s) {
                        (Some(f), Some(s)) if *f > 0.0 => Some(format!("{:.2}", s / f)),
                        _ => None,
                    })
                    .collect();
                format!(
                    "{} ({} of {} refits; nonlinearity {:.2})",
                    ratios.join(" "),
                    c.converged,
                    c.draws,
                    w.nonlinearity
                )
            }
            (None, None) => String::new(),
        };
        outln!(
            "{:<10} {:<5} {:>8.1e} {:>5} {:>4} {:>5.0} {}  {}",
            w.model,
            w.observable.name(),
            w.window.gdot_max,
            w.window.x_max,
            w.n_points,
            w.expected_fit_points,
            errs.join(" "),
            chk
        );
    }
    let paper: Vec<String> = PAPER_TABLE_I
        .iter()
        .map(|v| format!("{:>9}", e(Some(v.err))))
        .collect();
    outln!(
        "{:<10} {:<5} {:>8} {:>5} {:>4} {:>5} {}",
        "paper",
        "",
        "",
        "",
        "",
        "",
        paper.join(" ")
    );
    // Split at the nonlinearity up to which tests/forecast.rs asserts the
    // check (0.5, with ≥ 3 points per parameter).
    let (mut lin, mut nonlin) = ((0, 0), (0, 0));
    for w in &f.windows {
        let Some(c) = w.check.as_ref() else { continue };
        let linear = w.nonlinearity <= 0.5;
        for (fe, s) in c.fisher.iter().zip(&c.scatter) {
            if let (Some(fe), Some(s)) = (fe, s)
                && *s > 0.0
            {
                let t = if linear { &mut lin } else { &mut nonlin };
                t.0 += 1;
                t.1 += usize::from((fe / s - 1.0).abs() <= 0.3);
            }
        }
    }
    if lin.0 + nonlin.0 > 0 {
        outln!(
            "refit check ({} windows, --check-all for every one): Fisher within 30 % of the refit scatter for {} of {} (window, quantity) pairs where the window's nonlinearity is ≤ 0.5, {} of {} where it is larger; there the fit is nonlinear over its errors (refits with tails, secondary minima of ω/z) and the scatter, not Fisher, is the error to expect (with {} draws the scatter itself is uncertain by ~1/√(2·draws))",
            f.windows.iter().filter(|w| w.check.is_some()).count(),
            lin.1,
            lin.0,
            nonlin.1,
            nonlin.0,
            f.windows
                .iter()
                .find_map(|w| w.check.as_ref().map(|c| c.draws))
                .unwrap_or(0)
        );
    }
    outln!();
    outln!(
        "expected drift of the plain fits with γ̇_max when the truth is the corrected reference (the paper's central finding):"
    );
    for d in fc::drift_summary(f) {
        if !matches!(d.quantity, "phiJ" | "q" | "inv_znu" | "beta") {
            continue;
        }
        let r = d.ratio();
        outln!(
            "  {:<5} x_max {:<4} {:<8} γ̇_max {:.0e} → {:.0e}: drift {:+.3e}, error {:.2e}: {:.1}× — {}",
            d.observable.name(),
            d.x_max,
            d.quantity,
            d.gdot_hi,
            d.gdot_lo,
            d.drift,
            d.err,
            r,
            if r > 2.0 {
                "exceeds its errors"
            } else if r > 1.0 {
                "marginally exceeds its errors"
            } else {
                "within its errors"
            }
        );
    }
}

/// Prints a budget scan.
fn print_budget(t: &jamming::store::Table) -> anyhow::Result<()> {
    let s = |c: &str| t.str(c).map(<[String]>::to_vec);
    let f = |c: &str| t.f64(c).map(<[f64]>::to_vec);
    let (fam, var, ch) = (s("family")?, s("variant")?, f("core_hours")?);
    let (bp, bs, bpl, wp, ws) = (
        f("beta_err_corrected_p")?,
        f("beta_err_corrected_sigma")?,
        f("beta_err_plain_p")?,
        f("omega_z_err_corrected_p")?,
        f("omega_z_err_corrected_sigma")?,
    );
    outln!();
    outln!("budget (best window of the grid, Fisher):");
    // Padded by terminal columns: the dot of γ̇ is a second character.
    let row = |cells: [&str; 8]| {
        let mut line = format!("{} {}", pad_right(cells[0], 14), pad_right(cells[1], 26));
        for c in &cells[2..] {
            line.push(' ');
            line.push_str(&pad_left(c, 11));
        }
        line
    };
    outln!(
        "{}",
        row([
            "family",
            "variant",
            "core-hours",
            "β corr p",
            "β corr σ",
            "β plain p",
            "ω/z corr p",
            "ω/z corr σ"
        ])
    );
    for i in 0..fam.len() {
        outln!(
            "{}",
            row([
                &fam[i],
                &var[i],
                &super::plan::core_hours(ch[i]),
                &e(Some(bp[i])),
                &e(Some(bs[i])),
                &e(Some(bpl[i])),
                &e(Some(wp[i])),
                &e(Some(ws[i]))
            ])
        );
    }
    Ok(())
}

/// The forecast of a loaded campaign (shared with `run --dry-run --forecast`).
pub fn forecast_config(
    config: &Config,
    cal: &Calibration,
    variant: &Variant,
    draws: usize,
    check_all: bool,
    seed: u64,
    throughput: f64,
) -> anyhow::Result<Forecast> {
    variant.check().map_err(bad)?;
    if config.chains.is_empty() {
        return Err(bad(fc::ForecastFileError::Setting {
            field: "[campaign]".into(),
            reason: format!(
                "{} plans no simulations (an imported campaign has nothing to forecast)",
                config.path.display()
            ),
        }));
    }
    let windows = fc::windows(config).map_err(bad)?;
    let planned = fc::planned(config, variant);
    let opts = fc::Options {
        draws,
        seed,
        throughput,
        check_all,
        fit_n: fc::fit_n(config, &planned),
    };
    Ok(fc::forecast(cal, variant, &planned, &windows, &opts))
}

/// Writes the forecast's tables under `dir`.
fn write_tables(f: &Forecast, dir: &Path) -> anyhow::Result<()> {
    for t in [
        fc::points_table(f)?,
        fc::windows_table(f)?,
        fc::drift_table(f)?,
    ] {
        Store::export_table(dir, &t)?;
    }
    Ok(())
}

/// `run --dry-run --forecast`: the default forecast of the planned campaign.
pub fn dry_run(global: &Global, config: &Config, throughput: f64) -> anyhow::Result<()> {
    let cal = fc::Calibration::shipped()?;
    let f = forecast_config(
        config,
        &cal,
        &Variant::default(),
        fc::DEFAULT_DRAWS,
        false,
        17,
        throughput,
    )?;
    outln!();
    print_forecast(&f, config);
    outln!(
        "dry run: no tables written (`jamming forecast{}` writes them to {})",
        if config.preset.is_empty() {
            String::new()
        } else {
            format!(" --preset {}", config.preset)
        },
        super::common::reports_dir(global, config)
            .join("forecast")
            .display()
    );
    Ok(())
}

pub fn run(global: &Global, args: Args) -> anyhow::Result<()> {
    let config = args.campaign.load()?;
    if let (Some(src), Some(dest)) = (&args.calibrate, &args.write) {
        return run_calibrate(src, dest, config.trim.fraction);
    }
    let (mut cal, origin) = calibration(args.calibration.as_deref())?;
    print_calibration(&cal, &origin);
    if let Some(dir) = &args.reference {
        let (c, choices) = fc::reference_from_fits(&cal, dir).map_err(bad)?;
        cal = c;
        for ch in choices {
            match ch.window {
                Some((g, x)) => outln!(
                    "  reference {} {}: fitted θ of window (γ̇_max {g:e}, x_max {x}) from {}",
                    ch.model,
                    ch.observable.name(),
                    dir.display()
                ),
                None => outln!(
                    "  reference {} {}: no converged (resolved) fit in {}; Table I shape kept",
                    ch.model,
                    ch.observable.name(),
                    dir.display()
                ),
            }
        }
    }
    outln!();
    let store = Store::open(&global.store);
    let opts = Options {
        threads: threads(global),
        reports: super::common::reports_dir(global, &config),
    };
    let (throughput, basis) = Runner::new(&store, &config, opts, &Silent).throughput_basis();
    outln!("throughput: {throughput:.2e} particle-steps/core-s ({basis})");
    let variant = Variant {
        strain_scale: args.scale_strain,
        drop_lowest: args.drop_lowest_gdot,
        n: args.n,
    };
    let f = forecast_config(
        &config,
        &cal,
        &variant,
        args.draws,
        args.check_all,
        args.seed,
        throughput,
    )?;
    print_forecast(&f, &config);
    let dir = args
        .out
        .unwrap_or_else(|| super::common::reports_dir(global, &config).join("forecast"));
    write_tables(&f, &dir)?;
    if args.budget {
        let t = fc::budget_table(&cal, &config, throughput).map_err(bad)?;
        print_budget(&t)?;
        Store::export_table(&dir, &t)?;
    }
    outln!("forecast tables in {}", dir.display());
    Ok(())
}
