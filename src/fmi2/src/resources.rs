//! A library that serves whatever model its FMU's resources describe (a generic robot library):
//! the loader it registers, and the FMU's resources directory from fmi2Instantiate's
//! `fmuResourceLocation`.
//!
//! FMI 2.0 (§2.1.5, fmi2Instantiate) passes that directory as a URI (RFC 3986), in practice a
//! `file` URI: `file:///C:/temp/MyFMU/resources`, `file:/home/u/fmu/resources` (the short form
//! several importers pass), or with the authority `localhost`. Its path is percent-decoded; on
//! Windows, the `/` before a drive letter is dropped. Any other scheme, a remote host, or a
//! decoding that is not UTF-8 is refused with a message naming the URI.

use std::path::PathBuf;

use crate::ModelEntry;

/// What a library's exports serve.
pub enum Registry {
    /// These models, each found by its GUID.
    Models(&'static [&'static ModelEntry]),
    /// The model its FMU's resources describe, read at every instantiation.
    Resources(ResourceLoader),
}

/// Reads the model of an FMU from its resources directory: the entry (table, GUID derived from
/// everything read, constructor), or the reason it cannot (the file, what is wrong). Called at
/// every fmi2Instantiate of a generic library; the layer then checks the GUID.
pub type ResourceLoader = fn(&std::path::Path) -> Result<&'static ModelEntry, String>;

/// The local directory of a `file` URI.
pub fn resource_dir(uri: &str) -> Result<PathBuf, String> {
    let refuse = |why: &str| format!("fmuResourceLocation \"{uri}\": {why}");
    let Some(rest) = strip_prefix_ignore_case(uri, "file:") else {
        return Err(refuse("not a file URI (file:///path/to/resources)"));
    };
    let path = match rest.strip_prefix("//") {
        Some(after) => {
            let slash = after.find('/').unwrap_or(after.len());
            let host = &after[..slash];
            if !(host.is_empty() || host.eq_ignore_ascii_case("localhost")) {
                return Err(refuse(&format!("the host `{host}` is not this machine")));
            }
            &after[slash..]
        }
        None => rest,
    };
    if !path.starts_with('/') {
        return Err(refuse("the path is not absolute"));
    }
    let path = percent_decode(path).ok_or_else(|| refuse("bad percent-encoding or not UTF-8"))?;
    // `/C:/dir` names the drive on Windows; elsewhere the path is as it is.
    let b = path.as_bytes();
    let local = if cfg!(windows)
        && b.len() >= 3
        && b[0] == b'/'
        && b[1].is_ascii_alphabetic()
        && b[2] == b':'
    {
        &path[1..]
    } else {
        &path[..]
    };
    Ok(PathBuf::from(local))
}

fn strip_prefix_ignore_case<'a>(s: &'a str, prefix: &str) -> Option<&'a str> {
    let head = s.get(..prefix.len())?;
    head.eq_ignore_ascii_case(prefix)
        .then(|| &s[prefix.len()..])
}

fn percent_decode(s: &str) -> Option<String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = s.get(i + 1..i + 3)?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_uris_of_every_form_give_the_directory() {
        for uri in [
            "file:///tmp/my%20fmu/resources",
            "file:/tmp/my%20fmu/resources",
            "file://localhost/tmp/my%20fmu/resources",
            "FILE:///tmp/my%20fmu/resources",
        ] {
            assert_eq!(
                resource_dir(uri),
                Ok(PathBuf::from("/tmp/my fmu/resources")),
                "{uri}"
            );
        }
        assert_eq!(
            resource_dir("file:///t/%C3%A9t%C3%A9"),
            Ok(PathBuf::from("/t/été"))
        );
    }

    #[test]
    fn other_uris_are_refused_with_the_reason() {
        for (uri, why) in [
            ("http://host/r", "not a file URI"),
            ("/tmp/r", "not a file URI"),
            ("file://server/share/r", "host `server`"),
            ("file:relative/r", "not absolute"),
            ("file:///t/%zz", "percent-encoding"),
            ("file:///t/%C3", "percent-encoding"),
            ("file:///t/%", "percent-encoding"),
        ] {
            let e = resource_dir(uri).unwrap_err();
            assert!(e.contains(why) && e.contains(uri), "{uri}: {e}");
        }
    }
}
