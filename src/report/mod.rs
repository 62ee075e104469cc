//! Figures (plotters), tables and `reports/index.html`.
