//! Physical parameters and state points, with validation.
//!
//! The model is the paper's (Section "Model and Simulation Method"): 50/50
//! bidisperse disks, d_b/d_s = `size_ratio`, masses proportional to area,
//! elastic repulsion V = (k_e/α)(1 − r/d_ij)^α on overlap, normal contact
//! dissipation with k_d = 1/Q (units of [`crate::units`]). A state point is
//! (N, φ, γ̇). Everything is validated before an engine is built so that bad
//! input is reported with the offending field instead of a NaN run.

use crate::units;

/// Errors of [`Model::validate`] and [`StatePoint::validate`]; each names the
/// field and why its value is rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    #[error("{field} = {value}: {reason}")]
    Field {
        field: &'static str,
        value: String,
        reason: &'static str,
    },
    /// Δt at or beyond [`Model::dt_bound`].
    #[error(
        "dt = {dt}: must be < {bound:.4} τ_e, the step beyond which one contact of two small disks \
         is integrated unstably (its oscillation, 2/ω = √2 τ_e, or its damping, Q τ_e); \
         the paper uses 0.1"
    )]
    TimeStep { dt: f64, bound: f64 },
}

impl ModelError {
    /// The field the error is about (`dt`, `phi`, …).
    #[must_use]
    pub fn field(&self) -> &'static str {
        match self {
            ModelError::Field { field, .. } => field,
            ModelError::TimeStep { .. } => "dt",
        }
    }
}

fn bad(field: &'static str, value: impl std::fmt::Display, reason: &'static str) -> ModelError {
    ModelError::Field {
        field,
        value: value.to_string(),
        reason,
    }
}

/// The interaction and integration parameters. `Default` is the paper's model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model {
    /// Exponent α of the elastic potential (2 = harmonic).
    pub alpha: f64,
    /// Elasticity parameter Q = τ_d/τ_e; the damping constant is k_d = 1/Q
    /// (Q = ∞: no dissipation).
    pub q: f64,
    /// Diameter ratio d_b/d_s of the two species (50/50 by number).
    pub size_ratio: f64,
    /// Time step in units of τ_e.
    pub dt: f64,
}

impl Default for Model {
    fn default() -> Self {
        Model {
            alpha: 2.0,
            q: 1.0,
            size_ratio: 1.4,
            dt: 0.1,
        }
    }
}

impl Model {
    /// Rejects parameters that make the dynamics meaningless or unstable.
    /// α must exceed 1 so the force vanishes continuously at contact.
    pub fn validate(&self) -> Result<(), ModelError> {
        if !(self.alpha.is_finite() && self.alpha > 1.0) {
            return Err(bad("alpha", self.alpha, "must be finite and > 1"));
        }
        // Q = ∞ is allowed: k_d = 0, no dissipation (energy-conservation tests).
        if self.q.is_nan() || self.q <= 0.0 {
            return Err(bad("q", self.q, "must be > 0 (inf: no dissipation)"));
        }
        if !(self.size_ratio.is_finite() && self.size_ratio >= 1.0) {
            return Err(bad(
                "size_ratio",
                self.size_ratio,
                "must be finite and >= 1",
            ));
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(bad("dt", self.dt, "must be finite and > 0"));
        }
        let bound = self.dt_bound();
        if self.dt >= bound {
            return Err(ModelError::TimeStep { dt: self.dt, bound });
        }
        Ok(())
    }

    /// The time step beyond which the integrator certainly diverges, in
    /// τ_e: the fastest elementary motion of every packing is one contact
    /// of two small disks (reduced mass μ = m_s/2). With the harmonic
    /// contact's stiffness k = k_e/d_s² (α = 2; for other α it sets the
    /// scale of the overlap-dependent stiffness) it oscillates at
    /// ω = √(k/μ) = √2/τ_e, and its normal damping k_d = 1/Q relaxes the
    /// relative velocity at the rate γ = k_d/μ = 2/Q. Velocity Verlet is
    /// stable for ω·Δt < 2 only, and the explicit (Heun) update of a
    /// velocity relaxing at rate γ for γ·Δt < 2 only: Δt < min(√2, Q) τ_e.
    /// This is a necessary bound, not a sufficient one: a disk with z
    /// contacts has modes up to ≈ √z times faster, so accurate runs take
    /// Δt well below it (the paper's 0.1 at Q = 1 is a tenth of it).
    #[must_use]
    pub fn dt_bound(&self) -> f64 {
        let mu = units::M_SMALL / 2.0;
        let k = units::K_E / (units::D_SMALL * units::D_SMALL);
        let omega = (k / mu).sqrt();
        let gamma = self.kd() / mu;
        let by_oscillation = 2.0 / omega;
        if gamma > 0.0 {
            by_oscillation.min(2.0 / gamma)
        } else {
            by_oscillation
        }
    }

    /// Damping constant k_d = 1/Q in simulation units.
    #[must_use]
    pub fn kd(&self) -> f64 {
        units::kd_from_q(self.q)
    }

