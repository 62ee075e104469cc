//! Where a bad field is written: the chosen preset's table when the preset
//! sets it, else the base table, with the line of that table or key, so an
//! error names the place to edit.

use super::ConfigError;
use super::presets::presets;

/// `e` with its field named where the file sets it (the chosen preset's
/// table when the preset defines it, else the base table) and that table's
/// (or key's) line. Errors that are not about a field pass unchanged.
pub(super) fn locate(e: ConfigError, text: &str, preset: Option<&str>) -> ConfigError {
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

/// One step into a TOML value: a key of a table, an index of an array.
#[derive(Debug, Clone, PartialEq)]
enum Step {
    Key(String),
    Index(usize),
}

fn child<'a>(v: &'a toml::Value, s: &Step) -> Option<&'a toml::Value> {
    match (v, s) {
        (toml::Value::Table(t), Step::Key(k)) => t.get(k),
        (toml::Value::Array(a), Step::Index(i)) => a.get(*i),
        _ => None,
    }
}

/// `v` without the entry `last` of the value at `path`.
fn without(v: &toml::Value, path: &[Step], last: &Step) -> toml::Value {
    let mut out = v.clone();
    let mut cur = &mut out;
    for s in path {
        let next = match (cur, s) {
            (toml::Value::Table(t), Step::Key(k)) => t.get_mut(k),
            (toml::Value::Array(a), Step::Index(i)) => a.get_mut(*i),
            _ => None,
        };
        let Some(n) = next else {
            return out;
        };
        cur = n;
    }
    match (cur, last) {
        (toml::Value::Table(t), Step::Key(k)) => {
            t.remove(k);
        }
        (toml::Value::Array(a), Step::Index(i)) if *i < a.len() => {
            a.remove(*i);
        }
        _ => {}
    }
    out
}

/// The field, as [`locate`] reads it (`[model].dt`, `[campaign.strain].min`,
/// `[[campaign.group]][1].gdot[0]`), of the entry of table `name` (whose
/// value is `value`) that makes `fails` fail; `fails` returns the error's
/// message, `None` on success. The entry is found by leaving out one entry
/// at a time: serde stops at the first entry it cannot take while it walks
/// the table, before it checks for missing fields, so leaving out any other
/// entry gives the same message and leaving out the culprit another one (or
/// none). The search then goes on inside the culprit; a missing field ends
/// it at the table that lacks the field.
pub(super) fn failing_field(
    name: &str,
    value: &toml::Value,
    fails: &dyn Fn(&toml::Value) -> Option<String>,
) -> String {
    let mut path: Vec<Step> = Vec::new();
    if let Some(first) = fails(value) {
        loop {
            let mut cur = value;
            for s in &path {
                cur = child(cur, s).unwrap_or(cur);
            }
            let steps: Vec<Step> = match cur {
                toml::Value::Table(t) => t.keys().cloned().map(Step::Key).collect(),
                toml::Value::Array(a) => (0..a.len()).map(Step::Index).collect(),
                _ => break,
            };
            let found = steps
                .into_iter()
                .find(|s| fails(&without(value, &path, s)).as_deref() != Some(first.as_str()));
            match found {
                Some(s) => path.push(s),
                None => break,
            }
        }
    }
    field_name(name, value, &path)
}

/// `[a.b].c[0]` or `[[a.b]][i].c` for the entry at `path` of table `name`:
/// tables as far as they go in the header, an array of tables as
/// `[[…]][i]`, the rest as keys and indices.
fn field_name(name: &str, value: &toml::Value, path: &[Step]) -> String {
    let mut table = name.to_string();
    let mut cur = value;
    let mut i = 0;
    while let Some(Step::Key(k)) = path.get(i) {
        match cur.get(k) {
            Some(t @ toml::Value::Table(_)) => {
                table = format!("{table}.{k}");
                cur = t;
                i += 1;
            }
            Some(toml::Value::Array(a))
                if a.iter().all(toml::Value::is_table)
                    && matches!(path.get(i + 1), Some(Step::Index(_))) =>
            {
                let Some(Step::Index(j)) = path.get(i + 1) else {
                    break;
                };
                return format!("[[{table}.{k}]][{j}]{}", rest(&path[i + 2..]));
            }
            _ => break,
        }
    }
    format!("[{table}]{}", rest(&path[i..]))
}

fn rest(path: &[Step]) -> String {
    path.iter()
        .map(|s| match s {
            Step::Key(k) => format!(".{k}"),
            Step::Index(i) => format!("[{i}]"),
        })
        .collect()
}
