//! The validation tier (`jamming validate`): our engine side by side with
//! stock LAMMPS on the same model, at several Δt, to keep two facts shown:
//! the Δt → 0 limits of the two codes agree within combined statistical
//! errors, and each code's Δt = 0.1 bias. Errors come from the scatter over
//! seeds (each seed an independent random start), with the mean blocking
//! error of one run beside it, so a row where the seeds scatter more than
//! blocking admits is visible.
//!
//! This module is pure: it prepares LAMMPS' input text, parses its dump,
//! computes the elastic stress of a dumped frame, and builds the tables and
//! the figure. Running LAMMPS and writing files is the CLI's job.

pub mod controls;

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::analysis::fit::small::weighted_line;
use crate::analysis::stats;
use crate::report::plot::{Axis, Figure, LegendAt, Line, Panel, Pt, Series};
use crate::report::style;
use crate::sim::{Configuration, Init, Length, Model, RunSpec, SimError, Simulation, StatePoint};
use crate::store::{Table, TableError};

/// What to run. [`Spec::full`] is the specification; [`Spec::reduced`]
/// fits a shared 2-core machine.
#[derive(Debug, Clone, PartialEq)]
pub struct Spec {
    /// Name written into every output ("full" or "reduced").
    pub name: String,
    pub n: usize,
    pub gdot: f64,
    /// Strain of each run (from a random start).
    pub strain: f64,
    pub phis: Vec<f64>,
    pub dts: Vec<f64>,
    pub seeds: Vec<u64>,
    /// Strain between samples (both codes).
    pub sample_every: f64,
    /// Fraction of each run's strain dropped as transient.
    pub trim: f64,
}

impl Spec {
    /// N = 1024, γ̇ = 10⁻⁴, strain 10, φ = 0.80, 0.83, 0.8434, 0.86,
    /// Δt = 0.1, 0.05, 0.025, four seeds.
    #[must_use]
    pub fn full() -> Self {
        Spec {
            name: "full".into(),
            n: 1024,
            gdot: 1e-4,
            strain: 10.0,
            phis: vec![0.80, 0.83, 0.8434, 0.86],
            dts: vec![0.1, 0.05, 0.025],
            seeds: vec![1, 2, 3, 4],
            sample_every: 1e-2,
            trim: 0.2,
        }
    }

    /// The same state points and Δt at N = 256, strain 4, two seeds: about
    /// 1/20 of the full cost (≈ 15 CPU-minutes, mostly LAMMPS).
    #[must_use]
    pub fn reduced() -> Self {
        Spec {
            name: "reduced".into(),
            n: 256,
            strain: 4.0,
            seeds: vec![1, 2],
            ..Spec::full()
        }
    }

    /// One line naming every parameter (written with the tables).
    #[must_use]
    pub fn describe(&self) -> String {
        format!(
            "{} configuration: N = {}, γ̇ = {:e}, strain {} per run from a random start (first {} % dropped), φ = {:?}, Δt = {:?}, seeds {:?}, samples every strain {}",
            self.name,
            self.n,
            self.gdot,
            self.strain,
            self.trim * 100.0,
            self.phis,
            self.dts,
            self.seeds,
            self.sample_every
        )
    }

    /// Steps of one run at `dt`.
    #[must_use]
    pub fn steps(&self, dt: f64) -> u64 {
        (self.strain / (self.gdot * dt)).round() as u64
    }

    /// Steps between samples at `dt`.
    #[must_use]
    pub fn sample_steps(&self, dt: f64) -> u64 {
        ((self.sample_every / (self.gdot * dt)).round() as u64).max(1)
    }
}

/// The kept (trimmed) series of p and σ of one run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series2 {
    pub p: Vec<f64>,
    pub sigma: Vec<f64>,
}

/// Mean and blocking error of p, σ, μ = σ/p (jackknife) of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunMeans {
    pub p: f64,
    pub p_blk: f64,
    pub sigma: f64,
    pub sigma_blk: f64,
    pub mu: f64,
    pub mu_blk: f64,
}

impl Series2 {
    /// Means with blocking errors.
    #[must_use]
    pub fn means(&self) -> RunMeans {
        let bp = stats::blocking(&self.p);
        let bs = stats::blocking(&self.sigma);
        let block = 1usize << bp.level.max(bs.level);
        let (mu, mu_blk) = stats::jackknife(&self.sigma, &self.p, block, |a, b| a / b);
        RunMeans {
            p: bp.mean,
            p_blk: bp.err,
            sigma: bs.mean,
            sigma_blk: bs.err,
            mu,
            mu_blk,
        }
    }
}

/// The model at time step `dt` (the paper's otherwise).
#[must_use]
pub fn model(dt: f64) -> Model {
    Model {
        dt,
        ..Model::default()
    }
}

/// The shared random start of seed `seed` (positions, affine velocities):
/// both codes begin from exactly this configuration.
pub fn start(spec: &Spec, phi: f64, seed: u64) -> Result<Configuration, SimError> {
    let s = RunSpec::new(
        model(0.1),
        StatePoint {
            n: spec.n,
            phi,
            gdot: spec.gdot,
        },
        Init::Random { seed },
        Length::Steps(0),
    );
    Ok(Simulation::new(s)?.configuration())
}

