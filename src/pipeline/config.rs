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

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::stages::{self, DynStage};
use crate::sim::Model;
use crate::store::Params;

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

/// The strain rule: strain(γ̇, φ) = clamp((far + (near − far)·e^{−|φ−φ_J|/width})
/// · (γ̇/reference_gdot)^exponent, min, max). Defaults reproduce the paper's
/// protocol ("Model and Simulation Method"): ~10–30 at γ̇ ≥ 1e-5, 2–10 at
/// 1e-6, 0.5–2 at 1e-7, 0.5–0.8 at 2e-8, longer nearer φ_J.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct StrainRule {
    /// Where runs are longest.
    pub phi_j: f64,
    /// The γ̇ at which `far` and `near` apply.
    pub reference_gdot: f64,
    /// Strain at `reference_gdot` far from φ_J.
    pub far: f64,
    /// Strain at `reference_gdot` at φ_J.
    pub near: f64,
    /// Strain ∝ γ̇^exponent (the paper's runs get shorter in strain, longer
    /// in time, as γ̇ falls).
    pub exponent: f64,
    /// φ distance over which `near` relaxes to `far`.
    pub width: f64,
    /// Bounds.
    pub min: f64,
    /// Bounds.
    pub max: f64,
    /// Least strain of a chain's first run, which starts from a random
    /// packing and must reach steady state before the trim ends (0: none).
    pub first_min: f64,
}

impl Default for StrainRule {
    fn default() -> Self {
        StrainRule {
            phi_j: 0.8433,
            reference_gdot: 1e-6,
            far: 2.0,
            near: 10.0,
            exponent: 0.7,
            width: 0.003,
            min: 0.5,
            max: 30.0,
            first_min: 0.0,
        }
    }
}

impl StrainRule {
    /// Total strain of the run at (γ̇, φ).
    #[must_use]
    pub fn strain(&self, gdot: f64, phi: f64) -> f64 {
        let w = (-(phi - self.phi_j).abs() / self.width).exp();
        let base = self.far + (self.near - self.far) * w;
        (base * (gdot / self.reference_gdot).powf(self.exponent)).clamp(self.min, self.max)
    }
}

/// Overrides the rule's strain at one state point (optionally one N/seed).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StrainOverride {
    /// φ of the run.
    pub phi: f64,
    /// γ̇ of the run.
    pub gdot: f64,
    /// Only this N (default: all).
    #[serde(default)]
    pub n: Option<u64>,
    /// Only this seed (default: all).
    #[serde(default)]
    pub seed: Option<u64>,
    /// The strain.
    pub strain: f64,
}

/// The paper's narrowing φ window (its Fig. params): a state point is
/// simulated only where the scaling variable x = δφ/γ̇^{1/zν} is small,
/// |φ − φ_J| ≤ x_cover·γ̇^{1/zν}, so that small-x expansions of the scaling
/// functions apply; the window shrinks as γ̇ falls.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PhiWindow {
    /// Centre of the window (the paper's φ_J = 0.84335).
    pub phi_j: f64,
    /// 1/zν (the paper's 0.32).
    pub inv_znu: f64,
    /// Largest |x| simulated.
    pub x_cover: f64,
}

impl PhiWindow {
    /// Whether (φ, γ̇) lies inside the window.
    #[must_use]
    pub fn contains(&self, phi: f64, gdot: f64) -> bool {
        (phi - self.phi_j).abs() <= self.x_cover * gdot.powf(self.inv_znu)
    }
}

/// A group of chains: every (N, φ, seed) gets the whole γ̇ ladder (or, with
/// a `window`, the part of it inside the window).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Group {
    /// System sizes.
    pub n: Vec<u64>,
    /// Packing fractions (listed).
    #[serde(default)]
    pub phi: Vec<f64>,
    /// Packing fractions as `[from, to, count]` (inclusive, evenly spaced),
    /// added to `phi`.
    #[serde(default)]
    pub phi_linspace: Option<(f64, f64, u64)>,
    /// The γ̇ ladder (run in decreasing order).
    pub gdot: Vec<f64>,
    /// Seeds (default: the campaign's).
    #[serde(default)]
    pub seeds: Option<Vec<u64>>,
    /// This group's strain rule (default: the campaign's), e.g. long runs
    /// far below φ_J for the hard-core limit.
    #[serde(default)]
    pub strain: Option<StrainRule>,
    /// Keep only the state points inside this φ window. A chain's ladder
    /// then ends where its φ leaves the window (it only narrows with γ̇);
    /// a φ outside at every γ̇ gets no chain.
    #[serde(default)]
    pub window: Option<PhiWindow>,
}

