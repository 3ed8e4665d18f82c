//! The paper's own tuning under every reading of its text (docs/paper-notes.md §13):
//! `cargo run --release --example paper_tuning` (about 70 s on one core; `-- table`,
//! `-- defaults` or `-- kw` for one part). Runs the §IV-B scenario with the published
//! parameters (w_sat = 0.015 m, R = diag(1e-5, 1e-5, 1.23e-5), Q = 4e-6 I, P0 = 5e-5 I, K_w = 3,
//! Ts = 1 ms, q̇_sat = 10 rad/s) for each combination of
//!
//! * the arm (`plant`): uniform rods with the torque held over Ts (the default loop,
//!   `scenario::run`), rods with a continuous velocity loop (u = K_w (Δq/Ts − q̇(t)) at every
//!   integration stage, Δq held), point masses at the link ends, point masses at mid-length (no
//!   rotational inertia), and the ideal velocity loop q ← q + Δq (`Plant::Kinematic`);
//! * the saturation of w (`sat`): per component with w_max = w_sat in eq. (23), per component
//!   with w_max = √2 w_sat (the largest norm the clamp allows: "w_max the maximal norm of w"),
//!   and by norm;
//! * k of eq. (22) (`ns`): projected on null(J) (our default) or the literal null(M);
//! * the noise values (`noise`): variances as published, R as standard deviations (R → R²), or
//!   R, Q and P0 all as standard deviations, or each R the total of its block, split over the
//!   block's rows (m1: 2, m2 and m3: 3);
//!
//! then the default tuning on each arm and larger K_w on the rods. Columns: e31, e62 (the
//! end-effector error at 31 s and 62 s, m), vr (max |y₂| over the run, m), vr1 and vr2 (over each
//! movement), rate (the largest commanded |Δq_i|/Ts, rad/s), and "ok" when e31, e62 < 3·10⁻⁴ m,
//! vr < 0.01 m (the paper's numbers). Before the table it checks its own loop against
//! `scenario::run` (bit for bit, for the two plants the core has) and its point-mass model
//! against `ArmDynamics` with rod parameters.

use eka_core::alloc::{Method, NullSpaceMode, WSaturation};
use eka_core::control::Controller;
use eka_core::dynamics::ArmDynamics;
use eka_core::kinematics::PlanarArm;
use eka_core::scenario::{self, Scenario};
use nalgebra::{Matrix3, Vector3};

#[derive(Clone, Copy, Debug, PartialEq)]
enum Arm {
    /// Uniform rods, u held over each sample (the core's `Plant::Dynamic`).
    RodsHeld,
    /// Uniform rods, u = K_w (Δq/Ts − q̇) evaluated at every RK4 stage.
    RodsContinuous,
    /// Each link's mass ρ l at its far end.
    PointEnd,
    /// Each link's mass ρ l at its middle, no inertia about it.
    PointMid,
    /// q ← q + Δq (the core's `Plant::Kinematic`).
    Kinematic,
}

