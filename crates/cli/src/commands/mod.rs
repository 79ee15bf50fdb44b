//! One module per subcommand; each receives validated options and returns an exit code.

mod check;
mod continuation;
mod merge;
mod render;
mod search;
mod simulate;

use anyhow::Result;

use crate::args::{Cli, Command};
use crate::config::continuation::ContinueConfig;
use crate::config::search::SearchConfig;
use crate::config::simulate::SimulateConfig;

/// Runs the parsed command line.
pub fn run(cli: Cli) -> Result<u8> {
    match cli.command {
        Command::Check(o) => check::run(&o),
        Command::Simulate(o) => simulate::run(&SimulateConfig::new(&o)?),
        Command::Search(o) => search::run(&SearchConfig::new(&o)?),
        Command::Continue(o) => continuation::run(&ContinueConfig::new(&o)?),
        Command::Render(o) => render::run(&o),
        Command::Merge(o) => merge::run(&o),
    }
}
