//! One file per stage; [`registry`] lists the analysis stages.
//!
//! # Adding a stage (one new file plus one line)
//!
//! 1. Write `src/pipeline/stages/<name>.rs`:
//!
//! ```text
//! use crate::analysis::finite_size::FiniteSizeSettings; // the analysis crate's own
//! use crate::pipeline::stages::{Context, Stage, StageError, names};
//! use crate::store::Table;
//!
//! pub struct FiniteSize;
//! impl Stage for FiniteSize {
//!     // The analysis type itself, serde under its `serde` feature with
//!     // `#[serde(deny_unknown_fields, default)]`; `Default` = the paper's values.
//!     type Settings = FiniteSizeSettings;
//!     const NAME: &'static str = names::FINITE_SIZE;
//!     const VERSION: &'static str = "1.0.0";      // bump on any change of output
//!     const SETTINGS: &'static str = "finite_size"; // its table in pipeline.toml
//!     const INPUTS: &'static [&'static str] = &[names::AVERAGES];
//!     fn run(&self, ctx: &Context<'_>, s: &FiniteSizeSettings) -> Result<Vec<Table>, StageError> {
//!         let rows = ctx.averages()?;              // Vec<analysis::average::Average>
//!         let mut t = Table::new("finite_size");   // first table = primary, exported
//!         // ... push columns; if nothing usable: zero rows + t.set_reason("…")
//!         Ok(vec![t])
//!     }
//! }
//! ```
//!
//! A stage with choices of its own beyond the analysis call (which N, a
//! second grid) declares a settings struct for its table instead, as
//! `fits_settings::FitsSettings` does for `[fits]`.
//!
//! 2. Add its name to `names.rs`, `pub mod <name>;` below and one line `&<name>::Type,` to
//!    [`registry`], in DAG order (a stage after the stages it reads).
//!
//! # What the runner does for you
//!
//! - **Settings**: reads the stage's table of `pipeline.toml`
//!   (`[<SETTINGS>]`; absent → `Default`, which must be the paper's
//!   values). `deny_unknown_fields` makes a typo exit 2 naming the table
//!   and the field. [`Stage::validate`] adds range checks. Stages that share
//!   one table must use one `Settings` type. The stage receives them typed
//!   ([`StageSettings`]); the key hashes the same value serialised.
//! - **Key**: blake3 of (NAME, VERSION, the settings as parsed — so writing a
//!   default explicitly does not change the key —, and the *content hashes*
//!   of the outputs of every stage in INPUTS). Cached → not run, `reused` in
//!   the run log; otherwise run, stored atomically, `ran` in the log.
//!   An identical recomputed upstream leaves your key unchanged (early
//!   cutoff). A code change reruns nothing unless VERSION changes.
//! - **Inputs**: `INPUTS` names upstream stages. `"averages"` is the
//!   averages table whether it came from the simulations or from
//!   `[source] averages = "file.csv"`. [`Context::table`] gives an input's
//!   primary table, [`Context::extra`] its other tables by name.
//! - **Outputs**: return one or more [`Table`]s with distinct names; the
//!   first is the primary (name it like the stage). Every table of an
//!   analysis stage is exported to `reports/tables/<table name>.csv` and
//!   `.md`, also when cached. Give each column a unit and a description.
//! - **No data is not an error**: a stage that finds no usable data returns
//!   its usual columns with zero rows and [`Table::set_reason`]. Return
//!   `Err` only for a bug-like failure; the run then stops with exit 1.
//! - **Determinism**: same inputs → bit-identical tables for any thread
//!   count (no scheduling-dependent float reductions), or early cutoff and
//!   `store verify` comparisons break. Parallel code runs on the rayon pool
//!   the runner installs ([`Context::threads`] threads).

pub mod columns;
pub mod finite_size;
pub mod fits_corrected;
pub mod fits_plain;
pub mod fits_settings;
pub mod fits_table;
pub mod hardcore;
pub mod logcorr;
pub mod mu_at_phij;
pub mod names;
pub mod stability;
pub mod table1;

use std::any::Any;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::analysis::average::Average;
use crate::store::{Params, Table, TableError};

