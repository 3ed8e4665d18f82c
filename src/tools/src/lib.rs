//! What the tools' binaries share.

/// "<CPU model name>, <n> cores", for the headers of the benchmark tables.
pub fn machine() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{model}, {cores} cores")
}

/// Generated blocks of Markdown files: the text between `<!-- NAME:begin -->` and
/// `<!-- NAME:end -->` belongs to the tool that writes it.
pub mod package;
pub mod ssp;

pub mod markdown {
    /// Replaces the block `name` of the file at `path` by `md` (the markers kept), or appends
    /// the block to the file when it has none.
    pub fn write_block(path: &str, name: &str, md: &str) -> std::io::Result<()> {
        let (begin, end) = (
            format!("<!-- {name}:begin -->"),
            format!("<!-- {name}:end -->"),
        );
        let old = std::fs::read_to_string(path).unwrap_or_default();
        let block = format!("{begin}\n{md}{end}");
        let new = match (old.find(&begin), old.find(&end)) {
            (Some(a), Some(b)) if b > a => {
                format!("{}{}{}", &old[..a], block, &old[b + end.len()..])
            }
            _ => format!("{old}{}{block}\n", if old.is_empty() { "" } else { "\n" }),
        };
        std::fs::write(path, new)
    }

    #[cfg(test)]
    mod tests {
        #[test]
        fn a_block_is_replaced_in_place_or_appended() {
            let dir = std::env::temp_dir().join(format!("eka-md-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let p = dir.join("a.md");
            let path = p.to_str().unwrap();
            std::fs::write(&p, "head\n<!-- t:begin -->\nold\n<!-- t:end -->\ntail\n").unwrap();
            super::write_block(path, "t", "new\n").unwrap();
            let s = std::fs::read_to_string(&p).unwrap();
            assert_eq!(s, "head\n<!-- t:begin -->\nnew\n<!-- t:end -->\ntail\n");
            super::write_block(path, "u", "x\n").unwrap();
            let s = std::fs::read_to_string(&p).unwrap();
            assert!(
                s.ends_with("tail\n\n<!-- u:begin -->\nx\n<!-- u:end -->\n"),
                "{s}"
            );
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }
}
