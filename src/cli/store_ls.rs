//! `jamming store ls`: every file of the store with the state point it
//! belongs to (φ, γ̇, N, strain of simulate and trim runs, from their
//! recorded parameters), optionally one stage only, as text or JSON.
//!
//! Works from the store alone: no pipeline.toml is read.

use std::collections::BTreeMap;

use jamming::pipeline::config::schema::decimal;
use jamming::store::{Entry, Key, Store, StoreError, parquet};

/// `jamming store ls` options.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Also each file's content hash and its run's output hash, after
    /// the key (`stage key content_hash output_hash φ γ̇ N strain bytes
    /// file`): what must agree between two stores of one campaign.
    #[arg(long)]
    pub hashes: bool,
    /// Only this stage (`simulate`, `trim`, `averages`, `fits_plain`, …).
    #[arg(long)]
    pub stage: Option<String>,
    /// One JSON array of objects instead of text (every field, hashes
    /// included).
    #[arg(long)]
    pub json: bool,
    /// Only the simulate and trim runs at this φ.
    #[arg(long)]
    pub phi: Option<f64>,
    /// Only the simulate and trim runs at this γ̇.
    #[arg(long)]
    pub gdot: Option<f64>,
    /// Only the simulate and trim runs at this N.
    #[arg(long)]
    pub n: Option<u64>,
}

/// Whether a stored value is the one asked for: equal up to a relative
/// 1e-9, so `--phi 0.815` finds the φ that a linspace computed as
/// 0.8150000000000001 (15 digits agree) and no neighbouring state point
/// (campaigns space φ and γ̇ by 1e-4 relative or more).
fn same(stored: Option<f64>, asked: Option<f64>) -> bool {
    match (stored, asked) {
        (_, None) => true,
        (Some(v), Some(a)) => (v - a).abs() <= 1e-9 * a.abs().max(f64::MIN_POSITIVE),
        (None, Some(_)) => false,
    }
}

/// One listed file.
#[derive(Debug, Clone, serde::Serialize)]
struct Row {
    stage: String,
    key: Key,
    phi: Option<f64>,
    gdot: Option<f64>,
    #[serde(rename = "N")]
    n: Option<u64>,
    strain: Option<f64>,
    bytes: u64,
    file: String,
    content_hash: String,
    output_hash: String,
}

/// (φ, γ̇, N, strain) of a simulate run's parameters.
type Point = (Option<f64>, Option<f64>, Option<u64>, Option<f64>);

fn point_of(params: &serde_json::Value) -> Point {
    let f = |k: &str| params.get(k).and_then(serde_json::Value::as_f64);
    (
        f("phi"),
        f("gdot"),
        params.get("n").and_then(serde_json::Value::as_u64),
        f("strain"),
    )
}

fn rows(store: &Store, stage: Option<&str>) -> Result<Vec<Row>, StoreError> {
    let entries: Vec<Entry> = store
        .list()?
        .into_iter()
        .filter(|e| stage.is_none_or(|s| e.stage == s))
        .collect();
    // A trim run's state point is its simulate input's: looked up once per
    // simulate key.
    let mut sims: BTreeMap<Key, Point> = BTreeMap::new();
    let mut out = Vec::with_capacity(entries.len());
    for e in entries {
        let prov = parquet::read_provenance(&e.path)?;
        let point = match e.stage.as_str() {
            "simulate" => point_of(&prov.params),
            "trim" => match prov
                .inputs
                .iter()
                .find(|i| i.stage == "simulate")
                .and_then(|i| i.key.as_ref())
            {
                Some(k) => match sims.get(k) {
                    Some(p) => *p,
                    None => {
                        let p = store
                            .provenance("simulate", k)
                            .map_or((None, None, None, None), |s| point_of(&s.params));
                        sims.insert(k.clone(), p);
                        p
                    }
                },
                None => (None, None, None, None),
            },
            _ => (None, None, None, None),
        };
        out.push(Row {
            stage: e.stage,
            key: e.key,
            phi: point.0,
            gdot: point.1,
            n: point.2,
            strain: point.3,
            bytes: e.bytes,
            file: e.path.display().to_string(),
            content_hash: prov.content_hash,
            output_hash: prov.output_hash,
        });
    }
    Ok(out)
}

fn or_dash<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or_else(|| "-".to_string(), |x| x.to_string())
}

/// Lists the store; an unknown `--stage` lists nothing and says which
/// stages the store has.
pub fn run(store: &Store, args: &Args) -> anyhow::Result<()> {
    let rows: Vec<Row> = rows(store, args.stage.as_deref())?
        .into_iter()
        .filter(|r| {
            same(r.phi, args.phi)
                && same(r.gdot, args.gdot)
                && args.n.is_none_or(|n| r.n == Some(n))
        })
        .collect();
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    if rows.is_empty()
        && let Some(s) = &args.stage
    {
        let mut stages: Vec<String> = store.list()?.into_iter().map(|e| e.stage).collect();
        stages.dedup();
        eprintln!(
            "no artefacts of stage `{s}` in {} (it has: {})",
            store.root().display(),
            if stages.is_empty() {
                "nothing".to_string()
            } else {
                stages.join(", ")
            }
        );
    }
    if !rows.is_empty() {
        let h = if args.hashes {
            format!(" {:<64} {:<64}", "content_hash", "output_hash")
        } else {
            String::new()
        };
        outln!(
            "{:<10} {:<64}{h}  {:>7} {:>8} {:>6} {:>7}  {:>10}  file",
            "stage",
            "key",
            "phi",
            "gdot",
            "N",
            "strain",
            "bytes"
        );
    }
    for r in &rows {
        let h = if args.hashes {
            format!(" {} {}", r.content_hash, r.output_hash)
        } else {
            String::new()
        };
        outln!(
            "{:<10} {}{h}  {:>7} {:>8} {:>6} {:>7}  {:>10}  {}",
            r.stage,
            r.key,
            or_dash(r.phi.map(decimal)),
            or_dash(r.gdot.map(|g| format!("{g:e}"))),
            or_dash(r.n),
            or_dash(r.strain.map(|s| format!("{s:.4}"))),
            r.bytes,
            r.file
        );
    }
    Ok(())
}
