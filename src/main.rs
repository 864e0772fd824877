//! `tcs`: the command-line program. Parses arguments, runs a subcommand,
//! maps the outcome to an exit code (see [`exit`]).

mod bench_cmd;
mod campaign_cmd;
mod cli;
mod cluster_cmd;
mod envelope_cmd;
mod exit;
mod input;
mod plots;
mod report_cmd;
mod simulate_cmd;

use clap::Parser;

fn main() {
    exit::quiet_broken_pipe();
    let args = cli::Cli::parse();
    let code = match cli::run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            exit::code_of(&e)
        }
    };
    std::process::exit(code);
}
