//! `simulate`: one run of a chain. Its artefact is the time series (primary
//! table, columns per DESIGN "Simulation time series") plus the final
//! configuration (`configuration`, the next run's start). The key holds the
//! model, N, φ, γ̇, strain, sampling and either the seed (first run of a
//! chain) or the content hash of the previous run's configuration, whose
//! velocities the run moves to its own γ̇'s affine profile before starting.

use crate::sim::{Configuration, TimeSeries};
use crate::store::{ColumnData, Table, TableError};

/// Stage name (store directory).
pub const NAME: &str = "simulate";
/// Bump whenever the engine's output for given parameters could change.
/// 1.1.0: a chained run starts on its own rate's affine profile
/// (`Configuration::hand_off`), not the previous run's.
pub const VERSION: &str = "1.1.0";
/// Name of the configuration table.
pub const CONFIGURATION: &str = "configuration";

const STRESS: &str = "k_e/d_s^2";

/// The time series as the stage's primary table.
pub fn series_table(ts: &TimeSeries) -> Result<Table, TableError> {
    let mut t = Table::new(NAME);
    t.push(
        "step",
        "",
        "integration step at the sample",
        ColumnData::U64(ts.step.clone()),
    )?;
    for (name, v) in ts.float_columns() {
        let (unit, desc) = match name {
            "strain" => ("1", "accumulated shear strain γ"),
            "energy" => ("k_e", "elastic potential energy per particle"),
            "z" => ("1", "mean number of contacts per particle"),
            n if n.starts_with("pel") => (STRESS, "elastic pressure tensor component"),
            n if n.starts_with("pkin") => (STRESS, "kinetic pressure tensor component"),
            _ => (STRESS, "dissipative pressure tensor component"),
        };
        t.push(name, unit, desc, ColumnData::F64(v.to_vec()))?;
    }
    Ok(t)
}

/// The final configuration as a table (box side and strain in metadata,
/// written with `{:?}` so they read back bit-exactly).
pub fn configuration_table(c: &Configuration) -> Result<Table, TableError> {
    let t = Table::new(CONFIGURATION)
        .with_f64("x", "d_s", "position along the flow", c.x.clone())?
        .with_f64("y", "d_s", "position along the gradient", c.y.clone())?
        .with_f64("vx", "d_s/tau_e", "velocity x", c.vx.clone())?
        .with_f64("vy", "d_s/tau_e", "velocity y", c.vy.clone())?
        .with_f64("d", "d_s", "diameter", c.d.clone())?
        .with_meta("L", format!("{:?}", c.l))
        .with_meta("strain", format!("{:?}", c.strain));
    Ok(t)
}

/// Reads a configuration table back.
pub fn configuration_of(t: &Table) -> Result<Configuration, String> {
    let meta = |k: &str| -> Result<f64, String> {
        t.meta(k)
            .ok_or_else(|| format!("configuration table lacks `{k}`"))?
            .parse()
            .map_err(|e| format!("configuration `{k}`: {e}"))
    };
    let col = |k: &str| t.f64(k).map(<[f64]>::to_vec).map_err(|e| e.to_string());
    Ok(Configuration {
        l: meta("L")?,
        strain: meta("strain")?,
        x: col("x")?,
        y: col("y")?,
        vx: col("vx")?,
        vy: col("vy")?,
        d: col("d")?,
    })
}

/// Series of p = (p_xx + p_yy)/2 and σ = −p_xy from the primary table.
pub fn p_sigma(t: &Table) -> Result<(Vec<f64>, Vec<f64>), TableError> {
    let (xx, yy, xy) = (t.f64("pel_xx")?, t.f64("pel_yy")?, t.f64("pel_xy")?);
    let p = xx.iter().zip(yy).map(|(a, b)| 0.5 * (a + b)).collect();
    let s = xy.iter().map(|v| -v).collect();
    Ok((p, s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn configuration_round_trips_bit_exactly() {
        let c = Configuration {
            l: 10.0 / 3.0,
            strain: 0.1 + 0.2,
            x: vec![0.1, 1.0 / 7.0],
            y: vec![2.0, 3.0],
            vx: vec![-0.0, 1e-300],
            vy: vec![0.0, 0.0],
            d: vec![1.0, 1.4],
        };
        let back = configuration_of(&configuration_table(&c).expect("table")).expect("back");
        assert_eq!(back.l.to_bits(), c.l.to_bits());
        assert_eq!(back.strain.to_bits(), c.strain.to_bits());
        assert_eq!(back.x, c.x);
        assert_eq!(back.vx[0].to_bits(), c.vx[0].to_bits());
    }
}