pub mod averages;
pub mod import;
pub mod simulate;
pub mod trim;

/// Errors a stage run can end in. Prefer an explained empty table to any
/// of these when the problem is "no usable data".
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// The runner did not provide an input the stage reads (a DAG bug).
    #[error("stage `{stage}` needs input `{input}`, which the plan did not provide")]
    MissingInput {
        /// The stage.
        stage: &'static str,
        /// The input it asked for.
        input: String,
    },
    /// An input table lacks a column or has the wrong type.
    #[error("stage `{stage}`: {source}")]
    Table {
        /// The stage.
        stage: &'static str,
        /// The table error (names table and column).
        #[source]
        source: TableError,
    },
    /// Anything else, explained.
    #[error("stage `{stage}` failed: {reason}")]
    Failed {
        /// The stage.
        stage: &'static str,
        /// What went wrong.
        reason: String,
    },
}

/// What a stage sees when it runs: its inputs and the environment.
pub struct Context<'a> {
    stage: &'static str,
    inputs: BTreeMap<String, &'a [Table]>,
    threads: usize,
    reports: &'a Path,
}

impl<'a> Context<'a> {
    /// Built by the runner (and by tests of a stage): `inputs` maps each name
    /// in `INPUTS` to that stage's output tables, primary first.
    #[must_use]
    pub fn new(
        stage: &'static str,
        inputs: BTreeMap<String, &'a [Table]>,
        threads: usize,
        reports: &'a Path,
    ) -> Self {
        Context {
            stage,
            inputs,
            threads,
            reports,
        }
    }

    /// Primary table of input `stage`.
    pub fn table(&self, stage: &str) -> Result<&'a Table, StageError> {
        self.inputs
            .get(stage)
            .and_then(|t| t.first())
            .ok_or_else(|| StageError::MissingInput {
                stage: self.stage,
                input: stage.to_string(),
            })
    }

    /// Table `name` of input `stage` (primary or extra).
    pub fn extra(&self, stage: &str, name: &str) -> Result<&'a Table, StageError> {
        self.inputs
            .get(stage)
            .and_then(|ts| ts.iter().find(|t| t.name() == name))
            .ok_or_else(|| StageError::MissingInput {
                stage: self.stage,
                input: format!("{stage}/{name}"),
            })
    }

    /// The averages an analysis uses: the rows the one exclusion rule
    /// ([`crate::analysis::average::exclusion`]) keeps, in table order, and
    /// the count it left out by reason.
    pub fn usable_averages(&self) -> Result<Usable, StageError> {
        let t = self.table(names::AVERAGES)?;
        let all = self.averages()?;
        let flags = usable_flags(t).map_err(|e| self.table_error(e))?;
        Ok(Usable::split(&all, &flags))
    }

    /// The averages as rows (columns `phi,gdot,N,p,p_err,sigma,sigma_err`),
    /// in table order.
    pub fn averages(&self) -> Result<Vec<Average>, StageError> {
        averages_rows(self.table(names::AVERAGES)?).map_err(|source| StageError::Table {
            stage: self.stage,
            source,
        })
    }

    /// Threads of the rayon pool the stage runs in.
    #[must_use]
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// The reports directory (for the `report` stage's figures; other
    /// stages return tables and let the runner export them).
    #[must_use]
    pub fn reports(&self) -> &Path {
        self.reports
    }

    /// Shorthand for a [`StageError::Failed`] of this stage.
    #[must_use]
    pub fn fail(&self, reason: impl Into<String>) -> StageError {
        StageError::Failed {
            stage: self.stage,
            reason: reason.into(),
        }
    }

    /// Shorthand for a [`StageError::Table`] of this stage.
    #[must_use]
    pub fn table_error(&self, source: TableError) -> StageError {
        StageError::Table {
            stage: self.stage,
            source,
        }
    }
}

/// Where the averages' μ errors come from (the `mu_err_source` metadata
/// of an import; our own averages use the block jackknife).
pub(crate) fn mu_err_source(averages: &Table) -> String {
    averages
        .meta("mu_err_source")
        .unwrap_or("block jackknife of the time series (keeps the p–σ correlation)")
        .to_owned()
}

