//! Tick positions and the numbers written at them: powers of ten on log
//! axes, as many digits as the spacing needs on linear ones.

/// Ticks of a log axis spanning [lo, hi] in log10 space: (position, major,
/// label). Every m × 10^k (m = 1..9) is a tick; decades are labelled, and
/// on axes shorter than 2.2 decades also 2 and 5, shorter than 0.7 all
/// (plain decimals) or the even m (m×10ᵏ labels, which are wider).
pub(super) fn log_ticks(lo: f64, hi: f64) -> Vec<(f64, bool, Option<String>)> {
    let span = hi - lo;
    let mut out = Vec::new();
    if !(span.is_finite() && span > 0.0) {
        return out;
    }
    let (k0, k1) = (lo.floor() as i32, hi.ceil() as i32);
    // At most ~8 decade labels, minor ticks only on axes under 12 decades.
    let every = ((span / 8.0).ceil() as i32).max(1);
    // One style per axis: plain decimals when the whole axis lies in
    // [10⁻², 10³] (0.1, 0.2, 1, 2), else 10ᵏ and m×10ᵏ throughout.
    let plain_axis = lo >= -2.0 - 1e-9 && hi <= 3.0 + 1e-9;
    let fmt = |value: f64| if plain_axis { short(value) } else { sci(value) };
    for k in k0..=k1 {
        for m in 1..=9u8 {
            if m > 1 && span >= 12.0 {
                continue;
            }
            let v = f64::from(k) + f64::from(m).log10();
            if v < lo || v > hi {
                continue;
            }
            let value = f64::from(m) * 10f64.powi(k);
            let label = if m == 1 {
                (k.rem_euclid(every) == 0).then(|| fmt(value))
            } else if (span < 0.7 && (plain_axis || m % 2 == 0))
                || ((0.7..2.2).contains(&span) && (m == 2 || m == 5))
            {
                // Under 0.7 decades every mantissa would be labelled, but the
                // wide m×10ᵏ labels then overlap: even m only (2, 4, 6, 8).
                Some(fmt(value))
            } else {
                None
            };
            out.push((v, m == 1, label));
        }
    }
    out
}

/// Tick label for a log10-space value: powers of ten when the axis spans two
/// decades or more, plain numbers (two significant digits) otherwise.
pub(super) fn log_label(v: f64, span: f64) -> String {
    if span >= 2.0 {
        let k = v.round();
        if (v - k).abs() < 1e-6 {
            return pow10(k);
        }
        return String::new();
    }
    let x = 10f64.powf(v);
    let mag = x.log10().floor() as i32;
    let unit = 10f64.powi(mag - 1);
    let r = (x / unit).round() * unit;
    if (1e-2..=1e3).contains(&r) {
        short(r)
    } else {
        sci(r)
    }
}

fn pow10(k: f64) -> String {
    let k = k as i64;
    let sup: String = k
        .to_string()
        .chars()
        .map(|c| match c {
            '-' => '⁻',
            '0' => '⁰',
            '1' => '¹',
            '2' => '²',
            '3' => '³',
            '4' => '⁴',
            '5' => '⁵',
            '6' => '⁶',
            '7' => '⁷',
            '8' => '⁸',
            _ => '⁹',
        })
        .collect();
    format!("10{sup}")
}

/// A tick at rounding distance from zero (−1.1e-16 from summing steps) is 0.
fn snap(v: f64, span: f64) -> f64 {
    if v.abs() < 1e-9 * span.abs() { 0.0 } else { v }
}

/// Short tick label for a linear value: decimals in [10⁻³, 10⁴), else
/// `m×10ᵏ` (never `5e-5`), and a real minus sign.
fn short(v: f64) -> String {
    short_to(v, 4, 1)
}

/// A linear axis' tick label on an axis spanning `span`: [`short`], with as
/// many digits as the tick spacing needs. The mesh asks plotters for 6
/// labels, at steps of 1, 2 or 5 ×10ʲ no finer than a twentieth of the
/// span, so digits down to that place tell neighbours apart (a 2.5·10⁻⁷
/// axis at 10⁻⁶ has ticks 1.05 and 1.1 ×10⁻⁶, which two significant digits
/// both print as 1.1); trailing zeros are trimmed, so a label gains digits
/// only where its value has them.
pub(super) fn lin_label(v: f64, span: f64) -> String {
    let v = snap(v, span);
    #[allow(clippy::cast_possible_truncation)]
    let place = (span.abs() / 20.0).log10().floor() as i32;
    if !(place > -300 && place < 300) || v == 0.0 {
        return short(v);
    }
    #[allow(clippy::cast_possible_truncation)]
    let k = v.abs().log10().floor() as i32;
    let decimals = usize::try_from(-place).unwrap_or(0).clamp(4, 12);
    let mantissa = usize::try_from(k - place).unwrap_or(0).clamp(1, 6);
    short_to(v, decimals, mantissa)
}

