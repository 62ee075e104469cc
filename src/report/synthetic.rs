//! Synthetic stage tables with the contract column names, for the report's tests
//! (and for looking at the figures before a campaign has run). The averages
//! follow a known scaling form, so the collapse figure must collapse.

use super::frame::{Column, Frame};
use super::input::{ReportInput, StageRecord};

/// Truth used by [`campaign`]: φ_J, q, 1/zν.
pub const TRUTH: (f64, f64, f64) = (0.8434, 0.38, 0.32);
/// The γ̇ ladder of the synthetic campaign.
pub const GDOTS: [f64; 7] = [1e-4, 5e-5, 2e-5, 1e-5, 5e-6, 2e-6, 1e-6];
const XMAX: [f64; 4] = [0.15, 0.2, 0.3, 0.4];

fn f1(x: f64) -> f64 {
    (0.5 + 2.5 * x - 0.3 * x * x).exp()
}

fn f64c(v: Vec<f64>) -> Column {
    Column::F64(v)
}

fn strc(v: Vec<&str>) -> Column {
    Column::Str(v.into_iter().map(String::from).collect())
}

/// The averages of a campaign whose p and σ obey p = γ̇^q f1(x) exactly
/// (1 % errors), plus a finite-size ladder at φ = 0.8433.
#[must_use]
pub fn averages() -> Frame {
    let (pj, q, z) = TRUTH;
    let mut rows: Vec<[f64; 4]> = Vec::new(); // phi, gdot, N, strain
    for k in 0..11 {
        let phi = 0.834 + 0.002 * f64::from(k);
        for &g in &GDOTS {
            rows.push([phi, g, 1024.0, if g >= 1e-5 { 20.0 } else { 5.0 }]);
        }
    }
    for n in [64.0, 256.0] {
        for &g in &GDOTS {
            rows.push([0.8433, g, n, 10.0]);
        }
    }
    let mut c: [Vec<f64>; 12] = Default::default();
    for r in &rows {
        let (phi, g, n) = (r[0], r[1], r[2]);
        let x = (phi - pj) / g.powf(z);
        // Small systems plateau at small γ̇ (the correlation length reaches L).
        let floor = if n < 1000.0 { 2e-3 * (64.0 / n) } else { 0.0 };
        let p = g.powf(q) * f1(x) + floor;
        let s = p * (0.1 + 0.02 * x.tanh());
        for (i, v) in [
            phi,
            g,
            n,
            p,
            0.01 * p,
            s,
            0.01 * s,
            s / p,
            0.014 * s / p,
            p / (g * g),
            0.01 * p / (g * g),
            r[3],
        ]
        .into_iter()
        .enumerate()
        {
            c[i].push(v);
        }
    }
    let [phi, gdot, n, p, pe, s, se, mu, mue, bp, bpe, strain] = c;
    let bs: Vec<f64> = s.iter().zip(&gdot).map(|(s, g)| s / (g * g)).collect();
    let bse: Vec<f64> = bs.iter().map(|b| 0.01 * b).collect();
    let n_u: Vec<u64> = n.iter().map(|&v| v as u64).collect();
    let samples = vec![800u64; phi.len()];
    // The steadiness columns: the smallest γ̇ at the lowest φ failed the drift
    // test (drawn hollow); `drift` is |drift|/error of the worse half.
    let steady: Vec<bool> = phi
        .iter()
        .zip(&gdot)
        .map(|(&f, &g)| !((f - 0.834).abs() < 1e-9 && (g - 1e-6).abs() < 1e-12))
        .collect();
    let drift: Vec<f64> = steady.iter().map(|&s| if s { 0.7 } else { 4.2 }).collect();
    Frame::new()
        .with("phi", f64c(phi))
        .with("gdot", f64c(gdot))
        .with("N", Column::U64(n_u))
        .with("p", f64c(p))
        .with("p_err", f64c(pe))
        .with("sigma", f64c(s))
        .with("sigma_err", f64c(se))
        .with("mu", f64c(mu))
        .with("mu_err", f64c(mue))
        .with("Bp", f64c(bp))
        .with("Bp_err", f64c(bpe))
        .with("Bs", f64c(bs))
        .with("Bs_err", f64c(bse))
        .with("strain", f64c(strain))
        .with("samples", Column::U64(samples))
        .with("steady", Column::Bool(steady))
        .with("drift", f64c(drift))
}

