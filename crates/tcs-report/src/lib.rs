//! # tcs-report
//!
//! The report of any tcs output folder as a library: figures (SVG + PNG in
//! DIR/figures/, each with its data as JSON) and a self-contained
//! DIR/report.html (figures inlined, no external assets) for the folder of
//! `tcs simulate --out`, `tcs campaign run`, `tcs envelope`, `tcs rare` or
//! `tcs sensitivity`. The CLI's `tcs report` and the Python package's
//! `tcs.report(dir)` both call [`report`]; neither prints from here.
//!
//! The folder's files are tcs's own outputs, read back with no link
//! followed and a size limit, each with the type its writer wrote it with
//! (`RiskMap`, `Summary`, `Manifest`, `RunRecord`, `CampaignFile`,
//! `Metrics`, `Scenario`, `EnvelopeReport`, `RareReport`,
//! `SensitivityReport`): one that is missing, damaged, or has a field
//! missing or of the wrong type is bad input ([`ReportError`] of kind
//! `BadInput`, exit 2) naming the file, the line and the field. The
//! drawing code reads those types' fields (risks by [`tcs_core::Risk`],
//! margins by [`Margin`]), never untyped JSON; the journal's lines are
//! checked as every reader checks them (seal, syntax, their own logic).

pub mod error;
mod plots;

pub use error::ReportError;

type Result<T> = std::result::Result<T, ReportError>;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use std::path::PathBuf;

use tcs_campaign::outputs::report::{RiskMap, RiskStat, RiskStats, ThrustLevel, VariantLevels};
use tcs_campaign::RunRecord;
use tcs_core::{Metrics, Risk, Scenario};

use crate::plots::{save, Figure, Heat, Lines, Panels, Scale, Style, Tornado, NO_RISK, RISK};

use tcs_campaign::run::record::Margin;
use tcs_io::fsio;
use tcs_io::limits::{MAX_OUTPUT_READ_BYTES, MAX_SERIES_SAMPLES};

/// Reads one of the folder's own files (no link followed, size-limited);
/// missing or malformed is exit 2, "not a tcs output folder".
fn read_text(p: &Path) -> Result<String> {
    let bytes = fsio::read_own(p, MAX_OUTPUT_READ_BYTES)?
        .ok_or_else(|| ReportError::bad(format!("{}: missing: not a complete tcs output folder", p.display())))?;
    String::from_utf8(bytes)
        .map_err(|_| ReportError::bad(format!("{}: not UTF-8: not a tcs output folder", p.display())))
}

/// Reads one of the folder's files with the type its writer wrote it with
/// (strict: a missing, unknown or mistyped field is bad input naming the
/// file, the line and the field).
fn read_typed<T: serde::de::DeserializeOwned + serde::Serialize>(p: &Path) -> Result<T> {
    let t = read_text(p)?;
    // Every output file of tcs is one JSON object.
    if !t.trim_start().starts_with('{') {
        return Err(ReportError::bad(format!("{}: not a JSON object: not a tcs output folder", p.display())));
    }
    tcs_io::json::parse(&t, &p.display().to_string())
        .map_err(|e| ReportError::bad(format!("{e}: not a tcs output folder")))
}

/// A number as tcs's JSON files write it (`2.0`, `0.5`, `1e-7`): the
/// tables show thrust levels as the files do.
fn json_num(x: f64) -> String {
    serde_json::to_string(&x).unwrap_or_default()
}

/// One risk's statistics by name (`any`: the counted set).
fn stat<'a>(s: &'a RiskStats, name: &str) -> Option<&'a RiskStat> {
    if name == "any" {
        Some(&s.any)
    } else {
        Risk::from_name(name).map(|r| &s.risks[r.index()])
    }
}

/// How many runs had the risk `name` (0 for a name that is no risk).
fn count_of(s: &RiskStats, name: &str) -> u64 {
    stat(s, name).map_or(0, |x| x.count)
}

/// The first time of risk `name` in a run's risk times.
fn risk_time(r: &tcs_core::Risks, name: &str) -> Option<f64> {
    Risk::from_name(name).and_then(|k| r.get(k))
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Risk thresholds of a scenario value (defaults filled by serde).
struct Thresholds {
    collision_m: f64,
    rupture_n: f64,
    intertwist_deg: f64,
    attitude_deg: f64,
    spin_deg: f64,
}

fn thresholds(s: &tcs_core::Scenario) -> Thresholds {
    let d = tcs_core::params::Derived::new(&s.params, &s.thresholds);
    Thresholds {
        collision_m: s.thresholds.collision_distance_m,
        rupture_n: d.rupture_load,
        intertwist_deg: s.thresholds.intertwist_deg,
        attitude_deg: s.thresholds.attitude_loss_deg,
        spin_deg: s.thresholds.spin_deg,
    }
}

/// What [`report`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Written {
    /// DIR/report.html.
    pub html: PathBuf,
    /// DIR/figures/.
    pub figures_dir: PathBuf,
    /// Figures drawn (each as SVG, PNG and JSON).
    pub figures: usize,
}

/// A dispersed field's path as a figure shows it (`deviation.` dropped).
fn short_path(p: &str) -> &str {
    p.strip_prefix("deviation.").unwrap_or(p)
}

/// Draws the output folder `dir` (of any kind) into DIR/figures/ and
/// DIR/report.html.
pub fn report(dir: &Path) -> Result<Written> {
    // report.html and figures/ are written into `dir`: not through a link.
    tcs_io::fsio::check_target_dir(dir)?;
    refuse_foreign_page(dir)?;
    let figs_dir = dir.join("figures");
    let (title, summary, figures) = if dir.join("risk_map.json").exists() {
        campaign(dir, &figs_dir)?
    } else if dir.join("sensitivity.json").exists() {
        sensitivity(dir, &figs_dir)?
    } else if dir.join("rare.json").exists() {
        rare(dir, &figs_dir)?
    } else if dir.join("envelope.json").exists() {
        envelope(dir, &figs_dir)?
    } else if dir.join("timeseries.csv").exists() {
        simulation(dir, &figs_dir)?
    } else {
        return Err(ReportError::bad(format!(
            "{}: no risk_map.json, envelope.json, rare.json, sensitivity.json or timeseries.csv: not a tcs output folder",
            dir.display()
        )));
    };
    let html = page(&title, &summary, &figures);
    let out = dir.join("report.html");
    fsio::write_file(&out, html.as_bytes())?;
    Ok(Written { html: out, figures_dir: figs_dir, figures: figures.len() })
}

/// How every report.html tcs writes begins ([`page`]).
const PAGE_START: &str = "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<title>tcs ";

/// Refuses a `report.html` in `dir` that tcs did not write (a page of
/// another origin is the user's: never replaced).
fn refuse_foreign_page(dir: &Path) -> Result<()> {
    let p = dir.join("report.html");
    if fsio::begins_with(&p, PAGE_START.as_bytes())? != Some(false) {
        return Ok(());
    }
    Err(ReportError::bad(format!(
        "{}: not a report tcs wrote: tcs does not replace a file it did not write; move it",
        p.display()
    )))
}

fn page(title: &str, summary: &str, figures: &[Figure]) -> String {
    let mut h = String::new();
    h += "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n";
    let _ = writeln!(h, "<title>{}</title>", esc(title));
    h += "<style>body{font-family:'DejaVu Sans',Arial,sans-serif;margin:2em auto;max-width:1100px;color:#222;padding:0 1em}\
table{border-collapse:collapse;margin:1em 0;font-size:14px}td,th{border:1px solid #bbb;padding:4px 8px;text-align:right}\
th{background:#eee}td:first-child,th:first-child{text-align:left}figure{margin:2em 0}figure svg{width:100%;height:auto;display:block}\
figcaption{font-size:14px;color:#444;margin-top:.3em}</style></head><body>\n";
    let _ = writeln!(h, "<h1>{}</h1>", esc(title));
    let _ = writeln!(
        h,
        "<p>Generated by tcs {}. Figures are inlined SVG; PNG copies are in <code>figures/</code>.</p>",
        env!("CARGO_PKG_VERSION")
    );
    h += summary;
    h += "<h2>Figures</h2>\n";
    for f in figures {
        let svg = f.svg.trim_start_matches("<?xml version=\"1.0\" encoding=\"UTF-8\"?>").trim();
        let _ = writeln!(
            h,
            "<figure class=\"fig\" id=\"fig-{}\">{}<figcaption>{}</figcaption></figure>",
            f.name,
            svg,
            esc(&f.caption)
        );
    }
    // Self-check for headless browsers: record script errors and figure sizes.
    h += "<script>\n(function(){var errs=[];window.addEventListener('error',function(e){errs.push(String(e.message));});\
window.addEventListener('load',function(){var figs=document.querySelectorAll('figure.fig');var ok=0;\
figs.forEach(function(f){var r=f.querySelector('svg').getBoundingClientRect();f.setAttribute('data-width',Math.round(r.width));\
f.setAttribute('data-height',Math.round(r.height));if(r.width>0&&r.height>0)ok++;});\
document.body.setAttribute('data-figures',String(figs.length));document.body.setAttribute('data-figures-visible',String(ok));\
document.body.setAttribute('data-errors',String(errs.length));});})();\n</script>\n";
    h += "</body></html>\n";
    h
}

fn table(header: &[String], rows: &[Vec<String>]) -> String {
    let mut t = String::from("<table><tr>");
    for c in header {
        let _ = write!(t, "<th>{}</th>", esc(c));
    }
    t += "</tr>\n";
    for r in rows {
        t += "<tr>";
        for c in r {
            let _ = write!(t, "<td>{}</td>", esc(c));
        }
        t += "</tr>\n";
    }
    t + "</table>\n"
}

// ---------------------------------------------------------------- simulate

