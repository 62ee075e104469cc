//! The Δt → 0 limits: rows over seeds per (code, φ, Δt), read back from
//! the CSV the CLI writes, each code's weighted line in Δt, the tables and
//! the reading in words.

use super::controls::{DtLimit, DtModel, dt_limit};
use super::*;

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

/// Key of a result: (code, φ bits, Δt bits).
pub type Key = (String, u64, u64);

pub(super) const QUANT: [&str; 3] = ["p", "sigma", "mu"];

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

/// One state point and quantity: each code's Δt → 0 limit (the controls'
/// rule: a weighted line, a curvature term where the line's χ² rejects it
/// and a fourth Δt allows one) and its Δt = 0.1 bias, in [`CODES`] order,
/// and the two codes' Δt = 0.1 rows compared directly.
pub(crate) struct Lines {
    pub(crate) phi: f64,
    /// Index into p, σ, μ.
    pub(crate) q: usize,
    pub(crate) lim: [Option<DtLimit>; 2],
    /// Each code's mean and error at the production Δt = 0.1 (NaN where
    /// it has no such row).
    pub(crate) at_prod: [(f64, f64); 2],
}

/// The time step the campaigns run at: where the codes are compared
/// without extrapolation.
pub(crate) const PROD_DT: f64 = 0.1;

impl Lines {
    /// (ours − LAMMPS limit) / combined error; NaN where a code has none.
    fn limit_diff_sigmas(&self) -> f64 {
        match self.lim {
            [Some(a), Some(b)] => (a.limit - b.limit) / a.limit_err.hypot(b.limit_err),
            _ => f64::NAN,
        }
    }

    /// (ours − LAMMPS) at Δt = 0.1 / combined error: the two integrators
    /// differ at finite Δt, so this need not vanish even when the limits
    /// agree.
    pub(crate) fn prod_diff_sigmas(&self) -> f64 {
        let [(a, ea), (b, eb)] = self.at_prod;
        (a - b) / ea.hypot(eb)
    }

    pub(crate) fn bias(&self, code: usize) -> (f64, f64) {
        match self.lim[code] {
            Some(l) if self.at_prod[code].0.is_finite() => (l.bias, l.bias_err),
            _ => (f64::NAN, f64::NAN),
        }
    }
}

/// Each code's (Δt, mean, error) points of quantity `q` at `phi`.
pub(crate) fn points(
    spec: &Spec,
    rows: &BTreeMap<Key, Row>,
    code: &str,
    phi: f64,
    q: usize,
) -> Vec<(f64, f64, f64)> {
    spec.dts
        .iter()
        .filter_map(|&dt| {
            rows.get(&(code.to_string(), phi.to_bits(), dt.to_bits()))
                .map(|r| (dt, r.mean[q], err_of(r, q)))
        })
        .collect()
}

