//! Scaling models as the window scan sees them, and the data points they fit.
//!
//! A [`ScalingModel`] is a function p(φ, γ̇; θ) with an analytic gradient plus
//! the scaling variable x(φ, γ̇; θ) that the self-consistent selection needs.
//! The plain and corrected forms of the paper live here; the log-correction
//! form (Appendix B) implements the same trait in `logcorr` and gets the same
//! scan, selection and multi-start for free.

use crate::average::{Average, Observable};

/// One value to fit: an observable at (φ, γ̇) with its standard error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DataPoint {
    /// Packing fraction.
    pub phi: f64,
    /// Strain rate.
    pub gdot: f64,
    /// Observable value (p or σ).
    pub y: f64,
    /// One standard error of `y`.
    pub err: f64,
}

impl DataPoint {
    /// The points of one observable, sorted canonically by (φ, γ̇, y, err)
    /// bit patterns, so results never depend on the order rows arrived in.
    /// Points with a non-positive or non-finite value or error are dropped:
    /// a log-scale model cannot fit them and weights 1/err² would be infinite.
    #[must_use]
    pub fn from_averages(averages: &[Average], observable: Observable) -> Vec<DataPoint> {
        let mut pts: Vec<DataPoint> = averages
            .iter()
            .map(|a| {
                let (y, err) = observable.of(a);
                DataPoint {
                    phi: a.phi,
                    gdot: a.gdot,
                    y,
                    err,
                }
            })
            .filter(|p| {
                [p.phi, p.gdot, p.y, p.err].iter().all(|v| v.is_finite())
                    && p.gdot > 0.0
                    && p.y > 0.0
                    && p.err > 0.0
            })
            .collect();
        sort_canonical(&mut pts);
        pts
    }
}

/// Sorts by total order of (φ, γ̇, y, err): a deterministic order that any
/// permutation of the same rows maps to.
pub fn sort_canonical(pts: &mut [DataPoint]) {
    pts.sort_by(|a, b| {
        a.phi
            .total_cmp(&b.phi)
            .then(a.gdot.total_cmp(&b.gdot))
            .then(a.y.total_cmp(&b.y))
            .then(a.err.total_cmp(&b.err))
    });
}

/// Named roles that derived quantities and the selection need to find in
/// any model's parameter vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// φ_J.
    PhiJ,
    /// q = y/zν.
    Q,
    /// 1/zν.
    InvZnu,
    /// ω/z (corrected model only).
    OmegaZ,
}

