//! The one units convention of the whole program.
//!
//! Lengths in small-disk diameters (d_s = 1), masses in small-disk masses
//! (m_s = 1), energies in the elastic stiffness (k_e = 1); hence times in
//! τ_e = sqrt(m_s d_s² / k_e) = 1, strain rates in 1/τ_e, stresses (2D) in
//! k_e / d_s². The damping constant is k_d = 1/Q in these units, since
//! Q = sqrt(m_s k_e / (k_d d_s)²). The inertial number is I = γ̇ / sqrt(p)
//! (m_s = d_s = 1).

/// Diameter of a small disk.
pub const D_SMALL: f64 = 1.0;
/// Mass of a small disk.
pub const M_SMALL: f64 = 1.0;
/// Elastic stiffness.
pub const K_E: f64 = 1.0;

/// k_d from the elasticity parameter Q (units above).
#[must_use]
pub fn kd_from_q(q: f64) -> f64 {
    (M_SMALL * K_E).sqrt() / (q * D_SMALL)
}
