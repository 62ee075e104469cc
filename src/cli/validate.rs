//! `jamming validate`: the validation tier. Runs our engine and LAMMPS
//! (`lmp`, Debian's `lammps` package) from the same random starts at every
//! (φ, Δt, seed) of the spec, and writes `validation.{csv,md}`,
//! `validation_limits.{csv,md}` and `validation.svg` to `--out`. The full
//! spec is the default; `--reduced` is the configuration a shared 2-core
//! machine affords (the outputs name the one that produced them).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::Context;
use jamming::error::BadInput;
use jamming::store::{Store, atomic, read_text};
use jamming::validate::{self, Key, RunMeans, Spec, controls};
use rayon::prelude::*;

use super::Global;
use super::common::{classify, load};

#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// The reduced configuration (N = 256, strain 4, two seeds) instead of
    /// the full one (N = 1024, strain 10, four seeds).
    #[arg(long)]
    pub reduced: bool,
    /// Override N (the outputs then name the configuration "custom").
    #[arg(long)]
    pub n: Option<usize>,
    /// Override the strain per run.
    #[arg(long)]
    pub strain: Option<f64>,
    /// Override the seeds (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub seeds: Option<Vec<u64>>,
    /// Override the time steps (comma-separated, in τ_e): a fourth, smaller
    /// Δt lets a curvature term be fitted where a line in Δt is rejected.
    /// With `--rows`, the Δt of the rows to use.
    #[arg(long, value_delimiter = ',')]
    pub dts: Option<Vec<f64>>,
    /// Derive the limits, the reading and the figure again from the rows
    /// (`validation.csv`) of an earlier run instead of running either code;
    /// give the same spec flags as that run (they name the configuration).
    #[arg(long, value_name = "CSV")]
    pub rows: Option<PathBuf>,
    /// Our engine only (no LAMMPS): the Δt table of one code.
    #[arg(long)]
    pub no_lammps: bool,
    /// The LAMMPS executable.
    #[arg(long, default_value = "lmp")]
    pub lmp: PathBuf,
    /// The LAMMPS input (the model; see the file's header).
    #[arg(long, default_value = "tests/validation/in.shear")]
    pub input: PathBuf,
    /// Where the tables and the figure go (default `reports/validation`,
    /// with `--controls` `reports/validation/controls`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Physics controls instead of the LAMMPS comparison: read the runs of
    /// `--controls-config` from this store (filled by that folder's
    /// `run.sh STORE`) and write the Δt-bias, finite-size and
    /// scatter/blocking tables, the figure and the reading. Runs nothing.
    #[arg(long, value_name = "STORE")]
    pub controls: Option<PathBuf>,
    /// The controls campaign (every preset in it is read).
    #[arg(
        long,
        value_name = "FILE",
        default_value = "reports/validation/controls/controls.toml"
    )]
    pub controls_config: PathBuf,
    /// Scratch directory for LAMMPS' data and dump files (removed per run).
    #[arg(long, default_value = "/tmp/jamming-validate")]
    pub work: PathBuf,
}

fn bad(msg: String) -> anyhow::Error {
    #[derive(Debug, thiserror::Error)]
    #[error("{0}")]
    struct Msg(String);
    BadInput::wrap(Msg(msg)).into()
}

/// One LAMMPS run from `c`: writes the data file, runs `lmp`, parses the
/// dump, and removes both files.
fn run_lammps(
    args: &Args,
    spec: &Spec,
    c: &jamming::sim::Configuration,
    dt: f64,
    tag: &str,
) -> anyhow::Result<validate::Series2> {
    let data = args.work.join(format!("{tag}.data"));
    let dump = args.work.join(format!("{tag}.dump"));
    let log = args.work.join(format!("{tag}.log"));
    atomic::write_atomic(&data, validate::lammps_data(c).as_bytes())
        .with_context(|| format!("cannot write {}", data.display()))?;
    let mut cmd = Command::new(&args.lmp);
    cmd.env("OMP_NUM_THREADS", "1")
        .arg("-in")
        .arg(&args.input)
        .args(["-log", "none", "-nocite", "-screen"])
        .arg(&log);
    for (k, v) in validate::lammps_vars(spec, c, dt) {
        cmd.args(["-var", &k, &v]);
    }
    cmd.arg("-var").arg("DATA").arg(&data);
    cmd.arg("-var").arg("DUMP").arg(&dump);
    let status = cmd
        .status()
        .with_context(|| format!("cannot run {}", args.lmp.display()))?;
    if !status.success() {
        let tail = read_text(&log).unwrap_or_default();
        let tail: Vec<&str> = tail.lines().rev().take(5).collect();
        anyhow::bail!("{tag}: lmp failed ({status}): {}", tail.join(" | "));
    }
    let text = read_text(&dump)?;
    let frames = validate::parse_dump(&text).with_context(|| dump.display().to_string())?;
    for f in [&data, &dump, &log] {
        let _ = std::fs::remove_file(f);
    }
    Ok(validate::lammps_series(spec, &frames, &c.d))
}

