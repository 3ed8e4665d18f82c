//! The allocator FMU in closed loop with the arm FMU under stress, through the ABI.

use super::ffi::OK;
use super::host::{Checker, Loop};
use std::f64::consts::PI;

const REACH: f64 = 1.2;

struct Case {
    what: String,
    alloc: Vec<(&'static str, f64)>,
    arm: Vec<(&'static str, f64)>,
    /// The target at sample k.
    target: Box<dyn Fn(usize) -> [f64; 2]>,
    steps: usize,
    /// Check convergence to this point (the target, or the nearest boundary point).
    settle: Option<[f64; 2]>,
}

fn nearest(t: [f64; 2]) -> [f64; 2] {
    let n = t[0].hypot(t[1]);
    if n > REACH {
        [t[0] * REACH / n, t[1] * REACH / n]
    } else {
        t
    }
}

/// After 20 s: the final distance to the expected point, and the path length of the end effector
/// over the last 2 s, bounded at a few times the worst measured (docs/robustness.md); and that
/// motion must be an approach, not an oscillation: the path is at most APPROACH times the decrease
/// of the distance, plus APPROACH_SLACK. (Before the fix of `nearest_reachable` the arm chattered at the boundary:
/// 4.5e-4 m of path over 2 s with no decrease, and stopped 0.27 m off for a target at −122°.)
pub const SETTLE_TOL: f64 = 1e-3;
pub const LAST_PATH_TOL: f64 = 3e-4;
pub const APPROACH: f64 = 3.0;
pub const APPROACH_SLACK: f64 = 1e-6;

pub fn closed_loop_cases() {
    let mut cases: Vec<Case> = Vec::new();
    let starts: [(&str, [f64; 3]); 5] = [
        ("folded", [0.0, PI, PI]),
        ("extended", [0.0, 0.0, 0.0]),
        ("±π", [PI, -PI, PI]),
        ("1e4 rad", [1e4, -1e4, 1e4]),
        ("near-extended", [0.3, 1e-9, -1e-9]),
    ];
    let targets: [[f64; 2]; 6] = [
        [3.0, 0.0],
        [0.9, 0.9],
        [-1.2, 0.0],
        [0.0, 0.0],
        [0.0, 1.3],
        [-50.0, -80.0],
    ];
    for (sn, q0) in starts {
        for t in targets {
            cases.push(Case {
                what: format!("start {sn}, target {t:?}"),
                alloc: vec![],
                arm: vec![("q0[1]", q0[0]), ("q0[2]", q0[1]), ("q0[3]", q0[2])],
                target: Box::new(move |_| t),
                steps: 20_000,
                settle: Some(nearest(t)),
            });
        }
    }
    // Tuning at its extremes (the covariances both tiny and huge); F at its bounds.
    let mut extremes: Vec<(&str, f64)> = vec![
        ("Q[1]", 0.0),
        ("Q[2]", 0.0),
        ("Q[3]", 0.0),
        ("Q[1]", 1e3),
        ("Q[3]", 1e3),
    ];
    for n in ["P0", "R_model", "R_square", "R_sat"] {
        extremes.extend([(n, 1e-300), (n, 1e300)]);
    }
    for v in [1.0, 1e-300] {
        extremes.extend([("F[1]", v), ("F[2]", v), ("F[3]", v)]);
    }
    for (n, low, high) in [
        ("k_scale", 0.0, 1e6),
        ("w_sat", 1e-12, 1e3),
        ("qd_sat", 1e-9, 1e6),
    ] {
        extremes.extend([(n, low), (n, high)]);
    }
    for (n, v) in extremes {
        cases.push(Case {
            what: format!("{n} = {v:e}"),
            alloc: vec![(n, v)],
            arm: vec![],
            target: Box::new(|k| {
                if (k / 1500) % 2 == 0 {
                    [3.0, 0.0]
                } else {
                    [0.0, 0.0]
                }
            }),
            steps: 6000,
            settle: None,
        });
    }
    // Huge input jumps: the target leaps across 1e6 m every sample, then every 100 samples.
    cases.push(Case {
        what: "target jumping ±1e6 every sample".into(),
        alloc: vec![],
        arm: vec![],
        target: Box::new(|k| if k % 2 == 0 { [1e6, -1e6] } else { [-1e6, 1e6] }),
        steps: 4000,
        settle: None,
    });
    cases.push(Case {
        what: "target jumping between far points every 100 samples".into(),
        alloc: vec![],
        arm: vec![],
        target: Box::new(|k| {
            [[1e6, 0.0], [0.0, 0.0], [-3.0, 3.0], [1e-300, -1e-300]][(k / 100) % 4]
        }),
        steps: 4000,
        settle: None,
    });

    let mut ck = Checker::default();
    let mut worst = (0.0f64, 0.0f64);
    for c in cases {
        let mut l = Loop::new(&c.alloc, &c.arm);
        let qd_sat = l.alloc.get_reals(&["qd_sat"])[0];
        let bound = qd_sat * l.ts * (1.0 + 1e-12);
        let mut ys = Vec::with_capacity(c.steps);
        let mut bad = None;
        for k in 0..c.steps {
            let s = l.step((c.target)(k));
            let finite =
                s.y.iter()
                    .chain(&s.q)
                    .chain(&s.dq)
                    .chain(&s.tau)
                    .all(|x| x.is_finite());
            if bad.is_none() && (!finite || s.dq.iter().any(|d| d.abs() > bound)) {
                bad = Some(format!("sample {k}: {s:?} (bound {bound})"));
            }
            ys.push(s.y);
        }
        let w = l.alloc.get_reals(&["w[1]", "w[2]"]);
        ck.ok(w.iter().all(|x| x.is_finite()), || {
            format!("{}: w = {w:?}", c.what)
        });
        ck.ok(bad.is_none(), || {
            format!("{}: {}", c.what, bad.clone().unwrap())
        });
        if let Some(p) = c.settle {
            let last = *ys.last().unwrap();
            let d = (last[0] - p[0]).hypot(last[1] - p[1]);
            let window = (2.0 / l.ts) as usize;
            let path: f64 = ys[ys.len() - window..]
                .windows(2)
                .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
                .sum();
            let y0 = ys[ys.len() - window];
            let decrease = (y0[0] - p[0]).hypot(y0[1] - p[1]) - d;
            println!(
                "closed loop {}: final distance {d:.2e} m, path over the last 2 s {path:.2e} m, distance decrease {decrease:.2e} m",
                c.what
            );
            ck.ok(path <= APPROACH * decrease + APPROACH_SLACK, || format!("{}: oscillates: path {path:e} m over the last 2 s for a decrease of {decrease:e} m", c.what));
            worst = (worst.0.max(d), worst.1.max(path));
            ck.ok(d < SETTLE_TOL, || {
                format!("{}: ends {d:e} m from {p:?} (at {last:?})", c.what)
            });
            ck.ok(path < LAST_PATH_TOL, || {
                format!("{}: still moves {path:e} m over the last 2 s", c.what)
            });
        }
        assert_eq!(l.alloc.step(l.ts), OK);
    }
    println!(
        "closed loop: worst final distance {:.2e} m, worst last-2-s path {:.2e} m",
        worst.0, worst.1
    );
    ck.finish("closed_loop_under_stress");
}
