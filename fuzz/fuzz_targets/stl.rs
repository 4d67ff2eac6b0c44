//! STL bytes (binary or ASCII) → mesh.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = forcetrack_sim::mesh::load_bytes(
        data,
        std::path::Path::new("fuzz.stl"),
        &nalgebra::Vector3::repeat(1.0),
    );
});
