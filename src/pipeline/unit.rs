//! The units a plan is executed in: what `jamming exec --target` names and
//! the Slurm executor submits. A type, so that the planner, the runner and
//! the executors cannot disagree on how the analysis unit is spelled.

use super::stages::import;

/// The name of the analysis unit (averages, or the import, and every
/// registry stage), as `jamming exec --target` takes it.
pub const ANALYSIS: &str = "analysis";

/// One execution unit of a plan.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Unit {
    /// A chain's simulate and trim runs, by chain id.
    Chain(String),
    /// The import of a `[source]` CSV.
    Import,
    /// Averages (or the import) and every registry stage.
    Analysis,
}

impl Unit {
    /// The unit's name: the chain id, `import` or `analysis`.
    #[must_use]
    pub fn name(&self) -> &str {
        match self {
            Unit::Chain(id) => id,
            Unit::Import => import::NAME,
            Unit::Analysis => ANALYSIS,
        }
    }
}

impl std::fmt::Display for Unit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_what_exec_targets_take() {
        assert_eq!(
            Unit::Chain("N64-phi0.84-seed1".into()).name(),
            "N64-phi0.84-seed1"
        );
        assert_eq!(Unit::Import.to_string(), "import");
        assert_eq!(Unit::Analysis.to_string(), "analysis");
    }
}
