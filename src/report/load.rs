//! Assembling a [`ReportInput`] from the store for one campaign: the plan
//! names every stage run's key; cached outputs are read, nothing is run.

use std::collections::{BTreeMap, BTreeSet};

use super::ReportError;
use super::frame::{fmt_num, sig3};
use super::input::{ReportInput, StageRecord};
use crate::pipeline::config::Config;
use crate::pipeline::{Plan, Status};
use crate::store::Store;

/// Stages whose outputs are per-run time series: only their provenance
/// (keys, wall time) enters the report, not their tables.
const PER_RUN: [&str; 2] = ["simulate", "trim"];

fn add(m: &mut Vec<(String, String)>, k: &str, v: impl Into<String>) {
    m.push((k.to_string(), v.into()));
}

/// The campaign as configured, for the report's "Campaign" section.
#[must_use]
pub fn campaign_of(config: &Config) -> Vec<(String, String)> {
    let mut m: Vec<(String, String)> = Vec::new();
    add(
        &mut m,
        "preset",
        if config.preset.is_empty() {
            "(none)".into()
        } else {
            config.preset.clone()
        },
    );
    add(&mut m, "config file", config.path.display().to_string());
    let md = &config.model;
    add(
        &mut m,
        "model",
        format!(
            "α = {}, Q = {}, size ratio = {}, Δt = {} (bidisperse 50/50, frictionless)",
            fmt_num(md.alpha),
            fmt_num(md.q),
            fmt_num(md.size_ratio),
            fmt_num(md.dt)
        ),
    );
    if let Some(src) = &config.source {
        add(
            &mut m,
            "averages source",
            format!("imported from {}", src.display()),
        );
    }
    let list = |mut v: Vec<f64>, desc: bool| {
        v.sort_by(|a, b| if desc { b.total_cmp(a) } else { a.total_cmp(b) });
        v.dedup();
        v.into_iter().map(fmt_num).collect::<Vec<_>>().join(", ")
    };
    if !config.chains.is_empty() {
        let ns: Vec<f64> = config.chains.iter().map(|c| c.n as f64).collect();
        add(&mut m, "N (configured)", list(ns, false));
        add(
            &mut m,
            "φ (configured)",
            list(config.chains.iter().map(|c| c.phi).collect(), false),
        );
        let g: Vec<f64> = config
            .chains
            .iter()
            .flat_map(|c| c.runs.iter().map(|r| r.gdot))
            .collect();
        add(&mut m, "γ̇ ladder (configured)", list(g, true));
        add(&mut m, "chains", config.chains.len().to_string());
        let seeds: BTreeSet<u64> = config.chains.iter().map(|c| c.seed).collect();
        add(
            &mut m,
            "seeds",
            seeds
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(", "),
        );
        let mut per: BTreeMap<String, (f64, f64, f64)> = BTreeMap::new();
        for r in config.chains.iter().flat_map(|c| &c.runs) {
            let e = per
                .entry(format!("{:030.20}", 1.0 / r.gdot))
                .or_insert((r.gdot, r.strain, r.strain));
            e.1 = e.1.min(r.strain);
            e.2 = e.2.max(r.strain);
        }
        let txt = per
            .values()
            .map(|(g, lo, hi)| {
                if (hi - lo).abs() <= 1e-12 * hi.abs() {
                    format!("γ̇ {}: {}", fmt_num(*g), sig3(*lo))
                } else {
                    format!("γ̇ {}: {}–{}", fmt_num(*g), sig3(*lo), sig3(*hi))
                }
            })
            .collect::<Vec<_>>()
            .join("; ");
        add(&mut m, "total strain per γ̇ (configured)", txt);
    }
    add(
        &mut m,
        "trimmed transient",
        format!("first {} of each run", fmt_num(config.trim.fraction)),
    );
    m
}

/// The stage settings, flattened to `stage.key` → value (numbers as the
/// tables print them, arrays comma-separated): each stage's typed settings
/// as their key parameters serialise them, so the report lists what the
/// stage keys hash.
#[must_use]
pub fn settings_of(config: &Config) -> BTreeMap<String, String> {
    fn text(v: &toml::Value) -> String {
        match v {
            toml::Value::Float(f) => fmt_num(*f),
            #[allow(clippy::cast_precision_loss)]
            toml::Value::Integer(i) => fmt_num(*i as f64),
            toml::Value::String(s) => s.clone(),
            toml::Value::Array(a) => a.iter().map(text).collect::<Vec<_>>().join(", "),
            other => other.to_string(),
        }
    }
    let mut out = BTreeMap::new();
    for (stage, settings) in &config.settings {
        if let toml::Value::Table(t) = settings.params() {
            for (k, v) in t {
                out.insert(format!("{stage}.{k}"), text(v));
            }
        }
    }
    out
}

/// Reads every finished stage output the plan names (per-run stages: their
/// provenance only). Stages not yet run are listed in the campaign section
/// and their figures say "no data".
///
/// # Errors
/// When a stored file the plan says exists cannot be read.
pub fn from_store(store: &Store, plan: &Plan, config: &Config) -> Result<ReportInput, ReportError> {
    let mut input = ReportInput {
        program_version: env!("CARGO_PKG_VERSION").to_string(),
        campaign: campaign_of(config),
        settings: settings_of(config),
        declared_departures: config.report.departures.clone(),
        ..ReportInput::default()
    };
    let mut missing: BTreeSet<String> = BTreeSet::new();
    for item in &plan.items {
        let (Some(key), true) = (
            &item.key,
            matches!(item.status, Status::Cached | Status::Stale),
        ) else {
            missing.insert(item.stage.clone());
            continue;
        };
        let read_err = |e: crate::store::StoreError| ReportError::Read {
            stage: item.stage.clone(),
            key: key.to_string(),
            reason: e.to_string(),
        };
        if PER_RUN.contains(&item.stage.as_str()) {
            let p = store.provenance(&item.stage, key).map_err(read_err)?;
            input.provenance.push(StageRecord {
                stage: p.stage.clone(),
                table: item.label.clone(),
                key: p.key.to_string(),
                stage_version: p.stage_version.clone(),
                program_version: p.program_version.clone(),
                wall_s: p.wall_s,
                threads: p.threads,
                created_at: p.created_at,
                content_hash: p.content_hash.clone(),
            });
            continue;
        }
        let (tables, prov) = store.read_output(&item.stage, key).map_err(read_err)?;
        for t in &tables {
            input.add_table(t, Some(&prov));
        }
    }
    super::figures::forecast::add_budget(
        &mut input,
        config,
        &crate::pipeline::pricing::Pricing::of(store, config),
    );
    if !missing.is_empty() {
        add(
            &mut input.campaign,
            "stages not yet run",
            missing.into_iter().collect::<Vec<_>>().join(", "),
        );
    }
    Ok(input)
}
