//! Keys: blake3 of a canonical encoding of (stage, version, parameters,
//! input content hashes).
//!
//! Parameters are a `toml::Value` tree (stage settings convert to it with
//! `toml::Value::try_from`), encoded canonically: tables by sorted key,
//! floats by their exact bit pattern with −0.0 folded to 0.0, NaN and
//! infinities rejected, integers as i64. So `1e-4` and `0.0001` are one key,
//! and key order or whitespace in the TOML never matter.

use std::collections::BTreeMap;

/// Why parameters could not be encoded; the path names the field.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum KeyError {
    /// NaN or an infinity in the parameters.
    #[error("parameter `{path}` is {value}: keys need finite numbers")]
    NonFinite {
        /// Dotted path of the field.
        path: String,
        /// The offending value as text.
        value: String,
    },
    /// A TOML datetime (no canonical meaning as a parameter).
    #[error("parameter `{path}` is a datetime, which cannot be part of a key")]
    Datetime {
        /// Dotted path of the field.
        path: String,
    },
    /// The settings did not convert to a TOML value.
    #[error("parameters do not serialize: {0}")]
    Serialize(String),
}

/// Why a text is not a key; the source names where it came from (a file
/// name, a CLI argument, a JSON field).
#[derive(Debug, Clone, thiserror::Error, PartialEq, Eq)]
#[error("{source_name}: `{text}` is not a key ({reason}); keys are 64 lowercase hex characters")]
pub struct KeyParseError {
    /// Where the text was read from.
    pub source_name: String,
    /// The text (shortened when long).
    pub text: String,
    /// What is wrong with it.
    pub reason: String,
}

/// The key of a stage run: 64 lowercase hex characters of blake3. Made only
/// by [`key`] or by [`Key::parse`], so it cannot be confused with a label,
/// a stage name or a content hash. Serializes as the plain hex string.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(transparent)]
pub struct Key(String);

impl Key {
    /// Parses a key read from `source` (a file name, a CLI argument, a JSON
    /// field); the error names `source`.
    pub fn parse(text: &str, source: &str) -> Result<Key, KeyParseError> {
        let fail = |reason: String| KeyParseError {
            source_name: source.to_string(),
            text: if text.chars().count() > 80 {
                format!("{}…", text.chars().take(80).collect::<String>())
            } else {
                text.to_string()
            },
            reason,
        };
        if let Some((i, c)) = text
            .char_indices()
            .find(|(_, c)| !matches!(c, '0'..='9' | 'a'..='f'))
        {
            let why = if c.is_ascii_hexdigit() {
                format!("uppercase hex digit `{c}` at byte {i}")
            } else {
                format!("non-hex character `{c}` at byte {i}")
            };
            return Err(fail(why));
        }
        if text.len() != 64 {
            return Err(fail(format!("{} characters, not 64", text.len())));
        }
        Ok(Key(text.to_string()))
    }

    /// The hex text.
    #[must_use]
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for Key {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(&self.0)
    }
}

impl AsRef<str> for Key {
    fn as_ref(&self) -> &str {
        &self.0
    }
}

/// A key equals the text of its hex (log lines, file-name stems).
impl PartialEq<str> for Key {
    fn eq(&self, other: &str) -> bool {
        self.0 == other
    }
}

impl PartialEq<&str> for Key {
    fn eq(&self, other: &&str) -> bool {
        self.0 == *other
    }
}

impl PartialEq<String> for Key {
    fn eq(&self, other: &String) -> bool {
        &self.0 == other
    }
}

impl PartialEq<Key> for String {
    fn eq(&self, other: &Key) -> bool {
        *self == other.0
    }
}

/// Sets of keys can be searched with a name stem read from disk (the order
/// and equality are the hex text's).
impl std::borrow::Borrow<str> for Key {
    fn borrow(&self) -> &str {
        &self.0
    }
}

impl<'de> serde::Deserialize<'de> for Key {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        Key::parse(&s, "JSON key field").map_err(serde::de::Error::custom)
    }
}