#[expect(clippy::too_many_lines, reason = "the simulate report's figures in page order")]
fn simulation(dir: &Path, out: &Path) -> Result<(String, String, Vec<Figure>)> {
    let path = dir.join("timeseries.csv");
    let text = read_text(&path)?;
    // metrics.json is written last: without it the output is incomplete.
    let metrics: Metrics = read_typed(&dir.join("metrics.json"))?;
    let cols = parse_timeseries(&text, &path)?;
    let col = |n: &str| -> Result<&Vec<f64>> {
        cols.get(n).ok_or_else(|| ReportError::bad(format!("timeseries.csv has no column {n}")))
    };
    // Without its scenario.json (or with a damaged one) the report draws
    // with the default thresholds.
    let scenario: Scenario = read_typed(&dir.join("scenario.json")).unwrap_or_default();
    // The part after a mission-ending event is not drawn: the run ends
    // there (with "after_rupture": "cut" a rupture does not end it).
    let cut = scenario.after_rupture == tcs_core::scenario::AfterRupture::Cut;
    let t_all = col("t_s")?;
    check_series_times(t_all, Some(metrics.final_state.t_s).filter(|t| t.is_finite()), &path)?;
    let t_end = mission_end(&metrics, cut).unwrap_or(f64::INFINITY);
    let keep = t_all.iter().take_while(|t| **t <= t_end).count().max(1.min(t_all.len()));
    let t: Vec<f64> = t_all[..keep].to_vec();
    let x_range = match (t.first(), t.last()) {
        (Some(a), Some(b)) if b > a => Some((*a, if t_end.is_finite() { t_end.max(*a) } else { *b })),
        _ => None,
    };
    let series = |names: &[(&str, &str)]| -> Result<Vec<crate::plots::Series>> {
        names
            .iter()
            .map(|(c, label)| Ok((label.to_string(), t.iter().copied().zip(col(c)?.iter().copied()).collect())))
            .collect()
    };
    let th = thresholds(&scenario);
    let name = scenario.name.clone().unwrap_or_else(|| "simulation".to_string());
    let mut figs = Vec::new();
    let events = crate::plots::run_events(&metrics);
    let plot = |title: &str, y: &str, mut s: Vec<crate::plots::Series>, thr: Vec<(String, f64)>| {
        // A series that stays at zero lies under the others: its legend
        // entry says so.
        for (name, pts) in &mut s {
            if !pts.is_empty() && pts.iter().all(|p| p.1.abs() <= 1e-9) {
                name.push_str(", 0 throughout");
            }
        }
        // A threshold far from the data would flatten it: drawn only when
        // near, named in a note otherwise.
        let (thr, note) = near_thresholds(&s, thr);
        let angles = y == "Angle (deg)";
        Lines {
            title: title.into(),
            x_label: "Time (s)".into(),
            y_label: y.into(),
            series: s,
            thresholds: thr,
            x_range,
            events: events.clone(),
            note,
            break_jumps: angles.then_some(180.0),
            ..Default::default()
        }
    };
    figs.push(save(
        out,
        "tensions",
        "Tension of the tether and the four bridles (paper Figs. 3(a), 5(d), 8(b), 11(a)); dashed verticals: first time of each risk.",
        (1000, 480),
        &plot(
            "Tether and bridle tensions",
            "Tension (N)",
            series(&[
                ("tether_tension_n", "tether"),
                ("bridle1_tension_n", "bridle 1"),
                ("bridle2_tension_n", "bridle 2"),
                ("bridle3_tension_n", "bridle 3"),
                ("bridle4_tension_n", "bridle 4"),
            ])?,
            vec![(format!("rupture load {} N", crate::plots::num(th.rupture_n)), th.rupture_n)],
        ),
    )?);
    figs.push(save(
        out,
        "elongation",
        "Tether elongation Δl = l − l̃; below zero the tether is slack (paper Figs. 3(b), 5(c), 8(a)).",
        (1000, 400),
        &plot(
            "Tether elongation",
            "Elongation Δl (m)",
            series(&[("tether_elongation_m", "Δl")])?,
            vec![("natural length (Δl = 0)".into(), 0.0)],
        ),
    )?);
    figs.push(save(
        out,
        "swing",
        "In-plane (θ, unwrapped) and out-of-plane (φ) swing angles of the tether; spin at |θ| = 180°.",
        (1000, 400),
        &plot(
            "Swing angles",
            "Angle (deg)",
            series(&[("theta_deg", "θ in-plane"), ("phi_deg", "φ out-of-plane")])?,
            vec![(format!("spin ±{} deg", crate::plots::num(th.spin_deg)), th.spin_deg), (String::new(), -th.spin_deg)],
        ),
    )?);
    figs.push(save(
        out,
        "euler",
        "3-1-2 Euler angles of tug and target relative to H, with the tug's attitude-loss threshold (paper Figs. 3(c), 5(a), 8(c), 11(c)).",
        (1000, 480),
        &plot(
            "Euler angles",
            "Angle (deg)",
            series(&[
                ("tug_alpha_deg", "tug α (pitch)"),
                ("tug_beta_deg", "tug β (yaw)"),
                ("tug_gamma_deg", "tug γ (roll)"),
                ("target_alpha_deg", "target α"),
                ("target_beta_deg", "target β"),
                ("target_gamma_deg", "target γ"),
            ])?,
            vec![
                (format!("tug attitude loss ±{} deg", crate::plots::num(th.attitude_deg)), th.attitude_deg),
                (String::new(), -th.attitude_deg),
            ],
        ),
    )?);
    figs.push(save(
        out,
        "psi",
        "Angles between the tether and the spacecraft, eq. (2), with the intertwist threshold (paper Figs. 3(d), 5(b), 8(d), 11(d)).",
        (1000, 400),
        &plot(
            "Tether–spacecraft angles",
            "Angle (deg)",
            series(&[("psi1_deg", "ψ1 tether–tug"), ("psi2_deg", "ψ2 tether–target")])?,
            vec![(format!("intertwist {} deg", crate::plots::num(th.intertwist_deg)), th.intertwist_deg)],
        ),
    )?);
    figs.push(save(
        out,
        "distance",
        "Distance |d| between the centroids on the scale of its motion, with the safe distance D_safe when it is near (paper Figs. 11(b), 12, 13).",
        (1000, 400),
        &plot(
            "Centroid distance",
            "Distance |d| (m)",
            series(&[("distance_m", "|d|")])?,
            vec![(format!("D_safe {} m", crate::plots::num(th.collision_m)), th.collision_m)],
        ),
    )?);
    // By name (the order metrics.json lists them in).
    let by_name: BTreeMap<&str, Option<f64>> = metrics.risks.iter().map(|(r, t)| (r.name(), t)).collect();
    let rows: Vec<Vec<String>> = by_name
        .iter()
        .map(|(k, t)| vec![k.to_string(), t.filter(|t| t.is_finite()).map_or("—".into(), |t| format!("{t:.3} s"))])
        .collect();
    let mut summary = String::from("<h2>Risks (first time)</h2>\n");
    summary += &table(&["risk".into(), "first time".into()], &rows);
    let ext = [
        ("tether tension max (N)", metrics.tether_tension_max_n),
        ("steady tension (N)", metrics.steady_tension_n),
        ("distance min (m)", metrics.distance_min_m),
        ("ψ1 max (deg)", metrics.psi1_max_deg),
        ("θ max (deg)", metrics.theta_max_deg),
    ];
    let rows: Vec<Vec<String>> = ext
        .iter()
        .map(|(l, v)| vec![l.to_string(), if v.is_finite() { format!("{v:.4}") } else { "—".into() }])
        .collect();
    summary += "<h2>Extremes</h2>\n";
    summary += &table(&["metric".into(), "value".into()], &rows);
    Ok((format!("tcs simulation: {name}"), summary, figs))
}

/// The time at which a run's mission ended: its first collision, or its
/// first rupture unless ruptures cut the cable and the run goes on.
fn mission_end(metrics: &Metrics, cut: bool) -> Option<f64> {
    let risks: &[Risk] = if cut { &[Risk::Collision] } else { &[Risk::Collision, Risk::Rupture] };
    risks.iter().filter_map(|r| metrics.risks.get(*r)).filter(|t| t.is_finite()).reduce(f64::min)
}

/// The thresholds that lie near the data (within half its span beyond it),
/// and a note naming the others, so that a far threshold does not flatten
/// the curves.
fn near_thresholds(series: &[crate::plots::Series], thr: Vec<(String, f64)>) -> (Vec<(String, f64)>, String) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, pts) in series {
        for p in pts.iter().filter(|p| p.1.is_finite()) {
            lo = lo.min(p.1);
            hi = hi.max(p.1);
        }
    }
    if !lo.is_finite() {
        return (thr, String::new());
    }
    let span = (hi - lo).max(1e-9 * (1.0 + lo.abs()));
    let named = thr.iter().find(|t| !t.0.is_empty()).map(|t| t.0.clone()).unwrap_or_default();
    let side = if thr.iter().all(|t| t.1 < lo) { "below" } else { "above" };
    let mut near: Vec<(String, f64)> =
        thr.into_iter().filter(|t| t.1 >= lo - 0.5 * span && t.1 <= hi + 0.5 * span).collect();
    if near.is_empty() {
        return (
            near,
            if named.is_empty() { String::new() } else { format!("{named}: far {side} the data, not drawn") },
        );
    }
    // A pair (±x) keeps its name when only its unnamed half is near.
    if near[0].0.is_empty() {
        near[0].0 = named;
    }
    (near, String::new())
}

/// A time series is the whole run's: its times finite and increasing, and
/// its last row within one sample interval of the run's end (`final.t_s`
/// of metrics.json). A file cut at a line end (or holding the header
/// alone) had been drawn as if the run ended there.
fn check_series_times(t: &[f64], t_final: Option<f64>, path: &Path) -> Result<()> {
    let bad = |m: String| ReportError::bad(format!("{}: {m}: not a complete tcs timeseries", path.display()));
    if t.is_empty() {
        return Err(bad("no rows".into()));
    }
    if let Some(k) = (0..t.len()).find(|&k| !t[k].is_finite() || (k > 0 && t[k] <= t[k - 1])) {
        return Err(bad(format!("line {}: t_s = {} does not follow the row before", k + 2, tcs_core::Num(t[k]))));
    }
    if let (Some(tf), true) = (t_final, t.len() >= 2) {
        let (last, dt) = (t[t.len() - 1], t[1] - t[0]);
        if last < tf - dt * (1.0 + 1e-9) {
            return Err(bad(format!(
                "it ends at {} s, the run at {} s (metrics.json): cut short",
                tcs_core::Num(last),
                tcs_core::Num(tf)
            )));
        }
    }
    Ok(())
}

/// The columns of a timeseries.csv: the header of `tcs simulate`, every row
/// complete (a cut row means a truncated file), every value a number.
fn parse_timeseries<'a>(text: &'a str, path: &Path) -> Result<BTreeMap<&'a str, Vec<f64>>> {
    let bad = |line: usize, m: String| {
        ReportError::bad(format!("{}:{line}: {m}: not a complete tcs timeseries", path.display()))
    };
    if !text.ends_with('\n') {
        return Err(bad(text.lines().count(), "the last line is cut (no line end)".into()));
    }
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    if header.join(",") != tcs_campaign::outputs::series::COLUMNS.join(",") {
        return Err(bad(1, "not the header tcs writes".into()));
    }
    let mut cols: BTreeMap<&str, Vec<f64>> = header.iter().map(|h| (*h, Vec::new())).collect();
    for (i, l) in lines.enumerate() {
        if i as f64 >= MAX_SERIES_SAMPLES {
            return Err(bad(i + 2, format!("more than {MAX_SERIES_SAMPLES:.0} rows")));
        }
        let vals: Vec<&str> = l.split(',').collect();
        if vals.len() != header.len() {
            return Err(bad(i + 2, format!("{} values, the header has {}", vals.len(), header.len())));
        }
        for (h, v) in header.iter().zip(vals) {
            let x: f64 = v.parse().map_err(|_| bad(i + 2, format!("column {h}: `{v}` is not a number")))?;
            cols.get_mut(h).expect("header column").push(x);
        }
    }
    Ok(cols)
}

