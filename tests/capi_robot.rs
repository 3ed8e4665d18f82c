//! The robot API (`eka_robot_*`, src/capi/robot.rs) called in-process as a C host would: its
//! numbers are the chain library's and the robot FMUs' to the bit, its defaults are the
//! `<Name>Allocator` FMU's, every refusal is named and changes nothing, handles that are not live
//! are caught, and a step allocates nothing.

use eka_chain::closed_loop::ChainPlant;
use eka_chain::robot::{RobotSettings, advance};
use eka_chain::{Chain, Dynamics, Kinematics, Task};
use eka_fmi2::{Model, Warnings};
use eka_models::robot::{AllocatorLayout, ArmLayout, Robot, RobotAllocator, RobotArm};
use ekf_allocator::*;
use nalgebra::{DMatrix, Vector3};
use std::ffi::{CStr, CString, c_char};
use std::ptr;
use std::sync::Arc;

eka_testkit::counting_allocator!();
use eka_testkit::allocations;

use EkaStatus::*;

const PANDA: &str = include_str!("../packaging/robots/panda.urdf");
const UR5: &str = include_str!("../packaging/robots/ur5.urdf");

/// The shipped robots and their tasks, as `make fmus` makes them.
fn robots() -> [(&'static str, &'static str, &'static str, Task); 2] {
    [
        ("Panda", PANDA, "panda_hand_tcp", Task::Pose),
        ("UR5", UR5, "tool0", Task::Position),
    ]
}

fn last_error() -> String {
    let len = unsafe { eka_last_error(ptr::null_mut(), 0) };
    let mut buf = vec![0 as c_char; len + 1];
    unsafe { eka_last_error(buf.as_mut_ptr(), buf.len()) };
    unsafe { CStr::from_ptr(buf.as_ptr()) }
        .to_str()
        .unwrap()
        .to_owned()
}

/// eka_robot_rnea and eka_robot_aba: (q, qd, x) and gravity in, n values out.
type Qqx = unsafe extern "C" fn(
    *const EkaRobot,
    *const f64,
    *const f64,
    *const f64,
    usize,
    *const f64,
    *mut f64,
) -> EkaStatus;

/// `f` of the robot `r` at (q, qd, x) under `g` into `out`.
///
/// # Safety
/// `r` is a live robot; q, qd, x and out hold n values, g 3.
unsafe fn qqx(
    f: Qqx,
    r: *const EkaRobot,
    [q, qd, x]: [&[f64]; 3],
    n: usize,
    g: &[f64],
    out: &mut [f64],
) -> EkaStatus {
    unsafe {
        f(
            r,
            q.as_ptr(),
            qd.as_ptr(),
            x.as_ptr(),
            n,
            g.as_ptr(),
            out.as_mut_ptr(),
        )
    }
}

/// An owned robot handle.
struct R(*mut EkaRobot);

impl R {
    fn new(xml: &str, tip: &str, task: Task) -> Self {
        let tip = CString::new(tip).unwrap();
        let mut r = ptr::null_mut();
        let st = unsafe {
            eka_robot_from_urdf(
                xml.as_ptr().cast(),
                xml.len(),
                tip.as_ptr(),
                task as i32,
                &mut r,
            )
        };
        assert_eq!(st, EKA_OK, "{}", last_error());
        R(r)
    }

    fn config(&self) -> EkaRobotConfig {
        let mut c = std::mem::MaybeUninit::<EkaRobotConfig>::uninit();
        let size = std::mem::size_of::<EkaRobotConfig>();
        let st = unsafe { eka_robot_config_default(self.0, c.as_mut_ptr(), size) };
        assert_eq!(st, EKA_OK, "{}", last_error());
        unsafe { c.assume_init() }
    }

    fn allocator(&self, cfg: &EkaRobotConfig) -> A {
        let mut a = ptr::null_mut();
        let st = unsafe { eka_robot_allocator_new(self.0, cfg, &mut a) };
        assert_eq!(st, EKA_OK, "{}", last_error());
        A(a)
    }
}

impl Drop for R {
    fn drop(&mut self) {
        unsafe { eka_robot_free(self.0) }
    }
}

/// An owned allocator handle.
struct A(*mut EkaRobotAllocator);

impl A {
    fn step(
        &self,
        q: &[f64],
        qd: &[f64],
        y_ref: &[f64],
        tau: &mut [f64],
        dq: &mut [f64],
    ) -> EkaStatus {
        unsafe {
            raw_step(
                self.0,
                q,
                qd,
                q.len(),
                y_ref,
                tau.as_mut_ptr(),
                dq.as_mut_ptr(),
            )
        }
    }
}

/// `eka_robot_allocator_step` on any handle `a`, with any `n` and output pointers (m is
/// `y_ref`'s length), for the refusals that [`A::step`] cannot make.
///
/// # Safety
/// `a` is NULL or any pointer; q and qd hold n values; tau and dq are NULL or hold n.
unsafe fn raw_step(
    a: *mut EkaRobotAllocator,
    q: &[f64],
    qd: &[f64],
    n: usize,
    y_ref: &[f64],
    tau: *mut f64,
    dq: *mut f64,
) -> EkaStatus {
    unsafe {
        eka_robot_allocator_step(
            a,
            q.as_ptr(),
            qd.as_ptr(),
            n,
            y_ref.as_ptr(),
            y_ref.len(),
            tau,
            dq,
        )
    }
}

impl Drop for A {
    fn drop(&mut self) {
        unsafe { eka_robot_allocator_free(self.0) }
    }
}

/// A reproducible state of `n` joints (a small LCG: the values only need to be varied).
fn state(n: usize, seed: u64) -> Vec<f64> {
    let mut x = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((x >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        })
        .collect()
}

#[test]
fn computations_are_the_chain_librarys_to_the_bit() {
    for (name, xml, tip, task) in robots() {
        let r = R::new(xml, tip, task);
        let chain = Chain::from_urdf_str(xml, tip).unwrap();
        let n = chain.n();
        assert_eq!(unsafe { eka_robot_n_joints(r.0) }, n);
        let m = task.output_dim();
        assert_eq!(unsafe { eka_robot_task_dim(r.0) }, m);
        let mut kin = Kinematics::new(&chain);
        let mut dynamics = Dynamics::new(&chain);
        let g = [0.1, -0.2, -9.81];
        dynamics.set_gravity(Vector3::from(g));
        let mut plant = ChainPlant::new(chain.clone(), Vector3::from(g));
        for seed in 0..20 {
            let (q, qd, x) = (state(n, seed), state(n, seed + 100), state(n, seed + 200));
            kin.update(&chain, &q);
            let mut y = vec![0.0; m];
            task.output(&kin, &mut y);
            let mut got = vec![0.0; m];
            assert_eq!(
                unsafe { eka_robot_pose(r.0, q.as_ptr(), n, got.as_mut_ptr(), m) },
                EKA_OK
            );
            assert_eq!(got, y, "{name} pose");
            let mut j = vec![0.0; 6 * n];
            assert_eq!(
                unsafe { eka_robot_jacobian(r.0, q.as_ptr(), n, j.as_mut_ptr(), 6 * n) },
                EKA_OK
            );
            assert_eq!(j, kin.jacobian().as_slice(), "{name} J");
            // Both in one pass: the same bits.
            let (mut y2, mut j2) = (vec![0.0; m], vec![0.0; 6 * n]);
            let st = unsafe {
                eka_robot_kinematics(
                    r.0,
                    q.as_ptr(),
                    n,
                    y2.as_mut_ptr(),
                    m,
                    j2.as_mut_ptr(),
                    6 * n,
                )
            };
            assert_eq!((st, &y2, &j2), (EKA_OK, &y, &j), "{name} kinematics");
            let (mut want, mut got) = (vec![0.0; n], vec![0.0; n]);
            dynamics.rnea(&chain, &q, &qd, &x, &mut want);
            let st = unsafe { qqx(eka_robot_rnea, r.0, [&q, &qd, &x], n, &g, &mut got) };
            assert_eq!((st, &got), (EKA_OK, &want), "{name} RNEA");
            dynamics.gravity_torque(&chain, &q, &mut want);
            let st = unsafe { eka_robot_gravity(r.0, q.as_ptr(), n, g.as_ptr(), got.as_mut_ptr()) };
            assert_eq!((st, &got), (EKA_OK, &want), "{name} gravity");
            dynamics.aba(&chain, &q, &qd, &x, &mut want);
            let st = unsafe { qqx(eka_robot_aba, r.0, [&q, &qd, &x], n, &g, &mut got) };
            assert_eq!((st, &got), (EKA_OK, &want), "{name} ABA");
            let mut mass = DMatrix::zeros(n, n);
            dynamics.mass_matrix(&chain, &q, &mut mass);
            let mut mm = vec![0.0; n * n];
            let st = unsafe { eka_robot_mass_matrix(r.0, q.as_ptr(), n, mm.as_mut_ptr(), n * n) };
            assert_eq!((st, mm.as_slice()), (EKA_OK, mass.as_slice()), "{name} M");
            let (mut q1, mut qd1) = (q.clone(), qd.clone());
            assert!(advance(&mut plant, &mut q1, &mut qd1, &x, 0.013));
            // In place: the outputs may be the inputs.
            let (mut q2, mut qd2) = (q.clone(), qd.clone());
            let st = unsafe {
                eka_robot_integrate(
                    r.0,
                    q2.as_ptr(),
                    qd2.as_ptr(),
                    x.as_ptr(),
                    n,
                    g.as_ptr(),
                    0.013,
                    q2.as_mut_ptr(),
                    qd2.as_mut_ptr(),
                )
            };
            assert_eq!((st, &q2, &qd2), (EKA_OK, &q1, &qd1), "{name} integrate");
        }
        // No gravity: NULL.
        let q = state(n, 7);
        let (mut with_null, mut zero) = (vec![1.0; n], vec![1.0; n]);
        unsafe {
            assert_eq!(
                eka_robot_gravity(r.0, q.as_ptr(), n, ptr::null(), with_null.as_mut_ptr()),
                EKA_OK
            );
            assert_eq!(
                eka_robot_gravity(r.0, q.as_ptr(), n, [0.0; 3].as_ptr(), zero.as_mut_ptr()),
                EKA_OK
            );
        }
        assert_eq!(with_null, zero);
        assert!(zero.iter().all(|t| *t == 0.0));
    }
}

#[test]
fn defaults_are_the_robot_fmus() {
    for (name, xml, tip, task) in robots() {
        let r = R::new(xml, tip, task);
        let robot = Arc::new(Robot::from_urdf_str(xml, tip, task.name(), name).unwrap());
        let fmu = RobotAllocator::new(robot.clone()).to_config().unwrap();
        let cfg = r.config();
        assert_eq!(
            cfg.struct_size as usize,
            std::mem::size_of::<EkaRobotConfig>()
        );
        assert_eq!(cfg.n_joints as usize, robot.chain.n());
        let chain = Chain::from_urdf_str(xml, tip).unwrap();
        let ours = RobotSettings::defaults(&chain, task)
            .to_config(chain.n())
            .unwrap();
        assert_eq!(ours, fmu, "{name}");
        // And the struct says the same: qd_sat from the URDF, gravity, T_v, the limit rows.
        let d = RobotSettings::defaults(&chain, task);
        assert_eq!(&cfg.qd_sat[..chain.n()], d.qd_sat.as_slice());
        assert!(cfg.qd_sat[chain.n()..].iter().all(|v| *v == 0.0));
        assert_eq!(cfg.gravity, [0.0, 0.0, -9.81]);
        assert_eq!(
            (cfg.t_v, cfg.limit_margin, cfg.joint_limits),
            (0.00125, 0.01, 1)
        );
        assert_eq!(cfg.method, eka_core::alloc::Method::Ekf2 as i32);
        assert_eq!(
            (cfg.ts, cfg.w_sat),
            (d.tuning.alloc.ts, d.tuning.alloc.w_sat)
        );
    }
}

/// The closed loop through the C API (allocator step, then the arm) gives the trajectory of the
/// robot FMUs' models stepped the same way (Gauss–Seidel at Ts), bit for bit.
#[test]
fn the_c_loop_is_the_fmu_pairs_to_the_bit() {
    for (name, xml, tip, task) in robots() {
        let robot = Arc::new(Robot::from_urdf_str(xml, tip, task.name(), name).unwrap());
        let (n, m) = (robot.chain.n(), task.output_dim());
        let mut fa = RobotAllocator::new(robot.clone());
        let mut fr = RobotArm::new(robot.clone());
        let la = AllocatorLayout::new(n, m);
        let lr = eka_models::robot::arm_table(&robot).1;
        let ArmLayout { q0, q, qd, tau, .. } = lr;
        let q_start: Vec<f64> = robot
            .chain
            .joints()
            .iter()
            .map(|j| j.limits.midpoint())
            .collect();
        // The target: the task at a quarter of each half range above the midpoints.
        let q_goal: Vec<f64> = robot
            .chain
            .joints()
            .iter()
            .map(|j| j.limits.midpoint() + 0.25 * (j.limits.upper - j.limits.lower) / 2.0)
            .collect();
        let rc = R::new(xml, tip, task);
        let mut y_ref = vec![0.0; m];
        unsafe { eka_robot_pose(rc.0, q_goal.as_ptr(), n, y_ref.as_mut_ptr(), m) };
        let mut w = Warnings::default();
        for i in 0..n {
            fr.set_real(q0.vr(i), q_start[i]).unwrap();
        }
        for i in 0..m {
            fa.set_real(la.y_ref.vr(i), y_ref[i]).unwrap();
        }
        fa.exit_initialization(0.0, &mut w).unwrap();
        fr.exit_initialization(0.0, &mut w).unwrap();
        let a = rc.allocator(&rc.config());
        let ts = 1e-3;
        let (mut cq, mut cqd) = (q_start.clone(), vec![0.0; n]);
        let (mut ctau, mut cdq) = (vec![0.0; n], vec![0.0; n]);
        for k in 0..5000 {
            let t = k as f64 * ts;
            for i in 0..n {
                fa.set_real(la.q.vr(i), fr.get_real(q.vr(i))).unwrap();
                fa.set_real(la.qd.vr(i), fr.get_real(qd.vr(i))).unwrap();
            }
            fa.do_step(t, ts, &mut w).unwrap();
            for i in 0..n {
                fr.set_real(tau.vr(i), fa.get_real(la.tau.vr(i))).unwrap();
            }
            fr.do_step(t, ts, &mut w).unwrap();
            assert_eq!(
                a.step(&cq, &cqd, &y_ref, &mut ctau, &mut cdq),
                EKA_OK,
                "{}",
                last_error()
            );
            let st = unsafe {
                eka_robot_integrate(
                    rc.0,
                    cq.as_ptr(),
                    cqd.as_ptr(),
                    ctau.as_ptr(),
                    n,
                    [0.0, 0.0, -9.81].as_ptr(),
                    ts,
                    cq.as_mut_ptr(),
                    cqd.as_mut_ptr(),
                )
            };
            assert_eq!(st, EKA_OK, "{}", last_error());
            for i in 0..n {
                assert_eq!(
                    ctau[i].to_bits(),
                    fa.get_real(la.tau.vr(i)).to_bits(),
                    "{name} tau at {k}"
                );
                assert_eq!(
                    cdq[i].to_bits(),
                    fa.get_real(la.dq.vr(i)).to_bits(),
                    "{name} dq at {k}"
                );
                assert_eq!(
                    cq[i].to_bits(),
                    fr.get_real(q.vr(i)).to_bits(),
                    "{name} q at {k}"
                );
                assert_eq!(
                    cqd[i].to_bits(),
                    fr.get_real(qd.vr(i)).to_bits(),
                    "{name} qd at {k}"
                );
            }
        }
        // And it got there (the loop is the paper's, not a no-op).
        let mut y = vec![0.0; m];
        unsafe { eka_robot_pose(rc.0, cq.as_ptr(), n, y.as_mut_ptr(), m) };
        let err = (0..3)
            .map(|i| (y[i] - y_ref[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(err < 1e-6, "{name}: {err} m from the target after 5 s");
        // Reset: the state of a new allocator.
        let fresh = rc.allocator(&rc.config());
        assert_eq!(unsafe { eka_robot_allocator_reset(a.0) }, EKA_OK);
        let (mut t1, mut t2, mut d1, mut d2) =
            (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        assert_eq!(a.step(&cq, &cqd, &y_ref, &mut t1, &mut d1), EKA_OK);
        assert_eq!(fresh.step(&cq, &cqd, &y_ref, &mut t2, &mut d2), EKA_OK);
        assert_eq!((t1, d1), (t2, d2), "{name} reset");
    }
}

#[test]
fn bad_urdfs_are_refused_with_the_file_the_element_and_the_rule() {
    let tip = c"panda_hand_tcp";
    let mut r = ptr::dangling_mut();
    let from_text = |xml: &str, tip: &CStr, task: i32, r: &mut *mut EkaRobot| unsafe {
        eka_robot_from_urdf(xml.as_ptr().cast(), xml.len(), tip.as_ptr(), task, r)
    };
    let cases: [(String, &CStr, i32, &str); 6] = [
        ("<robot".into(), tip, 2, "malformed XML"),
        (PANDA.into(), c"nowhere", 2, "nowhere"),
        (PANDA.into(), tip, 3, "task = 3 is not an EKA_TASK_* code"),
        (PANDA.into(), tip, -1, "task = -1"),
        (
            PANDA.replacen(r#"velocity="2.175""#, r#"velocity="1e-300""#, 1),
            tip,
            2,
            "velocity 1e-300 is outside",
        ),
        (
            PANDA.replacen("<mass value=", "<mass value=\"1e9\" old=", 1),
            tip,
            2,
            "mass 1e9 kg",
        ),
    ];
    for (xml, tip, task, wanted) in cases {
        assert_eq!(
            from_text(&xml, tip, task, &mut r),
            EKA_INVALID_ROBOT,
            "{wanted}"
        );
        assert!(r.is_null());
        let e = last_error();
        assert!(
            e.starts_with("eka_robot_from_urdf: ") && e.contains(wanted),
            "{wanted}: {e}"
        );
    }
    // Not UTF-8.
    let bytes = [b'<', 0xff, b'>'];
    let st = unsafe { eka_robot_from_urdf(bytes.as_ptr().cast(), 3, tip.as_ptr(), 2, &mut r) };
    assert_eq!(st, EKA_INVALID_ROBOT);
    assert!(last_error().contains("not UTF-8"));
    // A file: its path leads the message.
    let dir = std::env::temp_dir().join(format!("eka-capi-robot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.urdf");
    std::fs::write(
        &bad,
        PANDA.replacen(r#"velocity="2.175""#, r#"velocity="0""#, 1),
    )
    .unwrap();
    let path = CString::new(bad.to_str().unwrap()).unwrap();
    let st = unsafe { eka_robot_from_urdf_file(path.as_ptr(), tip.as_ptr(), 2, &mut r) };
    assert_eq!(st, EKA_INVALID_ROBOT);
    let e = last_error();
    assert!(
        e.contains(&format!(
            "{}: joint `panda_joint1` <limit>: velocity 0",
            bad.display()
        )),
        "{e}"
    );
    let missing = CString::new(dir.join("missing.urdf").to_str().unwrap()).unwrap();
    let st = unsafe { eka_robot_from_urdf_file(missing.as_ptr(), tip.as_ptr(), 2, &mut r) };
    assert_eq!(st, EKA_INVALID_ROBOT);
    assert!(last_error().contains("missing.urdf: "));
    let good = dir.join("panda.urdf");
    std::fs::write(&good, PANDA).unwrap();
    let path = CString::new(good.to_str().unwrap()).unwrap();
    assert_eq!(
        unsafe { eka_robot_from_urdf_file(path.as_ptr(), tip.as_ptr(), 2, &mut r) },
        EKA_OK
    );
    assert_eq!(unsafe { eka_robot_n_joints(r) }, 7);
    unsafe { eka_robot_free(r) };
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn nulls_sizes_and_bad_inputs_are_refused_and_change_nothing() {
    let r = R::new(PANDA, "panda_hand_tcp", Task::Pose);
    let (n, m) = (7, 7);
    let q = state(n, 1);
    let qd = vec![0.0; n];
    let mut out = vec![0.0; 49];
    let g = [0.0, 0.0, -9.81];
    let p = r.0;
    let check = |st: EkaStatus, want: EkaStatus, msg: &str| {
        assert_eq!(st, want, "{msg}: {}", last_error());
        let e = last_error();
        assert!(e.contains(msg), "{msg}: {e}");
    };
    unsafe {
        let o = out.as_mut_ptr();
        check(
            eka_robot_pose(ptr::null(), q.as_ptr(), n, o, m),
            EKA_NULL_POINTER,
            "eka_robot_pose: r is NULL",
        );
        check(
            eka_robot_pose(p, ptr::null(), n, o, m),
            EKA_NULL_POINTER,
            "q is NULL",
        );
        check(
            eka_robot_pose(p, q.as_ptr(), n, ptr::null_mut(), m),
            EKA_NULL_POINTER,
            "y_out is NULL",
        );
        check(
            eka_robot_pose(p, q.as_ptr(), 6, o, m),
            EKA_INVALID_INPUT,
            "n = 6, but the robot has 7",
        );
        check(
            eka_robot_pose(p, q.as_ptr(), n, o, 3),
            EKA_INVALID_INPUT,
            "m = 3, but the pose task has 7",
        );
        check(
            eka_robot_jacobian(p, q.as_ptr(), n, o, 41),
            EKA_INVALID_INPUT,
            "len = 41",
        );
        let j = out[7..].as_mut_ptr();
        check(
            eka_robot_kinematics(p, q.as_ptr(), n, o, 6, j, 42),
            EKA_INVALID_INPUT,
            "m = 6",
        );
        check(
            eka_robot_kinematics(p, q.as_ptr(), n, o, 7, j, 41),
            EKA_INVALID_INPUT,
            "len = 41",
        );
        check(
            eka_robot_kinematics(p, q.as_ptr(), n, o, 7, ptr::null_mut(), 42),
            EKA_NULL_POINTER,
            "j_out is NULL",
        );
        check(
            eka_robot_mass_matrix(p, q.as_ptr(), n, o, 48),
            EKA_INVALID_INPUT,
            "len = 48",
        );
        check(
            eka_robot_rnea(p, q.as_ptr(), qd.as_ptr(), ptr::null(), n, g.as_ptr(), o),
            EKA_NULL_POINTER,
            "qdd is NULL",
        );
        check(
            eka_robot_gravity(p, q.as_ptr(), n, [0.0, f64::NAN, 0.0].as_ptr(), o),
            EKA_INVALID_INPUT,
            "gravity[1] is NaN",
        );
        check(
            eka_robot_aba(
                p,
                q.as_ptr(),
                qd.as_ptr(),
                qd.as_ptr(),
                n,
                g.as_ptr(),
                ptr::null_mut(),
            ),
            EKA_NULL_POINTER,
            "qdd_out is NULL",
        );
        let mut nan = q.clone();
        nan[3] = f64::INFINITY;
        check(
            eka_robot_aba(p, nan.as_ptr(), qd.as_ptr(), qd.as_ptr(), n, g.as_ptr(), o),
            EKA_INVALID_INPUT,
            "q[3] is inf",
        );
        for h in [0.0, -1.0, 100.5, f64::NAN] {
            check(
                eka_robot_integrate(
                    p,
                    q.as_ptr(),
                    qd.as_ptr(),
                    qd.as_ptr(),
                    n,
                    g.as_ptr(),
                    h,
                    o,
                    o.add(7),
                ),
                EKA_INVALID_INPUT,
                "is not within (0, 100] s",
            );
        }
        // Results that would not be finite are refused and nothing is written.
        out.fill(-7.0);
        let huge = vec![1e300; n];
        let st = eka_robot_rnea(
            p,
            q.as_ptr(),
            huge.as_ptr(),
            huge.as_ptr(),
            n,
            g.as_ptr(),
            out.as_mut_ptr(),
        );
        check(st, EKA_INVALID_INPUT, "would be");
        assert!(out.iter().all(|v| *v == -7.0));
        assert!(
            eka_robot_limits(p, n, out.as_mut_ptr(), ptr::null_mut(), ptr::null_mut()) == EKA_OK
        );
        assert_eq!(out[0], -2.8973);
        check(
            eka_robot_limits(p, 3, out.as_mut_ptr(), ptr::null_mut(), ptr::null_mut()),
            EKA_INVALID_INPUT,
            "n = 3",
        );
        assert_eq!(eka_robot_n_joints(ptr::null()), 0);
        assert_eq!(eka_robot_task_dim(ptr::null()), 0);
    }
    // Configs: size, NULLs, fields.
    let size = std::mem::size_of::<EkaRobotConfig>();
    let mut cfg = r.config();
    unsafe {
        check(
            eka_robot_config_default(p, &mut cfg, size - 8),
            EKA_INVALID_CONFIG,
            "this library's has",
        );
        check(
            eka_robot_config_default(p, ptr::null_mut(), size),
            EKA_NULL_POINTER,
            "cfg is NULL",
        );
        check(
            eka_robot_config_default(ptr::null(), &mut cfg, size),
            EKA_NULL_POINTER,
            "r is NULL",
        );
    }
    let refused = |edit: &dyn Fn(&mut EkaRobotConfig), msg: &str| {
        let mut c = r.config();
        edit(&mut c);
        let mut a = ptr::dangling_mut();
        check(
            unsafe { eka_robot_allocator_new(p, &c, &mut a) },
            EKA_INVALID_CONFIG,
            msg,
        );
        assert!(a.is_null());
    };
    refused(&|c| c.struct_size -= 1, "struct_size");
    refused(&|c| c.n_joints = 6, "n_joints = 6, but the robot has 7");
    refused(
        &|c| c.method = 99,
        "method = 99 is not an EKA_METHOD_* code",
    );
    refused(&|c| c.qd_sat[2] = 0.0, "qd_sat[3] must be finite and > 0");
    refused(&|c| c.qd_sat[6] = f64::NAN, "qd_sat[7]");
    refused(
        &|c| c.gravity[0] = f64::INFINITY,
        "gravity[1] must be finite",
    );
    refused(&|c| c.t_v = -1.0, "T_v = -1");
    // Ts/T_v >= 2: the velocity loop held over a sample is unstable (the default T_v is 1.25 Ts).
    refused(&|c| c.ts = 2.0 * c.t_v, "unstable for Ts/T_v >= 2");
    refused(&|c| c.ts = 5e-3, "set T_v above Ts/2 = 0.0025 s");
    refused(&|c| c.limit_margin = f64::NAN, "limit_margin");
    refused(&|c| c.joint_limits = 2, "joint_limits = 2 is not 0 or 1");
    refused(&|c| c.clamp_state = 7, "clamp_state = 7 is not 0 or 1");
    refused(&|c| c.ts = 0.0, "Ts");
    refused(&|c| c.w_saturation = 5, "w_saturation = 5");
    // Every method builds.
    for method in eka_core::alloc::Method::ALL {
        let mut c = r.config();
        c.method = method as i32;
        let a = r.allocator(&c);
        let (mut tau, mut dq) = (vec![0.0; n], vec![0.0; n]);
        let y = [0.5, 0.1, 0.5, 1.0, 0.0, 0.0, 0.0];
        assert_eq!(
            a.step(&q, &qd, &y, &mut tau, &mut dq),
            EKA_OK,
            "{}: {}",
            method.name(),
            last_error()
        );
    }
    // A refused step changes nothing: the next steps equal a twin's that never saw it.
    let cfg = r.config();
    let (a, twin) = (r.allocator(&cfg), r.allocator(&cfg));
    let y = [0.5, 0.1, 0.5, 1.0, 0.0, 0.0, 0.0];
    let (mut tau, mut dq) = (vec![0.0; n], vec![0.0; n]);
    let (mut tau2, mut dq2) = (vec![0.0; n], vec![0.0; n]);
    assert_eq!(a.step(&q, &qd, &y, &mut tau, &mut dq), EKA_OK);
    assert_eq!(twin.step(&q, &qd, &y, &mut tau2, &mut dq2), EKA_OK);
    type Case = (Vec<f64>, Vec<f64>, Vec<f64>, &'static str);
    let bad_inputs: [Case; 4] = [
        (
            q.clone(),
            qd.clone(),
            vec![0.5, 0.1, 0.5, 0.0, 0.0, 0.0, 0.0],
            "quaternion",
        ),
        (
            q.clone(),
            qd.clone(),
            vec![0.5, 0.1, f64::NAN, 1.0, 0.0, 0.0, 0.0],
            "y_ref[2] is NaN",
        ),
        (q.clone(), vec![1e308; n], y.to_vec(), "would not be finite"),
        (q.clone(), qd.clone(), y[..3].to_vec(), "m = 3"),
    ];
    for (q1, qd1, y1, msg) in bad_inputs {
        let (mut t, mut d) = (vec![-3.0; n], vec![-3.0; n]);
        check(
            a.step(&q1, &qd1, &y1, &mut t, &mut d),
            EKA_INVALID_INPUT,
            msg,
        );
        assert!(
            t.iter().chain(&d).all(|v| *v == -3.0),
            "{msg}: outputs written"
        );
    }
    unsafe {
        check(
            raw_step(a.0, &q, &qd, n, &y, ptr::null_mut(), ptr::null_mut()),
            EKA_NULL_POINTER,
            "tau_out is NULL",
        );
        check(
            raw_step(a.0, &q, &qd, 6, &y, tau.as_mut_ptr(), ptr::null_mut()),
            EKA_INVALID_INPUT,
            "n = 6",
        );
    }
    for _ in 0..50 {
        assert_eq!(a.step(&q, &qd, &y, &mut tau, &mut dq), EKA_OK);
        assert_eq!(twin.step(&q, &qd, &y, &mut tau2, &mut dq2), EKA_OK);
        assert_eq!((&tau, &dq), (&tau2, &dq2));
    }
    // dq_out may be NULL.
    unsafe {
        let st = raw_step(a.0, &q, &qd, n, &y, tau.as_mut_ptr(), ptr::null_mut());
        assert_eq!(st, EKA_OK);
    }
}

#[test]
fn handles_that_are_not_live_are_caught() {
    let r = R::new(UR5, "tool0", Task::Position);
    let cfg = r.config();
    let a = r.allocator(&cfg);
    let (q, qd, y) = (vec![0.1; 6], vec![0.0; 6], [0.3, 0.2, 0.4]);
    let (mut tau, mut dq) = (vec![0.0; 6], vec![0.0; 6]);
    // The allocator keeps its own robot: it outlives the robot's handle.
    let stale_robot = r.0;
    drop(r);
    assert_eq!(a.step(&q, &qd, &y, &mut tau, &mut dq), EKA_OK);
    let mut out = [0.0; 3];
    unsafe {
        let st = eka_robot_pose(stale_robot, q.as_ptr(), 6, out.as_mut_ptr(), 3);
        assert_eq!(st, EKA_INVALID_HANDLE);
        assert!(
            last_error().contains("r is not a live EkaRobot"),
            "{}",
            last_error()
        );
        assert_eq!(eka_robot_n_joints(stale_robot), 0);
        // Freed twice: ignored, and said.
        eka_robot_free(stale_robot);
        assert!(last_error().contains("eka_robot_free: r is not a live EkaRobot"));
        // One kind for the other.
        let as_robot = a.0.cast::<EkaRobot>();
        assert_eq!(
            eka_robot_pose(as_robot, q.as_ptr(), 6, out.as_mut_ptr(), 3),
            EKA_INVALID_HANDLE
        );
        // Nor is one kind freed as the other: refused, said, and the handle still works.
        eka_robot_free(as_robot);
        assert!(
            last_error().contains("eka_robot_free: r is not a live EkaRobot"),
            "{}",
            last_error()
        );
        assert_eq!(a.step(&q, &qd, &y, &mut tau, &mut dq), EKA_OK);
        let other = R::new(UR5, "tool0", Task::Position);
        eka_robot_allocator_free(other.0.cast());
        assert!(
            last_error().contains("eka_robot_allocator_free: a is not a live"),
            "{}",
            last_error()
        );
        assert_eq!(eka_robot_n_joints(other.0), 6);
        // A pointer the library never made.
        let mut fake = [0u64; 64];
        let st = eka_robot_allocator_reset(fake.as_mut_ptr().cast());
        assert_eq!(st, EKA_INVALID_HANDLE);
    }
    let stale = a.0;
    drop(a);
    unsafe {
        let st = raw_step(stale, &q, &qd, 6, &y, tau.as_mut_ptr(), dq.as_mut_ptr());
        assert_eq!(st, EKA_INVALID_HANDLE);
        assert!(last_error().contains("a is not a live EkaRobotAllocator"));
        assert_eq!(eka_robot_allocator_reset(stale), EKA_INVALID_HANDLE);
        eka_robot_allocator_free(stale);
        assert!(last_error().contains("eka_robot_allocator_free: a is not a live"));
        eka_robot_free(ptr::null_mut());
        eka_robot_allocator_free(ptr::null_mut());
    }
}

#[test]
fn one_robot_serves_several_threads_at_once() {
    let r = R::new(PANDA, "panda_hand_tcp", Task::Pose);
    let chain = Chain::from_urdf_str(PANDA, "panda_hand_tcp").unwrap();
    let addr = r.0 as usize;
    std::thread::scope(|s| {
        for t in 0..8u64 {
            let chain = &chain;
            s.spawn(move || {
                let p = addr as *const EkaRobot;
                let mut dynamics = Dynamics::new(chain);
                let (mut want, mut got) = (vec![0.0; 7], vec![0.0; 7]);
                for k in 0..300 {
                    let (q, qd, tau) = (state(7, t * 1000 + k), state(7, k), state(7, k + 5));
                    dynamics.aba(chain, &q, &qd, &tau, &mut want);
                    let st = unsafe {
                        eka_robot_aba(
                            p,
                            q.as_ptr(),
                            qd.as_ptr(),
                            tau.as_ptr(),
                            7,
                            [0.0, 0.0, -9.81].as_ptr(),
                            got.as_mut_ptr(),
                        )
                    };
                    assert_eq!((st, &got), (EKA_OK, &want));
                }
            });
        }
    });
}

#[test]
fn a_step_and_the_computations_allocate_nothing() {
    let r = R::new(PANDA, "panda_hand_tcp", Task::Pose);
    let a = r.allocator(&r.config());
    let (mut q, mut qd) = (vec![0.1; 7], vec![0.0; 7]);
    let y = [0.5, 0.1, 0.5, 0.0, 1.0, 0.0, 0.0];
    let (mut tau, mut dq, mut out) = (vec![0.0; 7], vec![0.0; 7], vec![0.0; 49]);
    let g = [0.0, 0.0, -9.81];
    assert_eq!(a.step(&q, &qd, &y, &mut tau, &mut dq), EKA_OK);
    let count = allocations(|| unsafe {
        for _ in 0..200 {
            assert_eq!(a.step(&q, &qd, &y, &mut tau, &mut dq), EKA_OK);
            let o = out.as_mut_ptr();
            assert_eq!(eka_robot_pose(r.0, q.as_ptr(), 7, o, 7), EKA_OK);
            assert_eq!(eka_robot_jacobian(r.0, q.as_ptr(), 7, o, 42), EKA_OK);
            assert_eq!(
                eka_robot_kinematics(r.0, q.as_ptr(), 7, o, 7, o.add(7), 42),
                EKA_OK
            );
            assert_eq!(eka_robot_mass_matrix(r.0, q.as_ptr(), 7, o, 49), EKA_OK);
            assert_eq!(
                eka_robot_rnea(r.0, q.as_ptr(), qd.as_ptr(), dq.as_ptr(), 7, g.as_ptr(), o),
                EKA_OK
            );
            assert_eq!(eka_robot_gravity(r.0, q.as_ptr(), 7, g.as_ptr(), o), EKA_OK);
            assert_eq!(
                eka_robot_aba(r.0, q.as_ptr(), qd.as_ptr(), tau.as_ptr(), 7, g.as_ptr(), o),
                EKA_OK
            );
            let st = eka_robot_integrate(
                r.0,
                q.as_ptr(),
                qd.as_ptr(),
                tau.as_ptr(),
                7,
                g.as_ptr(),
                1e-3,
                q.as_mut_ptr(),
                qd.as_mut_ptr(),
            );
            assert_eq!(st, EKA_OK);
        }
    });
    assert_eq!(
        count, 0,
        "the robot API allocated {count} times in 200 samples"
    );
}

/// Every input of every computation and of the step, set alone to an extreme, gives `EKA_OK`
/// with finite outputs, or a refusal that writes nothing (as the FMUs' extreme-value property).
#[test]
fn extreme_inputs_give_finite_outputs_or_a_refusal_that_writes_nothing() {
    const EXTREMES: [f64; 7] = [1e308, -1e308, 1e154, -1e-310, 1e-300, 1e6, -1e6];
    let r = R::new(PANDA, "panda_hand_tcp", Task::Pose);
    let n = 7;
    let a = r.allocator(&r.config());
    let base = [state(n, 3), state(n, 4), state(n, 5)];
    let y = [0.5, 0.1, 0.5, 1.0, 0.0, 0.0, 0.0];
    let g = [0.0, 0.0, -9.81];
    let (mut ok, mut refused) = (0, 0);
    // (inputs: q, qd, x (qdd, tau) as the function reads them), the call, the output length.
    type Call<'a> = dyn Fn(&[Vec<f64>; 3], &[f64; 3], &[f64], &mut [f64]) -> EkaStatus + 'a;
    let p = r.0;
    let qqx = |f: Qqx| -> Box<Call> {
        Box::new(move |i, g, _, o| unsafe { qqx(f, p, [&i[0], &i[1], &i[2]], n, g, o) })
    };
    let calls: Vec<(&str, usize, Box<Call>)> = vec![
        (
            "pose",
            7,
            Box::new(move |i, _, _, o| unsafe {
                eka_robot_pose(p, i[0].as_ptr(), n, o.as_mut_ptr(), 7)
            }),
        ),
        (
            "jacobian",
            42,
            Box::new(move |i, _, _, o| unsafe {
                eka_robot_jacobian(p, i[0].as_ptr(), n, o.as_mut_ptr(), 42)
            }),
        ),
        (
            "kinematics",
            49,
            Box::new(move |i, _, _, o| unsafe {
                let (y, j) = o.split_at_mut(7);
                eka_robot_kinematics(p, i[0].as_ptr(), n, y.as_mut_ptr(), 7, j.as_mut_ptr(), 42)
            }),
        ),
        (
            "mass_matrix",
            49,
            Box::new(move |i, _, _, o| unsafe {
                eka_robot_mass_matrix(p, i[0].as_ptr(), n, o.as_mut_ptr(), 49)
            }),
        ),
        ("rnea", 7, qqx(eka_robot_rnea)),
        (
            "gravity",
            7,
            Box::new(move |i, g, _, o| unsafe {
                eka_robot_gravity(p, i[0].as_ptr(), n, g.as_ptr(), o.as_mut_ptr())
            }),
        ),
        ("aba", 7, qqx(eka_robot_aba)),
        (
            "integrate",
            14,
            Box::new(move |i, g, _, o| unsafe {
                let (oq, oqd) = o.split_at_mut(7);
                eka_robot_integrate(
                    p,
                    i[0].as_ptr(),
                    i[1].as_ptr(),
                    i[2].as_ptr(),
                    n,
                    g.as_ptr(),
                    1e-3,
                    oq.as_mut_ptr(),
                    oqd.as_mut_ptr(),
                )
            }),
        ),
        (
            "step",
            14,
            Box::new(|i, _, y, o| {
                let (t, d) = o.split_at_mut(7);
                a.step(&i[0], &i[1], y, t, d)
            }),
        ),
    ];
    for (name, len, call) in &calls {
        // Each entry of q, qd, x, gravity and y_ref in turn.
        for slot in 0..(3 * n + 3 + 7) {
            for v in EXTREMES {
                let (mut ins, mut gg, mut yy) = (base.clone(), g, y);
                match slot {
                    s if s < 3 * n => ins[s / n][s % n] = v,
                    s if s < 3 * n + 3 => gg[s - 3 * n] = v,
                    s => yy[s - 3 * n - 3] = v,
                }
                let mut out = vec![-4.25; *len];
                let st = call(&ins, &gg, &yy, &mut out);
                if st == EKA_OK {
                    ok += 1;
                    assert!(
                        out.iter().all(|x| x.is_finite()),
                        "{name}, input {slot} = {v:e}: {out:?}"
                    );
                } else {
                    refused += 1;
                    assert_eq!(
                        st,
                        EKA_INVALID_INPUT,
                        "{name}, input {slot} = {v:e}: {}",
                        last_error()
                    );
                    assert!(
                        out.iter().all(|x| *x == -4.25),
                        "{name}, input {slot} = {v:e}: written"
                    );
                    assert!(!last_error().is_empty());
                }
            }
        }
    }
    eprintln!("{ok} accepted with finite outputs, {refused} refused, nothing written");
    assert!(ok > 0 && refused > 0, "{ok} accepted, {refused} refused");
    // And the allocator is still sound after all of it.
    let (mut t, mut d) = (vec![0.0; n], vec![0.0; n]);
    assert_eq!(a.step(&base[0], &base[1], &y, &mut t, &mut d), EKA_OK);
    assert!(t.iter().chain(&d).all(|x| x.is_finite()));
}
