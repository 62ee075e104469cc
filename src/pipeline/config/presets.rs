//! Presets and shared settings: `[preset.<name>]` merged over the base
//! (tables recursively, anything else replaced), the tables a file may
//! hold, and the settings tables that extend another.

/// Settings tables that extend another: `[fits_corrected]` and `[logcorr]`
/// hold only what is theirs (the corrected grid, the selection option) and
/// see `[fits]` (φ window, starts, optimiser) as their field `fits`, so the
/// shared settings are written once and still enter their keys; `[table1]`
/// sees it to find the points each corrected window fitted.
pub(super) const EXTENDS: [(&str, &str); 3] = [
    ("fits_corrected", "fits"),
    ("logcorr", "fits"),
    ("table1", "fits"),
];

/// A stage's settings table, with the table it extends (see [`EXTENDS`])
/// inserted as its field of that name unless written there explicitly;
/// `None` when neither is present (the stage's defaults).
pub(super) fn with_base(
    table: &toml::map::Map<String, toml::Value>,
    name: &str,
) -> Option<toml::Value> {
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

pub(super) const KNOWN: [&str; 9] = [
    "model", "campaign", "source", "trim", "cost", "preset", "averages", "slurm", "report",
];

pub(super) fn merge(base: &mut toml::Value, over: &toml::Value) {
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
