//! The figure toolkit: a declarative [`Figure`] of [`Panel`]s, drawn with
//! plotters into SVG text and PNG bytes, in memory (the store writes them).
//!
//! Log axes are drawn in log10 space on linear plotters axes, with tick labels
//! written as powers of ten: one code path for all four lin/log combinations,
//! and error bars that reach below zero clip to the axis instead of vanishing.
//! Text uses DejaVu Sans embedded in the binary, so figures render on a
//! machine with no fonts installed.

use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use plotters::element::ComposedElement;

use super::style::Mark;

/// Pixel size of one panel; figures are a grid of these.
pub const PANEL_W: u32 = 520;
pub const PANEL_H: u32 = 380;
/// Height of the strip under the grid that holds the figure's name.
const FONT: &str = "sans-serif";

/// Registers the embedded font once per process.
pub fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TTF shipped by the `dejavu` crate; a failure
        // here would leave text unrendered, which the PNG tests would catch.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
        let _ = plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold());
        let _ = plotters::style::register_font(FONT, FontStyle::Italic, dejavu::sans::oblique());
        let _ = plotters::style::register_font(FONT, FontStyle::Oblique, dejavu::sans::oblique());
    });
}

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
    fn tr(&self, v: f64) -> Option<f64> {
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

/// A figure of the paper: its label (the file name), caption, panel grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    pub name: String,
    pub caption: String,
    pub columns: usize,
    pub panels: Vec<Panel>,
}

impl Figure {
    /// Grid size in panels (rows, columns).
    #[must_use]
    pub fn grid(&self) -> (usize, usize) {
        let c = self.columns.max(1);
        (self.panels.len().div_ceil(c).max(1), c)
    }

    /// Pixel size of the whole figure.
    #[must_use]
    pub fn size(&self) -> (u32, u32) {
        let (r, c) = self.grid();
        let r = u32::try_from(r).unwrap_or(u32::MAX / PANEL_H);
        let c = u32::try_from(c).unwrap_or(u32::MAX / PANEL_W);
        (self.panel_w() * c, PANEL_H * r)
    }

    /// A panel's width: [`PANEL_W`], plus a gutter for every panel of the
    /// figure when any panel's legend or notes would cover its data (the
    /// plots keep their size and the axes their data's range).
    fn panel_w(&self) -> u32 {
        let widest = self
            .panels
            .iter()
            .filter(|p| p.beside())
            .flat_map(|p| [legend_box(p), p.layout().notes_box])
            .flatten()
            .map(|b| b.0)
            .fold(0.0, f64::max);
        if widest <= 0.0 {
            return PANEL_W;
        }
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let gutter = (widest + 12.0).clamp(f64::from(GUTTER_W), f64::from(3 * GUTTER_W)) as u32;
        PANEL_W + gutter
    }

    /// The figure as an SVG document. Labels may carry `_{…}` and `^{…}`
    /// (sub- and superscripts); they become `<tspan>`s here (see [`markup`]).
    ///
    /// # Errors
    /// When plotters fails to lay out the drawing.
    pub fn to_svg(&self) -> Result<String, String> {
        register_fonts();
        let mut s = String::new();
        {
            let root = SVGBackend::with_string(&mut s, self.size()).into_drawing_area();
            draw_figure(self, &root)?;
            root.present().map_err(|e| e.to_string())?;
        }
        Ok(markup(&s))
    }

    /// The figure as PNG bytes: its SVG, rasterised. One text path for both
    /// formats, so the PNG shows the SVG's shaped text (combining dots,
    /// decimal points, sub- and superscripts) and not plotters' bitmap text,
    /// which placed glyphs by their bounding boxes (`0·81`, `γ ̇`).
    ///
    /// # Errors
    /// When the SVG cannot be drawn or rasterised.
    #[cfg(feature = "png-from-svg")]
    pub fn to_png(&self) -> Result<Vec<u8>, String> {
        rasterise(&self.to_svg()?)
    }