pub fn run(_global: &Global, args: Args) -> anyhow::Result<()> {
    if let Some(store) = &args.controls {
        return run_controls(&args, store);
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("reports/validation"));
    let mut spec = if args.reduced {
        Spec::reduced()
    } else {
        Spec::full()
    };
    if args.n.is_some() || args.strain.is_some() || args.seeds.is_some() || args.dts.is_some() {
        spec.name = format!("custom (from {})", spec.name);
        spec.n = args.n.unwrap_or(spec.n);
        spec.strain = args.strain.unwrap_or(spec.strain);
        spec.seeds = args.seeds.clone().unwrap_or(spec.seeds);
        spec.dts = args.dts.clone().unwrap_or(spec.dts);
    }
    if spec.n < 2
        || spec.n % 2 != 0
        || !(spec.strain.is_finite() && spec.strain > 0.0)
        || spec.seeds.is_empty()
    {
        return Err(bad(format!(
            "--n {} must be even and >= 2, --strain {} > 0, --seeds non-empty",
            spec.n, spec.strain
        )));
    }
    let bound = validate::model(0.1).dt_bound();
    if spec.dts.is_empty() || spec.dts.iter().any(|&dt| !(dt > 0.0 && dt < bound)) {
        return Err(bad(format!(
            "--dts {:?}: each time step must lie in (0, {bound:.3}) τ_e (the integrator's stability bound)",
            spec.dts
        )));
    }
    let t0 = Instant::now();
    let (rows, provenance) = if let Some(csv) = &args.rows {
        let text = read_text(csv)?;
        let rows =
            validate::rows_from_csv(&text, &csv.display().to_string()).map_err(BadInput::wrap)?;
        // The run that made the rows is named by the README beside them,
        // when there is one: keep its line.
        let earlier = csv
            .parent()
            .and_then(|d| std::fs::read_to_string(d.join("README.md")).ok())
            .and_then(|t| {
                t.lines().find_map(|l| {
                    l.strip_prefix("Rows produced by ")
                        .or_else(|| l.strip_prefix("Produced by "))
                        .map(|rest| format!("produced by {rest}"))
                })
            })
            .unwrap_or_else(|| "from an earlier run, not named beside them".to_owned());
        let provenance = format!(
            "Rows {earlier}\n\nLimits, reading and figure derived from them by `{}`.",
            command_line()
        );
        (rows, provenance)
    } else {
        let (rows, n_jobs) = run_codes(&args, &spec)?;
        let provenance = format!(
            "Produced by `{}` in {:.0} s wall ({n_jobs} runs).",
            command_line(),
            t0.elapsed().as_secs_f64()
        );
        (rows, provenance)
    };
    let table = validate::rows_table(&spec, &rows)?;
    let limits = validate::limits_table(&spec, &rows)?;
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    Store::export_table(&out, &table)?;
    Store::export_table(&out, &limits)?;
    let fig = validate::figure(&spec, &rows);
    let svg = fig.to_svg().map_err(|e| anyhow::anyhow!("figure: {e}"))?;
    let path: &Path = &out.join("validation.svg");
    atomic::write_atomic(path, svg.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))?;
    let readme = out.join("README.md");
    let text = format!(
        "# Validation: jamming vs LAMMPS, Δt → 0\n\n{}\n\n{}\n\n\
         Rows: mean over seeds; `*_err` = max(seed scatter, blocking); `p_scatter_over_blocking` > 1 means\n\
         one run's blocking error understates the run-to-run scatter.\n\n{}\n\n\
         ## Δt → 0 limits (weighted straight line in Δt) and the Δt = 0.1 bias of each code\n\n{}\n\n\
         ## Reading\n\n{}\n![p vs Δt](validation.svg)\n",
        provenance,
        spec.describe(),
        table.to_markdown(),
        limits.to_markdown(),
        validate::reading(&spec, &rows)
    );
    atomic::write_atomic(&readme, text.as_bytes())
        .with_context(|| format!("cannot write {}", readme.display()))?;
    outln!(
        "validate: {} rows in {:.0} s; tables and figure in {}",
        rows.len(),
        t0.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}