/// Parses an averages table into rows.
/// Each row's exclusion under the one rule, from the `steady` and
/// `plateau` columns where the table has them (imports may not).
pub fn usable_flags(
    t: &Table,
) -> Result<Vec<Option<crate::analysis::average::Exclusion>>, TableError> {
    let col = |name: &str| -> Result<Option<Vec<bool>>, TableError> {
        if t.has_column(name) {
            Ok(Some(t.bool(name)?.to_vec()))
        } else {
            Ok(None)
        }
    };
    let (steady, plateau) = (col("steady")?, col("plateau")?);
    Ok((0..t.n_rows())
        .map(|i| {
            crate::analysis::average::exclusion(
                steady.as_ref().map(|v| v[i]),
                plateau.as_ref().map(|v| v[i]),
            )
        })
        .collect())
}

/// Averages split by the one exclusion rule.
#[derive(Debug, Clone, Default)]
pub struct Usable {
    /// The rows kept, in table order.
    pub rows: Vec<Average>,
    /// Rows left out as not steady.
    pub unsteady: usize,
    /// Rows left out for want of a blocking plateau.
    pub no_plateau: usize,
}

impl Usable {
    /// Splits `all` by `flags` (one per row).
    #[must_use]
    pub fn split(all: &[Average], flags: &[Option<crate::analysis::average::Exclusion>]) -> Self {
        use crate::analysis::average::Exclusion;
        let mut u = Usable::default();
        for (a, f) in all.iter().zip(flags) {
            match f {
                None => u.rows.push(*a),
                Some(Exclusion::Unsteady) => u.unsteady += 1,
                Some(Exclusion::NoPlateau) => u.no_plateau += 1,
            }
        }
        u
    }

    /// Records what the rule left out in a table's metadata
    /// (`rows_unsteady`, `rows_no_plateau`).
    pub fn annotate(&self, t: &mut Table) {
        t.set_meta("rows_unsteady", self.unsteady.to_string());
        t.set_meta("rows_no_plateau", self.no_plateau.to_string());
    }
}

pub fn averages_rows(t: &Table) -> Result<Vec<Average>, TableError> {
    let phi = t.f64("phi")?;
    let gdot = t.f64("gdot")?;
    let n = t.u64("N")?;
    let p = t.f64("p")?;
    let p_err = t.f64("p_err")?;
    let sigma = t.f64("sigma")?;
    let sigma_err = t.f64("sigma_err")?;
    // Optional: μ and its (jackknife) error; NaN when absent.
    let nan = vec![f64::NAN; t.n_rows()];
    let mu = t.f64("mu").unwrap_or(&nan[..]);
    let mu_err = t.f64("mu_err").unwrap_or(&nan[..]);
    Ok((0..t.n_rows())
        .map(|i| Average {
            phi: phi[i],
            gdot: gdot[i],
            n: n[i],
            p: p[i],
            p_err: p_err[i],
            sigma: sigma[i],
            sigma_err: sigma_err[i],
            mu: mu[i],
            mu_err: mu_err[i],
        })
        .collect())
}

/// An analysis stage. See the module docs for the contract.
pub trait Stage: Send + Sync + 'static {
    /// Its settings: serde, `#[serde(deny_unknown_fields, default)]`,
    /// `Default` = the paper's values.
    type Settings: Serialize + DeserializeOwned + Default + Clone + Send + Sync + 'static;
    /// Stage name: its store directory and its primary table's name.
    const NAME: &'static str;
    /// Semantic version; bump whenever the output could change.
    const VERSION: &'static str;
    /// Its settings table in `pipeline.toml` (e.g. `fits` for `[fits]`).
    const SETTINGS: &'static str;
    /// Upstream stages it reads (`"averages"` or another stage's NAME).
    const INPUTS: &'static [&'static str];

    /// Range checks beyond what serde does; the message names the field.
    /// The runner reports it as bad input (exit 2) before anything runs.
    fn validate(&self, _settings: &Self::Settings) -> Result<(), String> {
        Ok(())
    }

    /// Computes the stage's tables from its inputs.
    fn run(&self, ctx: &Context<'_>, settings: &Self::Settings) -> Result<Vec<Table>, StageError>;
}

