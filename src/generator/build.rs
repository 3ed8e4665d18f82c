//! The generic robot libraries eka-fmu carries, embedded at build time: for each platform, the
//! directory where cargo built `src/robots/{allocator,arm,fmi3-allocator,fmi3-arm}` for it: the
//! workspace's `target/` (where `make fmus` builds them: `target/zig/` for the platforms
//! cargo-zigbuild builds), unless EKA_FMU_LIB_DIR_<platform> names another. A
//! platform whose four libraries are not all there is left out, and so is one that
//! EKA_FMU_PLATFORMS, when set (the Makefile sets it to the platforms it builds), does not list:
//! a library left from an earlier build of another platform is not carried. `eka-fmu platforms`
//! tells which it carries.

use std::path::PathBuf;

/// (platform, its build's folder in the target directory (the triple cargo builds it for), the
/// libraries' file names: FMI 2.0 allocator and arm, FMI 3.0 allocator and arm; "" where the
/// platform has no FMI 2.0 library).
const PLATFORMS: [(&str, &str, [&str; 4]); 3] = [
    (
        "linux64",
        "zig/x86_64-unknown-linux-gnu",
        [
            "libRobotAllocator.so",
            "libRobotArm.so",
            "libRobotAllocator_fmi3.so",
            "libRobotArm_fmi3.so",
        ],
    ),
    (
        "win64",
        "x86_64-pc-windows-gnu",
        [
            "RobotAllocator.dll",
            "RobotArm.dll",
            "RobotAllocator_fmi3.dll",
            "RobotArm_fmi3.dll",
        ],
    ),
    // FMI 3.0 only: FMI 2.0 has no folder for aarch64 Linux beside linux64's x86-64 library.
    (
        "aarch64-linux",
        "zig/aarch64-unknown-linux-gnu",
        ["", "", "libRobotAllocator_fmi3.so", "libRobotArm_fmi3.so"],
    ),
];

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    // The workspace's target/, as fmu-package reads it too: the Makefile builds the libraries
    // there whatever CARGO_TARGET_DIR says (maturin builds this crate in target/zig).
    let target = manifest.join("../../target");
    println!("cargo:rerun-if-env-changed=EKA_FMU_PLATFORMS");
    let wanted = std::env::var("EKA_FMU_PLATFORMS").ok();
    let mut rows = String::new();
    for (platform, triple, files) in PLATFORMS {
        if wanted
            .as_deref()
            .is_some_and(|w| !w.split_whitespace().any(|p| p == platform))
        {
            continue;
        }
        let var = format!("EKA_FMU_LIB_DIR_{}", platform.replace('-', "_"));
        println!("cargo:rerun-if-env-changed={var}");
        let dir = std::env::var(&var)
            .map(PathBuf::from)
            .unwrap_or_else(|_| target.join(triple).join("release"));
        let paths: Vec<Option<PathBuf>> = files
            .iter()
            .map(|f| (!f.is_empty()).then(|| dir.join(f)))
            .collect();
        for p in paths.iter().flatten() {
            println!("cargo:rerun-if-changed={}", p.display());
        }
        if paths.iter().flatten().all(|p| p.is_file()) {
            let lit = |p: &Option<PathBuf>| match p {
                Some(p) => format!(
                    "Some(include_bytes!({:?}))",
                    p.canonicalize().unwrap().display().to_string()
                ),
                None => "None".to_string(),
            };
            let [a, m, a3, m3] = [0, 1, 2, 3].map(|i| lit(&paths[i]));
            rows.push_str(&format!(
                "    Library {{ platform: {platform:?}, allocator: {a}, arm: {m}, allocator3: {a3}, arm3: {m3} }},\n"
            ));
        }
    }
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    std::fs::write(
        out.join("libraries.rs"),
        format!("/// The generic robot libraries this eka-fmu carries (build.rs).\npub static LIBRARIES: &[Library] = &[\n{rows}];\n"),
    )
    .unwrap();
}