    /// The figure as PNG bytes, drawn by plotters' bitmap backend: only in
    /// a build without the default `png-from-svg` feature
    /// (`--no-default-features`), which rasterises the SVG instead.
    ///
    /// # Errors
    /// When plotters fails to draw or the PNG encoder fails.
    #[cfg(not(feature = "png-from-svg"))]
    pub fn to_png(&self) -> Result<Vec<u8>, String> {
        register_fonts();
        let fig = self.for_raster();
        let (w, h) = fig.size();
        let mut buf = vec![255u8; (w as usize) * (h as usize) * 3];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            draw_figure(&fig, &root)?;
            root.present().map_err(|e| e.to_string())?;
        }
        encode_png(&buf, w, h)
    }

    /// The same figure with its text adapted to plotters' raster text, which
    /// places every glyph at its bounding box (ignoring side bearings): a
    /// combining dot written after γ would land beside it, so it goes first
    /// and lands on γ's shoulder; `_{…}`/`^{…}` become Unicode sub- and
    /// superscripts where Unicode has them, else `_x`/`^x`.
    #[cfg(not(feature = "png-from-svg"))]
    fn for_raster(&self) -> Figure {
        let t = |s: &str| unicode_scripts(s).replace("γ\u{307}", "\u{307}γ");
        let mut f = self.clone();
        for p in &mut f.panels {
            p.title = t(&p.title);
            p.x.label = t(&p.x.label);
            p.y.label = t(&p.y.label);
            for s in &mut p.series {
                s.label = t(&s.label);
            }
            for l in &mut p.lines {
                l.label = l.label.as_deref().map(t);
            }
            for n in &mut p.notes {
                *n = t(n);
            }
            p.empty = p.empty.as_deref().map(t);
        }
        f
    }
}

/// The pieces of a label's `_{…}` / `^{…}` markup, in order: `(None, text)`
/// for plain text, `(Some('_'), group)` for a subscript, `(Some('^'), group)`
/// for a superscript (nested braces stay in the group). The one parser of
/// the markup: SVG tspans, Unicode scripts and HTML `<sub>`/`<sup>` all read
/// these runs.
#[must_use]
pub fn script_runs(s: &str) -> Vec<(Option<char>, String)> {
    let mut runs: Vec<(Option<char>, String)> = Vec::new();
    let mut chars = s.chars().peekable();
    while let Some(c) = chars.next() {
        if (c == '_' || c == '^') && chars.peek() == Some(&'{') {
            chars.next();
            let mut group = String::new();
            let mut depth = 1;
            for g in chars.by_ref() {
                match g {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    _ => {}
                }
                if depth == 0 {
                    break;
                }
                group.push(g);
            }
            runs.push((Some(c), group));
        } else {
            match runs.last_mut() {
                Some((None, text)) => text.push(c),
                _ => runs.push((None, c.to_string())),
            }
        }
    }
    runs
}

/// `_{…}` and `^{…}` as Unicode sub-/superscript characters when every
/// character of the group has one, else as `_x` / `^x` (`_(…)` for longer
/// groups), for text paths without markup (the bitmap PNGs, a terminal).
#[must_use]
pub fn unicode_scripts(s: &str) -> String {
    const SUP: [(char, char); 16] = [
        ('0', '⁰'),
        ('1', '¹'),
        ('2', '²'),
        ('3', '³'),
        ('4', '⁴'),
        ('5', '⁵'),
        ('6', '⁶'),
        ('7', '⁷'),
        ('8', '⁸'),
        ('9', '⁹'),
        ('-', '⁻'),
        ('−', '⁻'),
        ('+', '⁺'),
        ('n', 'ⁿ'),
        ('i', 'ⁱ'),
        ('q', '𐞥'),
    ];
    const SUB: [(char, char); 20] = [
        ('0', '₀'),
        ('1', '₁'),
        ('2', '₂'),
        ('3', '₃'),
        ('4', '₄'),
        ('5', '₅'),
        ('6', '₆'),
        ('7', '₇'),
        ('8', '₈'),
        ('9', '₉'),
        ('a', 'ₐ'),
        ('e', 'ₑ'),
        ('m', 'ₘ'),
        ('x', 'ₓ'),
        ('n', 'ₙ'),
        ('p', 'ₚ'),
        ('s', 'ₛ'),
        ('o', 'ₒ'),
        ('i', 'ᵢ'),
        ('j', 'ⱼ'),
    ];
    let mut out = String::with_capacity(s.len());
    for (tag, group) in script_runs(s) {
        let Some(c) = tag else {
            out.push_str(&group);
            continue;
        };
        let table: &[(char, char)] = if c == '^' { &SUP } else { &SUB };
        let mapped: Option<String> = group
            .chars()
            .map(|g| table.iter().find(|(a, _)| *a == g).map(|(_, b)| *b))
            .collect();
        // 𐞥 (superscript q) is missing from DejaVu: spell it out.
        match mapped.filter(|m| !m.contains('𐞥')) {
            Some(m) => out.push_str(&m),
            None if group.chars().count() == 1 => {
                out.push(c);
                out.push_str(&group);
            }
            None => {
                out.push(c);
                out.push('(');
                out.push_str(&group);
                out.push(')');
            }
        }
    }
    out
}

