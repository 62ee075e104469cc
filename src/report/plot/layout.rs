//! Where a panel's axes end and its legend and notes go: the axes from the
//! results (an excluded point never sets them), the boxes in a free corner
//! or beside the plot.

use super::legend::legend_box;
use super::text::plain;
use super::{Axis, PANEL_H, PANEL_W, Panel, Pt};

/// The smallest and largest of `vals` ((∞, −∞) when there are none).
pub fn extent(vals: impl IntoIterator<Item = f64>) -> (f64, f64) {
    vals.into_iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        })
}

/// The values inside Tukey's outer fences, [Q₁ − 3·IQR, Q₃ + 3·IQR]
/// (quartiles by linear interpolation), the IQR at least `floor` (the
/// points' median half error bar: a spread below their own errors is no
/// spread); all of them when there are fewer than four, too few for
/// quartiles to mean anything.
fn tukey_bulk(vals: &[f64], floor: f64) -> Vec<f64> {
    if vals.len() < 4 {
        return vals.to_vec();
    }
    let mut s = vals.to_vec();
    s.sort_by(f64::total_cmp);
    let q = |f: f64| {
        #[allow(clippy::cast_precision_loss)]
        let at = f * (s.len() - 1) as f64;
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let i = at.floor() as usize;
        let j = (i + 1).min(s.len() - 1);
        s[i] + (s[j] - s[i]) * (at - at.floor())
    };
    let (q1, q3) = (q(0.25), q(0.75));
    let iqr = (q3 - q1).max(floor);
    vals.iter()
        .copied()
        .filter(|&v| v >= q1 - 3.0 * iqr && v <= q3 + 3.0 * iqr)
        .collect()
}

/// Range of the transformed values, padded by 6 % (a tenth of a decade at
/// least on log axes, so single points sit inside the frame).
fn padded(vals: &[f64], log: bool) -> Option<(f64, f64)> {
    let (lo, hi) = extent(vals.iter().copied());
    if !lo.is_finite() || !hi.is_finite() {
        return None;
    }
    let span = hi - lo;
    let pad = if log {
        (span * 0.06).max(0.1)
    } else if span > 1e-12 * hi.abs().max(lo.abs()) {
        span * 0.06
    } else {
        (hi.abs() * 0.05).max(1e-12)
    };
    Some((lo - pad, hi + pad))
}

/// Narrowest strip beside a panel that holds its legend and notes when
/// they would cover data in every corner of the plot (it widens to the
/// widest box, up to three times this).
pub const GUTTER_W: u32 = 120;

/// Where a panel's axes end and its legend and notes go.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    /// The x and y axes' ranges, in transformed (log10 where log) units.
    pub x: (f64, f64),
    pub y: (f64, f64),
    pub place: Placement,
    /// The notes' box in pixels, when there are notes.
    pub notes_box: Option<(f64, f64)>,
}

impl Panel {
    /// Whether the legend and notes go beside the plot (see [`Layout`]).
    #[must_use]
    pub fn beside(&self) -> bool {
        self.empty.is_none() && self.drawable_points() > 0 && self.layout().place.beside
    }

