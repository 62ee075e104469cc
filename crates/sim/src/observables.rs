//! Sampled observables: the time series of one run.
//!
//! All tensors are per unit area, symmetric, and summed over pairs once:
//! elastic p_el = L⁻² Σ_{i<j} f_el_ij ⊗ r_ij, dissipative likewise with
//! f_dis_ij, kinetic L⁻² Σ m_i v'_i ⊗ v'_i with v' the velocity relative to the
//! affine profile γ̇(y − L/2)·x̂. `energy` is the elastic energy per particle;
//! `z` the mean number of contacts per particle (rattlers included).
//! Samples are instantaneous values, every `sample_every` of strain.

/// Column-wise samples; the order of fields is the on-disk column order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TimeSeries {
    pub step: Vec<u64>,
    pub strain: Vec<f64>,
    pub pel_xx: Vec<f64>,
    pub pel_yy: Vec<f64>,
    pub pel_xy: Vec<f64>,
    pub pkin_xx: Vec<f64>,
    pub pkin_yy: Vec<f64>,
    pub pkin_xy: Vec<f64>,
    pub pdis_xx: Vec<f64>,
    pub pdis_yy: Vec<f64>,
    pub pdis_xy: Vec<f64>,
    pub energy: Vec<f64>,
    pub z: Vec<f64>,
}

/// One row of a [`TimeSeries`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sample {
    pub step: u64,
    pub strain: f64,
    /// (xx, yy, xy)
    pub pel: [f64; 3],
    pub pkin: [f64; 3],
    pub pdis: [f64; 3],
    pub energy: f64,
    pub z: f64,
}

impl TimeSeries {
    /// Number of samples.
    #[must_use]
    pub fn len(&self) -> usize {
        self.step.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.step.is_empty()
    }

    /// Appends one row.
    pub fn push(&mut self, s: &Sample) {
        self.step.push(s.step);
        self.strain.push(s.strain);
        self.pel_xx.push(s.pel[0]);
        self.pel_yy.push(s.pel[1]);
        self.pel_xy.push(s.pel[2]);
        self.pkin_xx.push(s.pkin[0]);
        self.pkin_yy.push(s.pkin[1]);
        self.pkin_xy.push(s.pkin[2]);
        self.pdis_xx.push(s.pdis[0]);
        self.pdis_yy.push(s.pdis[1]);
        self.pdis_xy.push(s.pdis[2]);
        self.energy.push(s.energy);
        self.z.push(s.z);
    }

    /// Elastic pressure p = (p_xx + p_yy)/2 per sample.
    #[must_use]
    pub fn pressure(&self) -> Vec<f64> {
        self.pel_xx
            .iter()
            .zip(&self.pel_yy)
            .map(|(a, b)| 0.5 * (a + b))
            .collect()
    }

    /// Elastic shear stress σ = −p_xy per sample.
    #[must_use]
    pub fn shear_stress(&self) -> Vec<f64> {
        self.pel_xy.iter().map(|v| -v).collect()
    }

    /// The float columns with their names, in on-disk order (after `step`).
    #[must_use]
    pub fn float_columns(&self) -> [(&'static str, &[f64]); 12] {
        [
            ("strain", &self.strain),
            ("pel_xx", &self.pel_xx),
            ("pel_yy", &self.pel_yy),
            ("pel_xy", &self.pel_xy),
            ("pkin_xx", &self.pkin_xx),
            ("pkin_yy", &self.pkin_yy),
            ("pkin_xy", &self.pkin_xy),
            ("pdis_xx", &self.pdis_xx),
            ("pdis_yy", &self.pdis_yy),
            ("pdis_xy", &self.pdis_xy),
            ("energy", &self.energy),
            ("z", &self.z),
        ]
    }

    /// Mutable float columns in the same order, for readers filling one in.
    pub fn float_columns_mut(&mut self) -> [&mut Vec<f64>; 12] {
        [
            &mut self.strain,
            &mut self.pel_xx,
            &mut self.pel_yy,
            &mut self.pel_xy,
            &mut self.pkin_xx,
            &mut self.pkin_yy,
            &mut self.pkin_xy,
            &mut self.pdis_xx,
            &mut self.pdis_yy,
            &mut self.pdis_xy,
            &mut self.energy,
            &mut self.z,
        ]
    }
}