/// A critical-scaling form fitted over windows of (φ, γ̇).
pub trait ScalingModel: Sync {
    /// Short name for tables: `plain`, `corrected`, `logcorr`.
    fn name(&self) -> &'static str;
    /// Parameter names in vector order (table column names: `phiJ`, `q`,
    /// `inv_znu`, `omega_z`, `a0`…, `b0`…, `c1`, `c2`).
    fn param_names(&self) -> &[&'static str];
    /// Index of a role in the parameter vector, if the model has it.
    fn index(&self, role: Role) -> Option<usize>;
    /// Model value at (φ, γ̇); writes ∂f/∂θ into `grad` (length = n_params).
    fn eval(&self, params: &[f64], phi: f64, gdot: f64, grad: &mut [f64]) -> f64;
    /// The scaling variable x whose |x| ≤ x_max defines the window.
    fn scaling_x(&self, params: &[f64], phi: f64, gdot: f64) -> f64;

    /// Number of parameters.
    fn n_params(&self) -> usize {
        self.param_names().len()
    }
    /// Index of a parameter by name.
    fn param_index(&self, name: &str) -> Option<usize> {
        self.param_names().iter().position(|n| *n == name)
    }
}

/// exp-polynomial Σ c_n x^n with its x-derivative, by Horner.
fn poly(coeffs: &[f64], x: f64) -> (f64, f64) {
    let mut v = 0.0;
    let mut d = 0.0;
    for &c in coeffs.iter().rev() {
        d = d * x + v;
        v = v * x + c;
    }
    (v, d)
}

/// The leading-scaling form p = γ̇^q exp(Σ_{n=0..5} aₙxⁿ), x = (φ − φ_J)/γ̇^{1/zν}
/// (paper Eq. escalfun). Parameters `phiJ, q, inv_znu, a0..a5`.
#[derive(Debug, Clone, Copy, Default)]
pub struct Plain;

impl Plain {
    /// Degree of the polynomial in the exponent.
    pub const DEGREE: usize = 5;
    const NAMES: [&'static str; 9] = ["phiJ", "q", "inv_znu", "a0", "a1", "a2", "a3", "a4", "a5"];
}

impl ScalingModel for Plain {
    fn name(&self) -> &'static str {
        "plain"
    }
    fn param_names(&self) -> &[&'static str] {
        &Self::NAMES
    }
    fn index(&self, role: Role) -> Option<usize> {
        match role {
            Role::PhiJ => Some(0),
            Role::Q => Some(1),
            Role::InvZnu => Some(2),
            Role::OmegaZ => None,
        }
    }
    fn eval(&self, params: &[f64], phi: f64, gdot: f64, grad: &mut [f64]) -> f64 {
        let (phij, q, s) = (params[0], params[1], params[2]);
        let l = gdot.ln();
        let gs = (-s * l).exp(); // γ̇^{-1/zν}
        let x = (phi - phij) * gs;
        let (a, da) = poly(&params[3..9], x);
        let f = (q * l + a).exp();
        grad[0] = -f * da * gs;
        grad[1] = f * l;
        grad[2] = -f * da * x * l;
        let mut xn = 1.0;
        for g in &mut grad[3..9] {
            *g = f * xn;
            xn *= x;
        }
        f
    }
    fn scaling_x(&self, params: &[f64], phi: f64, gdot: f64) -> f64 {
        (phi - params[0]) * (-params[2] * gdot.ln()).exp()
    }
}

/// The form with the leading correction to scaling (paper Eq. ecorrection with
/// escalfun2): p = γ̇^q [exp(Σ_{n=0..4} aₙxⁿ) + γ̇^{ω/z} b₀ exp(Σ_{n=1..3} bₙxⁿ)].
/// Parameters `phiJ, q, inv_znu, omega_z, a0..a4, b0..b3`.
#[derive(Debug, Clone, Copy, Default)]
pub struct Corrected;

impl Corrected {
    const NAMES: [&'static str; 13] = [
        "phiJ", "q", "inv_znu", "omega_z", "a0", "a1", "a2", "a3", "a4", "b0", "b1", "b2", "b3",
    ];
    /// Index of a₀.
    pub const A0: usize = 4;
    /// Index of b₀.
    pub const B0: usize = 9;
}

impl ScalingModel for Corrected {
    fn name(&self) -> &'static str {
        "corrected"
    }
    fn param_names(&self) -> &[&'static str] {
        &Self::NAMES
    }
    fn index(&self, role: Role) -> Option<usize> {
        match role {
            Role::PhiJ => Some(0),
            Role::Q => Some(1),
            Role::InvZnu => Some(2),
            Role::OmegaZ => Some(3),
        }
    }
    fn eval(&self, params: &[f64], phi: f64, gdot: f64, grad: &mut [f64]) -> f64 {
        let (phij, q, s, w) = (params[0], params[1], params[2], params[3]);
        let l = gdot.ln();
        let gs = (-s * l).exp();
        let x = (phi - phij) * gs;
        let (a, da) = poly(&params[4..9], x);
        // Σ_{n=1..3} bₙxⁿ = x·(b1 + b2 x + b3 x²)
        let (bp, dbp) = poly(&params[10..13], x);
        let b = x * bp;
        let db = bp + x * dbp;
        let b0 = params[9];
        // γ̇^q e^{A} and γ̇^{q+ω/z} e^{B} as single exponentials (three exp
        // per point instead of five: this is the inner loop of every fit).
        let t1 = (q * l + a).exp();
        let t2 = ((q + w) * l + b).exp();
        let corr = b0 * t2;
        let f = t1 + corr;
        let dfdx = t1 * da + corr * db;
        grad[0] = -dfdx * gs;
        grad[1] = f * l;
        grad[2] = -dfdx * x * l;
        grad[3] = corr * l;
        let mut xn = 1.0;
        for g in &mut grad[4..9] {
            *g = t1 * xn;
            xn *= x;
        }
        grad[9] = t2;
        let mut xn = x;
        for g in &mut grad[10..13] {
            *g = corr * xn;
            xn *= x;
        }
        f
    }
    fn scaling_x(&self, params: &[f64], phi: f64, gdot: f64) -> f64 {
        (phi - params[0]) * (-params[2] * gdot.ln()).exp()
    }
}

