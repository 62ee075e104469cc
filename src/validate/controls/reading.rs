//! The controls' reading in words.

use std::fmt::Write as _;

use super::{
    BiasRow, DtModel, MIN_SEEDS, Point, QUANT, SizeRow, bias_matters, pooled_bias, ratio_summary,
};

pub(super) fn pct((v, e): (f64, f64)) -> String {
    if v.is_finite() && e.is_finite() {
        format!("{:+.1} ± {:.1} %", 100.0 * v, 100.0 * e)
    } else if v.is_finite() {
        format!("{:+.1} % (no error)", 100.0 * v)
    } else {
        "—".to_owned()
    }
}

fn state(n: u64, phi: f64, gdot: f64) -> String {
    format!("N = {n}, φ = {phi}, γ̇ = {gdot:e}")
}

/// The reading in words: per state point the Δt = 0.1 bias of p, σ, μ with
/// errors and which of them matter for the laptop preset; the finite-size
/// effect likewise; the scatter/blocking ratios.
#[must_use]
pub fn reading(points: &[Point], bias: &[BiasRow], size: &[SizeRow]) -> String {
    let mut t = String::new();
    let _ = writeln!(t, "### Δt = 0.1 against Δt → 0\n");
    if bias.is_empty() {
        let _ = writeln!(
            t,
            "No state point has Δt = 0.1 and a smaller Δt with {MIN_SEEDS} seeds or more yet.\n"
        );
    }
    let mut matters = Vec::new();
    for chunk in bias.chunks(3) {
        let r0 = &chunk[0];
        let parts: Vec<String> = chunk
            .iter()
            .map(|r| {
                let Some(f) = r.fit else {
                    return format!("{} —", QUANT[r.q]);
                };
                let mark = match f.model {
                    DtModel::Line => String::new(),
                    DtModel::Curved => " (curved fit)".into(),
                    DtModel::LineRejected => format!(
                        " (line rejected, χ² = {:.1} on {} dof; no fourth Δt for a curvature term)",
                        f.line_chi2, f.line_dof
                    ),
                };
                if bias_matters(f.bias, f.bias_err, r.one_run_rel) {
                    matters.push(format!(
                        "{} at {}: {} (one run's error {:.1} %)",
                        QUANT[r.q],
                        state(r.n, r.phi, r.gdot),
                        pct((f.bias, f.bias_err)),
                        100.0 * r.one_run_rel
                    ));
                }
                format!("{} {}{mark}", QUANT[r.q], pct((f.bias, f.bias_err)))
            })
            .collect();
        let seeds: Vec<String> = r0
            .seeds
            .iter()
            .map(|(dt, k)| format!("{k} at Δt = {dt}"))
            .collect();
        let _ = writeln!(
            t,
            "- {}: {} (seeds: {})",
            state(r0.n, r0.phi, r0.gdot),
            parts.join(", "),
            seeds.join(", ")
        );
    }
    if !bias.is_empty() {
        let _ = writeln!(t);
        if matters.is_empty() {
            let _ = writeln!(
                t,
                "No Δt = 0.1 bias exceeds both twice its error and the relative error of one laptop run at its point: \
                 at these points Δt = 0.1 stands for the laptop preset, to within the errors stated.\n"
            );
        } else {
            let _ = writeln!(
                t,
                "Biases larger than twice their error and than one laptop run's error there: {}.\n",
                matters.join("; ")
            );
        }
    }
    let pooled = pooled_bias(bias);
    if !pooled.is_empty() {
        let _ = writeln!(
            t,
            "Pooled over φ (weighted mean of the biases above, χ² about it at its dof):\n"
        );
        for (gdot, q, m, e, chi2, dof) in pooled {
            let _ = writeln!(
                t,
                "- γ̇ = {gdot:e}, {}: {} (χ² = {chi2:.1} on {dof})",
                QUANT[q],
                pct((m, e))
            );
        }
        let _ = writeln!(t);
    }
    let _ = writeln!(t, "### N = 512 against larger N\n");
    if size.is_empty() {
        let _ = writeln!(
            t,
            "No larger-N point with {MIN_SEEDS} seeds or more beside an N = 512 one yet.\n"
        );
    } else {
        let mut big = Vec::new();
        for chunk in size.chunks(3) {
            let r0 = &chunk[0];
            let parts: Vec<String> = chunk
                .iter()
                .map(|r| {
                    if bias_matters(r.diff.0, r.diff.1, r.one_run_rel) {
                        big.push(format!(
                            "{} at φ = {}, γ̇ = {:e}: {}",
                            QUANT[r.q],
                            r.phi,
                            r.gdot,
                            pct(r.diff)
                        ));
                    }
                    format!("{} {}", QUANT[r.q], pct(r.diff))
                })
                .collect();
            let _ = writeln!(
                t,
                "- φ = {}, γ̇ = {:e}, Δt = {}: N = {} vs 512: {} (seeds {}/{})",
                r0.phi,
                r0.gdot,
                r0.dt,
                r0.n,
                parts.join(", "),
                r0.seeds.0,
                r0.seeds.1
            );
        }
        let _ = writeln!(t);
        if big.is_empty() {
            let _ = writeln!(
                t,
                "No size effect exceeds both twice its error and one N = 512 run's error.\n"
            );
        } else {
            let _ = writeln!(t, "Size effects that matter: {}.\n", big.join("; "));
        }
    }
    let _ = writeln!(t, "### Seed scatter against blocking error\n");
    let rows = ratio_summary(points);
    if rows.is_empty() {
        let _ = writeln!(t, "No point with {MIN_SEEDS} seeds or more yet.");
    } else {
        for r in &rows {
            let which = if r.gdot.is_nan() {
                "all rates".to_owned()
            } else {
                format!("γ̇ = {:e}", r.gdot)
            };
            let parts: Vec<String> = (0..3)
                .map(|q| {
                    format!(
                        "{} mean {:.2}, rms {:.2}, largest {:.2}",
                        QUANT[q], r.mean[q], r.rms[q], r.max[q]
                    )
                })
                .collect();
            let _ = writeln!(
                t,
                "- {which} ({} points (φ, Δt), {} seeds or more each): {}",
                r.points,
                r.min_seeds,
                parts.join("; ")
            );
        }
        let _ = writeln!(
            t,
            "\nThe rms ratio estimates √(true variance / blocking variance) of one run's mean. \
             With k seeds one point's scatter is itself uncertain by about 1/√(2(k − 1)) (50 % at 3 seeds, \
             27 % at 8): single ratios between 0.5 and 1.5 are no evidence either way; the mean over points is."
        );
    }
    t
}
