//! `jamming sim`: one simulation outside the pipeline. Prints mean p, σ and
//! μ = σ/p (elastic parts) with block-averaging errors after discarding the
//! first 20 % of the run; optionally writes the time series (`--out`), the
//! end configuration (`--final`) and resumable checkpoints.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use jamming::analysis::stats;
use jamming::error::BadInput;
use jamming::sim::{Init, Length, Model, RunSpec, Simulation, StatePoint};
use jamming::store::{ProgramId, atomic, checkpoint, configuration, parquet, timeseries};

use super::Global;

#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Number of disks (even). Optional with --init (taken from the file).
    #[arg(long)]
    pub n: Option<usize>,
    /// Packing fraction. Optional with --init (taken from the file).
    #[arg(long)]
    pub phi: Option<f64>,
    /// Shear strain rate γ̇ (units 1/τ_e).
    #[arg(long)]
    pub gdot: f64,
    /// Strain to add in this run.
    #[arg(long, conflicts_with = "steps", required_unless_present = "steps")]
    pub strain: Option<f64>,
    /// Number of MD steps instead of a strain.
    #[arg(long)]
    pub steps: Option<u64>,
    /// Seed of the random initial configuration (ignored with --init).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Time step (units τ_e).
    #[arg(long, default_value_t = 0.1)]
    pub dt: f64,
    /// Elasticity parameter Q (k_d = 1/Q).
    #[arg(long, default_value_t = 1.0)]
    pub q: f64,
    /// Exponent α of the elastic potential.
    #[arg(long, default_value_t = 2.0)]
    pub alpha: f64,
    /// Strain between samples.
    #[arg(long, default_value_t = 1e-3)]
    pub sample_every: f64,
    /// Start from this configuration (CSV x,y,vx,vy,d after `# L=.. strain=..`).
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// Write the end configuration here (same format as --init).
    #[arg(long = "final")]
    pub final_config: Option<PathBuf>,
    /// Write the time series here (Parquet).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Checkpoint file: resumed from if it exists, removed when the run ends.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Seconds of wall clock between checkpoints (needs --checkpoint).
    #[arg(long, default_value_t = 300.0, requires = "checkpoint")]
    pub checkpoint_every: f64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

fn bad(msg: String) -> anyhow::Error {
    #[derive(Debug, thiserror::Error)]
    #[error("{0}")]
    struct Msg(String);
    BadInput::wrap(Msg(msg)).into()
}

/// The run's spec and a tag identifying it (what a checkpoint must match).
fn build_spec(args: &Args) -> anyhow::Result<(RunSpec, String)> {
    let model = Model {
        alpha: args.alpha,
        q: args.q,
        dt: args.dt,
        ..Model::default()
    };
    let length = match (args.strain, args.steps) {
        (Some(s), None) => Length::Strain(s),
        (None, Some(k)) => Length::Steps(k),
        _ => return Err(bad("give exactly one of --strain and --steps".into())),
    };
    let mut tag = format!(
        "sim v1 alpha={:x} q={:x} dt={:x} gdot={:x} length={length:?} sample_every={:x}",
        args.alpha.to_bits(),
        args.q.to_bits(),
        args.dt.to_bits(),
        args.gdot.to_bits(),
        args.sample_every.to_bits()
    );
    let (init, n, phi) = match &args.init {
        Some(path) => {
            let c = configuration::read(path).map_err(BadInput::wrap)?;
            let (n, phi) = (c.len(), c.phi());
            if let Some(want) = args.n
                && want != n
            {
                return Err(bad(format!(
                    "--n {want} but {} has {n} particles",
                    path.display()
                )));
            }
            if let Some(want) = args.phi
                && (want - phi).abs() > 1e-9 * want
            {
                return Err(bad(format!(
                    "--phi {want} but {} has phi = {phi}",
                    path.display()
                )));
            }
            tag.push_str(&format!(
                " init={}",
                blake3::hash(configuration::format(&c).as_bytes())
            ));
            (Init::From(c), n, phi)
        }
        None => {
            let n = args
                .n
                .ok_or_else(|| bad("--n is required without --init".into()))?;
            let phi = args
                .phi
                .ok_or_else(|| bad("--phi is required without --init".into()))?;
            tag.push_str(&format!(" seed={}", args.seed));
            (Init::Random { seed: args.seed }, n, phi)
        }
    };
    tag.push_str(&format!(" n={n} phi={:x}", phi.to_bits()));
    let spec = RunSpec {
        model,
        point: StatePoint {
            n,
            phi,
            gdot: args.gdot,
        },
        init,
        length,
        sample_every: args.sample_every,
    };
    Ok((spec, blake3::hash(tag.as_bytes()).to_hex().to_string()))
}

fn start(spec: RunSpec, tag: &str, ckpt: Option<&Path>) -> anyhow::Result<(Simulation, bool)> {
    if let Some(path) = ckpt
        && let Some((ck, run)) = checkpoint::read(path)?
    {
        if run != tag {
            return Err(bad(format!(
                "checkpoint {} belongs to another run (different arguments); remove it or change --checkpoint",
                path.display()
            )));
        }
        let sim = Simulation::resume(spec, ck).map_err(BadInput::wrap)?;
        return Ok((sim, true));
    }
    Ok((Simulation::new(spec).map_err(BadInput::wrap)?, false))
}