/// Data-driven start for the polynomial coefficients: with the exponents held
/// at a guess, ln(y) − shift(γ̇) = Σ cₙ xⁿ is *linear* in the cₙ, so a weighted
/// polynomial least-squares fit in log space (weights (y/err)², the
/// log-space errors) gives a₀…a_d without any hand-tuned guess. Returns `None`
/// when there are not enough points or the normal equations are singular.
///
/// `xs[i]` is the scaling variable of point i and `shift[i]` the part of
/// ln yᵢ the polynomial must not absorb (q ln γ̇ for the plain model,
/// q ln γ̇ + c₁ ln|ln γ̇| for the log-correction form).
#[must_use]
pub fn log_poly_seed(
    points: &[DataPoint],
    xs: &[f64],
    shift: &[f64],
    degree: usize,
) -> Option<Vec<f64>> {
    let k = degree + 1;
    if points.len() < k || xs.len() != points.len() || shift.len() != points.len() {
        return None;
    }
    let mut ata = nalgebra::DMatrix::<f64>::zeros(k, k);
    let mut atb = nalgebra::DVector::<f64>::zeros(k);
    for ((p, &x), &sh) in points.iter().zip(xs).zip(shift) {
        let w = (p.y / p.err).powi(2);
        let t = p.y.ln() - sh;
        let mut row = vec![1.0; k];
        for n in 1..k {
            row[n] = row[n - 1] * x;
        }
        for a in 0..k {
            atb[a] += w * row[a] * t;
            for b in 0..k {
                ata[(a, b)] += w * row[a] * row[b];
            }
        }
    }
    let sol = ata.cholesky()?.solve(&atb);
    sol.iter()
        .all(|v| v.is_finite())
        .then(|| sol.iter().copied().collect())
}

/// Starting values for the scan: the exponents from settings, and the
/// polynomial from the data unless `a0` is given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialGuess {
    /// φ_J start.
    pub phi_j: f64,
    /// q start.
    pub q: f64,
    /// 1/zν start.
    pub inv_znu: f64,
    /// ω/z start (corrected model; seeds the multi-start set).
    pub omega_z: f64,
    /// a₀ start; `None` = from the data (log-space polynomial fit).
    pub a0: Option<f64>,
}

impl Default for InitialGuess {
    /// The paper's final values (Table I) as starts.
    fn default() -> Self {
        InitialGuess {
            phi_j: 0.8434,
            q: 0.38,
            inv_znu: 0.32,
            omega_z: 0.35,
            a0: None,
        }
    }
}

/// Start vector for the plain model on `points`: exponents from the guess,
/// a₀…a₅ from [`log_poly_seed`] (degree lowered when points are few; `a0`
/// overridden when the guess fixes it).
#[must_use]
pub fn plain_start(guess: &InitialGuess, points: &[DataPoint]) -> Vec<f64> {
    let mut p = vec![0.0; Plain.n_params()];
    p[0] = guess.phi_j;
    p[1] = guess.q;
    p[2] = guess.inv_znu;
    let xs: Vec<f64> = points
        .iter()
        .map(|d| Plain.scaling_x(&p, d.phi, d.gdot))
        .collect();
    let shift: Vec<f64> = points.iter().map(|d| guess.q * d.gdot.ln()).collect();
    for degree in (0..=Plain::DEGREE).rev() {
        if let Some(c) = log_poly_seed(points, &xs, &shift, degree) {
            p[3..3 + c.len()].copy_from_slice(&c);
            break;
        }
    }
    if let Some(a0) = guess.a0 {
        p[3] = a0;
    }
    p
}
