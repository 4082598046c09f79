//! SBCD: trajectory optimisation for legged robots with Stiffness-Based
//! Centroidal Dynamics (Tazaki, IEEE RA-L 2024).
//!
//! This facade re-exports the workspace's crates, one job each:
//! - [`solver`]: a constrained iLQR/DDP solver that knows nothing about robots;
//! - [`model`]: the SBCD dynamics: state layout, closed-form transition, Jacobians;
//! - [`ocp`]: the optimal control problem over the model (costs, rows, windows);
//! - [`reference`](mod@reference): gaits turned into contact sequences and references;
//! - [`io`]: robot, task, problem and solution files;
//! - [`planner`]: receding-horizon replanning and a simulated plant;
//! - [`mcap`]: an observer that records every solver iteration to a Foxglove-ready MCAP file.

pub use sbcd_io as io;
pub use sbcd_mcap as mcap;
pub use sbcd_model as model;
pub use sbcd_ocp as ocp;
pub use sbcd_planner as planner;
pub use sbcd_reference as reference;
pub use sbcd_solver as solver;

/// The README's Rust example, compiled and run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
