//! Steady-state trim, block-averaging errors (Flyvbjerg–Petersen), jackknife.
