//! Generates the C header of the crate's native API (`extern "C"` functions outside the FMI
//! exports) into OUT_DIR; a test compares it with the committed include/ekf_allocator.h, and
//! `make header` copies it there.
//!
//! On Linux it also gives the cdylib a versioned soname (`make install` installs the usual
//! symlinks to it), and links that name to the library in the profile directory, so that a
//! program linked in-tree with `-Ltarget/release -lekf_allocator` finds it at run time.

fn main() {
    let crate_dir = std::env::var("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR");
    let out_dir = std::env::var("OUT_DIR").expect("OUT_DIR");
    println!("cargo:rerun-if-changed=src/capi");
    println!("cargo:rerun-if-changed=cbindgen.toml");
    // The C enums of the header are the core's (cbindgen.toml: parse_deps, include eka-core).
    println!("cargo:rerun-if-changed=src/core/src");
    // EkaRobotConfig takes the chain allocator's tuning values (eka_chain::robot::TUNING).
    println!("cargo:rerun-if-changed=src/chain/src");
    let config = cbindgen::Config::from_file(format!("{crate_dir}/cbindgen.toml"))
        .expect("cbindgen.toml is readable and valid");
    let config_rs = format!("{out_dir}/config.rs");
    std::fs::write(&config_rs, config_structs()).expect("OUT_DIR is writable");
    cbindgen::Builder::new()
        .with_crate(&crate_dir)
        .with_src(&config_rs)
        .with_config(config)
        .generate()
        .expect("cbindgen generates the header")
        .write_to_file(format!("{out_dir}/ekf_allocator.h"));
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        soname(&out_dir);
    }
}

/// The order of EkaConfig's tuning fields in the releases so far (the ABI): a table entry not in
/// this list is appended at the end, after `gradient_gain`, so that adding a tuning value keeps
/// every earlier field where it was. Entries name `eka_core::params` values; `@` marks the C
/// API's own fields.
const FIELD_ORDER: [&str; 21] = [
    "method",
    "@n_joints",
    "@lengths",
    "Ts",
    "Kw",
    "qd_sat",
    "w_sat",
    "w_saturation",
    "Q",
    "P0",
    "R_model",
    "R_square",
    "R_sat",
    "F",
    "null_space",
    "k_scale",
    "clamp_state",
    "dls_lambda",
    "dls_lambda_max",
    "dls_sigma_eps",
    "gradient_gain",
];

/// The C type and the code prefix of an enumerated tuning value's type (cbindgen.toml renames
/// the core's enums to these names).
fn c_enum(type_name: &str) -> (&'static str, &'static str) {
    match type_name {
        "Method" => ("EkaMethod", "EKA_METHOD"),
        "NullSpaceMode" => ("EkaNullSpace", "EKA_NULL_SPACE"),
        "WSaturation" => ("EkaWSaturation", "EKA_W_SATURATION"),
        t => panic!(
            "build.rs: give the enum {t} its C name here and in cbindgen.toml's [export.rename]"
        ),
    }
}

/// The order of EkaRobotConfig's fields (new in 0.2.1: later values are appended, as for
/// EkaConfig). Tuning names are `eka_core::params` values; `@` marks the robot's own fields.
const ROBOT_FIELD_ORDER: [&str; 24] = [
    "@n_joints",
    "method",
    "Ts",
    "Kw",
    "w_sat",
    "Q",
    "P0",
    "R_model",
    "R_square",
    "R_sat",
    "F",
    "k_scale",
    "dls_lambda",
    "dls_lambda_max",
    "dls_sigma_eps",
    "gradient_gain",
    "null_space",
    "w_saturation",
    "clamp_state",
    "@qd_sat",
    "@gravity",
    "@t_v",
    "@limit_margin",
    "@joint_limits",
];

/// One C struct of tuning fields: its name and documentation, its fields' order, the C API's own
/// fields (a name and its documented declaration), and which Real tuning values it has.
struct StructSpec {
    name: &'static str,
    doc: &'static str,
    order: &'static [&'static str],
    own: &'static [(&'static str, &'static str)],
    reals: fn(&str) -> bool,
    /// How the defaults are filled in, for struct_size's documentation.
    fill: &'static str,
}

