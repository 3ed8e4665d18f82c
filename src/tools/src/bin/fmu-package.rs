//! Packages every registered model as an FMI 2.0 CS FMU, and keeps the top-level
//! modelDescription.xml current.
//!
//! ```text
//! fmu-package [--lib-dir [PLATFORM=]DIR | --platform PLATFORM]... [--out target/fmu] [ID...]
//! fmu-package --write-top-level     # regenerate ./modelDescription.xml
//! fmu-package --check-top-level     # exit 1 if it differs from the generated one
//! fmu-package --list                # modelIdentifier and GUID of each registered model
//! fmu-package --markdown ID         # the variables of model ID as a Markdown table
//! fmu-package --fmi3 [--lib-dir [PLATFORM=]DIR | --platform PLATFORM]... [--out target/fmu3] [ID...]
//! fmu-package --fmi3 --list         # modelIdentifier and instantiationToken of each FMI 3.0 FMU
//! fmu-package --ssp [--fmu-dir target/fmu] [--out <fmu-dir>/PaperSystem.ssp]
//! fmu-package --scenario            # the paper's scenario (Scenario::paper), for the masters
//! ```
//!
//! With `--scenario`, the scenario of §IV-B as the Python and C masters of the packaged FMUs read
//! it (tests/python/cosim.py, tests/platforms/scenario.c), so that they write it nowhere:
//! `q0 <q0_1> <q0_2> <q0_3>`, then one line `target <end time> <x> <y>` per movement (each target
//! holds from the previous end time), the floats as Rust prints them, which read back exactly.
//!
//! With `--ssp`, the paper's closed loop as an SSP 1.0 system ([`eka_tools::ssp`]): the
//! `EkfAllocator.fmu` and `PlanarArm.fmu` of `--fmu-dir`, each checked to hold the
//! modelDescription.xml its table writes, connected by name, with the arm at the folded start
//! and the allocator's target the first of [`Scenario::paper`], until the end of the first
//! movement.
//!
//! With `--fmi3`, the same models as FMI 3.0 CS FMUs (eka_fmi3): the FMI 3.0
//! modelDescription.xml, and each model's FMI 3.0 cdylib (src/fmus3/<id>, `[lib] name =
//! "<id>_fmi3"`, so as not to collide with the FMI 2.0 library in the same target directory),
//! DIR/lib<id>_fmi3.so on linux64, copied as `binaries/x86_64-linux/<id>.so` (FMI 3.0 platform
//! tuples: x86_64-windows/<id>.dll, x86_64-darwin/<id>.dylib); `<out>` defaults to target/fmu3.
//! FMI 3.0 also packages the clocked forms of [`CLOCKED`] (src/fmus3/<id>, the same
//! `ClockSpec` as there).
//!
//! For each model: `<out>/<id>/modelDescription.xml`, `<out>/<id>/binaries/<platform>/<id>.<ext>`
//! for every `--lib-dir PLATFORM=DIR` given: DIR is where cargo built that platform's libraries,
//! and each model's own cdylib (src/fmus/<id>, exporting that model alone) is DIR/lib<id>.so on
//! linux64, DIR/<id>.dll on win64, DIR/lib<id>.dylib on darwin64, copied as <id>.<ext>. A DIR
//! without `PLATFORM=` is linux64's, and with no `--lib-dir` at all linux64's is target/release.
//! `--platform PLATFORM` names the directory where the Makefile has cargo build it (linux64,
//! win64, aarch64-linux: `target/<target triple>/release`).
//! Then `<out>/<id>.fmu`, a zip of that directory with modelDescription.xml at its root
//! ([`eka_tools::package::write_fmu`]). A platform not given is removed from
//! `<out>/<id>/binaries/`, so the directory always holds what the zip holds.
//!
//! A robot's pair is written by `eka-fmu robot` (src/generator), not here.

use eka_core::alloc::Method;
use eka_core::scenario::Scenario;
use eka_fmi2::{validate_info, xml};
use eka_models::{REGISTRY, TOP_LEVEL_MODEL, find};
use eka_tools::package::{PLATFORMS, extension, fmi3_platform, read_stored, write_fmu};
use eka_tools::ssp::{Component, System};
use std::path::PathBuf;
use std::process::ExitCode;