/// Serde for an optional key stored as text, `""` standing for none (an
/// input that is not a stored run, such as the CSV of an import).
pub mod or_empty {
    use super::Key;

    /// Writes the key's hex, or `""`.
    pub fn serialize<S: serde::Serializer>(k: &Option<Key>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(k.as_ref().map_or("", Key::as_str))
    }

    /// Reads `""` as none, anything else as a key (which must parse).
    pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Key>, D::Error> {
        let s = <String as serde::Deserialize>::deserialize(d)?;
        if s.is_empty() {
            return Ok(None);
        }
        Key::parse(&s, "JSON input key")
            .map(Some)
            .map_err(serde::de::Error::custom)
    }
}

/// A stage's parameters, as they enter its key.
pub type Params = toml::Value;

/// Converts any serializable settings struct to [`Params`].
pub fn params_of<T: serde::Serialize>(settings: &T) -> Result<Params, KeyError> {
    toml::Value::try_from(settings).map_err(|e| KeyError::Serialize(e.to_string()))
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u64).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

fn encode(v: &toml::Value, path: &str, out: &mut Vec<u8>) -> Result<(), KeyError> {
    match v {
        toml::Value::String(s) => {
            out.push(b's');
            put_str(out, s);
        }
        toml::Value::Integer(i) => {
            out.push(b'i');
            out.extend_from_slice(&i.to_le_bytes());
        }
        toml::Value::Float(f) => {
            if !f.is_finite() {
                return Err(KeyError::NonFinite {
                    path: path.to_string(),
                    value: f.to_string(),
                });
            }
            // −0.0 == 0.0 is true, so this folds the sign of zero.
            let f = if *f == 0.0 { 0.0 } else { *f };
            out.push(b'f');
            out.extend_from_slice(&f.to_bits().to_le_bytes());
        }
        toml::Value::Boolean(b) => {
            out.push(b'b');
            out.push(u8::from(*b));
        }
        toml::Value::Datetime(_) => {
            return Err(KeyError::Datetime {
                path: path.to_string(),
            });
        }
        toml::Value::Array(a) => {
            out.push(b'a');
            out.extend_from_slice(&(a.len() as u64).to_le_bytes());
            for (i, x) in a.iter().enumerate() {
                encode(x, &format!("{path}[{i}]"), out)?;
            }
        }
        toml::Value::Table(t) => {
            out.push(b't');
            let sorted: BTreeMap<&String, &toml::Value> = t.iter().collect();
            out.extend_from_slice(&(sorted.len() as u64).to_le_bytes());
            for (k, x) in sorted {
                put_str(out, k);
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                encode(x, &p, out)?;
            }
        }
    }
    Ok(())
}

/// The canonical bytes of a parameter tree (see the module docs).
pub fn canonical_params(params: &Params) -> Result<Vec<u8>, KeyError> {
    let mut out = Vec::new();
    encode(params, "", &mut out)?;
    Ok(out)
}

/// Parameters as JSON for the Parquet metadata and the run log (sorted keys,
/// −0.0 folded), after the same validation as the key.
pub fn params_json(params: &Params) -> Result<serde_json::Value, KeyError> {
    canonical_params(params)?;
    Ok(to_json(params))
}

fn to_json(v: &toml::Value) -> serde_json::Value {
    match v {
        toml::Value::String(s) => serde_json::Value::String(s.clone()),
        toml::Value::Integer(i) => serde_json::Value::from(*i),
        toml::Value::Float(f) => {
            let f = if *f == 0.0 { 0.0 } else { *f };
            serde_json::Number::from_f64(f)
                .map_or(serde_json::Value::Null, serde_json::Value::Number)
        }
        toml::Value::Boolean(b) => serde_json::Value::Bool(*b),
        toml::Value::Datetime(d) => serde_json::Value::String(d.to_string()),
        toml::Value::Array(a) => serde_json::Value::Array(a.iter().map(to_json).collect()),
        toml::Value::Table(t) => {
            let sorted: BTreeMap<&String, &toml::Value> = t.iter().collect();
            serde_json::Value::Object(
                sorted
                    .into_iter()
                    .map(|(k, x)| (k.clone(), to_json(x)))
                    .collect(),
            )
        }
    }
}