// ---------------------------------------------------------------- campaign

#[expect(
    clippy::too_many_lines,
    reason = "the campaign report's sections in page order: which figures a folder gets is one decision"
)]
fn campaign(dir: &Path, out: &Path) -> Result<(String, String, Vec<Figure>)> {
    let map: RiskMap = read_typed(&dir.join("risk_map.json"))?;
    {
        tcs_campaign::outputs::regress::check_map(&dir.display().to_string(), &map)
            .map_err(|e| ReportError::bad(format!("{e}: not a tcs output folder")))?;
        // Every file of the folder belongs to the risk map's campaign.
        let hash = map.campaign.hash.as_str();
        for file in ["summary.json", "manifest.json"] {
            let q = dir.join(file);
            if q.exists() {
                let h = if file == "summary.json" {
                    read_typed::<tcs_campaign::outputs::report::Summary>(&q)?.campaign.hash
                } else {
                    read_typed::<tcs_campaign::Manifest>(&q)?.campaign_hash
                };
                let h = h.as_str();
                if h != hash {
                    return Err(ReportError::bad(format!(
                        "{}: belongs to campaign {} but risk_map.json to {}: not one tcs output folder",
                        q.display(),
                        tcs_campaign::run::runner::short_hash(h),
                        tcs_campaign::run::runner::short_hash(hash)
                    )));
                }
            }
        }
    }
    let (camp, mut notes) = folder_campaign(dir, &map)?;
    // With variants, the figures of one design are the reference's: its
    // overrides (thresholds among them) apply.
    let reference = map.comparison.as_ref().map(|c| c.reference.clone());
    let base: Scenario = camp.as_ref().and_then(|c| c.variant_scenario(0)).unwrap_or_default();
    let th = thresholds(&base);
    let name = map.campaign.name.clone();
    let risks: Vec<String> = map.risk_names.clone();
    let mut all_risks = risks.clone();
    all_risks.push("any".into());
    let levels: &[ThrustLevel] = &map.thrust_levels;
    let counted: &[String] = &map.counted_risks;
    let mut figs = Vec::new();
    let (records, journal_note) = read_journal(dir, reference.as_deref(), levels)?;
    if let Some(c) = &camp {
        // Then every check resume and merge make: the report draws no line
        // they refuse (a run of another seed, one whose draws or values
        // are not its campaign's, two results for one run).
        tcs_campaign::run::runner::check_journal(c, &dir.join("runs.jsonl")).map_err(|e| match e {
            tcs_campaign::RunnerError::Io { .. } => ReportError::io(e.to_string()),
            e => ReportError::bad(format!("{e}: not a tcs output folder")),
        })?;
    }
    let mut drill = Drill::default();
    for r in &records {
        drill.add(r, &risks);
    }
    let specs = margin_specs(&th);
    let grid_fields: Vec<String> = camp
        .as_ref()
        .filter(|c| c.file.sampler == tcs_campaign::design::spec::SamplerKind::Grid)
        .map(|c| c.dims.iter().map(|d| d.path.clone()).collect())
        .unwrap_or_default();
    let is_grid = camp.as_ref().is_some_and(|c| c.file.sampler == tcs_campaign::design::spec::SamplerKind::Grid);
    // P(risk) against thrust (not of a grid: the share of a grid's points
    // with a risk is not a probability).
    if !levels.is_empty() && !is_grid {
        figs.insert(0, prisk_figure(out, levels, counted)?);
    }
    // With variants: P(risk) per variant and thrust, right after it.
    let variants: &[VariantLevels] = map.variants.as_deref().unwrap_or_default();
    if !variants.is_empty() {
        let mut shown: Vec<String> = vec!["any".into()];
        shown.extend(
            counted
                .iter()
                .filter(|r| variants.iter().any(|v| v.thrust_levels.iter().any(|l| count_of(&l.risks, r) > 0)))
                .cloned(),
        );
        let at = figs.len().min(1);
        for (k, r) in shown.iter().enumerate() {
            figs.insert(at + k, variant_figure(out, variants, r)?);
        }
    }
    if grid_fields.len() == 1 && !records.is_empty() {
        for l in levels {
            figs.push(sweep_figure(out, &records, Some(l.thrust_n), &grid_fields[0], &specs)?);
        }
    } else if is_grid && grid_fields.is_empty() && levels.len() > 1 && !records.is_empty() {
        figs.push(sweep_figure(out, &records, None, "thrust_n", &specs)?);
    } else if grid_fields.len() == 2 && !records.is_empty() {
        for l in levels {
            for spec in specs.iter().filter(|s| counted.iter().any(|c| c == s.risk)) {
                if let Some(fig) = grid_heatmap(out, &records, l.thrust_n, &grid_fields, spec)? {
                    figs.push(fig);
                }
            }
        }
    } else if map.axes.len() == 2 {
        for l in levels {
            for r in &all_risks {
                if r != "any" && count_of(&l.risks, r) == 0 {
                    continue;
                }
                figs.push(cell_heatmap(out, &map.axes, l, r)?);
            }
        }
    } else if map.axes.len() == 1 {
        for l in levels {
            figs.push(binned_figure(out, &map.axes[0], l, &all_risks)?);
        }
    }
    // Margin distributions: empirical CDFs per thrust level (not of a grid:
    // its runs are not a sample of anything).
    if !records.is_empty() && !is_grid {
        for spec in &specs {
            if let Some(fig) = cdf_figure(out, &records, levels, spec)? {
                figs.push(fig);
            }
        }
    }
    // The runs to look at, rerun with their time series and overlaid.
    if let Some(c) = &camp {
        match overlay_figure(out, c, &drill, &th, &records)? {
            Overlay::Drawn(fig) => figs.push(fig),
            Overlay::Left(note) => notes = note,
        }
    }
    let mut summary =
        format!("<h2>Risk probabilities (95% Wilson interval)</h2>\n{}", level_table(levels, variants, &all_risks));
    if let (Some(r), Some(c)) = (&reference, &map.comparison) {
        summary += &comparison_html(c);
        let _ = writeln!(
            summary,
            "<p>The margin distributions and the runs to look at are those of the reference variant, {}.</p>",
            esc(r)
        );
    }
    summary += &drill.html(dir, figs.iter().any(|f| f.name == "runs_to_look_at"));
    for n in [&journal_note, &notes] {
        if !n.is_empty() {
            let _ = writeln!(summary, "<p>{}</p>", esc(n));
        }
    }
    Ok((format!("tcs campaign: {name}"), summary, figs))
}

/// The campaign of the folder (the runner's copy, `campaign.json`): what
/// was swept, the thresholds, and what the overlay reruns. Missing: none,
/// and a note saying what that leaves out; damaged, or of another
/// campaign than the risk map: an error naming the file.
fn folder_campaign(dir: &Path, map: &RiskMap) -> Result<(Option<tcs_campaign::Campaign>, String)> {
    let copy = dir.join(tcs_campaign::run::runner::CAMPAIGN_COPY);
    if fsio::open_own(&copy).is_ok_and(|f| f.is_none()) {
        let note = format!(
            "{}: missing: the runs to look at are not overlaid (they are rerun from the campaign).",
            copy.display()
        );
        return Ok((None, note));
    }
    let c = match tcs_campaign::outputs::table::folder_campaign(dir) {
        Ok(c) => c,
        Err(tcs_campaign::outputs::table::TableError::Bad(m)) => {
            return Err(ReportError::bad(format!("{m}: not a tcs output folder")))
        }
        Err(e) => return Err(ReportError::io(e.to_string())),
    };
    if c.hash != map.campaign.hash {
        return Err(ReportError::bad(format!(
            "{}: belongs to another campaign than risk_map.json: not one tcs output folder",
            copy.display()
        )));
    }
    Ok((Some(c), String::new()))
}

/// The journal, read once: the records with margins (of the reference
/// variant when there are variants), each line checked as every reader of
/// the journal checks it (its seal, its syntax, its own logic; as in the
/// runner's `read_journal`, the first line of an index wins and a line
/// cut off at the end is a torn write). A missing journal leaves the CDFs
/// and the runs to look at out (the note says so); an unreadable one, or
/// a damaged line, is an error naming it.
fn read_journal(dir: &Path, reference: Option<&str>, levels: &[ThrustLevel]) -> Result<(Vec<RunRecord>, String)> {
    let journal = dir.join("runs.jsonl");
    let mut records: Vec<RunRecord> = Vec::new();
    let Some(mut lines) = fsio::JournalLines::open(&journal)? else {
        let note = format!(
            "{}: missing: no margin distributions and no runs to look at (they come from the journal).",
            journal.display()
        );
        return Ok((records, note));
    };
    let mut seen = std::collections::BTreeSet::new();
    // The records are held in memory: as many as the journal's first
    // MAX_OUTPUT_READ_BYTES make.
    let mut read = 0u64;
    while let Some(line) = lines.next_line()? {
        let no = line.no;
        read += line.bytes.len() as u64;
        if read > MAX_OUTPUT_READ_BYTES {
            return Err(ReportError::bad(format!(
                "{}: larger than the limit of {MAX_OUTPUT_READ_BYTES} bytes",
                journal.display()
            )));
        }
        if line.is_blank() {
            continue;
        }
        let complete = line.complete;
        let text = if complete { std::str::from_utf8(line.bytes).ok() } else { None };
        // The message names file:line itself (built only on a failure).
        // (The object without its seal, when it has one: `check` is no
        // member of a record.)
        let parsed = text.map(|t| {
            let object = tcs_io::seal::split(t.as_bytes()).ok().and_then(|(o, _)| String::from_utf8(o).ok());
            // A line whose seal is not its last member: read without it, so
            // that its first wrong field is named (the seal's error then
            // comes from from_line).
            let unsealed = || {
                let at = t.find(",\"check\":\"")?;
                let end = at + t[at + 10..].find('"')? + 11;
                Some(format!("{}{}", &t[..at], &t[end..]))
            };
            let text = object.or_else(unsealed);
            tcs_io::json::parse::<RunRecord>(text.as_deref().unwrap_or(t), "")
        });
        let r = match parsed {
            Some(Ok(_)) => {
                // Its seal and its own logic too: an edited line is
                // refused, as by every reader of the journal.
                RunRecord::from_line(line.bytes)
                    .map_err(|e| ReportError::bad(format!("{}:{no}: not a run record: {e}", journal.display())))?
            }
            _ if !complete || lines.rest_is_blank()? => break, // a torn last write
            Some(Err(e)) => {
                let field = if e.field.is_empty() { String::new() } else { format!(" (field `{}`)", e.field) };
                let at = journal.display();
                return Err(ReportError::bad(format!("{at}:{no}: not a run record{field}: {}", e.message)));
            }
            None => return Err(ReportError::bad(format!("{}:{no}: not a run record", journal.display()))),
        };
        if !seen.insert(r.index) {
            continue;
        }
        // With variants: the reference's runs (the other figures are of
        // one design at a time).
        if reference.is_some_and(|v| r.variant.as_deref() != Some(v)) {
            continue;
        }
        if r.margins.is_some() && r.thrust_n.is_finite() {
            records.push(r);
        }
    }
    let counted: u64 = levels.iter().map(|l| l.n).sum();
    let mut note = String::new();
    if (records.len() as u64) < counted {
        note = format!(
            "{} holds {} of the {counted} runs with margins that risk_map.json counts: the margin \
             distributions and the runs to look at cover those {}.",
            journal.display(),
            records.len(),
            records.len()
        );
    }
    Ok((records, note))
}

