//! A panel's legend: which entries it lists (only what is drawn), its box,
//! and its drawing.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::render::{err, marker_at, text};
use super::text::plain;
use super::{Dash, LegendAt, Panel};
use crate::report::style::Mark;

/// What a legend entry shows beside its label.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Key {
    Mark(Mark),
    Line(RGBColor, Dash),
}

/// The legend's entries, in the order drawn: labelled series with a
/// drawable point, the legend-only keys, labelled curves with a drawable
/// segment (a legend lists nothing that is not on the plot).
fn legend_keys(panel: &Panel) -> Vec<(String, Key)> {
    if panel.legend == LegendAt::None {
        return Vec::new();
    }
    let (xa, ya) = (&panel.x, &panel.y);
    let mut out: Vec<(String, Key)> = panel
        .series
        .iter()
        .filter(|s| !s.label.is_empty())
        .filter(|s| {
            s.points
                .iter()
                .any(|p| xa.tr(p.x).is_some() && ya.tr(p.y).is_some())
        })
        .map(|s| (s.label.clone(), Key::Mark(s.mark)))
        .collect();
    if !out.is_empty() || !panel.series.is_empty() {
        out.extend(panel.keys.iter().map(|(l, m)| (l.clone(), Key::Mark(*m))));
    }
    out.extend(
        panel
            .lines
            .iter()
            .filter(|l| {
                l.points
                    .iter()
                    .filter(|&&(x, y)| xa.tr(x).is_some() && ya.tr(y).is_some())
                    .count()
                    >= 2
            })
            .filter_map(|l| Some((l.label.clone()?, Key::Line(l.color, l.dash)))),
    );
    out
}

/// The legend's box in pixels (width, height).
pub(super) fn legend_box(panel: &Panel) -> Option<(f64, f64)> {
    legend_entries(panel).map(|(n, chars)| {
        #[allow(clippy::cast_precision_loss)]
        let (n, chars) = (n as f64, chars as f64);
        (36.0 + 7.0 * chars, 10.0 + 17.0 * n)
    })
}

/// Draws the legend box with its top-left corner at `at` on `on`.
pub(super) fn draw_legend<DB: DrawingBackend>(
    on: &DrawingArea<DB, Shift>,
    panel: &Panel,
    (x, y): (i32, i32),
    (bw, bh): (i32, i32),
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    on.draw(&Rectangle::new(
        [(x, y), (x + bw, y + bh)],
        WHITE.mix(0.9).filled(),
    ))
    .map_err(err)?;
    on.draw(&Rectangle::new(
        [(x, y), (x + bw, y + bh)],
        BLACK.stroke_width(1),
    ))
    .map_err(err)?;
    for (i, (label, key)) in legend_keys(panel).into_iter().enumerate() {
        let cy = y + 13 + 17 * i32::try_from(i).unwrap_or(0);
        match key {
            Key::Mark(m) => on.draw(&marker_at((x + 16, cy), m)).map_err(err)?,
            Key::Line(color, dash) => {
                let style = color.stroke_width(2);
                let segs: &[(i32, i32)] = match dash {
                    Dash::Solid => &[(6, 26)],
                    Dash::Dashed => &[(6, 13), (18, 26)],
                    Dash::Dotted => &[(6, 8), (12, 14), (18, 20), (24, 26)],
                };
                for &(a, b) in segs {
                    on.draw(&PathElement::new(vec![(x + a, cy), (x + b, cy)], style))
                        .map_err(err)?;
                }
            }
        }
        let style = text(12).pos(Pos::new(HPos::Left, VPos::Center));
        on.draw(&Text::new(label, (x + 32, cy), style))
            .map_err(err)?;
    }
    Ok(())
}

/// The legend's entries (count, widest label in characters); `None` when
/// the panel has no legend or nothing to list.
#[must_use]
pub fn legend_entries(panel: &Panel) -> Option<(usize, usize)> {
    let labels = legend_labels(panel);
    let widest = labels.iter().map(|l| plain(l).chars().count()).max()?;
    Some((labels.len(), widest))
}

/// The labels the legend shows, in order: only series and curves that are
/// drawn (a legend lists nothing that is not on the plot).
#[must_use]
pub fn legend_labels(panel: &Panel) -> Vec<String> {
    legend_keys(panel).into_iter().map(|(l, _)| l).collect()
}