/// A window-scan table (plain, corrected or logcorr) whose parameters drift
/// with γ̇_max like the paper's plain fits.
fn windows(kind: &str) -> Frame {
    let variants: Vec<&str> = if kind == "logcorr" {
        vec!["free", "OH-fixed", "DeGiuli-fixed"]
    } else {
        vec![""]
    };
    let mut cols: std::collections::BTreeMap<&str, Vec<f64>> = Default::default();
    let (mut obs, mut var, mut conv) = (Vec::new(), Vec::new(), Vec::new());
    let (mut verdict, mut reason) = (Vec::new(), Vec::new());
    for v in &variants {
        for o in ["p", "sigma"] {
            for &g in &GDOTS[..6] {
                for (j, &xm) in XMAX.iter().enumerate() {
                    // Drift as γ̇_max grows from 5e-6, where the window agrees
                    // with the truth the averages were built from.
                    let d = (g / 5e-6).log10();
                    let os = if o == "p" { 1.0 } else { -1.0 };
                    let jf = j as f64;
                    let (phi_j, q, z) =
                        (TRUTH.0 - 0.0001 * d, TRUTH.1 + 0.02 * d, TRUTH.2 + 0.01 * d);
                    let vals: [(&str, f64); 11] = [
                        ("gdot_max", g),
                        ("x_max", xm),
                        ("n_points", 60.0 - 8.0 * d + 5.0 * jf),
                        (
                            "chi2_dof",
                            1.0 + 3.0 * (g / 1e-4).sqrt() + 0.2 * jf + 0.3 * os,
                        ),
                        ("phiJ", phi_j),
                        ("q", q),
                        ("inv_znu", z),
                        ("omega_z", 0.35 + 0.02 * os),
                        ("c1", 0.1 * d * os),
                        ("c2", -0.05 * d),
                        ("a0", if o == "p" { 0.5 } else { 0.5 + 0.1f64.ln() }),
                    ];
                    for (k, val) in vals {
                        cols.entry(k).or_default().push(val);
                        if !matches!(k, "gdot_max" | "x_max" | "n_points" | "chi2_dof" | "a0") {
                            let rel = if k == "phiJ" { 2e-4 } else { 0.03 };
                            cols.entry(err_name(k))
                                .or_default()
                                .push(rel * val.abs() * (1.0 + d.abs() / 3.0));
                        }
                    }
                    let a1 = if o == "p" { 2.5 } else { 2.7 };
                    for (k, val) in [
                        ("a1", a1),
                        ("a2", -0.3),
                        ("a3", 0.0),
                        ("a4", 0.0),
                        ("a5", 0.0),
                    ] {
                        cols.entry(k).or_default().push(val);
                    }
                    let b = (2.0 - q) / z;
                    let y = q / z;
                    cols.entry("beta").or_default().push(b);
                    cols.entry("beta_err").or_default().push(0.04 * b);
                    cols.entry("y").or_default().push(y);
                    cols.entry("y_err").or_default().push(0.03 * y);
                    cols.entry("omega_nu")
                        .or_default()
                        .push((0.35 + 0.02 * os) / z);
                    cols.entry("omega_nu_err").or_default().push(0.1);
                    obs.push(o);
                    var.push(*v);
                    // One window per observable fails, as real scans do;
                    // one is implausible and one not self-consistent
                    // (the fit verdicts the report must draw).
                    let c = !(j == 3 && g == GDOTS[5]);
                    conv.push(c);
                    let (v, r) = if !c {
                        ("not_converged", "the minimiser hit its iteration limit")
                    } else if j == 1 && g == GDOTS[2] {
                        ("implausible", "φ_J outside the data's φ range")
                    } else if j == 2 && g == GDOTS[0] {
                        ("not_self_consistent", "the window selection cycled")
                    } else {
                        ("ok", "")
                    };
                    verdict.push(v);
                    reason.push(r);
                }
            }
        }
    }
    let mut f = Frame::new();
    if kind == "logcorr" {
        f.push("variant", strc(var));
    }
    f.push("observable", strc(obs));
    let order = [
        "gdot_max",
        "x_max",
        "n_points",
        "chi2_dof",
        "phiJ",
        "phiJ_err",
        "q",
        "q_err",
        "inv_znu",
        "inv_znu_err",
        "beta",
        "beta_err",
        "y",
        "y_err",
    ];
    for k in order {
        f.push(k, f64c(cols[k].clone()));
    }
    f.push("converged", Column::Bool(conv));
    f.push("verdict", strc(verdict));
    f.push("verdict_reason", strc(reason));
    let extra: &[&str] = match kind {
        "corrected" => &[
            "omega_z",
            "omega_z_err",
            "omega_nu",
            "omega_nu_err",
            "a0",
            "a1",
            "a2",
            "a3",
            "a4",
        ],
        "logcorr" => &["c1", "c1_err", "c2", "c2_err"],
        _ => &["a0", "a1", "a2", "a3", "a4", "a5"],
    };
    for k in extra {
        f.push(k, f64c(cols[k].clone()));
    }
    f
}

