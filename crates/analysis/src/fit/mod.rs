//! Weighted nonlinear least squares and the critical-scaling fits.
