//! The simulation time series as a store [`Table`] (the `simulate` artefact
//! and `jamming sim --out`): one row per sample, the columns users read (strain, p, σ, …),
//! each with its unit. Record type and conversion are explicit here so the
//! engine's `TimeSeries` never becomes a serialization boundary; bump
//! [`TIMESERIES_VERSION`] when the columns change.

use jamming_sim::TimeSeries;

use super::table::{ColumnData, Table, TableError};

/// Version of the column layout below.
pub const TIMESERIES_VERSION: &str = "1";
/// Table name of `jamming sim --out` (the store names it by its stage).
pub const TABLE_NAME: &str = "timeseries";

const STRESS: &str = "k_e/d_s^2";

/// (name, unit, description) of the float columns, in `TimeSeries` order.
const COLUMNS: [(&str, &str, &str); 12] = [
    ("strain", "1", "accumulated shear strain γ at the sample"),
    (
        "pel_xx",
        STRESS,
        "elastic pressure tensor xx, L⁻² Σ_{i<j} f_el ⊗ r",
    ),
    ("pel_yy", STRESS, "elastic pressure tensor yy"),
    ("pel_xy", STRESS, "elastic pressure tensor xy (σ = −p_xy)"),
    (
        "pkin_xx",
        STRESS,
        "kinetic pressure tensor xx, velocities relative to the affine flow",
    ),
    ("pkin_yy", STRESS, "kinetic pressure tensor yy"),
    ("pkin_xy", STRESS, "kinetic pressure tensor xy"),
    (
        "pdis_xx",
        STRESS,
        "dissipative pressure tensor xx, L⁻² Σ_{i<j} f_dis ⊗ r",
    ),
    ("pdis_yy", STRESS, "dissipative pressure tensor yy"),
    ("pdis_xy", STRESS, "dissipative pressure tensor xy"),
    ("energy", "k_e", "elastic potential energy per particle"),
    ("z", "1", "mean number of contacts per particle"),
];

/// The time series as a table named `name` (metadata: units convention,
/// layout version): the one conversion, for the `simulate` artefact and for
/// `jamming sim --out`.
pub fn to_table(ts: &TimeSeries, name: &str) -> Result<Table, TableError> {
    let mut t = Table::new(name);
    t.push(
        "step",
        "1",
        "MD step within this run",
        ColumnData::U64(ts.step.clone()),
    )?;
    for ((name, unit, desc), (col_name, values)) in COLUMNS.iter().zip(ts.float_columns()) {
        debug_assert_eq!(*name, col_name);
        t.push(name, unit, desc, ColumnData::F64(values.to_vec()))?;
    }
    t.set_meta(
        "units",
        "jamming_sim::units (d_s = m_s = k_e = 1, time τ_e)",
    );
    t.set_meta("timeseries_version", TIMESERIES_VERSION);
    Ok(t)
}

/// Reads a time series back from its table; errors name the column.
pub fn from_table(t: &Table) -> Result<TimeSeries, TableError> {
    let mut ts = TimeSeries {
        step: t.u64("step")?.to_vec(),
        ..TimeSeries::default()
    };
    for ((name, _, _), col) in COLUMNS.iter().zip(ts.float_columns_mut()) {
        *col = t.f64(name)?.to_vec();
    }
    Ok(ts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use jamming_sim::Sample;

    #[test]
    fn round_trips_bit_for_bit() {
        let mut ts = TimeSeries::default();
        for k in 0..5u64 {
            let x = (k as f64 + 0.1).sqrt() * 1e-7;
            ts.push(&Sample {
                step: 100 * k,
                strain: 1e-3 * k as f64,
                pel: [x, 2.0 * x, -x / 3.0],
                pkin: [x * x, x, 0.0],
                pdis: [-0.0, x, 1e-300],
                energy: x / 7.0,
                z: 3.9,
            });
        }
        let t = to_table(&ts, TABLE_NAME).expect("table");
        assert_eq!(t.n_rows(), 5);
        let back = from_table(&t).expect("back");
        let bits = |ts: &TimeSeries| -> Vec<u64> {
            ts.float_columns()
                .iter()
                .flat_map(|(_, c)| c.iter().map(|v| v.to_bits()))
                .collect()
        };
        assert!(bits(&ts) == bits(&back) && ts.step == back.step);
    }
}
