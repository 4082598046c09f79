//! MCAP logging of solver iterations (placeholder).