/// Our engine's run from `c` at `dt`: the kept series.
pub fn run_ours(spec: &Spec, c: &Configuration, dt: f64) -> Result<Series2, SimError> {
    let mut s = RunSpec::new(
        model(dt),
        StatePoint {
            n: c.len(),
            phi: c.phi(),
            gdot: spec.gdot,
        },
        Init::From(c.clone()),
        Length::Steps(spec.steps(dt)),
    );
    s.sample_every = spec.sample_every;
    let mut sim = Simulation::new(s)?;
    while !sim.advance(1_000_000) {}
    let ts = sim.samples();
    let i0 = stats::trim_start(
        &ts.strain,
        c.strain,
        ts.strain.last().copied().unwrap_or(c.strain),
        spec.trim,
    );
    Ok(Series2 {
        p: ts.pressure()[i0..].to_vec(),
        sigma: ts.shear_stress()[i0..].to_vec(),
    })
}

/// LAMMPS `read_data` text for configuration `c` (atom_style sphere; type 1
/// the small, type 2 the big disks; lab velocities as they are).
#[must_use]
pub fn lammps_data(c: &Configuration) -> String {
    let d_small = c.d.iter().copied().fold(f64::INFINITY, f64::min);
    let mut s = String::new();
    let _ = writeln!(s, "jamming validate start configuration\n");
    let _ = writeln!(s, "{} atoms\n2 atom types\n", c.len());
    let _ = writeln!(s, "0 {:?} xlo xhi", c.l);
    let _ = writeln!(s, "0 {:?} ylo yhi", c.l);
    let _ = writeln!(s, "-0.5 0.5 zlo zhi");
    let _ = writeln!(s, "0 0 0 xy xz yz\n");
    let _ = writeln!(s, "Atoms # sphere\n");
    for i in 0..c.len() {
        let t = if c.d[i] > d_small { 2 } else { 1 };
        // Density is irrelevant: in.shear sets the masses per type.
        let _ = writeln!(
            s,
            "{} {t} {:?} 1 {:?} {:?} 0",
            i + 1,
            c.d[i],
            c.x[i],
            c.y[i]
        );
    }
    let _ = writeln!(s, "\nVelocities\n");
    for i in 0..c.len() {
        let _ = writeln!(s, "{} {:?} {:?} 0 0 0 0", i + 1, c.vx[i], c.vy[i]);
    }
    s
}