/// P(risk) per risk-map cell of a two-axis map at one thrust level.
fn cell_heatmap(
    out: &Path,
    axes: &[tcs_campaign::outputs::report::AxisOut],
    l: &ThrustLevel,
    r: &str,
) -> Result<Figure> {
    let f = l.thrust_n;
    let (xe, ye) = (&axes[0].edges, &axes[1].edges);
    let mut values = vec![vec![(None, String::new()); ye.len() - 1]; xe.len() - 1];
    for c in &l.cells {
        let (ix, iy) = (c.index.first().copied().unwrap_or(0), c.index.get(1).copied().unwrap_or(0));
        let k = count_of(&c.risks, r);
        let p = stat(&c.risks, r).and_then(|s| s.probability).filter(|p| p.is_finite());
        values[ix][iy] = (p, if c.n > 0 { format!("{k}/{}", c.n) } else { "—".into() });
    }
    let stem = format!("heatmap_{r}_{}", thrust_stem(f));
    save(
        out,
        &stem,
        &format!(
            "P({}) per risk-map cell at F = {} N: colour = probability, label = runs with the risk / runs in the cell.",
            r.replace('_', " "),
            sig3(f)
        ),
        (900, 620),
        &Heat {
            title: format!("P({}), F = {} N", r.replace('_', " "), sig3(f)),
            x_label: field_label(&axes[0].field),
            y_label: field_label(&axes[1].field),
            x_edges: xe.clone(),
            y_edges: ye.clone(),
            values,
            scale: Scale::Probability,
            risk: vec![],
        },
    )
}

/// Each risk's probability per bin of a one-axis risk map at one thrust
/// level, with 95% Wilson intervals.
fn binned_figure(
    out: &Path,
    axis: &tcs_campaign::outputs::report::AxisOut,
    l: &ThrustLevel,
    all_risks: &[String],
) -> Result<Figure> {
    let f = l.thrust_n;
    let edges = &axis.edges;
    let mut series = Vec::new();
    let mut bands = Vec::new();
    let shown: Vec<&String> = all_risks.iter().filter(|r| *r == "any" || count_of(&l.risks, r) > 0).collect();
    let span = edges.last().copied().unwrap_or(1.0) - edges.first().copied().unwrap_or(0.0);
    let k = shown.len() as f64;
    for (ri, r) in shown.iter().enumerate() {
        // Side by side (0.8% of the axis apart), as in prisk_thrust.
        let dx = (ri as f64 - 0.5 * (k - 1.0)) * 0.008 * span;
        let mut pts = Vec::new();
        let mut band = Vec::new();
        for c in &l.cells {
            let i = c.index.first().copied().unwrap_or(0);
            let x = 0.5 * (edges[i] + edges[i + 1]) + dx;
            if let Some(RiskStat { probability: Some(p), wilson95: Some(w), .. }) = stat(&c.risks, r) {
                if p.is_finite() {
                    pts.push((x, *p));
                    band.push((x, finite_or(w[0], 0.0), finite_or(w[1], 1.0)));
                }
            }
        }
        bands.push((series.len(), band));
        series.push((if *r == "any" { "any counted risk".to_string() } else { r.replace('_', " ") }, pts));
    }
    let mut styles = vec![Style::default(); series.len()];
    if let Some(s) = styles.last_mut() {
        s.color = Some(plotters::style::RGBColor(0, 0, 0));
    }
    save(
        out,
        &format!("binned_{}", thrust_stem(f)),
        &format!("Risk probability per risk-map bin at F = {} N, with 95% Wilson intervals (the risks side by side, 0.8% of the axis apart, around each bin's centre).", sig3(f)),
        (1000, 520),
        &Lines {
            title: format!("Risk probability per bin, F = {} N", sig3(f)),
            x_label: field_label(&axis.field),
            y_label: "Probability".into(),
            series,
            styles,
            bands,
            whiskers: true,
            markers: true,
            y_range: Some((-0.02, 1.02)),
            ..Default::default()
        },
    )
}

/// `x`, or `default` where it is not finite (what a JSON file holds as
/// null).
fn finite_or(x: f64, default: f64) -> f64 {
    if x.is_finite() {
        x
    } else {
        default
    }
}

/// The risk probabilities table: per thrust level (and variant), runs,
/// failed runs, and each risk's probability with its Wilson interval.
fn level_table(levels: &[ThrustLevel], variants: &[VariantLevels], all_risks: &[String]) -> String {
    let mut header = vec!["thrust (N)".to_string(), "n".into(), "failed".into()];
    header.extend(all_risks.iter().cloned());
    // (variant name or "", level) in table order: every variant's levels.
    let table_levels: Vec<(&str, &ThrustLevel)> = if variants.is_empty() {
        levels.iter().map(|l| ("", l)).collect()
    } else {
        header.insert(0, "variant".into());
        variants.iter().flat_map(|v| v.thrust_levels.iter().map(move |l| (v.name.as_str(), l))).collect()
    };
    let rows: Vec<Vec<String>> = table_levels
        .iter()
        .map(|(variant, l)| {
            let mut r = if variants.is_empty() { Vec::new() } else { vec![variant.to_string()] };
            r.extend([
                json_num(l.thrust_n),
                l.n.to_string(),
                (l.numerical_failures.saturating_add(l.invalid_samples)).to_string(),
            ]);
            for k in all_risks {
                r.push(match stat(&l.risks, k) {
                    Some(RiskStat { probability: Some(p), wilson95: Some(w), .. }) if p.is_finite() => format!(
                        "{:.1}% [{:.1}–{:.1}]",
                        100.0 * p,
                        100.0 * finite_or(w[0], 0.0),
                        100.0 * finite_or(w[1], 1.0)
                    ),
                    _ => "—".into(),
                });
            }
            r
        })
        .collect();
    table(&header, &rows)
}

/// The runs to look at first, per thrust level: the worst run of each
/// deciding margin and the first runs of each risk (earliest first time).
#[derive(Default)]
struct Drill {
    /// thrust → margin → (value, index, values).
    worst: BTreeMap<u64, BTreeMap<&'static str, RunRef>>,
    /// thrust → risk → [(first time, index, values)], earliest 3.
    first: BTreeMap<u64, BTreeMap<String, Vec<RunRef>>>,
}

/// (a value, the run's index, its applied values as text).
type RunRef = (f64, u64, String);

/// Deciding margins, and whether larger is worse.
const DRILL_MARGINS: [(Margin, bool); 7] = [
    (Margin::DistanceMin, false),
    (Margin::TetherTensionMax, true),
    (Margin::Psi1Max, true),
    (Margin::TugEulerMaxAbs, true),
    (Margin::ThetaMaxAbs, true),
    (Margin::TetherSlackSeverity, true),
    (Margin::BridleSlackSeverity, true),
];

impl Drill {
    fn add(&mut self, r: &RunRecord, risks: &[String]) {
        let (idx, f) = (r.index, r.thrust_n);
        let Some(margins) = &r.margins else { return };
        let values: Vec<String> = r
            .values
            .iter()
            .filter(|(_, v)| v.is_finite())
            .map(|(k, v)| format!("{} = {}", short_path(k), sig3(*v)))
            .collect();
        let values = values.join(", ");
        let key = f.to_bits();
        let w = self.worst.entry(key).or_default();
        for (m, larger_worse) in DRILL_MARGINS {
            let x = m.of(margins);
            if !x.is_finite() {
                continue;
            }
            let e = w.entry(m.name()).or_insert((x, idx, values.clone()));
            let worse = if larger_worse { x > e.0 } else { x < e.0 };
            if worse || (x == e.0 && idx < e.1) {
                *e = (x, idx, values.clone());
            }
        }
        let fr = self.first.entry(key).or_default();
        for risk in risks {
            let Some(t) = risk_time(&r.risks, risk) else { continue };
            let v = fr.entry(risk.clone()).or_default();
            v.push((t, idx, values.clone()));
            v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            v.truncate(3);
        }
    }

    /// The thrust level with the most runs that show a risk first (ties:
    /// the lowest thrust), and its runs to look at, each once with why it
    /// is listed: the first runs of each risk, then the worst of each
    /// margin; at most [`OVERLAY_MAX_RUNS`].
    fn overlay_runs(&self) -> Option<(f64, Vec<(u64, String)>)> {
        let count = |k: &u64| {
            let mut v: Vec<u64> =
                self.first.get(k).into_iter().flatten().flat_map(|(_, r)| r.iter().map(|x| x.1)).collect();
            v.sort_unstable();
            v.dedup();
            v.len()
        };
        let mut keys: Vec<u64> = self.worst.keys().copied().collect();
        keys.sort_by(|a, b| count(b).cmp(&count(a)).then(f64::from_bits(*a).total_cmp(&f64::from_bits(*b))));
        let key = *keys.first()?;
        let mut runs: Vec<(u64, String)> = Vec::new();
        let mut push = |i: u64, why: String| {
            if runs.len() < OVERLAY_MAX_RUNS && !runs.iter().any(|r| r.0 == i) {
                runs.push((i, why));
            }
        };
        for (risk, rs) in self.first.get(&key).into_iter().flatten() {
            for (t, i, _) in rs {
                push(*i, format!("{} at {} s", risk.replace('_', " "), sig3(*t)));
            }
        }
        for (m, larger) in DRILL_MARGINS {
            if let Some((x, i, _)) = self.worst.get(&key).and_then(|w| w.get(m.name())) {
                let m = m.name();
                push(*i, format!("{} {m} {}", if larger { "largest" } else { "smallest" }, sig3(*x)));
            }
        }
        Some((f64::from_bits(key), runs))
    }

