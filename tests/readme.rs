//! The docs show generated material verbatim: docs/fmus.md the FMUs' variable tables (from the
//! same Rust tables as the XML), the README the C example that `make test-c-native` builds and
//! runs. These tests fail when either drifts.

use eka_fmi2::xml::markdown_variables;
use eka_models::find;

fn doc(path: &str) -> String {
    let full = format!("{}/{path}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&full).unwrap_or_else(|e| panic!("{full}: {e}"))
}

#[test]
fn fmus_doc_variable_tables_are_generated_ones() {
    let text = doc("docs/fmus.md");
    for id in ["EkfAllocator", "PlanarArm"] {
        let table = markdown_variables(find(id).unwrap().info());
        assert!(
            text.contains(&table),
            "docs/fmus.md lacks the current variable table of {id}; regenerate it with \
             `cargo run --bin fmu-package -- --markdown {id}`"
        );
    }
}

#[test]
fn readme_c_example_is_the_tested_file() {
    let c = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/c/quickstart.c"
    ))
    .unwrap();
    assert!(
        doc("README.md").contains(&c),
        "README.md's C example differs from examples/c/quickstart.c"
    );
}
