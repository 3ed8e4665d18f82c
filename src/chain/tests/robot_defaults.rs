//! The rule of the robot allocators' defaults (`RobotSettings::robot_rule`, docs/paper-notes.md
//! §15): the paper's values on the paper's arm, R_model and f1 at the scale of a real robot.

mod common;

use common::planar_urdf;
use eka_chain::Chain;
use eka_chain::robot::RobotSettings;
use eka_chain::task::Task;
use eka_core::alloc::WSaturation;
use eka_core::params;

fn shipped(file: &str, tip: &str) -> Chain {
    let path = format!(
        "{}/../../packaging/robots/{file}",
        env!("CARGO_MANIFEST_DIR")
    );
    Chain::from_urdf_str(&std::fs::read_to_string(path).unwrap(), tip).unwrap()
}

#[test]
fn the_paper_arm_gets_the_papers_tuning_to_the_bit() {
    let chain = Chain::from_urdf_str(&planar_urdf(), "tip").unwrap();
    let d = RobotSettings::defaults(&chain, Task::Planar);
    assert_eq!(d.scales(&chain), (1.0, 1.0));
    let paper = params::defaults(params::DEFAULT_LENGTHS.to_vec());
    assert_eq!(d.tuning.alloc, paper.alloc);
}

/// On the shipped Panda and UR5, whose joints move 4 and 3 times less per sample than the
/// paper's at their URDF rate limits: R_model by s_y², f1 = 1 − (1 − f1⁰) s_q, w saturated by
/// its norm for the UR5's position task; every other value the paper's.
#[test]
fn a_real_arm_gets_r_model_and_f1_at_its_scale() {
    let paper = params::defaults(params::DEFAULT_LENGTHS.to_vec()).alloc;
    for (chain, s_q, task, w_saturation) in [
        (
            shipped("panda.urdf", "panda_hand_tcp"),
            0.2361,
            Task::Pose,
            WSaturation::Componentwise,
        ),
        (
            shipped("ur5.urdf", "tool0"),
            0.3142,
            Task::Position,
            WSaturation::Norm,
        ),
    ] {
        let d = RobotSettings::defaults(&chain, task);
        let (q, y) = d.scales(&chain);
        assert!((q - s_q).abs() < 1e-4, "s_q = {q}");
        assert!(y > q && y < 0.5, "s_y = {y}");
        let e = d.tuning.alloc.ekf;
        assert!((e.r_model / paper.ekf.r_model - y * y).abs() < 1e-12);
        assert!(
            e.r_model > 5e-7 && e.r_model < 2e-6,
            "R_model = {}",
            e.r_model
        );
        let f1 = e.f[0];
        assert!((f1 - (1.0 - (1.0 - paper.ekf.f[0]) * q)).abs() < 1e-15);
        assert!(f1 > 0.89 && f1 < 0.93, "f1 = {f1}");
        let mut rest = d.tuning.alloc;
        rest.ekf.r_model = paper.ekf.r_model;
        rest.ekf.f[0] = paper.ekf.f[0];
        assert_eq!(rest.w_saturation, w_saturation);
        rest.w_saturation = paper.w_saturation;
        assert_eq!(rest, paper);
    }
}

/// A robot whose joints move more per sample than the paper's (s_q > 1, s_y > 1) keeps the
/// paper's f1 and R_model: the rule never shortens the prior's memory below the paper's, and
/// w_sat bounds the task's motion in a sample however fast the joints are.
#[test]
fn a_faster_arm_keeps_the_papers_f1_and_r_model() {
    let chain = Chain::from_urdf_str(&planar_urdf(), "tip").unwrap();
    let paper = params::defaults(params::DEFAULT_LENGTHS.to_vec()).alloc;
    let mut d = RobotSettings::defaults(&chain, Task::Planar);
    d.qd_sat = vec![2.0 * paper.qd_sat; 3];
    d.robot_rule(&chain);
    let (s_q, s_y) = d.scales(&chain);
    assert_eq!((s_q, s_y), (2.0, 2.0));
    assert_eq!(d.tuning.alloc.ekf.f, paper.ekf.f);
    assert_eq!(d.tuning.alloc.ekf.r_model, paper.ekf.r_model);
}

/// At the tables' Ts the defaults for a Ts are the defaults to the bit; at another Ts only Ts
/// and T_v = 1.25 Ts change: the rule compares rates, so R_model and f1 are those of 1 ms
/// (derived from a sample's motion at 5 ms they reached 4 and 6 of 20 targets, paper-notes §15).
#[test]
fn the_defaults_follow_the_sample_period() {
    use eka_chain::robot::{DEFAULT_T_V, T_V_PER_TS};
    let paper = params::defaults(params::DEFAULT_LENGTHS.to_vec()).alloc;
    for (chain, task) in [
        (
            Chain::from_urdf_str(&planar_urdf(), "tip").unwrap(),
            Task::Planar,
        ),
        (shipped("panda.urdf", "panda_hand_tcp"), Task::Pose),
        (shipped("ur5.urdf", "tool0"), Task::Position),
    ] {
        let d = RobotSettings::defaults(&chain, task);
        assert_eq!(RobotSettings::defaults_at(&chain, task, paper.ts), d);
        assert_eq!(d.t_v, DEFAULT_T_V);
        assert_eq!(T_V_PER_TS * paper.ts, DEFAULT_T_V);
        for ts in [2e-3, 5e-3, 2e-4] {
            let mut d2 = RobotSettings::defaults_at(&chain, task, ts);
            assert_eq!((d2.tuning.alloc.ts, d2.t_v), (ts, T_V_PER_TS * ts));
            assert_eq!(d2.scales(&chain), d.scales(&chain));
            d2.to_config(chain.n()).unwrap();
            (d2.tuning.alloc.ts, d2.t_v) = (paper.ts, DEFAULT_T_V);
            assert_eq!(d2, d);
        }
    }
}

/// Held over a sample, the velocity loop q̇ ← q̇ + (Ts/T_v)(u − q̇) is unstable for
/// Ts/T_v ≥ 2: such settings are refused with the rule, just inside are accepted, and the
/// diagonal gain (T_v = 0) has no such bound.
#[test]
fn a_velocity_loop_slower_than_half_a_sample_is_refused() {
    let chain = shipped("panda.urdf", "panda_hand_tcp");
    let mut s = RobotSettings::defaults(&chain, Task::Pose);
    let n = chain.n();
    s.tuning.alloc.ts = 2.0 * s.t_v;
    let e = s.to_config(n).unwrap_err();
    assert!(e.contains("unstable") && e.contains("Ts/T_v >= 2"), "{e}");
    s.tuning.alloc.ts = 1.999 * s.t_v;
    s.to_config(n).unwrap();
    s.tuning.alloc.ts = 8.0 * s.t_v;
    assert!(s.to_config(n).is_err());
    s.t_v = 0.0;
    s.to_config(n).unwrap();
}