const CONFIG: StructSpec = StructSpec {
    name: "EkaConfig",
    doc: "/// Everything that defines an allocator: the arm, the allocation method and its tuning, and the\n\
          /// velocity-loop gain. Lengths in m, times in s, angles in rad.\n\
          ///\n\
          /// Fill it with `eka_config_default` and change what you need: the crate's defaults are the\n\
          /// paper's arm (3 links of 0.4 m) and tuning. Plain data: copy it freely, it owns nothing.\n\
          /// Each tuning field is the core's value of the same name (error messages use that name).\n",
    order: &FIELD_ORDER,
    own: &[
        (
            "n_joints",
            "    /// The number of joints n, 1 to `EKA_MAX_JOINTS`.\n    pub n_joints: u32,\n",
        ),
        (
            "lengths",
            "    /// Link lengths (m), finite and > 0; only the first `n_joints` are read.\n\
             \x20   pub lengths: [f64; EKA_MAX_JOINTS],\n",
        ),
    ],
    reals: |_| true,
    fill: "eka_config_default(&cfg, sizeof cfg)",
};

const ROBOT_CONFIG: StructSpec = StructSpec {
    name: "EkaRobotConfig",
    doc: "/// Everything that defines an allocator on an `EkaRobot`: the method and its tuning, the\n\
          /// per-joint rate bounds, gravity, the velocity loop and the joint-limit rows: the parameters\n\
          /// of the robot's `<Name>Allocator` FMU, under the same names.\n\
          ///\n\
          /// Fill it with `eka_robot_config_default(robot, &cfg, sizeof cfg)` (the robot FMU's\n\
          /// defaults) and change what you need. Plain data: copy it freely, it owns nothing.\n",
    order: &ROBOT_FIELD_ORDER,
    own: &[
        (
            "n_joints",
            "    /// The robot's number of joints n (`eka_robot_n_joints`), as `eka_robot_config_default`\n\
             \x20   /// sets it: an allocator is refused for a robot of another n.\n\
             \x20   pub n_joints: u32,\n",
        ),
        (
            "qd_sat",
            "    /// The rate bound of each joint (rad/s, m/s for a prismatic one), finite and > 0; only the\n\
             \x20   /// first `n_joints` are read. The default is the joint's URDF velocity limit (the tuning\n\
             \x20   /// tables' q̇_sat where the URDF gives none).\n\
             \x20   pub qd_sat: [f64; EKA_ROBOT_MAX_JOINTS],\n",
        ),
        (
            "gravity",
            "    /// Gravity (m/s², in the chain's root frame) of the gravity compensation, finite; all zero:\n\
             \x20   /// none. The default is (0, 0, -9.81).\n\
             \x20   pub gravity: [f64; 3],\n",
        ),
        (
            "t_v",
            "    /// Time constant (s) of the mass-scaled velocity loop tau = M(q)(dq/Ts - qd)/T_v + g(q),\n\
             \x20   /// finite and above Ts/2 (the loop is unstable for Ts/T_v >= 2); 0: the diagonal gain\n\
             \x20   /// tau_i = Kw (dq_i/Ts - qd_i) + g_i(q). The default is 1.25 Ts at the default Ts (1 ms).\n\
             \x20   pub t_v: f64,\n",
        ),
        (
            "limit_margin",
            "    /// Distance (rad or m) the EKF's joint-limit rows keep from each finite position limit,\n\
             \x20   /// finite and >= 0.\n\
             \x20   pub limit_margin: f64,\n",
        ),
        (
            "joint_limits",
            "    /// Joint position limits as rows of the EKF: 1 yes, 0 no (the baselines have none); any\n\
             \x20   /// other value is refused.\n\
             \x20   pub joint_limits: u8,\n",
        ),
    ],
    reals: |name| eka_chain::robot::TUNING.contains(&name),
    fill: "eka_robot_config_default(r, &cfg, sizeof cfg)",
};

/// `EkaConfig` and `EkaRobotConfig` with their accessors.
fn config_structs() -> String {
    let mut o = String::from(
        "// Written by build.rs from eka_core::params (the tuning tables): do not edit.\n\n",
    );
    o.push_str(&config_struct(&CONFIG));
    o.push('\n');
    o.push_str(&config_struct(&ROBOT_CONFIG));
    o
}

