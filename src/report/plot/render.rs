//! Drawing a [`Figure`] with plotters: panels, markers, error bars, curves
//! clipped to the frame, and the SVG's rasterisation with the embedded font.

use plotters::coord::Shift;
use plotters::element::ComposedElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::axis::{lin_label, log_label, log_ticks};
use super::layout::Layout;
use super::legend::{draw_legend, legend_box};
use super::{Dash, FONT, Figure, PANEL_W, Panel, Pt};
use crate::report::style::Mark;

#[cfg(feature = "png-from-svg")]
pub fn rasterise(svg: &str) -> Result<Vec<u8>, String> {
    use resvg::{tiny_skia, usvg};
    static FONTS: std::sync::OnceLock<std::sync::Arc<usvg::fontdb::Database>> =
        std::sync::OnceLock::new();
    let fonts = FONTS.get_or_init(|| {
        let mut db = usvg::fontdb::Database::new();
        for face in [
            dejavu::sans::regular(),
            dejavu::sans::bold(),
            dejavu::sans::oblique(),
        ] {
            db.load_font_data(face.to_vec());
        }
        db.set_sans_serif_family("DejaVu Sans");
        std::sync::Arc::new(db)
    });
    let opt = usvg::Options {
        font_family: "DejaVu Sans".into(),
        fontdb: fonts.clone(),
        ..usvg::Options::default()
    };
    let tree = usvg::Tree::from_str(svg, &opt).map_err(err)?;
    let size = tree.size().to_int_size();
    let (w, h) = (size.width(), size.height());
    let mut pix = tiny_skia::Pixmap::new(w, h).ok_or_else(|| "figure has no area".to_string())?;
    pix.fill(tiny_skia::Color::WHITE);
    resvg::render(&tree, tiny_skia::Transform::default(), &mut pix.as_mut());
    // Opaque (white underneath), so premultiplied RGBA is plain RGB.
    let rgb: Vec<u8> = pix
        .data()
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    encode_png(&rgb, w, h)
}

/// Encodes an RGB8 buffer; the encoder has no timestamps, so equal pixels give
/// equal bytes.
pub(super) fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, String> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(rgb, w, h, image::ColorType::Rgb8)
        .map_err(|e| e.to_string())?;
    Ok(out)
}

pub(super) fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

pub(super) fn draw_figure<DB: DrawingBackend>(
    fig: &Figure,
    root: &DrawingArea<DB, Shift>,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let areas = root.split_evenly(fig.grid());
    let gutter = fig.panel_w() > PANEL_W;
    for (panel, area) in fig.panels.iter().zip(areas.iter()) {
        if gutter {
            let (plot, side) = area.split_horizontally(PANEL_W);
            draw_panel(panel, &plot, Some(&side))?;
        } else {
            draw_panel(panel, area, None)?;
        }
    }
    Ok(())
}

/// Width in pixels of the white casing under a solid curve (the curve
/// itself is 2 px wide).
pub const HALO_W: u32 = 6;

pub(super) fn text(size: u32) -> TextStyle<'static> {
    (FONT, size).into_font().color(&BLACK)
}

type Marker<C, DB> = ComposedElement<C, DB, Polygon<(i32, i32)>, PathElement<(i32, i32)>>;

pub(super) fn marker_at<DB: DrawingBackend, C>(at: C, mark: Mark) -> Marker<C, DB> {
    let pts = mark.shape.outline(4.0);
    let fill = if mark.filled {
        mark.color.filled()
    } else {
        WHITE.filled()
    };
    let mut closed = pts.clone();
    closed.push(pts[0]);
    EmptyElement::at(at)
        + Polygon::new(pts, fill)
        + PathElement::new(
            closed,
            mark.color.stroke_width(if mark.filled { 1 } else { 2 }),
        )
}

fn dash_series<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    pts: Vec<(f64, f64)>,
    color: RGBColor,
    dash: Dash,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let style = color.stroke_width(2);
    match dash {
        Dash::Solid => chart
            .draw_series(LineSeries::new(pts, style))
            .map_err(err)?,
        Dash::Dashed => chart
            .draw_series(DashedLineSeries::new(pts, 8, 5, style))
            .map_err(err)?,
        Dash::Dotted => chart
            .draw_series(DashedLineSeries::new(pts, 2, 4, style))
            .map_err(err)?,
    };
    Ok(())
}

