//! `tcs._native`: the Rust half of the Python package `tcs` (see
//! `python/tcs/__init__.py` for the documented functions).
//!
//! Every function runs the engine's own code paths (`tcs_core::simulate`,
//! `tcs_campaign::pipeline::run_and_report`, `tcs_campaign::outputs::table`) with the
//! GIL released, and turns every failure into one of the package's
//! exceptions with the message `tcs` prints: bad input is `tcs.InputError`
//! (the CLI's exit 2), a numerical failure `tcs.NumericalError` (exit 3), a
//! file that cannot be read or written `tcs.FileError` (exit 4). A panic is
//! caught and raised as `tcs.InternalError`, never unwound into Python. A
//! KeyboardInterrupt during a campaign stops it as SIGINT stops
//! `tcs campaign run` (manifest written; `resume=True` finishes it).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use serde::de::DeserializeOwned;
use serde::Serialize;

use tcs_campaign::outputs::series;
use tcs_campaign::outputs::table;
use tcs_campaign::run::runner::{self, RunConfig};
use tcs_campaign::{Campaign, CampaignFile, Progress};
use tcs_core::sim::RunOptions;
use tcs_core::{Classified, ErrorKind};
use tcs_core::{Observables, Observer, Scenario};
use tcs_io::fsio;
use tcs_io::limits::{MAX_INPUT_BYTES, MAX_THREADS};

/// A failure: one of the engine's, by its [`ErrorKind`], or a Python
/// exception raised while the run waited (a KeyboardInterrupt).
#[derive(Debug)]
enum Error {
    Kind(ErrorKind, String),
    Py(PyErr),
}

impl<E: Classified> From<E> for Error {
    fn from(e: E) -> Self {
        Error::Kind(e.kind(), e.to_string())
    }
}

impl Error {
    fn input(message: impl Into<String>) -> Self {
        Error::Kind(ErrorKind::BadInput, message.into())
    }

    fn internal(message: impl Into<String>) -> Self {
        Error::Kind(ErrorKind::Internal, message.into())
    }

    /// The package's exception for each kind: the one table.
    fn into_py(self, py: Python<'_>) -> PyErr {
        let (class, message) = match self {
            Error::Kind(ErrorKind::BadInput, m) => ("InputError", m),
            Error::Kind(ErrorKind::Numerical, m) => ("NumericalError", m),
            Error::Kind(ErrorKind::Io | ErrorKind::Locked, m) => ("FileError", m),
            Error::Kind(ErrorKind::Internal, m) => ("InternalError", m),
            Error::Kind(ErrorKind::Interrupted, m) => return pyo3::exceptions::PyKeyboardInterrupt::new_err(m),
            Error::Py(e) => return e,
        };
        // The classes are defined in Python (tcs/__init__.py), which imports
        // this module first.
        let made = py
            .import("tcs")
            .and_then(|m| m.getattr(class))
            .and_then(|c| c.call1((message.clone(),)))
            .map(PyErr::from_value);
        made.unwrap_or_else(|_| PyRuntimeError::new_err(message))
    }
}

type Result<T> = std::result::Result<T, Error>;

/// Asks the runner to stop once Python has seen a signal (Ctrl-C, a
/// Jupyter kernel interrupt).
struct StopOnSignal(AtomicBool);