    /// The axes' ranges and the legend's place. Results set the y range:
    /// a hollow marker ([`super::style::hollow`]: a state point the
    /// exclusion rule leaves out, a fit that is not ok) widens it only when
    /// it lies within the results' own span of them, is clipped to the
    /// frame, marked, where it lies beyond, and its error bar never widens
    /// an axis (one non-converged fit's ± 10⁵ made every other point a line
    /// at 0). Where a panel has no result, the hollow points set the range
    /// by their values alone. Every point sets the x range (x is a control
    /// parameter or the scaling variable). A fixed [`Axis::range`] wins.
    #[must_use]
    pub fn layout(&self) -> Layout {
        let (xa, ya) = (&self.x, &self.y);
        let drawable = |p: &&Pt| xa.tr(p.x).is_some() && ya.tr(p.y).is_some();
        let any_result = self
            .series
            .iter()
            .filter(|s| s.mark.filled)
            .flat_map(|s| &s.points)
            .any(|p| drawable(&p));
        let mut xs = Vec::new();
        let mut ys = Vec::new();
        let mut hollow_ys = Vec::new();
        // The hollow points' own half error bars (transformed), the least
        // spread their bulk is given where no result sets the axis.
        let mut bars = Vec::new();
        for s in &self.series {
            let result = s.mark.filled || !any_result;
            for p in &s.points {
                let (Some(x), Some(y)) = (xa.tr(p.x), ya.tr(p.y)) else {
                    continue;
                };
                xs.push(x);
                if !result {
                    hollow_ys.push(y);
                    continue;
                }
                ys.push(y);
                if !any_result
                    && let Some(e) = p.yerr.filter(|e| e.is_finite() && *e > 0.0)
                    && let (Some(a), Some(b)) = (ya.tr(p.y + e), ya.tr(p.y - e))
                {
                    bars.push((a - b) / 2.0);
                }
                let Some(e) = p
                    .yerr
                    .filter(|e| s.mark.filled && e.is_finite() && *e > 0.0)
                else {
                    continue;
                };
                if let Some(v) = ya.tr(p.y + e) {
                    ys.push(v);
                }
                if let Some(v) = ya.tr(p.y - e) {
                    // On log axes an error bar reaching far below the point
                    // would squash the plot; allow at most one decade.
                    ys.push(if ya.log { v.max(y - 1.0) } else { v });
                }
            }
        }
        // Without any result the hollow points stand in for them, but only
        // their bulk: one beyond Tukey's outer fences (3 interquartile
        // ranges past the quartiles) is clipped and marked like an outlier
        // beside results (φ_J = 0.90 of a failed fit beside six near 0.843
        // made those six one line).
        if !any_result {
            bars.sort_by(f64::total_cmp);
            let floor = bars.get(bars.len() / 2).copied().unwrap_or(0.0);
            ys = tukey_bulk(&ys, floor);
        }
        // Hollow points near the results widen the y axis to show them; one
        // further than the results' own span beyond them is an outlier.
        let (lo, hi) = extent(ys.iter().copied());
        let reach = (hi - lo).max(if ya.log {
            1.0
        } else {
            0.1 * hi.abs().max(lo.abs())
        });
        ys.extend(
            hollow_ys
                .into_iter()
                .filter(|&y| y >= lo - reach && y <= hi + reach),
        );
        // Curves (fits, contours) set the range only when there are no data:
        // a fitted exp-polynomial extrapolates to absurd values and must not
        // squash the points it was fitted to.
        if xs.is_empty() {
            for &(x, y) in self.lines.iter().flat_map(|l| &l.points) {
                if let (Some(x), Some(y)) = (xa.tr(x), ya.tr(y)) {
                    xs.push(x);
                    ys.push(y);
                }
            }
        }
        xs.extend(self.vlines.iter().filter_map(|&(x, _)| xa.tr(x)));
        ys.extend(self.hlines.iter().filter_map(|&(y, _)| ya.tr(y)));
        let fixed = |a: &Axis| a.range.and_then(|(lo, hi)| Some((a.tr(lo)?, a.tr(hi)?)));
        let x = fixed(xa)
            .or_else(|| padded(&xs, xa.log))
            .unwrap_or((0.0, 1.0));
        let y = fixed(ya)
            .or_else(|| padded(&ys, ya.log))
            .unwrap_or((0.0, 1.0));
        let title_h = if self.title.is_empty() { 10.0 } else { 34.0 };
        let plot_px = (
            (f64::from(PANEL_W) - 74.0 - 28.0).max(50.0),
            (f64::from(PANEL_H) - 48.0 - 10.0 - title_h).max(50.0),
        );
        let legend_box = legend_box(self);
        let notes_box = (!self.notes.is_empty()).then(|| {
            let widest = self
                .notes
                .iter()
                .map(|n| plain(n).chars().count())
                .max()
                .unwrap_or(0);
            #[allow(clippy::cast_precision_loss)]
            let (w, n) = (widest as f64, self.notes.len() as f64);
            (7.6 * w + 12.0, 8.0 + 17.0 * n)
        });
        let place = Placement::choose(&obstacles(self), x, y, plot_px, legend_box, notes_box);
        Layout {
            x,
            y,
            place,
            notes_box,
        }
    }
}

