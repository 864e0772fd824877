//! Command-line interface (clap).

use std::path::PathBuf;

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "tcs",
    version,
    about = "Risk engine for tether-tugging reorbiting of a net-captured GEO debris object",
    after_help = crate::exit::HELP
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
        /// Also draw the time histories (figures/ and report.html in the output folder;
        /// without --out, the folder is reports/<scenario file stem>, or reports/simulation where
        /// the stem is not a plain folder name of letters, digits, `.`, `_` and `-`).
        #[arg(long)]
        plot: bool,
    },
    /// Figures (SVG, PNG) and a self-contained report.html for an output folder of simulate, campaign run, envelope, rare or sensitivity.
    Report { dir: PathBuf },
    /// Safe-envelope tables: critical deviation magnitudes per thrust level.
    Envelope {
        /// Envelope file (JSON).
        file: PathBuf,
        /// Output folder for envelope.json and envelope.md (default reports/<name>).
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        workers: Workers,
        /// Exit 0 even when some runs failed numerically (otherwise exit 5).
        #[arg(long)]
        allow_failures: bool,
    },
    /// Compare two outputs of the same campaign; exit 0 (no change), 1 (significant change), 2 (not comparable).
    Regress {
        /// Baseline campaign output folder (risk_map.json, summary.json; with runs.jsonl on both
        /// sides the paired tests run; with chaos.json the quantile bounds come from it).
        #[arg(long, required_unless_present = "calibrate")]
        baseline: Option<PathBuf>,
        /// Current campaign output folder.
        #[arg(long, required_unless_present = "calibrate")]
        current: Option<PathBuf>,
        /// Family-wise significance level (Holm–Bonferroni).
        #[arg(long, default_value_t = 0.05)]
        alpha: f64,
        /// Relative tolerance on margin quantiles (p05, p50, p95) where the baseline has no chaos
        /// calibration (chaos.json).
        #[arg(long, default_value_t = 0.05)]
        quantile_tolerance: f64,
        /// Also write the comparison as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Compare two outputs whose campaigns differ only in `tolerance` (a convergence check);
        /// any other difference of their campaign.json is exit 2, naming the first differing field.
        #[arg(long)]
        across_tolerances: bool,
        /// Calibrate a finished campaign folder as a baseline: rerun its campaign --members
        /// times with every run's initial state perturbed by 1e-9 relative and write
        /// DIR/chaos.json (how far each margin quantile moves by the engine's own chaos).
        #[arg(long, value_name = "DIR", conflicts_with_all = ["baseline", "current", "across_tolerances", "json"])]
        calibrate: Option<PathBuf>,
        /// Perturbed replicas of the campaign for --calibrate.
        #[arg(long, default_value_t = 2, requires = "calibrate")]
        members: usize,
        #[command(flatten)]
        workers: Workers,
    },
    /// Benchmarks: the standard scenarios S1–S4 (wall time, steps, RHS evaluations, accuracy check).
    Bench {
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Skip S4 and the accuracy check of the scenarios (a `--verdicts`
        /// check still runs).
        #[arg(long)]
        quick: bool,
        /// Methods to run; default all.
        #[arg(long, value_delimiter = ',', value_enum, ignore_case = true)]
        method: Vec<BenchMethod>,
        /// Scenarios to run; default all.
        #[arg(long, value_delimiter = ',', value_enum, ignore_case = true)]
        scenario: Vec<crate::bench_cmd::BenchScenario>,
        /// Relative (and absolute) tolerance for every method, instead of
        /// the default tolerance.
        #[arg(long)]
        rtol: Option<f64>,
        /// Members of each conditioning ensemble of the accuracy contract:
        /// the tight run and this many minus one perturbed by 1e-9 relative
        /// (S4: at most 3).
        #[arg(long, default_value_t = 8)]
        ensemble: usize,
        /// Also check the contract's verdict part on every run of this
        /// campaign file (e.g. campaigns/nightly.json; minutes).
        #[arg(long, value_name = "CAMPAIGN")]
        verdicts: Option<PathBuf>,
        /// Run S1–S4 with this `control` section (a JSON file holding the
        /// scenario's `control` object, e.g. campaigns/controls/combined.json):
        /// the cost and the accuracy contract with the mitigations on.
        #[arg(long, value_name = "FILE")]
        control: Option<PathBuf>,
    },
    /// Small risk probabilities per thrust level (subset simulation or
    /// importance sampling) from a study file: a campaign file with a `rare` block.
    Rare(StudyArgs),
    /// Sobol' sensitivity indices of every margin and risk per dispersed input,
    /// from a study file: a campaign file with a `sensitivity` block.
    Sensitivity(StudyArgs),
    /// Dispersion campaigns.
    Campaign {
        #[command(subcommand)]
        command: CampaignCommand,
    },
    /// Print a shell completion script to stdout (e.g. `tcs completions bash >
    /// ~/.local/share/bash-completion/completions/tcs`).
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
    /// Print the manual page (roff) to stdout (`tcs man > tcs.1; man ./tcs.1`).
    Man,
}

