//! Figures (plotters), tables and `reports/index.html`.

pub mod figure;
pub mod frame;
pub mod style;