/// The `-var` arguments of `in.shear` for one run (the caller adds DATA
/// and DUMP, the file names).
#[must_use]
pub fn lammps_vars(spec: &Spec, c: &Configuration, dt: f64) -> Vec<(String, String)> {
    let m = model(dt);
    let d_small = c.d.iter().copied().fold(f64::INFINITY, f64::min);
    let d_big = d_small * m.size_ratio;
    let kn = |a: f64, b: f64| {
        let dij = 0.5 * (a + b);
        1.0 / (dij * dij)
    };
    let steps = spec.steps(dt);
    [
        ("GDOT", format!("{:?}", spec.gdot)),
        ("NSTEPS", steps.to_string()),
        ("DT", format!("{dt:?}")),
        ("KN11", format!("{:?}", kn(d_small, d_small))),
        ("KN12", format!("{:?}", kn(d_small, d_big))),
        ("KN22", format!("{:?}", kn(d_big, d_big))),
        ("KD", format!("{:?}", 1.0 / m.q)),
        ("SKIN", "0.3".to_string()),
        ("DUMPEVERY", spec.sample_steps(dt).to_string()),
        ("THERMO", steps.max(1).to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

/// One frame of an `id x y` custom dump of a triclinic box.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub step: u64,
    /// Box side (x and y).
    pub l: f64,
    /// Tilt xy: the image above is displaced by it along x.
    pub xy: f64,
    /// Positions by atom id − 1.
    pub x: Vec<f64>,
    pub y: Vec<f64>,
}

/// Why a dump could not be read.
#[derive(Debug, thiserror::Error)]
#[error("LAMMPS dump, line {line}: {reason}")]
pub struct DumpError {
    pub line: usize,
    pub reason: String,
}

/// Parses a LAMMPS custom dump (`id x y`, triclinic box).
pub fn parse_dump(text: &str) -> Result<Vec<Frame>, DumpError> {
    let lines: Vec<&str> = text.lines().collect();
    let err = |line: usize, reason: &str| DumpError {
        line: line + 1,
        reason: reason.to_string(),
    };
    let num = |i: usize, s: &str| -> Result<f64, DumpError> {
        s.parse::<f64>().map_err(|e| err(i, &format!("`{s}`: {e}")))
    };
    let mut frames = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        if lines[i].trim().is_empty() {
            i += 1;
            continue;
        }
        if lines[i].trim() != "ITEM: TIMESTEP" || i + 9 > lines.len() {
            return Err(err(i, "expected `ITEM: TIMESTEP` and a full header"));
        }
        let step: u64 = lines[i + 1]
            .trim()
            .parse()
            .map_err(|_| err(i + 1, "bad timestep"))?;
        let n: usize = lines[i + 3]
            .trim()
            .parse()
            .map_err(|_| err(i + 3, "bad number of atoms"))?;
        if !lines[i + 4].starts_with("ITEM: BOX BOUNDS xy") {
            return Err(err(
                i + 4,
                "expected a triclinic box (`BOX BOUNDS xy xz yz`)",
            ));
        }
        let bx: Vec<&str> = lines[i + 5].split_whitespace().collect();
        let by: Vec<&str> = lines[i + 6].split_whitespace().collect();
        if bx.len() < 3 || by.len() < 2 {
            return Err(err(i + 5, "box bounds need `lo hi tilt`"));
        }
        let xy = num(i + 5, bx[2])?;
        // Bounding box of a tilted cell: xlo_bound = xlo + min(0, xy).
        let (xlob, xhib) = (num(i + 5, bx[0])?, num(i + 5, bx[1])?);
        let (xlo, xhi) = (xlob - xy.min(0.0), xhib - xy.max(0.0));
        let (ylo, yhi) = (num(i + 6, by[0])?, num(i + 6, by[1])?);
        let l = xhi - xlo;
        if ((yhi - ylo) - l).abs() > 1e-9 * l {
            return Err(err(i + 6, "box is not square"));
        }
        if lines[i + 8].split_whitespace().collect::<Vec<_>>() != ["ITEM:", "ATOMS", "id", "x", "y"]
        {
            return Err(err(i + 8, "expected `ITEM: ATOMS id x y`"));
        }
        if i + 9 + n > lines.len() {
            return Err(err(lines.len(), "truncated frame"));
        }
        let (mut x, mut y) = (vec![f64::NAN; n], vec![f64::NAN; n]);
        for k in 0..n {
            let li = i + 9 + k;
            let f: Vec<&str> = lines[li].split_whitespace().collect();
            if f.len() != 3 {
                return Err(err(li, "expected `id x y`"));
            }
            let id: usize = f[0].parse().map_err(|_| err(li, "bad id"))?;
            if id == 0 || id > n {
                return Err(err(li, "id out of range"));
            }
            x[id - 1] = num(li, f[1])? - xlo;
            y[id - 1] = num(li, f[2])? - ylo;
        }
        frames.push(Frame { step, l, xy, x, y });
        i += 9 + n;
    }
    Ok(frames)
}

/// Elastic p = (p_xx + p_yy)/2 and σ = −p_xy of a frame, harmonic contacts
/// V = (k_e/2)(1 − r/d_ij)², over all pairs (brute force, independent of
/// the engine's neighbour lists), minimum image in the tilted cell.
#[must_use]
pub fn frame_stress(f: &Frame, d: &[f64]) -> (f64, f64) {
    let n = f.x.len();
    let l = f.l;
    let h = 0.5 * l;
    let offset = f.xy.rem_euclid(l);
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for i in 0..n {
        for j in i + 1..n {
            let mut dy = f.y[i] - f.y[j];
            let mut dx = f.x[i] - f.x[j];
            if dy > h {
                dy -= l;
                dx -= offset;
            } else if dy < -h {
                dy += l;
                dx += offset;
            }
            dx -= l * (dx / l).round();
            let dij = 0.5 * (d[i] + d[j]);
            let r2 = dx * dx + dy * dy;
            if r2 >= dij * dij {
                continue;
            }
            let r = r2.sqrt();
            // Force on i along r̂ = (dx, dy)/r: (k_e/d_ij)(1 − r/d_ij).
            let fr = (1.0 - r / dij) / dij / r;
            sxx += fr * dx * dx;
            syy += fr * dy * dy;
            sxy += fr * dx * dy;
        }
    }
    let a = l * l;
    (0.5 * (sxx + syy) / a, -sxy / a)
}

/// The kept series of a LAMMPS run from its frames (frame 0 is the start).
#[must_use]
pub fn lammps_series(spec: &Spec, frames: &[Frame], d: &[f64]) -> Series2 {
    let total = frames.last().map_or(0, |f| f.step) as f64;
    let mut out = Series2::default();
    for f in frames.iter().filter(|f| f.step > 0) {
        if (f.step as f64) < spec.trim * total {
            continue;
        }
        let (p, s) = frame_stress(f, d);
        out.p.push(p);
        out.sigma.push(s);
    }
    out
}

/// Which code produced a run.
pub const CODES: [&str; 2] = ["jamming", "lammps"];

/// One (code, φ, Δt) row over seeds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub mean: [f64; 3],
    /// Standard error from the scatter over seeds (NaN with one seed).
    pub scatter: [f64; 3],
    /// Mean blocking error of one seed / √seeds (what blocking would claim).
    pub blocking: [f64; 3],
    pub seeds: usize,
}

/// A bad row table given to `jamming validate --rows`.
#[derive(Debug, thiserror::Error)]
#[error("{path}, line {line}, column `{column}`: {reason}")]
pub struct RowsError {
    pub path: String,
    pub line: usize,
    pub column: String,
    pub reason: String,
}

