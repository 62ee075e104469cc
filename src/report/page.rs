//! `index.html` (self-contained: no network, images are files beside it) and
//! `report.md` (the same content for a code host), written from the figures
//! and tables. Deterministic: the only dates printed come from the store.

use std::fmt::Write as _;

use crate::analysis::paper::{self, Published};

use super::frame::{Frame, fmt_num, sig3};
use super::input::ReportInput;
use super::plot::Figure;
use super::verdict;

/// The paper's Table I, Bagnoldian row (and the Newtonian row it compares with).
pub const PAPER_TABLE1: [(&str, [Published; 7]); 2] = [
    ("paper: Bagnoldian (this model)", paper::BAGNOLDIAN),
    ("paper: Newtonian comparison (Table I)", paper::NEWTONIAN),
];
const T1_COLS: [&str; 7] = ["phiJ", "q", "inv_znu", "beta", "y", "omega_z", "omega_nu"];
const T1_HEAD: [&str; 7] = ["φ_{J}", "q", "1/zν", "β", "y = q zν", "ω/z", "ων"];

/// A plain table: header and rows of text.
struct Grid {
    head: Vec<String>,
    rows: Vec<Vec<String>>,
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Escaped text with the figures' `_{…}` / `^{…}` markup as HTML
/// `<sub>` / `<sup>` (captions and table cells read like the figures).
fn esc_math(s: &str) -> String {
    let mut out = String::new();
    for (tag, text) in super::plot::script_runs(&esc(s)) {
        match tag {
            Some(c) => {
                let tag = if c == '_' { "sub" } else { "sup" };
                let _ = write!(out, "<{tag}>{text}</{tag}>");
            }
            None => out.push_str(&text),
        }
    }
    out
}

/// [`esc_math`] with Markdown's `` `code` `` spans as `<code>`: the banner's
/// lines are written once for the Markdown report, the HTML page and the
/// terminal, and a literal backtick in a web page reads as a typo.
fn esc_prose(s: &str) -> String {
    let mut out = String::new();
    for (k, part) in esc_math(s).split('`').enumerate() {
        if k % 2 == 1 {
            let _ = write!(out, "<code>{part}</code>");
        } else {
            out.push_str(part);
        }
    }
    out
}

fn md_cell(s: &str) -> String {
    s.replace('|', "\\|")
}

impl Grid {
    fn html(&self) -> String {
        let mut s = String::from("<table>\n<thead><tr>");
        for h in &self.head {
            let _ = write!(s, "<th>{}</th>", esc_math(h));
        }
        s.push_str("</tr></thead>\n<tbody>\n");
        for r in &self.rows {
            s.push_str("<tr>");
            for c in r {
                let _ = write!(s, "<td>{}</td>", esc_math(c));
            }
            s.push_str("</tr>\n");
        }
        s.push_str("</tbody></table>\n");
        s
    }