fn draw_empty<DB: DrawingBackend>(
    panel: &Panel,
    area: &DrawingArea<DB, Shift>,
    reason: &str,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let (w, h) = area.dim_in_pixel();
    let (w, h) = (i32::try_from(w).unwrap_or(0), i32::try_from(h).unwrap_or(0));
    area.draw(&Text::new(panel.title.clone(), (12, 8), text(18)))
        .map_err(err)?;
    area.draw(&Rectangle::new(
        [(60, 40), (w - 20, h - 50)],
        BLACK.stroke_width(1),
    ))
    .map_err(err)?;
    // A panel with one fit or none states it; "no data" is for data that
    // are missing.
    let msg = if reason.starts_with("only one") || reason.starts_with("none of") {
        reason.to_string()
    } else {
        format!("no data: {reason}")
    };
    // Wrap the reason so it fits the frame.
    let max_chars = usize::try_from((w - 100) / 9).unwrap_or(20).max(10);
    let mut lines = vec![String::new()];
    for word in msg.split_whitespace() {
        let cur = lines.last().map_or(0, String::len);
        if cur > 0 && cur + word.len() + 1 > max_chars {
            lines.push(String::new());
        }
        if let Some(l) = lines.last_mut() {
            if !l.is_empty() {
                l.push(' ');
            }
            l.push_str(word);
        }
    }
    let y0 = h / 2 - 10 * i32::try_from(lines.len()).unwrap_or(1);
    for (i, l) in lines.iter().enumerate() {
        let y = y0 + 22 * i32::try_from(i).unwrap_or(0);
        area.draw(&Text::new(
            l.clone(),
            (75, y),
            text(16).color(&RGBColor(150, 30, 30)),
        ))
        .map_err(err)?;
    }
    area.draw(&Text::new(
        panel.x.label.clone(),
        (w / 2 - 30, h - 35),
        text(15),
    ))
    .map_err(err)?;
    Ok(())
}

