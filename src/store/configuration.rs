//! The configuration file (`jamming sim --init` / `--final`, and the link of
//! a chain along γ̇): CSV `x,y,vx,vy,d`, one row per particle, after a first
//! comment line `# L=<f64> strain=<f64>`. Floats are written in Rust's
//! shortest round-trip form, so a written file reads back bit-identically.

use std::path::Path;

use jamming_sim::Configuration;

use super::atomic::write_atomic;

/// Errors reading a configuration; each names the file, the line and the
/// field.
#[derive(Debug, thiserror::Error)]
pub enum ConfigurationError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}")]
    Write {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}, line {line}, {field}: {reason}")]
    Parse {
        path: String,
        line: usize,
        field: String,
        reason: String,
    },
}

const HEADER: &str = "x,y,vx,vy,d";

/// The file's text.
#[must_use]
pub fn format(c: &Configuration) -> String {
    let mut s = String::with_capacity(100 * c.len() + 64);
    s.push_str(&format!("# L={:?} strain={:?}\n{HEADER}\n", c.l, c.strain));
    for i in 0..c.len() {
        s.push_str(&format!(
            "{:?},{:?},{:?},{:?},{:?}\n",
            c.x[i], c.y[i], c.vx[i], c.vy[i], c.d[i]
        ));
    }
    s
}

/// Parses the text of a configuration file; `path` is only used in errors.
pub fn parse(text: &str, path: &str) -> Result<Configuration, ConfigurationError> {
    let err = |line: usize, field: &str, reason: String| ConfigurationError::Parse {
        path: path.to_string(),
        line,
        field: field.to_string(),
        reason,
    };
    let mut lines = text.lines().enumerate().map(|(k, l)| (k + 1, l.trim()));
    let (ln, first) = lines
        .next()
        .ok_or_else(|| err(1, "header", "empty file".into()))?;
    let rest = first.strip_prefix('#').ok_or_else(|| {
        err(
            ln,
            "header",
            format!("expected `# L=<f64> strain=<f64>`, found `{first}`"),
        )
    })?;
    let (mut l, mut strain) = (None, None);
    for tok in rest.split_whitespace() {
        let (k, v) = tok
            .split_once('=')
            .ok_or_else(|| err(ln, "header", format!("`{tok}` is not key=value")))?;
        let val: f64 = v
            .parse()
            .map_err(|_| err(ln, k, format!("`{v}` is not a number")))?;
        match k {
            "L" if l.is_none() => l = Some(val),
            "strain" if strain.is_none() => strain = Some(val),
            "L" | "strain" => return Err(err(ln, k, "given twice".into())),
            _ => {
                return Err(err(
                    ln,
                    k,
                    "unknown header key (expected L and strain)".into(),
                ));
            }
        }
    }
    let l = l.ok_or_else(|| err(ln, "L", "missing from the header".into()))?;
    let strain = strain.ok_or_else(|| err(ln, "strain", "missing from the header".into()))?;
    if !(l.is_finite() && l > 0.0) {
        return Err(err(ln, "L", format!("{l} must be finite and > 0")));
    }
    if !strain.is_finite() {
        return Err(err(ln, "strain", format!("{strain} must be finite")));
    }
    let mut c = Configuration {
        l,
        strain,
        ..Configuration::default()
    };
    let mut saw_header = false;
    const NAMES: [&str; 5] = ["x", "y", "vx", "vy", "d"];
    for (ln, line) in lines {
        if line.is_empty() {
            continue;
        }
        if line.starts_with('#') {
            return Err(err(ln, "header", "a second `#` header line".into()));
        }
        if !saw_header {
            if line != HEADER {
                return Err(err(
                    ln,
                    "columns",
                    format!("expected `{HEADER}`, found `{line}`"),
                ));
            }
            saw_header = true;
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != 5 {
            return Err(err(
                ln,
                "row",
                format!("{} fields, expected 5 ({HEADER})", fields.len()),
            ));
        }
        let mut v = [0.0; 5];
        for (k, f) in fields.iter().enumerate() {
            v[k] = f
                .parse::<f64>()
                .map_err(|_| err(ln, NAMES[k], format!("`{f}` is not a number")))?;
            if !v[k].is_finite() {
                return Err(err(ln, NAMES[k], format!("{f} is not finite")));
            }
        }
        if v[4] <= 0.0 {
            return Err(err(ln, "d", format!("{} must be > 0", v[4])));
        }
        c.x.push(v[0]);
        c.y.push(v[1]);
        c.vx.push(v[2]);
        c.vy.push(v[3]);
        c.d.push(v[4]);
    }
    if !saw_header {
        return Err(err(2, "columns", format!("missing the `{HEADER}` line")));
    }
    Ok(c)
}

/// Reads a configuration file.
pub fn read(path: &Path) -> Result<Configuration, ConfigurationError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigurationError::Read {
        path: path.display().to_string(),
        source,
    })?;
    parse(&text, &path.display().to_string())
}

/// Writes a configuration file atomically.
pub fn write(path: &Path, c: &Configuration) -> Result<(), ConfigurationError> {
    write_atomic(path, format(c).as_bytes()).map_err(|source| ConfigurationError::Write {
        path: path.display().to_string(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_lossless() {
        let c = Configuration {
            l: 37.123456789012345,
            strain: 1.0 / 3.0,
            x: vec![0.1 + 0.2, 1e-300],
            y: vec![std::f64::consts::PI, 5e-324],
            vx: vec![-0.0, -1.7976931348623157e308],
            vy: vec![1e-17, 2.0],
            d: vec![1.0, 1.4],
        };
        let back = parse(&format(&c), "mem").expect("parse");
        let bits = |c: &Configuration| -> Vec<u64> {
            [&c.x, &c.y, &c.vx, &c.vy, &c.d]
                .iter()
                .flat_map(|v| v.iter().map(|x| x.to_bits()))
                .chain([c.l.to_bits(), c.strain.to_bits()])
                .collect()
        };
        assert!(bits(&c) == bits(&back));
    }

    #[test]
    fn bad_rows_name_line_and_field() {
        let cases = [
            (
                "# L=10 strain=0\nx,y,vx,vy,d\n1,2,3,4,1\n1,2,zz,4,1\n",
                "line 4, vx",
            ),
            ("# L=10 strain=0\nx,y,vx,vy,d\n1,2,3,4\n", "line 3, row"),
            ("# L=10 strain=0\nx,y,vx,vy,d\n1,2,3,4,-1\n", "line 3, d"),
            ("# L=10 strain=0\nx,y,vx,vy,d\n1,2,3,inf,1\n", "line 3, vy"),
            ("# L=-1 strain=0\nx,y,vx,vy,d\n", "line 1, L"),
            ("# L=10\nx,y,vx,vy,d\n", "line 1, strain"),
            (
                "# L=10 strain=0 L=3\nx,y,vx,vy,d\n",
                "line 1, L: given twice",
            ),
            ("x,y,vx,vy,d\n", "line 1, header"),
            ("# L=10 strain=0\nx,y,d\n", "line 2, columns"),
            (
                "# L=10 strain=0\nx,y,vx,vy,d\n# L=3 strain=0\n",
                "line 3, header",
            ),
        ];
        for (text, want) in cases {
            let e = parse(text, "f.csv").expect_err(want).to_string();
            assert!(
                e.contains(want) && e.starts_with("f.csv"),
                "{e} (wanted {want})"
            );
        }
    }
}
