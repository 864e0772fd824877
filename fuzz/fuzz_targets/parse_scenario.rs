//! Scenario files: strict parse, then validation; never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(s) = tcs_io::json::parse::<tcs_core::Scenario>(text, "fuzz") {
            let _ = s.validate();
        }
    }
});
