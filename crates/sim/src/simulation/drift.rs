//! The drift half of a step: positions, predicted velocities and the
//! affine-relative displacement, per particle.

use super::Simulation;
use crate::integrator::Integrator;
use crate::lees_edwards::LeesEdwards;

/// What the drift to a given step needs besides the particles' state.
#[derive(Debug, Clone, Copy)]
pub(super) struct DriftStep {
    /// The box of the step drifted to (its offset wraps the crossings).
    bx: LeesEdwards,
    /// γ̇Δt: the affine flow's x displacement per unit height.
    affine_dx: f64,
    half: f64,
    dt: f64,
}

impl DriftStep {
    /// Drifts the particles of `xc` (positions, predicted velocities) from
    /// their v, a; updates the affine-relative displacement u (measured
    /// from the height before the step, unwrapped) and, on a boundary
    /// crossing, v_x. Returns max |u|² (max is order-free).
    #[inline(always)]
    pub(super) fn apply<I: Integrator>(
        &self,
        integ: I,
        xc: &mut [[f64; 4]],
        vc: &mut [[f64; 2]],
        ac: &[[f64; 2]],
        uc: &mut [[f64; 2]],
    ) -> f64 {
        let mut m = 0.0f64;
        for k in 0..xc.len() {
            xc[k] = self.one(integ, xc[k], &mut vc[k], ac[k], &mut uc[k], &mut m);
        }
        m
    }

    /// [`DriftStep::apply`] reading the particles from `src` and writing
    /// them to `dst` (the thread team's two position buffers): the same
    /// arithmetic, without a copy first.
    #[inline(always)]
    pub(super) fn apply_from<I: Integrator>(
        &self,
        integ: I,
        src: &[[f64; 4]],
        dst: &mut [[f64; 4]],
        vc: &mut [[f64; 2]],
        ac: &[[f64; 2]],
        uc: &mut [[f64; 2]],
    ) -> f64 {
        let mut m = 0.0f64;
        for k in 0..dst.len() {
            dst[k] = self.one(integ, src[k], &mut vc[k], ac[k], &mut uc[k], &mut m);
        }
        m
    }

    /// One particle's drift: its new record, v_x and u updated, `m` the
    /// running max |u|².
    #[inline(always)]
    fn one<I: Integrator>(
        &self,
        integ: I,
        p: [f64; 4],
        v: &mut [f64; 2],
        a: [f64; 2],
        u: &mut [f64; 2],
        m: &mut f64,
    ) -> [f64; 4] {
        let (disp, vp) = integ.drift(*v, a, self.dt);
        let y_ref = p[1] - u[1];
        u[0] += disp[0] - self.affine_dx * (y_ref - self.half);
        u[1] += disp[1];
        *m = m.max(u[0] * u[0] + u[1] * u[1]);
        let (mut x, mut y) = (p[0] + disp[0], p[1] + disp[1]);
        let mut vx = [v[0], vp[0]];
        self.bx.wrap(&mut x, &mut y, &mut vx);
        v[0] = vx[0];
        [x, y, vx[1], vp[1]]
    }
}

impl Simulation {
    pub(super) fn drift_step(&self, step: u64) -> DriftStep {
        DriftStep {
            bx: self.box_at(step),
            affine_dx: self.point.gdot * self.model.dt,
            half: 0.5 * self.l,
            dt: self.model.dt,
        }
    }
}