impl Progress for StopOnSignal {
    fn stop_requested(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// How often a waiting campaign lets Python handle its signals.
const SIGNAL_POLL: Duration = Duration::from_millis(50);

/// Runs the campaign on its own thread while this one (without the GIL)
/// lets Python run its signal handlers every [`SIGNAL_POLL`]: a
/// KeyboardInterrupt stops the runner (the runs in flight finish and stay
/// in the journal, the manifest is written) and is raised.
fn run_interruptibly(c: &Campaign, cfg: &RunConfig) -> Result<tcs_campaign::pipeline::Finished> {
    let stop = StopOnSignal(AtomicBool::new(false));
    let mut signal = None;
    let joined = std::thread::scope(|s| {
        let h = s.spawn(|| tcs_campaign::pipeline::run_and_report(c, cfg, &stop));
        while !h.is_finished() {
            std::thread::sleep(SIGNAL_POLL);
            if signal.is_none() {
                if let Err(e) = Python::attach(|py| py.check_signals()) {
                    signal = Some(e);
                    stop.0.store(true, Ordering::Relaxed);
                }
            }
        }
        // A signal that came during the last poll is this call's too (left
        // pending it would surface at some later line of the caller's).
        if signal.is_none() {
            if let Err(e) = Python::attach(|py| py.check_signals()) {
                signal = Some(e);
            }
        }
        h.join()
    });
    let finished = joined.map_err(|p| Error::internal(format!("internal error: {}", panic_text(p.as_ref()))))?;
    match signal {
        Some(e) => Err(Error::Py(e)),
        None => Ok(finished?),
    }
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_default()
}

/// Runs `f` without the GIL, a panic caught as [`Error::Internal`], and
/// raises its error as the package's exception.
fn detached<T: Send>(py: Python<'_>, f: impl FnOnce() -> Result<T> + Send) -> PyResult<T> {
    let outcome = py.detach(move || {
        catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|p| {
            Err(Error::internal(format!("internal error (a bug in tcs, please report it): {}", panic_text(p.as_ref()))))
        })
    });
    outcome.map_err(|e| e.into_py(py))
}

/// Where an input document comes from: a file, or JSON text made from a
/// Python dict (named `origin` in messages).
enum Source {
    Path(PathBuf),
    Text { text: String, origin: String },
}

impl Source {
    fn new(path: Option<PathBuf>, text: Option<String>, origin: String) -> Result<Self> {
        match (path, text) {
            (Some(p), None) => Ok(Source::Path(p)),
            (None, Some(text)) => Ok(Source::Text { text, origin }),
            _ => Err(Error::internal("internal error: give exactly one of path and text")),
        }
    }

    /// The name messages give the document (the file's path, as the CLI).
    fn origin(&self) -> String {
        match self {
            Source::Path(p) => p.display().to_string(),
            Source::Text { origin, .. } => origin.clone(),
        }
    }

    /// Parses the document strictly ([`tcs_io::json`]): errors name
    /// the origin, line, column and field path.
    fn parse<T: DeserializeOwned + Serialize>(&self) -> Result<T> {
        let owned;
        let text = match self {
            Source::Path(p) => {
                owned = tcs_io::input::read_text(p, MAX_INPUT_BYTES)?;
                &owned
            }
            Source::Text { text, .. } => {
                // A dict's JSON is held to the file limit too: the same
                // document must not pass as a dict and fail as a file.
                if text.len() as u64 > MAX_INPUT_BYTES {
                    return Err(Error::input(format!(
                        "{}: {} bytes as JSON, more than the input limit of {MAX_INPUT_BYTES} bytes",
                        self.origin(),
                        text.len()
                    )));
                }
                text
            }
        };
        Ok(tcs_io::input::parse_json(text, &self.origin())?)
    }
}

/// Keeps every sample as one row of [`series::COLUMNS`], as native-endian
/// f64 bytes (what numpy reads without a conversion).
struct Rows(Vec<u8>);

impl Observer for Rows {
    fn sample(&mut self, o: &Observables) {
        self.0.extend(series::row(o).iter().flat_map(|x| x.to_ne_bytes()));
    }
}

/// `simulate(path=None, text=None, origin="", sample_every_s=1.0)` ->
/// `(metrics.json text, column names, rows as native-endian f64 bytes)`.
#[pyfunction]
#[pyo3(signature = (path=None, text=None, origin=String::new(), sample_every_s=1.0))]
fn simulate<'py>(
    py: Python<'py>,
    path: Option<PathBuf>,
    text: Option<String>,
    origin: String,
    sample_every_s: f64,
) -> PyResult<(String, Vec<&'static str>, Bound<'py, PyBytes>)> {
    let (metrics, rows) = detached(py, move || {
        let source = Source::new(path, text, origin)?;
        let scenario: Scenario = source.parse()?;
        series::check_sample_every("sample_every", sample_every_s, scenario.t_end_s())?;
        let opts = RunOptions { sample_every_s: Some(sample_every_s), ..RunOptions::default() };
        let mut rows = Rows(Vec::new());
        // The messages of `tcs simulate`: the origin, then the engine's.
        let metrics = tcs_core::simulate(&scenario, &opts, &mut rows)
            .map_err(|e| Error::Kind(e.kind(), format!("{}: {e}", source.origin())))?;
        let json = serde_json::to_string_pretty(&metrics).map_err(|e| Error::internal(e.to_string()))?;
        Ok((json, rows.0))
    })?;
    Ok((metrics, series::COLUMNS.to_vec(), PyBytes::new(py, &rows)))
}

