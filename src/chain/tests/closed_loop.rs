//! The generic closed loop (the m-dimensional EKF on a URDF chain, ABA plant) against the
//! project's planar loop, joint limits as EKF rows in a closed loop, and no allocation per step.

mod common;

eka_testkit::counting_allocator!();

use common::{L, planar_urdf};
use eka_chain::closed_loop::{ChainControlConfig, ChainController, ChainPlant, run};
use eka_chain::{Chain, Task};
use eka_core::alloc::Method;
use eka_core::scenario::{self, Scenario};
use eka_testkit::allocations;
use nalgebra::Vector3;
use std::f64::consts::PI;

/// The paper's arm as a URDF with the configuration of `Scenario::paper(Ekf2)`.
fn paper_loop(gravity: Vector3<f64>) -> (ChainController, ChainPlant, Vec<(f64, Vec<f64>)>) {
    let chain = Chain::from_urdf_str(&planar_urdf(), "tip").unwrap();
    let s = Scenario::paper(Method::Ekf2);
    let cc = &s.controller;
    let cfg = ChainControlConfig {
        alloc: cc.alloc,
        kw: vec![cc.kw; 3],
        qd_sat: Some(vec![cc.alloc.qd_sat; 3]),
        limit_margin: None,
        gravity,
        ..ChainControlConfig::defaults(3)
    };
    let ctl = ChainController::new(chain.clone(), Task::Planar, &cfg).unwrap();
    let plant = ChainPlant::new(chain, gravity);
    let targets = s
        .targets
        .iter()
        .map(|(t, y)| (*t, vec![y.x, y.y]))
        .collect();
    (ctl, plant, targets)
}

/// The paper's run (§IV-B: folded start, target (−1.2, 0) to 31 s, then (0, 0) to 62 s) through
/// the generic path equals the planar loop's figures to 1e-9, with gravity along −z (normal to
/// the plane: no torque, and its compensation is zero).
#[test]
fn planar_urdf_through_the_generic_path_gives_the_papers_results() {
    let reference = scenario::run(&Scenario::paper(Method::Ekf2), |_| {}).unwrap();
    for g in [Vector3::zeros(), Vector3::new(0.0, 0.0, -9.81)] {
        let (mut ctl, mut plant, targets) = paper_loop(g);
        let s = run(
            &mut ctl,
            &mut plant,
            &[0.0, PI, PI],
            &[0.0; 3],
            &targets,
            |_| {},
        )
        .unwrap();
        println!("gravity {g:?}: chain {s:?}\nplanar {reference:?}");
        assert_eq!(s.final_errors.len(), 2);
        for (a, b) in s.final_errors.iter().zip(&reference.final_errors) {
            assert!((a - b).abs() < 1e-9, "end error {a} vs {b}");
        }
        for (what, a, b) in [
            ("max |y2|", s.max_y2, reference.max_vr),
            ("max |qd|", s.max_rate, reference.max_rate),
            (
                "max commanded rate",
                s.max_commanded_rate,
                reference.max_commanded_rate,
            ),
        ] {
            assert!((a - b).abs() < 1e-9, "{what}: {a} vs {b}");
        }
        println!(
            "differences: end {:e} {:e}, max |y2| {:e}, max |qd| {:e}",
            (s.final_errors[0] - reference.final_errors[0]).abs(),
            (s.final_errors[1] - reference.final_errors[1]).abs(),
            (s.max_y2 - reference.max_vr).abs(),
            (s.max_rate - reference.max_rate).abs()
        );
    }
}

