//! `jamming presets`: the presets a pipeline.toml defines, each with its
//! size and cost, and the comment above it in the file.

use std::path::PathBuf;

use jamming::pipeline::config;

use super::Global;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The campaign file.
    #[arg(long, default_value = "pipeline.toml")]
    pub config: PathBuf,
    /// One JSON array instead of text.
    #[arg(long)]
    pub json: bool,
}

/// The first sentence of the comment block right above the preset's first
/// table header (`[preset.NAME…]` or `[[preset.NAME…]]`), if any: the
/// block's lines joined up to its first blank comment line, cut after the
/// first full stop that ends a word (so "0.80" and "1e-3" do not end it).
fn description(text: &str, name: &str) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let heads = [
        format!("[preset.{name}."),
        format!("[[preset.{name}."),
        format!("[preset.{name}]"),
    ];
    let Some(at) = lines
        .iter()
        .position(|l| heads.iter().any(|h| l.trim_start().starts_with(h.as_str())))
    else {
        return String::new();
    };
    let mut first = at;
    while first > 0 && lines[first - 1].trim_start().starts_with('#') {
        first -= 1;
    }
    let paragraph: Vec<&str> = lines[first..at]
        .iter()
        .map(|l| l.trim_start().trim_start_matches('#').trim())
        .skip_while(|l| l.is_empty())
        .take_while(|l| !l.is_empty())
        .collect();
    let joined = paragraph.join(" ");
    let end = joined
        .char_indices()
        .find(|&(i, c)| {
            c == '.'
                && joined[i + 1..]
                    .chars()
                    .next()
                    .is_none_or(char::is_whitespace)
        })
        .map_or(joined.len(), |(i, _)| i + 1);
    joined[..end].to_string()
}

pub fn run(_global: &Global, args: Args) -> anyhow::Result<()> {
    let text = jamming::store::read_text(&args.config)
        .map_err(|e| anyhow::Error::new(jamming::error::BadInput::wrap(e)))?;
    let root: toml::Value = toml::from_str(&text).map_err(|e| {
        anyhow::Error::new(jamming::error::BadInput::wrap(
            config::ConfigError::Syntax {
                path: args.config.display().to_string(),
                message: e.to_string().trim_end().to_string(),
            },
        ))
    })?;
    let names = config::presets(&root);
    let mut rows = Vec::new();
    for name in &names {
        let c = super::common::load(&args.config, Some(name))?;
        let runs: usize = c.chains.iter().map(|ch| ch.runs.len()).sum();
        let ps: f64 = c
            .chains
            .iter()
            .flat_map(|ch| {
                ch.runs
                    .iter()
                    .map(move |r| (r.strain / (r.gdot * c.model.dt)).round() * ch.n as f64)
            })
            .sum();
        let n_min = c.chains.iter().map(|ch| ch.n).min().unwrap_or(0);
        let n_max = c.chains.iter().map(|ch| ch.n).max().unwrap_or(0);
        let core_h = ps / c.cost.particle_steps_per_core_second / 3600.0;
        rows.push(serde_json::json!({
            "name": name,
            "default": name == "laptop",
            "chains": c.chains.len(),
            "runs": runs,
            "n_min": n_min,
            "n_max": n_max,
            "source": c.source.as_ref().map(|p| p.display().to_string()),
            "particle_steps": ps,
            "core_hours": core_h,
            "description": description(&text, name),
        }));
    }
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    if names.is_empty() {
        outln!(
            "{} defines no presets (`[preset.<name>]`): `jamming run` runs its base tables",
            args.config.display()
        );
        return Ok(());
    }
    outln!(
        "{:<10} {:>7} {:>6} {:>15} {:>11} {:>11}  description",
        "preset",
        "chains",
        "runs",
        "N",
        "part-steps",
        "core-hours"
    );
    for r in &rows {
        let name = r["name"].as_str().unwrap_or("");
        let shown = if r["default"].as_bool() == Some(true) {
            format!("{name}*")
        } else {
            name.to_string()
        };
        outln!(
            "{:<10} {:>7} {:>6} {:>15} {:>11.3e} {:>11}  {}",
            shown,
            r["chains"].as_u64().unwrap_or(0),
            r["runs"].as_u64().unwrap_or(0),
            format!("{}–{}", r["n_min"], r["n_max"]),
            r["particle_steps"].as_f64().unwrap_or(0.0),
            super::plan::core_hours(r["core_hours"].as_f64().unwrap_or(0.0)),
            r["description"].as_str().unwrap_or("")
        );
    }
    let default = if names.iter().any(|n| n == "laptop") {
        "* the default (`jamming run` without --preset). "
    } else {
        "No default: `jamming run` without --preset runs the base tables. "
    };
    outln!(
        "{default}Core-hours at [cost] of {} ({:.2e} particle-steps/core-s); `run --preset NAME --dry-run` prices with bench.json",
        args.config.display(),
        super::common::load(&args.config, names.first().map(String::as_str))?
            .cost
            .particle_steps_per_core_second
    );
    Ok(())
}
