//! `eka-fmu`: see the library's documentation ([`eka_fmu`]) and `eka-fmu --help`.

use eka_fmu::{LIBRARIES, RobotRequest, USAGE, robot_pair, write_pair};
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
            if req.check {
                return Ok(());
            }
            for (path, len, guid) in write_pair(&pair, &req.out_dir())? {
                println!("{} ({len} bytes, GUID {guid})", path.display());
            }
            Ok(())
        }
        Some("platforms") => {
            for l in LIBRARIES {
                println!("{}", l.platform);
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