/// Parses the JSON written by [`params_json`] back into [`Params`], so that
/// `store verify` can recompute a key from a file's metadata. JSON numbers
/// with a fraction or exponent become floats, the others integers, which is
/// how [`to_json`] wrote them.
pub fn params_from_json(v: &serde_json::Value) -> Params {
    match v {
        serde_json::Value::Null => toml::Value::String(String::new()),
        serde_json::Value::Bool(b) => toml::Value::Boolean(*b),
        serde_json::Value::Number(n) => {
            if let Some(i) = n.as_i64()
                && !n.to_string().contains(['.', 'e', 'E'])
            {
                toml::Value::Integer(i)
            } else {
                toml::Value::Float(n.as_f64().unwrap_or(f64::NAN))
            }
        }
        serde_json::Value::String(s) => toml::Value::String(s.clone()),
        serde_json::Value::Array(a) => toml::Value::Array(a.iter().map(params_from_json).collect()),
        serde_json::Value::Object(o) => toml::Value::Table(
            o.iter()
                .map(|(k, x)| (k.clone(), params_from_json(x)))
                .collect(),
        ),
    }
}

/// One input of a stage run: its role (e.g. `averages`, `previous`), and the
/// content hash of the artefact it reads.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct InputHash {
    /// What the input is to the stage.
    pub role: String,
    /// Logical content hash of the input artefact.
    pub content_hash: String,
}

