//! Quality harness (`make bench-quality`): every method on the same seeded set of random
//! reachable-target tasks for the paper's three-link arm, closed loop with the arm's dynamics,
//! like the standard IK benchmarks (success rate and time), plus the joint rates and the path.
//!
//! ```text
//! bench-quality [--cases N] [--seed S] [--horizon T] [--threads K] [--methods a,b,..]
//!               [--markdown PATH]...
//! ```
//!
//! A case is a start configuration and a target: a tenth of the starts are exactly folded
//! (q = (a, π, π)), a tenth exactly stretched (q = (a, 0, 0)), the rest uniform in [−π, π]³; the
//! target is h(q_t) for a uniform q_t (so it is reachable), at least 0.1 m from the start. Case
//! i is drawn from its own stream (seed, i), so every method sees the same cases whatever the
//! threads. A run is the paper's loop (Ts = 1 ms, K_w = 3, ρ = 3.39 kg/m, every default of the
//! core) for at most `horizon` seconds (20), stopped early once converged and settled (error
//! below 10⁻⁴ m and every |q̇_i| below 10⁻³ rad/s for 0.5 s) or stuck (every |Δq_i| below 10⁻¹²
//! rad and |q̇_i| below 10⁻⁹ rad/s for 2 s, far from the target: no motion left to come).
//!
//! A missed case is classed: stuck (no motion left), slow (still approaching: the path of the
//! last 2 s at most 3 × the decrease of the error), oscillating (moving without approaching),
//! diverged (non-finite state); the table gives the median and largest final error of misses.
//!
//! Reported per method: success (error below 10⁻⁴ m at the end, reached within the horizon), the
//! median and 95th percentile of the time to converge (the time after which the error stays
//! below 10⁻⁴ m) over the successes, the largest measured joint rate |q̇_i|, and the largest
//! excursion of the end effector from the straight segment start–target.

use ekf_allocator::alloc::Method;
use ekf_allocator::control::{Controller, ControllerConfig};
use ekf_allocator::dynamics::ArmDynamics;
use ekf_allocator::kinematics::PlanarArm;
#[cfg(test)]
use nalgebra::Vector2;
#[cfg(test)]
use std::f64::consts::PI;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ekf_allocator::study::{Case, RHO, Start, TOL, Tracker, make_case};

/// Why a case missed its target.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
enum Miss {
    /// Not missed.
    #[default]
    None,
    /// No motion left to come (every |Δq_i| and |q̇_i| vanished for 2 s), far from the target.
    Stuck,
    /// Still approaching at the horizon: the path of the last 2 s is at most 3 × the decrease of
    /// the error over them.
    Slow,
    /// Moving without approaching: the path of the last 2 s exceeds 3 × the decrease.
    Oscillating,
    /// The state became non-finite.
    Diverged,
}

#[derive(Clone, Copy, Debug, Default)]
struct Outcome {
    success: bool,
    /// The error at the end of the run (m).
    final_err: f64,
    miss: Miss,
    /// Time after which the error stayed below TOL (s); NaN when it did not end below.
    t_conv: f64,
    max_rate: f64,
    excursion: f64,
    /// Simulated samples (for the cost figure).
    steps: usize,
}

