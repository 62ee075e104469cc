//! Finite size (Appendix A): p and σ versus γ̇ for several N.