    fn html(&self, dir: &Path, overlay: bool) -> String {
        if self.worst.is_empty() {
            return String::new();
        }
        let overlaid = if overlay {
            format!(" The figure \"Runs to look at\" below overlays the time histories of those of one thrust level (at most {OVERLAY_MAX_RUNS}).")
        } else {
            String::new()
        };
        let mut h = format!(
            "<h2>Runs to look at</h2>\n<p>Per thrust level, the worst run of each deciding margin and the first runs of each risk (earliest first time). Rerun any of them, with its time series and scenario file, by the command given.{overlaid}</p>\n",
        );
        let cmd = |i: u64| format!("tcs campaign rerun {} --index {i} --plot", dir.display());
        for (key, w) in &self.worst {
            let f = f64::from_bits(*key);
            let _ = writeln!(h, "<h3>F = {} N</h3>", sig3(f));
            let header: Vec<String> = ["what", "value", "run", "applied values", "rerun"].map(String::from).to_vec();
            let mut rows: Vec<Vec<String>> = DRILL_MARGINS
                .iter()
                .filter_map(|(m, larger)| {
                    let (x, i, v) = w.get(m.name())?;
                    Some(vec![
                        format!("{} {}", if *larger { "largest" } else { "smallest" }, m.name()),
                        sig3(*x),
                        i.to_string(),
                        v.clone(),
                        cmd(*i),
                    ])
                })
                .collect();
            for (risk, runs) in self.first.get(key).into_iter().flatten() {
                for (t, i, v) in runs {
                    rows.push(vec![
                        format!("first {risk}"),
                        format!("t = {} s", sig3(*t)),
                        i.to_string(),
                        v.clone(),
                        cmd(*i),
                    ]);
                }
            }
            h += &table(&header, &rows);
        }
        h
    }
}

// ---------------------------------------------------------------- envelope

#[expect(clippy::too_many_lines, reason = "the envelope report's figures in page order")]
fn envelope(dir: &Path, out: &Path) -> Result<(String, String, Vec<Figure>)> {
    let typed: tcs_campaign::studies::envelope::EnvelopeReport = read_typed(&dir.join("envelope.json"))?;
    let name = typed.name.clone();
    let has_axes = !typed.axes.is_empty();
    let mut figs = Vec::new();
    // Critical magnitude against thrust, per deviation axis and risk.
    let mut axis_names: Vec<&str> = Vec::new();
    for a in &typed.axes {
        if !axis_names.contains(&a.name.as_str()) {
            axis_names.push(&a.name);
        }
    }
    for (ai, an) in axis_names.iter().enumerate() {
        let rows: Vec<&tcs_campaign::studies::envelope::AxisResult> =
            typed.axes.iter().filter(|a| a.name == *an).collect();
        let first = rows[0];
        let mut names: Vec<String> = first.per_risk.keys().cloned().collect();
        names.push("any".into());
        let mut series = Vec::new();
        let mut safe = Vec::new();
        let thrusts = rows.len();
        for r in &names {
            let mut missing = Vec::new();
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .filter_map(|a| {
                    let b = if r == "any" { Some(&a.any) } else { a.per_risk.get(r) }?;
                    if b.critical.is_none() {
                        missing.push(sig3(a.thrust_n));
                    }
                    Some((a.thrust_n, b.critical?))
                })
                .collect();
            let label = if r == "any" { "any counted risk".to_string() } else { r.replace('_', " ") };
            if !missing.is_empty() {
                let at = if missing.len() == thrusts { String::new() } else { format!(" at {} N", missing.join(", ")) };
                safe.push(format!("{label}{at}"));
            }
            // A risk never seen has no legend entry (the note names it).
            series.push((if pts.is_empty() { String::new() } else { label }, pts));
        }
        // "any" drawn first, under the risks it is the minimum of.
        let mut styles: Vec<Style> = (0..series.len())
            .map(|i| Style {
                color: Some(crate::plots::PALETTE[i % crate::plots::PALETTE.len()]),
                ..Default::default()
            })
            .collect();
        if let (Some(any), Some(st)) = (series.pop(), styles.last_mut()) {
            st.color = Some(plotters::style::RGBColor(0, 0, 0));
            series.insert(0, any);
            styles.rotate_right(1);
        }
        let (f0, f1) = min_max(typed.thrust_n.iter().copied());
        let pad = if f1 > f0 { 0.06 * (f1 - f0) } else { 0.5 * (1.0 + f0.abs()) };
        let words = strip_unit(&field_label(&first.field));
        let dir_word = if first.direction < 0.0 { ", negative direction" } else { "" };
        let end = first.range[1];
        let note = if safe.is_empty() {
            String::new()
        } else {
            format!("No risk up to {} {}: {}.", sig3(end), first.unit, safe.join("; "))
        };
        figs.push(save(
            out,
            &format!("critical_{ai}"),
            &format!(
                "Critical magnitude of the deviation \"{an}\" ({}{dir_word}) against thrust: the smallest magnitude at which each risk occurred (a risk absent up to the range's end has no point).",
                words.to_lowercase()
            ),
            (1000, 480),
            &Lines {
                title: format!("Critical deviation against thrust: {an}"),
                x_label: "Thrust F (N)".into(),
                y_label: format!("Critical magnitude ({})", first.unit),
                series,
                styles,
                markers: true,
                thresholds: vec![(format!("end of the scanned range, {} {}", sig3(end), first.unit), end)],
                y_range: Some((0.0, 1.06 * end)),
                x_range: f0.is_finite().then_some((f0 - pad, f1 + pad)),
                note,
                ..Default::default()
            },
        )?);
    }
    let mut plane_names: Vec<&str> = Vec::new();
    for p in &typed.planes {
        if !plane_names.contains(&p.name.as_str()) {
            plane_names.push(&p.name);
        }
    }
    for (pi, pn) in plane_names.iter().enumerate() {
        let mut series = Vec::new();
        let mut regions = Vec::new();
        let (mut xl, mut yl) = (String::new(), String::new());
        for p in typed.planes.iter().filter(|p| p.name == *pn) {
            xl = field_label(&p.x_field);
            yl = field_label(&p.y_field);
            let pts: Vec<(f64, f64)> = p.polyline.iter().map(|q| (q[0], q[1])).collect();
            if let Some(poly) = unsafe_region(&p.rays) {
                regions.push((
                    if regions.is_empty() { "unsafe (a counted risk)".to_string() } else { String::new() },
                    poly,
                ));
            }
            series.push((
                format!("F = {} N{}", sig3(p.thrust_n), if pts.is_empty() { " (safe on every ray)" } else { "" }),
                pts,
            ));
        }
        figs.push(save(
            out,
            &format!("plane_{pi}"),
            &format!("Safe-envelope boundary of the plane \"{pn}\", per thrust level: no counted risk between the origin and the boundary; shaded, the unsafe part of the scanned region (darker where unsafe at more thrust levels)."),
            (900, 620),
            &Lines {
                title: format!("Envelope boundary: {pn}"),
                x_label: xl,
                y_label: yl,
                series,
                markers: true,
                regions,
                ..Default::default()
            },
        )?);
    }
    // The probabilistic envelope: the 95% upper bound of P against the
    // dispersion scale, with the target.
    if !typed.probabilistic.is_empty() {
        let target = typed.probabilistic[0].target;
        let series = typed
            .probabilistic
            .iter()
            .map(|p| (format!("F = {} N", sig3(p.thrust_n)), p.scales.iter().map(|s| (s.scale, s.upper95)).collect()))
            .collect();
        figs.push(save(
            out,
            "probabilistic",
            "Probabilistic envelope: the one-sided 95% Clopper–Pearson upper bound on P(counted risk) against the scale of the dispersions (1 = as written), per thrust level; the dashed line is the target the bound must stay below.",
            (1000, 480),
            &Lines {
                title: "Upper bound on P(risk) against dispersion scale".into(),
                x_label: "Dispersion scale (1 = as written)".into(),
                y_label: "95% upper bound on P(counted risk)".into(),
                series,
                thresholds: vec![(format!("target P = {}", sig3(target)), target)],
                markers: true,
                ..Default::default()
            },
        )?);
    }
    let has_prob = !typed.probabilistic.is_empty();
    if !has_axes && plane_names.is_empty() && !has_prob {
        return Err(ReportError::bad(format!(
            "{}: envelope.json has no axes, planes or probabilistic results: not a tcs output folder",
            dir.display()
        )));
    }
    // Every table of envelope.md.
    let mut summary = String::new();
    for t in tcs_campaign::studies::envelope::tables(&typed) {
        let _ = write!(summary, "<h2>{}</h2>\n<p>{}</p>\n{}", esc(&t.title), esc(&t.note), table(&t.header, &t.rows));
    }
    Ok((format!("tcs envelope: {name}"), summary, figs))
}

// ---------------------------------------------------------------- studies

/// A number with 3 significant digits, in scientific notation when small.
fn sig3(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else if (1e-2..1e4).contains(&x.abs()) {
        format!("{:.3}", x).trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{x:.2e}")
    }
}

fn rare(dir: &Path, out: &Path) -> Result<(String, String, Vec<Figure>)> {
    let r: tcs_campaign::studies::study::RareReport = read_typed(&dir.join("rare.json"))?;
    let mut summary = String::new();
    let _ = writeln!(
        summary,
        "<p>P({}) by {} over {} dispersed inputs (risks: {}). Brute force: the runs plain Monte Carlo would need for the same coefficient of variation, (1 − p)/(p·CoV²).</p>",
        esc(&r.risk),
        if r.method == tcs_campaign::studies::study::RareMethod::SubsetSimulation { "subset simulation" } else { "importance sampling" },
        r.inputs.len(),
        esc(&r.risks.join(", "))
    );
    let header: Vec<String> = [
        "F (N)",
        "P",
        "CoV",
        "95% interval",
        "β = −Φ⁻¹(P)",
        "runs",
        "brute force, same CoV",
        "converged",
        "FORM Φ(−β)",
    ]
    .map(String::from)
    .to_vec();
    let rows: Vec<Vec<String>> = r
        .results
        .iter()
        .map(|x| {
            vec![
                sig3(x.thrust_n),
                sig3(x.probability),
                x.cov.map_or("—".into(), |c| format!("{c:.2}")),
                format!("[{}, {}]", x.ci95[0].map_or("—".into(), sig3), x.ci95[1].map_or("—".into(), sig3)),
                x.reliability_index.map_or("—".into(), |b| format!("{b:.2}")),
                x.runs.to_string(),
                x.brute_force_runs_same_cov.map_or("—".into(), |b| format!("{b:.0}")),
                if x.stalled {
                    "no: stalled, P ≤ the last level's probability".into()
                } else if x.converged {
                    "yes".into()
                } else {
                    "no".into()
                },
                match (x.form_probability, x.beta) {
                    (Some(p), Some(b)) => format!("{} (β = {b:.2})", sig3(p)),
                    _ => "—".into(),
                },
            ]
        })
        .collect();
    summary += &table(&header, &rows);
    let warnings: Vec<String> =
        r.results.iter().flat_map(|x| x.warnings.iter().map(move |w| format!("{} N: {w}", sig3(x.thrust_n)))).collect();
    if !warnings.is_empty() {
        summary += "<p><strong>Warnings</strong> (read before the estimates):</p>\n<ul>\n";
        for w in &warnings {
            let _ = writeln!(summary, "<li>{}</li>", esc(w));
        }
        summary += "</ul>\n";
    }
    let mut figs = Vec::new();
    // Subset simulation's levels: each threshold b_i of the performance
    // against log10 of the probability reached, ending at 0 (failure).
    let series: Vec<(String, Vec<(f64, f64)>)> = r
        .results
        .iter()
        .filter_map(|x| {
            let levels = x.levels.as_ref()?;
            let mut p = 1.0;
            // A level reached with probability 0 (no sample failed) has no
            // place on a log axis: it is left out (the caption says so),
            // not drawn at a floor of 1e-300.
            let pts = levels
                .iter()
                .map(|l| {
                    p *= l.conditional_probability;
                    (p, l.threshold)
                })
                .filter(|(p, t)| *p > 0.0 && p.is_finite() && t.is_finite())
                .map(|(p, t)| (p.log10(), t))
                .collect();
            Some((format!("F = {} N", sig3(x.thrust_n)), pts))
        })
        .collect();
    if !series.is_empty() {
        figs.push(save(
            out,
            "rare_levels",
            "Subset simulation's levels: the performance threshold of each level against the probability of reaching it (log10); the last point is the failure level (performance 0) at the estimated probability, left out where no sample failed (P = 0).",
            (900, 560),
            &Lines {
                title: format!("Levels towards P({})", r.risk),
                x_label: "Probability of reaching the level (log10)".into(),
                y_label: "Performance threshold (threshold units)".into(),
                series,
                thresholds: vec![("failure (performance 0)".into(), 0.0)],
                markers: true,
                ..Default::default()
            },
        )?);
    }
    Ok((format!("tcs rare: {}", r.study), summary, figs))
}

