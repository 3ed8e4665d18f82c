//! The sensitivity study's native case runner (`make study`, `scripts/study.py`): one case per
//! line of standard input, one result per line of standard output, in the same order.
//!
//! ```text
//! study-case [--horizon T]        cases on stdin, results on stdout
//! study-case --geometry N [--seed S] [--links L]   the start and target of cases 0..N for an
//!                                 arm of L links (default 3; eka_core::study)
//! study-case --describe           the methods and the uncertainties with their ranges
//! study-case --noise N [--seed S] --index I   the first N normal pairs `z0 z1` of the noise of
//!                                 case I (eka_core::study::noise_rng), which a master outside
//!                                 Rust (scripts/study_case.py) adds as run_case does
//! study-case --robot URDF:TIP:TASK [--geometry N]   the same on a robot chain
//!                                 (eka_chain::study): its cases, or the start and target of
//!                                 cases 0..N
//! ```
//!
//! With `--robot`, a case is `key method uncertainty level seed index q0_1 … q0_n y_ref_1 …
//! y_ref_k` (n the chain's joints, k the task's output: 2, 3 or 7), and `--geometry` prints
//! `i random q0_1 … q0_n y_ref_1 … y_ref_k`.
//!
//! A case: `key method uncertainty level seed index q0_1 … q0_n target_x target_y`, n the arm's
//! number of links (3 for the paper's pair; whitespace-separated; `key` has no space; floats as Rust or Python print them, which read
//! back exactly). A result: `key success t_conv final_err excursion max_rate steps`, the floats
//! in the shortest form that reads back exactly. What a case is, and the RNG of its noise, is
//! documented in `src/core/src/study.rs`. A malformed line stops the run with status 2.

use eka_chain::{Chain, Task};
use eka_core::alloc::Method;
use eka_core::kinematics::PlanarArm;
use eka_core::study::{self, Spec, Start, Uncertainty};
use nalgebra::Vector2;
use std::io::{BufRead, Write};

/// A case line's fields, parsed on demand; a field that does not parse is named (1-based).
struct Fields<'a>(Vec<&'a str>);

impl Fields<'_> {
    fn parse<T: std::str::FromStr>(&self, i: usize) -> Result<T, String>
    where
        T::Err: std::fmt::Display,
    {
        (self.0[i].parse::<T>()).map_err(|e| format!("field {}: {:?}: {e}", i + 1, self.0[i]))
    }

    fn nums(&self, from: usize, count: usize) -> Result<Vec<f64>, String> {
        (from..from + count).map(|i| self.parse(i)).collect()
    }

    /// The case: the head every case shares (the key, the method, the uncertainty with its
    /// level checked, the seed and the index), then q0 (`n` values) and `target`.
    fn case<T>(&self, n: usize, target: T) -> Result<(String, Spec<T>), String> {
        let f = &self.0;
        let method = Method::from_name(f[1]).ok_or(format!("unknown method {:?}", f[1]))?;
        let uncertainty =
            Uncertainty::from_name(f[2]).ok_or(format!("unknown uncertainty {:?}", f[2]))?;
        let level = self.parse(3)?;
        uncertainty.check(level)?;
        let (seed, index, q0) = (self.parse(4)?, self.parse(5)?, self.nums(6, n)?);
        let spec = Spec {
            method,
            uncertainty,
            level,
            seed,
            index,
            q0,
            target,
        };
        Ok((f[0].to_string(), spec))
    }
}

fn parse_case(line: &str) -> Result<(String, Spec), String> {
    let f = Fields(line.split_whitespace().collect());
    if f.0.len() < 9 {
        return Err(format!(
            "expected 8 + n fields (n >= 1 joints), got {}: {line:?}",
            f.0.len()
        ));
    }
    let n = f.0.len() - 8;
    let t = f.nums(6 + n, 2)?;
    f.case(n, Vector2::new(t[0], t[1]))
}

/// The robot's case: the same head, then q0 (n values) and y_ref (k values).
fn parse_robot_case(
    line: &str,
    n: usize,
    k: usize,
) -> Result<(String, eka_chain::study::RobotSpec), String> {
    let f = Fields(line.split_whitespace().collect());
    if f.0.len() != 6 + n + k {
        return Err(format!(
            "expected 6 + {n} + {k} fields for this robot, got {}: {line:?}",
            f.0.len()
        ));
    }
    f.case(n, f.nums(6 + n, k)?)
}

/// `URDF:TIP:TASK` read: the chain and its task.
fn robot_of(spec: &str) -> Result<(Chain, Task), String> {
    let mut p = spec.rsplitn(3, ':');
    let (task, tip, urdf) = (p.next(), p.next(), p.next());
    let (Some(task), Some(tip), Some(urdf)) = (task, tip, urdf) else {
        return Err(format!("--robot {spec}: give URDF:TIP:TASK"));
    };
    let task = Task::from_name(task).ok_or(format!("--robot: unknown task {task}"))?;
    let chain = Chain::from_urdf_file(urdf, tip).map_err(|e| format!("--robot {urdf}: {e}"))?;
    Ok((chain, task))
}