/// The FMI 3.0 clocked forms, each also an FMU (src/fmus3/<id> exports the same spec).
static CLOCKED: [eka_fmi3::clock::ClockSpec; 1] = [eka_fmi3::clock::ClockSpec::sampled(
    &eka_models::ekf_allocator::ENTRY,
    "EkfAllocatorClocked",
    "Ts",
)];

/// What one FMU is made of: its identifier, XML, token, and the model's table to validate.
struct Package {
    id: &'static str,
    xml: String,
    guid: String,
    info: &'static eka_fmi2::ModelInfo,
}

fn packages(fmi3: bool) -> Vec<Package> {
    let plain = REGISTRY.iter().map(|e| Package {
        id: e.info().model_identifier,
        xml: if fmi3 {
            eka_fmi3::xml::model_description(e.info())
        } else {
            xml::model_description(e.info())
        },
        guid: if fmi3 {
            eka_fmi3::xml::instantiation_token(e.info())
        } else {
            e.guid().to_string()
        },
        info: e.info(),
    });
    let clocked = CLOCKED.iter().filter(|_| fmi3).map(|c| Package {
        id: c.model_identifier,
        xml: eka_fmi3::xml::clocked_model_description(c),
        guid: eka_fmi3::xml::clocked_token(c),
        info: c.entry.info(),
    });
    plain.chain(clocked).collect()
}

fn main() -> ExitCode {
    match run(std::env::args().skip(1).collect()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fmu-package: {e}");
            ExitCode::FAILURE
        }
    }
}

fn top_level_xml() -> Result<String, String> {
    let e = find(TOP_LEVEL_MODEL)
        .ok_or_else(|| format!("TOP_LEVEL_MODEL {TOP_LEVEL_MODEL} is not registered"))?;
    Ok(xml::model_description(e.info()))
}