/// A settings table that did not parse or validate.
#[derive(Debug, thiserror::Error)]
#[error("[{table}]: {reason}")]
pub struct SettingsError {
    /// The pipeline.toml table.
    pub table: String,
    /// What is wrong (serde names the field).
    pub reason: String,
}

/// A stage's settings as parsed and validated: the typed value the stage
/// runs with and the key parameters (that value serialised, so writing a
/// default explicitly does not change the key).
#[derive(Clone)]
pub struct StageSettings {
    params: Params,
    typed: Arc<dyn Any + Send + Sync>,
}

impl StageSettings {
    /// Serialises `typed` into its key parameters.
    ///
    /// # Errors
    /// A value the key cannot hold (serde's message).
    pub fn new<T: Serialize + Send + Sync + 'static>(typed: T) -> Result<Self, String> {
        let params = crate::store::key::params_of(&typed).map_err(|e| e.to_string())?;
        Ok(StageSettings {
            params,
            typed: Arc::new(typed),
        })
    }

    /// The parameters the stage key hashes (and the report lists).
    #[must_use]
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The typed settings, when they are a `T`.
    #[must_use]
    pub fn get<T: 'static>(&self) -> Option<&T> {
        self.typed.downcast_ref::<T>()
    }
}

impl PartialEq for StageSettings {
    fn eq(&self, other: &Self) -> bool {
        self.params == other.params
    }
}

impl std::fmt::Debug for StageSettings {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.params.fmt(f)
    }
}

/// Object-safe form of [`Stage`], implemented for every `Stage`; the
/// runner works with these.
pub trait DynStage: Send + Sync {
    /// [`Stage::NAME`].
    fn name(&self) -> &'static str;
    /// [`Stage::VERSION`].
    fn version(&self) -> &'static str;
    /// [`Stage::SETTINGS`].
    fn settings_table(&self) -> &'static str;
    /// [`Stage::INPUTS`].
    fn inputs(&self) -> &'static [&'static str];
    /// Parses and validates the settings (`None` = table absent → defaults).
    fn settings(&self, table: Option<&toml::Value>) -> Result<StageSettings, SettingsError>;
    /// Runs with settings returned by this stage's [`DynStage::settings`].
    fn run_dyn(
        &self,
        ctx: &Context<'_>,
        settings: &StageSettings,
    ) -> Result<Vec<Table>, StageError>;
}

impl<S: Stage> DynStage for S {
    fn name(&self) -> &'static str {
        S::NAME
    }
    fn version(&self) -> &'static str {
        S::VERSION
    }
    fn settings_table(&self) -> &'static str {
        S::SETTINGS
    }
    fn inputs(&self) -> &'static [&'static str] {
        S::INPUTS
    }
    fn settings(&self, table: Option<&toml::Value>) -> Result<StageSettings, SettingsError> {
        let err = |reason: String| SettingsError {
            table: S::SETTINGS.to_string(),
            reason,
        };
        let parsed: S::Settings = match table {
            None => S::Settings::default(),
            Some(v) => v
                .clone()
                .try_into()
                .map_err(|e: toml::de::Error| err(e.message().to_string()))?,
        };
        self.validate(&parsed).map_err(err)?;
        StageSettings::new(parsed).map_err(err)
    }
    fn run_dyn(
        &self,
        ctx: &Context<'_>,
        settings: &StageSettings,
    ) -> Result<Vec<Table>, StageError> {
        let typed = settings
            .get::<S::Settings>()
            .ok_or_else(|| StageError::Failed {
                stage: S::NAME,
                reason: "given the settings of another stage".into(),
            })?;
        self.run(ctx, typed)
    }
}

