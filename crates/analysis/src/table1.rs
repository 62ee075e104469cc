//! The paper's Table I for this run.
