//! Wall TOML text → Wall (parametric walls generate their mesh; mesh walls read the file they
//! name, relative to assets/walls/).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let path = std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../assets/walls/fuzz.toml"
        ));
        let _ = forcetrack_sim::wall::load_str(text, path);
    }
});