/// `[campaign]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CampaignSettings {
    /// Default seeds of every group.
    pub seeds: Vec<u64>,
    /// Strain between samples.
    pub sample_every: f64,
    /// Wall seconds between checkpoints of a running simulation.
    pub checkpoint_every_s: f64,
    /// The strain rule.
    pub strain: StrainRule,
    /// Per-state-point strain overrides.
    #[serde(rename = "override")]
    pub overrides: Vec<StrainOverride>,
    /// The chains.
    pub group: Vec<Group>,
}

impl Default for CampaignSettings {
    fn default() -> Self {
        CampaignSettings {
            seeds: vec![1],
            sample_every: 1e-3,
            checkpoint_every_s: 300.0,
            strain: StrainRule::default(),
            overrides: Vec::new(),
            group: Vec::new(),
        }
    }
}

/// `[model]`; defaults are the paper's model.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ModelSettings {
    /// Elasticity parameter Q (k_d = 1/Q).
    pub q: f64,
    /// Elastic exponent α.
    pub alpha: f64,
    /// d_b/d_s.
    pub size_ratio: f64,
    /// Time step.
    pub dt: f64,
}

impl Default for ModelSettings {
    fn default() -> Self {
        let m = Model::default();
        ModelSettings {
            q: m.q,
            alpha: m.alpha,
            size_ratio: m.size_ratio,
            dt: m.dt,
        }
    }
}

/// `[trim]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TrimSettings {
    /// Fraction of each run's strain discarded as transient (paper: 20 %).
    pub fraction: f64,
}

impl Default for TrimSettings {
    fn default() -> Self {
        TrimSettings { fraction: 0.2 }
    }
}

/// `[cost]`: how `--dry-run` turns particle-steps into core-hours.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CostSettings {
    /// Engine throughput per core. Used unless the store holds a
    /// measurement (`bench.json`, written by `jamming bench`).
    pub particle_steps_per_core_second: f64,
}

impl Default for CostSettings {
    fn default() -> Self {
        // Measured: see `jamming bench`; a conservative single-core figure
        // for N ≈ 1000 at φ ≈ φ_J on the 2-core development machine.
        CostSettings {
            particle_steps_per_core_second: 5.0e6,
        }
    }
}

/// `[source]`: analyse averages from another code instead of simulating.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SourceSettings {
    /// CSV with header `phi,gdot,N,p,p_err,sigma,sigma_err` (relative to
    /// the config file).
    pub averages: PathBuf,
}

/// One run of a chain.
#[derive(Debug, Clone, PartialEq)]
pub struct RunPlan {
    /// Strain rate.
    pub gdot: f64,
    /// Strain added by this run.
    pub strain: f64,
}

/// A chain: one (N, φ, seed), γ̇ decreasing, each run starting from the
/// previous one's final configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// Particles.
    pub n: u64,
    /// Packing fraction.
    pub phi: f64,
    /// Seed of the random initial configuration.
    pub seed: u64,
    /// The runs, γ̇ decreasing.
    pub runs: Vec<RunPlan>,
}

impl Chain {
    /// Stable identifier (also the unit id of `jamming exec`).
    #[must_use]
    pub fn id(&self) -> String {
        format!("chain/N={}/phi={:?}/seed={}", self.n, self.phi, self.seed)
    }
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
    /// Settings of each registry stage, by stage name.
    pub stage_settings: BTreeMap<String, Params>,
    /// `[slurm]`, parsed and checked at load (the command line may still
    /// override each field at submission).
    pub slurm: Option<crate::pipeline::executor::slurm::SlurmConfig>,
}

/// Settings tables that extend another: `[fits_corrected]` and `[logcorr]`
/// hold only what is theirs (the corrected grid, the selection option) and
/// see `[fits]` (φ window, starts, optimiser) as their field `fits`, so the
/// shared settings are written once and still enter their keys.
const EXTENDS: [(&str, &str); 2] = [("fits_corrected", "fits"), ("logcorr", "fits")];

