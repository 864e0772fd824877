//! Campaign files: strict parse, validation, and for an accepted campaign
//! the draws of its first and last run: finite, and a record that reads back.
#![no_main]
use libfuzzer_sys::fuzz_target;
use tcs_campaign::design::sampling::Sampler;
use tcs_campaign::run::record::RunRecord;
use tcs_campaign::{Campaign, CampaignFile};
use tcs_io::json;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(f) = json::parse::<CampaignFile>(text, "fuzz") else { return };
    let Ok(c) = Campaign::new(f) else { return };
    let s = Sampler::new(&c);
    for i in [0, c.total_runs() - 1] {
        let spec = s.run(i);
        assert!(spec.values.iter().all(|(_, v)| v.is_finite()), "{spec:?}");
        let rec = RunRecord::planned(&spec);
        let line = serde_json::to_string(&rec).unwrap();
        assert_eq!(serde_json::from_str::<RunRecord>(&line).unwrap(), rec);
        let _ = s.scenario(&spec);
    }
    assert!(c.axes.iter().all(|a| a.edges.iter().all(|x| x.is_finite())));
});
