//! `tcs simulate`.

use std::io::Write;
use std::path::Path;

use tcs_campaign::outputs::series;
use tcs_core::sim::{RunError, RunOptions};
use tcs_core::{Metrics, NoObserver, Observables, Observer, Scenario};
use tcs_io::fsio;

use crate::exit::{self, BadInput, Numerical};

pub fn run(path: &Path, out: Option<&Path>, sample_every: f64, json: bool) -> anyhow::Result<i32> {
    let scenario: Scenario = crate::input::read_kind(path, crate::input::FileKind::Scenario)?;
    // The row limit binds only where rows are written.
    check_sample_every(sample_every, if out.is_some() { scenario.t_end_s() } else { 0.0 })?;
    let map_err = |e: RunError| -> anyhow::Error {
        match e {
            RunError::Input(e) => BadInput(format!("{}: {e}", path.display())).into(),
            RunError::Numerical(e) => Numerical(format!("{}: {e}", path.display())).into(),
        }
    };
    let metrics = match out {
        None => tcs_core::simulate(&scenario, &RunOptions::default(), &mut NoObserver).map_err(map_err)?,
        Some(dir) => {
            prepare_out(dir)?;
            let opts = RunOptions { sample_every_s: Some(sample_every), ..RunOptions::default() };
            // The rows go to the file as the run makes them; the file is
            // renamed into place only when the run succeeds.
            let result = stream_timeseries(&dir.join("timeseries.csv"), |ts| {
                let r = tcs_core::simulate(&scenario, &opts, ts);
                let ok = r.is_ok();
                (r, ok)
            })?;
            let metrics = result.map_err(map_err)?;
            // Each file whole or not at all; metrics.json last, so that a
            // folder with it holds a complete output.
            write_scenario_and_metrics(dir, &scenario, Some(&metrics))?;
            metrics
        }
    };
    if json {
        outln!("{}", serde_json::to_string_pretty(&metrics)?);
    } else {
        print_summary(&scenario, &metrics, path)?;
        if let Some(dir) = out {
            outln!("wrote {}/metrics.json, timeseries.csv and scenario.json", dir.display());
        }
    }
    Ok(exit::OK)
}

/// The names `simulate --out` (and `campaign rerun`) write.
pub const OUTPUT_NAMES: [&str; 3] = ["metrics.json", "scenario.json", "timeseries.csv"];

/// `--sample-every`: a positive number of seconds, and at most
/// [`tcs_io::limits::MAX_SERIES_SAMPLES`] rows over a run of
/// `duration_s` ([`series::check_sample_every`]).
pub fn check_sample_every(sample_every: f64, duration_s: f64) -> anyhow::Result<()> {
    Ok(series::check_sample_every("--sample-every", sample_every, duration_s)?)
}