fn run(args: Vec<String>) -> Result<(), String> {
    let mut libs: Vec<(&'static str, PathBuf)> = Vec::new();
    let mut out = None;
    let mut fmi3 = false;
    let mut ids = Vec::new();
    let mut it = args.into_iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--lib-dir" | "--platform" => {
                let v = it.next().ok_or_else(|| format!("{a} needs a value"))?;
                let v = if a == "--platform" {
                    format!("{v}={}", built_in(&v)?)
                } else {
                    v
                };
                let (platform, path) = parse_lib(&v)?;
                libs.retain(|(p, _)| *p != platform);
                libs.push((platform, path));
            }
            "--out" => out = Some(PathBuf::from(it.next().ok_or("--out needs a path")?)),
            "--fmi3" => fmi3 = true,
            "--ssp" => return paper_system(it.collect()),
            "--scenario" => {
                let s = Scenario::paper(Method::Ekf2);
                let q0: Vec<String> = s.q0.iter().map(|v| format!("{v:?}")).collect();
                println!("q0 {}", q0.join(" "));
                for (end, y) in &s.targets {
                    println!("target {end:?} {:?} {:?}", y.x, y.y);
                }
                return Ok(());
            }
            "--write-top-level" => {
                std::fs::write("modelDescription.xml", top_level_xml()?)
                    .map_err(|e| format!("writing modelDescription.xml: {e}"))?;
                return Ok(());
            }
            "--check-top-level" => {
                let committed = std::fs::read_to_string("modelDescription.xml")
                    .map_err(|e| format!("reading modelDescription.xml: {e}"))?;
                return if committed == top_level_xml()? {
                    Ok(())
                } else {
                    Err(format!(
                        "modelDescription.xml differs from the generated one of {TOP_LEVEL_MODEL}; \
                         run `make model-description`"
                    ))
                };
            }
            "--markdown" => {
                let id = it.next().ok_or("--markdown needs a model identifier")?;
                let e = find(&id).ok_or_else(|| format!("no registered model {id}"))?;
                print!("{}", xml::markdown_variables(e.info()));
                return Ok(());
            }
            "--list" => {
                // After --fmi3: the FMI 3.0 FMUs (the clocked forms too) and their tokens.
                for p in packages(fmi3) {
                    println!("{} {}", p.id, p.guid);
                }
                return Ok(());
            }
            s if s.starts_with('-') => return Err(format!("unknown option {s}")),
            _ => ids.push(a),
        }
    }
    if libs.is_empty() {
        libs.push(("linux64", "target/release".into()));
    }
    let out = out.unwrap_or_else(|| if fmi3 { "target/fmu3" } else { "target/fmu" }.into());
    if !fmi3 && let Some((p, _)) = libs.iter().find(|(p, _)| *p == "aarch64-linux") {
        return Err(format!(
            "--lib-dir {p}=...: an FMI 3.0 platform only (FMI 2.0 has no folder for it beside \
             linux64's x86-64 library)"
        ));
    }
    let all = packages(fmi3);
    for p in &all {
        let id = p.id;
        if !ids.is_empty() && !ids.iter().any(|i| i == id) {
            continue;
        }
        validate_info(p.info).map_err(|p| format!("{id}: {}", p.join("; ")))?;
        let mut files = vec![(
            "modelDescription.xml".to_string(),
            p.xml.clone().into_bytes(),
        )];
        for (platform, dir) in &libs {
            let path = dir.join(if fmi3 {
                library_file(platform, &format!("{id}_fmi3"))
            } else {
                library_file(platform, id)
            });
            let bytes = std::fs::read(&path).map_err(|e| {
                format!(
                    "reading {} (the {id} library for {platform}): {e}",
                    path.display()
                )
            })?;
            let folder = if fmi3 {
                fmi3_platform(platform)
            } else {
                platform
            };
            let ext = extension(platform);
            files.push((format!("binaries/{folder}/{id}.{ext}"), bytes));
        }
        let (fmu, len) = write_fmu(&out, id, &files)?;
        println!("{} ({len} bytes, GUID {})", fmu.display(), p.guid);
    }
    if let Some(missing) = ids.iter().find(|i| !all.iter().any(|p| p.id == i.as_str())) {
        return Err(format!("no registered model {missing}"));
    }
    Ok(())
}

/// `--ssp [--fmu-dir DIR] [--out PATH]`: writes PaperSystem.ssp.
fn paper_system(args: Vec<String>) -> Result<(), String> {
    let (mut dir, mut out) = (PathBuf::from("target/fmu"), None);
    let mut it = args.into_iter();
    while let Some(a) = it.next() {
        let mut value = || it.next().ok_or(format!("{a} needs a path"));
        match a.as_str() {
            "--fmu-dir" => dir = value()?.into(),
            "--out" => out = Some(PathBuf::from(value()?)),
            s => return Err(format!("--ssp: unknown option {s}")),
        }
    }
    let out = out.unwrap_or_else(|| dir.join("PaperSystem.ssp"));
    let scenario = Scenario::paper(Method::Ekf2);
    let (end, target) = scenario.targets[0];
    let read = |id: &str| -> Result<(&'static eka_fmi2::ModelInfo, Vec<u8>), String> {
        let info = find(id)
            .ok_or_else(|| format!("no registered model {id}"))?
            .info();
        let path = dir.join(format!("{id}.fmu"));
        let fmu = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let held = read_stored(&fmu, "modelDescription.xml")
            .map_err(|e| format!("{}: {e}", path.display()))?;
        if held != xml::model_description(info).as_bytes() {
            return Err(format!(
                "{}: its modelDescription.xml is not the one the {id} table writes: run `make fmus`",
                path.display()
            ));
        }
        Ok((info, fmu))
    };
    let (arm, arm_fmu) = read("PlanarArm")?;
    let (alloc, alloc_fmu) = read("EkfAllocator")?;
    let system = System {
        name: "PaperSystem",
        description: "Evain et al. ACC 2016 §IV-B: EKF allocator driving the 3-link planar arm \
                      from the folded start to the first target",
        tool: "fmu-package --ssp (src/tools)",
        components: [
            Component {
                name: arm.model_identifier,
                info: arm,
                fmu: &arm_fmu,
                bound: (1..=3)
                    .map(|i| (format!("q0[{i}]"), scenario.q0[i - 1]))
                    .collect(),
            },
            Component {
                name: alloc.model_identifier,
                info: alloc,
                fmu: &alloc_fmu,
                bound: vec![("y_ref[1]".into(), target.x), ("y_ref[2]".into(), target.y)],
            },
        ],
        stop_time: end,
        steps_per_sample: 1,
    };
    let len = eka_tools::ssp::write(&system, &out)?;
    println!("{} ({len} bytes)", out.display());
    Ok(())
}