/// Relative size and baseline offsets (in units of the font size) of sub-
/// and superscripts, about those of TeX's script style.
const SCRIPT_SIZE: f64 = 0.72;
const SUP_RISE: f64 = 0.38;
const SUB_DROP: f64 = 0.22;

/// Rewrites each `<text>` whose content carries `_{…}` or `^{…}` into
/// `<tspan>`s with a smaller font and a shifted baseline (`dy`, which
/// Chromium, Firefox and resvg all honour, unlike `baseline-shift`).
#[must_use]
pub fn markup(svg: &str) -> String {
    let mut out = String::with_capacity(svg.len() + svg.len() / 16);
    let mut rest = svg;
    while let Some(start) = rest.find("<text") {
        let Some(open_end) = rest[start..].find('>').map(|i| start + i + 1) else {
            break;
        };
        let Some(close) = rest[open_end..].find("</text>").map(|i| open_end + i) else {
            break;
        };
        out.push_str(&rest[..open_end]);
        let content = &rest[open_end..close];
        if content.contains("_{") || content.contains("^{") {
            let size = attr(&rest[start..open_end], "font-size")
                .and_then(|v| v.parse::<f64>().ok())
                .unwrap_or(12.0);
            out.push_str(&scripts(content, size));
        } else {
            out.push_str(content);
        }
        rest = &rest[close..];
    }
    out.push_str(rest);
    out
}

fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let i = tag.find(&key)? + key.len();
    let j = tag[i..].find('"')?;
    Some(&tag[i..i + j])
}

/// The runs of one text's content as `<tspan>`s: (offset, script) per run,
/// `dy` moving from the previous run's baseline to this one's.
fn scripts(content: &str, size: f64) -> String {
    let runs = script_runs(content)
        .into_iter()
        .map(|(tag, text)| match tag {
            Some('^') => (-SUP_RISE, true, text),
            Some(_) => (SUB_DROP, true, text),
            None => (0.0, false, text),
        });
    let mut s = String::new();
    let mut at = 0.0;
    for (off, script, text) in runs.filter(|r| !r.2.is_empty()) {
        let dy = (off - at) * size;
        at = off;
        s.push_str("<tspan");
        if dy.abs() > 1e-9 {
            s.push_str(&format!(" dy=\"{dy:.2}\""));
        }
        if script {
            s.push_str(&format!(" font-size=\"{:.2}\"", size * SCRIPT_SIZE));
        }
        s.push('>');
        s.push_str(&text);
        s.push_str("</tspan>");
    }
    s
}

/// The label with its markup removed (`φ_{J}` → `φJ`), for measuring and
/// for plain-text uses.
#[must_use]
pub fn plain(label: &str) -> String {
    label.replace("_{", "").replace("^{", "").replace('}', "")
}

/// Rasterises an SVG written by [`Figure::to_svg`] with the embedded DejaVu
/// faces as the only fonts (`sans-serif` → DejaVu Sans), on white.
///
/// # Errors
/// When the SVG does not parse or has no area.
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
fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, String> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(rgb, w, h, image::ColorType::Rgb8)
        .map_err(|e| e.to_string())?;
    Ok(out)
}

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

