//! URDF text → RobotModel: errors are fine, panics, hangs and unbounded memory are not.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let options = forcetrack_sim::urdf::LoaderOptions::default();
        let _ = forcetrack_sim::urdf::load_str(text, std::path::Path::new("fuzz.urdf"), &options);
    }
});