/// A stage's settings table, with the table it extends (see [`EXTENDS`])
/// inserted as its field of that name unless written there explicitly;
/// `None` when neither is present (the stage's defaults).
fn with_base(table: &toml::map::Map<String, toml::Value>, name: &str) -> Option<toml::Value> {
    let own = table.get(name).cloned();
    let Some(&(_, base)) = EXTENDS.iter().find(|(n, _)| *n == name) else {
        return own;
    };
    let Some(base_value) = table.get(base).cloned() else {
        return own;
    };
    let mut t = match own {
        Some(toml::Value::Table(t)) => t,
        // Not a table: the stage reports the type error itself.
        Some(other) => return Some(other),
        None => toml::map::Map::new(),
    };
    t.entry(base.to_owned()).or_insert(base_value);
    Some(toml::Value::Table(t))
}

const KNOWN: [&str; 8] = [
    "model", "campaign", "source", "trim", "cost", "preset", "averages", "slurm",
];

fn merge(base: &mut toml::Value, over: &toml::Value) {
    match (base, over) {
        (toml::Value::Table(b), toml::Value::Table(o)) => {
            for (k, v) in o {
                match b.get_mut(k) {
                    Some(bv) if bv.is_table() && v.is_table() => merge(bv, v),
                    _ => {
                        b.insert(k.clone(), v.clone());
                    }
                }
            }
        }
        (b, o) => *b = o.clone(),
    }
}

/// The presets a file defines.
#[must_use]
pub fn presets(root: &toml::Value) -> Vec<String> {
    root.get("preset")
        .and_then(toml::Value::as_table)
        .map(|t| t.keys().cloned().collect())
        .unwrap_or_default()
}

impl Config {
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
            None if available.iter().any(|a| a == "laptop") => "laptop".to_string(),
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
                Some(v) => v.clone().try_into().map_err(|e: toml::de::Error| {
                    field(&format!("[{name}]"), e.message().trim_end().to_string())
                }),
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
            .map_err(|e| field("[model]", e.to_string()))?;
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
        if !(cost.particle_steps_per_core_second.is_finite()
            && cost.particle_steps_per_core_second > 0.0)
        {
            return Err(field(
                "[cost].particle_steps_per_core_second",
                "must be > 0".into(),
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
                let s: SourceSettings = v.clone().try_into().map_err(|e: toml::de::Error| {
                    field("[source]", e.message().trim_end().to_string())
                })?;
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
        let mut stage_settings = BTreeMap::new();
        for s in &registry {
            let own = with_base(&table, s.settings_table());
            let params = s
                .settings(own.as_ref())
                .map_err(|e| field(&format!("[{}]", e.table), e.reason))?;
            stage_settings.insert(s.name().to_string(), params);
        }
        check_fit_window(&chains, &stage_settings, &field)?;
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
            stage_settings,
            slurm,
        })
    }

    /// The registry stages with their settings.
    #[must_use]
    pub fn stages(&self) -> Vec<(&'static dyn DynStage, &Params)> {
        stages::registry()
            .into_iter()
            .filter_map(|s| self.stage_settings.get(s.name()).map(|p| (s, p)))
            .collect()
    }
}

