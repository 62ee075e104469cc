//! The unit of every dimensional quantity a table or figure labels, one
//! entry per quantity: the store's ASCII form (Parquet metadata, CSV and
//! Markdown exports) and the figures' form (`_{…}`/`^{…}` markup). Stages,
//! imports and the report's axis labels all read it here, so one quantity
//! never carries two labels. The convention itself (d_s = m_s = k_e = 1,
//! τ_e = √(m_s d_s²/k_e)) is `sim::units`.

use super::Table;

/// A unit in its two spellings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Unit {
    /// As the store writes it (`k_e/d_s^2`).
    pub store: &'static str,
    /// As a figure's axis label writes it, without brackets (`k_{e}/d_{s}²`).
    pub label: &'static str,
}

impl Unit {
    /// ` [label]` for an axis, or nothing for a pure number.
    #[must_use]
    pub fn axis(self) -> String {
        if self.label.is_empty() {
            String::new()
        } else {
            format!(" [{}]", self.label)
        }
    }
}

/// A pure number.
pub const ONE: Unit = Unit {
    store: "1",
    label: "",
};
/// Strain rates: 1/τ_e.
pub const RATE: Unit = Unit {
    store: "1/tau_e",
    label: "τ_{e}⁻¹",
};
/// Stresses in 2D: force per length, k_e/d_s².
pub const STRESS: Unit = Unit {
    store: "k_e/d_s^2",
    label: "k_{e}/d_{s}²",
};
/// Bagnold coefficients B = stress/γ̇²: k_e τ_e²/d_s², which is a mass in
/// 2D (m_s).
pub const BAGNOLD: Unit = Unit {
    store: "m_s",
    label: "m_{s}",
};

/// The unit of a column, by its name: the quantity, its `_err`,
/// `_blocking_err`, `_sys` or `_tot` companions alike; `None` for a column
/// this table does not know (counts, labels, and quantities that are pure
/// numbers by construction).
#[must_use]
pub fn of(column: &str) -> Option<Unit> {
    let base = ["_blocking_err", "_err", "_sys", "_tot"]
        .iter()
        .find_map(|s| column.strip_suffix(s))
        .unwrap_or(column);
    match base {
        "p" | "sigma" => Some(STRESS),
        "gdot" | "gdot_max" | "gdot_min" | "gdot_hi" => Some(RATE),
        "Bp" | "Bs" => Some(BAGNOLD),
        "phi" | "mu" | "I" | "strain" => Some(ONE),
        _ => None,
    }
}

/// The columns of `t` whose unit differs from this table's entry, as
/// `name: unit (want …)`; empty when every known column agrees.
#[must_use]
pub fn mismatches(t: &Table) -> Vec<String> {
    t.columns()
        .iter()
        .filter_map(|c| {
            let want = of(&c.name)?;
            (c.unit != want.store).then(|| format!("{}: {} (want {})", c.name, c.unit, want.store))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_quantity_has_one_unit_and_companions_share_it() {
        assert_eq!(of("Bp"), Some(BAGNOLD));
        assert_eq!(of("Bs_err"), Some(BAGNOLD));
        assert_eq!(of("p_blocking_err"), Some(STRESS));
        assert_eq!(of("gdot_hi"), Some(RATE));
        assert_eq!(of("n_seeds"), None);
        assert_eq!(BAGNOLD.axis(), " [m_{s}]");
        assert_eq!(ONE.axis(), "");
    }

    /// The checker's deliberately wrong input: the Bagnold coefficient in
    /// the label it once had in the hard-core table.
    #[test]
    fn a_column_in_another_unit_is_reported() {
        let t = Table::new("t")
            .with_f64("Bp", "k_e tau_e^2/d_s^2", "", vec![1.0])
            .and_then(|t| t.with_f64("p", STRESS.store, "", vec![1.0]))
            .and_then(|t| t.with_u64("N", "", "", vec![1]))
            .expect("table");
        assert_eq!(mismatches(&t), ["Bp: k_e tau_e^2/d_s^2 (want m_s)"]);
    }

    /// The tables that label these quantities take their units from here:
    /// an import's averages, the averages stage's, the hard-core points'
    /// (the import wrote B in m_s/d_s², the hard-core table in
    /// k_e τ_e²/d_s²: one quantity, two labels).
    #[test]
    fn stage_tables_use_the_tables_units() {
        let row = crate::analysis::average::Average {
            phi: 0.84,
            gdot: 1e-4,
            n: 512,
            p: 1e-3,
            p_err: 1e-5,
            sigma: 1e-4,
            sigma_err: 1e-6,
            mu: f64::NAN,
            mu_err: f64::NAN,
        };
        let t = crate::pipeline::stages::import::table(&[row]).expect("import table");
        assert!(t.has_column("Bp") && t.has_column("gdot"));
        assert_eq!(mismatches(&t), Vec::<String>::new());
    }
}
