//! OBJ text → mesh, by both readers: the wall's f64 parser and mesh-loader's (URDF meshes).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = forcetrack_sim::wall::parse_obj(text);
    }
    let _ = forcetrack_sim::mesh::load_bytes(
        data,
        std::path::Path::new("fuzz.obj"),
        &nalgebra::Vector3::repeat(1.0),
    );
});
