//! Envelope files: strict parse and validation; never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(f) = tcs_campaign::json::parse::<tcs_campaign::envelope::EnvelopeFile>(text, "fuzz") {
        let _ = tcs_campaign::envelope::Envelope::new(f);
    }
});