fn run(horizon: f64, robot: Option<&(Chain, Task)>) -> Result<(), String> {
    let stdin = std::io::stdin();
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    for line in stdin.lock().lines() {
        let line = line.map_err(|e| e.to_string())?;
        if line.trim().is_empty() {
            continue;
        }
        let (key, r) = match robot {
            None => {
                let (key, spec) = parse_case(&line)?;
                (key, study::run_case(&spec, horizon)?)
            }
            Some((chain, task)) => {
                let (key, spec) = parse_robot_case(&line, chain.n(), task.output_dim())?;
                (
                    key,
                    eka_chain::study::run_case(chain, *task, &spec, horizon)?,
                )
            }
        };
        writeln!(
            out,
            "{key} {} {:?} {:?} {:?} {:?} {}",
            u8::from(r.success),
            r.t_conv,
            r.final_err,
            r.excursion,
            r.max_rate,
            r.steps
        )
        .map_err(|e| e.to_string())?;
    }
    out.flush().map_err(|e| e.to_string())
}

/// The value of the option `flag`, parsed: `flag: <why not>` if it is missing or does not parse.
fn value<T: std::str::FromStr>(flag: &str, v: Option<String>) -> Result<T, String>
where
    T::Err: std::fmt::Display,
{
    v.ok_or(format!("{flag} needs a value"))?
        .parse()
        .map_err(|e| format!("{flag}: {e}"))
}

fn main() {
    let mut args = std::env::args().skip(1);
    let (mut horizon, mut seed, mut geometry, mut describe) = (10.0f64, 1u64, None, false);
    let mut links = 3usize;
    let mut robot: Option<String> = None;
    let (mut noise, mut index): (Option<usize>, Option<u64>) = (None, None);
    let result = (|| {
        while let Some(a) = args.next() {
            match a.as_str() {
                "--horizon" => horizon = value(&a, args.next())?,
                "--seed" => seed = value(&a, args.next())?,
                "--geometry" => geometry = Some(value(&a, args.next())?),
                "--links" => {
                    links = value(&a, args.next())?;
                    if links == 0 {
                        return Err("--links must be >= 1".into());
                    }
                }
                "--noise" => noise = Some(value(&a, args.next())?),
                "--robot" => robot = Some(value(&a, args.next())?),
                "--index" => index = Some(value(&a, args.next())?),
                "--describe" => describe = true,
                "-h" | "--help" => {
                    return Err("see the header of src/tools/src/bin/study-case.rs".into());
                }
                other => return Err(format!("unknown argument {other}")),
            }
        }
        if !(horizon.is_finite() && horizon > 0.0) {
            return Err("--horizon must be > 0".into());
        }
        if describe {
            let names: Vec<_> = Method::ALL.iter().map(|m| m.name()).collect();
            println!("methods {}", names.join(" "));
            for u in Uncertainty::ALL {
                let (lo, hi, int) = u.range();
                println!("uncertainty {} {lo:?} {hi:?} {}", u.name(), u8::from(int));
            }
            return Ok(());
        }
        if let Some(n) = noise {
            let mut rng = study::noise_rng(seed, index.ok_or("--noise needs --index")?);
            let mut out = std::io::BufWriter::new(std::io::stdout().lock());
            for _ in 0..n {
                let (z0, z1) = rng.normal_pair();
                writeln!(out, "{z0:?} {z1:?}").map_err(|e| e.to_string())?;
            }
            return out.flush().map_err(|e| e.to_string());
        }
        let robot = robot.as_deref().map(robot_of).transpose()?;
        if let (Some(n), Some((chain, task))) = (geometry, &robot) {
            for i in 0..n as u64 {
                let (q0, y_ref) = eka_chain::study::make_case(chain, *task, seed, i);
                let all: Vec<String> = q0.iter().chain(&y_ref).map(|v| format!("{v:?}")).collect();
                println!("{i} random {}", all.join(" "));
            }
            return Ok(());
        }
        if let Some(n) = geometry {
            let arm = PlanarArm::new(&study::true_lengths(links)).ok_or("bad arm")?;
            for i in 0..n {
                let c = study::make_case(seed, i, &arm);
                let start = match c.start {
                    Start::Folded => "folded",
                    Start::Stretched => "stretched",
                    Start::Random => "random",
                };
                let q0: Vec<String> = c.q0.iter().map(|v| format!("{v:?}")).collect();
                println!(
                    "{i} {start} {} {:?} {:?}",
                    q0.join(" "),
                    c.target.x,
                    c.target.y
                );
            }
            return Ok(());
        }
        run(horizon, robot.as_ref())
    })();
    if let Err(e) = result {
        eprintln!("study-case: {e}");
        std::process::exit(2);
    }
}