/// The rows of a `validation.csv` written by an earlier run (what
/// [`rows_table`] exports), so limits, reading and figure can be derived
/// again without rerunning either code. `path` names the file in errors.
pub fn rows_from_csv(text: &str, path: &str) -> Result<BTreeMap<Key, Row>, RowsError> {
    let err = |line: usize, column: &str, reason: String| RowsError {
        path: path.to_owned(),
        line,
        column: column.to_owned(),
        reason,
    };
    let mut lines = text.lines();
    let head: Vec<&str> = lines
        .next()
        .ok_or_else(|| err(1, "", "empty file".into()))?
        .split(',')
        .collect();
    let col = |name: &str| {
        head.iter()
            .position(|h| *h == name)
            .ok_or_else(|| err(1, name, "missing column".into()))
    };
    let (code, phi, dt, seeds) = (col("code")?, col("phi")?, col("dt")?, col("seeds")?);
    let mut idx = [[0usize; 3]; 3];
    for (q, name) in QUANT.iter().enumerate() {
        idx[q] = [
            col(name)?,
            col(&format!("{name}_scatter"))?,
            col(&format!("{name}_blocking"))?,
        ];
    }
    let mut rows = BTreeMap::new();
    for (k, l) in lines.enumerate() {
        let line = k + 2;
        let f: Vec<&str> = l.split(',').collect();
        if f.len() != head.len() {
            return Err(err(
                line,
                "",
                format!("{} fields, header has {}", f.len(), head.len()),
            ));
        }
        let num = |c: usize| -> Result<f64, RowsError> {
            // NaN is written for a scatter of one seed; anything else must parse.
            f[c].parse::<f64>()
                .map_err(|e| err(line, head[c], format!("`{}` is not a number: {e}", f[c])))
        };
        if !CODES.contains(&f[code]) {
            return Err(err(
                line,
                "code",
                format!("`{}` is not one of {CODES:?}", f[code]),
            ));
        }
        let mut r = Row {
            mean: [0.0; 3],
            scatter: [0.0; 3],
            blocking: [0.0; 3],
            seeds: f[seeds]
                .parse()
                .map_err(|e| err(line, "seeds", format!("`{}`: {e}", f[seeds])))?,
        };
        for (q, [m, sc, bl]) in idx.iter().enumerate() {
            r.mean[q] = num(*m)?;
            r.scatter[q] = num(*sc)?;
            r.blocking[q] = num(*bl)?;
        }
        let key = (f[code].to_owned(), num(phi)?.to_bits(), num(dt)?.to_bits());
        if rows.insert(key, r).is_some() {
            return Err(err(
                line,
                "code",
                "a second row for this (code, phi, dt)".into(),
            ));
        }
    }
    Ok(rows)
}

/// Combines seeds' means.
#[must_use]
pub fn combine(runs: &[RunMeans]) -> Row {
    let k = runs.len() as f64;
    let vals = |r: &RunMeans| [r.p, r.sigma, r.mu];
    let errs = |r: &RunMeans| [r.p_blk, r.sigma_blk, r.mu_blk];
    let mut row = Row {
        mean: [0.0; 3],
        scatter: [f64::NAN; 3],
        blocking: [0.0; 3],
        seeds: runs.len(),
    };
    for q in 0..3 {
        let m = runs.iter().map(|r| vals(r)[q]).sum::<f64>() / k;
        row.mean[q] = m;
        if runs.len() > 1 {
            let v = runs.iter().map(|r| (vals(r)[q] - m).powi(2)).sum::<f64>() / (k - 1.0);
            row.scatter[q] = (v / k).sqrt();
        }
        row.blocking[q] = runs.iter().map(|r| errs(r)[q].powi(2)).sum::<f64>().sqrt() / k;
    }
    row
}

/// The error a row is judged by: the seeds' scatter, or blocking where
/// that is larger (few seeds can scatter by chance less than they should).
#[must_use]
pub fn err_of(r: &Row, q: usize) -> f64 {
    if r.scatter[q].is_nan() {
        r.blocking[q]
    } else {
        r.scatter[q].max(r.blocking[q])
    }
}

/// A weighted straight line y = a + b·Δt through the rows of one code and
/// φ: `a` is the Δt → 0 limit. Both codes' leading Δt error is first order
/// (the contact-onset error of the velocity used in the damping).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DtLine {
    /// The Δt → 0 limit.
    pub a: f64,
    /// Its standard error.
    pub a_err: f64,
    /// The slope in Δt.
    pub b: f64,
    /// Its standard error.
    pub b_err: f64,
    /// cov(a, b).
    pub cov_ab: f64,
}

impl DtLine {
    const NAN: DtLine = DtLine {
        a: f64::NAN,
        a_err: f64::NAN,
        b: f64::NAN,
        b_err: f64::NAN,
        cov_ab: f64::NAN,
    };

    /// The relative bias at `dt` against the limit, (a + b·Δt)/a − 1 =
    /// b·Δt/a, and its standard error by the delta method with cov(a, b):
    /// the bias is a ratio of two correlated estimates of the same line.
    #[must_use]
    pub fn bias(&self, dt: f64) -> (f64, f64) {
        let (a, b) = (self.a, self.b);
        let bias = b * dt / a;
        // ∂/∂a = −b·Δt/a², ∂/∂b = Δt/a.
        let (da, db) = (-b * dt / (a * a), dt / a);
        let var = da * da * self.a_err * self.a_err
            + db * db * self.b_err * self.b_err
            + 2.0 * da * db * self.cov_ab;
        (bias, var.max(0.0).sqrt())
    }
}

