//! `jamming import`: a validated averages CSV stored as an `import`
//! artefact whose key is its content, the averages of a campaign with a
//! `[source]`.

use super::PipelineError;
use super::node::{Node, no_params, node_key, program_for};
use super::stages::import;
use crate::store::{Health, InputRef, Key, ProgramId, Store, Table};

/// The `import` artefact of validated rows: its key and table.
pub fn import_key(
    rows: &[crate::analysis::average::Average],
) -> Result<(Key, Table), PipelineError> {
    let t = import::table(rows).map_err(|source| PipelineError::Table {
        label: "import".into(),
        source,
    })?;
    let k = node_key("import", &import_node(&t))?;
    Ok((k, t))
}

/// The import of averages table `t` (its content is the only input).
fn import_node(t: &Table) -> Node {
    Node {
        stage: import::NAME,
        version: import::VERSION,
        params: no_params(),
        inputs: vec![InputRef {
            role: "csv".into(),
            stage: "csv".into(),
            key: None,
            content_hash: t.content_hash(),
        }],
    }
}

/// What `jamming import` did.
#[derive(Debug, Clone)]
pub struct Imported {
    /// The artefact's key.
    pub key: Key,
    /// Rows.
    pub rows: usize,
    /// False when the same content was already in the store.
    pub new: bool,
    /// The averages table.
    pub table: Table,
}

/// Validates `csv` and stores it as an `import` artefact (nothing is
/// written if any row is bad).
pub fn import_csv(store: &Store, csv: &std::path::Path) -> Result<Imported, PipelineError> {
    let rows = crate::store::csv::read_averages(csv)?;
    let (k, t) = import_key(&rows)?;
    let label = csv.display().to_string();
    // A damaged import is quarantined and imported again from the CSV.
    let new = match store.check_run(import::NAME, &k)? {
        Health::Good => false,
        Health::Missing => true,
        Health::Damaged(d) => {
            store.quarantine(import::NAME, &k, &label, &d)?;
            true
        }
    };
    if new {
        let rec = import_node(&t).record(&k, 0.0, 1);
        store.write_output(
            &rec,
            std::slice::from_ref(&t),
            &program_for(&ProgramId::current(), import::NAME),
        )?;
        store.log("ran", import::NAME, &k, &label, 0.0)?;
    } else {
        store.log("reused", import::NAME, &k, &label, 0.0)?;
    }
    Ok(Imported {
        key: k,
        rows: rows.len(),
        new,
        table: t,
    })
}
