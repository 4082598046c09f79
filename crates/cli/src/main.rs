//! `sbcd`: plan legged-robot motions with Stiffness-Based Centroidal Dynamics.
//!
//! Subcommands (docs/problem.md, section 9): `solve`, `linearize`, `check-derivatives`,
//! `bench`, `mpc`, `recover`. Every subcommand takes `--json`, which makes stdout one
//! JSON object (tables and progress go to stderr). Exit status: 0 success,
//! 3 a result was produced but the solve did not converge, 2 bad input or
//! usage, 1 anything else.
//!
//! What every command shares lives in one place each: which files it may
//! read and write ([`sbcd_io::paths`]: regular files only, bounded reads, an
//! input is never an output, atomic writes through unique temporary names,
//! all checked before any work starts), printing that survives a closed
//! pipe ([`console`]), stopping on a signal with the files still written
//! ([`signals`]) and the error type with its exit status ([`error`]).

mod bench;
mod check;
mod console;
mod error;
mod linearize;
mod live;
mod mpc;
mod recover;
mod signals;
mod solve;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::error::CliError;

/// Command-line arguments.
#[derive(Debug, Parser)]
#[command(
    name = "sbcd",
    version,
    about = "Trajectory optimisation for legged robots (SBCD + constrained iLQR)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Solve a task or problem file; write the solution, the problem, logs.
    Solve(solve::SolveArgs),
    /// Print F_x and F_u at one knot (tangent coordinates).
    Linearize {
        /// A task or problem file.
        file: PathBuf,
        /// Knot index (0 ≤ K < N).
        #[arg(long)]
        knot: usize,
        /// Linearise at this solution's states and inputs instead of the initial guess.
        #[arg(long)]
        solution: Option<PathBuf>,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Check every hand-derived derivative against finite differences.
    CheckDerivatives {
        /// Random points per block (1 ..= 1 000 000).
        #[arg(long, default_value_t = 1000)]
        samples: usize,
        /// Random seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Time solver iterations (linearize / backward / forward) and count allocations.
    Bench(bench::BenchArgs),
    /// Closed-loop receding-horizon run of a task on a simulated robot.
    Mpc(mpc::MpcArgs),
    /// Rewrite an MCAP log cut short (a killed solve) as a complete file
    /// with a summary, keeping every complete record.
    Recover {
        /// The log to read (never written).
        log: PathBuf,
        /// Where to write the copy (default: LOG with `.recovered.mcap`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace an existing copy.
        #[arg(long)]
        force: bool,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
}

fn run(cli: Cli) -> Result<ExitCode, CliError> {
    match cli.command {
        Command::Solve(args) => solve::run(args),
        Command::Linearize {
            file,
            knot,
            solution,
            json,
        } => linearize::run(&file, knot, solution.as_deref(), json),
        Command::CheckDerivatives {
            samples,
            seed,
            json,
        } => check::run(samples, seed, json),
        Command::Bench(args) => bench::run(args),
        Command::Mpc(args) => mpc::run(args),
        Command::Recover {
            log,
            out,
            force,
            json,
        } => recover::run(&log, out.as_deref(), force, json),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let code = match run(cli) {
        Ok(code) => code,
        Err(error) => {
            err!("error: {error}");
            return ExitCode::from(error.exit_code());
        }
    };
    // The files are written; a stdout that could not take the summary
    // (other than a closed pipe) is still a failure.
    match console::stdout_failure() {
        Some(failure) => {
            err!("error: {failure}");
            ExitCode::FAILURE
        }
        None => code,
    }
}