/// The weighted least-squares [`DtLine`] through (Δt, y, error) points
/// (the analysis' [`weighted_line`] with weights 1/error²); all NaN with
/// fewer than two points or a degenerate design.
#[must_use]
pub fn limit(points: &[(f64, f64, f64)]) -> DtLine {
    let x: Vec<f64> = points.iter().map(|p| p.0).collect();
    let y: Vec<f64> = points.iter().map(|p| p.1).collect();
    let w: Vec<f64> = points.iter().map(|p| 1.0 / (p.2 * p.2)).collect();
    match weighted_line(&x, &y, &w) {
        Some(l) if points.len() >= 2 => DtLine {
            a: l.b0,
            a_err: l.var_b0.sqrt(),
            b: l.b1,
            b_err: l.var_b1.sqrt(),
            cov_ab: l.cov,
        },
        _ => DtLine::NAN,
    }
}

/// Key of a result: (code, φ bits, Δt bits).
pub type Key = (String, u64, u64);

const QUANT: [&str; 3] = ["p", "sigma", "mu"];

/// The per-(code, φ, Δt) table.
pub fn rows_table(spec: &Spec, rows: &BTreeMap<Key, Row>) -> Result<Table, TableError> {
    let mut code = Vec::new();
    let mut cols: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut seeds = Vec::new();
    let mut ratio_col = Vec::new();
    for ((c, phi, dt), r) in rows {
        code.push(c.clone());
        cols.entry("phi".into())
            .or_default()
            .push(f64::from_bits(*phi));
        cols.entry("dt".into())
            .or_default()
            .push(f64::from_bits(*dt));
        for (q, name) in QUANT.iter().enumerate() {
            cols.entry((*name).into()).or_default().push(r.mean[q]);
            cols.entry(format!("{name}_err"))
                .or_default()
                .push(err_of(r, q));
            cols.entry(format!("{name}_scatter"))
                .or_default()
                .push(r.scatter[q]);
            cols.entry(format!("{name}_blocking"))
                .or_default()
                .push(r.blocking[q]);
        }
        seeds.push(r.seeds as u64);
        ratio_col.push(r.scatter[0] / r.blocking[0]);
    }
    let mut take = |k: &str| cols.remove(k).unwrap_or_default();
    let mut t = Table::new("validation")
        .with_str("code", "", "which engine", code)?
        .with_f64("phi", "1", "packing fraction", take("phi"))?
        .with_f64("dt", "tau_e", "time step", take("dt"))?;
    for name in QUANT {
        let unit = if name == "mu" { "1" } else { "k_e/d_s^2" };
        t = t
            .with_f64(name, unit, "mean over seeds", take(name))?
            .with_f64(
                &format!("{name}_err"),
                unit,
                "error used: max(seed scatter, blocking)",
                take(&format!("{name}_err")),
            )?
            .with_f64(
                &format!("{name}_scatter"),
                unit,
                "standard error from the scatter over seeds",
                take(&format!("{name}_scatter")),
            )?
            .with_f64(
                &format!("{name}_blocking"),
                unit,
                "combined blocking error of the seeds' runs",
                take(&format!("{name}_blocking")),
            )?;
    }
    Ok(t.with_u64("seeds", "", "independent random starts", seeds)?
        .with_f64(
            "p_scatter_over_blocking",
            "1",
            "seed scatter / blocking error of p (>> 1: blocking misses correlations)",
            ratio_col,
        )?
        .with_meta("configuration", spec.describe()))
}

/// One state point and quantity: each code's [`DtLine`] and its Δt = 0.1
/// bias with error (NaN where the code has no Δt = 0.1 row), in
/// [`CODES`] order.
struct Lines {
    phi: f64,
    /// Index into p, σ, μ.
    q: usize,
    lim: [DtLine; 2],
    bias: [(f64, f64); 2],
}

impl Lines {
    /// (ours − LAMMPS limit) / combined error; NaN where a code has none.
    fn limit_diff_sigmas(&self) -> f64 {
        let [a, b] = self.lim;
        (a.a - b.a) / a.a_err.hypot(b.a_err)
    }
}

fn lines(spec: &Spec, rows: &BTreeMap<Key, Row>) -> Vec<Lines> {
    let mut out = Vec::new();
    for &phi in &spec.phis {
        for q in 0..QUANT.len() {
            let mut lim = [DtLine::NAN; 2];
            let mut bias = [(f64::NAN, f64::NAN); 2];
            for (ci, c) in CODES.iter().enumerate() {
                let pts: Vec<(f64, f64, f64)> = spec
                    .dts
                    .iter()
                    .filter_map(|&dt| {
                        rows.get(&((*c).to_string(), phi.to_bits(), dt.to_bits()))
                            .map(|r| (dt, r.mean[q], err_of(r, q)))
                    })
                    .collect();
                lim[ci] = limit(&pts);
                if pts.iter().any(|p| p.0.to_bits() == 0.1f64.to_bits()) {
                    bias[ci] = lim[ci].bias(0.1);
                }
            }
            out.push(Lines { phi, q, lim, bias });
        }
    }
    out
}