/// A struct of `spec` and its accessors by table index, written from `eka_core::params`: one
/// field per tuning value (its core name in lower case), documented from its description, unit
/// and rule. src/capi includes it; cbindgen reads it into the header.
fn config_struct(spec: &StructSpec) -> String {
    use eka_core::params::{BOOLS, ENUMS, REAL};
    use std::fmt::Write;
    enum F {
        Real(usize),
        Enum(usize),
        Bool(usize),
        Own(&'static str),
    }
    let find = |name: &str| -> F {
        if let Some(own) = name.strip_prefix('@') {
            let decl = spec
                .own
                .iter()
                .find(|(n, _)| *n == own)
                .unwrap_or_else(|| panic!("build.rs: {} has no own field {own}", spec.name));
            return F::Own(decl.1);
        }
        REAL.iter()
            .position(|p| p.name == name && (spec.reals)(name))
            .map(F::Real)
            .or_else(|| ENUMS.iter().position(|p| p.name == name).map(F::Enum))
            .or_else(|| BOOLS.iter().position(|p| p.name == name).map(F::Bool))
            .unwrap_or_else(|| {
                panic!(
                    "build.rs: the field order of {} names {name}, which it does not take",
                    spec.name
                )
            })
    };
    let mut fields: Vec<F> = spec.order.iter().map(|n| find(n)).collect();
    let listed = |n: &str| spec.order.contains(&n);
    fields.extend(
        (0..REAL.len())
            .filter(|&k| !listed(REAL[k].name) && (spec.reals)(REAL[k].name))
            .map(F::Real),
    );
    fields.extend(
        (0..ENUMS.len())
            .filter(|&k| !listed(ENUMS[k].name))
            .map(F::Enum),
    );
    fields.extend(
        (0..BOOLS.len())
            .filter(|&k| !listed(BOOLS[k].name))
            .map(F::Bool),
    );
    let lower = |n: &str| n.to_lowercase();
    let name = spec.name;
    let mut o = format!(
        "{}#[repr(C)]\n#[derive(Clone, Copy, Debug, PartialEq)]\npub struct {name} {{\n\
         \x20   /// `sizeof({name})` as the caller was compiled. `{}`\n\
         \x20   /// sets it from its size argument; a caller filling the struct by hand sets it itself. A\n\
         \x20   /// library whose struct has another size (a header from another version) refuses it with\n\
         \x20   /// `EKA_INVALID_CONFIG` instead of reading past or short of the caller's memory.\n\
         \x20   pub struct_size: u32,\n",
        spec.doc, spec.fill
    );
    for f in &fields {
        match *f {
            F::Own(decl) => o.push_str(decl),
            F::Real(k) => {
                let p = &REAL[k];
                let unit = p.unit.map(|u| format!(" ({u})")).unwrap_or_default();
                let _ = writeln!(
                    o,
                    "    /// {}{unit}: {}.",
                    p.description,
                    p.rule.text().trim_start_matches("must be ")
                );
                if p.len() > 1 {
                    let names: Vec<String> = (0..p.len()).map(|i| p.element_name(i)).collect();
                    let _ = writeln!(
                        o,
                        "    /// One value per EKF state block (dq, dq^2, dy): {}.",
                        names.join(", ")
                    );
                    let _ = writeln!(o, "    pub {}: [f64; {}],", lower(p.name), p.len());
                } else {
                    let _ = writeln!(o, "    pub {}: f64,", lower(p.name));
                }
            }
            F::Enum(k) => {
                let p = &ENUMS[k];
                let (ty, prefix) = c_enum(p.type_name);
                let _ = writeln!(
                    o,
                    "    /// {}: one of the `{prefix}_*` codes of `{ty}` (anything else is refused).",
                    p.description
                );
                let _ = writeln!(o, "    pub {}: {ty},", lower(p.name));
            }
            F::Bool(k) => {
                let p = &BOOLS[k];
                let _ = writeln!(o, "    /// {}: 1 yes, 0 no.", p.description);
                let _ = writeln!(
                    o,
                    "    /// Any other value is refused: a byte rather than a C `bool`, so that no bit"
                );
                let _ = writeln!(o, "    /// pattern is undefined behaviour.");
                let _ = writeln!(o, "    pub {}: u8,", lower(p.name));
            }
        }
    }
    let _ = writeln!(
        o,
        "}}\n\n/// The fields of the tuning tables, by their index in `eka_core::params`.\nimpl {name} {{"
    );
    let arms = |o: &mut String, sig: &str, items: Vec<String>, fallback: &str| {
        let _ = writeln!(o, "    {sig} {{\n        match k {{");
        for it in items {
            let _ = writeln!(o, "            {it},");
        }
        let _ = writeln!(
            o,
            "            _ => unreachable!(\"{fallback} {{k}} in {name}\"),\n        }}\n    }}"
        );
    };
    let real = |m: &str| -> Vec<String> {
        REAL.iter()
            .enumerate()
            .filter(|(_, p)| (spec.reals)(p.name))
            .map(|(k, p)| {
                let f = lower(p.name);
                if p.len() > 1 {
                    format!("{k} => &{m}self.{f}[..]")
                } else if m.is_empty() {
                    format!("{k} => std::slice::from_ref(&self.{f})")
                } else {
                    format!("{k} => std::slice::from_mut(&mut self.{f})")
                }
            })
            .collect()
    };
    arms(
        &mut o,
        "pub(crate) fn real_field(&self, k: usize) -> &[f64]",
        real(""),
        "no Real tuning value",
    );
    arms(
        &mut o,
        "pub(crate) fn real_field_mut(&mut self, k: usize) -> &mut [f64]",
        real("mut "),
        "no Real tuning value",
    );
    let named = |names: Vec<String>, m: &str| -> Vec<String> {
        names
            .iter()
            .enumerate()
            .map(|(k, f)| format!("{k} => &{m}self.{f}"))
            .collect()
    };
    let enums: Vec<String> = ENUMS.iter().map(|p| lower(p.name)).collect();
    let bools: Vec<String> = BOOLS.iter().map(|p| lower(p.name)).collect();
    arms(
        &mut o,
        "pub(crate) fn enum_field(&self, k: usize) -> &i32",
        named(enums.clone(), ""),
        "no enumerated tuning value",
    );
    arms(
        &mut o,
        "pub(crate) fn enum_field_mut(&mut self, k: usize) -> &mut i32",
        named(enums, "mut "),
        "no enumerated tuning value",
    );
    arms(
        &mut o,
        "pub(crate) fn bool_field(&self, k: usize) -> &u8",
        named(bools.clone(), ""),
        "no Boolean tuning value",
    );
    arms(
        &mut o,
        "pub(crate) fn bool_field_mut(&mut self, k: usize) -> &mut u8",
        named(bools, "mut "),
        "no Boolean tuning value",
    );
    // The code prefixes of the enumerated values, for the messages.
    let _ = writeln!(
        o,
        "\n    /// The C code prefix of enumerated tuning value k (`EKA_METHOD` for `method`)."
    );
    let prefixes: Vec<String> = ENUMS
        .iter()
        .enumerate()
        .map(|(k, p)| format!("{k} => \"{}\"", c_enum(p.type_name).1))
        .collect();
    arms(
        &mut o,
        "pub(crate) fn enum_prefix(k: usize) -> &'static str",
        prefixes,
        "no enumerated tuning value",
    );
    o.push_str("}\n");
    o
}

/// The soname follows Cargo's compatibility rule: libekf_allocator.so.<major>, and while the
/// major version is 0, libekf_allocator.so.0.<minor> (a 0.x minor release may break the ABI).
fn soname(#[cfg_attr(not(unix), allow(unused))] out_dir: &str) {
    let major = std::env::var("CARGO_PKG_VERSION_MAJOR").expect("CARGO_PKG_VERSION_MAJOR");
    let minor = std::env::var("CARGO_PKG_VERSION_MINOR").expect("CARGO_PKG_VERSION_MINOR");
    let name = if major == "0" {
        format!("libekf_allocator.so.0.{minor}")
    } else {
        format!("libekf_allocator.so.{major}")
    };
    println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,{name}");
    // OUT_DIR is <profile dir>/build/<package>-<hash>/out; the link may precede the library.
    #[cfg(unix)]
    if let Some(profile_dir) = std::path::Path::new(out_dir).ancestors().nth(3) {
        let link = profile_dir.join(&name);
        let _ = std::fs::remove_file(&link);
        let _ = std::os::unix::fs::symlink("libekf_allocator.so", &link);
    }
}