pub(crate) fn lines(spec: &Spec, rows: &BTreeMap<Key, Row>) -> Vec<Lines> {
    let mut out = Vec::new();
    for &phi in &spec.phis {
        for q in 0..QUANT.len() {
            let mut lim = [None; 2];
            let mut at_prod = [(f64::NAN, f64::NAN); 2];
            for (ci, c) in CODES.iter().enumerate() {
                let pts = points(spec, rows, c, phi, q);
                lim[ci] = dt_limit(&pts, PROD_DT);
                if let Some(p) = pts.iter().find(|p| p.0.to_bits() == PROD_DT.to_bits()) {
                    at_prod[ci] = (p.1, p.2);
                }
            }
            out.push(Lines {
                phi,
                q,
                lim,
                at_prod,
            });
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
    let (mut prod_disagree, mut prod_compared) = (Vec::new(), 0);
    let all = lines(spec, rows);
    for l in &all {
        let z = l.limit_diff_sigmas();
        let zp = l.prod_diff_sigmas();
        let (phi, q) = (l.phi, l.q);
        compared += usize::from(z.is_finite());
        prod_compared += usize::from(zp.is_finite());
        // NaN (a code without a limit) is not agreement: it is no comparison.
        if z.abs() > 2.0 {
            disagree.push(format!("{} at φ = {phi} ({z:+.1}σ)", QUANT[q]));
        }
        if zp.abs() > 2.0 {
            prod_disagree.push(format!("{} at φ = {phi} ({zp:+.1}σ)", QUANT[q]));
        }
        let diff = if z.is_finite() {
            format!("limits differ by {z:+.1}σ")
        } else {
            "limits not compared".to_owned()
        };
        let model = |c: usize| match l.lim[c] {
            Some(f) if f.model != DtModel::Line => format!(" [{}]", f.model.name()),
            _ => String::new(),
        };
        let prod = if zp.is_finite() {
            format!("; at Δt = 0.1 the codes differ by {zp:+.1}σ")
        } else {
            String::new()
        };
        text.push_str(&format!(
            "- φ = {phi}, {}: Δt = 0.1 bias jamming {}{}, LAMMPS {}{}; {diff}{prod}\n",
            QUANT[q],
            pct(l.bias(0)),
            model(0),
            pct(l.bias(1)),
            model(1),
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
    if prod_compared > 0 {
        if prod_disagree.is_empty() {
            text.push_str(&format!(
                "At the production Δt = 0.1 all {prod_compared} quantities agree within 2 combined σ.\n"
            ));
        } else {
            text.push_str(&format!(
                "At the production Δt = 0.1 the codes differ by more than 2 combined σ in {} of {prod_compared}: {} — the two integrators carry different O(Δt) errors (each code's own bias is above); only the limits are one model.\n",
                prod_disagree.len(),
                prod_disagree.join(", ")
            ));
        }
    }
    let models: Vec<String> = all
        .iter()
        .flat_map(|l| {
            l.lim.iter().zip(CODES).filter_map(move |(f, c)| {
                f.filter(|f| f.model != DtModel::Line).map(|f| {
                    format!(
                        "{c} {} at φ = {} ({}; line χ² = {:.1} on {} dof)",
                        QUANT[l.q],
                        l.phi,
                        f.model.name(),
                        f.line_chi2,
                        f.line_dof
                    )
                })
            })
        })
        .collect();
    if !models.is_empty() {
        text.push_str(&format!(
            "Not a straight line in Δt (curved: a Δt² term fitted; line_rejected: no fourth Δt for one, the line's numbers not to be trusted): {}.\n",
            models.join(", ")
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
    let mut models: [Vec<String>; 2] = [Vec::new(), Vec::new()];
    for l in lines(spec, rows) {
        let z = l.limit_diff_sigmas();
        let zp = l.prod_diff_sigmas();
        names.push(QUANT[l.q].to_string());
        let lim = |c: usize| l.lim[c].map_or((f64::NAN, f64::NAN), |f| (f.limit, f.limit_err));
        let (b0, b1) = (l.bias(0), l.bias(1));
        for (c, m) in models.iter_mut().enumerate() {
            m.push(l.lim[c].map_or("none", |f| f.model.name()).to_string());
        }
        for (k, v) in [
            ("phi", l.phi),
            ("ours_limit", lim(0).0),
            ("ours_limit_err", lim(0).1),
            ("lammps_limit", lim(1).0),
            ("lammps_limit_err", lim(1).1),
            ("ours_bias_dt01", b0.0),
            ("ours_bias_dt01_err", b0.1),
            ("lammps_bias_dt01", b1.0),
            ("lammps_bias_dt01_err", b1.1),
            ("limit_diff_sigmas", z),
            ("dt01_diff_sigmas", zp),
        ] {
            cols.entry(k).or_default().push(v);
        }
    }
    let [ours_model, lammps_model] = models;
    let mut take = |k: &str| cols.remove(k).unwrap_or_default();
    Table::new("validation_limits")
        .with_f64("phi", "1", "packing fraction", take("phi"))?
        .with_str("quantity", "", "p, sigma or mu", names)?
        .with_f64(
            "ours_limit",
            "",
            "jamming: dt -> 0 (weighted line in dt, a dt^2 term where the line is rejected)",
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
            "jamming's dt model at dt = 0.1 / its limit - 1",
            take("ours_bias_dt01"),
        )?
        .with_f64(
            "ours_bias_dt01_err",
            "1",
            "its error (delta method with the fit's covariance)",
            take("ours_bias_dt01_err"),
        )?
        .with_f64(
            "lammps_bias_dt01",
            "1",
            "LAMMPS' dt model at dt = 0.1 / its limit - 1",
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
        )?
        .with_f64(
            "dt01_diff_sigmas",
            "1",
            "(ours - LAMMPS) at the production dt = 0.1 / combined error: the integrators' O(dt) errors differ",
            take("dt01_diff_sigmas"),
        )?
        .with_str(
            "ours_model",
            "",
            "jamming's dt model: line; curved (line's chi2 beyond its 95 % quantile); line_rejected (too few dt for curvature); none",
            ours_model,
        )?
        .with_str("lammps_model", "", "LAMMPS' dt model (as ours_model)", lammps_model)
        .map(|t| t.with_meta("configuration", spec.describe()))
}
