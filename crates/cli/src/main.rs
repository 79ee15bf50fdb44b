//! `gaitfind`: find collisionless periodic gaits of passive planar locomotion models.
// A closed pipe or a full disk must not panic: results go through `io::stdout`,
// diagnostics through `io::note!`.
#![deny(clippy::print_stdout, clippy::print_stderr)]

mod args;
mod checkpoint;
mod commands;
mod config;
mod error;
mod io;
mod limits;
mod output;
mod progress;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = args::Cli::parse();
    match commands::run(cli) {
        Ok(code) => code.into(),
        Err(e) => {
            if error::is_broken_pipe(&e) {
                return ExitCode::SUCCESS;
            }
            crate::io::note!("error: {e:#}");
            error::exit_code(&e).into()
        }
    }
}