impl Arm {
    const ALL: [Arm; 5] = [
        Arm::RodsHeld,
        Arm::RodsContinuous,
        Arm::PointEnd,
        Arm::PointMid,
        Arm::Kinematic,
    ];
    fn name(self) -> &'static str {
        match self {
            Arm::RodsHeld => "rods, u held",
            Arm::RodsContinuous => "rods, continuous loop",
            Arm::PointEnd => "point masses at ends",
            Arm::PointMid => "point masses at mid",
            Arm::Kinematic => "ideal velocity loop",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Sat {
    Comp,
    CompSqrt2,
    Norm,
}

impl Sat {
    const ALL: [Sat; 3] = [Sat::Comp, Sat::CompSqrt2, Sat::Norm];
    fn name(self) -> &'static str {
        match self {
            Sat::Comp => "comp",
            Sat::CompSqrt2 => "comp, w_max=√2 w_sat",
            Sat::Norm => "norm",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Noise {
    Variance,
    /// Each value of R is the block's total, shared by its rows (m1: 2, m2 and m3: 3).
    PerRow,
    RStd,
    AllStd,
}

impl Noise {
    const ALL: [Noise; 4] = [Noise::Variance, Noise::PerRow, Noise::RStd, Noise::AllStd];
    fn name(self) -> &'static str {
        match self {
            Noise::Variance => "variances",
            Noise::PerRow => "R split over rows",
            Noise::RStd => "R as σ",
            Noise::AllStd => "R, Q, P0 as σ",
        }
    }
}

/// The planar chain of point-like or rod links: link i of mass m_i, centre of mass at c_i l_i
/// from its joint, inertia j_i about it. In absolute angles θ the inertia is
/// M_ab = μ_ab cos(θ_a − θ_b) with μ_ab = l_a l_b (m_b c_b + R_b) for a < b and
/// μ_aa = l_a² (m_a c_a² + R_a) + j_a, R_b the mass beyond link b (the derivation of
/// `eka_core::dynamics`, with c and j free); A = Tᵀ M T, Cq = Tᵀ c_θ.
struct Chain {
    mu: Matrix3<f64>,
}

impl Chain {
    fn new(l: [f64; 3], m: [f64; 3], c: [f64; 3], j: [f64; 3]) -> Self {
        let tail = [m[1] + m[2], m[2], 0.0];
        let mu = Matrix3::from_fn(|a, b| {
            let (a, b) = (a.min(b), a.max(b));
            if a == b {
                l[a] * l[a] * (m[a] * c[a] * c[a] + tail[a]) + j[a]
            } else {
                l[a] * l[b] * (m[b] * c[b] + tail[b])
            }
        });
        Self { mu }
    }

    fn acceleration(&self, q: &Vector3<f64>, qd: &Vector3<f64>, u: &Vector3<f64>) -> Vector3<f64> {
        let th = Vector3::new(q[0], q[0] + q[1], q[0] + q[1] + q[2]);
        let thd = Vector3::new(qd[0], qd[0] + qd[1], qd[0] + qd[1] + qd[2]);
        let m = Matrix3::from_fn(|a, b| self.mu[(a, b)] * (th[a] - th[b]).cos());
        let ct = Vector3::from_fn(|a, _| {
            (0..3)
                .map(|b| self.mu[(a, b)] * (th[a] - th[b]).sin() * thd[b] * thd[b])
                .sum()
        });
        let t = Matrix3::new(1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0);
        let a = t.transpose() * m * t;
        let cq = t.transpose() * ct;
        a.cholesky()
            .expect("A is positive definite")
            .solve(&(u - cq))
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct Result {
    e31: f64,
    e62: f64,
    vr: f64,
    vr1: f64,
    vr2: f64,
    rate: f64,
}

impl Result {
    fn ok(&self) -> bool {
        self.e31 < 3e-4 && self.e62 < 3e-4 && self.vr < 0.01
    }
}

/// The paper's scenario with the paper's published tuning, in the reading (`sat`, `ns`, `noise`).
fn paper_scenario(sat: Sat, ns: NullSpaceMode, noise: Noise) -> Scenario {
    let mut s = Scenario::paper(Method::Ekf2);
    let a = &mut s.controller.alloc;
    a.w_sat = 0.015;
    a.ekf.r_model = 1e-5;
    a.ekf.r_square = 1e-5;
    a.ekf.r_sat = 1.23e-5;
    a.ekf.q = [4e-6; 3];
    a.ekf.p0 = 5e-5;
    a.ekf.null_space = ns;
    a.w_saturation = if sat == Sat::Norm {
        WSaturation::Norm
    } else {
        WSaturation::Componentwise
    };
    if sat == Sat::CompSqrt2 {
        a.ekf.k_scale = std::f64::consts::FRAC_1_SQRT_2;
    }
    if noise == Noise::PerRow {
        a.ekf.r_model /= 2.0;
        a.ekf.r_square /= 3.0;
        a.ekf.r_sat /= 3.0;
    }
    let sq = |x: &mut f64| *x *= *x;
    if noise != Noise::Variance {
        sq(&mut a.ekf.r_model);
        sq(&mut a.ekf.r_square);
        sq(&mut a.ekf.r_sat);
    }
    if noise == Noise::AllStd {
        a.ekf.q.iter_mut().for_each(sq);
        sq(&mut a.ekf.p0);
    }
    s
}

/// The loop of `scenario::run_measured` (same order of operations) on the arm `arm`.
fn run(s: &Scenario, arm: Arm) -> Result {
    let cc = &s.controller;
    let mut ctl = Controller::new(cc.clone()).expect("a valid configuration");
    let kin = PlanarArm::new(&cc.lengths).unwrap();
    let mut rods = ArmDynamics::new(&cc.lengths, s.rho).unwrap();
    let l = [cc.lengths[0], cc.lengths[1], cc.lengths[2]];
    let m = l.map(|x| s.rho * x);
    let chain = match arm {
        Arm::PointEnd => Chain::new(l, m, [1.0; 3], [0.0; 3]),
        Arm::PointMid => Chain::new(l, m, [0.5; 3], [0.0; 3]),
        _ => Chain::new(l, m, [0.5; 3], [0, 1, 2].map(|i| m[i] * l[i] * l[i] / 12.0)),
    };
    let ts = cc.alloc.ts;
    // RK4 sub-steps: 1e-4 s, shorter for a stiff continuous loop (the fastest mode of the
    // velocity loop has the time constant λ_min(A)/K_w ≥ 0.0082/K_w s on this arm).
    let sub = 10.max((cc.kw / 10.0).ceil() as usize);
    let (mut q, mut qd) = (s.q0.clone(), s.qd0.clone());
    let mut tau = vec![0.0; 3];
    let mut r = Result::default();
    let mut errors = Vec::new();
    let mut interval = 0;
    let steps = s.steps();
    for k in 0..=steps {
        let t = k as f64 * ts;
        let target = s.target_at(k);
        while interval < s.targets.len() && t + 1e-9 * ts >= s.targets[interval].0 {
            errors.push((kin.forward(&q) - s.targets[interval].1).norm());
            interval += 1;
        }
        let y = kin.forward(&q);
        r.vr = r.vr.max(y.y.abs());
        if t < s.targets[0].0 {
            r.vr1 = r.vr1.max(y.y.abs());
        } else {
            r.vr2 = r.vr2.max(y.y.abs());
        }
        if k == steps {
            break;
        }
        ctl.sample(&q, &qd, &target, &mut tau);
        let dq = ctl.last_dq().to_vec();
        for d in &dq {
            r.rate = r.rate.max(d.abs() / ts);
        }
        match arm {
            Arm::RodsHeld => rods.integrate(&mut q, &mut qd, &tau, ts),
            Arm::Kinematic => {
                for i in 0..3 {
                    q[i] += dq[i];
                    qd[i] = dq[i] / ts;
                }
            }
            _ => {
                // RK4, `sub` steps per sample; the torque held, or recomputed from the stage's
                // q̇ for the continuous velocity loop.
                let continuous = arm == Arm::RodsContinuous;
                let (held, dqv) = (
                    Vector3::from_column_slice(&tau),
                    Vector3::from_column_slice(&dq),
                );
                let u = |v: &Vector3<f64>| {
                    if continuous {
                        (dqv / ts - v) * cc.kw
                    } else {
                        held
                    }
                };
                let f = |x: &Vector3<f64>, v: &Vector3<f64>| chain.acceleration(x, v, &u(v));
                let (mut x, mut v) = (
                    Vector3::from_column_slice(&q),
                    Vector3::from_column_slice(&qd),
                );
                let h = ts / sub as f64;
                for _ in 0..sub {
                    let a1 = f(&x, &v);
                    let (x2, v2) = (x + v * (h / 2.0), v + a1 * (h / 2.0));
                    let a2 = f(&x2, &v2);
                    let (x3, v3) = (x + v2 * (h / 2.0), v + a2 * (h / 2.0));
                    let a3 = f(&x3, &v3);
                    let (x4, v4) = (x + v3 * h, v + a3 * h);
                    let a4 = f(&x4, &v4);
                    x += (v + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
                    v += (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
                }
                q.copy_from_slice(x.as_slice());
                qd.copy_from_slice(v.as_slice());
            }
        }
        if q.iter().chain(&qd).any(|x| !x.is_finite()) {
            return Result {
                e31: f64::NAN,
                e62: f64::NAN,
                ..r
            };
        }
    }
    r.e31 = errors[0];
    r.e62 = errors[1];
    r
}

/// This loop is the core's, and the rod chain is `ArmDynamics`.
fn self_check() {
    for plant in [scenario::Plant::Dynamic, scenario::Plant::Kinematic] {
        let mut s = paper_scenario(Sat::Comp, NullSpaceMode::ProjectJ, Noise::Variance);
        s.targets = vec![(1.0, s.targets[0].1), (2.0, s.targets[1].1)];
        s.plant = plant;
        let core = scenario::run(&s, |_| {}).unwrap();
        let arm = if plant == scenario::Plant::Dynamic {
            Arm::RodsHeld
        } else {
            Arm::Kinematic
        };
        let mine = run(&s, arm);
        assert_eq!(core.final_errors, vec![mine.e31, mine.e62], "{plant:?}");
        assert_eq!(core.max_vr, mine.vr, "{plant:?}");
    }
    let l = [0.4; 3];
    let m = l.map(|x| 3.39 * x);
    let chain = Chain::new(l, m, [0.5; 3], m.map(|x| x * 0.16 / 12.0));
    let mut rods = ArmDynamics::new(&l, 3.39).unwrap();
    let mut qdd = [0.0; 3];
    for (q, qd, u) in [
        ([0.3, -1.1, 2.0], [0.5, -2.0, 3.0], [1.0, -0.5, 0.2]),
        ([0.0, 3.1, 3.1], [4.0, 1.0, -7.0], [0.0, 2.0, -3.0]),
    ] {
        rods.acceleration(&q, &qd, &u, &mut qdd);
        let a = chain.acceleration(&q.into(), &qd.into(), &u.into());
        let d = (a - Vector3::from(qdd)).amax() / Vector3::from(qdd).amax();
        assert!(d < 1e-12, "the rod chain differs from ArmDynamics by {d:e}");
    }
    eprintln!("self-check: this loop equals scenario::run; the rod chain equals ArmDynamics");
}

fn row(label: &str, r: &Result) {
    println!(
        "| {label} | {:.2e} | {:.2e} | {:.4} | {:.4} | {:.4} | {:.2} | {} |",
        r.e31,
        r.e62,
        r.vr,
        r.vr1,
        r.vr2,
        r.rate,
        if r.ok() { "**ok**" } else { "" }
    );
}

fn main() {
    let what = std::env::args().nth(1).unwrap_or_else(|| "all".into());
    let all = what == "all";
    if !["all", "table", "defaults", "kw"].contains(&what.as_str()) {
        eprintln!("usage: paper_tuning [all|table|defaults|kw]");
        std::process::exit(2);
    }
    self_check();
    if all || what == "table" {
        println!("| arm | sat | ns | noise | e31 | e62 | vr | vr1 | vr2 | rate | ok |");
        println!("|---|---|---|---|---|---|---|---|---|---|---|");
        for arm in Arm::ALL {
            for ns in [NullSpaceMode::ProjectJ, NullSpaceMode::LiteralM] {
                for sat in Sat::ALL {
                    for noise in Noise::ALL {
                        let r = run(&paper_scenario(sat, ns, noise), arm);
                        let ns = if ns == NullSpaceMode::ProjectJ {
                            "J"
                        } else {
                            "M"
                        };
                        let label =
                            format!("{} | {} | {ns} | {}", arm.name(), sat.name(), noise.name());
                        row(&label, &r);
                    }
                }
            }
        }
        println!();
    }
    if all || what == "defaults" {
        println!("The default tuning (w_sat = 0.0075 m, R_sat = 3e-4) on each arm:");
        println!();
        println!("| arm | e31 | e62 | vr | vr1 | vr2 | rate | ok |");
        println!("|---|---|---|---|---|---|---|---|");
        for arm in Arm::ALL {
            row(arm.name(), &run(&Scenario::paper(Method::Ekf2), arm));
        }
        println!();
    }
    if all || what == "kw" {
        println!("The paper's tuning (comp, J, variances) with other K_w:");
        println!();
        println!("| arm, K_w | e31 | e62 | vr | vr1 | vr2 | rate | ok |");
        println!("|---|---|---|---|---|---|---|---|");
        // The sampled loop (u held) is stable only for K_w Ts / λ_min(A) < 2, K_w < 16 at the
        // worst configuration of this arm (λ_min(A) = 0.0082 kg m²); the continuous loop tends
        // to the ideal one as K_w grows.
        for (arm, kw) in [
            (Arm::RodsHeld, 10.0),
            (Arm::RodsContinuous, 10.0),
            (Arm::RodsContinuous, 30.0),
            (Arm::RodsContinuous, 100.0),
            (Arm::RodsContinuous, 300.0),
            (Arm::RodsContinuous, 1000.0),
        ] {
            let mut s = paper_scenario(Sat::Comp, NullSpaceMode::ProjectJ, Noise::Variance);
            s.controller.kw = kw;
            row(&format!("{}, {kw}", arm.name()), &run(&s, arm));
        }
    }
}
