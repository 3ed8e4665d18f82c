//! The paper's closed loop on a URDF chain, towards reachable targets: for the checks on real
//! robots (tests/python/test_chain_allocator.py).
//!
//! Usage: `reach <urdf> <tip> <planar|position|pose> [--seed S] [--targets K] [--horizon T]
//! [--tv T_v] [--headroom h] [--margin M] [--no-limits] [--limit-gain γ] [--only K] [--trace S]
//! [--singular zero|mid] [--method M] [--norm]`
//!
//! Per target k = 1..K: a configuration q* drawn uniformly in the middle 80 % of each joint's
//! limits (|q| ≤ π for continuous joints), the target y_ref = FK(q*), and a run of T s (default
//! 10) from rest at the limits' midpoints with gravity (0, 0, −9.81) on the arm and compensated.
//! The velocity loop is τ = M(q)(Δq/Ts − q̇)/T_v + g(q) (T_v default 1.25 ms, the robot
//! allocator's), q̇_sat the URDF velocity limits times h (default 1), limit rows M inside each
//! limit (default 0.01), with the damper gain γ on every joint if given (default Ts/T_v); the
//! rest of the tuning is the robot allocators' defaults (`RobotSettings::defaults`).
//!
//! stdout: one JSON line per target: {"k", "target", "position_error", "orientation_error" (at
//! the end), "converged_at" (the first time from which the errors stay below 1e-4 m and 1e-3 rad
//! to the end, null if never), "max_rate_ratio" (max |q̇_i| / q̇_sat,i), "max_rate_urdf_ratio"
//! (max |q̇_i| / URDF velocity limit), "max_step_ratio" (max |Δq_i| / (q̇_sat,i Ts)),
//! "tail_step_ratio" (the same over the last second: near 0 once the arm has stopped),
//! "min_limit_distance" (rad or m, over the run), "q_final", "q_star"}. `--only K` runs target K alone (the
//! draws before it are still made); `--trace S` writes every S-th sample of each run to stderr as
//! a JSON line {"k", "t", "p", "o", "q", "dq", "rows"} (errors, q, Δq, active limit rows), for
//! diagnosing a run.
//!
//! `--singular zero|mid`: one run instead, from the singular configuration that
//! `eka_chain::targets::singular_start` reaches from q = 0 ("zero", the stretched arm of most
//! URDFs) or from the limits' midpoints ("mid"), both clipped M inside the limits, towards the
//! target 0.1 m along the lost direction (`singular_target`, the way nearer the root); its JSON
//! line adds "sigma_min" (of the task rows of J at the start), "iterations" (of the descent),
//! "q0" and "lost".
//!
//! `--method M` runs method M (`ekf2`, the default, `ekf1` or a baseline: `pinv`, `dls`, ...)
//! instead; `--norm` saturates w by its norm instead of per component (the position task's
//! default already: `eka_chain::robot::default_w_saturation`).

use eka_chain::closed_loop::{ChainController, ChainPlant, run};
use eka_chain::robot::RobotSettings;
use eka_chain::targets::{Rng, reachable_target, singular_start, singular_target};
use eka_chain::{Chain, Kinematics, Task};