/// The file name cargo gives the cdylib of model `id` (its `[lib] name`) on `platform`.
fn library_file(platform: &str, id: &str) -> String {
    match platform {
        "win64" => format!("{id}.dll"),
        _ => format!("lib{id}.{}", extension(platform)),
    }
}

/// Where `make lib-<platform>` (and `lib3-<platform>`) has cargo build a platform's libraries:
/// `--platform P` is `--lib-dir P=target/<P's target triple>/release`, under `target/zig` for
/// the platforms cargo-zigbuild builds (the Makefile's ZIGBUILD: a target directory of its own,
/// so that its zig-linked host build scripts and proc macros do not replace the plain build's).
fn built_in(platform: &str) -> Result<String, String> {
    let dir = match platform {
        "linux64" => "zig/x86_64-unknown-linux-gnu",
        "win64" => "x86_64-pc-windows-gnu",
        "aarch64-linux" => "zig/aarch64-unknown-linux-gnu",
        p => {
            return Err(format!(
                "--platform {p}: no build of it (linux64, win64, aarch64-linux)"
            ));
        }
    };
    Ok(format!("target/{dir}/release"))
}

/// `PLATFORM=DIR`, or a bare DIR (linux64's).
fn parse_lib(arg: &str) -> Result<(&'static str, PathBuf), String> {
    let Some((platform, path)) = arg.split_once('=') else {
        return Ok(("linux64", arg.into()));
    };
    let (platform, _) = PLATFORMS
        .iter()
        .find(|(p, _)| *p == platform)
        .ok_or_else(|| {
            let known: Vec<&str> = PLATFORMS.iter().map(|p| p.0).collect();
            format!(
                "--lib-dir {arg}: unknown platform {platform} (known: {})",
                known.join(", ")
            )
        })?;
    Ok((platform, path.into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lib_arguments_name_their_platform() {
        assert_eq!(
            parse_lib("win64=a/b.dll"),
            Ok(("win64", PathBuf::from("a/b.dll")))
        );
        assert_eq!(
            parse_lib("a/lib.so"),
            Ok(("linux64", PathBuf::from("a/lib.so")))
        );
        assert!(
            parse_lib("win32=a.dll")
                .unwrap_err()
                .contains("unknown platform win32")
        );
        assert_eq!(
            built_in("win64").as_deref(),
            Ok("target/x86_64-pc-windows-gnu/release")
        );
        assert_eq!(
            built_in("linux64").as_deref(),
            Ok("target/zig/x86_64-unknown-linux-gnu/release")
        );
        assert!(built_in("darwin64").is_err());
        assert_eq!(extension("darwin64"), "dylib");
        assert_eq!(library_file("linux64", "PlanarArm"), "libPlanarArm.so");
        assert_eq!(library_file("win64", "PlanarArm"), "PlanarArm.dll");
        assert_eq!(library_file("darwin64", "PlanarArm"), "libPlanarArm.dylib");
        assert_eq!(fmi3_platform("linux64"), "x86_64-linux");
        assert_eq!(fmi3_platform("win64"), "x86_64-windows");
        assert_eq!(fmi3_platform("darwin64"), "x86_64-darwin");
        assert_eq!(fmi3_platform("aarch64-linux"), "aarch64-linux");
        assert_eq!(
            library_file("aarch64-linux", "PlanarArm"),
            "libPlanarArm.so"
        );
    }
}