/// The command line as typed, global options included (for provenance).
fn command_line() -> String {
    let cwd = std::env::current_dir().unwrap_or_default();
    std::iter::once("jamming".to_owned())
        .chain(std::env::args().skip(1).map(|a| portable_arg(&a, &cwd)))
        .collect::<Vec<_>>()
        .join(" ")
}

/// An argument as a committed README may show it: a path inside `cwd`
/// relative to it, any other absolute path as `SCRATCH/<its last part>`
/// (a machine's scratch folder means nothing to a reader elsewhere).
fn portable_arg(arg: &str, cwd: &std::path::Path) -> String {
    let p = std::path::Path::new(arg);
    if !p.is_absolute() {
        return arg.to_owned();
    }
    if let Ok(rel) = p.strip_prefix(cwd) {
        return rel.display().to_string();
    }
    p.file_name().map_or_else(
        || "SCRATCH".to_owned(),
        |n| format!("SCRATCH/{}", n.to_string_lossy()),
    )
}

/// Runs both codes (or ours alone) at every (φ, Δt, seed) of `spec`;
/// returns the rows over seeds and the number of runs.
fn run_codes(args: &Args, spec: &Spec) -> anyhow::Result<(BTreeMap<Key, validate::Row>, usize)> {
    if !args.no_lammps && !args.input.is_file() {
        return Err(bad(format!(
            "--input {}: no such file (the LAMMPS input; run from the repository root)",
            args.input.display()
        )));
    }
    std::fs::create_dir_all(&args.work)
        .with_context(|| format!("cannot create {}", args.work.display()))?;
    eprintln!("validate: {}", spec.describe());
    let codes: Vec<&str> = if args.no_lammps {
        vec![validate::CODES[0]]
    } else {
        validate::CODES.to_vec()
    };
    let mut jobs = Vec::new();
    for &phi in &spec.phis {
        for &dt in &spec.dts {
            for &seed in &spec.seeds {
                for &code in &codes {
                    jobs.push((code, phi, dt, seed));
                }
            }
        }
    }
    // Each job is one process or one engine run; the pool runs as many at
    // once as it has threads.
    let results: Vec<anyhow::Result<(Key, RunMeans)>> = jobs
        .par_iter()
        .map(|&(code, phi, dt, seed)| {
            let c = validate::start(spec, phi, seed)?;
            let tag = format!("{code}-phi{phi}-dt{dt}-seed{seed}");
            let t = Instant::now();
            let series = if code == "lammps" {
                run_lammps(args, spec, &c, dt, &tag)?
            } else {
                validate::run_ours(spec, &c, dt)?
            };
            let m = series.means();
            eprintln!(
                "  {tag}: p = {:.4e} ± {:.1e} ({} samples, {:.0} s)",
                m.p,
                m.p_blk,
                series.p.len(),
                t.elapsed().as_secs_f64()
            );
            Ok(((code.to_string(), phi.to_bits(), dt.to_bits()), m))
        })
        .collect();
    let mut by_key: BTreeMap<Key, Vec<RunMeans>> = BTreeMap::new();
    for r in results {
        let (k, m) = r?;
        by_key.entry(k).or_default().push(m);
    }
    let rows: BTreeMap<Key, validate::Row> = by_key
        .iter()
        .map(|(k, v)| (k.clone(), validate::combine(v)))
        .collect();
    Ok((rows, jobs.len()))
}

/// The line of an existing README below which its text is hand-written:
/// regenerating the tables keeps it.
const KEPT_BELOW: &str =
    "<!-- Written by hand below this line; `jamming validate --controls` keeps it. -->";