/// The table's reading in words, for the README: per state point the
/// Δt = 0.1 bias of p and σ in each code with its error, and whether the
/// two Δt → 0 limits agree within 2 combined σ; then the overall verdict.
#[must_use]
pub fn reading(spec: &Spec, rows: &BTreeMap<Key, Row>) -> String {
    let pct = |(v, e): (f64, f64)| {
        if v.is_finite() {
            format!("{:+.0} ± {:.0} %", 100.0 * v, 100.0 * e)
        } else {
            "—".to_owned()
        }
    };
    let mut text = String::new();
    let (mut disagree, mut compared) = (Vec::new(), 0);
    for l in lines(spec, rows) {
        let z = l.limit_diff_sigmas();
        let Lines { phi, q, bias, .. } = l;
        compared += usize::from(z.is_finite());
        // NaN (a code without a limit) is not agreement: it is no comparison.
        if z.abs() > 2.0 {
            disagree.push(format!("{} at φ = {phi} ({z:+.1}σ)", QUANT[q]));
        }
        if q == 2 {
            continue;
        }
        let diff = if z.is_finite() {
            format!("limits differ by {z:+.1}σ")
        } else {
            "limits not compared".to_owned()
        };
        text.push_str(&format!(
            "- φ = {phi}, {}: Δt = 0.1 bias jamming {}, LAMMPS {}; {diff}\n",
            QUANT[q],
            pct(bias[0]),
            pct(bias[1])
        ));
    }
    text.push('\n');
    if compared == 0 {
        text.push_str("No Δt → 0 limit of both codes to compare (LAMMPS not run).\n");
    } else if disagree.is_empty() {
        text.push_str(&format!(
            "All {compared} Δt → 0 limits compared (p, σ, μ per φ) agree between the two codes within 2 combined σ.\n"
        ));
    } else {
        text.push_str(&format!(
            "Limits that differ by more than 2 combined σ: {}.\n",
            disagree.join(", ")
        ));
    }
    text
}

/// The Δt → 0 table: per φ and quantity, each code's limit, each code's
/// relative Δt = 0.1 bias against its own limit, and the two limits'
/// difference in combined errors.
pub fn limits_table(spec: &Spec, rows: &BTreeMap<Key, Row>) -> Result<Table, TableError> {
    let mut names = Vec::new();
    let mut cols: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for l in lines(spec, rows) {
        let z = l.limit_diff_sigmas();
        let Lines { phi, q, lim, bias } = l;
        names.push(QUANT[q].to_string());
        for (k, v) in [
            ("phi", phi),
            ("ours_limit", lim[0].a),
            ("ours_limit_err", lim[0].a_err),
            ("lammps_limit", lim[1].a),
            ("lammps_limit_err", lim[1].a_err),
            ("ours_bias_dt01", bias[0].0),
            ("ours_bias_dt01_err", bias[0].1),
            ("lammps_bias_dt01", bias[1].0),
            ("lammps_bias_dt01_err", bias[1].1),
            ("limit_diff_sigmas", z),
        ] {
            cols.entry(k).or_default().push(v);
        }
    }
    let mut take = |k: &str| cols.remove(k).unwrap_or_default();
    Table::new("validation_limits")
        .with_f64("phi", "1", "packing fraction", take("phi"))?
        .with_str("quantity", "", "p, sigma or mu", names)?
        .with_f64(
            "ours_limit",
            "",
            "jamming: dt -> 0 (weighted line in dt)",
            take("ours_limit"),
        )?
        .with_f64("ours_limit_err", "", "its error", take("ours_limit_err"))?
        .with_f64("lammps_limit", "", "LAMMPS: dt -> 0", take("lammps_limit"))?
        .with_f64(
            "lammps_limit_err",
            "",
            "its error",
            take("lammps_limit_err"),
        )?
        .with_f64(
            "ours_bias_dt01",
            "1",
            "jamming's line at dt = 0.1 / its limit - 1",
            take("ours_bias_dt01"),
        )?
        .with_f64(
            "ours_bias_dt01_err",
            "1",
            "its error (delta method with the line's covariance)",
            take("ours_bias_dt01_err"),
        )?
        .with_f64(
            "lammps_bias_dt01",
            "1",
            "LAMMPS' line at dt = 0.1 / its limit - 1",
            take("lammps_bias_dt01"),
        )?
        .with_f64(
            "lammps_bias_dt01_err",
            "1",
            "its error",
            take("lammps_bias_dt01_err"),
        )?
        .with_f64(
            "limit_diff_sigmas",
            "1",
            "(ours - LAMMPS limit) / combined error",
            take("limit_diff_sigmas"),
        )
        .map(|t| t.with_meta("configuration", spec.describe()))
}

