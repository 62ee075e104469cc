//! μ(γ̇) at φ ≈ φ_J: μ = h₁ + h₂ γ̇^{ω/z} (Eq. esop-vs-gdot).