fn run_case(method: Method, case: &Case, horizon: f64) -> Outcome {
    let cfg = ControllerConfig {
        method,
        ..ControllerConfig::default()
    };
    let ts = cfg.alloc.ts;
    let n = cfg.lengths.len();
    let mut dynamics = ArmDynamics::new(&cfg.lengths, RHO).expect("the paper's arm");
    let mut ctl = Controller::new(cfg).expect("default configuration");
    let (mut q, mut qd, mut tau): (Vec<f64>, Vec<f64>, Vec<f64>) =
        (case.q0.clone(), vec![0.0; n], vec![0.0; n]);
    let y0 = ctl.arm().forward(&q);
    let steps = (horizon / ts).round() as usize;
    let (settle, stuck) = ((0.5 / ts) as usize, (2.0 / ts) as usize);
    let mut out = Outcome::default();
    let mut track = Tracker::new(y0, case.target, settle);
    let mut still_for = 0;
    let mut err = f64::INFINITY;
    // The last 2 s of error and step length, to tell a slow approach from an oscillation.
    let mut tail: std::collections::VecDeque<(f64, f64)> = std::collections::VecDeque::new();
    let mut y_prev = y0;
    let mut diverged = false;
    for k in 0..=steps {
        let y = ctl.arm().forward(&q);
        let rate;
        (err, rate) = track.observe(k, y, &qd);
        tail.push_back((err, (y - y_prev).norm()));
        if tail.len() > stuck {
            tail.pop_front();
        }
        y_prev = y;
        out.steps = k;
        if k == steps || track.settled() || still_for >= stuck {
            break;
        }
        ctl.sample(&q, &qd, &case.target, &mut tau);
        let moving = ctl.last_dq().iter().any(|d| d.abs() >= 1e-12);
        still_for = if !moving && rate < 1e-9 {
            still_for + 1
        } else {
            0
        };
        dynamics.integrate(&mut q, &mut qd, &tau, ts);
        if q.iter().chain(&qd).any(|x| !x.is_finite()) {
            err = f64::INFINITY;
            diverged = true;
            break;
        }
    }
    let below_since = track.below_since.filter(|_| !diverged);
    (out.excursion, out.max_rate) = (track.excursion, track.max_rate);
    out.success = err < TOL && below_since.is_some();
    out.final_err = err;
    out.miss = if out.success {
        Miss::None
    } else if diverged {
        Miss::Diverged
    } else if still_for >= stuck {
        Miss::Stuck
    } else {
        let decrease = tail.front().map_or(0.0, |f| f.0) - err;
        let path: f64 = tail.iter().skip(1).map(|t| t.1).sum();
        if path > 3.0 * decrease.max(0.0) && path > 1e-9 {
            Miss::Oscillating
        } else {
            Miss::Slow
        }
    };
    out.t_conv = below_since.map_or(f64::NAN, |k| k as f64 * ts);
    out
}

struct Options {
    cases: usize,
    seed: u64,
    horizon: f64,
    threads: usize,
    methods: Vec<Method>,
    /// Files whose block between the bench-quality markers is replaced by the table.
    markdown: Vec<String>,
}

fn parse_args(args: impl Iterator<Item = String>) -> Result<Options, String> {
    let mut o = Options {
        cases: 10_000,
        seed: 1,
        horizon: 20.0,
        threads: std::thread::available_parallelism().map_or(2, |n| n.get()),
        methods: Method::ALL.to_vec(),
        markdown: Vec::new(),
    };
    let mut args = args;
    while let Some(a) = args.next() {
        let mut val = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--cases" => o.cases = val()?.parse().map_err(|e| format!("--cases: {e}"))?,
            "--seed" => o.seed = val()?.parse().map_err(|e| format!("--seed: {e}"))?,
            "--horizon" => o.horizon = val()?.parse().map_err(|e| format!("--horizon: {e}"))?,
            "--threads" => o.threads = val()?.parse().map_err(|e| format!("--threads: {e}"))?,
            "--markdown" => o.markdown.push(val()?),
            "--methods" => {
                o.methods = val()?
                    .split(',')
                    .map(|m| Method::from_name(m).ok_or(format!("unknown method {m}")))
                    .collect::<Result<_, _>>()?
            }
            "-h" | "--help" => return Err("see the header of src/bin/bench-quality.rs".into()),
            other => return Err(format!("unknown argument {other}")),
        }
    }
    if o.cases == 0 || o.threads == 0 || !o.horizon.is_finite() || o.horizon <= 0.0 {
        return Err("--cases, --threads and --horizon must be > 0".into());
    }
    Ok(o)
}

