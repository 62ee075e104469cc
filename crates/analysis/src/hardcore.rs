//! Hard-core limit: inverted dilatancy law I(φ) and friction law μ(φ).
