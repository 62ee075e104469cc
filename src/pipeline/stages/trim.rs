//! `trim`: drops the first `fraction` of a run's strain (the transient after
//! a change of γ̇) and keeps what averaging needs: p = (p_xx+p_yy)/2,
//! σ = −p_xy, energy and z, by sample.

use super::names;
use std::time::Instant;

use crate::analysis::stats;
use crate::pipeline::chain::Link;
use crate::pipeline::{PipelineError, Runner};
use crate::store::{InputRef, Key, Table, TableError};

use super::simulate;

/// Stage name.
pub const NAME: &str = names::TRIM;
/// Version.
pub const VERSION: &str = "1.0.0";

/// The trimmed series of a `simulate` primary table. `start_strain` is the
/// strain the run started from (the initial configuration's).
pub fn trim(series: &Table, start_strain: f64, fraction: f64) -> Result<Table, TableError> {
    let strain = series.f64("strain")?;
    let end = strain.last().copied().unwrap_or(start_strain);
    let i0 = stats::trim_start(strain, start_strain, end, fraction);
    let (p, s) = simulate::p_sigma(series)?;
    let energy = series.f64("energy")?;
    let z = series.f64("z")?;
    let step = series.u64("step")?;
    Table::new(NAME)
        .with_u64("step", "", "integration step", step[i0..].to_vec())?
        .with_f64(
            "strain",
            "1",
            "accumulated shear strain",
            strain[i0..].to_vec(),
        )
        .and_then(|t| {
            t.with_f64(
                "p",
                "k_e/d_s^2",
                "elastic pressure (p_xx+p_yy)/2",
                p[i0..].to_vec(),
            )
        })
        .and_then(|t| {
            t.with_f64(
                "sigma",
                "k_e/d_s^2",
                "elastic shear stress -p_xy",
                s[i0..].to_vec(),
            )
        })
        .and_then(|t| {
            t.with_f64(
                "energy",
                "k_e",
                "elastic energy per particle",
                energy[i0..].to_vec(),
            )
        })
        .and_then(|t| t.with_f64("z", "1", "contacts per particle", z[i0..].to_vec()))
        .map(|t| {
            t.with_meta("start_strain", format!("{start_strain:?}"))
                .with_meta("end_strain", format!("{end:?}"))
                .with_meta("fraction", format!("{fraction:?}"))
        })
}

impl Runner<'_> {
    /// Trims stored simulate run `sim_key` of run `label` (or reuses its
    /// trim, `link.trim`, keyed by the one chain walk) and returns the trim
    /// as an averages input. `start_strain` is the run's start strain when
    /// this process just simulated it; else it is read from `prev`, the
    /// previous run's configuration (none: 0).
    pub(in crate::pipeline) fn run_trim(
        &self,
        label: &str,
        sim_key: &Key,
        link: &Link,
        prev: Option<&InputRef>,
        start_strain: Option<f64>,
    ) -> Result<InputRef, PipelineError> {
        let (tn, tk) = (&link.trim, &link.trim_key);
        let _lock = self.store.lock(tk)?;
        if self.present(NAME, tk, label)? {
            self.reuse(NAME, tk, label)?;
        } else {
            let t0 = Instant::now();
            let s0 = match (start_strain, prev) {
                (Some(s), _) => s,
                (None, None) => 0.0,
                (None, Some(p)) => {
                    let pk = crate::pipeline::upstream_key(label, p)?;
                    let c = self.store.read_output(simulate::NAME, pk)?.0;
                    // The previous run's final strain is where this
                    // one's starts: trimming from 0 instead would keep
                    // the transient, so a missing value is an error.
                    c.iter()
                        .find(|t| t.name() == simulate::CONFIGURATION)
                        .and_then(|t| t.meta("strain").and_then(|s| s.parse().ok()))
                        .ok_or_else(|| PipelineError::Sim {
                            label: label.to_string(),
                            reason: format!(
                                "previous run {pk} has no start strain (`strain` in its configuration's metadata)"
                            ),
                        })?
                }
            };
            let series = self.store.read_primary(simulate::NAME, sim_key)?;
            let t = trim(&series, s0, self.config.trim.fraction).map_err(|source| {
                PipelineError::Table {
                    label: label.to_string(),
                    source,
                }
            })?;
            self.commit(&tn.record(tk, t0.elapsed().as_secs_f64(), 1), &[t], label)?;
        }
        self.trim_ref(label, tk)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::ColumnData;

    #[test]
    fn keeps_the_last_80_percent_by_strain() {
        let n = 10;
        let mut t = Table::new("simulate");
        t.push("step", "", "", ColumnData::U64((1..=n).collect()))
            .expect("c");
        let strain: Vec<f64> = (1..=n).map(|i| 1.0 + i as f64).collect(); // 2..11, run from 1
        t.push("strain", "1", "", ColumnData::F64(strain))
            .expect("c");
        for c in ["pel_xx", "pel_yy", "energy", "z"] {
            t.push(c, "", "", ColumnData::F64(vec![2.0; n as usize]))
                .expect("c");
        }
        t.push("pel_xy", "", "", ColumnData::F64(vec![-0.5; n as usize]))
            .expect("c");
        let out = trim(&t, 1.0, 0.2).expect("trim");
        // Cut at strain 1 + 0.2·10 = 3: samples at 3..11 stay (9 of 10).
        assert_eq!(out.n_rows(), 9);
        // Values are copied, not computed, except p = (2+2)/2 and σ = 0.5,
        // both exact in binary: compare bits.
        assert_eq!(out.f64("strain").expect("s")[0].to_bits(), 3.0f64.to_bits());
        assert_eq!(out.f64("sigma").expect("s")[0].to_bits(), 0.5f64.to_bits());
        assert_eq!(out.f64("p").expect("p")[0].to_bits(), 2.0f64.to_bits());
    }
}
