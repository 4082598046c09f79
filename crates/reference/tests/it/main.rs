//! Integration tests of the reference generators: one binary, one module per behaviour.

mod common;
mod phase_rules;
mod reference_walk;
mod unbounded_reference;