    fn md(&self) -> String {
        let mut s = format!(
            "| {} |\n",
            self.head
                .iter()
                .map(|h| md_cell(&esc_math(h)))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        let _ = writeln!(s, "|{}", "---|".repeat(self.head.len()));
        for r in &self.rows {
            let _ = writeln!(
                s,
                "| {} |",
                r.iter()
                    .map(|c| md_cell(&esc_math(c)))
                    .collect::<Vec<_>>()
                    .join(" | ")
            );
        }
        s
    }
}

/// Table I: this run's rows (whatever the `table1` stage wrote) beside the
/// paper's.
fn table1(input: &ReportInput) -> (Grid, Option<String>) {
    let mut head = vec!["source".to_string()];
    head.extend(T1_HEAD.iter().map(|s| (*s).to_string()));
    head.push("status".into());
    head.push("reason".into());
    let mut rows = Vec::new();
    let mut note = None;
    let mut stage_sources: Vec<String> = Vec::new();
    match input.table("table1") {
        Some(t) if t.n_rows() > 0 => {
            let src = t
                .strs("source")
                .unwrap_or_else(|| vec!["this run".into(); t.n_rows()]);
            let status = t.strs("status");
            let reason = t.strs("reason");
            // The stage's own paper rows (hard-core, μ(γ̇) analyses) stay;
            // the published Table I rows are added below when it has none.
            stage_sources = src.iter().map(|s| s.to_lowercase()).collect();
            for (i, s) in src.iter().enumerate() {
                let mut r = vec![s.clone()];
                for c in T1_COLS {
                    r.push(cell_pm(t, i, c));
                }
                let st = status
                    .as_ref()
                    .and_then(|v| v.get(i).cloned())
                    .unwrap_or_default();
                // A table without `reason` carries it after the status' first ':'.
                let (st, why) = match reason.as_ref().and_then(|v| v.get(i).cloned()) {
                    Some(r) => (st, r),
                    None => match st.split_once(':') {
                        Some((a, b)) => (a.trim().to_string(), b.trim().to_string()),
                        None => (st, String::new()),
                    },
                };
                r.push(st);
                r.push(why);
                rows.push(r);
            }
        }
        Some(t) => {
            note = Some(
                t.reason()
                    .unwrap_or_else(|| "the table1 stage wrote no rows".into()),
            )
        }
        None => note = Some("the store has no table1 output for this campaign".into()),
    }
    for (name, vals) in PAPER_TABLE1 {
        // The stage writes the published rows itself (table1 2.0.0); an
        // older store's table lacks them, and only then are they added here.
        let kind = if name.contains("Bagnoldian") {
            "bagnoldian"
        } else {
            "newtonian"
        };
        if stage_sources
            .iter()
            .any(|s| s.contains("paper") && s.contains(kind))
        {
            continue;
        }
        let mut r = vec![name.to_string()];
        r.extend(vals.iter().map(|v| v.printed.to_string()));
        r.push("published".into());
        r.push(String::new());
        rows.push(r);
    }
    (Grid { head, rows }, note)
}

fn cell_pm(t: &Frame, i: usize, c: &str) -> String {
    let Some(v) = t
        .f64s(c)
        .and_then(|v| v.get(i).copied())
        .filter(|v| v.is_finite())
    else {
        return "—".into();
    };
    let sys = t
        .f64s(&format!("{c}_sys"))
        .and_then(|e| e.get(i).copied())
        .filter(|e| e.is_finite() && *e > 0.0);
    match t
        .f64s(&format!("{c}_err"))
        .and_then(|e| e.get(i).copied())
        .filter(|e| e.is_finite() && *e > 0.0)
    {
        Some(e) => match sys {
            Some(sys) => crate::analysis::table1::format_stat_sys(
                crate::analysis::fit::row::Estimate { value: v, err: e },
                sys,
            ),
            None => super::figures::plus_minus(v, e),
        },
        None => fmt_num(v),
    }
}

/// What Table I's errors mean, under the table.
const T1_NOTE: &str = "β = (2 − q)zν in the Bagnoldian rows and (1 − q)zν in the Newtonian one (the paper's Table I). \
Errors: the first is statistical — each fit's covariance error, scaled by √(χ²/dof) where that exceeds 1 (the PDG rule), \
and for the corrected-fit row the error of the mean over the windows combined, propagated from the points the windows \
share (so overlapping windows are not counted as independent); `(sys)` is systematic — the spread of the values over \
those windows beyond what their statistics alone would give, how much the answer moves with the window, which is what \
the paper's own errors judge; it is counted only where that excess is significant (more than two standard deviations of \
the spread statistics alone gives: a consistency check that passes adds no error), else it is 0. Comparisons use both in quadrature. A fit whose χ² has p < min_p_value (default 10⁻³) at its degrees of freedom is `poor_fit`: shown, never a result.";

/// The closure widening of Table I's total errors where the stage applied
/// one (`<p>_widen` ≠ 1), with what the closure test is.
fn widen_note(input: &ReportInput) -> Option<String> {
    let t = input.table("table1")?;
    let src = t.strs("source")?;
    let mut parts = Vec::new();
    for (i, s) in src.iter().enumerate() {
        let w: Vec<String> = crate::analysis::table1::Param::ALL
            .iter()
            .filter_map(|p| {
                let f = t.f64s(&format!("{}_widen", p.name()))?.get(i).copied()?;
                (f.is_finite() && f.to_bits() != 1f64.to_bits())
                    .then(|| format!("{} ×{f:.2}", p.label()))
            })
            .collect();
        if !w.is_empty() {
            parts.push(format!("{s}: {}", w.join(", ")));
        }
    }
    (!parts.is_empty()).then(|| {
        format!(
            "Total errors widened by a closure test ({}): synthetic campaigns of this design, drawn from a \
             known truth with the noise measured in the campaign's conditions and analysed by these stages \
             (`jamming closure`, `reports/closure/`), found the total errors to cover the truth at 1σ less \
             often than 68.3 %; each factor is the 68.3 % quantile of |pull| there. It widens, it does not \
             remove a bias.",
            parts.join("; ")
        )
    })
}

/// The consistency table: every quantity this run estimates twice, the
/// difference in combined σ.
fn consistency(input: &ReportInput) -> Option<Grid> {
    let t = input.table("consistency")?;
    let q = t.strs("quantity")?;
    let a_src = t.strs("a_source")?;
    let b_src = t.strs("b_source")?;
    let status = t.strs("status")?;
    let num = |c: &str, i: usize| {
        t.f64s(c)
            .and_then(|v| v.get(i).copied())
            .unwrap_or(f64::NAN)
    };
    let plus_minus = |v: f64, e: f64| {
        if !v.is_finite() {
            "—".to_owned()
        } else if e.is_finite() && e > 0.0 {
            super::figures::plus_minus(v, e)
        } else {
            fmt_num(v)
        }
    };
    let rows = (0..t.n_rows())
        .map(|i| {
            let ns = num("n_sigma", i);
            vec![
                q[i].clone(),
                format!("{}: {}", a_src[i], plus_minus(num("a", i), num("a_err", i))),
                format!("{}: {}", b_src[i], plus_minus(num("b", i), num("b_err", i))),
                if ns.is_finite() {
                    format!("{ns:.1}σ")
                } else {
                    "—".into()
                },
                status[i].clone(),
            ]
        })
        .collect();
    Some(Grid {
        head: ["quantity", "a", "b", "|a − b| in combined σ", "status"]
            .iter()
            .map(|s| (*s).to_owned())
            .collect(),
        rows,
    })
}

/// The stability audit in words: a count per verdict, every `stable` and
/// `drifting` sentence (the informative ones), and the full list of the
/// stage's `sentence` column (one per model × observable × parameter ×
/// x_max) for a collapsible block.
struct Stability {
    summary: Vec<String>,
    all: Vec<String>,
}

fn stability(input: &ReportInput) -> Stability {
    let one = |s: String| Stability {
        summary: vec![s],
        all: Vec::new(),
    };
    let Some(t) = input.table("stability") else {
        return one("No stability audit in the store for this campaign.".into());
    };
    if t.n_rows() == 0 {
        return one(t
            .reason()
            .unwrap_or_else(|| "The stability audit found no windows to audit.".into()));
    }
    let Some(sent) = t.strs("sentence") else {
        let names: Vec<String> = t.names().map(String::from).collect();
        let all = (0..t.n_rows())
            .map(|i| {
                names
                    .iter()
                    .filter_map(|n| Some(format!("{n} = {}", super::frame::cell(t.column(n)?, i))))
                    .collect::<Vec<_>>()
                    .join(", ")
            })
            .collect();
        return Stability {
            summary: vec!["The stability table has no `sentence` column; its rows:".into()],
            all,
        };
    };
    let verdict = t
        .strs("verdict")
        .unwrap_or_else(|| vec![String::new(); sent.len()]);
    let mut counts: std::collections::BTreeMap<&str, usize> = std::collections::BTreeMap::new();
    for v in &verdict {
        *counts.entry(v.as_str()).or_default() += 1;
    }
    let mut summary = vec![format!(
        "{} audits: {}.",
        sent.len(),
        counts
            .iter()
            .map(|(v, n)| format!("{n} {}", if v.is_empty() { "without verdict" } else { v }))
            .collect::<Vec<_>>()
            .join(", ")
    )];
    for want in ["stable", "drifting"] {
        summary.extend(
            sent.iter()
                .zip(&verdict)
                .filter(|(_, v)| v.as_str() == want)
                .map(|(s, v)| format!("[{v}] {s}")),
        );
    }
    let all = sent
        .iter()
        .zip(&verdict)
        .map(|(s, v)| {
            if v.is_empty() {
                s.clone()
            } else {
                format!("[{v}] {s}")
            }
        })
        .collect();
    Stability { summary, all }
}

/// The campaign as run: configured entries plus what the averages show.
fn campaign(input: &ReportInput) -> Grid {
    let mut rows: Vec<Vec<String>> = input
        .campaign
        .iter()
        .map(|(k, v)| vec![k.clone(), v.clone()])
        .collect();
    if let Some(a) = input.table("averages") {
        let distinct = |c: &str, desc: bool| -> Option<String> {
            let mut v = a.f64s(c)?;
            v.retain(|x| x.is_finite());
            v.sort_by(|x, y| if desc { y.total_cmp(x) } else { x.total_cmp(y) });
            v.dedup();
            Some(v.into_iter().map(fmt_num).collect::<Vec<_>>().join(", "))
        };
        let _ = a;
        if let Some(n) = distinct("N", false) {
            rows.push(vec!["N (in averages)".into(), n]);
        }
        if let Some(p) = distinct("phi", false) {
            rows.push(vec!["φ (in averages)".into(), p]);
        }
        if let Some(g) = distinct("gdot", true) {
            rows.push(vec!["γ̇ ladder (in averages)".into(), g]);
        }
        if let (Some(g), Some(s)) = (a.f64s("gdot"), a.f64s("strain")) {
            let mut per: Vec<(f64, f64, f64)> = Vec::new();
            for (g, s) in g.into_iter().zip(s) {
                match per.iter_mut().find(|e| super::style::same(e.0, g)) {
                    Some(e) => {
                        e.1 = e.1.min(s);
                        e.2 = e.2.max(s);
                    }
                    None => per.push((g, s, s)),
                }
            }
            per.sort_by(|a, b| b.0.total_cmp(&a.0));
            let txt = per
                .iter()
                .map(|(g, lo, hi)| {
                    if super::style::same(*lo, *hi) {
                        format!("γ̇ {}: {}", fmt_num(*g), sig3(*lo))
                    } else {
                        format!("γ̇ {}: {}–{}", fmt_num(*g), sig3(*lo), sig3(*hi))
                    }
                })
                .collect::<Vec<_>>()
                .join("; ");
            rows.push(vec!["total strain per γ̇ (in averages)".into(), txt]);
        }
        rows.push(vec!["state points".into(), a.n_rows().to_string()]);
    }
    Grid {
        head: vec!["".into(), "".into()],
        rows,
    }
}

/// UTC date of unix seconds (proleptic Gregorian; Howard Hinnant's
/// days-from-civil inverse), so no date crate is needed.
#[must_use]
pub fn utc(secs: u64) -> String {
    let days = i64::try_from(secs / 86_400).unwrap_or(0);
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02} UTC",
        rem / 3600,
        (rem % 3600) / 60,
        rem % 60
    )
}