/// The analysis stages, in DAG order (each after the stages it reads).
/// `simulate`, `trim`, `averages` and `import` are run by the pipeline
/// itself (they are per-run or source stages), not listed here.
#[must_use]
pub fn registry() -> Vec<&'static dyn DynStage> {
    vec![
        // One line per analysis stage, e.g. `&fits_plain::FitsPlain,`
        &hardcore::Hardcore,
        &mu_at_phij::MuAtPhiJStage,
        &finite_size::FiniteSize,
        &fits_plain::FitsPlain,
        &logcorr::Logcorr,
        &fits_corrected::FitsCorrected,
        &stability::Stability,
        &table1::Table1,
    ]
}

#[cfg(test)]
pub(crate) mod test_support {
    //! Fixtures shared by the stages' tests.

    use std::collections::BTreeMap;
    use std::path::Path;

    use super::{Context, DynStage};
    use crate::store::Table;

    /// Averages with one N: hard-core points along B_p = 0.01 (φ_J − φ)^{-4}
    /// (exact values, 1 % error bars) unless `soft`.
    pub(crate) fn averages(soft: bool) -> Table {
        let mut cols: [Vec<f64>; 6] = Default::default();
        for k in 0..12 {
            let phi = 0.816 + 0.002 * f64::from(k);
            for gdot in [1e-6, 2e-6] {
                let d: f64 = 0.84335 - phi;
                let mut p = 0.01 * d.powi(-4) * gdot * gdot;
                if soft {
                    p *= (gdot / 1e-6_f64).powf(-0.3);
                }
                let mu = 0.1 + 1.5 * d;
                for (c, v) in cols
                    .iter_mut()
                    .zip([phi, gdot, p, 0.01 * p, mu * p, 0.01 * mu * p])
                {
                    c.push(v);
                }
            }
        }
        averages_table(cols, 1024)
    }

    pub(crate) fn run_stage(st: &dyn DynStage, inputs: BTreeMap<String, &[Table]>) -> Vec<Table> {
        let params = st.settings(None).expect("defaults");
        let ctx = Context::new(st.name(), inputs, 1, Path::new("reports"));
        st.run_dyn(&ctx, &params).expect("stage runs")
    }

    /// An averages table (the contract columns `phi,gdot,N,p,p_err,sigma,
    /// sigma_err`) from its six float columns, all at one N.
    pub(crate) fn averages_table(cols: [Vec<f64>; 6], n: u64) -> Table {
        let rows = cols[0].len();
        let [phi, gdot, p, pe, s, se] = cols;
        Table::new("averages")
            .with_f64("phi", "1", "", phi)
            .and_then(|t| t.with_f64("gdot", "1", "", gdot))
            .and_then(|t| t.with_u64("N", "", "", vec![n; rows]))
            .and_then(|t| t.with_f64("p", "1", "", p))
            .and_then(|t| t.with_f64("p_err", "1", "", pe))
            .and_then(|t| t.with_f64("sigma", "1", "", s))
            .and_then(|t| t.with_f64("sigma_err", "1", "", se))
            .expect("averages table")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, Serialize, serde::Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Toy {
        x_max: f64,
    }
    impl Default for Toy {
        fn default() -> Self {
            Toy { x_max: 0.4 }
        }
    }
    struct ToyStage;
    impl Stage for ToyStage {
        type Settings = Toy;
        const NAME: &'static str = "toy";
        const VERSION: &'static str = "1.0.0";
        const SETTINGS: &'static str = "fits";
        const INPUTS: &'static [&'static str] = &["averages"];
        fn validate(&self, s: &Toy) -> Result<(), String> {
            if s.x_max > 0.0 {
                Ok(())
            } else {
                Err(format!("x_max = {} must be > 0", s.x_max))
            }
        }
        fn run(&self, ctx: &Context<'_>, s: &Toy) -> Result<Vec<Table>, StageError> {
            let n = ctx.averages()?.len();
            let t = Table::new("toy")
                .with_f64("x_max", "1", "", vec![s.x_max; n])
                .map_err(|e| ctx.table_error(e))?;
            Ok(vec![t])
        }
    }

    fn avg_table() -> Table {
        let f = |v: f64| vec![v, v];
        super::test_support::averages_table(
            [f(0.84), f(1e-5), f(1e-3), f(1e-5), f(1e-4), f(1e-6)],
            64,
        )
    }

