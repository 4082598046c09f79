//! The `sbcd` command-line program (placeholder).
fn main() {}
