//! Colours and marker shapes. One style per γ̇ (and per x_max, per φ, per N)
//! chosen from the *whole campaign's* sorted ladder, so a γ̇ keeps its colour
//! and symbol in every figure, as in the paper where Fig. `params` is the key.

use plotters::style::RGBColor;

/// Marker shapes, in the order they are handed out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    Circle,
    Square,
    TriangleUp,
    Diamond,
    TriangleDown,
    Cross,
    Pentagon,
    Star,
    // Second-key shapes (x_max, N): never in a γ̇ ladder.
    TriangleRight,
    TriangleLeft,
    Hexagon,
    Hourglass,
}

impl Shape {
    const ALL: [Shape; 8] = [
        Shape::Circle,
        Shape::Square,
        Shape::TriangleUp,
        Shape::Diamond,
        Shape::TriangleDown,
        Shape::Cross,
        Shape::Pentagon,
        Shape::Star,
    ];

    /// The shapes of a second key (x_max, N): disjoint from `ALL`, the γ̇
    /// ladder's, so a reader never takes an x_max or an N for a γ̇.
    pub const SECOND: [Shape; 4] = [
        Shape::TriangleRight,
        Shape::Hexagon,
        Shape::TriangleLeft,
        Shape::Hourglass,
    ];

    /// The outline of the marker, in pixels around its centre, radius `r`.
    #[must_use]
    pub fn outline(self, r: f64) -> Vec<(i32, i32)> {
        let poly = |n: usize, phase: f64, rad: f64| -> Vec<(f64, f64)> {
            (0..n)
                .map(|k| {
                    let t = phase + std::f64::consts::TAU * k as f64 / n as f64;
                    (rad * t.cos(), -rad * t.sin())
                })
                .collect()
        };
        let up = std::f64::consts::FRAC_PI_2;
        let pts: Vec<(f64, f64)> = match self {
            Shape::Circle => poly(16, 0.0, r),
            Shape::Square => poly(4, std::f64::consts::FRAC_PI_4, r * 1.2),
            Shape::TriangleUp => poly(3, up, r * 1.3),
            Shape::Diamond => poly(4, 0.0, r * 1.3),
            Shape::TriangleDown => poly(3, -up, r * 1.3),
            Shape::Pentagon => poly(5, up, r * 1.15),
            Shape::TriangleRight => poly(3, 0.0, r * 1.3),
            Shape::TriangleLeft => poly(3, std::f64::consts::PI, r * 1.3),
            Shape::Hexagon => poly(6, 0.0, r * 1.15),
            Shape::Hourglass => {
                let (a, b) = (r * 1.1, r * 1.2);
                vec![(-a, -b), (a, -b), (0.0, 0.0), (a, b), (-a, b), (0.0, 0.0)]
            }
            Shape::Cross => {
                let (a, b) = (r * 0.35, r * 1.2);
                vec![
                    (-a, -b),
                    (a, -b),
                    (a, -a),
                    (b, -a),
                    (b, a),
                    (a, a),
                    (a, b),
                    (-a, b),
                    (-a, a),
                    (-b, a),
                    (-b, -a),
                    (-a, -a),
                ]
            }
            Shape::Star => {
                let outer = poly(5, up, r * 1.4);
                let inner = poly(5, up + std::f64::consts::PI / 5.0, r * 0.6);
                outer
                    .into_iter()
                    .zip(inner)
                    .flat_map(|(o, i)| [o, i])
                    .collect()
            }
        };
        pts.into_iter()
            .map(|(x, y)| (x.round() as i32, y.round() as i32))
            .collect()
    }
}

/// How one data set is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mark {
    pub color: RGBColor,
    pub shape: Shape,
    /// Hollow markers are handed out after the filled ones run out.
    pub filled: bool,
}

/// Ten well-separated colours (Tableau 10), readable on white.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
];