/// [`short`] with `decimals` in the decimal form and `mantissa` decimals
/// of m in the `m×10ᵏ` form (trailing zeros trimmed).
fn short_to(v: f64, decimals: usize, mantissa: usize) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e4).contains(&a) {
        sci_to(v, mantissa)
    } else {
        let s = format!("{v:.decimals$}");
        s.trim_end_matches('0')
            .trim_end_matches('.')
            .replace('-', "\u{2212}")
    }
}

/// `m×10ᵏ` with up to two significant digits in m, `10ᵏ` when m = 1: the
/// paper's tick style.
#[must_use]
pub fn sci(v: f64) -> String {
    sci_to(v, 1)
}

/// [`sci`] with up to `mantissa` decimals in m.
fn sci_to(v: f64, mantissa: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return short_plain(v);
    }
    #[allow(clippy::cast_possible_truncation)]
    let mut k = v.abs().log10().floor() as i32;
    #[allow(clippy::cast_possible_wrap, clippy::cast_possible_truncation)]
    let scale = 10f64.powi(mantissa as i32);
    let mut m = (v.abs() / 10f64.powi(k) * scale).round() / scale;
    if m >= 10.0 {
        m /= 10.0;
        k += 1;
    }
    let sign = if v < 0.0 { "\u{2212}" } else { "" };
    let p = pow10(f64::from(k));
    if (m - 1.0).abs() < 1e-9 {
        format!("{sign}{p}")
    } else {
        let ms = format!("{m:.mantissa$}");
        let ms = ms.trim_end_matches('0').trim_end_matches('.');
        format!("{sign}{ms}×{p}")
    }
}

fn short_plain(v: f64) -> String {
    if v == 0.0 { "0".into() } else { format!("{v}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels() {
        assert_eq!(log_label(-5.0, 3.0), "10⁻⁵");
        assert_eq!(log_label(-5.5, 3.0), "");
        assert_eq!(log_label(2f64.log10(), 0.5), "2");
        let t = log_ticks(-6.0, -4.0 + 1e-9);
        let labels: Vec<&str> = t.iter().filter_map(|(_, _, l)| l.as_deref()).collect();
        assert_eq!(
            labels,
            [
                "10⁻⁶",
                "2×10⁻⁶",
                "5×10⁻⁶",
                "10⁻⁵",
                "2×10⁻⁵",
                "5×10⁻⁵",
                "10⁻⁴"
            ]
        );
        let mid: Vec<String> = log_ticks(-1.0, 0.5)
            .into_iter()
            .filter_map(|(_, _, l)| l)
            .collect();
        assert_eq!(
            mid,
            ["0.1", "0.2", "0.5", "1", "2"],
            "plain on a [0.1, 3] axis"
        );
        assert_eq!(
            t.len(),
            19,
            "nine ticks per decade plus the last decade's 1"
        );
        // Half a decade of m×10ᵏ labels (fA1's γ̇_max axis, 3.5×10⁻⁴–1.2×10⁻³):
        // the even mantissas and the decade, not all nine (they overlapped).
        let short_sci: Vec<String> = log_ticks(3.5e-4f64.log10(), 1.2e-3f64.log10())
            .into_iter()
            .filter_map(|(_, _, l)| l)
            .collect();
        assert_eq!(short_sci, ["4×10⁻⁴", "6×10⁻⁴", "8×10⁻⁴", "10⁻³"]);
        let wide = log_ticks(-8.0, -2.0);
        assert!(
            wide.iter()
                .filter(|(_, _, l)| l.is_some())
                .all(|(_, major, _)| *major)
        );
        assert_eq!(short(0.8433), "0.8433");
        assert_eq!(short(5e-6), "5×10⁻⁶");
        assert_eq!(short(-0.25), "−0.25", "a real minus sign");
        assert_eq!(sci(1e-4), "10⁻⁴");
        assert_eq!(sci(2.5e-5), "2.5×10⁻⁵");
        assert_eq!(sci(9.96e-5), "10⁻⁴", "rounding carries into the exponent");
        // Linear ticks carry the digits their spacing needs: the validation
        // figure's φ = 0.80 axis (ticks 5·10⁻⁸ apart at 10⁻⁶) and φ = 0.8434
        // axis (5·10⁻⁵ apart at 1.25·10⁻³) printed neighbours alike.
        let ticks = |lo: f64, step: f64, n: usize, span: f64| -> Vec<String> {
            (0..n)
                .map(|i| lin_label(lo + step * i as f64, span))
                .collect()
        };
        assert_eq!(
            ticks(9.5e-7, 5e-8, 4, 2.5e-7),
            ["9.5×10⁻⁷", "10⁻⁶", "1.05×10⁻⁶", "1.1×10⁻⁶"]
        );
        assert_eq!(
            ticks(1.15e-3, 5e-5, 4, 2.8e-4),
            ["0.00115", "0.0012", "0.00125", "0.0013"]
        );
        // Where two digits suffice nothing changes.
        assert_eq!(lin_label(0.84, 0.06), "0.84");
        assert_eq!(lin_label(1.2e-6, 6e-7), "1.2×10⁻⁶");
        assert_eq!(lin_label(-0.5, 2.0), "−0.5");
    }
}
