//! Command-line interface (clap).

use std::path::PathBuf;

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "tcs",
    version,
    about = "Risk engine for tether-tugging reorbiting of a net-captured GEO debris object"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run one scenario: print a summary; with --out write metrics.json and timeseries.csv.
    Simulate {
        /// Scenario file (JSON); every field optional, defaults = the paper's reference state.
        scenario: PathBuf,
        /// Output folder for metrics.json and timeseries.csv.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Time series sample interval (s).
        #[arg(long, default_value_t = 1.0)]
        sample_every: f64,
        /// Print metrics.json to stdout instead of the summary.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(cli: Cli) -> anyhow::Result<i32> {
    match cli.command {
        Command::Simulate {
            scenario,
            out,
            sample_every,
            json,
        } => crate::simulate_cmd::run(&scenario, out.as_deref(), sample_every, json),
    }
}
