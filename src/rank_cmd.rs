//! `tcs campaign rank DIR`: what drives each margin and risk of a finished
//! campaign, from its runs (no new runs).

use std::path::Path;

use tcs_campaign::rank::{self, RankReport};
use tcs_campaign::runner::{self, CAMPAIGN_COPY, RUNS};
use tcs_campaign::{Campaign, CampaignFile};

use crate::exit::{self, BadInput};

fn load(dir: &Path) -> anyhow::Result<(Campaign, Vec<tcs_campaign::RunRecord>)> {
    let copy = dir.join(CAMPAIGN_COPY);
    if !copy.exists() {
        return Err(BadInput(format!("{}: missing: not a tcs campaign output folder", copy.display())).into());
    }
    let file: CampaignFile = crate::input::read_json(&copy)?;
    let c = Campaign::new(file).map_err(|e| BadInput(format!("{}: {e}", copy.display())))?;
    let journal = dir.join(RUNS);
    if !journal.exists() {
        return Err(BadInput(format!("{}: missing: the campaign has no runs yet", journal.display())).into());
    }
    runner::check_journal_belongs(&c, &journal).map_err(crate::campaign_cmd::runner_error)?;
    let records = tcs_campaign::report::read_records(&journal).map_err(|e| BadInput(e.to_string()))?;
    Ok((c, records))
}

/// The top `k` names of a ranking with their values.
fn top(ranking: &[String], value: &dyn Fn(&str) -> f64, k: usize) -> String {
    ranking
        .iter()
        .take(k)
        .map(|p| format!("{} {:+.2}", crate::study_cmd::short_path(p), value(p)))
        .collect::<Vec<_>>()
        .join(", ")
}

pub fn rank(dir: &Path, out: Option<&Path>) -> anyhow::Result<i32> {
    let (c, records) = load(dir)?;
    let report: RankReport = rank::rank(&c, &records);
    let path = out.map(Path::to_path_buf).unwrap_or_else(|| dir.join("rank.json"));
    let text = serde_json::to_string_pretty(&report).expect("rank.json serialises") + "\n";
    tcs_campaign::fsio::write_file(&path, text.as_bytes()).map_err(crate::input::fs_error)?;
    const DECIDING: [&str; 7] = [
        "tether_slack_severity",
        "bridle_slack_severity",
        "distance_min_m",
        "tether_tension_max_n",
        "psi1_max_deg",
        "tug_euler_max_abs_deg",
        "theta_max_abs_deg",
    ];
    println!(
        "campaign {}: the three strongest inputs (Spearman ρ of each deciding margin; log-odds per σ of each risk)",
        c.file.name
    );
    for l in &report.levels {
        println!(
            "{} N ({} runs{}):",
            l.thrust_n,
            l.runs,
            if l.failed_runs > 0 { format!(", {} failed left out", l.failed_runs) } else { String::new() }
        );
        for m in DECIDING {
            let r = &l.margins[m];
            println!("  {m:<24} {}", top(&r.ranking, &|p| r.spearman[p].unwrap_or(f64::NAN), 3));
        }
        for (name, f) in &l.risks {
            match &f.note {
                Some(_) => {}
                None => println!(
                    "  risk {:<19} {} (in {} runs)",
                    name,
                    top(&f.ranking, &|p| f.coefficients[p], 3),
                    f.occurred
                ),
            }
        }
        let never: Vec<&str> = l.risks.iter().filter(|(_, f)| f.note.is_some()).map(|(n, _)| n.as_str()).collect();
        if !never.is_empty() {
            println!("  no fit (in no run or in every run): {}", never.join(", "));
        }
    }
    println!("wrote {}", path.display());
    Ok(exit::OK)
}