/// The arguments of `tcs rare` and `tcs sensitivity`.
#[derive(clap::Args, Debug)]
pub struct StudyArgs {
    /// Study file (JSON).
    pub file: PathBuf,
    /// Output folder for the study's results and evaluations.jsonl (default reports/<name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub workers: Workers,
    /// Finish an interrupted study in the same --out folder (its runs are replayed from the journal).
    #[arg(long)]
    pub resume: bool,
}

/// How a long command runs, shared by `campaign run`, `envelope`, `rare`
/// and `sensitivity`.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct Workers {
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress and no table.
    #[arg(long)]
    pub quiet: bool,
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
        #[command(flatten)]
        workers: Workers,
        /// Finish an interrupted campaign in the same --out folder.
        #[arg(long)]
        resume: bool,
        /// Write the sampled deviations (samples.jsonl) without simulating.
        #[arg(long)]
        dry_run: bool,
        /// Exit 0 even when some runs failed (numerical failure, invalid sample); otherwise exit 5.
        #[arg(long)]
        allow_failures: bool,
        /// Run only shard K of N (indices i with i mod N = K-1), into OUT/shard-K-of-N.
        /// Without it, Slurm's SLURM_ARRAY_TASK_ID/COUNT or JOB_COMPLETION_INDEX pick the shard.
        #[arg(long, value_name = "K/N")]
        shard: Option<String>,
        /// Shard count for JOB_COMPLETION_INDEX (Kubernetes Indexed Jobs); or set TCS_SHARD_COUNT.
        #[arg(long)]
        shard_count: Option<u64>,
    },
    /// Rank the dispersed inputs of a finished campaign by what drives each margin and
    /// risk (Spearman rank correlations, logistic fits), without new runs; writes rank.json.
    Rank {
        /// Campaign output folder (campaign.json, runs.jsonl).
        dir: PathBuf,
        /// Where to write rank.json (default DIR/rank.json).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Merge shard folders into the outputs of a single-machine run.
    Merge {
        /// Shard folders, or folders holding shard-* folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Rerun run N of a campaign folder bit for bit (from its campaign.json) with a time series;
    /// check it against runs.jsonl (exit 1 when it differs); write metrics.json, timeseries.csv, scenario.json.
    Rerun {
        /// Campaign output folder (campaign.json, runs.jsonl).
        dir: PathBuf,
        /// Run index (as in runs.jsonl).
        #[arg(long)]
        index: u64,
        /// Output folder (default DIR/runs/run-N).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Time series sample interval (s).
        #[arg(long, default_value_t = 1.0)]
        sample_every: f64,
        /// Also draw the time histories (figures/ and report.html in the output folder).
        #[arg(long)]
        plot: bool,
    },
    /// Write a campaign folder's runs.jsonl as a flat table (CSV or Parquet), one row per run.
    Export {
        /// Campaign output folder (campaign.json, runs.jsonl).
        dir: PathBuf,
        #[arg(long, value_enum)]
        format: crate::rerun_cmd::Format,
        /// Output file (default DIR/runs.csv or DIR/runs.parquet).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Write (and optionally submit) a Slurm job-array script for a campaign.
    Slurm {
        file: PathBuf,
        /// Number of array tasks (shards).
        #[arg(long)]
        shards: u64,
        /// Campaign output folder (default reports/<name>); shards go to OUT/shard-K-of-N.
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        partition: Option<String>,
        /// Slurm time limit per task, e.g. 01:00:00.
        #[arg(long)]
        time: Option<String>,
        /// CPUs per task (each task runs `--threads` of them): 1 to 4096,
        /// what `campaign run --threads` takes.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=4096))]
        cpus_per_task: u32,
        /// Submit with sbatch.
        #[arg(long)]
        submit: bool,
        /// With --submit: wait for the array to finish, then merge into OUT.
        #[arg(long)]
        wait: bool,
    },
}

#[expect(clippy::too_many_lines, reason = "the dispatch of every subcommand: one arm each")]
pub fn run(cli: Cli) -> anyhow::Result<i32> {
    match cli.command {
        Command::Simulate { scenario, out, sample_every, json, plot } => {
            let out = match (out, plot) {
                (None, true) => Some(
                    // The stem as one safe folder name (a file `...json`
                    // has the stem `..`, which led out of reports/).
                    std::path::PathBuf::from("reports").join(
                        scenario
                            .file_stem()
                            .map(|s| s.to_string_lossy().into_owned())
                            .filter(|s| tcs_campaign::design::spec::check_name("", s).is_ok())
                            .unwrap_or_else(|| "simulation".into()),
                    ),
                ),
                (o, _) => o,
            };
            let code = crate::simulate_cmd::run(&scenario, out.as_deref(), sample_every, json)?;
            match (plot, out) {
                (true, Some(dir)) => crate::report_cmd::run(&dir),
                _ => Ok(code),
            }
        }
        Command::Report { dir } => crate::report_cmd::run(&dir),
        Command::Completions { shell } => {
            let mut out = Vec::new();
            clap_complete::generate(shell, &mut <Cli as clap::CommandFactory>::command(), "tcs", &mut out);
            out!("{}", String::from_utf8_lossy(&out));
            Ok(crate::exit::OK)
        }
        Command::Man => {
            let mut out = Vec::new();
            clap_mangen::Man::new(<Cli as clap::CommandFactory>::command()).render(&mut out)?;
            out!("{}", String::from_utf8_lossy(&out));
            Ok(crate::exit::OK)
        }
        Command::Envelope { file, out, workers: Workers { threads, quiet }, allow_failures } => {
            crate::envelope_cmd::envelope(&file, out.as_deref(), threads, quiet, allow_failures)
        }
        Command::Regress {
            baseline,
            current,
            alpha,
            quantile_tolerance,
            json,
            across_tolerances,
            calibrate,
            members,
            workers: Workers { threads, quiet },
        } => {
            crate::input::check_threads(threads)?;
            if let Some(dir) = calibrate {
                if !(1..=16).contains(&members) {
                    return Err(crate::exit::BadInput(format!("--members: 1 to 16, got {members}")).into());
                }
                return crate::envelope_cmd::calibrate(&dir, members, threads, quiet);
            }
            let ok = alpha > 0.0 && alpha < 1.0 && quantile_tolerance.is_finite() && quantile_tolerance >= 0.0;
            if !ok {
                return Err(
                    crate::exit::BadInput("--alpha must be in (0, 1) and --quantile-tolerance ≥ 0".into()).into()
                );
            }
            let o = tcs_campaign::outputs::regress::Options {
                alpha,
                quantile_rel_tol: quantile_tolerance,
                ..Default::default()
            };
            let (baseline, current) = baseline.zip(current).expect("clap requires both without --calibrate");
            crate::envelope_cmd::regress(&baseline, &current, o, across_tolerances, json.as_deref())
        }
        Command::Bench { json, quick, method, scenario, rtol, ensemble, verdicts, control } => {
            let chosen = if method.is_empty() { BenchMethod::ALL.to_vec() } else { method };
            let methods: Vec<tcs_core::params::Method> =
                chosen.into_iter().map(tcs_core::params::Method::from).collect();
            if let Some(r) = rtol {
                // The tight reference runs 1000× tighter: below 1e-15 doubles
                // cannot resolve a step, and every run failed (exit 3).
                let max = tcs_core::params::MAX_TOLERANCE;
                if !(r.is_finite() && (1e-12..=max).contains(&r)) {
                    return Err(crate::exit::BadInput(format!(
                        "--rtol: must be in [1e-12, {}] (the tight reference runs 1000× tighter), got {}",
                        tcs_core::Num(max),
                        tcs_core::Num(r)
                    ))
                    .into());
                }
            }
            if !(1..=64).contains(&ensemble) {
                return Err(crate::exit::BadInput(format!("--ensemble: must be 1 to 64, got {ensemble}")).into());
            }
            let o = crate::bench_cmd::BenchOptions {
                json,
                quick,
                methods: &methods,
                only: &scenario,
                rtol,
                ensemble,
                verdicts: verdicts.as_deref(),
                control: control.as_deref(),
            };
            crate::bench_cmd::run(&o)
        }
        Command::Rare(a) => crate::study_cmd::rare(a),
        Command::Sensitivity(a) => crate::study_cmd::sensitivity(a),
        Command::Campaign { command } => match command {
            CampaignCommand::Rank { dir, out } => crate::rank_cmd::rank(&dir, out.as_deref()),
            CampaignCommand::Run {
                file,
                out,
                workers: Workers { threads, quiet },
                resume,
                dry_run,
                allow_failures,
                shard,
                shard_count,
            } => {
                let (shard, shard_source) = crate::campaign_cmd::resolve_shard(shard.as_deref(), shard_count)?;
                crate::campaign_cmd::run(crate::campaign_cmd::Args {
                    file,
                    out,
                    threads,
                    resume,
                    dry_run,
                    quiet,
                    allow_failures,
                    shard,
                    shard_source,
                })
            }
            CampaignCommand::Merge { dirs, out } => crate::cluster_cmd::merge(&dirs, &out),
            CampaignCommand::Rerun { dir, index, out, sample_every, plot } => {
                crate::rerun_cmd::rerun(crate::rerun_cmd::RerunArgs { dir, index, out, sample_every, plot })
            }
            CampaignCommand::Export { dir, format, out } => crate::rerun_cmd::export(&dir, format, out.as_deref()),
            CampaignCommand::Slurm { file, shards, out, partition, time, cpus_per_task, submit, wait } => {
                crate::cluster_cmd::slurm(crate::cluster_cmd::SlurmArgs {
                    file,
                    shards,
                    out,
                    partition,
                    time,
                    cpus_per_task,
                    submit,
                    wait,
                })
            }
        },
    }
}

/// The integration methods `tcs bench --method` takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchMethod {
    Dopri5,
    Ros34pw2,
    Rodas5p,
}

impl BenchMethod {
    const ALL: [BenchMethod; 3] = [BenchMethod::Dopri5, BenchMethod::Ros34pw2, BenchMethod::Rodas5p];
}

impl From<BenchMethod> for tcs_core::params::Method {
    fn from(m: BenchMethod) -> Self {
        match m {
            BenchMethod::Dopri5 => Self::Dopri5,
            BenchMethod::Ros34pw2 => Self::Ros34pw2,
            BenchMethod::Rodas5p => Self::Rodas5p,
        }
    }
}
