//! The FMI 3.0 C ABI of the exports against the standard's own headers, which fmpy ships in the
//! venv (compiled against where they are, never copied into the tree): the prototypes of
//! `export_fmi3!` (OUT_DIR/fmi3_exports.h, written by build.rs with cbindgen from the macro) are
//! compiled with tests/c/fmi3_signatures.c, which assigns each export to the standard's
//! `fmi3<name>TYPE*`; a drifted, missing or conflicting signature fails to compile, and altered
//! copies of the prototypes prove that it does.
//!
//! `#[ignore]`d in a plain `cargo test`, which may run before the venv exists (as the FMI 2.0
//! header tests are); `make test-fmi3-headers` makes the venv and runs them.

use std::path::{Path, PathBuf};

/// The prototypes build.rs generated from `export_fmi3!`.
const EXPORTS_H: &str = include_str!(concat!(env!("OUT_DIR"), "/fmi3_exports.h"));

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The folder of fmi3Functions.h: $FMI_HEADERS, else fmpy's c-code/ in the project's .venv.
fn headers() -> PathBuf {
    eka_testkit::fmi_headers(&root(), "fmi3Functions.h", "make test-fmi3-headers")
}

/// Compiles tests/c/fmi3_signatures.c (syntax and types only) with `exports` as fmi3_exports.h,
/// first with fmi3Functions.h, then with `-DFMI3_EXPORTS_ONLY`: the compiler's errors of the
/// first pass that fails, with the pass.
fn compile(case: &str, exports: &str) -> Result<(), String> {
    eka_testkit::check_signatures(
        &eka_testkit::fresh_dir(
            Path::new(env!("CARGO_TARGET_TMPDIR"))
                .join("fmi3_headers")
                .join(case),
        ),
        &[("fmi3_exports.h", exports)],
        &headers(),
        &root().join("tests/c/fmi3_signatures.c"),
        ("with fmi3Functions.h", "-DFMI3_EXPORTS_ONLY"),
    )
}

/// The function names fmi3Functions.h declares (`FMI3_Export fmi3XTYPE fmi3X;`).
fn standard_functions() -> Vec<String> {
    let text = std::fs::read_to_string(headers().join("fmi3Functions.h")).unwrap();
    (text.lines())
        .filter_map(|l| l.trim().strip_prefix("FMI3_Export "))
        .filter_map(|l| l.split_whitespace().nth(1))
        .map(|n| n.trim_end_matches(';').to_string())
        .collect()
}

#[test]
#[ignore = "needs fmpy's FMI 3.0 headers in .venv: make test-fmi3-headers"]
fn exports_match_the_standard_headers() {
    if let Err(e) = compile("exports", EXPORTS_H) {
        panic!("export_fmi3! does not match the FMI 3.0 headers:\n{e}");
    }
}

/// The list of tests/c/fmi3_signatures.c is every function of fmi3Functions.h, and
/// export_fmi3! defines every one (and nothing else named fmi3*).
#[test]
#[ignore = "needs fmpy's FMI 3.0 headers in .venv: make test-fmi3-headers"]
fn every_standard_function_is_checked_and_exported() {
    let standard = standard_functions();
    assert_eq!(standard.len(), 75, "{standard:?}");
    let c = std::fs::read_to_string(root().join("tests/c/fmi3_signatures.c")).unwrap();
    let listed: Vec<&str> = (c.split("X(").skip(1))
        .filter_map(|s| s.split(')').next())
        .filter(|s| s.starts_with("fmi3"))
        .collect();
    assert_eq!(
        listed, standard,
        "tests/c/fmi3_signatures.c lists other functions"
    );
    let exported: Vec<String> = (EXPORTS_H.split(['(', ' ', '\n', '*']))
        .filter(|w| w.starts_with("fmi3") && w.len() > 4)
        .filter(|w| standard.iter().any(|s| s == w))
        .map(String::from)
        .collect();
    for s in &standard {
        assert!(
            exported.contains(s),
            "{s} has no prototype in fmi3_exports.h"
        );
    }
}

/// The check fails on a drifted signature (a Float64 array typed as float) and on a missing
/// export (fmi3DoStep's prototype deleted): a test that could not fail would prove nothing.
#[test]
#[ignore = "needs fmpy's FMI 3.0 headers in .venv: make test-fmi3-headers"]
fn drifted_and_missing_exports_fail_to_compile() {
    let get = "fmi3Status fmi3GetFloat64(fmi3Instance instance,";
    let at = EXPORTS_H.find(get).expect("fmi3GetFloat64's prototype");
    let end = at + EXPORTS_H[at..].find(';').unwrap();
    let proto = &EXPORTS_H[at..end];
    assert!(proto.contains("fmi3Float64 *values"), "{proto}");
    let drifted = EXPORTS_H.replacen(
        proto,
        &proto.replace("fmi3Float64 *values", "float *values"),
        1,
    );
    let e = compile("drifted", &drifted).expect_err("a drifted signature must not compile");
    assert!(e.contains("fmi3GetFloat64"), "{e}");

    let step = "fmi3Status fmi3DoStep(";
    let at = EXPORTS_H.find(step).expect("fmi3DoStep's prototype");
    let end = at + EXPORTS_H[at..].find(';').unwrap() + 1;
    let missing = format!("{}{}", &EXPORTS_H[..at], &EXPORTS_H[end..]);
    let e = compile("missing", &missing).expect_err("a missing export must not compile");
    assert!(
        e.starts_with("-DFMI3_EXPORTS_ONLY") && e.contains("fmi3DoStep"),
        "{e}"
    );
}