fn sensitivity(dir: &Path, out: &Path) -> Result<(String, String, Vec<Figure>)> {
    let r: tcs_campaign::studies::study::SensitivityReport = read_typed(&dir.join("sensitivity.json"))?;
    let short = |p: &str| short_path(p).to_string();
    let mut summary = String::new();
    let _ = writeln!(
        summary,
        "<p>First-order (S) and total (S<sub>T</sub>) Sobol' indices{} from N = {} base points ({} runs per thrust level), 95% bootstrap intervals over {} resamples. S is the share of an output's variance that an input explains alone, S<sub>T</sub> with all its interactions.</p>",
        if r.transform == tcs_campaign::studies::study::OutputTransform::Rank { " of each output's ranks" } else { "" },
        r.samples,
        r.results.first().map_or(0, |x| x.runs),
        r.bootstrap
    );
    let mut figs = Vec::new();
    for (li, l) in r.results.iter().enumerate() {
        let _ = writeln!(summary, "<h2>F = {} N</h2>", sig3(l.thrust_n));
        let mut header = vec!["output".to_string()];
        header.extend(r.inputs.iter().map(|p| format!("{} S_T (S)", short(p))));
        let rows: Vec<Vec<String>> = l
            .outputs
            .iter()
            .filter(|o| !o.output.starts_with("risk.") || o.note.is_none())
            .map(|o| {
                let mut row = vec![o.output.clone()];
                for p in &r.inputs {
                    row.push(match (o.total.get(p), o.first.get(p)) {
                        (Some(t), Some(f)) => format!("{:.2} ({:.2})", t, f),
                        _ => o.note.clone().map_or("—".into(), |_| "constant".into()),
                    });
                }
                row
            })
            .collect();
        summary += &table(&header, &rows);
        // What to read before the indices (heavy tails, drift, noise).
        let warned: Vec<String> = l
            .outputs
            .iter()
            .flat_map(|o| {
                o.warnings.iter().map(move |w| format!("<li><code>{}</code>: {}</li>", esc(&o.output), esc(w)))
            })
            .collect();
        if !warned.is_empty() {
            let _ = writeln!(
                summary,
                "<p><strong>Warnings</strong> (read before the indices):</p><ul>{}</ul>",
                warned.join("")
            );
        }
        for name in ["performance.any", "distance_min_m"] {
            let Some(o) = l.outputs.iter().find(|o| o.output == name) else { continue };
            if o.note.is_some() {
                continue;
            }
            let nan = [f64::NAN, f64::NAN];
            let rows = r
                .inputs
                .iter()
                .map(|p| {
                    (
                        strip_unit(&field_label(p)),
                        o.first[p],
                        o.total[p],
                        o.first_ci95.get(p).copied().unwrap_or(nan),
                        o.total_ci95.get(p).copied().unwrap_or(nan),
                    )
                })
                .collect();
            let what =
                if name == "performance.any" { "the performance of any counted risk" } else { "the minimum distance" };
            figs.push(save(
                out,
                &format!("tornado_{li}_{}", name.replace('.', "_")),
                &format!(
                    "What drives {what} at {} N: total Sobol' index (wide bar) and first-order index (narrow bar) of each input, with 95% bootstrap intervals; inputs by total index.",
                    sig3(l.thrust_n)
                ),
                (900, 150 + 44 * r.inputs.len() as u32),
                &Tornado {
                    title: format!(
                        "{} at F = {} N",
                        if name == "distance_min_m" { "Minimum centroid distance" } else { "Performance of any counted risk" },
                        sig3(l.thrust_n)
                    ),
                    x_label: "Sobol' index".into(),
                    rows,
                },
            )?);
        }
    }
    Ok((format!("tcs sensitivity: {}", r.study), summary, figs))
}

/// A field path in words, with its unit: "Relative velocity along the
/// tether, y (m/s)".
pub fn field_label(path: &str) -> String {
    let p = path.strip_prefix("deviation.").unwrap_or(path);
    let (base, comp) = match p.split_once('.') {
        Some((b, c)) => (b, Some(c)),
        None => match p.split_once('[') {
            Some((b, c)) => (
                b,
                Some(match c.trim_end_matches(']') {
                    "0" => "x",
                    "1" => "y",
                    "2" => "z",
                    _ => "?",
                }),
            ),
            None => (p, None),
        },
    };
    let euler = |c: Option<&str>| match c {
        Some("x") => "α (pitch)",
        Some("y") => "β (yaw)",
        Some("z") => "γ (roll)",
        _ => "",
    };
    match (base, comp) {
        ("rel_velocity_m_s", Some("x")) => "Relative velocity, radial x (m/s)".into(),
        ("rel_velocity_m_s", Some("y")) => "Relative velocity along the tether, y (m/s)".into(),
        ("rel_velocity_m_s", Some("z")) => "Relative velocity, out of plane z (m/s)".into(),
        ("target_rate_deg_s", Some(c)) => format!("Target angular rate about {c} (deg/s)"),
        ("tug_rate_deg_s", Some(c)) => format!("Tug angular rate about {c} (deg/s)"),
        ("target_euler_deg", c) => format!("Initial target Euler angle {} (deg)", euler(c)),
        ("tug_euler_deg", c) => format!("Initial tug Euler angle {} (deg)", euler(c)),
        ("tether_elongation_m", _) => "Initial tether elongation (m)".into(),
        ("swing_deg", Some("x")) => "Initial in-plane swing θ0 (deg)".into(),
        ("swing_deg", Some("y")) => "Initial out-of-plane swing φ0 (deg)".into(),
        ("thrust_n", _) => "Thrust (N)".into(),
        _ => p.to_string(),
    }
}

/// A label without its unit suffix.
fn strip_unit(s: &str) -> String {
    match s.rfind(" (") {
        Some(i) if s.ends_with(')') => s[..i].to_string(),
        _ => s.to_string(),
    }
}

/// The unsafe part of a plane's scanned region: between the boundary
/// points and the rays' ends, ray by ray (a ray safe to its end adds its
/// end). None when no ray gives the scale of the rays.
fn unsafe_region(rays: &[tcs_campaign::studies::envelope::RayResult]) -> Option<Vec<(f64, f64)>> {
    // Each ray ends at (cos a · xm, sin a · ym): xm, ym from a boundary point.
    let (mut xm, mut ym) = (None, None);
    for r in rays {
        let (Some(p), Some(fr)) = (r.point, r.fraction) else { continue };
        let (s, c) = r.angle_deg.to_radians().sin_cos();
        if fr > 0.0 && c > 1e-6 && xm.is_none() {
            xm = Some(p[0] / (fr * c));
        }
        if fr > 0.0 && s > 1e-6 && ym.is_none() {
            ym = Some(p[1] / (fr * s));
        }
    }
    let (xm, ym) = (xm?, ym?);
    if rays.iter().all(|r| r.point.is_none()) {
        return None;
    }
    let end = |r: &tcs_campaign::studies::envelope::RayResult| {
        let (s, c) = r.angle_deg.to_radians().sin_cos();
        (c * xm, s * ym)
    };
    let mut poly: Vec<(f64, f64)> = rays.iter().map(|r| r.point.map_or_else(|| end(r), |p| (p[0], p[1]))).collect();
    poly.extend(rays.iter().rev().map(end));
    Some(poly)
}

/// A deciding margin as figures show it.
struct MarginSpec {
    /// The margin.
    key: Margin,
    stem: &'static str,
    /// Axis label in words, with the unit.
    label: &'static str,
    /// Short label (a panel's axis).
    short: &'static str,
    /// The risk it decides.
    risk: &'static str,
    threshold: f64,
    threshold_name: String,
    /// The risk lies above the threshold (below for the distance).
    risk_above: bool,
}

fn margin_specs(th: &Thresholds) -> Vec<MarginSpec> {
    let m = |key, stem, label, short, risk, threshold: f64, threshold_name: String, risk_above| MarginSpec {
        key,
        stem,
        label,
        short,
        risk,
        threshold,
        threshold_name,
        risk_above,
    };
    vec![
        m(
            Margin::DistanceMin,
            "distance_min",
            "Minimum centroid distance (m)",
            "distance min (m)",
            "collision",
            th.collision_m,
            format!("D_safe {} m", crate::plots::num(th.collision_m)),
            false,
        ),
        m(
            Margin::TetherTensionMax,
            "tension_max",
            "Maximum tether tension (N)",
            "tension max (N)",
            "rupture",
            th.rupture_n,
            format!("rupture load {} N", crate::plots::num(th.rupture_n)),
            true,
        ),
        m(
            Margin::Psi1Max,
            "psi1_max",
            "Maximum tether–tug angle ψ1 (deg)",
            "ψ1 max (deg)",
            "intertwist",
            th.intertwist_deg,
            format!("intertwist {} deg", crate::plots::num(th.intertwist_deg)),
            true,
        ),
        m(
            Margin::TugEulerMaxAbs,
            "tug_euler_max",
            "Maximum |tug Euler angle| (deg)",
            "tug Euler (deg)",
            "attitude_loss",
            th.attitude_deg,
            format!("attitude loss {} deg", crate::plots::num(th.attitude_deg)),
            true,
        ),
        m(
            Margin::ThetaMaxAbs,
            "theta_max",
            "Maximum |in-plane swing θ| (deg)",
            "|θ| max (deg)",
            "spin",
            th.spin_deg,
            format!("spin {} deg", crate::plots::num(th.spin_deg)),
            true,
        ),
        m(
            Margin::TetherSlackSeverity,
            "tether_slack",
            "Tether slack severity (1 = the slack threshold)",
            "tether slack",
            "tether_slack",
            1.0,
            "slack severity 1".into(),
            true,
        ),
        m(
            Margin::BridleSlackSeverity,
            "bridle_slack",
            "Worst bridle slack severity (1 = the slack threshold)",
            "bridle slack",
            "bridle_slack",
            1.0,
            "slack severity 1".into(),
            true,
        ),
    ]
}

