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
mod figure;
mod lammps;
mod limits;

pub use figure::*;
pub use lammps::*;
pub use limits::*;

use std::collections::BTreeMap;
use std::fmt::Write as _;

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

#[cfg(test)]
mod tests {
    use super::controls::DtModel;
    use super::limits::lines;
    use super::*;
    use crate::analysis::fit::small::weighted_line;

    /// The weighted least-squares [`DtLine`] through (Δt, y, error)
    /// points, weights 1/error²: the line [`controls::dt_limit`] fits
    /// where the line's χ² is acceptable, with its covariance exposed.
    fn limit(points: &[(f64, f64, f64)]) -> DtLine {
        let x: Vec<f64> = points.iter().map(|p| p.0).collect();
        let y: Vec<f64> = points.iter().map(|p| p.1).collect();
        let w: Vec<f64> = points.iter().map(|p| 1.0 / (p.2 * p.2)).collect();
        let l = weighted_line(&x, &y, &w).expect("a line through these points");
        DtLine {
            a: l.b0,
            a_err: l.var_b0.sqrt(),
            b: l.b1,
            b_err: l.var_b1.sqrt(),
            cov_ab: l.cov,
        }
    }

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
        let rows = rows_of(&spec, |dt| [1.0 + dt, lammps_at_0 + 4.0 * dt]);
        (spec, rows)
    }

    /// Rows at φ = 0.8 for every Δt of `spec`: p of (jamming, LAMMPS) from
    /// `p_of(Δt)`, σ = 0.3p, μ = 0.3, errors 1 % of 1.
    fn rows_of(spec: &Spec, p_of: impl Fn(f64) -> [f64; 2]) -> BTreeMap<Key, Row> {
        let mut rows = BTreeMap::new();
        for &dt in &spec.dts {
            for (code, y) in CODES.iter().zip(p_of(dt)) {
                rows.insert(
                    ((*code).to_string(), 0.8f64.to_bits(), dt.to_bits()),
                    Row {
                        mean: [y, 0.3 * y, 0.3],
                        scatter: [0.01, 0.003, 0.001],
                        blocking: [0.01, 0.003, 0.001],
                        seeds: 2,
                    },
                );
            }
        }
        rows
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
    fn curved_data_get_a_curvature_term_and_the_production_dt_is_compared() {
        // LAMMPS: y = 1 + 40Δt² at 1 % errors over four Δt: a line through
        // it misses by ~4σ per point (χ² ≫ its 95 % quantile on 2 dof), the
        // Δt² term recovers the limit 1 and the bias 40·0.01 = +40 %
        // exactly. jamming: y = 1 + 4Δt, a line. At Δt = 0.1 both are 1.4
        // (agree); the limits agree.
        let spec = Spec {
            phis: vec![0.8],
            dts: vec![0.1, 0.05, 0.025, 0.0125],
            ..Spec::reduced()
        };
        let rows = rows_of(&spec, |dt| [1.0 + 4.0 * dt, 1.0 + 40.0 * dt * dt]);
        let l = &lines(&spec, &rows)[0];
        let ours = l.lim[0].expect("ours");
        let theirs = l.lim[1].expect("lammps");
        assert_eq!(ours.model, DtModel::Line);
        assert_eq!(theirs.model, DtModel::Curved);
        // Exact data: the fits recover the coefficients to round-off.
        assert!((theirs.limit - 1.0).abs() < 1e-9, "{theirs:?}");
        assert!((l.bias(1).0 - 0.4).abs() < 1e-9);
        assert!(l.prod_diff_sigmas().abs() < 1e-9);
        let text = reading(&spec, &rows);
        assert!(text.contains("lammps p at φ = 0.8 (curved"), "{text}");
        assert!(text.contains("At the production Δt = 0.1 all 3"), "{text}");
        // A deliberately wrong input: LAMMPS 5 % above at Δt = 0.1 only
        // (five of its 1 % errors, 3.5 combined σ) is flagged there.
        let mut moved = rows.clone();
        if let Some(r) = moved.get_mut(&("lammps".to_string(), 0.8f64.to_bits(), 0.1f64.to_bits()))
        {
            r.mean[0] += 0.05;
        }
        let text = reading(&spec, &moved);
        assert!(
            text.contains("differ by more than 2 combined σ in 1 of 3: p at φ = 0.8"),
            "{text}"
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
