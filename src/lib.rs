//! SBCD: trajectory optimisation for legged robots with Stiffness-Based
//! Centroidal Dynamics (Tazaki, IEEE RA-L 2024).
//!
//! This facade re-exports the workspace's crates:
//! - [`solver`]: a constrained iLQR/DDP solver that knows nothing about robots;
//! - [`model`]: the SBCD model, its optimal control problem, references and tasks;
//! - [`mcap`]: an observer that records every solver iteration to a Foxglove-ready MCAP file.

pub use sbcd_mcap as mcap;
pub use sbcd_model as model;
pub use sbcd_solver as solver;
