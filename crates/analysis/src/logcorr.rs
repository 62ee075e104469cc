//! Logarithmic corrections to scaling (Appendix B, Eq. eA2).