fn thrust_stem(f: f64) -> String {
    f.to_string().replace('.', "p")
}

/// One risk's probability per thrust level of a risk map's `thrust_levels`
/// as points (thrust + `dx`, P) and its Wilson band (thrust + `dx`, lo, hi).
#[allow(clippy::type_complexity)]
fn probability_points(levels: &[ThrustLevel], risk: &str, dx: f64) -> (Vec<(f64, f64)>, Vec<(f64, f64, f64)>) {
    let mut pts = Vec::new();
    let mut band = Vec::new();
    for l in levels.iter().filter(|l| l.thrust_n.is_finite()) {
        let f = l.thrust_n;
        let Some(s) = stat(&l.risks, risk) else { continue };
        let Some(p) = s.probability.filter(|p| p.is_finite()) else { continue };
        pts.push((f + dx, p));
        if let Some(w) = s.wilson95 {
            band.push((f + dx, finite_or(w[0], 0.0), finite_or(w[1], 1.0)));
        }
    }
    (pts, band)
}

/// (min, max) of `v`; (∞, −∞) when empty.
fn min_max(v: impl IntoIterator<Item = f64>) -> (f64, f64) {
    v.into_iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)))
}

/// The thrust axis of a P(risk) figure: (min, max, span), the span 1 N
/// where there is one thrust level.
fn thrust_axis(thrusts: impl IntoIterator<Item = f64>) -> (f64, f64, f64) {
    let (lo, hi) = min_max(thrusts);
    (lo, hi, if hi > lo { hi - lo } else { 1.0 })
}

/// The chart both P(risk)-against-thrust figures draw: probabilities with
/// error bars and markers on 0–1, the thrust axis `(min, max, span)` of
/// [`thrust_axis`] padded by 8% of its span.
fn probability_lines(
    title: String,
    series: Vec<crate::plots::Series>,
    bands: Vec<crate::plots::Band>,
    (lo, hi, span): (f64, f64, f64),
) -> Lines {
    Lines {
        title,
        x_label: "Thrust F (N)".into(),
        y_label: "Probability".into(),
        series,
        bands,
        whiskers: true,
        markers: true,
        y_range: Some((-0.02, 1.02)),
        x_range: Some((lo - 0.08 * span, hi + 0.08 * span)),
        ..Default::default()
    }
}

/// P(risk) against thrust for each counted risk and any counted risk, with
/// 95% Wilson intervals as error bars.
fn prisk_figure(out: &Path, levels: &[ThrustLevel], counted: &[String]) -> Result<Figure> {
    let mut names: Vec<String> = counted.to_vec();
    names.push("any".into());
    let axis = thrust_axis(levels.iter().map(|l| l.thrust_n).filter(|f| f.is_finite()));
    let span = axis.2;
    let k = names.len() as f64;
    let mut series = Vec::new();
    let mut bands = Vec::new();
    for (i, r) in names.iter().enumerate() {
        // Series side by side around each thrust (0.8% of the axis apart)
        // so that their intervals do not hide each other.
        let dx = (i as f64 - 0.5 * (k - 1.0)) * 0.008 * span;
        let (pts, band) = probability_points(levels, r, dx);
        bands.push((i, band));
        let label = if r == "any" { "any counted risk".to_string() } else { r.replace('_', " ") };
        series.push((label, pts));
    }
    let mut styles = vec![Style::default(); names.len()];
    if let Some(s) = styles.last_mut() {
        s.color = Some(plotters::style::RGBColor(0, 0, 0));
    }
    save(
        out,
        "prisk_thrust",
        "Probability of each counted risk against thrust, with 95% Wilson intervals (the series are set side by side, 0.8% of the axis apart, around each thrust level so that their intervals stay visible).",
        (1000, 520),
        &Lines { styles, ..probability_lines("Risk probability against thrust".into(), series, bands, axis) },
    )
}

/// P(risk) of one risk per variant against thrust: one colour per
/// variant, the variants side by side (1.5% of the axis apart) around each
/// thrust level, with their 95% Wilson intervals.
fn variant_figure(out: &Path, variants: &[VariantLevels], risk: &str) -> Result<Figure> {
    let axis =
        thrust_axis(variants.iter().flat_map(|v| v.thrust_levels.iter().map(|l| l.thrust_n)).filter(|f| f.is_finite()));
    let span = axis.2;
    let k = variants.len() as f64;
    let mut series = Vec::new();
    let mut bands = Vec::new();
    for (i, v) in variants.iter().enumerate() {
        let dx = (i as f64 - 0.5 * (k - 1.0)) * 0.015 * span;
        let (pts, band) = probability_points(&v.thrust_levels, risk, dx);
        bands.push((i, band));
        let name = v.name.as_str();
        series
            .push((if i == 0 && name != "reference" { format!("{name} (reference)") } else { name.to_string() }, pts));
    }
    let what = if risk == "any" { "any counted risk".to_string() } else { risk.replace('_', " ") };
    save(
        out,
        &format!("prisk_variants_{risk}"),
        &format!("P({what}) per variant and thrust, with 95% Wilson intervals: one colour per variant, the variants side by side (1.5% of the axis apart) around each thrust level. Every variant ran the same samples; the paired comparison is in the table."),
        (1000, 520),
        &probability_lines(format!("P({what}) per variant and thrust"), series, bands, axis),
    )
}

/// The paired comparison of risk_map.json as an HTML table: per variant,
/// thrust level and risk, both proportions over the pairs, the difference
/// with its 95% Newcombe interval, the discordant pairs and McNemar's p.
fn comparison_html(c: &tcs_campaign::outputs::report::Comparison) -> String {
    let header: Vec<String> = [
        "variant",
        "thrust (N)",
        "risk",
        "pairs",
        "P_ref",
        "P_var",
        "difference [95%]",
        "ref only / var only",
        "McNemar p",
    ]
    .map(String::from)
    .to_vec();
    let pct = |v: Option<f64>| v.filter(|p| p.is_finite()).map_or("—".to_string(), |p| format!("{:.1}%", 100.0 * p));
    let mut rows = Vec::new();
    for v in &c.variants {
        for l in &v.thrust_levels {
            for r in &l.risks {
                let diff = match (r.difference.filter(|d| d.is_finite()), r.difference_ci95) {
                    (Some(d), Some(w)) => format!(
                        "{:+.1} [{:+.1}, {:+.1}] points",
                        100.0 * d,
                        100.0 * finite_or(w[0], -1.0),
                        100.0 * finite_or(w[1], 1.0)
                    ),
                    _ => "—".into(),
                };
                let p = finite_or(r.mcnemar_p, 1.0);
                rows.push(vec![
                    v.variant.clone(),
                    json_num(l.thrust_n),
                    r.risk.clone(),
                    r.n_pairs.to_string(),
                    pct(r.p_reference),
                    pct(r.p_variant),
                    diff,
                    format!("{} / {}", r.reference_only, r.variant_only),
                    if p >= 0.001 { format!("{p:.3}") } else { format!("{p:.1e}") },
                ]);
            }
        }
    }
    format!(
        "<h2>Paired comparison against {} (same samples)</h2>\n<p>Each sample ran once per variant: the pairs whose two runs completed are compared. Difference = P_var − P_ref (negative: the variant is safer), with Newcombe's hybrid score 95% interval; McNemar's exact test (two-sided) on the discordant pairs.</p>\n{}",
        esc(&c.reference),
        table(&header, &rows)
    )
}

/// The runs of thrust level `f`.
fn level_runs(records: &[RunRecord], f: f64) -> impl Iterator<Item = &RunRecord> {
    records.iter().filter(move |r| r.thrust_n == f)
}

/// A margin of a record with margins (every record the figures draw), if
/// finite.
fn margin_of(r: &RunRecord, m: Margin) -> Option<f64> {
    r.margins.as_ref().map(|x| m.of(x)).filter(|x| x.is_finite())
}

/// Empirical CDFs of one margin, one step curve per thrust level, with the
/// threshold as a dashed vertical line.
fn cdf_figure(out: &Path, records: &[RunRecord], levels: &[ThrustLevel], spec: &MarginSpec) -> Result<Option<Figure>> {
    let mut series = Vec::new();
    for l in levels.iter().filter(|l| l.thrust_n.is_finite()) {
        let f = l.thrust_n;
        let mut v: Vec<f64> = level_runs(records, f).filter_map(|r| margin_of(r, spec.key)).collect();
        if v.is_empty() {
            continue;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len() as f64;
        let mut pts = vec![(v[0], 0.0)];
        for (i, x) in v.iter().enumerate() {
            pts.push((*x, i as f64 / n));
            pts.push((*x, (i + 1) as f64 / n));
        }
        series.push((format!("F = {} N ({} runs)", sig3(f), v.len()), pts));
    }
    if series.is_empty() {
        return Ok(None);
    }
    let (lo, hi) = min_max(series.iter().flat_map(|s| s.1.iter().map(|p| p.0)));
    let span = (hi - lo).max(1e-9 * (1.0 + lo.abs()));
    let t = spec.threshold;
    let (vthresholds, note) = if t >= lo - 0.5 * span && t <= hi + 0.5 * span {
        (vec![(spec.threshold_name.clone(), t)], String::new())
    } else {
        let side = if t < lo { "below" } else { "above" };
        (vec![], format!("{}: far {side} every run, not drawn", spec.threshold_name))
    };
    let side = if spec.risk_above { "right" } else { "left" };
    save(
        out,
        &format!("cdf_{}", spec.stem),
        &format!(
            "Empirical CDF of the {} over the completed runs, per thrust level: the fraction of runs at or below each value; the risk ({}) lies {side} of the dashed threshold.",
            spec.label.to_lowercase(),
            spec.risk.replace('_', " ")
        ),
        (1000, 440),
        &Lines {
            title: format!("Distribution: {}", spec.label.split(" (").next().unwrap_or(spec.label)),
            x_label: spec.label.into(),
            y_label: "Fraction of runs ≤ value".into(),
            series,
            vthresholds,
            y_range: Some((0.0, 1.02)),
            note,
            ..Default::default()
        },
    )
    .map(Some)
}

/// One verdict-coloured panel: the margin of each run against `x` of the
/// run, a thin line through them, the threshold when near.
fn verdict_panel(pts: &[(f64, f64, bool)], spec: &MarginSpec, x_label: &str) -> Lines {
    let line: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.1)).collect();
    let risk: Vec<(f64, f64)> = pts.iter().filter(|p| p.2).map(|p| (p.0, p.1)).collect();
    let safe: Vec<(f64, f64)> = pts.iter().filter(|p| !p.2).map(|p| (p.0, p.1)).collect();
    let series = vec![("".to_string(), line), ("risk".to_string(), risk), ("no risk".to_string(), safe)];
    let (thresholds, note) = near_thresholds(&series, vec![(spec.threshold_name.clone(), spec.threshold)]);
    let grey = plotters::style::RGBColor(150, 150, 150);
    Lines {
        x_label: x_label.into(),
        y_label: spec.short.into(),
        series,
        styles: vec![
            Style { color: Some(grey), thin: true, ..Default::default() },
            Style { color: Some(RISK), scatter: true, ..Default::default() },
            Style { color: Some(NO_RISK), scatter: true, ..Default::default() },
        ],
        thresholds,
        note,
        inline_labels: true,
        ..Default::default()
    }
}

