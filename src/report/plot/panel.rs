//! What a figure is made of, declared: axes, points, series, curves and
//! the panel that holds them (drawn by `render`, laid out by `layout`).

use plotters::style::RGBColor;

use super::super::style::Mark;

/// Line pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dash {
    Solid,
    Dashed,
    Dotted,
}

/// One axis: label, log or linear, optional fixed range (in data units).
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    pub label: String,
    pub log: bool,
    pub range: Option<(f64, f64)>,
}

impl Axis {
    #[must_use]
    pub fn lin(label: &str) -> Self {
        Self {
            label: label.into(),
            log: false,
            range: None,
        }
    }
    #[must_use]
    pub fn log(label: &str) -> Self {
        Self {
            label: label.into(),
            log: true,
            range: None,
        }
    }
    pub(super) fn tr(&self, v: f64) -> Option<f64> {
        if self.log {
            (v > 0.0 && v.is_finite()).then(|| v.log10())
        } else {
            v.is_finite().then_some(v)
        }
    }
}

/// A data point with an optional one-sigma error on y.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pt {
    pub x: f64,
    pub y: f64,
    pub yerr: Option<f64>,
}

/// Markers (optionally joined) for one data set, e.g. one γ̇.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub label: String,
    pub mark: Mark,
    pub points: Vec<Pt>,
    pub connect: bool,
}

/// A curve without markers (a fit, a contour, a reference value).
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    pub label: Option<String>,
    pub color: RGBColor,
    pub dash: Dash,
    pub points: Vec<(f64, f64)>,
}

/// Where the legend goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LegendAt {
    None,
    UpperLeft,
    UpperRight,
    LowerLeft,
    LowerRight,
}

/// One panel of a figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    pub title: String,
    pub x: Axis,
    pub y: Axis,
    pub series: Vec<Series>,
    pub lines: Vec<Line>,
    /// Vertical lines across the panel (x in data units).
    pub vlines: Vec<(f64, Dash)>,
    /// Horizontal lines across the panel.
    pub hlines: Vec<(f64, Dash)>,
    /// Text lines printed in the upper right corner (fitted values, ...).
    pub notes: Vec<String>,
    pub legend: LegendAt,
    /// Legend-only entries: a marker the series use whose meaning is said
    /// once (hollow = excluded), listed after the series.
    pub keys: Vec<(String, Mark)>,
    /// When set, the panel says "no data: <reason>" instead of plotting.
    pub empty: Option<String>,
    /// Solid curves get a white casing under them: for a fit drawn through
    /// a dense cloud of markers, which it would vanish in. Off by default:
    /// the casing hides a marker that sits on the curve.
    pub cased_curves: bool,
}

impl Panel {
    #[must_use]
    pub fn new(title: &str, x: Axis, y: Axis) -> Self {
        Self {
            title: title.into(),
            x,
            y,
            series: Vec::new(),
            lines: Vec::new(),
            vlines: Vec::new(),
            hlines: Vec::new(),
            notes: Vec::new(),
            legend: LegendAt::None,
            keys: Vec::new(),
            empty: None,
            cased_curves: false,
        }
    }

    /// A panel that only states why it has no data.
    #[must_use]
    pub fn empty(title: &str, x: Axis, y: Axis, reason: &str) -> Self {
        let mut p = Self::new(title, x, y);
        p.empty = Some(reason.into());
        p
    }

    /// Number of points that would actually be drawn (finite on its axes).
    #[must_use]
    pub fn drawable_points(&self) -> usize {
        self.series
            .iter()
            .flat_map(|s| &s.points)
            .filter(|p| self.x.tr(p.x).is_some() && self.y.tr(p.y).is_some())
            .count()
            + self
                .lines
                .iter()
                .flat_map(|l| &l.points)
                .filter(|&&(x, y)| self.x.tr(x).is_some() && self.y.tr(y).is_some())
                .count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::style::mark;

    #[test]
    fn log_axis_drops_non_positive_values() {
        let a = Axis::log("p");
        assert_eq!(a.tr(-1.0), None);
        assert_eq!(a.tr(0.0), None);
        assert!((a.tr(1e-3).expect("positive") + 3.0).abs() < 1e-12);
        let mut p = Panel::new("(a)", Axis::lin("x"), Axis::log("y"));
        p.series.push(Series {
            label: String::new(),
            mark: mark(1),
            points: vec![Pt {
                x: 1.0,
                y: -1.0,
                yerr: None,
            }],
            connect: false,
        });
        assert_eq!(p.drawable_points(), 0);
    }
}