/// Creates the output folder and refuses it when it or one of its files is
/// a link.
pub fn prepare_out(dir: &Path) -> anyhow::Result<()> {
    fsio::check_target_dir(dir).map_err(anyhow::Error::from)?;
    // A campaign, study or envelope folder is another kind's: one run's
    // files are not written among its own.
    for marker in ["manifest.json", "study.json", "envelope.json"] {
        if dir.join(marker).exists() {
            return Err(BadInput(format!(
                "{}: holds a campaign, study or envelope ({marker}): a run's files go into a folder of their own; use another --out",
                dir.display()
            ))
            .into());
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| crate::exit::Io(format!("creating {}: {e}", dir.display())))?;
    fsio::check_targets(dir, &OUTPUT_NAMES).map_err(anyhow::Error::from)?;
    for name in OUTPUT_NAMES {
        let p = dir.join(name);
        if !written_by_tcs(&p)? {
            return Err(BadInput(format!(
                "{}: not a file tcs wrote (simulate and campaign rerun replace only their own {name}): tcs does not replace a file it did not write; use another --out",
                p.display()
            ))
            .into());
        }
    }
    Ok(())
}

/// Whether `p` is absent or one of simulate's outputs as tcs writes it:
/// `scenario.json` and `metrics.json` exactly the pretty JSON of the
/// scenario and metrics they hold (a user's scenario file, every field
/// optional, is not), `timeseries.csv` beginning with tcs's header.
fn written_by_tcs(p: &Path) -> anyhow::Result<bool> {
    let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
    if name == "timeseries.csv" {
        let header = timeseries_header() + "\n";
        return Ok(fsio::begins_with(p, header.as_bytes()).map_err(anyhow::Error::from)?.unwrap_or(true));
    }
    let Some(bytes) = fsio::read_own(p, tcs_io::limits::MAX_OUTPUT_READ_BYTES).map_err(anyhow::Error::from)? else {
        return Ok(true);
    };
    let canonical = |text: Result<String, serde_json::Error>| text.is_ok_and(|t| (t + "\n").as_bytes() == bytes);
    Ok(match name {
        "scenario.json" => {
            serde_json::from_slice::<Scenario>(&bytes).is_ok_and(|s| canonical(serde_json::to_string_pretty(&s)))
        }
        "metrics.json" => {
            serde_json::from_slice::<Metrics>(&bytes).is_ok_and(|m| canonical(serde_json::to_string_pretty(&m)))
        }
        _ => false,
    })
}

/// Writes `scenario.json` and then, when given, `metrics.json`.
pub fn write_scenario_and_metrics(dir: &Path, scenario: &Scenario, metrics: Option<&Metrics>) -> anyhow::Result<()> {
    let spath = dir.join("scenario.json");
    fsio::write_file(&spath, (serde_json::to_string_pretty(scenario)? + "\n").as_bytes())
        .map_err(anyhow::Error::from)?;
    if let Some(m) = metrics {
        let mpath = dir.join("metrics.json");
        fsio::write_file(&mpath, (serde_json::to_string_pretty(m)? + "\n").as_bytes()).map_err(anyhow::Error::from)?;
    }
    Ok(())
}

/// Column names of timeseries.csv (units in the names, [`series::COLUMNS`]).
pub fn timeseries_header() -> String {
    series::COLUMNS.join(",")
}

/// An observer that writes each sample as a row of timeseries.csv at once
/// (nothing is kept in memory); the first write error is kept and returned
/// by [`TimeseriesCsv::finish`], later samples are dropped.
pub struct TimeseriesCsv<W: Write> {
    w: W,
    error: Option<std::io::Error>,
}

impl<W: Write> TimeseriesCsv<W> {
    pub fn new(mut w: W) -> std::io::Result<Self> {
        writeln!(w, "{}", timeseries_header())?;
        Ok(Self { w, error: None })
    }

    pub fn finish(self) -> std::io::Result<()> {
        self.error.map_or(Ok(()), Err)
    }
}

impl<W: Write> Observer for TimeseriesCsv<W> {
    fn sample(&mut self, o: &Observables) {
        if self.error.is_none() {
            if let Err(e) = write_row(&mut self.w, o) {
                self.error = Some(e);
            }
        }
    }
}

/// The buffered writer of an output file being written ([`fsio::write_with`]).
pub type OutWriter<'a, 'b> = &'a mut std::io::BufWriter<&'b std::fs::File>;

/// Writes `path` (timeseries.csv) from the samples of `run`, streamed
/// through a unique temporary file; `run` returns its result and whether
/// to keep the file (renamed into place) or drop it.
pub fn stream_timeseries<T>(
    path: &Path,
    run: impl FnOnce(&mut TimeseriesCsv<OutWriter<'_, '_>>) -> (T, bool),
) -> anyhow::Result<T> {
    let mut result = None;
    let mut dropped = false;
    let written = fsio::write_with(path, |w| {
        let mut ts = TimeseriesCsv::new(w)?;
        let (r, keep) = run(&mut ts);
        result = Some(r);
        ts.finish()?;
        if keep {
            Ok(())
        } else {
            dropped = true;
            Err(std::io::Error::other("run failed: file dropped"))
        }
    });
    match (written, result) {
        (Ok(()), Some(r)) => Ok(r),
        (Err(_), Some(r)) if dropped => Ok(r),
        (Err(e), _) => Err(anyhow::Error::from(e)),
        (Ok(()), None) => Err(crate::exit::Io(format!("{}: nothing written", path.display())).into()),
    }
}

fn write_row(w: &mut impl Write, o: &Observables) -> std::io::Result<()> {
    for (i, x) in series::row(o).iter().enumerate() {
        if i > 0 {
            w.write_all(b",")?;
        }
        write!(w, "{x}")?;
    }
    w.write_all(b"\n")
}

/// `-0.000` → `0.000` (and `-0.000e0` → `0.000e0`): a value that rounds
/// to zero shows no sign in the summary; other text is left as it is.
fn unsign_zeros(line: &str) -> String {
    let b = line.as_bytes();
    let mut out = String::with_capacity(line.len());
    let mut i = 0;
    while i < b.len() {
        let starts_number = b[i] == b'-'
            && b.get(i + 1).is_some_and(u8::is_ascii_digit)
            && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'.'));
        if starts_number {
            let mut j = i + 1;
            while j < b.len() && (b[j].is_ascii_digit() || b[j] == b'.') {
                j += 1;
            }
            if b[i + 1..j].iter().all(|c| *c == b'0' || *c == b'.') {
                i += 1; // drop the sign of a zero mantissa
                continue;
            }
        }
        let ch = line[i..].chars().next().expect("a char at a boundary");
        out.push(ch);
        i += ch.len_utf8();
    }
    out
}

