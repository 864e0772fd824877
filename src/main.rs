//! `tcs`: the command-line program. Parses arguments, runs a subcommand,
//! maps the outcome to an exit code (see [`exit`]).

/// `println!` for the program's results: a failed write to standard output
/// (`> /dev/full`, a full disk) is an I/O error (exit 4) from the
/// enclosing function, not a panic. (A closed pipe ends the program by
/// SIGPIPE first, as for any Unix filter.)
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout(), $($t)*).map_err(crate::exit::stdout_failed)?;
    }};
}

/// `print!` with the failure of [`outln`].
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        write!(std::io::stdout(), $($t)*).map_err(crate::exit::stdout_failed)?;
    }};
}

/// `eprintln!` for progress and notes: a failed write to standard error
/// is dropped (the results and the exit code still say what happened).
macro_rules! errln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

/// `eprint!` with the dropping of [`errln`].
macro_rules! err {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stderr(), $($t)*);
    }};
}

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
    let args = cli::Cli::parse();
    let code = match cli::run(args) {
        Ok(code) => code,
        Err(e) => {
            // (A failed write of the message itself changes nothing.)
            use std::io::Write;
            let _ = writeln!(std::io::stderr(), "error: {e:#}");
            exit::code_of(&e)
        }
    };
    // Every code is 0..=255 (src/exit.rs).
    std::process::ExitCode::from(u8::try_from(code).unwrap_or(u8::MAX))
}
