//! The sheared periodic square box (Lees–Edwards boundaries).
//!
//! Positions live in [0, L)². The periodic image of the box above (y + L) is
//! displaced along x by the offset δ(γ) = L·frac(γ) and moves at +γ̇L relative
//! to the box, so a uniform strain γ(t) = γ̇t is imposed with the mean flow
//! v_x = γ̇(y − L/2). Crossing rules (the only place the boundary acts):
//! leaving through the top (y ≥ L): y −= L, x −= δ, v_x −= γ̇L; through the
//! bottom (y < 0): y += L, x += δ, v_x += γ̇L. The minimum image of a pair does
//! the same to the separation and the relative velocity, so the damping sees
//! the ±γ̇L shift.

/// Box geometry at one strain. Copy it per step: `offset` changes with time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeesEdwards {
    /// Box side.
    pub l: f64,
    /// Image offset δ ∈ [0, L) at the current strain.
    pub offset: f64,
    /// γ̇L: relative velocity of vertically adjacent images.
    pub shear_velocity: f64,
}

impl LeesEdwards {
    /// The box of side `l` at accumulated strain `strain` under rate `gdot`.
    #[must_use]
    pub fn new(l: f64, strain: f64, gdot: f64) -> Self {
        let frac = strain - strain.floor();
        let mut offset = frac * l;
        if offset >= l {
            offset -= l;
        }
        LeesEdwards {
            l,
            offset,
            shear_velocity: gdot * l,
        }
    }

    /// Minimum-image separation r_i − r_j and relative velocity v_i − v_j
    /// (only v_x changes across the boundary). Valid when L/2 exceeds every
    /// interaction range, which the engine checks at start.
    #[inline(always)]
    #[must_use]
    pub fn image(&self, mut dx: f64, mut dy: f64, mut dvx: f64) -> (f64, f64, f64) {
        let l = self.l;
        let h = 0.5 * l;
        if dy > h {
            dy -= l;
            dx -= self.offset;
            dvx -= self.shear_velocity;
        } else if dy < -h {
            dy += l;
            dx += self.offset;
            dvx += self.shear_velocity;
        }
        // |dx| < 2L here, so two conditional shifts suffice.
        if dx > h {
            dx -= l;
            if dx > h {
                dx -= l;
            }
        } else if dx < -h {
            dx += l;
            if dx < -h {
                dx += l;
            }
        }
        (dx, dy, dvx)
    }

    /// Applies the crossing rules to a particle that moved to (x, y), with
    /// lab velocity x-components `vx` (all of them shift by ∓γ̇L), and folds x
    /// into [0, L). Moves of more than L per call are not supported (the
    /// integrator moves particles far less than that per step).
    #[inline(always)]
    pub fn wrap(&self, x: &mut f64, y: &mut f64, vx: &mut [f64]) {
        let l = self.l;
        if *y >= l {
            *y -= l;
            *x -= self.offset;
            for v in vx.iter_mut() {
                *v -= self.shear_velocity;
            }
        } else if *y < 0.0 {
            *y += l;
            *x += self.offset;
            for v in vx.iter_mut() {
                *v += self.shear_velocity;
            }
            // y + L can round up to exactly L when y is a tiny negative.
            if *y >= l {
                *y = 0.0;
            }
        }
        if *x >= l {
            *x -= l;
            if *x >= l {
                *x -= l;
            }
        } else if *x < 0.0 {
            *x += l;
            if *x < 0.0 {
                *x += l;
            }
            if *x >= l {
                *x = 0.0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_wraps_with_strain() {
        let b = LeesEdwards::new(10.0, 1.25, 1e-3);
        // 0.25·10 is exact in binary.
        assert_eq!(b.offset.to_bits(), 2.5f64.to_bits());
        let b = LeesEdwards::new(10.0, 0.999_999, 1e-3);
        assert!(b.offset < 10.0 && b.offset > 9.99);
        assert!((b.shear_velocity - 1e-2).abs() < 1e-17);
    }

    #[test]
    fn crossing_top_shifts_x_and_vx() {
        let b = LeesEdwards::new(10.0, 0.3, 0.1);
        let (mut x, mut y) = (5.0, 10.2);
        let mut v = [0.5, 0.7];
        b.wrap(&mut x, &mut y, &mut v);
        // Tolerances: one or two roundings of numbers of order 10.
        assert!((y - 0.2).abs() < 1e-12);
        assert!((x - 2.0).abs() < 1e-12, "x = {x}");
        assert!((v[0] - (0.5 - 1.0)).abs() < 1e-12 && (v[1] - (0.7 - 1.0)).abs() < 1e-12);
        let (mut x, mut y) = (9.0, -0.1);
        let mut v = [0.0];
        b.wrap(&mut x, &mut y, &mut v);
        assert!((y - 9.9).abs() < 1e-12);
        assert!((x - 2.0).abs() < 1e-12, "x = {x}");
        assert!((v[0] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn image_across_the_boundary_sees_the_offset() {
        let b = LeesEdwards::new(10.0, 0.3, 0.1);
        // i near the top, j near the bottom: j's image above sits at x_j + 3.
        let (dx, dy, dvx) = b.image(4.0 - 1.0, 9.8 - 0.1, 0.0);
        assert!((dy - (-0.3)).abs() < 1e-12);
        assert!((dx - 0.0).abs() < 1e-12, "dx = {dx}");
        assert!((dvx - (-1.0)).abs() < 1e-12);
        // And the pair seen from j is the exact negative.
        let (ex, ey, evx) = b.image(1.0 - 4.0, 0.1 - 9.8, 0.0);
        assert!((ex + dx).abs() < 1e-12 && (ey + dy).abs() < 1e-12 && (evx + dvx).abs() < 1e-12);
    }
}