/// `e` with its field named where the file sets it (the chosen preset's
/// table when the preset defines it, else the base table) and that table's
/// (or key's) line. Errors that are not about a field pass unchanged.
fn locate(e: ConfigError, text: &str, preset: Option<&str>) -> ConfigError {
    let ConfigError::Field {
        path,
        field,
        reason,
        line: None,
    } = e
    else {
        return e;
    };
    let unchanged = |field: String, reason: String| ConfigError::Field {
        path: path.clone(),
        field,
        reason,
        line: None,
    };
    let Ok(root) = toml::from_str::<toml::Value>(text) else {
        return unchanged(field, reason);
    };
    // `[[a.b]][i]rest`, `[a.b]rest`, or anything else (`--preset`).
    let (array, table, index, rest) = if let Some(r) = field.strip_prefix("[[") {
        let Some((t, after)) = r.split_once("]]") else {
            return unchanged(field, reason);
        };
        let (idx, rest) = match after
            .strip_prefix('[')
            .and_then(|a| a.split_once(']'))
            .and_then(|(i, rest)| i.parse::<usize>().ok().map(|i| (Some(i), rest)))
        {
            Some(x) => x,
            None => (None, after),
        };
        (true, t.to_string(), idx, rest.to_string())
    } else if let Some(r) = field.strip_prefix('[') {
        let Some((t, rest)) = r.split_once(']') else {
            return unchanged(field, reason);
        };
        (false, t.to_string(), None, rest.to_string())
    } else {
        return unchanged(field, reason);
    };
    let available = presets(&root);
    let chosen = match preset {
        Some(p) => Some(p.to_string()),
        None => available
            .iter()
            .any(|a| a == "laptop")
            .then(|| "laptop".into()),
    };
    let keys: Vec<&str> = table.split('.').collect();
    let walk = |v: &toml::Value, path: &[&str]| {
        let mut cur = v;
        for k in path {
            cur = cur.get(*k)?;
        }
        Some(cur.clone())
    };
    // The first key of `rest` (`.min`, `.n[0]` → `min`, `n`).
    let leaf: Option<String> = rest
        .strip_prefix('.')
        .map(|r| r.split(['.', '[']).next().unwrap_or("").to_string())
        .filter(|l| !l.is_empty());
    let over = chosen
        .as_deref()
        .and_then(|c| root.get("preset").and_then(|p| p.get(c)).cloned());
    let in_preset = over.as_ref().is_some_and(|o| match walk(o, &keys) {
        None => false,
        // An array of tables is replaced whole by a preset; a table only
        // where the preset sets the key.
        Some(_) if array => true,
        Some(t) => leaf.as_ref().is_none_or(|l| t.get(l.as_str()).is_some()),
    });
    let full = match (&chosen, in_preset) {
        (Some(c), true) => format!("preset.{c}.{table}"),
        _ => table.clone(),
    };
    let header = if array {
        format!("[[{full}]]")
    } else {
        format!("[{full}]")
    };
    let lines: Vec<&str> = text.lines().collect();
    let is_header = |l: &str| {
        let t = l.trim_start();
        t.starts_with('[')
    };
    let strip = |l: &str| l.split('#').next().unwrap_or("").trim().replace(' ', "");
    let want = header.replace(' ', "");
    let mut at = None;
    let mut seen = 0usize;
    for (i, l) in lines.iter().enumerate() {
        if strip(l) == want {
            if !array || index.is_none_or(|k| k == seen) {
                at = Some(i);
                break;
            }
            seen += 1;
        }
    }
    // The key's own line inside its table, when it is written there.
    let line = at.map(|h| {
        leaf.as_ref()
            .and_then(|k| {
                lines[h + 1..]
                    .iter()
                    .take_while(|l| !is_header(l))
                    .position(|l| {
                        let t = l.trim_start();
                        t.strip_prefix(k.as_str())
                            .is_some_and(|r| r.trim_start().starts_with('='))
                    })
                    .map(|j| h + 1 + j)
            })
            .unwrap_or(h)
            + 1
    });
    // A table without its own header, set by dotted keys (`trim.fraction
    // = …` under `[preset.smoke]`) or as an inline table (`trim = {…}`).
    let line = line.or_else(|| {
        (!array)
            .then(|| dotted_line(&lines, &full, leaf.as_deref()))
            .flatten()
    });
    let index_part = index.map_or_else(String::new, |i| format!("[{i}]"));
    ConfigError::Field {
        path,
        field: format!("{header}{index_part}{rest}"),
        reason,
        line,
    }
}

/// 1-based line where table `table` (dotted, e.g. `preset.smoke.trim`) or
/// its key `leaf` is set through a dotted key or an inline table under a
/// header of one of its ancestors (or before any header); the most specific
/// match first.
fn dotted_line(lines: &[&str], table: &str, leaf: Option<&str>) -> Option<usize> {
    let strip = |l: &str| l.split('#').next().unwrap_or("").trim().replace(' ', "");
    let is_header = |l: &str| l.trim_start().starts_with('[');
    let parts: Vec<&str> = table.split('.').collect();
    for k in (0..parts.len()).rev() {
        let body_start = if k == 0 {
            0
        } else {
            let want = format!("[{}]", parts[..k].join("."));
            match lines.iter().position(|l| strip(l) == want) {
                Some(h) => h + 1,
                None => continue,
            }
        };
        let body: Vec<(usize, String)> = lines[body_start..]
            .iter()
            .take_while(|l| !is_header(l))
            .enumerate()
            .map(|(j, l)| (body_start + j, strip(l)))
            .collect();
        let rel = parts[k..].join(".");
        let mut candidates = Vec::new();
        if let Some(l) = leaf {
            candidates.push(format!("{rel}.{l}="));
        }
        candidates.push(format!("{rel}="));
        for c in &candidates {
            if let Some((i, _)) = body.iter().find(|(_, l)| l.starts_with(c.as_str())) {
                return Some(i + 1);
            }
        }
    }
    None
}

