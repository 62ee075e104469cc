//! The status of a paper-analysis result, shared by every stage that writes
//! `status`/`reason` columns: its own module, because those stages (and the
//! report reading their tables back) depend on it and on nothing else of
//! any one analysis.

/// Why a result is what it is: the status column of every table of this
/// crate's paper-analysis stages (hardcore, mu_at_phiJ, logcorr, finite_size,
/// table1). An empty selection is a result, not an error.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// A fit or value was produced.
    Ok,
    /// Nothing to fit; the string says why (shown in the figure panel).
    Empty(String),
    /// A fit was attempted and did not give a trustworthy number.
    Failed(String),
    /// Numbers are given, but the selection rule's preconditions did not
    /// hold (e.g. Table I with no window judged stable); the string says why.
    Provisional(String),
    /// The fit converged to numbers its law cannot have (an exponent of the
    /// wrong sign): shown with this status, never a result; the string says
    /// which number and why.
    Implausible(String),
    /// The fit converged, but its χ² is improbable at its degrees of
    /// freedom ([`crate::gof`]): shown, never a result; the string gives χ²,
    /// dof and p.
    PoorFit(String),
}

impl Outcome {
    /// `ok`, `empty`, `failed`, `provisional`, `implausible` or `poor_fit`, as written in
    /// the `status` column.
    #[must_use]
    pub fn status(&self) -> &'static str {
        match self {
            Outcome::Ok => "ok",
            Outcome::Empty(_) => "empty",
            Outcome::Failed(_) => "failed",
            Outcome::Provisional(_) => "provisional",
            Outcome::Implausible(_) => "implausible",
            Outcome::PoorFit(_) => "poor_fit",
        }
    }

    /// The `reason` column: empty for `ok`.
    #[must_use]
    pub fn reason(&self) -> &str {
        match self {
            Outcome::Ok => "",
            Outcome::Empty(r)
            | Outcome::Failed(r)
            | Outcome::Provisional(r)
            | Outcome::Implausible(r)
            | Outcome::PoorFit(r) => r,
        }
    }

    /// Back from the `status` and `reason` columns (an unknown status is
    /// read as failed, keeping its text).
    #[must_use]
    pub fn from_columns(status: &str, reason: &str) -> Self {
        match status {
            "ok" => Outcome::Ok,
            "empty" => Outcome::Empty(reason.to_owned()),
            "provisional" => Outcome::Provisional(reason.to_owned()),
            "implausible" => Outcome::Implausible(reason.to_owned()),
            "poor_fit" => Outcome::PoorFit(reason.to_owned()),
            "failed" => Outcome::Failed(reason.to_owned()),
            other => Outcome::Failed(format!("unknown status `{other}`: {reason}")),
        }
    }

    /// True for [`Outcome::Ok`].
    #[must_use]
    pub fn is_ok(&self) -> bool {
        matches!(self, Outcome::Ok)
    }
}