pub fn run(_global: &Global, args: Args) -> anyhow::Result<()> {
    if !(args.checkpoint_every.is_finite() && args.checkpoint_every > 0.0) {
        return Err(bad(format!(
            "--checkpoint-every {}: must be > 0 seconds",
            args.checkpoint_every
        )));
    }
    let (spec, tag) = build_spec(&args)?;
    let n = spec.point.n;
    let started = Instant::now();
    let (mut sim, resumed) = start(spec, &tag, args.checkpoint.as_deref())?;
    let p0 = sim.progress();
    if resumed {
        eprintln!("resumed at step {} of {}", p0.step, p0.total_steps);
    }
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(p0.total_steps)
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps  {msg}  ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(p0.step);
    // About a fifth of a second of work per call at ~20 M particle-steps/s.
    let chunk = (4_000_000 / n.max(1) as u64).max(1);
    let every = Duration::from_secs_f64(args.checkpoint_every);
    let mut last_ckpt = Instant::now();
    let (mut t_rate, mut s_rate) = (Instant::now(), p0.step);
    loop {
        let done = sim.advance(chunk);
        let p = sim.progress();
        bar.set_position(p.step);
        let dt = t_rate.elapsed().as_secs_f64();
        if dt > 1.0 || done {
            let sps = (p.step - s_rate) as f64 / dt.max(1e-9);
            bar.set_message(format!(
                "strain {:.4}  {:.0} steps/s  {:.2e} particle-steps/s",
                p.strain,
                sps,
                sps * n as f64
            ));
            (t_rate, s_rate) = (Instant::now(), p.step);
        }
        if done {
            break;
        }
        if let Some(path) = &args.checkpoint
            && last_ckpt.elapsed() >= every
        {
            checkpoint::write(path, &sim.checkpoint(), &tag)?;
            last_ckpt = Instant::now();
        }
    }
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    let ts = sim.samples();
    if let Some(path) = &args.out {
        let table =
            timeseries::to_table(ts, timeseries::TABLE_NAME).context("time series table")?;
        let program = ProgramId::current();
        let hash = table.content_hash();
        let prov = parquet::Provenance {
            stage: "sim".into(),
            // The standalone run's tag (blake3 hex of its spec) is its key.
            key: jamming::store::Key::parse(&tag, "the run's tag")?,
            stage_version: timeseries::TIMESERIES_VERSION.into(),
            params: serde_json::json!({
                "n": n, "phi": sim.phi(), "gdot": args.gdot, "dt": args.dt, "q": args.q,
                "alpha": args.alpha, "seed": args.seed, "strain": args.strain, "steps": args.steps,
                "sample_every": args.sample_every,
                "init": args.init.as_ref().map(|p| p.display().to_string()),
            }),
            inputs: Vec::new(),
            program_version: program.version,
            source_hash: program.source_hash,
            wall_s: wall,
            threads: rayon::current_num_threads(),
            created_at: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
            content_hash: hash.clone(),
            output_hash: hash,
        };
        let bytes = parquet::encode(&table, &prov)?;
        atomic::write_atomic(path, &bytes)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if let Some(path) = &args.final_config {
        configuration::write(path, &sim.configuration())?;
    }
    if let Some(path) = &args.checkpoint {
        match std::fs::remove_file(path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(e).with_context(|| format!("cannot remove {}", path.display())),
        }
    }
    print_summary(&sim, ts.len(), wall);
    Ok(())
}

fn print_summary(sim: &Simulation, samples: usize, wall: f64) {
    let ts = sim.samples();
    let p = sim.progress();
    outln!(
        "N = {}, L = {:.6}, strain {:.6}, {} steps, {} samples, {:.1} s",
        sim.n(),
        sim.box_side(),
        p.strain,
        p.step,
        samples,
        wall
    );
    let end = ts.strain.last().copied().unwrap_or(p.strain);
    let cut = stats::trim_start(&ts.strain, sim.start_strain(), end, 0.2);
    let pr: Vec<f64> = ts.pressure()[cut..].to_vec();
    let sg: Vec<f64> = ts.shear_stress()[cut..].to_vec();
    if pr.len() < 2 {
        outln!(
            "too few samples after discarding 20 % ({}) for averages",
            pr.len()
        );
        return;
    }
    let (bp, bs) = (stats::blocking(&pr), stats::blocking(&sg));
    let block = 1usize << bp.level.max(bs.level);
    let (mu, mu_err) = stats::jackknife(&sg, &pr, block, |s, p| s / p);
    let flag = |b: &stats::Blocking| {
        if b.plateau {
            ""
        } else {
            " (no plateau: lower bound)"
        }
    };
    outln!("averages over the last 80 % ({} samples):", pr.len());
    outln!("  p     = {:.6e} ± {:.2e}{}", bp.mean, bp.err, flag(&bp));
    outln!("  sigma = {:.6e} ± {:.2e}{}", bs.mean, bs.err, flag(&bs));
    outln!("  mu    = {:.6e} ± {:.2e}", mu, mu_err);
}
