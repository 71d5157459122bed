//! The `demray` command: the viewer, and stills, facts and benchmarks from the command line.
//! Both front ends live in the binary, so the library exposes neither.

mod cli;
#[cfg(feature = "viewer")]
mod viewer;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Args::parse();
    match cli::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("demray: {e}");
            ExitCode::FAILURE
        }
    }
}
