//! Envelope files: strict parse and validation; never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(f) = tcs_io::json::parse::<tcs_campaign::studies::envelope::EnvelopeFile>(text, "fuzz") {
        let _ = tcs_campaign::studies::envelope::Envelope::new(f);
    }
});
