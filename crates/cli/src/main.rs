//! `gaitfind`: find collisionless periodic gaits of passive planar locomotion models.

mod args;
mod commands;
mod config;
mod error;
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
            eprintln!("error: {e:#}");
            error::exit_code(&e).into()
        }
    }
}