fn draw_figure<DB: DrawingBackend>(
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

fn text(size: u32) -> TextStyle<'static> {
    (FONT, size).into_font().color(&BLACK)
}

/// Range of the transformed values, padded by 6 % (a tenth of a decade at
/// least on log axes, so single points sit inside the frame).
/// The smallest and largest of `vals` ((∞, −∞) when there are none).
pub(crate) fn extent(vals: impl IntoIterator<Item = f64>) -> (f64, f64) {
    vals.into_iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        })
}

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

/// Ticks of a log axis spanning [lo, hi] in log10 space: (position, major,
/// label). Every m × 10^k (m = 1..9) is a tick; decades are labelled, and
/// on axes shorter than 2.2 decades also 2 and 5, shorter than 0.7 all
/// (plain decimals) or the even m (m×10ᵏ labels, which are wider).
fn log_ticks(lo: f64, hi: f64) -> Vec<(f64, bool, Option<String>)> {
    let span = hi - lo;
    let mut out = Vec::new();
    if !(span.is_finite() && span > 0.0) {
        return out;
    }
    let (k0, k1) = (lo.floor() as i32, hi.ceil() as i32);
    // At most ~8 decade labels, minor ticks only on axes under 12 decades.
    let every = ((span / 8.0).ceil() as i32).max(1);
    // One style per axis: plain decimals when the whole axis lies in
    // [10⁻², 10³] (0.1, 0.2, 1, 2), else 10ᵏ and m×10ᵏ throughout.
    let plain_axis = lo >= -2.0 - 1e-9 && hi <= 3.0 + 1e-9;
    let fmt = |value: f64| if plain_axis { short(value) } else { sci(value) };
    for k in k0..=k1 {
        for m in 1..=9u8 {
            if m > 1 && span >= 12.0 {
                continue;
            }
            let v = f64::from(k) + f64::from(m).log10();
            if v < lo || v > hi {
                continue;
            }
            let value = f64::from(m) * 10f64.powi(k);
            let label = if m == 1 {
                (k.rem_euclid(every) == 0).then(|| fmt(value))
            } else if (span < 0.7 && (plain_axis || m % 2 == 0))
                || ((0.7..2.2).contains(&span) && (m == 2 || m == 5))
            {
                // Under 0.7 decades every mantissa would be labelled, but the
                // wide m×10ᵏ labels then overlap: even m only (2, 4, 6, 8).
                Some(fmt(value))
            } else {
                None
            };
            out.push((v, m == 1, label));
        }
    }
    out
}

/// Tick label for a log10-space value: powers of ten when the axis spans two
/// decades or more, plain numbers (two significant digits) otherwise.
fn log_label(v: f64, span: f64) -> String {
    if span >= 2.0 {
        let k = v.round();
        if (v - k).abs() < 1e-6 {
            return pow10(k);
        }
        return String::new();
    }
    let x = 10f64.powf(v);
    let mag = x.log10().floor() as i32;
    let unit = 10f64.powi(mag - 1);
    let r = (x / unit).round() * unit;
    if (1e-2..=1e3).contains(&r) {
        short(r)
    } else {
        sci(r)
    }
}

fn pow10(k: f64) -> String {
    let k = k as i64;
    let sup: String = k
        .to_string()
        .chars()
        .map(|c| match c {
            '-' => '⁻',
            '0' => '⁰',
            '1' => '¹',
            '2' => '²',
            '3' => '³',
            '4' => '⁴',
            '5' => '⁵',
            '6' => '⁶',
            '7' => '⁷',
            '8' => '⁸',
            _ => '⁹',
        })
        .collect();
    format!("10{sup}")
}

/// A tick at rounding distance from zero (−1.1e-16 from summing steps) is 0.
fn snap(v: f64, span: f64) -> f64 {
    if v.abs() < 1e-9 * span.abs() { 0.0 } else { v }
}

/// Short tick label for a linear value: decimals in [10⁻³, 10⁴), else
/// `m×10ᵏ` (never `5e-5`), and a real minus sign.
fn short(v: f64) -> String {
    short_to(v, 4, 1)
}

