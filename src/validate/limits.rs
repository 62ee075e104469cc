//! The Δt → 0 limits: rows over seeds per (code, φ, Δt), read back from
//! the CSV the CLI writes, each code's weighted line in Δt, the tables and
//! the reading in words.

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

/// One state point and quantity: each code's [`DtLine`] and its Δt = 0.1
/// bias with error (NaN where the code has no Δt = 0.1 row), in
/// [`CODES`] order.
pub(super) struct Lines {
    pub(super) phi: f64,
    /// Index into p, σ, μ.
    pub(super) q: usize,
    pub(super) lim: [DtLine; 2],
    pub(super) bias: [(f64, f64); 2],
}

impl Lines {
    /// (ours − LAMMPS limit) / combined error; NaN where a code has none.
    pub(super) fn limit_diff_sigmas(&self) -> f64 {
        let [a, b] = self.lim;
        (a.a - b.a) / a.a_err.hypot(b.a_err)
    }
}

pub(super) fn lines(spec: &Spec, rows: &BTreeMap<Key, Row>) -> Vec<Lines> {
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