fn provenance(input: &ReportInput) -> Grid {
    let head = [
        "stage",
        "table",
        "key",
        "stage version",
        "program",
        "wall time",
        "threads",
        "written",
    ];
    let mut recs = input.provenance.clone();
    recs.sort_by(|a, b| (&a.stage, &a.table, &a.key).cmp(&(&b.stage, &b.table, &b.key)));
    let rows = recs
        .iter()
        .map(|r| {
            vec![
                r.stage.clone(),
                r.table.clone(),
                r.key.clone(),
                r.stage_version.clone(),
                r.program_version.clone(),
                format!("{:.2} s", r.wall_s),
                r.threads.to_string(),
                if r.created_at == 0 {
                    String::new()
                } else {
                    utc(r.created_at)
                },
            ]
        })
        .collect();
    Grid {
        head: head.iter().map(|s| (*s).to_string()).collect(),
        rows,
    }
}

/// Total wall time per stage (summed over its runs; a stage's tables share
/// one run, so each key counts once).
fn wall_per_stage(input: &ReportInput) -> Grid {
    let mut per: std::collections::BTreeMap<String, (std::collections::BTreeSet<String>, f64)> =
        Default::default();
    for r in &input.provenance {
        let e = per.entry(r.stage.clone()).or_default();
        if e.0.insert(r.key.clone()) {
            e.1 += r.wall_s;
        }
    }
    Grid {
        head: vec!["stage".into(), "runs".into(), "wall time".into()],
        rows: per
            .into_iter()
            .map(|(s, (k, w))| vec![s, k.len().to_string(), format!("{w:.2} s")])
            .collect(),
    }
}