fn check_rule(
    r: &StrainRule,
    name: &str,
    field: &dyn Fn(&str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    for (n, v) in [
        ("reference_gdot", r.reference_gdot),
        ("far", r.far),
        ("near", r.near),
        ("width", r.width),
        ("min", r.min),
        ("max", r.max),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(field(
                &format!("{name}.{n}"),
                format!("{v} must be finite and > 0"),
            ));
        }
    }
    if r.min > r.max {
        return Err(field(
            &format!("{name}.min"),
            format!("{} exceeds max = {}", r.min, r.max),
        ));
    }
    check_first_min(r, name, field)
}

fn check_first_min(
    r: &StrainRule,
    name: &str,
    field: &dyn Fn(&str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    if r.first_min.is_finite() && r.first_min >= 0.0 {
        Ok(())
    } else {
        Err(field(
            &format!("{name}.first_min"),
            format!("{} must be finite and >= 0", r.first_min),
        ))
    }
}

/// `[slurm]` with the executor's own (deny-unknown) type and its script
/// checks, so a bad value exits 2 at load, not at submission.
fn slurm_of(
    v: &toml::Value,
    field: &dyn Fn(&str, String) -> ConfigError,
) -> Result<crate::pipeline::executor::slurm::SlurmConfig, ConfigError> {
    let cfg: crate::pipeline::executor::slurm::SlurmConfig = v
        .clone()
        .try_into()
        .map_err(|e: toml::de::Error| field("[slurm]", e.message().trim_end().to_string()))?;
    if let Err(e) = crate::pipeline::executor::slurm::script::validate(&cfg.sbatch_options()) {
        return Err(field(
            &format!("[slurm].{}", e.field),
            format!("{:?}: {}", e.value, e.reason),
        ));
    }
    if cfg.bundle == Some(0) {
        return Err(field("[slurm].bundle", "must be at least 1".into()));
    }
    Ok(cfg)
}

/// A fit window that holds no state point of the campaign would only show
/// up as an empty fit table after every simulation ran: refuse it at load.
/// Only the union of the windows is checked (φ in [phi_min, phi_max],
/// γ̇ ≤ the largest gdot_max): single windows may be empty by design, the
/// fits label them.
fn check_fit_window(
    chains: &[Chain],
    settings: &BTreeMap<String, Params>,
    field: &dyn Fn(&str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    let Some(fits) = settings.get(<stages::fits_plain::FitsPlain as stages::Stage>::NAME) else {
        return Ok(());
    };
    if chains.is_empty() {
        return Ok(());
    }
    let num = |k: &str| fits.get(k).and_then(toml::Value::as_float);
    let (Some(lo), Some(hi)) = (num("phi_min"), num("phi_max")) else {
        return Ok(());
    };
    let gmax = fits
        .get("gdot_max")
        .and_then(toml::Value::as_array)
        .map(|a| {
            a.iter()
                .filter_map(toml::Value::as_float)
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .unwrap_or(f64::INFINITY);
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

/// The smallest box the engine accepts: two interaction ranges (largest
/// diameter plus the neighbour-list skin), as `Simulation::new` checks it.
fn box_error(model: &Model, n: u64, phi: f64) -> Option<String> {
    let n_us = usize::try_from(n).ok()?;
    let l = model.box_side(n_us, phi);
    let d_max = crate::sim::units::D_SMALL * model.size_ratio.max(1.0);
    let needed = 2.0 * (d_max + crate::sim::simulation::SKIN);
    (l < needed).then(|| {
        format!(
            "N={n} at φ={phi}: box side L = {l:.3} is smaller than two interaction ranges \
             (needs >= {needed:.3}); use more particles or a lower φ"
        )
    })
}

fn chains_of(
    c: &CampaignSettings,
    model: &Model,
    field: &dyn Fn(&str, String) -> ConfigError,
) -> Result<Vec<Chain>, ConfigError> {
    let pos = |name: &str, v: f64| -> Result<(), ConfigError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(field(name, format!("{v} must be finite and > 0")))
        }
    };
    pos("[campaign].sample_every", c.sample_every)?;
    pos("[campaign].checkpoint_every_s", c.checkpoint_every_s)?;
    let r = &c.strain;
    if r.min > r.max {
        return Err(field(
            "[campaign.strain].min",
            format!("{} exceeds max = {}", r.min, r.max),
        ));
    }
    check_first_min(r, "[campaign.strain]", field)?;
    if c.group.is_empty() {
        return Err(field(
            "[[campaign.group]]",
            "no groups: the campaign has no chains".into(),
        ));
    }
    for (i, o) in c.overrides.iter().enumerate() {
        pos(&format!("[[campaign.override]][{i}].strain"), o.strain)?;
    }
    let mut used = vec![false; c.overrides.len()];
    let mut chains: Vec<Chain> = Vec::new();
    let mut seen: BTreeMap<(u64, u64, u64, u64), usize> = BTreeMap::new();
    for (gi, g) in c.group.iter().enumerate() {
        let f = |name: &str| format!("[[campaign.group]][{gi}].{name}");
        if g.n.is_empty() {
            return Err(field(&f("n"), "empty list".into()));
        }
        for (i, &n) in g.n.iter().enumerate() {
            if n < 2 || n % 2 != 0 {
                return Err(field(
                    &format!("{}[{i}]", f("n")),
                    format!("{n}: N must be even and >= 2 (half small, half big disks)"),
                ));
            }
        }
        let mut phis = g.phi.clone();
        if let Some((a, b, k)) = g.phi_linspace {
            if k < 2 {
                return Err(field(&f("phi_linspace"), format!("count {k} must be >= 2")));
            }
            phis.extend((0..k).map(|i| a + (b - a) * i as f64 / (k - 1) as f64));
        }
        if phis.is_empty() {
            return Err(field(&f("phi"), "no packing fractions".into()));
        }
        for (i, &phi) in phis.iter().enumerate() {
            if !(phi.is_finite() && phi > 0.0 && phi < 1.0) {
                return Err(field(
                    &format!("{}[{i}]", f("phi")),
                    format!("{phi}: φ must lie in (0, 1)"),
                ));
            }
        }
        if g.gdot.is_empty() {
            return Err(field(&f("gdot"), "empty γ̇ ladder".into()));
        }
        for (i, &gd) in g.gdot.iter().enumerate() {
            if !(gd.is_finite() && gd > 0.0) {
                return Err(field(
                    &format!("{}[{i}]", f("gdot")),
                    format!("{gd}: γ̇ must be finite and > 0"),
                ));
            }
        }
        if let Some(gr) = &g.strain {
            check_rule(gr, &f("strain"), field)?;
        }
        for (i, &n) in g.n.iter().enumerate() {
            for &phi in &phis {
                for &gdot in &g.gdot {
                    let point = crate::sim::StatePoint {
                        n: usize::try_from(n).unwrap_or(usize::MAX),
                        phi,
                        gdot,
                    };
                    point
                        .validate()
                        .map_err(|e| field(&format!("{}[{i}]", f("n")), e.to_string()))?;
                }
                if let Some(reason) = box_error(model, n, phi) {
                    return Err(field(&format!("{}[{i}]", f("n")), reason));
                }
            }
        }
        if let Some(w) = &g.window {
            for (n, v) in [("x_cover", w.x_cover), ("inv_znu", w.inv_znu)] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(field(
                        &f(&format!("window.{n}")),
                        format!("{v} must be finite and > 0"),
                    ));
                }
            }
            if !(w.phi_j.is_finite() && w.phi_j > 0.0 && w.phi_j < 1.0) {
                return Err(field(
                    &f("window.phi_j"),
                    format!("{}: φ_J must lie in (0, 1)", w.phi_j),
                ));
            }
        }
        let mut ladder = g.gdot.clone();
        ladder.sort_by(|a, b| b.total_cmp(a));
        let seeds = g.seeds.clone().unwrap_or_else(|| c.seeds.clone());
        if seeds.is_empty() {
            return Err(field(&f("seeds"), "empty list".into()));
        }
        for &n in &g.n {
            for &phi in &phis {
                for &seed in &seeds {
                    let mut runs = Vec::new();
                    for &gdot in &ladder {
                        if g.window.as_ref().is_some_and(|w| !w.contains(phi, gdot)) {
                            // The window only narrows as γ̇ falls: the
                            // chain ends here.
                            break;
                        }
                        let k = (n, phi.to_bits(), gdot.to_bits(), seed);
                        if let Some(prev) = seen.insert(k, gi) {
                            return Err(field(
                                &f("gdot"),
                                if prev == gi {
                                    format!(
                                        "duplicate state point φ={phi}, γ̇={gdot}, N={n}, seed={seed} (listed twice)"
                                    )
                                } else {
                                    format!(
                                        "duplicate state point φ={phi}, γ̇={gdot}, N={n}, seed={seed} (also in group {prev})"
                                    )
                                },
                            ));
                        }
                        let hit = c.overrides.iter().position(|o| {
                            o.phi.to_bits() == phi.to_bits()
                                && o.gdot.to_bits() == gdot.to_bits()
                                && o.n.is_none_or(|x| x == n)
                                && o.seed.is_none_or(|x| x == seed)
                        });
                        if let Some(i) = hit {
                            used[i] = true;
                        }
                        let rule = g.strain.as_ref().unwrap_or(r);
                        let strain = hit.map_or_else(
                            || {
                                let s = rule.strain(gdot, phi);
                                // A random start must reach steady state.
                                if runs.is_empty() {
                                    s.max(rule.first_min)
                                } else {
                                    s
                                }
                            },
                            |i| c.overrides[i].strain,
                        );
                        runs.push(RunPlan { gdot, strain });
                    }
                    if !runs.is_empty() {
                        chains.push(Chain { n, phi, seed, runs });
                    }
                }
            }
        }
    }
    if let Some(i) = used.iter().position(|u| !u) {
        let o = &c.overrides[i];
        let only = match (o.n, o.seed) {
            (None, None) => String::new(),
            (Some(n), None) => format!(", N={n}"),
            (None, Some(s)) => format!(", seed={s}"),
            (Some(n), Some(s)) => format!(", N={n}, seed={s}"),
        };
        return Err(field(
            &format!("[[campaign.override]][{i}]"),
            format!(
                "φ={}, γ̇={}{only} matches no state point of the campaign (φ and γ̇ must equal a group's values exactly)",
                o.phi, o.gdot
            ),
        ));
    }
    // Chains sharing (N, φ, seed) across groups would share a random start
    // but not a ladder: ambiguous; refuse.
    let mut ids = BTreeSet::new();
    for ch in &chains {
        if !ids.insert(ch.id()) {
            return Err(field(
                "[[campaign.group]]",
                format!(
                    "duplicate state point: chain {} appears in two groups",
                    ch.id()
                ),
            ));
        }
    }
    Ok(chains)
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
        let fc = &c.stage_settings["fits_corrected"];
        assert_eq!(fc["fits"]["phi_min"].as_float(), Some(0.83));
        let parsed: crate::pipeline::stages::fits_corrected::Settings =
            fc.clone().try_into().expect("round trip");
        assert_eq!(parsed.grid(), [1e-4, 1e-5, 5e-6]);
        assert_eq!(parsed.scan().gdot_max, [1e-4, 1e-5, 5e-6]);
        assert_eq!(
            c.stage_settings["logcorr"]["fits"]["phi_min"].as_float(),
            Some(0.83)
        );
        assert_eq!(
            c.stage_settings["logcorr"]["iterate"].as_bool(),
            Some(false)
        );
        // Its own grid wins; a wrong field in it is refused by name.
        let c = parse(
            &format!("{BASE}[fits]\nphi_min = 0.83\n[fits_corrected]\ngdot_max = [1e-3]\n"),
            None,
        )
        .expect("config");
        let parsed: crate::pipeline::stages::fits_corrected::Settings =
            c.stage_settings["fits_corrected"]
                .clone()
                .try_into()
                .expect("round trip");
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
        use crate::pipeline::executor::slurm::SlurmConfig;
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
        let phi = paper.stage_settings["mu_at_phiJ"]
            .get("phi")
            .and_then(toml::Value::as_float);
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
