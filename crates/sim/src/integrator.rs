//! Time integration: velocity Verlet with a Heun-like predictor for the
//! velocity-dependent (dissipative) force.
//!
//! One step of length Δt, with a(t) known from the previous step:
//!
//! ```text
//! x(t+Δt) = x(t) + v(t)Δt + a(t)Δt²/2            (drift)
//! ṽ       = v(t) + a(t)Δt                        (Heun predictor)
//! a(t+Δt) = F(x(t+Δt), ṽ) / m                    (one force evaluation)
//! v(t+Δt) = v(t) + [a(t) + a(t+Δt)]Δt/2          (kick)
//! ```
//!
//! Plain velocity Verlet evaluates the damping with the half-step velocity
//! v(t) + a(t)Δt/2; the two-disk restitution at Δt = 0.1 then comes out ~22 %
//! below exp(−π). The full-step predictor ṽ is what the paper's "Heun-like
//! prestep" supplies; its remaining error is first order in Δt, from the
//! contact starting between steps.

/// A scheme with one force evaluation per step, split around it.
pub trait Integrator: Sync + Send + Copy {
    /// Displacement over the step and the velocity the force is evaluated
    /// with, from v(t) and a(t).
    fn drift(&self, v: [f64; 2], a: [f64; 2], dt: f64) -> ([f64; 2], [f64; 2]);
    /// v(t+Δt) from v(t), a(t) and a(t+Δt).
    fn kick(&self, v: [f64; 2], a_old: [f64; 2], a_new: [f64; 2], dt: f64) -> [f64; 2];
}

/// The paper's scheme (equations in the module comment).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct HeunVerlet;

impl Integrator for HeunVerlet {
    #[inline(always)]
    fn drift(&self, v: [f64; 2], a: [f64; 2], dt: f64) -> ([f64; 2], [f64; 2]) {
        let h = 0.5 * dt * dt;
        (
            [v[0] * dt + a[0] * h, v[1] * dt + a[1] * h],
            [v[0] + a[0] * dt, v[1] + a[1] * dt],
        )
    }

    #[inline(always)]
    fn kick(&self, v: [f64; 2], a_old: [f64; 2], a_new: [f64; 2], dt: f64) -> [f64; 2] {
        let h = 0.5 * dt;
        [
            v[0] + (a_old[0] + a_new[0]) * h,
            v[1] + (a_old[1] + a_new[1]) * h,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Free flight and constant acceleration are integrated exactly (the
    /// scheme is exact for polynomials of degree 2 in t).
    #[test]
    fn exact_for_constant_acceleration() {
        let (v, a, dt) = ([0.3, -0.2], [0.5, 0.25], 0.1);
        let (dx, vp) = HeunVerlet.drift(v, a, dt);
        let v1 = HeunVerlet.kick(v, a, a, dt);
        // 1e-15: a few roundings of O(0.1) numbers.
        assert!((dx[0] - (0.03 + 0.0025)).abs() < 1e-15);
        assert!((dx[1] - (-0.02 + 0.00125)).abs() < 1e-15);
        assert!((vp[0] - 0.35).abs() < 1e-15 && (v1[0] - 0.35).abs() < 1e-15);
        assert!((v1[1] - (-0.175)).abs() < 1e-15);
    }
}
