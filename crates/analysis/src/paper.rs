//! The published numbers of Vågberg, Olsson & Teitel, PRE 93, 052902 (2016)
//! that this program compares with: one home, so that Table I's paper rows,
//! the report's fallback table and the figures' captions cannot disagree.
//! Each number keeps the text the paper prints (`0.38 ± 0.05`, not the
//! two-significant-digit rendering the report uses for this run's values).

/// One published value with its error and its printed form.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Published {
    /// The value.
    pub value: f64,
    /// Its error (NaN where the paper quotes none).
    pub err: f64,
    /// As printed in the paper.
    pub printed: &'static str,
}

const fn p(value: f64, err: f64, printed: &'static str) -> Published {
    Published {
        value,
        err,
        printed,
    }
}

/// Table I, Bagnoldian row (this model), in Table I's column order:
/// φ_J, q, 1/zν, β, y, ω/z, ων.
pub const BAGNOLDIAN: [Published; 7] = [
    p(0.84335, 0.00010, "0.84335 ± 0.00010"),
    p(0.38, 0.05, "0.38 ± 0.05"),
    p(0.32, 0.02, "0.32 ± 0.02"),
    p(5.0, 0.4, "5.0 ± 0.4"),
    p(1.15, 0.05, "1.15 ± 0.05"),
    p(0.35, 0.07, "0.35 ± 0.07"),
    p(1.1, 0.3, "1.1 ± 0.3"),
];

/// Table I, the Newtonian row of Olsson & Teitel it compares with (n = 1:
/// β = (1 − q)zν), same columns.
pub const NEWTONIAN: [Published; 7] = [
    p(0.8435, 0.0002, "0.8435 ± 0.0002"),
    p(0.28, 0.02, "0.28 ± 0.02"),
    p(0.26, 0.02, "0.26 ± 0.02"),
    p(2.8, 0.3, "2.8 ± 0.3"),
    p(1.08, 0.03, "1.08 ± 0.03"),
    p(0.29, 0.03, "0.29 ± 0.03"),
    p(1.10, 0.06, "1.10 ± 0.06"),
];

/// Section "Hard-core limit", I = C(φ_J − φ)^{1/a}: φ_J (no error quoted).
pub const HARDCORE_I_PHIJ: f64 = 0.84314;
/// The same fit's exponent a (β = 2/a).
pub const HARDCORE_I_A: Published = p(0.526, 0.006, "0.526 ± 0.006");
/// The paper's hard-core I window: I ≤ 10⁻² (after Peyneau & Roux).
pub const HARDCORE_I_MAX: f64 = 1e-2;
/// Where the paper's law is anchored: its smallest inertial number,
/// I_min ≈ 5·10⁻⁵, at its densest hard-core point φ = 0.8425 (text of
/// "Hard-core limit"). The paper quotes no amplitude C, so its law
/// I = C(φ_J − φ)^{1/a} is pinned there; the "≈" is one significant digit.
pub const HARDCORE_I_ANCHOR: (f64, f64) = (0.8425, 5e-5);
/// Section "Hard-core limit": the highest φ of the paper's hard-core points
/// ("for packing fractions up to the value φ = 0.8425"), so its I(φ) law
/// reaches φ_J over a gap of 0.0006.
pub const HARDCORE_PHI_MAX: f64 = 0.8425;
/// Section "Hard-core limit", μ = μ_J + C_μ(φ_J − φ)^{ων} with φ_J free: φ_J
/// (no error quoted).
pub const HARDCORE_MU_PHIJ: f64 = 0.84308;
/// The same fit's ων.
pub const HARDCORE_MU_OMEGA_NU: Published = p(0.96, 0.19, "0.96 ± 0.19");
/// Eq. (38): the φ of the μ(γ̇) fit …
pub const MU_GDOT_PHI: f64 = 0.8434;
/// … and its ω/z.
pub const MU_GDOT_OMEGA_Z: Published = p(0.41, 0.01, "0.41 ± 0.01");

#[cfg(test)]
mod tests {
    use super::*;

    /// The printed text says the same as the numbers.
    #[test]
    fn printed_forms_match_the_numbers() {
        let all = BAGNOLDIAN.iter().chain(&NEWTONIAN).chain([
            &HARDCORE_I_A,
            &HARDCORE_MU_OMEGA_NU,
            &MU_GDOT_OMEGA_Z,
        ]);
        for v in all {
            let (a, b) = v.printed.split_once(" ± ").expect("value ± error");
            assert_eq!(a.parse::<f64>().ok(), Some(v.value), "{}", v.printed);
            assert_eq!(b.parse::<f64>().ok(), Some(v.err), "{}", v.printed);
        }
    }
}
