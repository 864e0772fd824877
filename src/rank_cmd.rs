//! `tcs campaign rank DIR`: what drives each margin and risk of a finished
//! campaign, from its runs (no new runs).

use std::path::Path;

use tcs_campaign::run::runner::{self, CAMPAIGN_COPY, RUNS};
use tcs_campaign::studies::rank::{self, RankReport};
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
    runner::check_journal(&c, &journal).map_err(anyhow::Error::from)?;
    let records = tcs_campaign::outputs::report::read_records(&journal).map_err(anyhow::Error::from)?;
    Ok((c, records))
}

/// `prefix` and the top (at most 3) names of a ranking with their values,
/// as many as fit in 100 columns.
fn line(prefix: &str, ranking: &[String], value: &dyn Fn(&str) -> f64) -> String {
    let mut out = prefix.to_string();
    for (i, p) in ranking.iter().take(3).enumerate() {
        let item = format!("{}{} {:+.2}", if i > 0 { ", " } else { "" }, crate::study_cmd::short_path(p), value(p));
        if out.chars().count() + item.chars().count() > 100 {
            break;
        }
        out += &item;
    }
    out
}

pub fn rank(dir: &Path, out: Option<&Path>) -> anyhow::Result<i32> {
    let path = out.map(Path::to_path_buf).unwrap_or_else(|| dir.join("rank.json"));
    crate::input::refuse_own_file(&path, dir, "rank.json")?;
    crate::input::refuse_foreign_json::<RankReport>(&path, "a rank.json tcs wrote")?;
    let (c, records) = load(dir)?;
    let report: RankReport = rank::rank(&c, &records);
    let text = serde_json::to_string_pretty(&report).expect("rank.json serialises") + "\n";
    tcs_io::fsio::write_file(&path, text.as_bytes()).map_err(anyhow::Error::from)?;
    const DECIDING: [&str; 7] = [
        "tether_slack_severity",
        "bridle_slack_severity",
        "distance_min_m",
        "tether_tension_max_n",
        "psi1_max_deg",
        "tug_euler_max_abs_deg",
        "theta_max_abs_deg",
    ];
    outln!("campaign {}: the strongest inputs of each deciding margin (Spearman ρ)", c.file.name);
    outln!("and of each risk (log-odds per standard deviation of the input, ridge logistic fit)");
    for l in &report.levels {
        outln!(
            "{}{} N ({} runs{}):",
            l.variant.as_ref().map(|v| format!("variant {v}, ")).unwrap_or_default(),
            l.thrust_n,
            l.runs,
            if l.failed_runs > 0 { format!(", {} failed left out", l.failed_runs) } else { String::new() }
        );
        for m in DECIDING {
            let r = &l.margins[m];
            outln!("{}", line(&format!("  {m:<24} "), &r.ranking, &|p| r.spearman[p].unwrap_or(f64::NAN)));
        }
        for (name, f) in &l.risks {
            match &f.note {
                Some(_) => {}
                None => outln!(
                    "{}",
                    line(&format!("  {:<24} ", format!("{name} ({} runs)", f.occurred)), &f.ranking, &|p| f
                        .coefficients[p])
                ),
            }
        }
        let never: Vec<&str> = l.risks.iter().filter(|(_, f)| f.note.is_some()).map(|(n, _)| n.as_str()).collect();
        if !never.is_empty() {
            outln!("  no fit (in no run or in every run): {}", never.join(", "));
        }
    }
    outln!("wrote {}", path.display());
    Ok(exit::OK)
}
