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
    println!("cargo:rerun-if-changed=src");
    println!("cargo:rerun-if-changed=cbindgen.toml");
    let config = cbindgen::Config::from_file(format!("{crate_dir}/cbindgen.toml"))
        .expect("cbindgen.toml is readable and valid");
    cbindgen::Builder::new()
        .with_crate(&crate_dir)
        .with_config(config)
        .generate()
        .expect("cbindgen generates the header")
        .write_to_file(format!("{out_dir}/ekf_allocator.h"));
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        soname(&out_dir);
    }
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