/// The `i`-th style of a ladder: colour and shape both cycle, with coprime
/// periods (10, 8), so neighbouring entries differ in both; after 40 entries
/// markers go hollow.
#[must_use]
pub fn mark(i: usize) -> Mark {
    Mark {
        color: PALETTE[i % PALETTE.len()],
        shape: Shape::ALL[i % Shape::ALL.len()],
        filled: (i / 40).is_multiple_of(2),
    }
}

/// Marks of a second key (x_max in the window scans, N in finitesize):
/// a sequential dark-to-light ramp (order reads as size) with shapes of
/// their own (`Shape::SECOND`), so they never look like a γ̇ of Fig.
/// params (Tableau colours, `Shape::ALL`).
#[must_use]
pub fn ramp_mark(i: usize, n: usize) -> Mark {
    // Five stops of matplotlib's "plasma", darkest first.
    const STOPS: [(f64, f64, f64); 5] = [
        (13.0, 8.0, 135.0),
        (126.0, 3.0, 168.0),
        (204.0, 71.0, 120.0),
        (248.0, 149.0, 64.0),
        (220.0, 190.0, 20.0),
    ];
    #[allow(clippy::cast_precision_loss)]
    // Up to 0.8 of the ramp: its yellow end is unreadable on white.
    let t = if n <= 1 {
        0.0
    } else {
        0.8 * i as f64 / (n - 1) as f64
    };
    let color = lerp(&STOPS, t);
    Mark {
        color,
        shape: Shape::SECOND[i % Shape::SECOND.len()],
        filled: true,
    }
}

/// The colour of φ on a continuous scale over `range` ("viridis", dark =
/// low φ), clamped at its ends: φ reads off a colour bar, not a list.
#[must_use]
pub fn phi_color(phi: f64, range: (f64, f64)) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (223.0, 210.0, 30.0),
    ];
    let t = ((phi - range.0) / (range.1 - range.0)).clamp(0.0, 1.0);
    lerp(&STOPS, if t.is_finite() { t } else { 0.0 })
}

fn lerp(stops: &[(f64, f64, f64)], t: f64) -> RGBColor {
    #[allow(clippy::cast_precision_loss)]
    let x = t * (stops.len() - 1) as f64;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let i = (x.floor() as usize).min(stops.len() - 2);
    #[allow(clippy::cast_precision_loss)]
    let f = x - i as f64;
    let (a, b) = (stops[i], stops[i + 1]);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let c = |u: f64, v: f64| (u + (v - u) * f).round().clamp(0.0, 255.0) as u8;
    RGBColor(c(a.0, b.0), c(a.1, b.1), c(a.2, b.2))
}

/// The same mark drawn hollow: a point that is shown but is not a result
/// (a fit that is not self-consistent or implausible, a state point that
/// failed the steady-state or error-plateau check).
#[must_use]
pub fn hollow(m: Mark) -> Mark {
    // A cross is drawn with lines only: "hollow" would look the same, so it
    // is drawn pale instead (halfway to white), still in its γ̇ colour.
    let color = if m.shape == Shape::Cross {
        let RGBColor(r, g, b) = m.color;
        let pale = |c: u8| c / 2 + 128;
        RGBColor(pale(r), pale(g), pale(b))
    } else {
        m.color
    };
    Mark {
        filled: false,
        color,
        ..m
    }
}

/// A ladder of values (γ̇, x_max, φ, N), each with its fixed style.
#[derive(Debug, Clone, Default)]
pub struct Ladder {
    values: Vec<f64>,
}

impl Ladder {
    /// The distinct finite values of `vals`, sorted **descending** (the paper's
    /// γ̇ order: largest first).
    #[must_use]
    pub fn new(vals: impl IntoIterator<Item = f64>) -> Self {
        let mut values: Vec<f64> = vals.into_iter().filter(|v| v.is_finite()).collect();
        values.sort_by(|a, b| b.total_cmp(a));
        values.dedup_by(|a, b| same(*a, *b));
        Self { values }
    }

