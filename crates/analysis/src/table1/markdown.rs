//! Table I in markdown, errors at the paper's digits.

use crate::fit::row::Estimate;

use super::{Param, Table1Row};

/// "0.84335 ± 0.00010", "5.0 ± 0.4": the error to one significant digit, two
/// when its leading digit is 1 (so rounding loses at most ~25 % of it), and the
/// value to the same decimal place — the paper's Table I convention. "—" when
/// missing, the bare value when the error is.
#[must_use]
pub fn format_estimate(e: Estimate) -> String {
    if !e.value.is_finite() {
        return "—".into();
    }
    if !(e.err.is_finite() && e.err > 0.0) {
        return format!("{}", e.value);
    }
    let mag = e.err.log10().floor();
    let lead = e.err / 10f64.powf(mag);
    let digits = (-(mag as i32) + i32::from(lead < 2.0)).clamp(0, 12);
    let d = digits as usize;
    format!("{:.d$} ± {:.d$}", e.value, e.err)
}

/// `value ± stat ± sys (sys)` with the digits of the smaller of the two
/// errors, or [`format_estimate`] where no systematic error was estimated.
#[must_use]
pub fn format_stat_sys(e: Estimate, sys: f64) -> String {
    if !(e.value.is_finite() && e.err.is_finite() && e.err > 0.0 && sys.is_finite() && sys > 0.0) {
        return format_estimate(e);
    }
    let small = e.err.min(sys);
    let mag = small.log10().floor();
    let lead = small / 10f64.powf(mag);
    let d = (-(mag as i32) + i32::from(lead < 2.0)).clamp(0, 12) as usize;
    format!("{:.d$} ± {:.d$} ± {:.d$} (sys)", e.value, e.err, sys)
}

/// The Markdown version of `table1.csv`: `value ± statistical ±
/// systematic (sys)` where a systematic error was estimated.
#[must_use]
pub fn to_markdown(rows: &[Table1Row]) -> String {
    let mut s = String::from("| source |");
    for p in Param::ALL {
        s.push_str(&format!(" {} |", p.label()));
    }
    s.push_str(" windows | status |\n|---|");
    for _ in Param::ALL {
        s.push_str("---|");
    }
    s.push_str("---|---|\n");
    for r in rows {
        s.push_str(&format!("| {} |", r.source));
        for p in Param::ALL {
            s.push_str(&format!(
                " {} |",
                format_stat_sys(r.get(p), r.sys[p as usize])
            ));
        }
        let status = if r.outcome.is_ok() {
            "ok".to_owned()
        } else {
            format!("{}: {}", r.outcome.status(), r.outcome.reason())
        };
        s.push_str(&format!(
            " {} | {} |\n",
            r.n_windows,
            status.replace('|', "/")
        ));
    }
    for r in rows {
        let w: Vec<String> = Param::ALL
            .iter()
            // Exactly the default (NO_WIDEN) is "not widened".
            .filter(|&&p| r.widen[p as usize].to_bits() != 1f64.to_bits())
            .map(|&p| format!("{} ×{:.2}", p.label(), r.widen[p as usize]))
            .collect();
        if !w.is_empty() {
            s.push_str(&format!(
                "\n{}: the total errors (statistical and systematic in quadrature, `_tot`) are widened by the factors a closure test measured: {}.\n",
                r.source,
                w.join(", ")
            ));
        }
    }
    s
}
