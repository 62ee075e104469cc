//! Physical parameters and state points, with validation.
//! (Filled in by the engine work, issue 2.)