/// `run_campaign(path=None, text=None, origin="", out=None, threads=None,
/// resume=False)` -> a dict: `out` (the folder), `in_scope`,
/// `already_done`, `ran`, `wall_s`, `threads`, `dropped_torn_line`,
/// `failed`, `first_failed`.
#[pyfunction]
#[pyo3(signature = (path=None, text=None, origin=String::new(), out=None, threads=None, resume=false))]
#[allow(clippy::too_many_arguments)]
fn run_campaign<'py>(
    py: Python<'py>,
    path: Option<PathBuf>,
    text: Option<String>,
    origin: String,
    out: Option<PathBuf>,
    threads: Option<i64>,
    resume: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let (out, f) = detached(py, move || {
        let source = Source::new(path, text, origin)?;
        // As `tcs campaign run` (src/campaign_cmd.rs): load, the default
        // folder, the thread bound, the folder's lock, then the library's run.
        let file: CampaignFile = source.parse()?;
        let c = Campaign::new(file).map_err(|e| Error::input(format!("{}: {e}", source.origin())))?;
        let out = out.unwrap_or_else(|| PathBuf::from("reports").join(&c.file.name));
        // The bound of `--threads` (src/input.rs).
        let threads = match threads {
            None => None,
            Some(n) => match usize::try_from(n) {
                Ok(n) if (1..=MAX_THREADS).contains(&n) => Some(n),
                _ => return Err(Error::input(format!("threads: must be in 1..={MAX_THREADS}, got {n}"))),
            },
        };
        let _lock = fsio::DirLock::acquire(&out)?;
        let cfg = RunConfig { out: out.clone(), threads, resume, shard: None };
        let f = run_interruptibly(&c, &cfg)?;
        Ok((out, f))
    })?;
    let d = PyDict::new(py);
    d.set_item("out", out)?;
    d.set_item("in_scope", f.outcome.in_scope)?;
    d.set_item("already_done", f.outcome.already_done)?;
    d.set_item("ran", f.outcome.ran)?;
    d.set_item("wall_s", f.outcome.wall_s)?;
    d.set_item("threads", f.outcome.threads)?;
    d.set_item("dropped_torn_line", f.outcome.dropped_torn_line)?;
    d.set_item("failed", f.failed)?;
    d.set_item("first_failed", f.first_failed)?;
    Ok(d)
}

/// `runs_csv(dir)` -> the bytes of the folder's `runs.csv`, made from its
/// journal and `campaign.json` ([`table::csv_bytes`]).
#[pyfunction]
fn runs_csv<'py>(py: Python<'py>, dir: PathBuf) -> PyResult<Bound<'py, PyBytes>> {
    let bytes = detached(py, move || {
        let c = table::folder_campaign(&dir)?;
        Ok(table::csv_bytes(&c, &dir.join(runner::RUNS))?)
    })?;
    Ok(PyBytes::new(py, &bytes))
}

/// `report(dir)` -> a dict: `html` (DIR/report.html), `figures_dir`,
/// `figures` (count): the report of any output folder, drawn by the code of
/// `tcs report` ([`tcs_report::report`]).
#[pyfunction]
fn report<'py>(py: Python<'py>, dir: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let w = detached(py, move || Ok(tcs_report::report(&dir)?))?;
    let d = PyDict::new(py);
    d.set_item("html", w.html)?;
    d.set_item("figures_dir", w.figures_dir)?;
    d.set_item("figures", w.figures)?;
    Ok(d)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(run_campaign, m)?)?;
    m.add_function(wrap_pyfunction!(runs_csv, m)?)?;
    m.add_function(wrap_pyfunction!(report, m)?)?;
    m.add("TIMESERIES_COLUMNS", series::COLUMNS.to_vec())?;
    m.add("MAX_THREADS", MAX_THREADS)?;
    m.add("MAX_SERIES_SAMPLES", tcs_io::limits::MAX_SERIES_SAMPLES)?;
    m.add("VERSION", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