    /// The runner executes the registry in its order, feeding each stage
    /// the outputs of those before it: every input must be `averages` or an
    /// earlier stage, and names (store directories) must be unique. The
    /// order itself is pinned, since reports and the plan list stages in it.
    #[test]
    fn registry_is_in_dag_order() {
        let reg = registry();
        let names: Vec<&str> = reg.iter().map(|s| s.name()).collect();
        assert_eq!(
            names,
            [
                "hardcore",
                "mu_at_phiJ",
                "finite_size",
                "fits_plain",
                "logcorr",
                "fits_corrected",
                "stability",
                "table1"
            ]
        );
        for (i, st) in reg.iter().enumerate() {
            assert!(!names[..i].contains(&st.name()), "{} twice", st.name());
            assert!(!st.inputs().is_empty(), "{} reads nothing", st.name());
            for input in st.inputs() {
                assert!(
                    *input == averages::NAME || names[..i].contains(input),
                    "{} reads `{input}`, which does not run before it",
                    st.name()
                );
            }
        }
    }

    #[test]
    fn settings_defaults_explicit_defaults_and_errors() {
        let st: &dyn DynStage = &ToyStage;
        let default = st.settings(None).expect("defaults");
        let explicit = st
            .settings(Some(&toml::from_str("x_max = 0.4").expect("toml")))
            .expect("explicit");
        assert_eq!(
            default, explicit,
            "writing the default must not change the key"
        );
        let e = st
            .settings(Some(&toml::from_str("x_mx = 0.4").expect("toml")))
            .expect_err("unknown field");
        assert!(
            e.to_string().starts_with("[fits]: unknown field `x_mx`"),
            "{e}"
        );
        let e = st
            .settings(Some(&toml::from_str("x_max = -1.0").expect("toml")))
            .expect_err("range");
        assert_eq!(e.to_string(), "[fits]: x_max = -1 must be > 0");
    }

    /// The analysis types write "not set" as 0, as the tables they replace
    /// did, so the key parameters of `phi = 0` and of no `phi` are one.
    #[test]
    fn zero_is_not_set_in_the_typed_settings_and_in_the_key() {
        use crate::analysis::mu_at_phij::MuAtPhiJSettings;
        let st: &dyn DynStage = &mu_at_phij::MuAtPhiJStage;
        let parse = |text: &str| st.settings(Some(&toml::from_str(text).expect("toml")));
        let zero = parse("phi = 0.0\nn = 0").expect("zero");
        assert_eq!(zero, st.settings(None).expect("defaults"));
        let typed = zero.get::<MuAtPhiJSettings>().expect("typed");
        assert_eq!((typed.phi, typed.n), (None, None));
        let set = parse("phi = 0.8434\nn = 4096").expect("set");
        let typed = set.get::<MuAtPhiJSettings>().expect("typed");
        assert_eq!(typed.n, Some(4096));
        assert_eq!(typed.phi.map(f64::to_bits), Some(0.8434f64.to_bits()));
        assert_eq!(set.params()["n"].as_integer(), Some(4096));
        // Another stage's settings are refused, not misread.
        assert!(set.get::<Toy>().is_none());
        let e = parse("n = -1").expect_err("negative n");
        assert!(e.to_string().contains("[mu_at_phiJ]"), "{e}");
    }

    #[test]
    fn run_dyn_sees_inputs_and_missing_inputs() {
        let st: &dyn DynStage = &ToyStage;
        let params = st.settings(None).expect("defaults");
        let avg = [avg_table()];
        let reports = Path::new("reports");
        let ctx = Context::new(
            "toy",
            BTreeMap::from([("averages".to_string(), &avg[..])]),
            1,
            reports,
        );
        let out = st.run_dyn(&ctx, &params).expect("run");
        assert_eq!(out[0].n_rows(), 2);
        let empty = Context::new("toy", BTreeMap::new(), 1, reports);
        let e = st.run_dyn(&empty, &params).expect_err("missing");
        assert!(matches!(e, StageError::MissingInput { .. }), "{e}");
    }
}
