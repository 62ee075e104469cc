//! `import`: averages from another code (CSV, header
//! `phi,gdot,N,p,p_err,sigma,sigma_err`), validated row by row in
//! `store::csv`, completed to the averages schema: μ and `mu_err` from the
//! CSV's optional `mu,mu_err` columns, else μ = σ/p with first-order error
//! propagation (p and σ taken as independent: an upper bound, recorded in
//! the metadata key `mu_err_source`), B = p/γ̇², `strain` NaN and `samples`
//! 0 (unknown).

use super::names;
use crate::analysis::average::Average;
use crate::store::{Table, TableError};

/// Stage name.
pub const NAME: &str = names::IMPORT;
/// Version. 1.2.0: B_p, B_σ in m_s (they read m_s/d_s², wrong in 2D),
/// every unit from the units table.
pub const VERSION: &str = "1.2.0";

/// The averages table (named `averages`) of validated rows.
pub fn table(rows: &[Average]) -> Result<Table, TableError> {
    let col = |f: &dyn Fn(&Average) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    // μ and its error from the CSV when it has them (a jackknife keeps the
    // p–σ correlation), else propagated as independent: an upper bound.
    let given = !rows.is_empty() && rows.iter().all(|a| a.mu_err.is_finite());
    let mu = col(&|a| if given { a.mu } else { a.sigma / a.p });
    let mu_err = col(&|a| {
        if given {
            a.mu_err
        } else {
            ((a.sigma_err / a.p).powi(2) + (a.sigma * a.p_err / (a.p * a.p)).powi(2)).sqrt()
        }
    });
    let mu_source = if given {
        "from the source (mu_err column)"
    } else {
        "propagated from p_err and sigma_err as uncorrelated: an upper bound"
    };
    use crate::store::units::{BAGNOLD, RATE, STRESS};
    let (st, b) = (STRESS.store, BAGNOLD.store);
    Table::new(super::averages::NAME)
        .with_f64("phi", "1", "packing fraction", col(&|a| a.phi))?
        .with_f64("gdot", RATE.store, "shear strain rate", col(&|a| a.gdot))?
        .with_u64(
            "N",
            "",
            "number of particles",
            rows.iter().map(|a| a.n).collect(),
        )?
        .with_f64("p", st, "mean elastic pressure", col(&|a| a.p))?
        .with_f64("p_err", st, "standard error of p", col(&|a| a.p_err))?
        .with_f64("sigma", st, "mean elastic shear stress", col(&|a| a.sigma))?
        .with_f64(
            "sigma_err",
            st,
            "standard error of sigma",
            col(&|a| a.sigma_err),
        )?
        .with_f64("mu", "1", "macroscopic friction sigma/p", mu)?
        .with_f64("mu_err", "1", "standard error of mu", mu_err)?
        .with_f64("Bp", b, "p/gdot^2", col(&|a| a.p / (a.gdot * a.gdot)))?
        .with_f64(
            "Bp_err",
            b,
            "standard error of Bp",
            col(&|a| a.p_err / (a.gdot * a.gdot)),
        )?
        .with_f64(
            "Bs",
            b,
            "sigma/gdot^2",
            col(&|a| a.sigma / (a.gdot * a.gdot)),
        )?
        .with_f64(
            "Bs_err",
            b,
            "standard error of Bs",
            col(&|a| a.sigma_err / (a.gdot * a.gdot)),
        )?
        .with_f64(
            "strain",
            "1",
            "total strain (unknown for imports)",
            vec![f64::NAN; rows.len()],
        )?
        .with_u64(
            "samples",
            "",
            "samples (unknown for imports)",
            vec![0; rows.len()],
        )?
        .with_bool(
            "plateau",
            "",
            "errors supplied by the source",
            vec![true; rows.len()],
        )
        .map(|t| t.with_meta("mu_err_source", mu_source))
}