/// Runs every (method, case) pair on `threads` threads; results indexed [method][case].
fn run_all(o: &Options, progress: bool) -> Vec<Vec<Outcome>> {
    let arm = PlanarArm::new(&ControllerConfig::default().lengths).unwrap();
    let cases: Arc<Vec<Case>> =
        Arc::new((0..o.cases).map(|i| make_case(o.seed, i, &arm)).collect());
    let total = o.cases * o.methods.len();
    let next = Arc::new(AtomicUsize::new(0));
    let done = Arc::new(AtomicUsize::new(0));
    let results = Arc::new(Mutex::new(vec![
        vec![Outcome::default(); o.cases];
        o.methods.len()
    ]));
    let start = Instant::now();
    let workers: Vec<_> = (0..o.threads)
        .map(|_| {
            let (cases, next, done, results) =
                (cases.clone(), next.clone(), done.clone(), results.clone());
            let (methods, horizon) = (o.methods.clone(), o.horizon);
            std::thread::spawn(move || {
                loop {
                    let job = next.fetch_add(1, Ordering::Relaxed);
                    if job >= total {
                        break;
                    }
                    // Case-major, so that every method advances together.
                    let (c, m) = (job / methods.len(), job % methods.len());
                    let r = run_case(methods[m], &cases[c], horizon);
                    results.lock().unwrap()[m][c] = r;
                    done.fetch_add(1, Ordering::Relaxed);
                }
            })
        })
        .collect();
    while progress && done.load(Ordering::Relaxed) < total {
        std::thread::sleep(Duration::from_millis(1000));
        let d = done.load(Ordering::Relaxed);
        let el = start.elapsed().as_secs_f64();
        let eta = if d > 0 {
            el * (total - d) as f64 / d as f64
        } else {
            f64::NAN
        };
        eprint!("\rbench-quality: {d}/{total} runs, {el:.0} s elapsed, ~{eta:.0} s left   ");
    }
    for w in workers {
        w.join().expect("worker");
    }
    if progress {
        eprintln!(
            "\rbench-quality: {total} runs in {:.1} s{:30}",
            start.elapsed().as_secs_f64(),
            ""
        );
    }
    Arc::try_unwrap(results).ok().unwrap().into_inner().unwrap()
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

fn sorted(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v
}

/// `k` of `n` as a percentage that never rounds a miss away: "100 %" only when nothing missed,
/// else two decimals, floored (9999 of 10000 is "99.99 %", 19999 of 20000 "99.99 %").
fn share(k: usize, n: usize) -> String {
    if k == n {
        "100 %".into()
    } else {
        format!(
            "{:.2} %",
            (10_000.0 * k as f64 / n.max(1) as f64).floor() / 100.0
        )
    }
}

fn table(o: &Options, res: &[Vec<Outcome>], cases: &[Case]) -> String {
    let mut s = String::new();
    s += "| method | success | success, singular starts | t_conv median (s) | t_conv p95 (s) | max \\|q̇\\| (rad/s) | excursion median (m) | excursion p95 (m) | excursion max (m) | missed by, median / max (m) | misses: stuck / slow / oscillating / diverged |\n";
    s += "|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (m, r) in o.methods.iter().zip(res) {
        let ok = r.iter().filter(|x| x.success).count();
        let sing: Vec<_> = r
            .iter()
            .zip(cases)
            .filter(|(_, c)| c.start != Start::Random)
            .collect();
        let sing_ok = sing.iter().filter(|(x, _)| x.success).count();
        let t = sorted(r.iter().filter(|x| x.success).map(|x| x.t_conv).collect());
        let ex = sorted(r.iter().map(|x| x.excursion).collect());
        let rate = r.iter().fold(0.0f64, |a, x| a.max(x.max_rate));
        let missed = sorted(
            r.iter()
                .filter(|x| !x.success)
                .map(|x| x.final_err)
                .collect(),
        );
        let count = |k: Miss| r.iter().filter(|x| x.miss == k).count();
        let by = if missed.is_empty() {
            "—".to_string()
        } else {
            format!(
                "{:.2e} / {:.2e}",
                percentile(&missed, 0.5),
                missed[missed.len() - 1]
            )
        };
        s += &format!(
            "| {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.3} | {:.3} | {:.3} | {} | {} / {} / {} / {} |\n",
            m.name(),
            share(ok, r.len()),
            share(sing_ok, sing.len()),
            percentile(&t, 0.5),
            percentile(&t, 0.95),
            rate,
            percentile(&ex, 0.5),
            percentile(&ex, 0.95),
            ex.last().copied().unwrap_or(f64::NAN),
            by,
            count(Miss::Stuck),
            count(Miss::Slow),
            count(Miss::Oscillating),
            count(Miss::Diverged),
        );
    }
    s
}

