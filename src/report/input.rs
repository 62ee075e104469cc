//! What the report is made from: the stage tables of one campaign, read by
//! name and by column name, plus the campaign description and provenance.

use std::collections::BTreeMap;

use super::frame::Frame;
use crate::store::{Provenance, Table};

/// Where one table came from (the store's provenance of its file).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StageRecord {
    pub stage: String,
    pub table: String,
    pub key: String,
    pub stage_version: String,
    pub program_version: String,
    pub wall_s: f64,
    pub threads: usize,
    /// Unix seconds; the only timestamp the report prints (it comes from the
    /// store, so an unchanged store gives unchanged reports).
    pub created_at: u64,
    pub content_hash: String,
}

/// Everything the report needs. Built from the store by the runner (or by
/// tests from synthetic tables); the report never recomputes a stage.
#[derive(Debug, Clone, Default)]
pub struct ReportInput {
    /// Stage tables by table name: `averages`, `fits_plain`, `fits_corrected`,
    /// `stability`, `logcorr`, `hardcore`, `hardcore_points`, `mu_at_phiJ`,
    /// `finite_size`, `table1`, ... (any others are listed and linked too).
    pub tables: BTreeMap<String, Frame>,
    /// The campaign as configured: preset name, N, φ list, γ̇ ladder, strains,
    /// seeds, ... (free-form key → value, printed in order).
    /// (in the order given).
    pub campaign: Vec<(String, String)>,
    /// One record per table read, for the provenance section.
    pub provenance: Vec<StageRecord>,
    /// Version of the program writing the report.
    pub program_version: String,
    /// Table exports to write and link: name → (CSV text, Markdown text),
    /// from the store's own writers, so they match what `jamming run` exports.
    pub exports: BTreeMap<String, (String, String)>,
    /// Stage settings as configured, flattened to `stage.key` → value text
    /// (`fits_plain.phi_min`, `hardcore.i_max`, ...), for the banner's
    /// departures from the paper.
    pub settings: BTreeMap<String, String>,
    /// The campaign's own departures from the paper (`[report].departures`),
    /// listed after those the report reads off the tables.
    pub declared_departures: Vec<String>,
}

impl ReportInput {
    /// Adds a store table (and its provenance) under its own name.
    pub fn add_table(&mut self, table: &Table, prov: Option<&Provenance>) {
        let mut f = Frame::new();
        for c in table.columns() {
            f.push(&c.name, c.data.clone());
        }
        f.meta = table.metadata().clone();
        let name = table.name().to_string();
        if let Some(p) = prov {
            self.provenance.push(StageRecord {
                stage: p.stage.clone(),
                table: name.clone(),
                key: p.key.to_string(),
                stage_version: p.stage_version.clone(),
                program_version: p.program_version.clone(),
                wall_s: p.wall_s,
                threads: p.threads,
                created_at: p.created_at,
                content_hash: p.content_hash.clone(),
            });
        }
        self.exports
            .insert(name.clone(), (table.to_csv(), table.to_markdown()));
        self.tables.insert(name, f);
    }

    /// The table called `name`.
    #[must_use]
    pub fn table(&self, name: &str) -> Option<&Frame> {
        self.tables.get(name)
    }

    /// The first of `names` that exists and has every column in `cols`;
    /// stages may split their output into several tables, and this keeps the
    /// report working whichever of the documented names a stage uses.
    #[must_use]
    pub fn find(&self, names: &[&str], cols: &[&str]) -> Option<&Frame> {
        names
            .iter()
            .filter_map(|n| self.tables.get(*n))
            .find(|f| cols.iter().all(|c| f.column(c).is_some()))
    }
}