/// p against Δt, one panel per φ, both codes with their Δt → 0 lines.
#[must_use]
pub fn figure(spec: &Spec, rows: &BTreeMap<Key, Row>) -> Figure {
    let mut panels = Vec::new();
    for &phi in &spec.phis {
        let mut panel = Panel::new(&format!("φ = {phi}"), Axis::lin("Δt"), Axis::lin("p"));
        let mut xr = spec.dts.clone();
        xr.push(0.0);
        let xmax = xr.iter().copied().fold(0.0, f64::max) * 1.1;
        panel.x.range = Some((0.0, xmax));
        for (ci, c) in CODES.iter().enumerate() {
            let pts: Vec<Pt> = spec
                .dts
                .iter()
                .filter_map(|&dt| {
                    rows.get(&((*c).to_string(), phi.to_bits(), dt.to_bits()))
                        .map(|r| Pt {
                            x: dt,
                            y: r.mean[0],
                            yerr: Some(err_of(r, 0)),
                        })
                })
                .collect();
            let DtLine { a, b, .. } = limit(
                &pts.iter()
                    .map(|p| (p.x, p.y, p.yerr.unwrap_or(1.0)))
                    .collect::<Vec<_>>(),
            );
            let mark = style::mark(ci);
            if a.is_finite() {
                // The fitted line, from Δt = 0 to the largest Δt.
                panel.lines.push(Line {
                    label: None,
                    color: mark.color,
                    dash: crate::report::plot::Dash::Dashed,
                    points: vec![(0.0, a), (xmax / 1.1, a + b * xmax / 1.1)],
                });
            }
            panel.series.push(Series {
                label: (*c).to_string(),
                mark,
                points: pts,
                connect: false,
            });
        }
        panel.legend = LegendAt::UpperRight;
        panels.push(panel);
    }
    Figure {
        name: "validation".into(),
        caption: format!(
            "Elastic pressure p against the time step, jamming and LAMMPS, with weighted straight lines to Δt → 0 (dashed); error bars from the scatter over seeds. {}",
            spec.describe()
        ),
        columns: 2,
        panels,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The brute-force stress of a frame agrees with the engine's own pair
    /// sums on the same sheared configuration (strain 0.3: the tilted
    /// images matter) to round-off: the LAMMPS side is measured with the
    /// same ruler as ours.
    #[test]
    fn frame_stress_matches_the_engine() {
        let spec = Spec {
            n: 64,
            strain: 0.3,
            ..Spec::reduced()
        };
        let c0 = start(&spec, 0.84, 7).expect("start");
        let mut s = RunSpec::new(
            model(0.1),
            StatePoint {
                n: 64,
                phi: c0.phi(),
                gdot: 1e-2,
            },
            Init::From(c0),
            Length::Steps(300),
        );
        s.sample_every = 1.0;
        let mut sim = Simulation::new(s).expect("sim");
        while !sim.advance(1000) {}
        let c = sim.configuration();
        let sums = sim.check_forces(true).sums;
        let a = c.l * c.l;
        // Pairs counted twice in the engine's sums.
        let (p_eng, s_eng) = (0.25 * (sums.el[0] + sums.el[1]) / a, -0.5 * sums.el[2] / a);
        let frame = Frame {
            step: 1,
            l: c.l,
            // The LAMMPS tilt at this strain, flipped into [−L/2, L/2].
            xy: {
                let t = c.strain * c.l;
                t - c.l * (t / c.l).round()
            },
            x: c.x.clone(),
            y: c.y.clone(),
        };
        let (p, sg) = frame_stress(&frame, &c.d);
        assert!(p > 0.0 && sg.abs() > 0.0);
        // Round-off of ~100 contact terms of order 1e-2.
        assert!(
            (p - p_eng).abs() < 1e-12 * p.abs().max(1e-3),
            "{p} vs {p_eng}"
        );
        assert!(
            (sg - s_eng).abs() < 1e-12 * p.abs().max(1e-3),
            "{sg} vs {s_eng}"
        );
        // A wrong tilt (no shear) must be noticed.
        let (p0, _) = frame_stress(&Frame { xy: 0.0, ..frame }, &c.d);
        assert!((p0 - p_eng).abs() > 1e-6 * p_eng, "the tilt must matter");
    }

    #[test]
    fn dump_round_trip_and_bad_dumps() {
        let text = "ITEM: TIMESTEP\n200\nITEM: NUMBER OF ATOMS\n2\n\
            ITEM: BOX BOUNDS xy xz yz pp pp pp\n-0.5 10 -0.5\n0 10\n-0.5 0.5\n\
            ITEM: ATOMS id x y\n2 3.5 4\n1 1 2\n";
        let f = parse_dump(text).expect("dump");
        assert_eq!(f.len(), 1);
        assert_eq!((f[0].step, f[0].l, f[0].xy), (200, 10.0, -0.5));
        assert_eq!(f[0].x, vec![1.0, 3.5]);
        assert_eq!(f[0].y, vec![2.0, 4.0]);
        let e = parse_dump(&text.replace("ITEM: ATOMS id x y", "ITEM: ATOMS id x y z"))
            .expect_err("columns");
        assert!(e.to_string().contains("line 9"), "{e}");
        assert!(parse_dump(&text[..text.len() - 6]).is_err(), "truncated");
    }

    /// Rows for one φ: jamming on p = 1 + Δt, LAMMPS on `lammps_at_0` +
    /// 4Δt, errors 0.01 (σ, μ the same lines scaled, so each agrees or
    /// disagrees with p).
    fn rows_for(lammps_at_0: f64) -> (Spec, BTreeMap<Key, Row>) {
        let spec = Spec {
            phis: vec![0.8],
            ..Spec::reduced()
        };
        let mut rows = BTreeMap::new();
        for &dt in &spec.dts {
            for (code, y) in [("jamming", 1.0 + dt), ("lammps", lammps_at_0 + 4.0 * dt)] {
                rows.insert(
                    (code.to_string(), 0.8f64.to_bits(), dt.to_bits()),
                    Row {
                        mean: [y, 0.3 * y, 0.3],
                        scatter: [0.01, 0.003, 0.001],
                        blocking: [0.01, 0.003, 0.001],
                        seeds: 2,
                    },
                );
            }
        }
        (spec, rows)
    }

    #[test]
    fn rows_round_trip_through_the_exported_csv_and_bad_rows_name_line_and_column() {
        let (spec, rows) = rows_for(1.0);
        let dir = tempfile::tempdir().expect("tmp");
        crate::store::Store::export_table(dir.path(), &rows_table(&spec, &rows).expect("table"))
            .expect("export");
        let text = std::fs::read_to_string(dir.path().join("validation.csv")).expect("csv");
        // Bit-exact: the export writes the shortest round-trip decimal.
        assert_eq!(rows_from_csv(&text, "v.csv").expect("parses"), rows);
        let bad = text.replacen("jamming", "gromacs", 1);
        let e = rows_from_csv(&bad, "v.csv").expect_err("unknown code");
        assert!(
            e.to_string().starts_with("v.csv, line 2, column `code`"),
            "{e}"
        );
        let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
        let head: Vec<&str> = lines[0].split(',').collect();
        let k = head
            .iter()
            .position(|h| *h == "sigma_blocking")
            .expect("col");
        let mut f: Vec<String> = lines[3].split(',').map(str::to_owned).collect();
        f[k] = "x1".into();
        lines[3] = f.join(",");
        let e = rows_from_csv(&lines.join("\n"), "v.csv").expect_err("bad number");
        assert!(
            e.to_string()
                .contains("line 4, column `sigma_blocking`: `x1`"),
            "{e}"
        );
        let no_col = text.replacen("p_scatter", "p_spread", 1);
        let e = rows_from_csv(&no_col, "v.csv").expect_err("missing column");
        assert!(
            e.to_string().contains("column `p_scatter`: missing column"),
            "{e}"
        );
    }

    #[test]
    fn reading_states_each_codes_bias_and_flags_disagreeing_limits() {
        let (spec, rows) = rows_for(1.0);
        let text = reading(&spec, &rows);
        // jamming: 0.1/1 = +10 %; LAMMPS 0.4/1 = +40 %.
        assert!(text.contains("jamming +10 ±"), "{text}");
        assert!(text.contains("LAMMPS +40 ±"), "{text}");
        assert!(text.contains("All 3 Δt → 0 limits compared"), "{text}");
        // LAMMPS' limit 10 % higher with ~1 % errors: far beyond 2σ.
        let (spec, rows) = rows_for(1.1);
        let text = reading(&spec, &rows);
        assert!(
            text.contains("differ by more than 2 combined σ: p at φ = 0.8"),
            "{text}"
        );
        assert!(!text.contains("agree between"), "{text}");
    }

    #[test]
    fn limit_recovers_a_line_and_combine_scatters() {
        // y = 2 − 3Δt exactly: the limit is 2.
        let pts = [(0.1, 1.7, 0.01), (0.05, 1.85, 0.01), (0.025, 1.925, 0.01)];
        let l = limit(&pts);
        assert!((l.a - 2.0).abs() < 1e-12 && (l.b + 3.0).abs() < 1e-9);
        assert!(l.a_err > 0.0 && l.a_err < 0.05 && l.b_err > 0.0);
        let wrong = [(0.1, 1.7, 0.01), (0.05, 1.85, 0.01), (0.025, 2.5, 0.01)];
        assert!((limit(&wrong).a - 2.0).abs() > 0.1);
        // The bias at Δt = 0.1 is −0.3/2 = −15 %. Its error against a
        // Monte Carlo of the same line (4000 draws of the three points with
        // their errors, deterministic): the delta method's first-order
        // error is within 5 % of the draws' sd at 0.5 % relative errors
        // (4000 draws know an sd to ±1.1 %), and ignoring cov(a, b) would
        // be off by more than that.
        let (bias, err) = l.bias(0.1);
        assert!((bias + 0.15).abs() < 1e-9, "{bias}");
        let mut state = 7u64;
        let mut normal = || {
            let mut u = || {
                state = state
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1);
                ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
            };
            let (u1, u2) = (u(), u());
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        };
        let draws: Vec<f64> = (0..4000)
            .map(|_| {
                let p: Vec<(f64, f64, f64)> = pts
                    .iter()
                    .map(|&(x, y, e)| (x, y + e * normal(), e))
                    .collect();
                limit(&p).bias(0.1).0
            })
            .collect();
        let mean = draws.iter().sum::<f64>() / 4000.0;
        let sd = (draws.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / 3999.0).sqrt();
        assert!((err / sd - 1.0).abs() < 0.05, "delta {err} vs draws {sd}");
        let no_cov = DtLine { cov_ab: 0.0, ..l }.bias(0.1).1;
        assert!(
            (no_cov / sd - 1.0).abs() > 0.05,
            "without cov(a, b): {no_cov} vs {sd}"
        );
        let r = combine(&[
            RunMeans {
                p: 1.0,
                p_blk: 0.1,
                sigma: 0.1,
                sigma_blk: 0.01,
                mu: 0.1,
                mu_blk: 0.01,
            },
            RunMeans {
                p: 3.0,
                p_blk: 0.1,
                sigma: 0.1,
                sigma_blk: 0.01,
                mu: 0.1,
                mu_blk: 0.01,
            },
        ]);
        // Mean 2, sample sd √2, standard error 1; blocking √0.02/2.
        assert!((r.mean[0] - 2.0).abs() < 1e-15);
        assert!((r.scatter[0] - 1.0).abs() < 1e-12);
        assert!((r.blocking[0] - 0.02f64.sqrt() / 2.0).abs() < 1e-15);
        assert!((err_of(&r, 0) - 1.0).abs() < 1e-12);
    }
}