/// A linear axis' tick label on an axis spanning `span`: [`short`], with as
/// many digits as the tick spacing needs. The mesh asks plotters for 6
/// labels, at steps of 1, 2 or 5 ×10ʲ no finer than a twentieth of the
/// span, so digits down to that place tell neighbours apart (a 2.5·10⁻⁷
/// axis at 10⁻⁶ has ticks 1.05 and 1.1 ×10⁻⁶, which two significant digits
/// both print as 1.1); trailing zeros are trimmed, so a label gains digits
/// only where its value has them.
fn lin_label(v: f64, span: f64) -> String {
    let v = snap(v, span);
    #[allow(clippy::cast_possible_truncation)]
    let place = (span.abs() / 20.0).log10().floor() as i32;
    if !(place > -300 && place < 300) || v == 0.0 {
        return short(v);
    }
    #[allow(clippy::cast_possible_truncation)]
    let k = v.abs().log10().floor() as i32;
    let decimals = usize::try_from(-place).unwrap_or(0).clamp(4, 12);
    let mantissa = usize::try_from(k - place).unwrap_or(0).clamp(1, 6);
    short_to(v, decimals, mantissa)
}

/// [`short`] with `decimals` in the decimal form and `mantissa` decimals
/// of m in the `m×10ᵏ` form (trailing zeros trimmed).
fn short_to(v: f64, decimals: usize, mantissa: usize) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e4).contains(&a) {
        sci_to(v, mantissa)
    } else {
        let s = format!("{v:.decimals$}");
        s.trim_end_matches('0')
            .trim_end_matches('.')
            .replace('-', "\u{2212}")
    }
}

/// `m×10ᵏ` with up to two significant digits in m, `10ᵏ` when m = 1: the
/// paper's tick style.
#[must_use]
pub fn sci(v: f64) -> String {
    sci_to(v, 1)
}

/// [`sci`] with up to `mantissa` decimals in m.
fn sci_to(v: f64, mantissa: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return short_plain(v);
    }
    #[allow(clippy::cast_possible_truncation)]
    let mut k = v.abs().log10().floor() as i32;
    #[allow(clippy::cast_possible_wrap, clippy::cast_possible_truncation)]
    let scale = 10f64.powi(mantissa as i32);
    let mut m = (v.abs() / 10f64.powi(k) * scale).round() / scale;
    if m >= 10.0 {
        m /= 10.0;
        k += 1;
    }
    let sign = if v < 0.0 { "\u{2212}" } else { "" };
    let p = pow10(f64::from(k));
    if (m - 1.0).abs() < 1e-9 {
        format!("{sign}{p}")
    } else {
        let ms = format!("{m:.mantissa$}");
        let ms = ms.trim_end_matches('0').trim_end_matches('.');
        format!("{sign}{ms}×{p}")
    }
}

fn short_plain(v: f64) -> String {
    if v == 0.0 { "0".into() } else { format!("{v}") }
}

/// A marker: a filled (or white) polygon with a coloured outline, drawn in
/// pixel offsets around `at` (a data point, or a legend slot).
type Marker<C, DB> = ComposedElement<C, DB, Polygon<(i32, i32)>, PathElement<(i32, i32)>>;

