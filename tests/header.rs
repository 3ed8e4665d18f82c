//! The committed C header is what cbindgen generates from the current sources (build.rs writes
//! it to OUT_DIR); `make header` updates include/ekf_allocator.h.

#[test]
fn committed_header_matches_cbindgen_output() {
    let generated = include_str!(concat!(env!("OUT_DIR"), "/ekf_allocator.h"));
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/include/ekf_allocator.h");
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    assert!(
        committed == generated,
        "include/ekf_allocator.h is out of date with the crate's extern \"C\" API; run `make header`"
    );
}
