//! The generic robot libraries eka-fmu carries, embedded at build time: for each platform, the
//! directory where cargo built `src/robots/{allocator,arm,fmi3-allocator,fmi3-arm}` for it (`make fmus` sets
//! EKA_FMU_LIB_DIR_<platform> to mk/platforms.mk's LIB_<platform>; unset, the workspace's own
//! target directories of those builds). A platform whose four libraries are not all there is
//! left out, and `eka-fmu platforms` tells which it carries.

use std::path::PathBuf;

/// (platform, the target triple cargo builds it for, the libraries' file names: FMI 2.0
/// allocator and arm, FMI 3.0 allocator and arm).
const PLATFORMS: [(&str, &str, [&str; 4]); 2] = [
    (
        "linux64",
        "x86_64-unknown-linux-gnu",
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
];

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let target = std::env::var("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|_| manifest.join("../../target"));
    let mut rows = String::new();
    for (platform, triple, files) in PLATFORMS {
        let var = format!("EKA_FMU_LIB_DIR_{platform}");
        println!("cargo:rerun-if-env-changed={var}");
        let dir = std::env::var(&var)
            .map(PathBuf::from)
            .unwrap_or_else(|_| target.join(triple).join("release"));
        let paths = files.map(|f| dir.join(f));
        for p in &paths {
            println!("cargo:rerun-if-changed={}", p.display());
        }
        if paths.iter().all(|p| p.is_file()) {
            let [a, m, a3, m3] = paths.map(|p| p.canonicalize().unwrap().display().to_string());
            rows.push_str(&format!(
                "    Library {{ platform: {platform:?}, allocator: include_bytes!({a:?}), arm: include_bytes!({m:?}), \
                 allocator3: include_bytes!({a3:?}), arm3: include_bytes!({m3:?}) }},\n"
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