fn arg<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> T {
    args.iter()
        .position(|a| a == name)
        .and_then(|k| args.get(k + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn list(xs: &[f64]) -> String {
    let v: Vec<String> = xs.iter().map(|x| format!("{x:e}")).collect();
    format!("[{}]", v.join(","))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        eprintln!(
            "usage: {} <urdf> <tip> <planar|position|pose> [options]",
            args[0]
        );
        std::process::exit(2);
    }
    let chain = match Chain::from_urdf_file(&args[1], &args[2]) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{}: {e}", args[1]);
            std::process::exit(1);
        }
    };
    let Some(task) = Task::from_name(&args[3]) else {
        eprintln!("unknown task {}", args[3]);
        std::process::exit(2);
    };
    let mut rng = Rng::from_state(arg(&args, "--seed", 1u64));
    let targets: usize = arg(&args, "--targets", 5);
    let horizon: f64 = arg(&args, "--horizon", 10.0);
    let tv: f64 = arg(&args, "--tv", eka_chain::robot::DEFAULT_T_V);
    let margin: f64 = arg(&args, "--margin", 0.01);
    let n = chain.n();
    let mut q0 = chain.default_configuration();
    // The robot allocators' defaults (eka_chain::robot, paper-notes §15), as the FMUs and the
    // C API start from them.
    // `--method` and `--norm` through the settings, which map a method to the loop's EKF order
    // or baseline as the FMUs do.
    let mut settings = RobotSettings::defaults(&chain, task);
    let name = arg(&args, "--method", "ekf2".to_string());
    let Some(method) = eka_core::alloc::Method::from_name(&name) else {
        eprintln!("unknown method {name}");
        std::process::exit(2);
    };
    settings.tuning.method = method;
    if args.iter().any(|a| a == "--norm") {
        settings.tuning.alloc.w_saturation = eka_core::alloc::WSaturation::Norm;
    }
    let mut cfg = settings.to_config(n).expect("the defaults are valid");
    cfg.mass_scaled = Some(tv);
    let headroom: f64 = arg(&args, "--headroom", 1.0);
    cfg.qd_sat = Some(
        chain
            .joints()
            .iter()
            .map(|j| headroom * j.limits.velocity)
            .collect(),
    );
    if args.iter().any(|a| a == "--no-limits") {
        cfg.limit_margin = None;
    } else {
        cfg.limit_margin = Some(margin);
    }
    let gain: f64 = arg(&args, "--limit-gain", 0.0);
    if gain > 0.0 {
        cfg.limit_gain = Some(vec![gain; n]);
    }
    let only: usize = arg(&args, "--only", 0);
    let trace: usize = arg(&args, "--trace", 0);
    let mut kin = Kinematics::new(&chain);
    let singular = args.iter().position(|a| a == "--singular").map(|k| {
        let seed = match args.get(k + 1).map(String::as_str) {
            Some("zero") => vec![0.0; n],
            Some("mid") => q0.clone(),
            other => {
                eprintln!("--singular takes zero or mid, not {other:?}");
                std::process::exit(2);
            }
        };
        let s = singular_start(&chain, task, &seed, margin);
        let y_ref = singular_target(&chain, task, &s.q, &s.lost, 0.1);
        q0 = s.q.clone();
        (s, y_ref)
    });
    let targets = if singular.is_some() { 1 } else { targets };
    for k in 1..=targets {
        let (q_star, y_ref) = match &singular {
            Some((s, y_ref)) => (s.q.clone(), y_ref.clone()),
            None => reachable_target(&chain, task, &mut kin, &mut rng),
        };
        if only != 0 && k != only {
            continue;
        }
        let mut ctl = match ChainController::new(chain.clone(), task, &cfg) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(1);
            }
        };
        let mut plant = ChainPlant::new(chain.clone(), cfg.gravity);
        let qd_sat = ctl.qd_sat().to_vec();
        let ts = ctl.config().ts;
        let mut last_bad: Option<f64> = Some(0.0);
        let mut max_step_ratio = 0.0f64;
        let mut tail_step_ratio = 0.0f64;
        let mut q_final = q0.clone();
        let pos_rows = task.error_dim().min(3);
        let summary = run(
            &mut ctl,
            &mut plant,
            &q0,
            &vec![0.0; n],
            &[(horizon, y_ref.clone())],
            |s| {
                let p = s.r[..pos_rows].iter().map(|x| x * x).sum::<f64>().sqrt();
                let o = s.r[pos_rows..].iter().map(|x| x * x).sum::<f64>().sqrt();
                if p >= 1e-4 || o >= 1e-3 {
                    last_bad = Some(s.t);
                }
                for i in 0..s.dq.len() {
                    let r = s.dq[i].abs() / (qd_sat[i] * ts);
                    max_step_ratio = max_step_ratio.max(r);
                    if s.t >= horizon - 1.0 {
                        tail_step_ratio = tail_step_ratio.max(r);
                    }
                }
                q_final.copy_from_slice(s.q);
                if trace > 0 && s.k % trace == 0 {
                    eprintln!(
                        "{{\"k\":{k},\"t\":{:e},\"p\":{p:e},\"o\":{o:e},\"q\":{},\"dq\":{},\"rows\":{}}}",
                        s.t,
                        list(s.q),
                        list(s.dq),
                        s.limit_rows
                    );
                }
            },
        )
        .unwrap_or_else(|e| {
            eprintln!("reach: target {k}: {e}");
            std::process::exit(1);
        });
        let (p, o) = (summary.final_errors[0], summary.final_orientation_errors[0]);
        let converged = if p < 1e-4 && o < 1e-3 {
            last_bad.map_or("0".to_string(), |t| format!("{:e}", t + ts))
        } else {
            "null".to_string()
        };
        let extra = match &singular {
            Some((s, _)) => format!(
                ",\"sigma_min\":{:e},\"iterations\":{},\"q0\":{},\"lost\":{}",
                s.sigma_min,
                s.iterations,
                list(&s.q),
                list(&s.lost)
            ),
            None => String::new(),
        };
        println!(
            "{{\"k\":{k},\"target\":{},\"position_error\":{p:e},\"orientation_error\":{o:e},\"converged_at\":{converged},\"max_rate_ratio\":{:e},\"max_rate_urdf_ratio\":{:e},\"max_step_ratio\":{max_step_ratio:e},\"tail_step_ratio\":{tail_step_ratio:e},\"min_limit_distance\":{:e},\"q_final\":{},\"q_star\":{}{extra}}}",
            list(&y_ref),
            summary.max_rate_ratio,
            summary.max_rate_ratio * headroom,
            summary.min_limit_distance,
            list(&q_final),
            list(&q_star)
        );
    }
}
