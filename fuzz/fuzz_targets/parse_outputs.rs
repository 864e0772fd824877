//! risk_map.json and summary.json (split at the first NUL byte) as
//! `regress` reads them: parse, check, compare with the nightly baseline,
//! format the table; never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use tcs_campaign::outputs::report::{RiskMap, Summary};
use tcs_campaign::outputs::regress;
use tcs_io::json;

const MAP: &str = include_str!("../../reports/baselines/nightly/risk_map.json");
const SUMMARY: &str = include_str!("../../reports/baselines/nightly/summary.json");

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let (m, s) = text.split_once('\0').unwrap_or((text, SUMMARY));
    let (Ok(m), Ok(s)) = (json::parse::<RiskMap>(m, "risk_map.json"), json::parse::<Summary>(s, "summary.json")) else {
        return;
    };
    let base: RiskMap = json::parse(MAP, "base").unwrap();
    let bs: Summary = json::parse(SUMMARY, "base").unwrap();
    let _ = regress::check_map("fuzz", &m);
    let o = regress::Options::default();
    if let Ok(c) = regress::compare((&base, &bs), (&m, &s), &o) {
        let _ = regress::table(&c, &o);
    }
});
