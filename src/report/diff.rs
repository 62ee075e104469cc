//! Two campaigns side by side (`jamming diff`): their configured campaign
//! and stage settings (only what differs), Table I with each parameter's
//! difference in combined errors, and the stability audit's verdicts.
//!
//! Pure: it reads two [`ReportInput`]s (what the report reads from a store)
//! and returns text.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

use super::frame::{Frame, fmt_num};
use super::input::ReportInput;

/// One side of the comparison: a name for the columns, what the report
/// would read for it, and its stage settings flattened by [`flatten`].
pub struct Side<'a> {
    pub name: &'a str,
    pub input: &'a ReportInput,
    pub settings: &'a BTreeMap<String, String>,
}

/// A stage's canonical parameters (the JSON its key hashes) flattened to
/// `prefix.field.subfield` → value text, so two campaigns' settings are
/// compared field by field, nested tables included.
pub fn flatten(prefix: &str, v: &serde_json::Value, out: &mut BTreeMap<String, String>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                flatten(&format!("{prefix}.{k}"), x, out);
            }
        }
        serde_json::Value::Array(a) if a.iter().all(|x| !x.is_object()) => {
            let items: Vec<String> = a.iter().map(scalar).collect();
            out.insert(prefix.to_string(), items.join(", "));
        }
        serde_json::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                flatten(&format!("{prefix}[{i}]"), x, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), scalar(other));
        }
    }
}

fn scalar(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Number(n) => n.as_f64().map_or_else(|| n.to_string(), fmt_num),
        serde_json::Value::String(s) => s.clone(),
        serde_json::Value::Array(a) => a.iter().map(scalar).collect::<Vec<_>>().join(", "),
        other => other.to_string(),
    }
}

/// Table I's parameters, in its column order.
const PARAMS: [&str; 7] = ["phiJ", "q", "inv_znu", "beta", "y", "omega_z", "omega_nu"];

/// The whole comparison as text.
#[must_use]
pub fn diff(a: &Side<'_>, b: &Side<'_>) -> String {
    let mut out = String::new();
    let campaign =
        |s: &Side<'_>| -> BTreeMap<String, String> { s.input.campaign.iter().cloned().collect() };
    section(
        &mut out,
        "campaign",
        a.name,
        b.name,
        &campaign(a),
        &campaign(b),
    );
    section(&mut out, "settings", a.name, b.name, a.settings, b.settings);
    table1(&mut out, a, b);
    audit(&mut out, a, b);
    out
}

/// Rows of `key → value` that differ (or exist on one side only), with a
/// count of the equal ones.
fn section(
    out: &mut String,
    title: &str,
    an: &str,
    bn: &str,
    a: &BTreeMap<String, String>,
    b: &BTreeMap<String, String>,
) {
    let keys: BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    let differing: Vec<(&String, &str, &str)> = keys
        .iter()
        .map(|k| {
            (
                *k,
                a.get(*k).map_or("—", String::as_str),
                b.get(*k).map_or("—", String::as_str),
            )
        })
        .filter(|(_, x, y)| x != y)
        .collect();
    let _ = writeln!(
        out,
        "## {title}: {} of {} differ\n",
        differing.len(),
        keys.len()
    );
    if differing.is_empty() {
        return;
    }
    let w = differing
        .iter()
        .map(|d| d.0.chars().count())
        .max()
        .unwrap_or(0);
    let wa = differing
        .iter()
        .map(|d| d.1.chars().count())
        .chain([an.chars().count()])
        .max()
        .unwrap_or(0)
        .min(60);
    let _ = writeln!(out, "{:<w$}  {:<wa$}  {bn}", "", an);
    for (k, x, y) in differing {
        let _ = writeln!(out, "{k:<w$}  {:<wa$}  {y}", clip(x, 60));
    }
    out.push('\n');
}

fn clip(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        format!("{}…", s.chars().take(n - 1).collect::<String>())
    }
}

/// One Table I cell: value ± total error, the status beside it when the
/// row is not `ok` (a provisional or poor value is never shown plain).
fn cell(f: &Frame, row: usize, param: &str) -> (f64, f64, String) {
    let get = |c: &str| {
        f.f64s(c)
            .and_then(|v| v.get(row).copied())
            .unwrap_or(f64::NAN)
    };
    let (v, e) = (get(param), get(&format!("{param}_tot")));
    let status = f
        .strs("status")
        .and_then(|s| s.get(row).cloned())
        .unwrap_or_default();
    let text = if v.is_finite() {
        let mark = if status == "ok" || status.is_empty() {
            String::new()
        } else {
            format!(" [{status}]")
        };
        format!("{} ± {}{mark}", fmt_num(v), fmt_num(e))
    } else {
        "—".to_string()
    };
    (v, e, text)
}