/// A name from a file as the terminal gets it: control characters (an
/// escape sequence that would recolour or clear the screen, a carriage
/// return that would overwrite the line) escaped, anything else as it is.
fn printable(text: &str) -> String {
    if text.chars().any(char::is_control) {
        text.escape_debug().to_string()
    } else {
        text.to_string()
    }
}

fn print_summary(s: &Scenario, m: &Metrics, path: &Path) -> anyhow::Result<()> {
    // Every line of the summary without signed zeros.
    macro_rules! say {
        ($($a:tt)*) => { outln!("{}", unsign_zeros(&format!($($a)*))) };
    }
    say!(
        "{}  (F = {} N, t = {:.1} s, ended by {})",
        printable(s.name.as_deref().unwrap_or(&path.display().to_string())),
        s.thrust_n,
        m.final_state.t_s,
        m.end_reason.name()
    );
    say!("risks:");
    let mut any = false;
    for (r, t) in m.risks.iter() {
        if let Some(t) = t {
            say!("  {:<14} first at t = {t:.3} s ({})", r.name(), r.class().name().replace('_', "-"));
            any = true;
        }
    }
    if !any {
        say!("  none");
    }
    say!("extremes:");
    say!(
        "  tether tension     {:.4} .. {:.4} N (steady {:.4} N)",
        m.tether_tension_min_n,
        m.tether_tension_max_n,
        m.steady_tension_n
    );
    say!(
        "  bridle tension max {:.4} {:.4} {:.4} {:.4} N",
        m.bridle_tension_max_n[0],
        m.bridle_tension_max_n[1],
        m.bridle_tension_max_n[2],
        m.bridle_tension_max_n[3]
    );
    say!("  steady elongation  {:.4e} m", m.steady_elongation_m);
    say!("  distance min       {:.3} m", m.distance_min_m);
    say!(
        "  theta              {:.3} .. {:.3} deg, phi {:.3} .. {:.3} deg",
        m.theta_min_deg,
        m.theta_max_deg,
        m.phi_min_deg,
        m.phi_max_deg
    );
    say!("  psi1, psi2 max     {:.3}, {:.3} deg", m.psi1_max_deg, m.psi2_max_deg);
    let e = m.tug_euler_max_abs_deg;
    let g = m.target_euler_max_abs_deg;
    say!("  tug |euler| max    {:.3} {:.3} {:.3} deg (alpha beta gamma)", e[0], e[1], e[2]);
    say!("  target |euler| max {:.3} {:.3} {:.3} deg", g[0], g[1], g[2]);
    for (name, sl) in [("tether", &m.tether_slack), ("bridles", &m.bridle_slack)] {
        say!(
            "  {name:<7} slack     {} episodes, deepest {:.3e} m, longest {:.3} s, total {:.3} s, severity {:.3}, retaut jump {:.3} N",
            sl.episodes, sl.depth_max_m, sl.duration_max_s, sl.time_total_s, sl.severity, sl.retaut_jump_max_n
        );
    }
    let f = &m.final_state;
    say!("final:");
    say!(
        "  a = {:.3} km, e = {:.3e}, perigee radius = {:.3} km, graveyard reached: {}",
        f.a_m / 1e3,
        f.e,
        f.perigee_radius_m / 1e3,
        f.reached_graveyard
    );
    say!("  tug mass {:.4} kg (fuel used {:.4} kg)", f.tug_mass_kg, f.fuel_used_kg);
    say!(
        "solver: {} steps, {} rejected, {} rhs evaluations, {} cable switches",
        m.solver.steps,
        m.solver.rejected,
        m.solver.rhs_evaluations,
        m.solver.mode_switches
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::unsign_zeros;

    #[test]
    fn rounded_zeros_lose_their_sign_and_nothing_else_changes() {
        assert_eq!(
            unsign_zeros("theta -0.000 .. 0.000 deg, phi -0.000 .. -1.500, deepest -0.000e0 m, e = -1.2e-5, x-0.0"),
            "theta 0.000 .. 0.000 deg, phi 0.000 .. -1.500, deepest 0.000e0 m, e = -1.2e-5, x-0.0"
        );
        assert_eq!(unsign_zeros("Case 1: ψ −0.0 ok"), "Case 1: ψ −0.0 ok");
    }
}