/// Table files the report links to: `tables/<name>.csv` and `.md`.
fn table_links(input: &ReportInput) -> Vec<String> {
    input.exports.keys().cloned().collect()
}

/// The banner: what this run is, how it departs from the paper, and one
/// verdict per analysis (the same lines `jamming run` prints at its end).
fn banner_html(input: &ReportInput) -> String {
    let mut s = String::from("<section id=\"banner\">\n<h2>What this run is</h2>\n");
    for l in verdict::campaign(input) {
        let _ = writeln!(s, "<p>{}</p>", esc_prose(&l));
    }
    let dep = verdict::departures(input);
    if !dep.is_empty() {
        s.push_str("<p><b>Departures from the paper:</b></p>\n<ul>\n");
        for d in dep {
            let _ = writeln!(s, "<li>{}</li>", esc_prose(&d));
        }
        s.push_str("</ul>\n");
    }
    s.push_str("<p><b>Verdicts:</b></p>\n<ul id=\"verdicts\">\n");
    for v in verdict::verdicts(input) {
        let _ = writeln!(
            s,
            "<li><b>{}:</b> {}</li>",
            esc_prose(&v.analysis),
            esc_prose(&v.text)
        );
    }
    s.push_str("</ul>\n</section>\n");
    s
}

fn banner_md(input: &ReportInput) -> String {
    let mut s = String::from("## What this run is\n\n");
    for l in verdict::campaign(input) {
        let _ = writeln!(s, "{}\n", esc_math(&l));
    }
    let dep = verdict::departures(input);
    if !dep.is_empty() {
        s.push_str("**Departures from the paper:**\n\n");
        for d in dep {
            let _ = writeln!(s, "- {}", esc_math(&d));
        }
        s.push('\n');
    }
    s.push_str("**Verdicts:**\n\n");
    for v in verdict::verdicts(input) {
        let _ = writeln!(s, "- **{}:** {}", esc_math(&v.analysis), esc_math(&v.text));
    }
    s.push('\n');
    s
}

