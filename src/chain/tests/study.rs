//! The robot study's case (eka_chain::study): at level 0 every uncertainty is the nominal run,
//! which is the robot FMUs' closed loop (closed_loop::run, equal bit for bit to the FMU pair:
//! tests/python/test_robot_fmus.py); the uncertainties change it; a noisy run repeats exactly.

use eka_chain::closed_loop::{ChainController, ChainPlant, run};
use eka_chain::robot::RobotSettings;
use eka_chain::study::{RobotSpec, make_case, run_case};
use eka_chain::{Chain, Task};
use eka_core::alloc::Method;
use eka_core::study::Uncertainty;

fn panda() -> Chain {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../packaging/robots/panda.urdf"
    );
    Chain::from_urdf_file(path, "panda_hand_tcp").unwrap()
}

/// Case 0 of seed 1 on the Panda's pose task under `u` at `level`, for `horizon` s.
fn go(u: Uncertainty, level: f64, horizon: f64) -> eka_core::study::Outcome {
    let chain = panda();
    run_case(&chain, Task::Pose, &spec(&chain, u, level), horizon).unwrap()
}

fn spec(chain: &Chain, u: Uncertainty, level: f64) -> RobotSpec {
    let (q0, y_ref) = make_case(chain, Task::Pose, 1, 0);
    RobotSpec {
        method: Method::Ekf2,
        uncertainty: u,
        level,
        seed: 1,
        index: 0,
        q0,
        target: y_ref,
    }
}

#[test]
fn the_nominal_case_is_the_robot_fmus_loop_and_every_level_zero_is_it() {
    let chain = panda();
    let nominal = go(Uncertainty::Noise, 0.0, 10.0);
    assert!(nominal.success, "{nominal:?}");
    for u in [Uncertainty::Delay, Uncertainty::Mismatch] {
        let same = go(u, 0.0, 10.0);
        assert_eq!(format!("{same:?}"), format!("{nominal:?}"), "{u:?} at 0");
    }
    let ts = go(Uncertainty::Ts, 0.001, 10.0);
    assert_eq!(
        format!("{ts:?}"),
        format!("{nominal:?}"),
        "Ts at the default"
    );
    // The same case in closed_loop::run (what the robot FMU pair computes): the same time to
    // converge, from its residuals.
    let s = spec(&chain, Uncertainty::Noise, 0.0);
    let cfg = RobotSettings::defaults(&chain, Task::Pose)
        .to_config(chain.n())
        .unwrap();
    let mut ctl = ChainController::new(chain.clone(), Task::Pose, &cfg).unwrap();
    let mut plant = ChainPlant::new(chain.clone(), cfg.gravity);
    let mut since: Option<usize> = None;
    let horizon = nominal.steps as f64 * cfg.alloc.ts;
    run(
        &mut ctl,
        &mut plant,
        &s.q0,
        &vec![0.0; chain.n()],
        &[(horizon, s.target.clone())],
        |x| {
            let p = x.r[..3].iter().map(|v| v * v).sum::<f64>().sqrt();
            let o = x.r[3..].iter().map(|v| v * v).sum::<f64>().sqrt();
            if p < 1e-4 && o < 1e-3 {
                since.get_or_insert(x.k);
            } else {
                since = None;
            }
        },
    )
    .unwrap();
    assert_eq!(since.map(|k| k as f64 * cfg.alloc.ts), Some(nominal.t_conv));
}

#[test]
fn the_uncertainties_change_the_case_and_a_noisy_one_repeats() {
    let chain = panda();
    let nominal = go(Uncertainty::Noise, 0.0, 2.0);
    // Joint offsets 10 % long: the true tip misses by centimetres.
    let off = go(Uncertainty::Mismatch, 0.1, 10.0);
    assert!(!off.success && off.final_err > 1e-3, "{off:?}");
    let noisy = go(Uncertainty::Noise, 1e-3, 2.0);
    let again = go(Uncertainty::Noise, 1e-3, 2.0);
    assert_eq!(format!("{noisy:?}"), format!("{again:?}"));
    assert_ne!(noisy.final_err, nominal.final_err);
    let late = go(Uncertainty::Delay, 1.0, 2.0);
    assert_ne!(late.final_err, nominal.final_err);
    // Two samples late, the velocity loop runs away: stopped at once, a miss.
    let away = go(Uncertainty::Delay, 2.0, 10.0);
    assert!(
        !away.success && away.final_err.is_infinite() && away.steps < 1000,
        "{away:?}"
    );
    let slow = go(Uncertainty::Ts, 0.002, 2.0);
    assert!(slow.steps <= 1000, "{slow:?}");
    assert!(
        run_case(
            &chain,
            Task::Pose,
            &spec(&chain, Uncertainty::Delay, 1.5),
            1.0
        )
        .is_err()
    );
}

#[test]
fn cases_start_and_end_inside_the_limits_a_tenth_of_a_metre_apart() {
    let chain = panda();
    let mut kin = eka_chain::Kinematics::new(&chain);
    for i in 0..20 {
        let (q0, y_ref) = make_case(&chain, Task::Pose, 1, i);
        for (q, j) in q0.iter().zip(chain.joints()) {
            assert!(*q > j.limits.lower && *q < j.limits.upper);
        }
        kin.update(&chain, &q0);
        let p = kin.tip_position();
        let d =
            ((p.x - y_ref[0]).powi(2) + (p.y - y_ref[1]).powi(2) + (p.z - y_ref[2]).powi(2)).sqrt();
        assert!(d >= 0.1, "case {i}: {d}");
    }
    assert_ne!(
        make_case(&chain, Task::Pose, 1, 0).0,
        make_case(&chain, Task::Pose, 2, 0).0
    );
}

/// A baseline has no limit rows: on case 0 DLS ends on the target by crossing a joint limit, which
/// is no success on a real arm; the EKF reaches inside them.
#[test]
fn reaching_across_a_joint_limit_is_no_success() {
    let chain = panda();
    let mut s = spec(&chain, Uncertainty::Noise, 0.0);
    s.method = Method::DlsFixed;
    let dls = run_case(&chain, Task::Pose, &s, 10.0).unwrap();
    assert!(dls.final_err < 1e-4 && !dls.success, "{dls:?}");
    assert!(go(Uncertainty::Noise, 0.0, 10.0).success);
}