/// The paper's arm standing in a vertical plane (joints about z, gravity along −y, compensated),
/// K_w = 10, joint 2 limited to ±0.6 rad: from (0.3, 0.2, 0.3) towards (0.2, 0.7) the free arm
/// swings q2 to 0.90 rad on the way; with the EKF's limit rows (margin 0.02 rad, the default
/// velocity-damper gains) the rows act, joint 2 never leaves its limits and the tip still reaches
/// the target (the redundancy takes up the bend). With the paper's K_w = 3 in this vertical plane the
/// constrained arm ends in a limit cycle of 1e-2 m instead (docs/paper-notes.md).
#[test]
fn a_target_pulling_a_joint_past_its_limit_is_reached_inside_the_limits() {
    let limited = planar_urdf().replacen(
        "<joint name=\"q2\" type=\"continuous\">",
        "<joint name=\"q2\" type=\"revolute\"><limit lower=\"-0.6\" upper=\"0.6\" velocity=\"10\" effort=\"100\"/>",
        1,
    );
    let g = Vector3::new(0.0, -9.81, 0.0);
    let target = vec![(20.0, vec![0.2, 0.7])];
    let q0 = [0.3, 0.2, 0.3];
    let mut results = Vec::new();
    for margin in [None, Some(0.02)] {
        let chain = Chain::from_urdf_str(&limited, "tip").unwrap();
        let cfg = ChainControlConfig {
            limit_margin: margin,
            gravity: g,
            kw: vec![10.0; 3],
            ..ChainControlConfig::defaults(3)
        };
        let mut ctl = ChainController::new(chain.clone(), Task::Planar, &cfg).unwrap();
        let mut plant = ChainPlant::new(chain, g);
        let mut q2 = (f64::INFINITY, f64::NEG_INFINITY);
        let mut rows = 0;
        let s = run(&mut ctl, &mut plant, &q0, &[0.0; 3], &target, |x| {
            q2 = (q2.0.min(x.q[1]), q2.1.max(x.q[1]));
            rows += x.limit_rows;
        })
        .unwrap();
        println!(
            "margin {margin:?}: q2 in [{}, {}], {rows} limit rows, {s:?}",
            q2.0, q2.1
        );
        results.push((s, q2, rows));
    }
    let (free, free_q2, _) = &results[0];
    assert!(
        free_q2.0 < -0.6 || free_q2.1 > 0.6,
        "the free arm stays within ±0.6: no test"
    );
    assert!(free.final_errors[0] < 1e-6);
    let (lim, lim_q2, rows) = &results[1];
    assert!(*rows > 0, "the limit rows never acted");
    assert!(
        lim_q2.0 >= -0.6 && lim_q2.1 <= 0.6,
        "q2 left its limits: {lim_q2:?}"
    );
    assert!(lim.min_limit_distance > 0.0);
    assert!(
        lim.final_errors[0] < 1e-6,
        "end error {}",
        lim.final_errors[0]
    );
    // The reach of the arm is not the question here: the target is inside it.
    assert!((0.2f64).hypot(0.7) < 3.0 * L);
}

/// The controller's sample and the plant's step allocate nothing once built (planar, position and
/// pose tasks on spatial chains, with limits and gravity; the pose case with K_w = M(q)/T_v), for
/// every method (the EKFs and the baselines).
#[test]
fn a_chain_sample_and_step_allocate_nothing() {
    let mut rng = common::Lcg(9);
    for (n, task) in [(3, Task::Planar), (6, Task::Position), (7, Task::Pose)] {
        let chain =
            Chain::from_urdf_str(&common::random_urdf(&mut rng, n, "revolute"), "tip").unwrap();
        for method in Method::ALL {
            let mut cfg = ChainControlConfig::defaults(n);
            // The pose case with the mass-matrix velocity loop (a CRBA per sample).
            cfg.mass_scaled = (task == Task::Pose).then_some(0.002);
            match method {
                Method::Ekf2 => {}
                Method::Ekf1 => cfg.order = eka_core::alloc::EkfOrder::First,
                b => cfg.baseline = Some(b),
            }
            let mut ctl = ChainController::new(chain.clone(), task, &cfg).unwrap();
            assert_eq!(ctl.method(), method);
            let mut plant = ChainPlant::new(chain.clone(), cfg.gravity);
            let mut q = chain.default_configuration();
            let mut qd = vec![0.0; n];
            let mut tau = vec![0.0; n];
            let y_ref = match task {
                Task::Pose => vec![0.1, 0.2, 0.3, 0.5, 0.5, 0.5, 0.5],
                t => vec![0.1; t.output_dim()],
            };
            let count = allocations(|| {
                for _ in 0..50 {
                    ctl.sample(&q, &qd, &y_ref, &mut tau).unwrap();
                    plant.integrate(&mut q, &mut qd, &tau, 1e-3);
                }
            });
            assert_eq!(
                count, 0,
                "n = {n}, {task:?} {method:?}: {count} allocations"
            );
        }
    }
}