/// A corner of the plotting area.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Corner {
    UpperLeft,
    UpperRight,
    LowerLeft,
    LowerRight,
}

impl Corner {
    const ALL: [Corner; 4] = [
        Corner::UpperRight,
        Corner::UpperLeft,
        Corner::LowerLeft,
        Corner::LowerRight,
    ];
    pub(super) fn right(self) -> bool {
        matches!(self, Corner::UpperRight | Corner::LowerRight)
    }
    pub(super) fn top(self) -> bool {
        matches!(self, Corner::UpperLeft | Corner::UpperRight)
    }
}

/// Where a panel's legend and notes go: a corner of the plot each, or,
/// when a box would cover data in every corner it could take, both beside
/// the plot (the axes keep the data's range: growing the y axis for
/// headroom made six decades of data read as eleven).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    pub legend: Option<Corner>,
    pub notes: Option<Corner>,
    pub beside: bool,
}

impl Placement {
    /// `pts` in transformed data space; boxes in pixels of a plot of
    /// `plot_px`. Each box takes the free corner holding fewest points;
    /// when a box would cover any point, both go beside the plot, whether
    /// the axes' ranges are the data's or fixed by the figure (a fixed
    /// range, such as a coverage's 0–1, has no room to make either).
    #[must_use]
    pub fn choose(
        pts: &[(f64, f64)],
        (x0, x1): (f64, f64),
        (y0, y1): (f64, f64),
        plot_px: (f64, f64),
        legend: Option<(f64, f64)>,
        notes: Option<(f64, f64)>,
    ) -> Placement {
        let frac: Vec<(f64, f64)> = pts
            .iter()
            .map(|&(x, y)| ((x - x0) / (x1 - x0), (y - y0) / (y1 - y0)))
            .filter(|(fx, fy)| (0.0..=1.0).contains(fx) && (0.0..=1.0).contains(fy))
            .collect();
        let inside = |c: Corner, (bw, bh): (f64, f64)| {
            let (fw, fh) = (bw / plot_px.0, bh / plot_px.1);
            frac.iter()
                .filter(|&&(fx, fy)| {
                    let inx = if c.right() { fx >= 1.0 - fw } else { fx <= fw };
                    let iny = if c.top() { fy >= 1.0 - fh } else { fy <= fh };
                    inx && iny
                })
                .count()
        };
        let best = |b: (f64, f64), taken: Option<Corner>| {
            Corner::ALL
                .into_iter()
                .filter(|&c| Some(c) != taken)
                .min_by_key(|&c| inside(c, b))
                .map(|c| (c, inside(c, b)))
        };
        let l = legend.and_then(|b| best(b, None));
        let n = notes.and_then(|b| best(b, l.map(|x| x.0)));
        let clash = l.is_some_and(|x| x.1 > 0) || n.is_some_and(|x| x.1 > 0);
        if clash {
            return Placement {
                legend: None,
                notes: None,
                beside: true,
            };
        }
        Placement {
            legend: l.map(|x| x.0),
            notes: n.map(|x| x.0),
            beside: false,
        }
    }
}

