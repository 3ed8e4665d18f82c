//! Writing FMUs: the unpacked directory and the `.fmu` zip of the same files, shared by
//! fmu-package (the registered models) and eka-fmu (a robot's pair).
//!
//! Every file is written to a new file and renamed over the old one: a process that has the old
//! library mapped (a test still running while `make fmus` runs again) keeps its pages instead of
//! reading a truncated, half-written file through them. The zip is written here (method
//! "stored", fixed timestamps) rather than by an external tool: no dependency on a `zip` binary
//! or crate, and byte-identical FMUs for identical inputs.

use eka_fmi2::state::crc32;
use std::path::{Path, PathBuf};

/// One file of an FMU: its path inside the archive (`/`-separated) and its bytes.
pub type File = (String, Vec<u8>);

/// Writes `<out>/<id>/` holding exactly `files` (anything else found there, such as a platform or
/// a resource an earlier run packaged, is removed) and `<out>/<id>.fmu`, a zip of the same files;
/// returns the zip's path and size.
pub fn write_fmu(out: &Path, id: &str, files: &[File]) -> Result<(PathBuf, usize), String> {
    let dir = out.join(id);
    for (name, bytes) in files {
        let path = dir.join(name);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|e| format!("{}: {e}", parent.display()))?;
        }
        write(&path, bytes)?;
    }
    remove_others(&dir, &dir, files)?;
    let refs: Vec<(&str, &[u8])> = files
        .iter()
        .map(|(n, b)| (n.as_str(), b.as_slice()))
        .collect();
    let zip = zip_stored(&refs)?;
    let fmu = out.join(format!("{id}.fmu"));
    write(&fmu, &zip)?;
    Ok((fmu, zip.len()))
}

/// Removes what is under `dir` (inside the FMU directory `root`) and not in `files`.
fn remove_others(root: &Path, dir: &Path, files: &[File]) -> Result<(), String> {
    let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for entry in entries {
        let path = entry.map_err(|e| format!("{}: {e}", dir.display()))?.path();
        let rel = path.strip_prefix(root).unwrap_or(&path);
        let rel = rel.to_string_lossy().replace('\\', "/");
        let removed = if path.is_dir() {
            if files.iter().any(|(n, _)| n.starts_with(&format!("{rel}/"))) {
                remove_others(root, &path, files)?;
                Ok(())
            } else {
                std::fs::remove_dir_all(&path)
            }
        } else if files.iter().any(|(n, _)| *n == rel) {
            Ok(())
        } else {
            std::fs::remove_file(&path)
        };
        removed.map_err(|e| format!("removing {}: {e}", path.display()))?;
    }
    Ok(())
}

/// Writes a new file and renames it over `path`.
pub fn write(path: &Path, bytes: &[u8]) -> Result<(), String> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".new{}", std::process::id()));
    std::fs::write(&tmp, bytes)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            format!("writing {}: {e}", path.display())
        })
}

/// A zip archive (PKWARE APPNOTE 6.3, no ZIP64) of the given files, method 0 ("stored"), dated
/// 1980-01-01 00:00. FMI 2.0 and 3.0 allow "stored" and "deflate".
pub fn zip_stored(files: &[(&str, &[u8])]) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    let mut central = Vec::new();
    const DOS_TIME: u16 = 0;
    const DOS_DATE: u16 = (1 << 5) | 1; // 1980-01-01
    for (name, data) in files {
        let size = u32::try_from(data.len()).map_err(|_| format!("{name}: too large for a zip"))?;
        let offset = u32::try_from(out.len()).map_err(|_| "archive too large".to_string())?;
        let crc = crc32(data);
        let n = u16::try_from(name.len()).map_err(|_| format!("{name}: name too long"))?;
        // Local file header.
        out.extend_from_slice(&0x0403_4b50u32.to_le_bytes());
        for v in [20u16, 0, 0, DOS_TIME, DOS_DATE] {
            out.extend_from_slice(&v.to_le_bytes()); // version, flags, method, time, date
        }
        for v in [crc, size, size] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&n.to_le_bytes());
        out.extend_from_slice(&0u16.to_le_bytes());
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(data);
        // Central directory entry.
        central.extend_from_slice(&0x0201_4b50u32.to_le_bytes());
        for v in [0x031Eu16, 20, 0, 0, DOS_TIME, DOS_DATE] {
            central.extend_from_slice(&v.to_le_bytes()); // made by (unix, 3.0), needed, ...
        }
        for v in [crc, size, size] {
            central.extend_from_slice(&v.to_le_bytes());
        }
        for v in [n, 0, 0, 0, 0] {
            central.extend_from_slice(&v.to_le_bytes()); // name, extra, comment, disk, int attr
        }
        let mode: u32 = if name.starts_with("binaries/") {
            0o100755
        } else {
            0o100644
        };
        central.extend_from_slice(&(mode << 16).to_le_bytes()); // external attributes
        central.extend_from_slice(&offset.to_le_bytes());
        central.extend_from_slice(name.as_bytes());
    }
    let cd_offset = u32::try_from(out.len()).map_err(|_| "archive too large".to_string())?;
    let cd_size = central.len() as u32;
    out.extend_from_slice(&central);
    out.extend_from_slice(&0x0605_4b50u32.to_le_bytes());
    let count = u16::try_from(files.len()).map_err(|_| "too many files".to_string())?;
    for v in [0u16, 0, count, count] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&cd_size.to_le_bytes());
    out.extend_from_slice(&cd_offset.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    Ok(out)
}

