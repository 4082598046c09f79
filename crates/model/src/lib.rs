//! Stiffness-Based Centroidal Dynamics (placeholder crate doc: the model helper writes the maths here).

pub mod layout;
