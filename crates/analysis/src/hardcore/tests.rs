use super::fits::judge;
use super::*;

fn converged(quantity: Quantity, exponent: f64) -> HardcoreFit {
    let mut f = HardcoreFit::empty(quantity, Outcome::Ok);
    f.phi_j = 0.843;
    f.exponent = exponent;
    f
}

/// Wrong-sign data make the fits fail before they converge (tests
/// `hardcore_*_with_a_wrong_sign_law_is_not_a_result`), so the guard is
/// tested on fits as the optimiser could return them.
#[test]
fn a_converged_fit_with_a_wrong_sign_exponent_is_implausible() {
    for (q, name) in [
        (Quantity::I, "a"),
        (Quantity::Mu, "ων"),
        (Quantity::MuFree, "ων"),
    ] {
        for bad in [-0.3, 0.0, f64::NAN] {
            let mut f = converged(q, bad);
            judge(&mut f);
            assert_eq!(f.outcome.status(), "implausible", "{q:?} {bad}");
            assert!(
                f.outcome.reason().starts_with(&format!("{name} = ")),
                "{:?}",
                f.outcome
            );
            // The numbers stay, for the table to show with the status.
            assert_eq!(f.phi_j.to_bits(), 0.843f64.to_bits());
        }
        let mut ok = converged(q, 0.5);
        judge(&mut ok);
        assert!(ok.outcome.is_ok(), "{q:?}: {:?}", ok.outcome);
        // A failed fit keeps its own reason.
        let mut failed = HardcoreFit::empty(q, Outcome::Failed("wall".into()));
        judge(&mut failed);
        assert_eq!(failed.outcome, Outcome::Failed("wall".into()));
    }
}