/// A one-field sweep at thrust `f`: each deciding margin against the swept
/// value, each run coloured by the verdict of that margin's risk.
fn sweep_figure(
    out: &Path,
    records: &[RunRecord],
    f: Option<f64>,
    field: &str,
    specs: &[MarginSpec],
) -> Result<Figure> {
    let mut panels = Vec::new();
    let mut notes = Vec::new();
    // A field's value, or (f = None: a grid over thrust alone) the thrust.
    let x_of = |r: &RunRecord| if f.is_some() { r.values.get(field).copied() } else { Some(r.thrust_n) };
    let x_label = if f.is_some() { field_label(field) } else { "Thrust F (N)".to_string() };
    for spec in specs {
        let mut pts: Vec<(f64, f64, bool)> = records
            .iter()
            .filter(|r| f.is_none() || Some(r.thrust_n) == f)
            .filter_map(|r| Some((x_of(r)?, margin_of(r, spec.key)?, risk_time(&r.risks, spec.risk).is_some())))
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        if pts.is_empty() {
            continue;
        }
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let p = verdict_panel(&pts, spec, &x_label);
        if !p.note.is_empty() {
            notes.push(format!("{}: {}", spec.short, p.note));
        }
        panels.push(p);
    }
    let n = panels.len().max(1) as u32;
    let (stem, what, title) = match f {
        Some(f) => (
            thrust_stem(f),
            format!("Sweep of {} at F = {} N", x_label.to_lowercase(), sig3(f)),
            format!("Margins against the swept value, F = {} N", sig3(f)),
        ),
        None => ("thrust".to_string(), "Sweep of the thrust".to_string(), "Margins against thrust".to_string()),
    };
    save(
        out,
        &format!("sweep_{stem}"),
        &format!(
            "{what}: each deciding margin against the swept value, one point per run, vermillion where that margin's risk occurred, blue where it did not; dashed: the risk threshold (named at the line's end; not drawn when far from every run)."
        ),
        (1000, 70 + 150 * n),
        &Panels { title, panels, note: notes.join("; ") },
    )
}

/// Bin edges around sorted grid values: midway between neighbours, half a
/// step beyond the ends.
fn grid_edges(v: &[f64]) -> Vec<f64> {
    if v.len() == 1 {
        return vec![v[0] - 0.5, v[0] + 0.5];
    }
    let mut e = vec![v[0] - 0.5 * (v[1] - v[0])];
    e.extend(v.windows(2).map(|w| 0.5 * (w[0] + w[1])));
    e.push(v[v.len() - 1] + 0.5 * (v[v.len() - 1] - v[v.len() - 2]));
    e
}

/// A two-field grid at thrust `f`: the margin of each grid point as a
/// heatmap, diverging around the threshold.
fn grid_heatmap(
    out: &Path,
    records: &[RunRecord],
    f: f64,
    fields: &[String],
    spec: &MarginSpec,
) -> Result<Option<Figure>> {
    let pts: Vec<(f64, f64, f64, bool)> = level_runs(records, f)
        .filter_map(|r| {
            Some((
                *r.values.get(&fields[0])?,
                *r.values.get(&fields[1])?,
                margin_of(r, spec.key)?,
                risk_time(&r.risks, spec.risk).is_some(),
            ))
        })
        .filter(|p| p.0.is_finite() && p.1.is_finite() && p.2.is_finite())
        .collect();
    if pts.is_empty() {
        return Ok(None);
    }
    let uniq = |k: usize| {
        let mut v: Vec<f64> = pts.iter().map(|p| if k == 0 { p.0 } else { p.1 }).collect();
        v.retain(|x| x.is_finite());
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    };
    let (xs, ys) = (uniq(0), uniq(1));
    let mut values = vec![vec![(None, String::new()); ys.len()]; xs.len()];
    let mut risk = vec![vec![false; ys.len()]; xs.len()];
    for (x, y, m, r) in &pts {
        let ix = xs.iter().position(|v| v == x).unwrap_or(0);
        let iy = ys.iter().position(|v| v == y).unwrap_or(0);
        values[ix][iy] =
            (Some(*m), if *r { format!("{}, risk", crate::plots::num(*m)) } else { crate::plots::num(*m) });
        risk[ix][iy] = *r;
    }
    let stem = format!("grid_{}_{}", spec.stem, thrust_stem(f));
    save(
        out,
        &stem,
        &format!(
            "{} over the two-field grid at F = {} N, one cell per run: vermillion where the run had the risk, blue where it did not, pale near the threshold ({}, dashed on the colour bar) and full at the far end of the values; the label is the value.",
            spec.label,
            sig3(f),
            spec.threshold_name
        ),
        (900, 620),
        &Heat {
            title: format!("{}, F = {} N", spec.label.split(" (").next().unwrap_or(spec.label), sig3(f)),
            x_label: field_label(&fields[0]),
            y_label: field_label(&fields[1]),
            x_edges: grid_edges(&xs),
            y_edges: grid_edges(&ys),
            values,
            scale: Scale::Diverging {
                label: spec.short.to_string(),
                threshold: spec.threshold,
                risk_above: spec.risk_above,
            },
            risk,
        },
    )
    .map(Some)
}

/// The overlay of the runs to look at, or why it is left out (a note for
/// the page; empty when there are no runs to look at).
enum Overlay {
    Drawn(Figure),
    Left(String),
}

/// At most this many runs are rerun for the overlay (each with its time
/// series, in parallel): the report's run time stays within that many
/// runs' time.
pub const OVERLAY_MAX_RUNS: usize = 8;
/// Samples per run in the overlay.
const OVERLAY_SAMPLES: f64 = 600.0;

/// The runs to look at of one thrust level, rerun in-process (as `tcs
/// campaign rerun` does) and overlaid: tension, distance, ψ1, tug pitch and
/// θ against time, or ([`Overlay::Left`]) a note saying why there is none.
fn overlay_figure(
    out: &Path,
    c: &tcs_campaign::Campaign,
    drill: &Drill,
    th: &Thresholds,
    records: &[RunRecord],
) -> Result<Overlay> {
    use rayon::prelude::*;
    let Some((f, runs)) = drill.overlay_runs() else { return Ok(Overlay::Left(String::new())) };
    let sampler = tcs_campaign::design::sampling::Sampler::new(c);
    let stop = c.file.stop_at_first_risk;
    if runs.iter().any(|(i, _)| *i >= c.total_runs()) {
        return Ok(Overlay::Left(
            "The overlay of the runs to look at is left out: the journal's indices are not this campaign's runs."
                .into(),
        ));
    }
    type Rerun = (u64, String, Vec<tcs_core::model::Observables>, Option<tcs_campaign::run::record::Margins>);
    let reruns: Vec<Rerun> = runs
        .par_iter()
        .map(|(i, why)| {
            let dt = sampler.scenario(&sampler.run(*i)).map(|s| s.t_end_s() / OVERLAY_SAMPLES).unwrap_or(1.0);
            let mut rec = tcs_core::sim::Recorder::default();
            let e = tcs_campaign::run::record::execute_observed(&sampler, *i, stop, Some(dt), &mut rec);
            let margins = tcs_campaign::run::runner::readable(e.record).margins;
            (*i, why.clone(), rec.samples, margins)
        })
        .collect();
    // Each rerun against its journal line: the same margins, value for value.
    let differ: Vec<String> = reruns
        .iter()
        .filter(|(i, _, _, m)| records.iter().find(|r| r.index == *i).is_none_or(|r| &r.margins != m))
        .map(|r| r.0.to_string())
        .collect();
    type Get = fn(&tcs_core::model::Observables) -> f64;
    type Quantity = (&'static str, Get, Vec<(String, f64)>);
    let quantities: [Quantity; 5] = [
        (
            "tension (N)",
            |o| o.tether_tension_n,
            vec![(format!("rupture load {} N", crate::plots::num(th.rupture_n)), th.rupture_n)],
        ),
        (
            "distance (m)",
            |o| o.distance_m,
            vec![(format!("D_safe {} m", crate::plots::num(th.collision_m)), th.collision_m)],
        ),
        (
            "ψ1 (deg)",
            |o| o.psi1_rad.to_degrees(),
            vec![(format!("intertwist {} deg", crate::plots::num(th.intertwist_deg)), th.intertwist_deg)],
        ),
        (
            "tug pitch α (deg)",
            |o| o.tug_euler_rad[0].to_degrees(),
            vec![
                (format!("attitude loss ±{} deg", crate::plots::num(th.attitude_deg)), th.attitude_deg),
                (String::new(), -th.attitude_deg),
            ],
        ),
        (
            "θ (deg)",
            |o| o.theta_rad.to_degrees(),
            vec![(format!("spin ±{} deg", crate::plots::num(th.spin_deg)), th.spin_deg), (String::new(), -th.spin_deg)],
        ),
    ];
    let mut panels = Vec::new();
    let mut far = Vec::new();
    for (label, get, thr) in quantities {
        let series: Vec<crate::plots::Series> = reruns
            .iter()
            .map(|(i, why, s, _)| (format!("run {i}: {why}"), s.iter().map(|o| (o.t_s, get(o))).collect()))
            .collect();
        let (thresholds, note) = near_thresholds(&series, thr);
        if !note.is_empty() {
            far.push(note);
        }
        panels.push(Lines {
            x_label: "Time (s)".into(),
            y_label: label.into(),
            series,
            thresholds,
            break_jumps: label.starts_with("tug").then_some(180.0),
            inline_labels: true,
            ..Default::default()
        });
    }
    let stopped = if stop { " Each run stops at its first counted risk (stop_at_first_risk)." } else { "" };
    save(
        out,
        "runs_to_look_at",
        &format!(
            "The runs to look at at F = {} N (at most {OVERLAY_MAX_RUNS}, rerun bit for bit from the campaign with their time series): tether tension, centroid distance, ψ1, tug pitch α and in-plane swing θ against time; a curve ends where its run ends.{stopped}",
            sig3(f)
        ),
        (1000, 900),
        &Panels {
            title: format!("Runs to look at, F = {} N", sig3(f)),
            panels,
            note: if differ.is_empty() {
                far.join("; ")
            } else {
                format!("NOT REPRODUCED (margins differ from runs.jsonl): run {}. {}", differ.join(", "), far.join("; "))
            },
        },
    )
    .map(Overlay::Drawn)
}
