//! What the build scripts share: a build-dependency of the root package (for `export_fmi2!`) and
//! of eka-fmi3 (for `export_fmi3!`).

/// Writes `<out_dir>/<module>.h`, the C prototypes of the `extern "C"` functions of
/// `pub mod <module>` inside the export macro of the file `export_rs`. cbindgen sees no function
/// inside a `macro_rules!`, so the module is cut out of the macro's body (from `pub mod <module>`
/// to its closing brace), `$crate` made `crate`, and handed to cbindgen as a source file of its
/// own: functions only (the types are the standard's), `usize` as `size_t`, under the include
/// guard `guard` and the first-line comment `note`.
pub fn export_prototypes(export_rs: &str, module: &str, out_dir: &str, guard: &str, note: &str) {
    println!("cargo:rerun-if-changed={export_rs}");
    let text = std::fs::read_to_string(export_rs)
        .unwrap_or_else(|e| panic!("{export_rs} is not readable: {e}"));
    let head = format!("pub mod {module}");
    let start = text
        .find(&head)
        .unwrap_or_else(|| panic!("{export_rs}: no `{head}` in its export macro"));
    // The module's closing brace: the first `}` at depth 0 after its opening one.
    let mut depth = 0;
    let mut end = None;
    for (i, ch) in text[start..].char_indices() {
        match ch {
            '{' => depth += 1,
            '}' if depth == 1 => {
                end = Some(start + i + 1);
                break;
            }
            '}' => depth -= 1,
            _ => {}
        }
    }
    let end = end.unwrap_or_else(|| panic!("{export_rs}: `{head}` is not closed"));
    let src = format!("{out_dir}/{module}.rs");
    std::fs::write(&src, text[start..end].replace("$crate", "crate")).expect("OUT_DIR is writable");
    let mut config = cbindgen::Config {
        language: cbindgen::Language::C,
        usize_is_size_t: true,
        no_includes: true,
        include_guard: Some(guard.into()),
        autogen_warning: Some(note.into()),
        ..Default::default()
    };
    config.export.item_types = vec![cbindgen::ItemType::Functions];
    cbindgen::Builder::new()
        .with_src(&src)
        .with_config(config)
        .generate()
        .unwrap_or_else(|e| panic!("cbindgen generates the prototypes of {module}: {e}"))
        .write_to_file(format!("{out_dir}/{module}.h"));
}