/// The bytes of the file `name` in a zip archive whose entries are "stored" (as [`zip_stored`]
/// writes them): the FMUs a system is made of are read back this way, to check that they are the
/// ones the tables describe. An entry compressed otherwise is refused, not inflated.
pub fn read_stored<'z>(zip: &'z [u8], name: &str) -> Result<&'z [u8], String> {
    let u16_at = |o: usize| {
        zip.get(o..o + 2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]) as usize)
    };
    let u32_at = |o: usize| {
        zip.get(o..o + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
    };
    let bad = || "not a zip archive (or a ZIP64 one)".to_string();
    // The end of central directory record: the last signature within its 22 bytes and comment.
    let eocd = (0..=zip.len().saturating_sub(22))
        .rev()
        .take(22 + 0xFFFF)
        .find(|&o| u32_at(o) == Some(0x0605_4b50))
        .ok_or_else(bad)?;
    let count = u16_at(eocd + 10).ok_or_else(bad)?;
    let mut at = u32_at(eocd + 16).ok_or_else(bad)?;
    for _ in 0..count {
        if u32_at(at) != Some(0x0201_4b50) {
            return Err(bad());
        }
        let field = |o: usize| u16_at(at + o).ok_or_else(bad);
        let (method, n, extra, comment) = (field(10)?, field(28)?, field(30)?, field(32)?);
        let size = u32_at(at + 20).ok_or_else(bad)?;
        let local = u32_at(at + 42).ok_or_else(bad)?;
        let entry = zip.get(at + 46..at + 46 + n).ok_or_else(bad)?;
        if entry == name.as_bytes() {
            if method != 0 {
                return Err(format!("{name}: compressed (method {method}), not stored"));
            }
            let data = local
                + 30
                + u16_at(local + 26).ok_or_else(bad)?
                + u16_at(local + 28).ok_or_else(bad)?;
            return zip.get(data..data + size).ok_or_else(bad);
        }
        at += 46 + n + extra + comment;
    }
    Err(format!("no {name} in the archive"))
}

/// The FMI 3.0 platform tuple (FMI 3.0 §2.5.1.1) of a platform.
pub fn fmi3_platform(platform: &str) -> &'static str {
    match platform {
        "win64" => "x86_64-windows",
        "darwin64" => "x86_64-darwin",
        "aarch64-linux" => "aarch64-linux",
        _ => "x86_64-linux",
    }
}

/// The platforms the packagers know, and the extension of a shared library there: the FMI 2.0
/// platform folders (FMI 2.0 §2.3: binaries/<platform>/<modelIdentifier>.<ext>), and
/// `aarch64-linux`, an FMI 3.0 platform tuple with no FMI 2.0 folder of its own (docs/fmi3.md:
/// FMI 2.0.4 and fmpy give 64-bit Linux on any processor the one folder `linux64`, which the
/// x86-64 library holds), so FMI 3.0 FMUs only.
pub const PLATFORMS: [(&str, &str); 4] = [
    ("linux64", "so"),
    ("win64", "dll"),
    ("darwin64", "dylib"),
    ("aarch64-linux", "so"),
];

/// The file extension of a shared library on a platform of [`PLATFORMS`] ("" for another).
pub fn extension(platform: &str) -> &'static str {
    PLATFORMS
        .iter()
        .find(|(p, _)| *p == platform)
        .map_or("", |p| p.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The directory holds exactly the files given, the stale ones of an earlier run removed.
    #[test]
    fn a_second_write_leaves_exactly_its_files() {
        let out = std::env::temp_dir().join(format!("eka-package-{}", std::process::id()));
        let f = |n: &str, b: &[u8]| (n.to_string(), b.to_vec());
        let first = [
            f("a.xml", b"1"),
            f("binaries/win64/M.dll", b"2"),
            f("resources/r.txt", b"3"),
        ];
        write_fmu(&out, "M", &first).unwrap();
        let second = [f("a.xml", b"4"), f("binaries/linux64/M.so", b"5")];
        let (fmu, len) = write_fmu(&out, "M", &second).unwrap();
        assert_eq!(std::fs::read(&fmu).unwrap().len(), len);
        let mut found = Vec::new();
        fn walk(root: &Path, d: &Path, found: &mut Vec<String>) {
            for e in std::fs::read_dir(d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    walk(root, &p, found);
                } else {
                    found.push(p.strip_prefix(root).unwrap().to_string_lossy().into_owned());
                }
            }
        }
        walk(&out.join("M"), &out.join("M"), &mut found);
        found.sort();
        assert_eq!(found, ["a.xml", "binaries/linux64/M.so"]);
        assert_eq!(std::fs::read(out.join("M/a.xml")).unwrap(), b"4");
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn stored_files_read_back_and_others_are_refused() {
        let zip = zip_stored(&[("a", b"one"), ("dir/b", b""), ("c", b"three")]).unwrap();
        assert_eq!(read_stored(&zip, "a").unwrap(), b"one");
        assert_eq!(read_stored(&zip, "dir/b").unwrap(), b"");
        assert_eq!(read_stored(&zip, "c").unwrap(), b"three");
        assert!(read_stored(&zip, "d").unwrap_err().contains("no d"));
        assert!(read_stored(&zip[..zip.len() - 30], "a").is_err());
        let mut deflated = zip.clone();
        deflated[8] = 8; // the first local header's method, and the central directory's:
        let cd = zip.len() - 22 - (3 * 46 + 1 + 5 + 1);
        deflated[cd + 10] = 8;
        assert!(
            read_stored(&deflated, "a")
                .unwrap_err()
                .contains("not stored")
        );
    }
}