/// The key of a stage run, hex blake3. Inputs are sorted by role, so the
/// order a stage lists them in does not matter.
pub fn key(
    stage: &str,
    version: &str,
    params: &Params,
    inputs: &[InputHash],
) -> Result<Key, KeyError> {
    let mut out = Vec::new();
    out.extend_from_slice(b"jamming.key.v1\0");
    put_str(&mut out, stage);
    put_str(&mut out, version);
    out.extend_from_slice(&canonical_params(params)?);
    let mut sorted = inputs.to_vec();
    sorted.sort();
    out.extend_from_slice(&(sorted.len() as u64).to_le_bytes());
    for i in &sorted {
        put_str(&mut out, &i.role);
        put_str(&mut out, &i.content_hash);
    }
    Ok(Key(blake3::hash(&out).to_hex().to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &str) -> Params {
        toml::from_str::<toml::Value>(s).expect("toml")
    }

    #[test]
    fn spelling_order_and_sign_of_zero_do_not_change_keys() {
        let a = key("s", "1", &p("gdot = 1e-4\nphi = 0.8\nx = -0.0"), &[]).expect("key");
        let b = key("s", "1", &p("x = 0.0\nphi = 0.80\ngdot = 0.0001"), &[]).expect("key");
        assert_eq!(a, b);
        let c = key(
            "s",
            "1",
            &p("gdot = 1.0000000000000001e-4\nphi = 0.8\nx = 0.0"),
            &[],
        )
        .expect("key");
        // 1.0000000000000001e-4 rounds to the same double as 1e-4; one ulp more must differ.
        assert_eq!(a, c);
        let d = key(
            "s",
            "1",
            &p(&format!(
                "gdot = {:?}\nphi = 0.8\nx = 0.0",
                f64::from_bits(1e-4f64.to_bits() + 1)
            )),
            &[],
        )
        .expect("key");
        assert_ne!(a, d);
    }

    #[test]
    fn version_stage_and_inputs_enter_keys() {
        let params = p("a = 1");
        let base = key("s", "1", &params, &[]).expect("key");
        assert_ne!(base, key("s", "2", &params, &[]).expect("key"));
        assert_ne!(base, key("t", "1", &params, &[]).expect("key"));
        let i1 = InputHash {
            role: "a".into(),
            content_hash: "x".into(),
        };
        let i2 = InputHash {
            role: "b".into(),
            content_hash: "y".into(),
        };
        let k12 = key("s", "1", &params, &[i1.clone(), i2.clone()]).expect("key");
        let k21 = key("s", "1", &params, &[i2, i1]).expect("key");
        assert_eq!(k12, k21);
        assert_ne!(base, k12);
    }

    #[test]
    fn non_finite_rejected_with_path() {
        let mut t = toml::map::Map::new();
        let mut inner = toml::map::Map::new();
        inner.insert("gdot".into(), toml::Value::Float(f64::NAN));
        t.insert("run".into(), toml::Value::Table(inner));
        let e = key("s", "1", &toml::Value::Table(t), &[]).expect_err("NaN");
        assert_eq!(
            e,
            KeyError::NonFinite {
                path: "run.gdot".into(),
                value: "NaN".into()
            }
        );
        let e = canonical_params(&toml::Value::Float(f64::INFINITY)).expect_err("inf");
        assert!(matches!(e, KeyError::NonFinite { .. }));
    }

    #[test]
    fn json_round_trip_is_exact_for_awkward_floats() {
        // Computed values such as linspace points and strain-rule outputs
        // need every bit back (serde_json's float_roundtrip feature).
        let mut x = 0.8101_f64;
        for i in 0..2000 {
            x = x * 1.000_123_456_7 + 1e-17 * f64::from(i);
            let v = toml::Value::Float(x);
            let back = params_from_json(&params_json(&v).expect("json"));
            assert_eq!(
                back.as_float().map(f64::to_bits),
                Some(x.to_bits()),
                "{x:?}"
            );
        }
    }

    #[test]
    fn key_parse_rejects_short_uppercase_and_non_hex() {
        let real = key("s", "1", &p("a = 1"), &[]).expect("key");
        let hex = real.as_str();
        let e = Key::parse(&hex[..63], "file name x").expect_err("63 chars");
        assert_eq!(
            e.to_string(),
            format!(
                "file name x: `{}` is not a key (63 characters, not 64); keys are 64 lowercase hex characters",
                &hex[..63]
            )
        );
        let upper = "A".repeat(64);
        let e = Key::parse(&upper, "--key").expect_err("uppercase");
        assert_eq!(
            e.to_string(),
            format!(
                "--key: `{upper}` is not a key (uppercase hex digit `A` at byte 0); keys are 64 lowercase hex characters"
            )
        );
        let bad = format!("{}g", &hex[..63]);
        let e = Key::parse(&bad, "run log").expect_err("non-hex");
        assert_eq!(
            e.to_string(),
            format!(
                "run log: `{bad}` is not a key (non-hex character `g` at byte 63); keys are 64 lowercase hex characters"
            )
        );
        assert_eq!(Key::parse(hex, "test").expect("real key"), real);
    }

    #[test]
    fn key_serde_is_a_plain_json_string() {
        let real = key("s", "1", &p("a = 1"), &[]).expect("key");
        let json = serde_json::to_string(&real).expect("ser");
        assert_eq!(json, format!("\"{real}\""));
        let back: Key = serde_json::from_str(&json).expect("de");
        assert_eq!(back, real);
        let e = serde_json::from_str::<Key>("\"abc\"").expect_err("short");
        assert!(e.to_string().contains("not a key"), "{e}");
    }

    #[test]
    fn json_round_trip_preserves_key() {
        let params = p("a = 1\nb = 2.5e-8\nc = [1.0, 2.0]\n[d]\ne = 'x'\nf = true\ng = 3.0");
        let json = params_json(&params).expect("json");
        let back = params_from_json(&json);
        assert_eq!(
            key("s", "1", &params, &[]).expect("key"),
            key("s", "1", &back, &[]).expect("key")
        );
    }
}
