//! The paper's closed loop (§IV-B), native: `cargo run --release --example paper_loop`
//! (`-- --help` for the options). Prints one row per method, with the columns of the fmpy demo's
//! `out/summary.txt`: err@31s and err@62s (|y − target| at the end of each movement, m),
//! max|y2| (the largest v_r excursion, m), max|qd| (the largest measured joint rate, rad/s),
//! max|dq|/Ts (the largest commanded one), wall_s and rtf (the loop's wall time and real-time
//! factor).

use eka_core::alloc::{Method, NullSpaceMode, WSaturation};
use eka_core::scenario::{self, Plant, Scenario};
use std::io::Write;
use std::time::Instant;

fn main() {
    if let Err(e) = real_main() {
        eprintln!("paper_loop: {e}");
        std::process::exit(2);
    }
}

const HELP: &str = "\
The paper's closed loop (Evain et al., ACC 2016, §IV-B), native: folded start q = (0, π, π),
target (−1.2, 0) m until 31 s, then (0, 0) until 62 s, Ts = 1 ms, the arm's dynamics.

usage: cargo run --release --example paper_loop -- [OPTIONS]

  --method NAME        the allocator: ekf2 (the paper's, default), ekf1, pinv, transpose, dls,
                       dls-adaptive, nullspace-gradient, or all (every one, one row each)
  --csv PATH           every 1 ms sample into PATH: t,q1..q3,qd1..qd3,tau1..tau3,y1,y2,yref1,
                       yref2,dq1..dq3 (out/results.csv's columns after `method`); with several
                       methods one file each, PATH-<method>.csv
  --kinematic          the arm follows q̇ = Δq/Ts exactly (no dynamics)
  --w-sat-norm         saturate w by its norm instead of per component
  --w-sat X            the bound on w in m (default 0.0075; the paper's: 0.015)
EKF tuning (see docs/paper-notes.md):
  --null-space MODE    k of eq. (22): literal (null space of M), project-j (default), zero
  --r-sat X, --r-model X, --r-square X, --p0 X
  --q X                process noise of every block; --q1 X, --q2 X, --q3 X one block each
  -h, --help           this text

Columns: err@31s, err@62s: |y − target| at the end of each movement (m); max|y2|: the largest
v_r excursion (m); max|qd|: the largest measured joint rate (rad/s); max|dq|/Ts: the largest
commanded one (never above q̇sat = 10 rad/s); wall_s, rtf: wall time and real-time factor.
";

fn real_main() -> Result<(), String> {
    let mut args = std::env::args().skip(1);
    let mut methods = vec![Method::Ekf2];
    let mut csv: Option<String> = None;
    let mut scen = Scenario::paper(Method::Ekf2);
    let num = |v: Option<String>, name: &str| -> Result<f64, String> {
        v.ok_or(format!("{name} needs a value"))?
            .parse::<f64>()
            .map_err(|e| format!("{name}: {e}"))
    };
    while let Some(a) = args.next() {
        let t = &mut scen.controller.alloc.ekf;
        match a.as_str() {
            "--method" => {
                let v = args.next().ok_or("--method needs a value")?;
                methods = if v == "all" {
                    Method::ALL.to_vec()
                } else {
                    vec![Method::from_name(&v).ok_or_else(|| {
                        let names: Vec<_> = Method::ALL.iter().map(|m| m.name()).collect();
                        format!("unknown method {v:?}; one of {}, or all", names.join(", "))
                    })?]
                };
            }
            "--csv" => csv = Some(args.next().ok_or("--csv needs a path")?),
            "--null-space" => {
                t.null_space = match args.next().as_deref() {
                    Some("literal") => NullSpaceMode::LiteralM,
                    Some("project-j") => NullSpaceMode::ProjectJ,
                    Some("zero") => NullSpaceMode::Zero,
                    other => {
                        return Err(format!(
                            "unknown null-space mode {other:?}; one of literal, project-j, zero"
                        ));
                    }
                }
            }
            "--kinematic" => scen.plant = Plant::Kinematic,
            "--w-sat-norm" => scen.controller.alloc.w_saturation = WSaturation::Norm,
            "--w-sat" => scen.controller.alloc.w_sat = num(args.next(), &a)?,
            "--r-sat" => t.r_sat = num(args.next(), &a)?,
            "--r-model" => t.r_model = num(args.next(), &a)?,
            "--r-square" => t.r_square = num(args.next(), &a)?,
            "--q" => t.q = [num(args.next(), &a)?; 3],
            "--q1" => t.q[0] = num(args.next(), &a)?,
            "--q2" => t.q[1] = num(args.next(), &a)?,
            "--q3" => t.q[2] = num(args.next(), &a)?,
            "--p0" => t.p0 = num(args.next(), &a)?,
            "--help" | "-h" => {
                print!("{HELP}");
                return Ok(());
            }
            other => return Err(format!("unknown argument {other}; see --help")),
        }
    }
    println!(
        "{:<20} {:>10} {:>10} {:>10} {:>10} {:>11} {:>7} {:>5}",
        "method", "err@31s", "err@62s", "max|y2|", "max|qd|", "max|dq|/Ts", "wall_s", "rtf"
    );
    let several = methods.len() > 1;
    for m in methods {
        scen.controller.method = m;
        let mut out = match &csv {
            Some(p) => {
                // With several methods, one file each: PATH becomes PATH-<method>.csv.
                let path = if several {
                    format!("{}-{}.csv", p.trim_end_matches(".csv"), m.name())
                } else {
                    p.clone()
                };
                let f = std::fs::File::create(&path).map_err(|e| format!("{path}: {e}"))?;
                let mut w = std::io::BufWriter::new(f);
                writeln!(
                    w,
                    "t,q1,q2,q3,qd1,qd2,qd3,tau1,tau2,tau3,y1,y2,yref1,yref2,dq1,dq2,dq3"
                )
                .map_err(|e| format!("{path}: {e}"))?;
                Some((w, path))
            }
            None => None,
        };
        let start = Instant::now();
        let s = scenario::run(&scen, |x| {
            if let Some((w, _)) = out.as_mut() {
                let mut line = format!("{:.17e}", x.t);
                for v in x.q.iter().chain(x.qd).chain(x.tau) {
                    line += &format!(",{v:.17e}");
                }
                line += &format!(
                    ",{:.17e},{:.17e},{:.17e},{:.17e}",
                    x.y.x, x.y.y, x.target.x, x.target.y
                );
                for v in x.dq {
                    line += &format!(",{v:.17e}");
                }
                let _ = writeln!(w, "{line}");
            }
        })
        .map_err(|e| e.to_string())?;
        let wall = start.elapsed().as_secs_f64();
        let sim = s.steps as f64 * scen.controller.alloc.ts;
        println!(
            "{:<20} {:>10.3e} {:>10.3e} {:>10.3e} {:>10.3} {:>11.3} {:>7.3} {:>5.0}",
            m.name(),
            s.final_errors.first().copied().unwrap_or(f64::NAN),
            s.final_errors.get(1).copied().unwrap_or(f64::NAN),
            s.max_vr,
            s.max_rate,
            s.max_commanded_rate,
            wall,
            sim / wall
        );
        if let Some((mut w, path)) = out {
            w.flush().map_err(|e| format!("{path}: {e}"))?;
        }
    }
    Ok(())
}