fn table1(out: &mut String, a: &Side<'_>, b: &Side<'_>) {
    let (Some(fa), Some(fb)) = (a.input.tables.get("table1"), b.input.tables.get("table1")) else {
        let which: Vec<&str> = [a, b]
            .iter()
            .filter(|s| !s.input.tables.contains_key("table1"))
            .map(|s| s.name)
            .collect();
        let _ = writeln!(
            out,
            "## Table I: not computed for {} (run that campaign first)\n",
            which.join(" and ")
        );
        return;
    };
    let rows = |f: &Frame| -> Vec<String> { f.strs("row").unwrap_or_default() };
    let (ra, rb) = (rows(fa), rows(fb));
    // This run's rows only: the paper's rows are the same on both sides.
    let ours: Vec<&String> = ra
        .iter()
        .filter(|r| !r.starts_with("paper") && rb.contains(r))
        .collect();
    let _ = writeln!(
        out,
        "## Table I (value ± total error; Δ = (a − b)/√(σa² + σb²))\n"
    );
    let _ = writeln!(
        out,
        "{:<22} {:<9} {:<36} {:<36} Δ",
        "row", "param", a.name, b.name
    );
    for r in ours {
        let (ia, ib) = (
            ra.iter().position(|x| x == r).unwrap_or(0),
            rb.iter().position(|x| x == r).unwrap_or(0),
        );
        for p in PARAMS {
            let (va, ea, ta) = cell(fa, ia, p);
            let (vb, eb, tb) = cell(fb, ib, p);
            if !va.is_finite() && !vb.is_finite() {
                continue;
            }
            let z = (va - vb) / ea.hypot(eb);
            let zs = if z.is_finite() {
                format!("{z:+.1}σ")
            } else {
                "—".into()
            };
            let _ = writeln!(out, "{r:<22} {p:<9} {ta:<36} {tb:<36} {zs}");
        }
    }
    out.push('\n');
}

fn audit(out: &mut String, a: &Side<'_>, b: &Side<'_>) {
    let (Some(fa), Some(fb)) = (
        a.input.tables.get("stability"),
        b.input.tables.get("stability"),
    ) else {
        let _ = writeln!(out, "## audit: not computed on both sides\n");
        return;
    };
    // (model, observable, parameter, x_max) → "verdict mean ± err".
    let by_key = |f: &Frame| -> BTreeMap<String, String> {
        let s = |c: &str| f.strs(c).unwrap_or_default();
        let x = |c: &str| f.f64s(c).unwrap_or_default();
        let (m, o, p, v) = (s("model"), s("observable"), s("parameter"), s("verdict"));
        let (xm, mean, err) = (x("x_max"), x("mean"), x("mean_err"));
        (0..f.n_rows())
            .map(|i| {
                let key = format!(
                    "{} {} {} x_max={}",
                    m.get(i).map_or("", String::as_str),
                    o.get(i).map_or("", String::as_str),
                    p.get(i).map_or("", String::as_str),
                    xm.get(i).map_or(String::new(), |v| fmt_num(*v)),
                );
                let val = match (mean.get(i), err.get(i)) {
                    (Some(mu), Some(e)) if mu.is_finite() => {
                        format!(" {} ± {}", fmt_num(*mu), fmt_num(*e))
                    }
                    _ => String::new(),
                };
                (key, format!("{}{val}", v.get(i).map_or("", String::as_str)))
            })
            .collect()
    };
    let (ka, kb) = (by_key(fa), by_key(fb));
    let keys: BTreeSet<&String> = ka.keys().chain(kb.keys()).collect();
    let same = keys
        .iter()
        .filter(|k| {
            ka.get(**k).map(|v| v.split(' ').next()) == kb.get(**k).map(|v| v.split(' ').next())
        })
        .count();
    let _ = writeln!(
        out,
        "## audit (stability of each parameter as the window shrinks): verdicts agree in {same} of {}\n",
        keys.len()
    );
    let _ = writeln!(out, "{:<40} {:<34} {}", "", a.name, b.name);
    for k in keys {
        let _ = writeln!(
            out,
            "{k:<40} {:<34} {}",
            ka.get(k).map_or("—", String::as_str),
            kb.get(k).map_or("—", String::as_str)
        );
    }
    out.push('\n');
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::Table;

    fn settings(dt: f64) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        let v = serde_json::json!({"dt": dt, "fits": {"phi_min": 0.82, "x_max": [0.3, 0.6]}});
        flatten("model", &v, &mut m);
        m
    }

    fn input(phi_j: f64, err: f64, status: &str) -> ReportInput {
        let mut i = ReportInput::default();
        let t = Table::new("table1")
            .with_str(
                "row",
                "",
                "",
                vec!["corrected".into(), "paper_bagnoldian".into()],
            )
            .and_then(|t| t.with_f64("phiJ", "1", "", vec![phi_j, 0.84335]))
            .and_then(|t| t.with_f64("phiJ_tot", "1", "", vec![err, 1e-4]))
            .and_then(|t| t.with_str("status", "", "", vec![status.into(), "ok".into()]))
            .expect("table");
        i.add_table(&t, None);
        i
    }

    #[test]
    fn differences_only_and_table_one_in_combined_sigma() {
        let (a, b) = (
            input(0.8440, 0.0003, "ok"),
            input(0.8430, 0.0004, "provisional"),
        );
        let (sa, sb) = (settings(0.1), settings(0.05));
        let side = |name, input, settings| Side {
            name,
            input,
            settings,
        };
        let text = diff(&side("A", &a, &sa), &side("B", &b, &sb));
        // One setting of three (nested ones by field) differs; the equal
        // ones are not listed.
        assert!(text.contains("## settings: 1 of 3 differ"), "{text}");
        assert!(text.contains("model.dt "), "{text}");
        assert!(!text.contains("model.fits.phi_min"), "{text}");
        assert_eq!(
            sa.get("model.fits.x_max").map(String::as_str),
            Some("0.3, 0.6")
        );
        // Δ = 0.001 / 0.0005 = +2.0σ; B's provisional value is marked.
        let line = text
            .lines()
            .find(|l| l.starts_with("corrected"))
            .expect("row");
        assert!(line.ends_with("+2.0σ"), "{line}");
        assert!(line.contains("[provisional]"), "{line}");
        // The paper's rows are not compared with themselves.
        assert!(!text.contains("paper_bagnoldian  "), "{text}");
        // A side without Table I says so instead of comparing.
        let none = ReportInput::default();
        let text = diff(&side("A", &a, &sa), &side("C", &none, &sa));
        assert!(text.contains("Table I: not computed for C"), "{text}");
    }
}