fn machine() -> String {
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

fn main() {
    let o = match parse_args(std::env::args().skip(1)) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("bench-quality: {e}");
            std::process::exit(2);
        }
    };
    let arm = PlanarArm::new(&ControllerConfig::default().lengths).unwrap();
    let cases: Vec<Case> = (0..o.cases).map(|i| make_case(o.seed, i, &arm)).collect();
    let t0 = Instant::now();
    let res = run_all(&o, true);
    let wall = t0.elapsed().as_secs_f64();
    let samples: usize = res.iter().flatten().map(|x| x.steps).sum();
    let header = format!(
        "{} cases per method (seed {}, horizon {} s, a fifth of the starts exactly singular), {} \
         threads on {}: {:.0} s wall, {:.1} µs per simulated sample and thread.\n\n",
        o.cases,
        o.seed,
        o.horizon,
        o.threads,
        machine(),
        wall,
        wall * o.threads as f64 / samples.max(1) as f64 * 1e6
    );
    let md = header + &table(&o, &res, &cases);
    print!("{md}");
    for path in &o.markdown {
        let (begin, end) = ("<!-- bench-quality:begin -->", "<!-- bench-quality:end -->");
        let old = std::fs::read_to_string(path).unwrap_or_default();
        let block = format!("{begin}\n{md}{end}");
        let new = match (old.find(begin), old.find(end)) {
            (Some(a), Some(b)) if b > a => {
                format!("{}{}{}", &old[..a], block, &old[b + end.len()..])
            }
            _ => format!("{old}{}{block}\n", if old.is_empty() { "" } else { "\n" }),
        };
        std::fs::write(path, new).unwrap_or_else(|e| panic!("{path}: {e}"));
        eprintln!("bench-quality: table written into {path}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tiny run of the whole harness, so that it cannot rot: every method, a few cases,
    /// a short horizon, both threads.
    #[test]
    fn smoke_run() {
        let o = parse_args(
            ["--cases", "10", "--horizon", "1.5", "--threads", "2"]
                .map(String::from)
                .into_iter(),
        )
        .unwrap();
        let res = run_all(&o, false);
        assert_eq!(res.len(), Method::ALL.len());
        let arm = PlanarArm::new(&ControllerConfig::default().lengths).unwrap();
        let cases: Vec<Case> = (0..o.cases).map(|i| make_case(o.seed, i, &arm)).collect();
        assert_eq!(cases[0].start, Start::Folded);
        assert_eq!(cases[5].start, Start::Stretched);
        for r in res.iter().flatten() {
            assert!(r.max_rate.is_finite() && r.excursion.is_finite());
            assert!(r.steps <= 1500);
        }
        let t = table(&o, &res, &cases);
        assert_eq!(t.lines().count(), 2 + Method::ALL.len());
    }

    #[test]
    fn shares_never_round_a_miss_away() {
        assert_eq!(share(10_000, 10_000), "100 %");
        assert_eq!(share(9_999, 10_000), "99.99 %");
        assert_eq!(share(19_999, 20_000), "99.99 %");
        assert_eq!(share(1, 3), "33.33 %");
    }

    /// The same seed gives the same cases, and a converging case stops early.
    #[test]
    fn seeded_and_early_stopping() {
        let arm = PlanarArm::new(&[0.4; 3]).unwrap();
        let a = make_case(7, 3, &arm);
        let b = make_case(7, 3, &arm);
        assert_eq!(a.q0, b.q0);
        assert_eq!(a.target, b.target);
        let case = Case {
            start: Start::Random,
            q0: vec![0.3, 1.0, 0.8],
            target: arm.forward(&[0.5, 0.9, 0.7]),
        };
        let r = run_case(Method::DlsFixed, &case, 20.0);
        assert!(r.success, "{r:?}");
        assert!(r.steps < 20_000, "no early stop: {r:?}");
        let stuck = Case {
            start: Start::Folded,
            q0: vec![0.0, PI, PI],
            target: Vector2::new(-1.2, 0.0),
        };
        let r = run_case(Method::PseudoInverse, &stuck, 20.0);
        assert!(!r.success && r.steps < 3000, "{r:?}");
        assert_eq!(r.miss, Miss::Stuck, "{r:?}");
        assert!(
            (r.final_err - 1.6).abs() < 1e-9,
            "missed by {}",
            r.final_err
        );
        assert_eq!(run_case(Method::DlsFixed, &case, 20.0).miss, Miss::None);
        // Cut short while still approaching: a slow miss, not an oscillation.
        let r = run_case(Method::Ekf2, &case, 0.3);
        assert!(!r.success, "{r:?}");
        assert_eq!(r.miss, Miss::Slow, "{r:?}");
    }
}