fn err_name(k: &str) -> &'static str {
    match k {
        "phiJ" => "phiJ_err",
        "q" => "q_err",
        "inv_znu" => "inv_znu_err",
        "omega_z" => "omega_z_err",
        "c1" => "c1_err",
        _ => "c2_err",
    }
}

/// A full synthetic campaign: every table the report reads.
#[must_use]
pub fn campaign() -> ReportInput {
    let mut r = ReportInput {
        program_version: "0.0.0-test".into(),
        ..ReportInput::default()
    };
    r.campaign.push(("preset".into(), "synthetic".into()));
    for (k, v) in [
        ("fits_plain.phi_min", "0.82"),
        ("fits_plain.phi_max", "0.86"),
        ("hardcore.i_max", "0.1"),
    ] {
        r.settings.insert(k.into(), v.into());
    }
    r.tables.insert("averages".into(), averages());
    r.tables.insert("fits_plain".into(), windows("plain"));
    r.tables
        .insert("fits_corrected".into(), windows("corrected"));
    r.tables.insert("logcorr".into(), windows("logcorr"));
    let (pj, _, _) = TRUTH;
    // Hard-core points: below φ_J at the smallest γ̇.
    // The last is off the B_p plateau (`hardcore` = false).
    let phis = [0.834, 0.836, 0.838, 0.840, 0.842];
    let i: Vec<f64> = phis
        .iter()
        .map(|f: &f64| 0.05 * (pj - f).powf(1.0 / 0.5))
        .collect();
    let mu: Vec<f64> = phis.iter().map(|f: &f64| 0.1 + 0.8 * (pj - f)).collect();
    r.tables.insert(
        "hardcore_points".into(),
        Frame::new()
            .with("phi", f64c(phis.to_vec()))
            .with("gdot", f64c(vec![1e-6; 5]))
            .with("i", f64c(i.clone()))
            .with("i_err", f64c(i.iter().map(|v| 0.01 * v).collect()))
            .with("mu", f64c(mu.clone()))
            .with("mu_err", f64c(vec![0.002; 5]))
            .with(
                "hardcore",
                Column::Bool(vec![true, true, true, true, false]),
            )
            .with(
                "selected",
                Column::Bool(vec![true, true, true, true, false]),
            )
            .with(
                "reason",
                strc(vec![
                    "",
                    "",
                    "",
                    "",
                    "B_p still falls with γ̇ at the lowest rates",
                ]),
            ),
    );
    r.tables.insert(
        "hardcore".into(),
        Frame::new()
            .with("quantity", strc(vec!["I", "mu"]))
            .with("phiJ", f64c(vec![pj, pj]))
            .with("phiJ_err", f64c(vec![1e-4, 1e-4]))
            .with("exponent", f64c(vec![0.5, 1.0]))
            .with("exponent_err", f64c(vec![0.01, 0.1]))
            .with("n_points", Column::U64(vec![4, 4]))
            .with("amplitude", f64c(vec![0.05, 0.8]))
            .with("mu_j", f64c(vec![f64::NAN, 0.1])),
    );
    let g = GDOTS.to_vec();
    let mu_g: Vec<f64> = g.iter().map(|g| 0.09 + 0.5 * g.powf(0.35)).collect();
    r.tables.insert(
        "mu_at_phiJ".into(),
        Frame::new()
            .with("phi", f64c(vec![0.8434]))
            .with("h1", f64c(vec![0.09]))
            .with("h1_err", f64c(vec![0.002]))
            .with("h2", f64c(vec![0.5]))
            .with("h2_err", f64c(vec![0.05]))
            .with("omega_z", f64c(vec![0.35]))
            .with("omega_z_err", f64c(vec![0.02])),
    );
    r.tables.insert(
        "mu_at_phiJ_points".into(),
        Frame::new()
            .with("gdot", f64c(g))
            .with("mu", f64c(mu_g.clone()))
            .with("mu_err", f64c(mu_g.iter().map(|m| 0.01 * m).collect())),
    );
    let a = averages();
    let keep: Vec<usize> = a
        .f64s("phi")
        .unwrap_or_default()
        .iter()
        .enumerate()
        .filter(|(_, p)| (**p - 0.8433).abs() < 1e-9)
        .map(|(i, _)| i)
        .collect();
    let mut fs = Frame::new();
    for c in ["N", "phi", "gdot", "p", "p_err", "sigma", "sigma_err"] {
        let v = a.f64s(c).unwrap_or_default();
        fs.push(c, f64c(keep.iter().map(|&i| v[i]).collect()));
    }
    r.tables.insert("finite_size".into(), fs);
    r.tables.insert(
        "table1".into(),
        Frame::new()
            .with(
                "source",
                strc(vec!["this run: corrected fits, stable windows"]),
            )
            .with("phiJ", f64c(vec![0.8434]))
            .with("phiJ_err", f64c(vec![0.0002]))
            .with("q", f64c(vec![0.38]))
            .with("q_err", f64c(vec![0.04]))
            .with("inv_znu", f64c(vec![0.32]))
            .with("inv_znu_err", f64c(vec![0.02]))
            .with("status", strc(vec!["provisional"]))
            .with("reason", strc(vec!["no window judged stable by the audit"])),
    );
    r.tables.insert(
        "stability".into(),
        Frame::new()
            .with("observable", strc(vec!["p", "sigma"]))
            .with("parameter", strc(vec!["beta", "beta"]))
            .with("verdict", strc(vec!["drifting", "stable"]))
            .with(
                "sentence",
                strc(vec![
                    "β from p (plain, x_max = 0.4): drifting by 4.1σ over the four smallest windows.",
                    "β from σ (corrected, x_max = 0.3): stable at 5.0 ± 0.4 over the four smallest windows.",
                ]),
            ),
    );
    for (name, _) in r.tables.clone() {
        r.provenance.push(StageRecord {
            stage: name.clone(),
            table: name.clone(),
            key: format!("{:0>64}", name.len()),
            stage_version: "1".into(),
            program_version: "0.0.0-test".into(),
            wall_s: 1.5,
            threads: 2,
            created_at: 1_796_083_200,
            content_hash: String::new(),
        });
        r.exports.insert(
            name.clone(),
            (
                format!("synthetic,{name}\n"),
                format!("| synthetic | {name} |\n"),
            ),
        );
    }
    r
}