/// The HTML page.
#[must_use]
pub fn html(input: &ReportInput, figs: &[Figure]) -> String {
    let mut s = String::new();
    let title = "jamming — critical scaling of Bagnold rheology (Vågberg, Olsson &amp; Teitel, PRE 93, 052902, 2016)";
    let _ = write!(
        s,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>jamming report</title>\n<style>\n\
         body {{ font-family: sans-serif; max-width: 1100px; margin: 1em auto; padding: 0 1em; color: #111; }}\n\
         table {{ border-collapse: collapse; margin: 0.5em 0; font-size: 0.9em; }}\n\
         th, td {{ border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: left; }}\n\
         figure {{ margin: 1.5em 0; border-top: 1px solid #ddd; padding-top: 0.5em; }}\n\
         figure img {{ max-width: 100%; height: auto; }}\n\
         figcaption {{ font-size: 0.9em; }}\n code {{ font-size: 0.9em; }}\n\
         #banner {{ border: 2px solid #b60; background: #fff8ee; padding: 0.3em 1em; margin: 1em 0; }}\n\
         #banner h2 {{ margin: 0.3em 0; font-size: 1.2em; }}\n #banner ul {{ margin: 0.2em 0; }}\n</style>\n</head>\n<body>\n<h1>{title}</h1>\n"
    );
    let _ = writeln!(
        s,
        "<p>Written by jamming {} from the store, without recomputing anything.</p>",
        esc(&input.program_version)
    );
    s.push_str("<div id=\"img-status\" data-loaded=\"pending\"></div>\n");
    s.push_str(&banner_html(input));
    s.push_str("<nav><p>");
    for f in figs {
        let _ = write!(s, "<a href=\"#{0}\">{0}</a> ", esc(&f.name));
    }
    s.push_str("</p></nav>\n<h2 id=\"campaign\">Campaign</h2>\n");
    s.push_str(&campaign(input).html());

    s.push_str("<h2 id=\"table1\">Table I: critical parameters, this run beside the paper</h2>\n");
    let (t1, note) = table1(input);
    if let Some(n) = note {
        let _ = writeln!(s, "<p><em>This run: {}</em></p>", esc(&n));
    }
    s.push_str(&t1.html());
    let _ = writeln!(s, "<p>{}</p>", esc(T1_NOTE));
    if let Some(w) = widen_note(input) {
        let _ = writeln!(s, "<p>{}</p>", esc(&w));
    }
    if let Some(c) = consistency(input) {
        s.push_str("<h2 id=\"consistency\">Consistency: one quantity, two estimates</h2>\n");
        s.push_str(&c.html());
    }

    s.push_str("<h2 id=\"stability\">Stability of the fitted parameters as the window shrinks</h2>\n<ul>\n");
    let st = stability(input);
    for l in &st.summary {
        let _ = writeln!(s, "<li>{}</li>", esc(l));
    }
    s.push_str("</ul>\n");
    if !st.all.is_empty() {
        let _ = writeln!(
            s,
            "<details><summary>All {} audit sentences</summary>\n<ul>",
            st.all.len()
        );
        for l in &st.all {
            let _ = writeln!(s, "<li>{}</li>", esc(l));
        }
        s.push_str("</ul></details>\n");
    }
    s.push_str("<h2 id=\"figures\">Figures</h2>\n");
    for f in figs {
        let _ = write!(
            s,
            "<figure id=\"{n}\">\n<img src=\"figures/{n}.png\" alt=\"Fig. {n}\" width=\"{w}\" height=\"{h}\">\n\
             <figcaption><b>Fig. {n}.</b> {c} <a href=\"figures/{n}.svg\">[SVG]</a></figcaption>\n</figure>\n",
            n = esc(&f.name),
            w = f.size().0,
            h = f.size().1,
            c = esc_math(&f.caption)
        );
    }
    s.push_str("<h2 id=\"tables\">Tables</h2>\n<ul>\n");
    for t in table_links(input) {
        let _ = writeln!(
            s,
            "<li><a href=\"tables/{0}.csv\">{0}.csv</a> (<a href=\"tables/{0}.md\">md</a>)</li>",
            esc(&t)
        );
    }
    s.push_str("</ul>\n<h2 id=\"provenance\">Provenance</h2>\n");
    let _ = writeln!(
        s,
        "<p>Program version: {}.</p>",
        esc(&input.program_version)
    );
    s.push_str(&wall_per_stage(input).html());
    let prov = provenance(input);
    let _ = writeln!(
        s,
        "<details><summary>Every stored output read ({} files: stage, key, versions, wall time)</summary>",
        prov.rows.len()
    );
    s.push_str(&prov.html());
    s.push_str("</details>\n");
    // Lets a headless browser (tests/report.rs) read back how many images
    // actually decoded: it dumps the DOM after the load event.
    s.push_str(
        "<script>\nwindow.addEventListener('load', function () {\n  var imgs = document.images, ok = 0;\n  \
         for (var i = 0; i < imgs.length; i++) { if (imgs[i].complete && imgs[i].naturalWidth > 0) ok++; }\n  \
         var d = document.getElementById('img-status');\n  d.setAttribute('data-loaded', String(ok));\n  \
         d.setAttribute('data-total', String(imgs.length));\n  d.textContent = ok + ' of ' + imgs.length + ' figures loaded';\n});\n</script>\n",
    );
    s.push_str("</body>\n</html>\n");
    s
}

/// The Markdown page, same content.
#[must_use]
pub fn markdown(input: &ReportInput, figs: &[Figure]) -> String {
    let mut s = String::from("# jamming — critical scaling of Bagnold rheology\n\n");
    let _ = writeln!(
        s,
        "Reproduction of Vågberg, Olsson & Teitel, PRE 93, 052902 (2016). Written by jamming {} from the store, without \
         recomputing anything. Open `index.html` for the same content in a browser.\n",
        input.program_version
    );
    s.push_str(&banner_md(input));
    s.push_str("## Campaign\n\n");
    let c = campaign(input);
    s.push_str("| | |\n|---|---|\n");
    for r in &c.rows {
        let _ = writeln!(s, "| {} | {} |", md_cell(&r[0]), md_cell(&r[1]));
    }
    s.push_str("\n## Table I: critical parameters, this run beside the paper\n\n");
    let (t1, note) = table1(input);
    if let Some(n) = note {
        let _ = writeln!(s, "*This run: {n}*\n");
    }
    s.push_str(&t1.md());
    let _ = writeln!(s, "\n{T1_NOTE}");
    if let Some(w) = widen_note(input) {
        let _ = writeln!(s, "\n{w}");
    }
    if let Some(c) = consistency(input) {
        s.push_str("\n## Consistency: one quantity, two estimates\n\n");
        s.push_str(&c.md());
    }
    s.push_str("\n## Stability of the fitted parameters as the window shrinks\n\n");
    let st = stability(input);
    for l in &st.summary {
        let _ = writeln!(s, "- {l}");
    }
    if !st.all.is_empty() {
        let _ = writeln!(
            s,
            "\n<details><summary>All {} audit sentences</summary>\n",
            st.all.len()
        );
        for l in &st.all {
            let _ = writeln!(s, "- {l}");
        }
        s.push_str("\n</details>\n");
    }
    s.push_str("\n## Figures\n\n");
    for f in figs {
        let _ = writeln!(
            s,
            "### Fig. {0}\n\n![Fig. {0}](figures/{0}.svg)\n\n{1} ([PNG](figures/{0}.png))\n",
            f.name,
            esc_math(&f.caption)
        );
    }
    s.push_str("## Tables\n\n");
    for t in table_links(input) {
        let _ = writeln!(s, "- [{t}.csv](tables/{t}.csv) ([md](tables/{t}.md))");
    }
    s.push_str("\n## Provenance\n\n");
    let _ = writeln!(s, "Program version: {}.\n", input.program_version);
    s.push_str(&wall_per_stage(input).md());
    s.push('\n');
    let prov = provenance(input);
    let _ = writeln!(
        s,
        "<details><summary>Every stored output read ({} files)</summary>\n",
        prov.rows.len()
    );
    s.push_str(&prov.md());
    s.push_str("\n</details>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_dates() {
        assert_eq!(utc(0), "1970-01-01 00:00:00 UTC");
        assert_eq!(utc(951_782_400), "2000-02-29 00:00:00 UTC");
        assert_eq!(utc(1_796_083_200 + 3661), "2026-12-01 01:01:01 UTC");
    }

    fn input_with_widen(beta: f64) -> ReportInput {
        use super::super::frame::{Column, Frame};
        let mut f = Frame::new();
        f.push(
            "source",
            Column::Str(vec!["this run (corrected fits)".into()]),
        );
        f.push("beta_widen", Column::F64(vec![beta]));
        f.push("q_widen", Column::F64(vec![1.0]));
        let mut input = ReportInput::default();
        input.tables.insert("table1".into(), f);
        input
    }

    #[test]
    fn a_widened_total_error_is_said_with_its_factor() {
        let w = widen_note(&input_with_widen(1.06)).expect("note");
        assert!(w.contains("β ×1.06") && !w.contains("q ×"), "{w}");
        // The deliberately wrong input: no widening, no note.
        assert!(widen_note(&input_with_widen(1.0)).is_none());
    }

    #[test]
    fn escapes_html() {
        assert_eq!(esc("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
        assert_eq!(md_cell("a|b"), "a\\|b");
    }
}
