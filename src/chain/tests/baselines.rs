//! The classical baselines in chain form (the core's `TaskBaseline`, `TaskDls` on a URDF chain)
//! against the planar baselines, on the paper's arm written as a URDF.

mod common;

use common::{L, Lcg, planar_urdf, random_vec};
use eka_chain::closed_loop::{ChainControlConfig, ChainController, ChainPlant, ChainTask, run};
use eka_chain::{Chain, Task};
use eka_core::alloc::{self, AllocConfig, Method, TaskBaseline, TaskDls};
use eka_core::kinematics::PlanarArm;
use eka_core::scenario::{self, Scenario};
use nalgebra::{Vector2, Vector3};
use std::f64::consts::PI;

const BASELINES: [Method; 5] = [
    Method::PseudoInverse,
    Method::JacobianTranspose,
    Method::DlsFixed,
    Method::DlsAdaptive,
    Method::NullSpaceGradient,
];

/// A baseline's chain form on the planar task of `chain`.
enum ChainForm {
    Dls(TaskDls<ChainTask>),
    Other(TaskBaseline<ChainTask>),
}

impl ChainForm {
    fn new(chain: &Chain, method: Method, cfg: AllocConfig) -> Self {
        let kin = ChainTask::new(chain.clone(), Task::Planar);
        if method == Method::DlsFixed {
            ChainForm::Dls(TaskDls::new(kin, cfg, None).unwrap())
        } else {
            ChainForm::Other(TaskBaseline::new(kin, cfg, method, None).unwrap())
        }
    }

    fn allocate(&mut self, q: &[f64], w: &[f64], dq: &mut [f64]) {
        match self {
            ChainForm::Dls(d) => d.allocate(q, w, dq),
            ChainForm::Other(b) => b.allocate(q, w, dq),
        }
    }
}

/// Each chain form gives the planar baseline's Δq to 1e-12 (relative to the largest |Δq_i|):
/// the arithmetic is the planar code's (the core's test on `PlanarTask` is bit for bit), the
/// chain's J differs from the planar J in the last bits (tests/planar.rs: 1e-12), so Δq does too.
/// The gradient method's central differences (step 1e-6) amplify that by up to 1/(2·1e-6), so
/// its bound is 1e-9. Random configurations and increments, and the folded start.
#[test]
fn chain_baselines_equal_the_planar_baselines_on_the_planar_urdf() {
    let chain = Chain::from_urdf_str(&planar_urdf(), "tip").unwrap();
    let arm = PlanarArm::new(&[L; 3]).unwrap();
    let cfg = AllocConfig::default();
    let mut rng = Lcg(5);
    for method in BASELINES {
        let mut planar = alloc::build(method, &arm, &cfg).unwrap();
        let mut chained = ChainForm::new(&chain, method, cfg);
        let (mut a, mut b) = ([0.0; 3], [0.0; 3]);
        let mut worst = 0.0f64;
        for k in 0..500 {
            let q = if k == 0 {
                vec![0.0, PI, PI]
            } else {
                random_vec(&mut rng, 3, 3.2)
            };
            let w = Vector2::new(rng.uniform(-0.015, 0.015), rng.uniform(-0.015, 0.015));
            planar.allocate(&q, &w, &mut a);
            chained.allocate(&q, &[w.x, w.y], &mut b);
            let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-300);
            let tol = if method == Method::NullSpaceGradient {
                1e-9
            } else {
                1e-12
            };
            for i in 0..3 {
                let d = (a[i] - b[i]).abs() / scale;
                worst = worst.max(d);
                assert!(d < tol, "{method:?} q = {q:?}: {a:?} vs {b:?}");
            }
        }
        println!("{}: largest relative difference {worst:e}", method.name());
    }
}

/// 3 s of the paper's loop with each method through the chain loop give the planar loop's end
/// error and peak rates to 1e-9: from a regular start (0.3, 2.0, 0.5) to an inner target
/// (−0.5, 0.4) for every method, and from the paper's folded start (0, π, π) to its target
/// (−1.2, 0) for the EKF and the pseudo-inverse.
/// The pseudo-inverse is stuck at the fold, as the paper says: the error along the lost
/// direction x gets no Δq and the arm does not move; the paper's EKF leaves it. (The other
/// baselines leave the exact fold on rounding: J's x-row is ~1e-17 there and the chain's and the
/// planar code's differ in those digits, so their escapes are not comparable; measured after
/// 3 s: transpose 0.121 against 0.038 m, dls 1.3e-3 against 2.8e-5 m.)
#[test]
fn the_papers_target_with_each_method_through_the_chain_loop() {
    let chain = Chain::from_urdf_str(&planar_urdf(), "tip").unwrap();
    let folded = [0.0, PI, PI];
    let regular = [0.3, 2.0, 0.5];
    let runs = [Method::Ekf2]
        .into_iter()
        .chain(BASELINES)
        .map(|m| (m, regular, [-0.5, 0.4]))
        .chain([Method::Ekf2, Method::PseudoInverse].map(|m| (m, folded, [-1.2, 0.0])));
    for (method, q0, target) in runs {
        let mut s = Scenario::paper(method);
        s.targets.truncate(1);
        s.targets[0] = (3.0, Vector2::new(target[0], target[1]));
        s.q0 = q0.to_vec();
        let reference = scenario::run(&s, |_| {}).unwrap();
        let cc = &s.controller;
        let cfg = ChainControlConfig {
            alloc: cc.alloc,
            baseline: (method != Method::Ekf2).then_some(method),
            kw: vec![cc.kw; 3],
            qd_sat: Some(vec![cc.alloc.qd_sat; 3]),
            limit_margin: None,
            gravity: Vector3::zeros(),
            ..ChainControlConfig::defaults(3)
        };
        let mut ctl = ChainController::new(chain.clone(), Task::Planar, &cfg).unwrap();
        assert_eq!(ctl.method(), method);
        let mut plant = ChainPlant::new(chain.clone(), Vector3::zeros());
        let targets = vec![(3.0, target.to_vec())];
        let mut moved = 0.0f64;
        let summary = run(&mut ctl, &mut plant, &q0, &[0.0; 3], &targets, |x| {
            for i in 0..3 {
                moved = moved.max((x.q[i] - q0[i]).abs());
            }
        })
        .unwrap();
        let (e, e_ref) = (summary.final_errors[0], reference.final_errors[0]);
        println!(
            "{} from {q0:?}: end error {e} (planar {e_ref}), joints moved ≤ {moved:e}",
            method.name()
        );
        assert!((e - e_ref).abs() < 1e-9, "{method:?}: {e} vs {e_ref}");
        assert!((summary.max_rate - reference.max_rate).abs() < 1e-9);
        assert!((summary.max_commanded_rate - reference.max_commanded_rate).abs() < 1e-9);
        if q0 == folded {
            if method == Method::PseudoInverse {
                assert!(moved < 1e-9, "pinv moved {moved}");
                assert!((e - 1.6).abs() < 1e-9, "pinv error {e}");
            } else {
                assert!(moved > 0.1 && e < 1.0, "the EKF stayed: {e}");
            }
        }
    }
}