#[allow(clippy::too_many_lines)]
fn draw_panel<DB: DrawingBackend>(
    panel: &Panel,
    area: &DrawingArea<DB, Shift>,
    gutter: Option<&DrawingArea<DB, Shift>>,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    if let Some(reason) = &panel.empty {
        return draw_empty(panel, area, reason);
    }
    if panel.drawable_points() == 0 {
        return draw_empty(panel, area, "nothing finite to plot on these axes");
    }
    let (xa, ya) = (&panel.x, &panel.y);
    let Layout {
        x: (x0, x1),
        y: (y0, y1),
        place,
        notes_box,
    } = panel.layout();
    let (xspan, yspan) = (x1 - x0, y1 - y0);

    let mut chart = ChartBuilder::on(area)
        .caption(panel.title.clone(), text(18))
        .margin(10)
        .margin_right(18)
        .x_label_area_size(48)
        .y_label_area_size(74)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    let xfmt = |v: &f64| {
        if xa.log {
            log_label(*v, xspan)
        } else {
            lin_label(*v, xspan)
        }
    };
    let yfmt = |v: &f64| {
        if ya.log {
            log_label(*v, yspan)
        } else {
            lin_label(*v, yspan)
        }
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(xa.label.clone())
        .y_desc(ya.label.clone())
        .axis_desc_style(text(16))
        .label_style(text(13))
        // Log axes get their ticks below, at 1, 2, 5 × 10^k.
        .x_labels(if xa.log { 0 } else { 6 })
        .y_labels(if ya.log { 0 } else { 6 })
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .draw()
        .map_err(err)?;
    let base = area.get_base_pixel();
    let to_px = |x: f64, y: f64| {
        let (a, b) = chart.backend_coord(&(x, y));
        (a - base.0, b - base.1)
    };
    let tick = BLACK.stroke_width(1);
    if xa.log {
        for (v, major, label) in log_ticks(x0, x1) {
            let (px, py) = to_px(v, y0);
            let len = if major { 6 } else { 3 };
            area.draw(&PathElement::new(vec![(px, py), (px, py + len)], tick))
                .map_err(err)?;
            if let Some(l) = label {
                let style = text(13).pos(Pos::new(HPos::Center, VPos::Top));
                area.draw(&Text::new(l, (px, py + 8), style)).map_err(err)?;
            }
        }
    }
    if ya.log {
        for (v, major, label) in log_ticks(y0, y1) {
            let (px, py) = to_px(x0, v);
            let len = if major { 6 } else { 3 };
            area.draw(&PathElement::new(vec![(px - len, py), (px, py)], tick))
                .map_err(err)?;
            if let Some(l) = label {
                let style = text(13).pos(Pos::new(HPos::Right, VPos::Center));
                area.draw(&Text::new(l, (px - 8, py), style)).map_err(err)?;
            }
        }
    }

    let grey = RGBColor(90, 90, 90);
    for &(x, dash) in &panel.vlines {
        if let Some(x) = xa.tr(x) {
            dash_series(&mut chart, vec![(x, y0), (x, y1)], grey, dash)?;
        }
    }
    for &(y, dash) in &panel.hlines {
        if let Some(y) = ya.tr(y) {
            dash_series(&mut chart, vec![(x0, y), (x1, y)], grey, dash)?;
        }
    }
    // A point beyond the frame (only a hollow one can be: results set the
    // axes) is drawn at the frame's edge with an arrow pointing out; an
    // error bar beyond it ends in an arrow at the edge.
    let inside = |x: f64, y: f64| (x0..=x1).contains(&x) && (y0..=y1).contains(&y);
    for s in &panel.series {
        let pts: Vec<(f64, f64, Option<f64>)> = s
            .points
            .iter()
            .filter_map(|p| Some((xa.tr(p.x)?, ya.tr(p.y)?, p.yerr)))
            .collect();
        if s.connect && pts.len() >= 2 {
            let line: Vec<(f64, f64)> = pts.iter().map(|&(x, y, _)| (x, y)).collect();
            chart
                .draw_series(LineSeries::new(line, s.mark.color.stroke_width(1)))
                .map_err(err)?;
        }
        let orig: Vec<&Pt> = s
            .points
            .iter()
            .filter(|p| xa.tr(p.x).is_some() && ya.tr(p.y).is_some())
            .collect();
        let stroke = s.mark.color.stroke_width(1);
        let mut bars: Vec<PathElement<(f64, f64)>> = Vec::new();
        let mut arrows: Vec<(f64, f64, (i32, i32))> = Vec::new();
        for (&(x, y, e), p) in pts.iter().zip(&orig) {
            if !inside(x, y) {
                let (cx, cy) = (x.clamp(x0, x1), y.clamp(y0, y1));
                let dir = (
                    i32::from(x > x1) - i32::from(x < x0),
                    i32::from(y < y0) - i32::from(y > y1),
                );
                arrows.push((cx, cy, dir));
                continue;
            }
            let Some(e) = e.filter(|e| e.is_finite() && *e > 0.0) else {
                continue;
            };
            let Some(top) = ya.tr(p.y + e) else { continue };
            let bot = ya.tr(p.y - e).unwrap_or(y0);
            bars.push(PathElement::new(
                vec![(x, bot.max(y0)), (x, top.min(y1))],
                stroke,
            ));
            if top > y1 {
                arrows.push((x, y1, (0, -1)));
            }
            if bot < y0 && ya.tr(p.y - e).is_some() {
                arrows.push((x, y0, (0, 1)));
            }
        }
        chart.draw_series(bars).map_err(err)?;
        let mark = s.mark;
        chart
            .draw_series(
                pts.iter()
                    .filter(|&&(x, y, _)| inside(x, y))
                    .map(|&(x, y, _)| marker_at((x, y), mark)),
            )
            .map_err(err)?;
        for &(x, y, (dx, dy)) in &arrows {
            // An arrowhead 7 px long pointing along (dx, dy) (pixels, y down).
            let tip = (dx * 7, dy * 7);
            let (px, py) = (-dy * 4, dx * 4);
            let head = vec![(px, py), tip, (-px, -py)];
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at((x, y)) + PathElement::new(head, mark.color.stroke_width(2)),
                ))
                .map_err(err)?;
        }
    }
    // Curves over the markers: a fit drawn under a dense cloud of points
    // (the collapse of Fig. p-s-scaled) is not seen at all.
    for l in &panel.lines {
        // Split at points that cannot be drawn, so a curve never jumps, and
        // clip each piece to the frame (plotters draws beyond it).
        let mut seg: Vec<(f64, f64)> = Vec::new();
        let mut segs = Vec::new();
        let mut prev: Option<(f64, f64)> = None;
        for &(x, y) in &l.points {
            let Some(cur) = xa.tr(x).zip(ya.tr(y)) else {
                segs.push(std::mem::take(&mut seg));
                prev = None;
                continue;
            };
            if let Some(a) = prev {
                match clip_segment(a, cur, (x0, x1), (y0, y1)) {
                    Some((p, q)) => {
                        if seg.last() != Some(&p) {
                            segs.push(std::mem::take(&mut seg));
                            seg.push(p);
                        }
                        seg.push(q);
                    }
                    None => segs.push(std::mem::take(&mut seg)),
                }
            }
            prev = Some(cur);
        }
        segs.push(seg);
        for s in segs.into_iter().filter(|s| s.len() >= 2) {
            if panel.cased_curves && l.dash == Dash::Solid {
                // A white casing first, so a fit through a dense cloud of
                // markers (the collapse's |x| ≤ x_max) reads on top of it.
                chart
                    .draw_series(LineSeries::new(s.clone(), WHITE.stroke_width(HALO_W)))
                    .map_err(err)?;
            }
            dash_series(&mut chart, s, l.color, l.dash)?;
        }
    }
    let plot = chart.plotting_area().strip_coord_spec();
    let (w, h) = plot.dim_in_pixel();
    let (w, h) = (i32::try_from(w).unwrap_or(0), i32::try_from(h).unwrap_or(0));
    let px = |v: f64| {
        #[allow(clippy::cast_possible_truncation)]
        let v = v.round() as i32;
        v
    };
    let legend_box = legend_box(panel).map(|(bw, bh)| (px(bw), px(bh)));
    if let (Some(corner), Some((bw, bh))) = (place.legend, legend_box) {
        let x = if corner.right() {
            (w - bw - 4).max(0)
        } else {
            4
        };
        let y = if corner.top() { 4 } else { (h - bh - 4).max(0) };
        draw_legend(&plot, panel, (x, y), (bw, bh))?;
    }
    let draw_notes = |on: &DrawingArea<DB, Shift>, x: i32, y: i32, bw: i32, bh: i32| {
        on.draw(&Rectangle::new(
            [(x - 4, y), (x + bw - 6, y + bh - 2)],
            WHITE.mix(0.9).filled(),
        ))
        .map_err(err)?;
        for (i, n) in panel.notes.iter().enumerate() {
            let yy = y + 4 + 17 * i32::try_from(i).unwrap_or(0);
            on.draw(&Text::new(n.clone(), (x, yy), text(13)))
                .map_err(err)?;
        }
        Ok::<(), String>(())
    };
    if let (Some(corner), Some((bw, bh))) = (place.notes, notes_box) {
        let (bw, bh) = (px(bw), px(bh));
        let x = if corner.right() { (w - bw).max(4) } else { 6 };
        let y = if corner.top() { 4 } else { (h - bh).max(4) };
        draw_notes(&plot, x, y, bw, bh)?;
    }
    if place.beside
        && let Some(side) = gutter
    {
        // Beside the plot, level with its top: the legend, then the notes.
        let mut y = if panel.title.is_empty() { 10 } else { 38 };
        if let Some((bw, bh)) = legend_box {
            draw_legend(side, panel, (2, y), (bw, bh))?;
            y += bh + 10;
        }
        if let Some((bw, bh)) = notes_box {
            draw_notes(side, 8, y, px(bw), px(bh))?;
        }
    }
    Ok(())
}

