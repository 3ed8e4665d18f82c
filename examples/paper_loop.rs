//! The paper's closed loop (§IV-B), native: `cargo run --release --example paper_loop`.
//!
//! Options: `--method NAME` (ekf2, ekf1, pinv, transpose, dls, dls-adaptive, nullspace-gradient,
//! or `all`), `--csv PATH` (every sample: t, q, q̇, τ, y, target, Δq), and EKF tuning overrides
//! `--null-space literal|project-j|zero`, `--r-sat X`, `--r-model X`, `--r-square X`, `--q X`,
//! `--p0 X`.

use ekf_allocator::alloc::{Method, NullSpaceMode, WSaturation};
use ekf_allocator::scenario::{self, Plant, Scenario};
use std::io::Write;
use std::time::Instant;

fn main() {
    if let Err(e) = real_main() {
        eprintln!("paper_loop: {e}");
        std::process::exit(2);
    }
}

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
                    vec![Method::from_name(&v).ok_or(format!("unknown method {v}"))?]
                };
            }
            "--csv" => csv = Some(args.next().ok_or("--csv needs a path")?),
            "--null-space" => {
                t.null_space = match args.next().as_deref() {
                    Some("literal") => NullSpaceMode::LiteralM,
                    Some("project-j") => NullSpaceMode::ProjectJ,
                    Some("zero") => NullSpaceMode::Zero,
                    other => return Err(format!("unknown null-space mode {other:?}")),
                }
            }
            "--kinematic" => scen.plant = Plant::Kinematic,
            "--w-sat-norm" => scen.controller.alloc.w_saturation = WSaturation::Norm,
            "--r-sat" => t.r_sat = num(args.next(), &a)?,
            "--r-model" => t.r_model = num(args.next(), &a)?,
            "--r-square" => t.r_square = num(args.next(), &a)?,
            "--q" => t.q = [num(args.next(), &a)?; 3],
            "--q1" => t.q[0] = num(args.next(), &a)?,
            "--q2" => t.q[1] = num(args.next(), &a)?,
            "--q3" => t.q[2] = num(args.next(), &a)?,
            "--p0" => t.p0 = num(args.next(), &a)?,
            "--help" | "-h" => {
                println!("see the header of examples/paper_loop.rs");
                return Ok(());
            }
            other => return Err(format!("unknown argument {other}")),
        }
    }
    println!(
        "{:<20} {:>12} {:>12} {:>12} {:>12} {:>10} {:>8}",
        "method", "err@31s (m)", "err@62s (m)", "max|vr| (m)", "max cmd rate", "wall (s)", "RTF"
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
                Some(std::io::BufWriter::new(f))
            }
            None => None,
        };
        if let Some(w) = out.as_mut() {
            writeln!(
                w,
                "t,q1,q2,q3,qd1,qd2,qd3,tau1,tau2,tau3,y1,y2,yref1,yref2,dq1,dq2,dq3"
            )
            .map_err(|e| e.to_string())?;
        }
        let start = Instant::now();
        let s = scenario::run(&scen, |x| {
            if let Some(w) = out.as_mut() {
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
        })?;
        let wall = start.elapsed().as_secs_f64();
        let sim = s.steps as f64 * scen.controller.alloc.ts;
        println!(
            "{:<20} {:>12.3e} {:>12.3e} {:>12.3e} {:>12.3} {:>10.3} {:>8.0}",
            m.name(),
            s.final_errors.first().copied().unwrap_or(f64::NAN),
            s.final_errors.get(1).copied().unwrap_or(f64::NAN),
            s.max_vr,
            s.max_commanded_rate,
            wall,
            sim / wall
        );
    }
    Ok(())
}
