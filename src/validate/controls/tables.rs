//! The controls' stored tables: points, Δt biases, sizes and the
//! scatter/blocking summary.

use crate::store::{Table, TableError};

use super::{BiasRow, DtLimit, Point, QUANT, RatioRow, SizeRow, bias_matters};

const ST: &str = "k_e/d_s^2";

fn unit_of(q: usize) -> &'static str {
    if q == 2 { "1" } else { ST }
}

/// The per-(N, φ, γ̇, Δt) table: seed means, errors from the scatter,
/// blocking errors, their ratio, and the per-seed correlations.
///
/// # Errors
/// Column lengths (a bug).
pub fn points_table(points: &[Point]) -> Result<Table, TableError> {
    let col = |f: &dyn Fn(&Point) -> f64| points.iter().map(f).collect::<Vec<f64>>();
    let mut t = Table::new("controls")
        .with_u64(
            "N",
            "",
            "number of particles",
            points.iter().map(|p| p.n).collect(),
        )?
        .with_f64("phi", "1", "packing fraction", col(&|p| p.phi))?
        .with_f64("gdot", "1/tau_e", "shear strain rate", col(&|p| p.gdot))?
        .with_f64("dt", "tau_e", "time step", col(&|p| p.dt))?
        .with_u64(
            "seeds",
            "",
            "independent chains (random starts)",
            points.iter().map(|p| p.seeds.len() as u64).collect(),
        )?
        .with_u64(
            "steady",
            "",
            "seeds whose kept series passes the drift test",
            points.iter().map(|p| p.steady as u64).collect(),
        )?;
    for (q, name) in QUANT.iter().enumerate() {
        t = t
            .with_f64(name, unit_of(q), "mean over seeds", col(&|p| p.mean[q]))?
            .with_f64(
                &format!("{name}_err"),
                unit_of(q),
                "standard error of the mean from the seeds' scatter (NaN below 3 seeds)",
                col(&|p| p.err[q]),
            )?
            .with_f64(
                &format!("{name}_blocking"),
                unit_of(q),
                "the seeds' blocking errors combined, sqrt(sum e^2)/k",
                col(&|p| p.blocking[q]),
            )?
            .with_f64(
                &format!("{name}_fit_err"),
                unit_of(q),
                "error used in the fits: max(scatter, blocking)",
                col(&|p| p.fit_err(q)),
            )?
            .with_f64(
                &format!("{name}_ratio"),
                "1",
                "scatter / blocking error (> 1: one run's blocking error understates the scatter)",
                col(&|p| p.ratio(q)),
            )?
            .with_f64(
                &format!("{name}_one_run_rel"),
                "1",
                "relative blocking error of one run (a one-seed campaign point)",
                col(&|p| p.one_run_rel[q]),
            )?;
    }
    for (i, name) in ["corr_p_sigma", "corr_p_mu", "corr_sigma_mu"]
        .iter()
        .enumerate()
    {
        t = t.with_f64(
            name,
            "1",
            "correlation of the per-seed means (NaN below 3 seeds)",
            col(&|p| p.corr[i]),
        )?;
    }
    Ok(t)
}