fn marker_at<DB: DrawingBackend, C>(at: C, mark: Mark) -> Marker<C, DB> {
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
fn legend_box(panel: &Panel) -> Option<(f64, f64)> {
    legend_entries(panel).map(|(n, chars)| {
        #[allow(clippy::cast_precision_loss)]
        let (n, chars) = (n as f64, chars as f64);
        (36.0 + 7.0 * chars, 10.0 + 17.0 * n)
    })
}

/// Draws the legend box with its top-left corner at `at` on `on`.
fn draw_legend<DB: DrawingBackend>(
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
        let place = Placement::choose(
            &obstacles(self),
            x,
            y,
            plot_px,
            legend_box,
            notes_box,
            ya.range.is_none(),
        );
        Layout {
            x,
            y,
            place,
            notes_box,
        }
    }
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
    fn right(self) -> bool {
        matches!(self, Corner::UpperRight | Corner::LowerRight)
    }
    fn top(self) -> bool {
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
    /// when a box would cover any point, both go beside the plot (if
    /// `may_move`: a fixed y range is a figure that placed them itself).
    #[must_use]
    pub fn choose(
        pts: &[(f64, f64)],
        (x0, x1): (f64, f64),
        (y0, y1): (f64, f64),
        plot_px: (f64, f64),
        legend: Option<(f64, f64)>,
        notes: Option<(f64, f64)>,
        may_move: bool,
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
        if clash && may_move {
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

#[cfg(test)]
mod tests {
    use super::*;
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

    fn pts(v: &[(f64, f64, f64)]) -> Vec<Pt> {
        v.iter()
            .map(|&(x, y, e)| Pt {
                x,
                y,
                yerr: Some(e),
            })
            .collect()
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

    #[test]
    fn tick_labels() {
        assert_eq!(log_label(-5.0, 3.0), "10⁻⁵");
        assert_eq!(log_label(-5.5, 3.0), "");
        assert_eq!(log_label(2f64.log10(), 0.5), "2");
        let t = log_ticks(-6.0, -4.0 + 1e-9);
        let labels: Vec<&str> = t.iter().filter_map(|(_, _, l)| l.as_deref()).collect();
        assert_eq!(
            labels,
            [
                "10⁻⁶",
                "2×10⁻⁶",
                "5×10⁻⁶",
                "10⁻⁵",
                "2×10⁻⁵",
                "5×10⁻⁵",
                "10⁻⁴"
            ]
        );
        let mid: Vec<String> = log_ticks(-1.0, 0.5)
            .into_iter()
            .filter_map(|(_, _, l)| l)
            .collect();
        assert_eq!(
            mid,
            ["0.1", "0.2", "0.5", "1", "2"],
            "plain on a [0.1, 3] axis"
        );
        assert_eq!(
            t.len(),
            19,
            "nine ticks per decade plus the last decade's 1"
        );
        // Half a decade of m×10ᵏ labels (fA1's γ̇_max axis, 3.5×10⁻⁴–1.2×10⁻³):
        // the even mantissas and the decade, not all nine (they overlapped).
        let short_sci: Vec<String> = log_ticks(3.5e-4f64.log10(), 1.2e-3f64.log10())
            .into_iter()
            .filter_map(|(_, _, l)| l)
            .collect();
        assert_eq!(short_sci, ["4×10⁻⁴", "6×10⁻⁴", "8×10⁻⁴", "10⁻³"]);
        let wide = log_ticks(-8.0, -2.0);
        assert!(
            wide.iter()
                .filter(|(_, _, l)| l.is_some())
                .all(|(_, major, _)| *major)
        );
        assert_eq!(short(0.8433), "0.8433");
        assert_eq!(short(5e-6), "5×10⁻⁶");
        assert_eq!(short(-0.25), "−0.25", "a real minus sign");
        assert_eq!(sci(1e-4), "10⁻⁴");
        assert_eq!(sci(2.5e-5), "2.5×10⁻⁵");
        assert_eq!(sci(9.96e-5), "10⁻⁴", "rounding carries into the exponent");
        // Linear ticks carry the digits their spacing needs: the validation
        // figure's φ = 0.80 axis (ticks 5·10⁻⁸ apart at 10⁻⁶) and φ = 0.8434
        // axis (5·10⁻⁵ apart at 1.25·10⁻³) printed neighbours alike.
        let ticks = |lo: f64, step: f64, n: usize, span: f64| -> Vec<String> {
            (0..n)
                .map(|i| lin_label(lo + step * i as f64, span))
                .collect()
        };
        assert_eq!(
            ticks(9.5e-7, 5e-8, 4, 2.5e-7),
            ["9.5×10⁻⁷", "10⁻⁶", "1.05×10⁻⁶", "1.1×10⁻⁶"]
        );
        assert_eq!(
            ticks(1.15e-3, 5e-5, 4, 2.8e-4),
            ["0.00115", "0.0012", "0.00125", "0.0013"]
        );
        // Where two digits suffice nothing changes.
        assert_eq!(lin_label(0.84, 0.06), "0.84");
        assert_eq!(lin_label(1.2e-6, 6e-7), "1.2×10⁻⁶");
        assert_eq!(lin_label(-0.5, 2.0), "−0.5");
    }
}