    /// The values, largest first.
    #[must_use]
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// The style of `v`; values not in the ladder get a style past its end.
    #[must_use]
    pub fn mark(&self, v: f64) -> Mark {
        let i = self
            .values
            .iter()
            .position(|&w| same(v, w))
            .unwrap_or(self.values.len());
        mark(i)
    }
}

/// Two ladder values are one rung when they agree to 1e-9 relative: values
/// read back from CSV or recomputed as 5e-6 vs 5.000000000001e-6 are the same
/// γ̇ to a physicist, but distinct γ̇ in any campaign differ by far more.
#[must_use]
pub fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every shape's hollow mark must differ visibly from its filled one:
    /// a line-only cross cannot be "unfilled", so it changes colour.
    #[test]
    fn hollow_marks_differ_from_filled_ones() {
        for shape in Shape::ALL.into_iter().chain(Shape::SECOND) {
            let m = Mark {
                color: RGBColor(140, 86, 75),
                shape,
                filled: true,
            };
            let h = hollow(m);
            assert!(!h.filled);
            if shape == Shape::Cross {
                assert_ne!(h.color, m.color, "a hollow cross must be pale");
            } else {
                assert_eq!(h.color, m.color, "{shape:?} keeps its colour");
            }
        }
    }

    #[test]
    fn ladder_styles_are_stable_and_distinct() {
        let l = Ladder::new([1e-5, 1e-4, 1e-5, 1e-6]);
        assert_eq!(l.values(), &[1e-4, 1e-5, 1e-6]);
        assert_eq!(l.mark(1e-5), mark(1));
        assert_eq!(l.mark(1e-5 * (1.0 + 1e-12)), mark(1));
        assert_ne!(l.mark(1e-4), l.mark(1e-6));
        assert_eq!(l.mark(3.0), mark(3), "unknown values go past the end");
    }

    #[test]
    fn same_rejects_distinct_rungs() {
        assert!(same(5e-6, 5e-6 * (1.0 + 1e-12)));
        assert!(!same(5e-6, 5.001e-6), "a deliberately different rung");
        assert!(!same(0.8433, 0.8434));
    }

    #[test]
    fn ramps_run_dark_to_light_and_clamp() {
        let lum =
            |c: RGBColor| 0.3 * f64::from(c.0) + 0.59 * f64::from(c.1) + 0.11 * f64::from(c.2);
        assert!(lum(ramp_mark(0, 4).color) < lum(ramp_mark(3, 4).color));
        let r = (0.838, 0.846);
        assert!(lum(phi_color(0.838, r)) < lum(phi_color(0.846, r)));
        assert_eq!(phi_color(0.80, r), phi_color(0.838, r), "clamped below");
        assert_ne!(phi_color(0.842, r), phi_color(0.846, r));
        assert!(!PALETTE.contains(&ramp_mark(1, 4).color), "not a γ̇ colour");
    }

    #[test]
    fn second_key_shapes_are_never_gamma_dot_shapes() {
        for i in 0..12 {
            let s = ramp_mark(i, 12).shape;
            assert!(!Shape::ALL.contains(&s), "{i}: {s:?} is a γ̇ shape");
            assert!(!(0..80).any(|k| mark(k).shape == s), "{s:?}");
        }
        assert_ne!(ramp_mark(0, 4).shape, ramp_mark(1, 4).shape);
    }

    #[test]
    fn every_shape_has_an_outline_around_its_centre() {
        for s in Shape::ALL.into_iter().chain(Shape::SECOND) {
            let o = s.outline(4.0);
            assert!(o.len() >= 3, "{s:?}");
            assert!(
                o.iter().all(|&(x, y)| x.abs() <= 6 && y.abs() <= 6),
                "{s:?}: {o:?}"
            );
        }
    }
}
