//! `pipeline.toml`: the campaign, the source, and every stage's settings,
//! with presets. Parsing validates everything before anything runs, so bad
//! input exits 2 and leaves the store untouched.
//!
//! Layout: `[model]`, `[campaign]` (with `[campaign.strain]`, the strain
//! rule, `[[campaign.override]]` and `[[campaign.group]]`), `[source]`,
//! `[trim]`, `[cost]`, one table per analysis stage (its `SETTINGS` name),
//! and `[preset.<name>]`, whose tables are merged over the base (tables
//! recursively, everything else replaced). The default preset is `laptop`
//! when the file defines it.

mod chains;
mod locate;
mod presets;
pub mod schema;
pub mod slurm;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::stages::fits_settings::FitsSettings;
use super::stages::{self, DynStage, StageSettings};
use crate::sim::Model;
use crate::store::Params;
use chains::chains_of;
use locate::{failing_field, locate};
pub use presets::presets;
use presets::{KNOWN, merge, with_base};
pub use schema::{
    CampaignSettings, Chain, CostSettings, Group, ModelSettings, PhiWindow, ReportSettings,
    RunPlan, SourceSettings, StrainOverride, StrainRule, TrimSettings,
};
use slurm::{SlurmConfig, slurm_of};

/// Why a config was rejected; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: cannot read: {reason}")]
    Read {
        /// File.
        path: String,
        /// Cause.
        reason: String,
    },
    /// TOML syntax error (the message carries line and column).
    #[error("{path}: {message}")]
    Syntax {
        /// File.
        path: String,
        /// toml's message ("TOML parse error at line L, column C …").
        message: String,
    },
    /// A table or field the program does not know, or a bad value.
    #[error("{path}{}: {field}: {reason}", .line.map_or_else(String::new, |l| format!(":{l}")))]
    Field {
        /// File.
        path: String,
        /// Where it is in the file, e.g. `[[campaign.group]][1].gdot[0]`,
        /// or `[[preset.smoke.campaign.group]][1].gdot[0]` when a preset
        /// set it.
        field: String,
        /// What is wrong.
        reason: String,
        /// 1-based line of the table (or key) in the file, when found.
        line: Option<usize>,
    },
}

/// A parsed, validated configuration.
#[derive(Debug, Clone)]
pub struct Config {
    /// The file it came from.
    pub path: PathBuf,
    /// The preset applied (empty = none).
    pub preset: String,
    /// The model.
    pub model: Model,
    /// `[model]` as key parameters.
    pub model_params: Params,
    /// Sampling, checkpointing.
    pub campaign: CampaignSettings,
    /// The chains (empty with a `[source]`).
    pub chains: Vec<Chain>,
    /// CSV source, resolved against the config's directory.
    pub source: Option<PathBuf>,
    /// Trim settings.
    pub trim: TrimSettings,
    /// Cost model for `--dry-run`.
    pub cost: CostSettings,
    /// `[report]`: read by the report only (no stage key holds it).
    pub report: ReportSettings,
    /// Typed settings of each registry stage, by stage name (their key
    /// parameters, [`StageSettings::params`], are what the report lists).
    pub settings: BTreeMap<String, StageSettings>,
    /// `[slurm]`, parsed and checked at load (the command line may still
    /// override each field at submission).
    pub slurm: Option<SlurmConfig>,
}

/// The preset applied when none is named, if the file defines it.
pub const DEFAULT_PRESET: &str = "laptop";

impl Config {
    /// Whether this is the campaign a plain `jamming run` runs: the default
    /// preset, or the base of a file that defines none (its reports go to
    /// `reports/` itself).
    #[must_use]
    pub fn is_default_preset(&self) -> bool {
        self.preset.is_empty() || self.preset == DEFAULT_PRESET
    }