    /// Box side L of N disks (half small, half big) at packing fraction φ:
    /// φ = πN/(2L²)·[(d_s/2)² + (d_b/2)²].
    #[must_use]
    pub fn box_side(&self, n: usize, phi: f64) -> f64 {
        let ds = units::D_SMALL;
        let db = ds * self.size_ratio;
        let area = (ds * ds + db * db) / 4.0;
        (std::f64::consts::PI * n as f64 * area / (2.0 * phi)).sqrt()
    }
}

/// One point of the campaign: system size, packing fraction, strain rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StatePoint {
    /// Number of disks (even: half small, half big).
    pub n: usize,
    /// Packing fraction φ.
    pub phi: f64,
    /// Shear strain rate γ̇ (flow along x, gradient along y).
    pub gdot: f64,
}

impl StatePoint {
    /// N ≥ 2 and even, 0 < φ < 1, γ̇ finite and ≥ 0.
    pub fn validate(&self) -> Result<(), ModelError> {
        if self.n < 2 || !self.n.is_multiple_of(2) {
            return Err(bad("n", self.n, "must be even and >= 2"));
        }
        if self.n > u32::MAX as usize {
            return Err(bad("n", self.n, "must fit in 32 bits"));
        }
        if !(self.phi.is_finite() && self.phi > 0.0 && self.phi < 1.0) {
            return Err(bad("phi", self.phi, "must lie in (0, 1)"));
        }
        if !(self.gdot.is_finite() && self.gdot >= 0.0) {
            return Err(bad("gdot", self.gdot, "must be finite and >= 0"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_time_step_beyond_the_contact_bound_is_refused() {
        // Q = 1: the damping bound Q τ_e = 1 is below the oscillation's √2.
        let m = Model::default();
        assert_eq!(m.dt_bound().to_bits(), 1.0f64.to_bits());
        // Q = ∞ (no damping): the oscillation alone, 2/√2 = √2.
        let free = Model {
            q: f64::INFINITY,
            ..m
        };
        // 2/√2 is √2 up to the rounding of one division (1 ulp = 2.2e-16
        // at 1.41); a wrong bound (1, or 2) is off by far more.
        assert!(
            (free.dt_bound() - 2f64.sqrt()).abs() < 1e-15,
            "{}",
            free.dt_bound()
        );
        for (dt, ok) in [(0.1, true), (0.99, true), (1.0, false), (5.0, false)] {
            let r = Model { dt, ..m }.validate();
            assert_eq!(r.is_ok(), ok, "dt = {dt}: {r:?}");
            if let Err(e) = r {
                assert_eq!(e.field(), "dt");
                assert!(
                    e.to_string()
                        .starts_with(&format!("dt = {dt}: must be < 1.0000")),
                    "{e}"
                );
            }
        }
        // Q = 10: the oscillation's bound √2 rules.
        let stiff = Model {
            q: 10.0,
            dt: 1.2,
            ..m
        };
        assert!(stiff.validate().is_ok());
        assert!(Model { dt: 1.5, ..stiff }.validate().is_err());
    }

    #[test]
    fn paper_defaults_validate() {
        assert!(Model::default().validate().is_ok());
        let p = StatePoint {
            n: 1024,
            phi: 0.84,
            gdot: 1e-4,
        };
        assert!(p.validate().is_ok());
    }

    #[test]
    fn bad_fields_are_named() {
        let cases = [
            (
                StatePoint {
                    n: 3,
                    phi: 0.8,
                    gdot: 0.0,
                },
                "n",
            ),
            (
                StatePoint {
                    n: 0,
                    phi: 0.8,
                    gdot: 0.0,
                },
                "n",
            ),
            (
                StatePoint {
                    n: 4,
                    phi: 1.0,
                    gdot: 0.0,
                },
                "phi",
            ),
            (
                StatePoint {
                    n: 4,
                    phi: 0.0,
                    gdot: 0.0,
                },
                "phi",
            ),
            (
                StatePoint {
                    n: 4,
                    phi: 0.5,
                    gdot: -1e-3,
                },
                "gdot",
            ),
            (
                StatePoint {
                    n: 4,
                    phi: 0.5,
                    gdot: f64::NAN,
                },
                "gdot",
            ),
        ];
        for (p, field) in cases {
            let err = p.validate().expect_err("must be rejected");
            assert_eq!(err.field(), field, "{err}");
        }
        let m = Model {
            dt: 0.0,
            ..Model::default()
        };
        assert!(m.validate().expect_err("dt").to_string().starts_with("dt"));
        let m = Model {
            alpha: 1.0,
            ..Model::default()
        };
        assert!(m.validate().is_err());
    }

    #[test]
    fn box_side_reproduces_phi() {
        let m = Model::default();
        let l = m.box_side(4096, 0.8434);
        let phi = std::f64::consts::PI * 4096.0 / (2.0 * l * l) * (0.25 + 0.49);
        // Only rounding in sqrt and products: 1e-14 relative is ample.
        assert!((phi - 0.8434).abs() < 1e-14, "{phi}");
    }
}
