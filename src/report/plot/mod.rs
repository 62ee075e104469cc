//! The figure toolkit: a declarative [`Figure`] of [`Panel`]s, drawn with
//! plotters into SVG text and PNG bytes, in memory (the store writes them).
//!
//! Log axes are drawn in log10 space on linear plotters axes, with tick labels
//! written as powers of ten: one code path for all four lin/log combinations,
//! and error bars that reach below zero clip to the axis instead of vanishing.
//! Text uses DejaVu Sans embedded in the binary, so figures render on a
//! machine with no fonts installed.

//!
//! [`panel`] declares what is drawn, [`layout`] where the axes end and the
//! legend and notes go, [`axis`] the ticks, [`legend`] the key, [`text`] the
//! label markup, [`render`] the drawing itself.

pub mod axis;
pub mod layout;
pub mod legend;
pub mod panel;
pub mod render;
pub mod text;

use std::sync::Once;

use plotters::prelude::*;

pub use axis::sci;
pub use layout::{Corner, GUTTER_W, Layout, Placement, extent};
pub use legend::{legend_entries, legend_labels};
pub use panel::{Axis, Dash, LegendAt, Line, Panel, Pt, Series};
#[cfg(feature = "png-from-svg")]
pub use render::rasterise;
pub use text::{markup, plain, script_runs, unicode_scripts};

use legend::legend_box;
use render::draw_figure;
#[cfg(not(feature = "png-from-svg"))]
use render::encode_png;

/// Pixel size of one panel; figures are a grid of these.
pub const PANEL_W: u32 = 520;
pub const PANEL_H: u32 = 380;
/// The one font family of every figure (DejaVu Sans, embedded).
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
    pub(super) fn panel_w(&self) -> u32 {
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
