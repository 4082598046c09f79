//! A constrained iLQR/DDP solver on manifolds (placeholder crate doc: the solver helper writes the maths here).

pub mod observer;
pub mod problem;

pub use observer::{IterationInfo, IterationTimes, NoObserver, Observer, ObserverAction, Rollout};
pub use problem::{KnotDerivatives, Problem};
