//! `tcs`: the command-line program. Parses arguments, runs a subcommand,
//! maps the outcome to an exit code (see [`exit`]).

mod bench_cmd;
mod campaign_cmd;
mod cli;
mod cluster_cmd;
mod envelope_cmd;
mod exit;
mod input;
mod rank_cmd;
mod report_cmd;
mod rerun_cmd;
mod simulate_cmd;
mod study_cmd;
mod term;

use clap::Parser;

fn main() -> std::process::ExitCode {
    exit::quiet_broken_pipe();
    exit::quiet_stdio_panics();
    let args = cli::Cli::parse();
    let outcome = std::panic::catch_unwind(|| cli::run(args));
    let code = match outcome {
        Ok(Ok(code)) => code,
        Ok(Err(e)) => {
            // (A failed write of the message itself changes nothing.)
            use std::io::Write;
            let _ = writeln!(std::io::stderr(), "error: {e:#}");
            exit::code_of(&e)
        }
        Err(p) => match exit::stdio_failure(p.as_ref()) {
            Some(m) => {
                use std::io::Write;
                let _ = writeln!(std::io::stderr(), "error: {m}");
                exit::IO
            }
            None => std::panic::resume_unwind(p),
        },
    };
    // Every code is 0..=255 (src/exit.rs).
    std::process::ExitCode::from(u8::try_from(code).unwrap_or(u8::MAX))
}
