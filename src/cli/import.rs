//! `jamming import averages.csv`: validates a CSV of averages from another
//! code and stores it as an `import` artefact (and `reports/tables/averages.csv`).
//! Analyse it with a config holding `[source] averages = "file.csv"`.

use std::path::PathBuf;

use jamming::pipeline;
use jamming::store::Store;

use super::Global;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// CSV with header phi,gdot,N,p,p_err,sigma,sigma_err.
    pub csv: PathBuf,
}

pub fn run(global: &Global, args: Args) -> anyhow::Result<()> {
    let store = Store::open(&global.store);
    let imp = pipeline::import_csv(&store, &args.csv).map_err(super::common::classify)?;
    if imp.new {
        outln!(
            "imported {} rows from {}: key {}",
            imp.rows,
            args.csv.display(),
            imp.key
        );
    } else {
        outln!("already imported: {} rows, key {}", imp.rows, imp.key);
    }
    Store::export_table(
        &super::common::reports_root(global).join("tables"),
        &imp.table,
    )?;
    outln!(
        "analyse with a config holding: [source] averages = \"{}\"",
        args.csv.display()
    );
    Ok(())
}
