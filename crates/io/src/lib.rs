//! The project's file formats, read strictly (unknown fields are rejected)
//! with errors that name the file, the path of the field and the value:
//!
//! - [`task`]: a robot file (`sbcd-robot/1`) and a task (`sbcd-task/2`): the
//!   robot, the problem's parameters and a reference generator, turned into
//!   an instantiated problem;
//! - [`files`]: the instantiated problem (`sbcd-problem/2`) that any other
//!   solver can be run on, and a solution (`sbcd-solution/2`);
//! - [`load`]: a task or problem file into a validated problem, and a
//!   solution file's plan for one;
//! - [`bounded`]: lists and strings of bounded size while a file is parsed;
//! - [`paths`]: which files a command may read and write (regular files
//!   only, bounded reads, an input is never an output, atomic writes).
//!
//! Version-1 task and problem files are still read: their weights
//! multiplied the error, `½ ‖W e‖²`, so each is squared on reading, and
//! their barrier is the fixed mode.

pub mod bounded;
mod cost_json;
pub mod files;
pub mod load;
pub mod paths;
pub mod task;