/// `jamming validate --controls STORE`: the physics-controls tables, figure
/// and reading from what `store` holds of the campaign `--controls-config`.
fn run_controls(args: &Args, store_dir: &Path) -> anyhow::Result<()> {
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("reports/validation/controls"));
    let path = &args.controls_config;
    let text = read_text(path).map_err(BadInput::wrap)?;
    let root: toml::Value = toml::from_str(&text)
        .map_err(|e| bad(format!("{}: {}", path.display(), e.to_string().trim_end())))?;
    let names = jamming::pipeline::config::presets(&root);
    if names.is_empty() {
        return Err(bad(format!(
            "{}: [preset.*]: no presets (the controls campaign has one per time step)",
            path.display()
        )));
    }
    let store = Store::open(store_dir);
    store
        .require_existing()
        .map_err(|e| bad(format!("--controls {}: {e}", store_dir.display())))?;
    let configs = names
        .iter()
        .map(|n| load(path, Some(n)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let got = controls::collect(&store, &configs).map_err(classify)?;
    let points = controls::points(&got.runs);
    let bias = controls::biases(&points);
    let size = controls::sizes(&points);
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    Store::export_table(&out, &controls::points_table(&points)?)?;
    Store::export_table(&out, &controls::bias_table(&bias)?)?;
    Store::export_table(&out, &controls::size_table(&size)?)?;
    let ratios = controls::ratio_summary(&points);
    Store::export_table(&out, &controls::ratio_table(&ratios)?)?;
    for fig in [controls::figure(&points), controls::size_figure(&size)] {
        let svg = fig.to_svg().map_err(|e| anyhow::anyhow!("figure: {e}"))?;
        let svg_path = out.join(format!("{}.svg", fig.name));
        atomic::write_atomic(&svg_path, svg.as_bytes())
            .with_context(|| format!("cannot write {}", svg_path.display()))?;
        let png = fig.to_png().map_err(|e| anyhow::anyhow!("figure: {e}"))?;
        let png_path = out.join(format!("{}.png", fig.name));
        atomic::write_atomic(&png_path, &png)
            .with_context(|| format!("cannot write {}", png_path.display()))?;
    }
    let readme = out.join("README.md");
    // The hand-written reading of an earlier README survives regeneration.
    let kept = read_text(&readme)
        .ok()
        .and_then(|t| t.split_once(KEPT_BELOW).map(|(_, rest)| rest.to_owned()))
        .unwrap_or_else(|| "\n".to_owned());
    let config_shown = path.display().to_string();
    let body = format!(
        "# Physics controls: Δt and N at the laptop campaign's state points\n\n\
         Runs: `reports/validation/controls/run.sh STORE` (the campaign `controls.toml`, chained steady \
         starts as the laptop preset: its strain rule, sampling and 20 % trim; one preset per Δt and ladder).\n\
         Tables, figure and the generated reading: `jamming validate --controls STORE --controls-config {config_shown}`.\n\n\
         Stored: {} runs, {:.3e} particle-steps; planned and not yet stored: {} runs, {:.3e} particle-steps.\n\n\
         Errors of seed means come from the scatter over seeds (independent chains, {} or more; `*_err`); \
         `*_blocking` is the seeds' blocking errors combined as if blocking were right, `*_ratio` the ratio of the two; \
         the fits use the larger of the two (`*_fit_err`: a few seeds can scatter less than they should by chance); \
         `*_one_run_rel` is the relative error of one run, the error a one-seed laptop point carries. \
         Δt → 0: weighted straight line in Δt, a curvature term where the line's χ² exceeds its 95 % quantile \
         and four Δt allow it; errors scaled by √(χ²/dof) where > 1.\n\n\
         ## Per state point and Δt\n\n{}\n\n## Δt = 0.1 bias\n\n{}\n\n## Finite size\n\n{}\n\n\
         ## Seed scatter / blocking error, pooled\n\n{}\n\n\
         ## Reading (generated)\n\n{}\n![p, σ and μ against Δt](controls.svg)\n\n\
         ![the finite-size effect of p, σ and μ against γ̇](controls_size.svg)\n\n{KEPT_BELOW}",
        got.runs.len(),
        got.particle_steps_done as f64,
        got.runs_missing,
        got.particle_steps_missing as f64,
        controls::MIN_SEEDS,
        controls::points_table(&points)?.to_markdown(),
        controls::bias_table(&bias)?.to_markdown(),
        controls::size_table(&size)?.to_markdown(),
        controls::ratio_table(&ratios)?.to_markdown(),
        controls::reading(&points, &bias, &size),
    );
    atomic::write_atomic(&readme, format!("{body}{kept}").as_bytes())
        .with_context(|| format!("cannot write {}", readme.display()))?;
    outln!(
        "validate --controls: {} stored runs ({:.3e} particle-steps), {} state points x dt, {} still to run; tables in {}",
        got.runs.len(),
        got.particle_steps_done as f64,
        points.len(),
        got.runs_missing,
        out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::portable_arg;
    use std::path::Path;

    #[test]
    fn machine_paths_do_not_reach_a_readme() {
        let cwd = Path::new("/home/u/jamming");
        assert_eq!(portable_arg("/tmp/val8/out", cwd), "SCRATCH/out");
        assert_eq!(
            portable_arg("/home/u/jamming/reports/validation", cwd),
            "reports/validation"
        );
        assert_eq!(portable_arg("--seeds", cwd), "--seeds");
        assert_eq!(portable_arg("reports/x", cwd), "reports/x");
        assert_ne!(portable_arg("/tmp/val8/out", cwd), "/tmp/val8/out");
    }
}
