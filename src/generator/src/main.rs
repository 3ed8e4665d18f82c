//! `eka-fmu`: see the library's documentation ([`eka_fmu`]) and `eka-fmu --help`.

use eka_fmu::{
    LIBRARIES, RobotRequest, USAGE, format_tips, list_tips, robot_pair, under_actuated, write_pair,
    write_system,
};
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line per error (the tests and `make robot-fmus` read the first).
            eprintln!("eka-fmu: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: &[String]) -> Result<(), String> {
    match args.first().map(String::as_str) {
        Some("robot") => {
            let req = RobotRequest::parse(&args[1..])?;
            let pair = robot_pair(&req, LIBRARIES)?;
            if let Some(w) = under_actuated(&pair.robot) {
                eprintln!("eka-fmu: {w}");
            }
            if req.check {
                return Ok(());
            }
            let out = req.out_dir();
            for (path, len, guid) in write_pair(&pair, &out)? {
                println!("{} ({len} bytes, GUID {guid})", path.display());
            }
            if req.ssp {
                let (path, len) = write_system(&pair, &req.name, &out)?;
                println!("{} ({len} bytes)", path.display());
            }
            Ok(())
        }
        Some("tips") => {
            let [dir] = &args[1..] else {
                return Err(format!("tips takes one folder\n{USAGE}"));
            };
            let dir = std::path::Path::new(dir);
            print!("{}", format_tips(dir, &list_tips(dir)?));
            Ok(())
        }
        Some("platforms") => {
            // The platforms of FMI 2.0 pairs (their folder names); with --fmi 3, of FMI 3.0 pairs
            // (their platform tuples).
            let fmi3 = args.get(1).map(String::as_str) == Some("--fmi")
                && args.get(2).map(String::as_str) == Some("3");
            for l in LIBRARIES {
                match (fmi3, l.allocator.is_some(), l.allocator3.is_some()) {
                    (false, true, _) => println!("{}", l.platform),
                    (true, _, true) => println!("{}", eka_fmu::fmi3_platform(l.platform)),
                    _ => {}
                }
            }
            Ok(())
        }
        Some("--help" | "-h" | "help") => {
            println!("{USAGE}");
            Ok(())
        }
        _ => Err(USAGE.into()),
    }
}
