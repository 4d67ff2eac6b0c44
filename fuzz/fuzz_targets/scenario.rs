//! Scenario text → LoadedScenario (parse, validate, load the bundled robot and the wall it
//! names, solve the start pose), as if the file sat in assets/scenarios/.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let path = std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../assets/scenarios/fuzz.toml"
        ));
        let _ = forcetrack_sim::scenario::Scenario::load_str(text, path);
    }
});