/// Every drawn point, error bar, curve vertex and reference line, in
/// transformed data space: what a legend or note box must not cover (a
/// box over an error bar or over the χ² = 1 line hides what the reader
/// compares with).
fn obstacles(panel: &Panel) -> Vec<(f64, f64)> {
    let (xa, ya) = (&panel.x, &panel.y);
    let mut v: Vec<(f64, f64)> = Vec::new();
    for p in panel.series.iter().flat_map(|s| &s.points) {
        let Some(x) = xa.tr(p.x) else { continue };
        // The bar as drawn: samples along it, so a box over its middle
        // counts too.
        let e = p.yerr.filter(|e| e.is_finite() && *e > 0.0).unwrap_or(0.0);
        let steps = if e > 0.0 { -4..=4 } else { 0..=0 };
        v.extend(steps.filter_map(|k| Some((x, ya.tr(p.y + e * f64::from(k) / 4.0)?))));
    }
    v.extend(
        panel
            .lines
            .iter()
            .flat_map(|l| &l.points)
            .filter_map(|&(x, y)| Some((xa.tr(x)?, ya.tr(y)?))),
    );
    let ((x0, x1), (y0, y1)) = (extent(v.iter().map(|p| p.0)), extent(v.iter().map(|p| p.1)));
    if x0 <= x1 {
        let across = |a: f64, b: f64| (0..=32).map(move |k| a + (b - a) * f64::from(k) / 32.0);
        for &(h, _) in &panel.hlines {
            if let Some(y) = ya.tr(h) {
                v.extend(across(x0, x1).map(|x| (x, y)));
            }
        }
        for &(w, _) in &panel.vlines {
            if let Some(x) = xa.tr(w) {
                v.extend(across(y0, y1).map(|y| (x, y)));
            }
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::plot::*;
    use crate::report::style::mark;

    fn pts(v: &[(f64, f64, f64)]) -> Vec<Pt> {
        v.iter()
            .map(|&(x, y, e)| Pt {
                x,
                y,
                yerr: Some(e),
            })
            .collect()
    }

    /// A panel with no result (a fit-window scan with no ok window) takes
    /// its y axis from the hollow points' bulk: φ_J = 0.90 of one failed
    /// fit beside six within 0.843–0.853 is clipped, not the axis' end
    /// (it was, and the six read as one line). With fewer than four
    /// points every one counts.
    #[test]
    fn without_results_an_outlying_hollow_point_does_not_set_the_axis() {
        let mut p = Panel::new("(a)", Axis::log("γ̇"), Axis::lin("φ_J"));
        p.series.push(Series {
            label: String::new(),
            mark: crate::report::style::hollow(mark(0)),
            points: pts(&[
                (1e-3, 0.8430, 0.001),
                (8e-4, 0.8431, 0.001),
                (6e-4, 0.8429, 0.001),
                (4e-4, 0.8432, 0.001),
                (2e-4, 0.8430, 0.002),
                (1e-4, 0.8530, 0.004),
                (4e-5, 0.9000, 0.06),
            ]),
            connect: false,
        });
        let (lo, hi) = p.layout().y;
        assert!(hi < 0.86 && hi > 0.853, "y to {hi}: the outlier set it");
        assert!(lo < 0.8429, "y from {lo}");
        // The deliberately small sample: three points, all kept.
        p.series[0].points.truncate(0);
        p.series[0].points = pts(&[
            (1e-3, 0.843, 0.001),
            (1e-4, 0.844, 0.001),
            (4e-5, 0.9, 0.06),
        ]);
        assert!(p.layout().y.1 > 0.9, "three points: no quartiles");
        assert_eq!(tukey_bulk(&[1.0, 1.0, 1.0, 1.0, 5.0], 0.0), [1.0; 4]);
        assert_eq!(
            tukey_bulk(&[1.0, 1.0, 1.0, 1.0, 5.0], 2.0).len(),
            5,
            "floor"
        );
    }

    /// The y axis is the results': a hollow point's huge error bar and a
    /// hollow point far beyond them do not set it (they are clipped and
    /// marked), a hollow point near them does.
    #[test]
    fn an_excluded_point_does_not_set_an_axis() {
        let mut p = Panel::new("(a)", Axis::log("γ̇"), Axis::lin("β"));
        p.series.push(Series {
            label: "ok".into(),
            mark: mark(0),
            points: pts(&[(1e-4, 1.0, 0.1), (1e-3, 2.0, 0.1)]),
            connect: false,
        });
        p.series.push(Series {
            label: String::new(),
            mark: crate::report::style::hollow(mark(0)),
            points: pts(&[(4e-4, 2.5, 7e5), (5e-4, 1e4, 1.0)]),
            connect: false,
        });
        let l = p.layout();
        // The results with errors span 0.9–2.1, the near hollow point 2.5;
        // padding adds 6 % of that span on each side.
        let (lo, hi) = l.y;
        assert!(lo > 0.7 && lo < 0.9, "y from {lo}");
        assert!(hi > 2.5 && hi < 2.7, "y to {hi}");
        // x: every point's, the clipped one's too.
        assert!(l.x.0 < -4.0 && l.x.1 > -3.0, "x {:?}", l.x);
        // Without any result the hollow points' values (not their bars) set it.
        p.series.remove(0);
        let (lo, hi) = p.layout().y;
        assert!(lo < 2.5 && hi > 1e4 && hi < 1.1e4, "{lo}..{hi}");
    }

    /// A legend that covers data in every corner goes beside the plot; the
    /// y axis keeps the data's span (it used to grow by up to 2.5×).
    #[test]
    fn a_crowded_legend_goes_beside_the_plot_not_into_headroom() {
        let mut p = Panel::new("(a)", Axis::lin("φ"), Axis::log("p"));
        for k in 0..6 {
            // Six rows of points across the plot: data in every corner.
            let g = 10f64.powi(-k);
            p.series.push(Series {
                label: format!("γ̇ = {g}"),
                mark: mark(k as usize),
                points: (0..=20)
                    .map(|i| {
                        let f = f64::from(i) / 20.0;
                        Pt {
                            x: 0.80 + 0.06 * f,
                            y: g * (1.0 + f),
                            yerr: None,
                        }
                    })
                    .collect(),
                connect: true,
            });
        }
        p.legend = LegendAt::UpperLeft;
        let l = p.layout();
        assert!(l.place.beside, "{:?}", l.place);
        let (lo, hi) = extent(p.series.iter().flat_map(|s| &s.points).map(|q| q.y.log10()));
        let span = hi - lo;
        // 6 % padding on each side (at least a tenth of a decade).
        assert!(
            (l.y.1 - l.y.0) <= span * 1.12 + 0.2 + 1e-9,
            "{:?} for data {lo}..{hi}",
            l.y
        );
        let f = Figure {
            name: "t".into(),
            caption: "c".into(),
            columns: 1,
            panels: vec![p],
        };
        assert!(f.size().0 >= PANEL_W + GUTTER_W, "{:?}", f.size());
        assert!(f.to_svg().expect("svg").contains("γ̇ = 0.01"));
    }

    /// A panel whose y range the figure fixes (a coverage's 0–1) moves its
    /// legend beside the plot too when every corner holds data: the fixed
    /// range leaves no headroom, so staying inside would cover points.
    #[test]
    fn a_fixed_range_panel_moves_a_covering_legend_aside() {
        let mut p = Panel::new("(a)", Axis::log("γ̇_max"), Axis::lin("coverage"));
        p.y.range = Some((0.0, 1.05));
        for k in 0..4 {
            // Points in all four corners of the fixed range.
            p.series.push(Series {
                label: format!("window {k}"),
                mark: mark(k),
                points: [
                    (4e-5, 0.02),
                    (4e-5, 1.0),
                    (1e-3, 0.02),
                    (1e-3, 1.0),
                    (2e-4, 0.5),
                ]
                .into_iter()
                .map(|(x, y)| Pt { x, y, yerr: None })
                .collect(),
                connect: false,
            });
        }
        p.legend = LegendAt::LowerLeft;
        let l = p.layout();
        assert!(l.place.beside, "{:?}", l.place);
        assert_eq!(l.y, (0.0, 1.05));
        // Deliberately free corner: without the upper-right points the
        // legend fits there and stays inside.
        for s in &mut p.series {
            s.points.retain(|q| !(q.x > 5e-4 && q.y > 0.5));
        }
        assert!(!p.layout().place.beside, "{:?}", p.layout().place);
    }
}