/// The Δt bias table, one row per (N, φ, γ̇, quantity).
///
/// # Errors
/// Column lengths (a bug).
pub fn bias_table(rows: &[BiasRow]) -> Result<Table, TableError> {
    let col = |f: &dyn Fn(&BiasRow) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    let fit = |f: &dyn Fn(&DtLimit) -> f64| {
        rows.iter()
            .map(|r| r.fit.as_ref().map_or(f64::NAN, f))
            .collect::<Vec<f64>>()
    };
    Table::new("controls_dt_bias")
        .with_u64("N", "", "number of particles", rows.iter().map(|r| r.n).collect())?
        .with_f64("phi", "1", "packing fraction", col(&|r| r.phi))?
        .with_f64("gdot", "1/tau_e", "shear strain rate", col(&|r| r.gdot))?
        .with_str(
            "quantity",
            "",
            "p, sigma or mu",
            rows.iter().map(|r| QUANT[r.q].to_string()).collect(),
        )?
        .with_str(
            "seeds_per_dt",
            "",
            "dt:seeds of the points fitted",
            rows.iter()
                .map(|r| {
                    r.seeds
                        .iter()
                        .map(|(dt, k)| format!("{dt}:{k}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                })
                .collect(),
        )?
        .with_str(
            "model",
            "",
            "line; curved (line's chi2 beyond its 95 % quantile); line_rejected (too few dt for curvature)",
            rows.iter()
                .map(|r| r.fit.map_or("none", |f| f.model.name()).to_string())
                .collect(),
        )?
        .with_f64("line_chi2", "1", "the straight line's chi2", fit(&|f| f.line_chi2))?
        .with_f64(
            "line_dof",
            "1",
            "its degrees of freedom",
            fit(&|f| f.line_dof as f64),
        )?
        .with_f64(
            "err_scale",
            "1",
            "sqrt(chi2/dof) of the model used where > 1 (errors scaled by it)",
            fit(&|f| f.scale),
        )?
        .with_f64("limit", "", "dt -> 0 limit", fit(&|f| f.limit))?
        .with_f64("limit_err", "", "its error", fit(&|f| f.limit_err))?
        .with_f64(
            "bias_dt01",
            "1",
            "model at dt = 0.1 / limit - 1",
            fit(&|f| f.bias),
        )?
        .with_f64(
            "bias_dt01_err",
            "1",
            "its error (delta method with the fit's covariance)",
            fit(&|f| f.bias_err),
        )?
        .with_f64(
            "dt01_vs_smallest",
            "1",
            "seed mean at dt = 0.1 / at the smallest dt - 1",
            col(&|r| r.vs_smallest.0),
        )?
        .with_f64(
            "dt01_vs_smallest_err",
            "1",
            "its error",
            col(&|r| r.vs_smallest.1),
        )?
        .with_f64(
            "one_run_rel",
            "1",
            "relative error of one dt = 0.1 run (the laptop point's own)",
            col(&|r| r.one_run_rel),
        )?
        .with_bool(
            "matters",
            "",
            "|bias| > 2 bias_err and > one_run_rel",
            rows.iter()
                .map(|r| {
                    r.fit
                        .is_some_and(|f| bias_matters(f.bias, f.bias_err, r.one_run_rel))
                })
                .collect(),
        )
}

/// The finite-size table, one row per (φ, γ̇, Δt, N, quantity).
///
/// # Errors
/// Column lengths (a bug).
pub fn size_table(rows: &[SizeRow]) -> Result<Table, TableError> {
    let col = |f: &dyn Fn(&SizeRow) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    Table::new("controls_size")
        .with_f64("phi", "1", "packing fraction", col(&|r| r.phi))?
        .with_f64("gdot", "1/tau_e", "shear strain rate", col(&|r| r.gdot))?
        .with_f64("dt", "tau_e", "time step", col(&|r| r.dt))?
        .with_u64(
            "N",
            "",
            "the larger size",
            rows.iter().map(|r| r.n).collect(),
        )?
        .with_str(
            "quantity",
            "",
            "p, sigma or mu",
            rows.iter().map(|r| QUANT[r.q].to_string()).collect(),
        )?
        .with_str(
            "seeds",
            "",
            "seeds at N = 512 / at N",
            rows.iter()
                .map(|r| format!("{}/{}", r.seeds.0, r.seeds.1))
                .collect(),
        )?
        .with_str(
            "err_source",
            "",
            "the larger N's error: seed scatter (3 seeds or more) or blocking x r (the N = 512 points' median scatter/blocking ratio, at least 1)",
            rows.iter().map(|r| r.err_source.to_string()).collect(),
        )?
        .with_f64(
            "diff",
            "1",
            "mean at N / mean at N = 512 - 1",
            col(&|r| r.diff.0),
        )?
        .with_f64("diff_err", "1", "its error", col(&|r| r.diff.1))?
        .with_f64(
            "one_run_rel",
            "1",
            "relative error of one N = 512 run",
            col(&|r| r.one_run_rel),
        )?
        .with_bool(
            "matters",
            "",
            "|diff| > 2 diff_err and > one_run_rel",
            rows.iter()
                .map(|r| bias_matters(r.diff.0, r.diff.1, r.one_run_rel))
                .collect(),
        )
}

/// The scatter/blocking summary table.
///
/// # Errors
/// Column lengths (a bug).
pub fn ratio_table(rows: &[RatioRow]) -> Result<Table, TableError> {
    let col = |f: &dyn Fn(&RatioRow) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    let mut t = Table::new("controls_scatter_ratio")
        .with_f64(
            "gdot",
            "1/tau_e",
            "shear strain rate (NaN: all rates)",
            col(&|r| r.gdot),
        )?
        .with_u64(
            "points",
            "",
            "(N, phi, dt) points pooled",
            rows.iter().map(|r| r.points as u64).collect(),
        )?
        .with_u64(
            "min_seeds",
            "",
            "fewest seeds at a pooled point",
            rows.iter().map(|r| r.min_seeds as u64).collect(),
        )?;
    for (q, name) in QUANT.iter().enumerate() {
        t = t
            .with_f64(
                &format!("{name}_mean"),
                "1",
                "mean of scatter/blocking",
                col(&|r| r.mean[q]),
            )?
            .with_f64(
                &format!("{name}_rms"),
                "1",
                "sqrt(mean of (scatter/blocking)^2)",
                col(&|r| r.rms[q]),
            )?
            .with_f64(
                &format!("{name}_max"),
                "1",
                "largest scatter/blocking",
                col(&|r| r.max[q]),
            )?;
    }
    Ok(t)
}
