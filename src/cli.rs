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
    /// Dispersion campaigns.
    Campaign {
        #[command(subcommand)]
        command: CampaignCommand,
    },
}

#[derive(Subcommand, Debug)]
pub enum CampaignCommand {
    /// Run a dispersion campaign on all cores; writes runs.jsonl, risk_map.json, summary.json.
    Run {
        /// Campaign file (JSON).
        file: PathBuf,
        /// Output folder (default reports/<campaign name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Finish an interrupted campaign in the same --out folder.
        #[arg(long)]
        resume: bool,
        /// Write the sampled deviations (samples.jsonl) without simulating.
        #[arg(long)]
        dry_run: bool,
        /// No progress and no table.
        #[arg(long)]
        quiet: bool,
    },
}

pub fn run(cli: Cli) -> anyhow::Result<i32> {
    match cli.command {
        Command::Simulate { scenario, out, sample_every, json } => {
            crate::simulate_cmd::run(&scenario, out.as_deref(), sample_every, json)
        }
        Command::Campaign { command } => match command {
            CampaignCommand::Run { file, out, threads, resume, dry_run, quiet } => {
                crate::campaign_cmd::run(crate::campaign_cmd::Args {
                    file,
                    out,
                    threads,
                    resume,
                    dry_run,
                    quiet,
                    shard: None,
                })
            }
        },
    }
}
