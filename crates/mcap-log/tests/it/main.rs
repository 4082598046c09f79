//! Integration tests of the MCAP logger: one binary, one module per behaviour.

mod animation;
mod bad_paths;
mod common;
mod crcs;
mod drawn_scenes;
mod killed_writer;
mod layout_file;
mod log_structure;
mod non_finite;
mod real_solve;
mod schema_validity;
mod stop_and_drop;