    /// Reads and validates `path` with `preset` (None → `laptop` if defined).
    pub fn load(path: &Path, preset: Option<&str>) -> Result<Config, ConfigError> {
        let text = crate::store::read_text(path).map_err(|e| ConfigError::Read {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Config::from_str(&text, path, preset)
    }

    /// Parses config text (`path` names it in errors and anchors `[source]`).
    /// A bad field is reported where it is written: in the preset table
    /// that set it, when one did, with its line.
    pub fn from_str(text: &str, path: &Path, preset: Option<&str>) -> Result<Config, ConfigError> {
        Config::from_merged(text, path, preset).map_err(|e| locate(e, text, preset))
    }

    fn from_merged(text: &str, path: &Path, preset: Option<&str>) -> Result<Config, ConfigError> {
        let p = path.display().to_string();
        let field = |field: &str, reason: String| ConfigError::Field {
            path: p.clone(),
            field: field.to_string(),
            reason,
            line: None,
        };
        let mut root: toml::Value = toml::from_str(text).map_err(|e| ConfigError::Syntax {
            path: p.clone(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let available = presets(&root);
        let chosen = match preset {
            Some(name) if !available.iter().any(|a| a == name) => {
                return Err(field(
                    "--preset",
                    format!(
                        "unknown preset `{name}` (this file defines: {})",
                        available.join(", ")
                    ),
                ));
            }
            Some(name) => name.to_string(),
            None if available.iter().any(|a| a == DEFAULT_PRESET) => DEFAULT_PRESET.to_string(),
            None => String::new(),
        };
        if !chosen.is_empty()
            && let Some(over) = root.get("preset").and_then(|t| t.get(&chosen)).cloned()
        {
            if !over.is_table() {
                return Err(field(
                    &format!("[preset.{chosen}]"),
                    "must be a table".into(),
                ));
            }
            merge(&mut root, &over);
        }
        let registry = stages::registry();
        let table = root.as_table().cloned().unwrap_or_default();
        for k in table.keys() {
            let known =
                KNOWN.contains(&k.as_str()) || registry.iter().any(|s| s.settings_table() == k);
            if !known {
                let mut all: Vec<&str> = KNOWN.to_vec();
                all.extend(registry.iter().map(|s| s.settings_table()));
                all.sort_unstable();
                all.dedup();
                return Err(field(
                    &format!("[{k}]"),
                    format!("unknown table (known: {})", all.join(", ")),
                ));
            }
        }
        fn section<T: serde::de::DeserializeOwned + Default>(
            t: &toml::map::Map<String, toml::Value>,
            name: &str,
            field: &dyn Fn(&str, String) -> ConfigError,
        ) -> Result<T, ConfigError> {
            match t.get(name) {
                None => Ok(T::default()),
                Some(v) => typed(name, v, field),
            }
        }
        let model_s: ModelSettings = section(&table, "model", &field)?;
        let model = Model {
            alpha: model_s.alpha,
            q: model_s.q,
            size_ratio: model_s.size_ratio,
            dt: model_s.dt,
        };
        model
            .validate()
            .map_err(|e| field(&format!("[model].{}", e.field()), e.to_string()))?;
        let model_params =
            crate::store::key::params_of(&model_s).map_err(|e| field("[model]", e.to_string()))?;
        let trim: TrimSettings = section(&table, "trim", &field)?;
        if !(0.0..1.0).contains(&trim.fraction) {
            return Err(field(
                "[trim].fraction",
                format!("{} must lie in [0, 1)", trim.fraction),
            ));
        }
        let cost: CostSettings = section(&table, "cost", &field)?;
        for (name, v) in [
            (
                "[cost].particle_steps_per_core_second",
                cost.particle_steps_per_core_second,
            ),
            (
                "[cost].analysis_samples_per_core_second",
                cost.analysis_samples_per_core_second,
            ),
            (
                "[cost].analysis_core_seconds_per_point",
                cost.analysis_core_seconds_per_point,
            ),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(field(name, "must be > 0".into()));
            }
        }
        let report: ReportSettings = section(&table, "report", &field)?;
        if let Some(i) = report.departures.iter().position(|d| d.trim().is_empty()) {
            return Err(field(
                "[report].departures",
                format!("entry {} is empty: each entry is one sentence", i + 1),
            ));
        }
        if table.contains_key("averages") {
            return Err(field(
                "[averages]",
                "has no settings; averaging follows [trim]".into(),
            ));
        }
        let source = match table.get("source") {
            None => None,
            Some(v) => {
                let s: SourceSettings = typed("source", v, &field)?;
                let base = path.parent().unwrap_or(Path::new(""));
                Some(base.join(s.averages))
            }
        };
        let campaign: CampaignSettings = section(&table, "campaign", &field)?;
        let chains = if source.is_some() {
            Vec::new()
        } else {
            if !table.contains_key("campaign") {
                return Err(field(
                    "[campaign]",
                    "missing: give a campaign or `[source] averages = \"file.csv\"`".into(),
                ));
            }
            chains_of(&campaign, &model, &field)?
        };
        let mut settings = BTreeMap::new();
        for s in &registry {
            let own = with_base(&table, s.settings_table());
            let params = s.settings(own.as_ref()).map_err(|e| {
                let at = match own.as_ref() {
                    Some(v) if is_serde_message(&e.reason) => {
                        let named = failing_field(&e.table, v, &|v| {
                            s.settings(Some(v)).err().map(|e| e.reason)
                        });
                        extended_at(&e.table, &named)
                    }
                    _ => format!("[{}]", e.table),
                };
                field(&at, e.reason)
            })?;
            settings.insert(s.name().to_string(), params);
        }
        if let Some(fits) = fits_of(&settings) {
            check_fit_window(&chains, fits, &field)?;
        }
        let slurm = match table.get("slurm") {
            None => None,
            Some(v) => Some(slurm_of(v, &field)?),
        };
        Ok(Config {
            path: path.to_path_buf(),
            preset: chosen,
            model,
            model_params,
            campaign,
            chains,
            source,
            trim,
            cost,
            report,
            settings,
            slurm,
        })
    }

    /// The registry stages with their settings.
    #[must_use]
    pub fn stages(&self) -> Vec<(&'static dyn DynStage, &StageSettings)> {
        stages::registry()
            .into_iter()
            .filter_map(|s| self.settings.get(s.name()).map(|p| (s, p)))
            .collect()
    }

    /// `[fits]`, as the plain scaling fits read it (`None` only for a
    /// registry without that stage).
    #[must_use]
    pub fn fits(&self) -> Option<&FitsSettings> {
        fits_of(&self.settings)
    }
}

fn fits_of(settings: &BTreeMap<String, StageSettings>) -> Option<&FitsSettings> {
    settings
        .get(<stages::fits_plain::FitsPlain as stages::Stage>::NAME)
        .and_then(StageSettings::get::<FitsSettings>)
}

/// Table `name` (value `v`) as a `T`; a value serde cannot take is named
/// by its own field (`[model].dt`, `[[campaign.group]][0].n`), so that the
/// error is reported at the line that writes it.
fn typed<T: serde::de::DeserializeOwned>(
    name: &str,
    v: &toml::Value,
    field: &dyn Fn(&str, String) -> ConfigError,
) -> Result<T, ConfigError> {
    v.clone().try_into().map_err(|e: toml::de::Error| {
        let at = failing_field(name, v, &|v| {
            v.clone()
                .try_into::<T>()
                .err()
                .map(|e| e.message().to_string())
        });
        field(&at, e.message().trim_end().to_string())
    })
}

/// Whether a settings error is serde's (a type, an unknown or a missing
/// field) rather than a stage's own check, whose reason names its fields.
fn is_serde_message(reason: &str) -> bool {
    [
        "invalid type",
        "unknown field",
        "missing field",
        "invalid value",
        "invalid length",
        "unknown variant",
    ]
    .iter()
    .any(|p| reason.starts_with(p))
}

/// A field found inside the table a settings table extends (`[fits]` seen
/// as `[fits_corrected].fits`) named in that table, where it is written.
fn extended_at(table: &str, named: &str) -> String {
    for (own, base) in presets::EXTENDS {
        if own != table {
            continue;
        }
        for (from, to) in [
            (format!("[{own}.{base}]"), format!("[{base}]")),
            (format!("[{own}].{base}"), format!("[{base}]")),
        ] {
            if let Some(r) = named.strip_prefix(&from) {
                return format!("{to}{r}");
            }
        }
    }
    named.to_string()
}

/// A fit window that holds no state point of the campaign would only show
/// up as an empty fit table after every simulation ran: refuse it at load.
/// Only the union of the windows is checked (φ in [phi_min, phi_max],
/// γ̇ ≤ the largest gdot_max): single windows may be empty by design, the
/// fits label them.
fn check_fit_window(
    chains: &[Chain],
    fits: &FitsSettings,
    field: &dyn Fn(&str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    if chains.is_empty() {
        return Ok(());
    }
    let (lo, hi) = (fits.phi_min, fits.phi_max);
    let gmax = fits
        .gdot_max
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    let inside = chains
        .iter()
        .any(|c| (lo..=hi).contains(&c.phi) && c.runs.iter().any(|r| r.gdot <= gmax));
    if inside {
        return Ok(());
    }
    let (plo, phi_hi) = chains
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| {
            (a.min(c.phi), b.max(c.phi))
        });
    let gmin = chains
        .iter()
        .flat_map(|c| c.runs.iter().map(|r| r.gdot))
        .fold(f64::INFINITY, f64::min);
    Err(field(
        "[fits]",
        format!(
            "empty fit window: no state point has φ in [{lo}, {hi}] and γ̇ ≤ {gmax:e} \
             (the campaign spans φ {plo}–{phi_hi}, γ̇ down to {gmin:e}); set phi_min, phi_max, gdot_max"
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str, preset: Option<&str>) -> Result<Config, ConfigError> {
        Config::from_str(text, Path::new("test.toml"), preset)
    }

    const BASE: &str = "[campaign]\n[[campaign.group]]\nn = [16]\nphi_linspace = [0.80, 0.84, 3]\ngdot = [1e-4, 1e-3]\n";

    #[test]
    fn chains_ladders_linspace_and_overrides() {
        let c = parse(
            &format!("{BASE}[[campaign.override]]\nphi = 0.84\ngdot = 1e-4\nstrain = 7.5\n"),
            None,
        )
        .expect("config");
        assert_eq!(c.chains.len(), 3);
        let phis: Vec<f64> = c.chains.iter().map(|ch| ch.phi).collect();
        // 0.80 + 0.04·i/2: the endpoints are exact, the middle within an ulp.
        assert!((phis[1] - 0.82).abs() < 1e-15 && phis[0].to_bits() == 0.80f64.to_bits());
        for ch in &c.chains {
            assert!(
                ch.runs[0].gdot > ch.runs[1].gdot,
                "γ̇ decreasing along a chain"
            );
        }
        let last = &c.chains[2];
        assert_eq!(
            last.runs[1].strain.to_bits(),
            7.5f64.to_bits(),
            "override hits its run"
        );
        let rule = StrainRule::default();
        assert_eq!(
            last.runs[0].strain.to_bits(),
            rule.strain(1e-3, 0.84).to_bits(),
            "others follow the rule"
        );
    }

    #[test]
    fn fits_corrected_and_logcorr_see_fits_and_their_own_grid() {
        // Without [fits_corrected]: the [fits] settings as its field, the
        // paper's corrected grid rule (γ̇_max >= 5e-6) applied to [fits].
        let c = parse(
            &format!("{BASE}[fits]\nphi_min = 0.83\ngdot_max = [1e-4, 1e-5, 5e-6, 1e-6, 5e-7]\n"),
            None,
        )
        .expect("config");
        let fc = c.settings["fits_corrected"]
            .get::<crate::pipeline::stages::fits_corrected::Settings>()
            .expect("fits_corrected's settings");
        // 0.83 parsed from the same literal: exact bits.
        assert_eq!(fc.fits.phi_min.to_bits(), 0.83f64.to_bits());
        assert_eq!(fc.grid(), [1e-4, 1e-5, 5e-6]);
        assert_eq!(fc.scan().gdot_max, [1e-4, 1e-5, 5e-6]);
        // The key parameters read back as the same settings.
        let parsed: crate::pipeline::stages::fits_corrected::Settings =
            c.settings["fits_corrected"]
                .params()
                .clone()
                .try_into()
                .expect("round trip");
        assert_eq!(parsed.grid(), fc.grid());
        assert_eq!(parsed.fits.phi_min.to_bits(), 0.83f64.to_bits());
        let lc = c.settings["logcorr"]
            .get::<crate::pipeline::stages::logcorr::Settings>()
            .expect("logcorr's settings");
        assert_eq!(lc.fits.phi_min.to_bits(), 0.83f64.to_bits());
        assert!(!lc.iterate);
        // Its own grid wins; a wrong field in it is refused by name.
        let c = parse(
            &format!("{BASE}[fits]\nphi_min = 0.83\n[fits_corrected]\ngdot_max = [1e-3]\n"),
            None,
        )
        .expect("config");
        let parsed = c.settings["fits_corrected"]
            .get::<crate::pipeline::stages::fits_corrected::Settings>()
            .expect("fits_corrected's settings");
        assert_eq!(parsed.grid(), [1e-3]);
        let e = parse(
            &format!("{BASE}[fits_corrected]\nphi_minimum = 0.8\n"),
            None,
        )
        .expect_err("unknown field");
        assert!(e.to_string().contains("phi_minimum"), "{e}");
    }

    #[test]
    fn a_preset_table_without_its_own_header_is_located_at_its_key() {
        // Dotted key under the preset's header, inline table, and the key
        // of an ancestor's inline table: each names the preset's table and
        // the line that sets it.
        for (tail, line) in [
            ("[preset.smoke]\ntrim.fraction = 1.5\n", 8),
            ("[preset.smoke]\ntrim = { fraction = 1.5 }\n", 8),
            ("[preset]\nsmoke.trim = { fraction = 1.5 }\n", 8),
        ] {
            let e = parse(&format!("{BASE}\n{tail}"), Some("smoke")).expect_err(tail);
            assert_eq!(
                e.to_string(),
                format!("test.toml:{line}: [preset.smoke.trim].fraction: 1.5 must lie in [0, 1)"),
                "{tail}"
            );
        }
    }

    #[test]
    fn a_wrongly_typed_field_is_named_at_its_own_line() {
        // (text, preset, expected message): the field and the line that
        // writes it, in the base or in the preset that sets it, in a table
        // of a stage's settings, in a nested table, in a group.
        let cases = [
            (
                format!("{BASE}[model]\nalpha = 2.0\ndt = \"0.1\"\n"),
                None,
                "test.toml:8: [model].dt: invalid type: string \"0.1\", expected f64",
            ),
            (
                format!("{BASE}[preset.x.model]\nalpha = 2.0\ndt = \"0.1\"\n"),
                Some("x"),
                "test.toml:8: [preset.x.model].dt: invalid type: string \"0.1\", expected f64",
            ),
            (
                format!("{BASE}[fits]\nphi_min = 0.83\nphi_max = \"high\"\n"),
                None,
                "test.toml:8: [fits].phi_max: invalid type: string \"high\", expected f64",
            ),
            (
                format!("{BASE}[campaign.strain]\nmin = 0.1\nmax = [1]\n"),
                None,
                "test.toml:8: [campaign.strain].max: invalid type: sequence, expected f64",
            ),
            (
                BASE.replace("gdot = [1e-4, 1e-3]", "gdot = [1e-4, \"fast\"]"),
                None,
                "test.toml:5: [[campaign.group]][0].gdot[1]: invalid type: string \"fast\", expected f64",
            ),
        ];
        for (text, preset, want) in cases {
            let e = parse(&text, preset).expect_err(want);
            assert_eq!(e.to_string(), want, "{text}");
        }
    }

    #[test]
    fn presets_merge_over_the_base_and_unknown_ones_are_refused() {
        let text = format!(
            "{BASE}[preset.small.campaign]\nsample_every = 0.01\n[preset.laptop.trim]\nfraction = 0.3\n"
        );
        let c = parse(&text, Some("small")).expect("small");
        assert_eq!(c.campaign.sample_every.to_bits(), 0.01f64.to_bits());
        assert_eq!(
            c.chains.len(),
            3,
            "groups survive a preset that does not name them"
        );
        let d = parse(&text, None).expect("default");
        assert_eq!(d.preset, "laptop");
        assert_eq!(d.trim.fraction.to_bits(), 0.3f64.to_bits());
        let e = parse(&text, Some("huge")).expect_err("unknown");
        assert!(
            e.to_string()
                .contains("unknown preset `huge` (this file defines: laptop, small)"),
            "{e}"
        );
    }

    /// `[report].departures` reaches the report and no stage: the stage
    /// settings (what the keys hash) are the same with and without it, an
    /// empty entry or an unknown field is refused, and the laptop preset
    /// declares the finite-size reading of the physics controls.
    #[test]
    fn report_departures_are_read_and_enter_no_stage() {
        let plain = parse(BASE, None).expect("base");
        assert!(plain.report.departures.is_empty());
        let with = parse(
            &format!("{BASE}[report]\ndepartures = [\"one seed\", \"Δt untested\"]\n"),
            None,
        )
        .expect("with [report]");
        assert_eq!(with.report.departures, ["one seed", "Δt untested"]);
        assert_eq!(with.settings, plain.settings);
        assert_eq!(with.model_params, plain.model_params);
        let empty = parse(&format!("{BASE}[report]\ndepartures = [\" \"]\n"), None)
            .expect_err("an empty entry");
        assert!(empty.to_string().contains("[report].departures"), "{empty}");
        let unknown = parse(&format!("{BASE}[report]\ndeparture = [\"x\"]\n"), None)
            .expect_err("an unknown field");
        assert!(unknown.to_string().contains("departure"), "{unknown}");
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipeline.toml");
        let laptop = Config::load(&path, Some("laptop")).expect("laptop");
        assert!(
            laptop
                .report
                .departures
                .iter()
                .any(|d| d.contains("runs at N = 2048")
                    && d.contains("55 ± 6 %")
                    && d.contains("3.7×")),
            "{:?}",
            laptop.report.departures
        );
    }

    #[test]
    fn the_shipped_presets_load() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipeline.toml");
        for p in ["smoke", "laptop", "paper"] {
            let c = Config::load(&path, Some(p)).unwrap_or_else(|e| panic!("{p}: {e}"));
            assert!(!c.chains.is_empty(), "{p} has no chains");
        }
        let paper = Config::load(&path, Some("paper")).expect("paper");
        // The paper's system size everywhere except the finite-size study
        // of Appendix A, which sits at φ = 0.8433 only.
        assert!(
            paper
                .chains
                .iter()
                .all(|c| c.n == 262_144 || c.phi.to_bits() == 0.8433f64.to_bits()),
            "a chain with N ≠ 262144 away from the finite-size φ"
        );
        assert!(
            paper.chains.iter().any(|c| c.n == 65_536),
            "Appendix A sizes missing"
        );
        // The window: φ = 0.835 (|δφ| = 0.00835) leaves it below
        // γ̇ = (0.00835/0.5)^{1/0.32} ≈ 2.8e-6; φ_J's neighbours never do.
        let ladder = |phi: f64| -> Vec<f64> {
            paper
                .chains
                .iter()
                .find(|c| c.n == 262_144 && (c.phi - phi).abs() < 1e-9)
                .map(|c| c.runs.iter().map(|r| r.gdot).collect())
                .unwrap_or_default()
        };
        assert_eq!(ladder(0.835), vec![1e-4, 5e-5, 2e-5, 1e-5, 5e-6]);
        let gd = ladder(0.8433);
        assert_eq!(
            (gd[0].to_bits(), gd[gd.len() - 1].to_bits()),
            (1e-4f64.to_bits(), 2e-8f64.to_bits())
        );
        // The hard-core group reaches the lowest rate at φ = 0.8425.
        assert_eq!(
            ladder(0.8425).last().map(|g| g.to_bits()),
            Some(2e-8f64.to_bits())
        );
        let laptop = Config::load(&path, Some("laptop")).expect("laptop");
        assert!(
            laptop
                .chains
                .iter()
                .any(|c| c.n == 512 && c.phi.to_bits() == 0.8433f64.to_bits()),
            "N = 512 in the finite-size group"
        );
        // The main grid at N = 2048: N = 512 doubled p below φ_J at the
        // lowest rate (the physics controls), so no chain of φ < 0.8433
        // outside the finite-size group runs at a smaller N.
        assert!(
            laptop
                .chains
                .iter()
                .filter(|c| c.phi < 0.8433)
                .all(|c| c.n == 2048),
            "a laptop chain below φ_J at N ≠ 2048"
        );
        assert!(
            paper
                .chains
                .iter()
                .all(|c| (c.phi / 0.8433 - 1.0).abs() <= 0.01),
            "φ within ±1 % of φ_J"
        );
    }

    /// The shipped file documents `[slurm]` as a commented example: once
    /// uncommented it must parse with the executor's own (deny-unknown) type,
    /// so the example cannot drift from the accepted keys.
    #[test]
    fn the_shipped_slurm_example_parses_and_paper_sets_mu_phi() {
        use super::slurm::SlurmConfig;
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipeline.toml");
        let text = std::fs::read_to_string(&path).expect("pipeline.toml");
        let block: String = text
            .lines()
            .skip_while(|l| l.trim() != "# [slurm]")
            .take_while(|l| l.starts_with('#'))
            .map(|l| format!("{}\n", l.trim_start_matches('#').trim_start()))
            .collect();
        let v: toml::Value = toml::from_str(&block).expect("example is TOML");
        let cfg: SlurmConfig = v
            .get("slurm")
            .expect("a [slurm] table")
            .clone()
            .try_into()
            .expect("every example key is accepted");
        assert_eq!(cfg.partition.as_deref(), Some("compute"));
        assert_eq!(cfg.bundle, Some(1));
        let paper = Config::load(&path, Some("paper")).expect("paper");
        let phi = paper.settings["mu_at_phiJ"]
            .get::<crate::analysis::mu_at_phij::MuAtPhiJSettings>()
            .and_then(|s| s.phi);
        // Written as the literal 0.8434: exact comparison of the parsed bits.
        assert_eq!(phi.map(f64::to_bits), Some(0.8434f64.to_bits()));
    }

    #[test]
    fn strain_rule_reproduces_paper_ranges() {
        let r = StrainRule::default();
        // (γ̇, far-from-φ_J range, at-φ_J range) from the paper's text, with
        // 25 % slack because the paper gives ranges, not a formula.
        let cases = [
            (1e-5, 10.0, 30.0),
            (1e-6, 2.0, 10.0),
            (1e-7, 0.5, 2.0),
            (2e-8, 0.5, 0.8),
        ];
        for (g, far, near) in cases {
            let sf = r.strain(g, 0.80);
            let sn = r.strain(g, r.phi_j);
            assert!((sf / far - 1.0).abs() < 0.25, "γ̇={g}: far {sf} vs {far}");
            assert!((sn / near - 1.0).abs() < 0.25, "γ̇={g}: near {sn} vs {near}");
            assert!(sn >= sf, "longer near φ_J");
        }
    }

    #[test]
    fn a_phi_window_narrows_the_ladder_and_first_runs_get_first_min() {
        // φ_J = 0.84, 1/zν = 0.5, x_cover = 1: |δφ| ≤ √γ̇, i.e. 0.01 at
        // 1e-4 and 0.001 at 1e-6.
        let text = "[campaign]\n[campaign.strain]\nfirst_min = 3.0\nmin = 0.1\nmax = 2.0\n\
            [[campaign.group]]\nn = [16]\nphi = [0.8405, 0.845, 0.86]\n\
            gdot = [1e-4, 1e-5, 1e-6]\n\
            window = { phi_j = 0.84, inv_znu = 0.5, x_cover = 1.0 }\n";
        let c = parse(text, None).expect("config");
        let ladders: Vec<(f64, Vec<f64>)> = c
            .chains
            .iter()
            .map(|ch| (ch.phi, ch.runs.iter().map(|r| r.gdot).collect()))
            .collect();
        // 0.8405 (δφ = 5e-4) stays at every rate; 0.845 (5e-3) only at 1e-4
        // (√1e-5 ≈ 3.2e-3 < 5e-3); 0.86 (0.02) never: no chain.
        assert_eq!(
            ladders,
            vec![(0.8405, vec![1e-4, 1e-5, 1e-6]), (0.845, vec![1e-4])]
        );
        for ch in &c.chains {
            // The rule's max is 2: only the first run is lifted to 3.
            assert_eq!(ch.runs[0].strain.to_bits(), 3.0f64.to_bits());
            assert!(ch.runs[1..].iter().all(|r| r.strain <= 2.0));
        }
        let bad = text.replace("x_cover = 1.0", "x_cover = -1.0");
        let e = parse(&bad, None).expect_err("negative x_cover");
        assert!(e.to_string().contains("window.x_cover"), "{e}");
        let bad = text.replace("first_min = 3.0", "first_min = -1.0");
        let e = parse(&bad, None).expect_err("negative first_min");
        assert!(e.to_string().contains("first_min"), "{e}");
    }
}