/// The part of the segment a–b inside the rectangle (Liang–Barsky), or
/// `None` when it misses it.
fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, a.0 - x0),
        (dx, x1 - a.0),
        (-dy, a.1 - y0),
        (dy, y1 - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    (t0 <= t1).then_some((
        (a.0 + t0 * dx, a.1 + t0 * dy),
        (a.0 + t1 * dx, a.1 + t1 * dy),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::plot::*;
    use crate::report::style::mark;

    fn sample() -> Figure {
        let mut p = Panel::new("(a)", Axis::lin("φ"), Axis::log("p"));
        p.series.push(Series {
            label: "γ̇ = 1e-5".into(),
            mark: mark(0),
            points: vec![
                Pt {
                    x: 0.83,
                    y: 1e-5,
                    yerr: Some(1e-6),
                },
                Pt {
                    x: 0.84,
                    y: 1e-4,
                    yerr: Some(2e-4),
                },
                Pt {
                    x: 0.85,
                    y: 1e-3,
                    yerr: None,
                },
            ],
            connect: true,
        });
        p.vlines.push((0.84335, Dash::Dashed));
        p.legend = LegendAt::UpperLeft;
        p.notes.push("φ_J = 0.8434".into());
        let q = Panel::empty("(b)", Axis::lin("φ"), Axis::log("σ"), "no hard-core points");
        Figure {
            name: "t".into(),
            caption: "c".into(),
            columns: 2,
            panels: vec![p, q],
        }
    }

    #[test]
    fn svg_and_png_render_without_system_fonts() {
        let f = sample();
        let svg = f.to_svg().expect("svg");
        assert!(svg.starts_with("<svg"), "{}", &svg[..40.min(svg.len())]);
        assert!(svg.contains("no data: no hard-core points"));
        assert!(svg.contains("<polygon"), "markers drawn as polygons");
        let png = f.to_png().expect("png");
        assert_eq!(&png[1..4], b"PNG");
        assert_eq!(f.size(), (2 * PANEL_W, PANEL_H));
    }

    #[test]
    fn rendering_is_deterministic() {
        let f = sample();
        assert_eq!(f.to_svg().expect("svg"), f.to_svg().expect("svg"));
        assert_eq!(f.to_png().expect("png"), f.to_png().expect("png"));
    }
}
