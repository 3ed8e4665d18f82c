//! The native C API (src/capi/lib.rs) called in-process as a C host would: defaults, every refusal
//! and its message, that a refused call changes nothing, and that its numbers are those of
//! `Controller::sample`, to the bit.

use eka_core::alloc::Method;
use eka_core::control::{Controller, ControllerConfig};
use eka_core::dynamics::ArmDynamics;
use eka_core::scenario::Scenario;
use ekf_allocator::*;
use nalgebra::Vector2;
use std::ffi::{CStr, c_char};
use std::ptr;

eka_testkit::counting_allocator!();
use eka_testkit::allocations;

use EkaStatus::*;

fn default_config() -> EkaConfig {
    let mut c = std::mem::MaybeUninit::<EkaConfig>::uninit();
    let size = std::mem::size_of::<EkaConfig>();
    assert_eq!(unsafe { eka_config_default(c.as_mut_ptr(), size) }, EKA_OK);
    unsafe { c.assume_init() }
}

fn last_error() -> String {
    let len = unsafe { eka_last_error(ptr::null_mut(), 0) };
    let mut buf = vec![0 as c_char; len + 1];
    assert_eq!(unsafe { eka_last_error(buf.as_mut_ptr(), buf.len()) }, len);
    unsafe { CStr::from_ptr(buf.as_ptr()) }
        .to_str()
        .unwrap()
        .to_owned()
}

/// An owned handle for the tests.
struct Handle(*mut EkaAllocator);

impl Handle {
    fn new(cfg: &EkaConfig) -> Self {
        let mut a = ptr::null_mut();
        let st = unsafe { eka_allocator_new(cfg, &mut a) };
        assert_eq!(st, EKA_OK, "{}", last_error());
        assert!(!a.is_null());
        Handle(a)
    }

    fn step(
        &self,
        q: &[f64],
        qd: &[f64],
        y: [f64; 2],
        tau: &mut [f64],
        dq: &mut [f64],
    ) -> EkaStatus {
        unsafe {
            eka_allocator_step(
                self.0,
                q.as_ptr(),
                qd.as_ptr(),
                q.len(),
                y[0],
                y[1],
                tau.as_mut_ptr(),
                dq.as_mut_ptr(),
            )
        }
    }
}

impl Drop for Handle {
    fn drop(&mut self) {
        unsafe { eka_allocator_free(self.0) };
    }
}

fn bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

/// (q, qd, target) of the first `steps` samples of the paper's run with `method`, from the
/// controller and the arm's dynamics, with the controller's torques and Δq.
#[allow(clippy::type_complexity)]
fn paper_trace(
    method: Method,
    steps: usize,
) -> Vec<(Vec<f64>, Vec<f64>, Vector2<f64>, Vec<f64>, Vec<f64>)> {
    let s = Scenario::paper(method);
    let mut ctl = Controller::new(s.controller.clone()).unwrap();
    let mut dynamics = ArmDynamics::new(&s.controller.lengths, s.rho).unwrap();
    let (mut q, mut qd) = (s.q0.clone(), s.qd0.clone());
    let mut tau = vec![0.0; q.len()];
    let mut out = Vec::new();
    for k in 0..steps {
        let target = s.target_at(k);
        ctl.sample(&q, &qd, &target, &mut tau);
        out.push((
            q.clone(),
            qd.clone(),
            target,
            tau.clone(),
            ctl.last_dq().to_vec(),
        ));
        dynamics.integrate(&mut q, &mut qd, &tau, s.controller.alloc.ts);
    }
    out
}

#[test]
fn defaults_round_trip() {
    let c = default_config();
    assert_eq!(
        c.to_controller_config().unwrap(),
        ControllerConfig::default()
    );
    assert_eq!(
        EkaConfig::from_controller_config(&ControllerConfig::default()),
        Some(c)
    );
    assert_eq!(c.n_joints, 3);
    assert_eq!(c.method, Method::Ekf2 as EkaMethod);
    assert!(c.lengths[3..].iter().all(|l| *l == 0.0));
    let a = Handle::new(&c);
    assert_eq!(unsafe { eka_allocator_n_joints(a.0) }, 3);
    let long = ControllerConfig {
        lengths: vec![0.1; EKA_MAX_JOINTS + 1],
        ..ControllerConfig::default()
    };
    assert_eq!(EkaConfig::from_controller_config(&long), None);
}

#[test]
fn codes_and_names() {
    for m in Method::ALL {
        let name = unsafe { CStr::from_ptr(eka_method_name(m as i32)) };
        assert_eq!(name.to_str().unwrap(), m.name());
    }
    assert!(eka_method_name(-1).is_null());
    assert!(eka_method_name(Method::ALL.len() as i32).is_null());
    let statuses = [
        (EKA_OK, "EKA_OK"),
        (EKA_NULL_POINTER, "EKA_NULL_POINTER"),
        (EKA_INVALID_CONFIG, "EKA_INVALID_CONFIG"),
        (EKA_INVALID_INPUT, "EKA_INVALID_INPUT"),
        (EKA_PANIC, "EKA_PANIC"),
        (EKA_INVALID_ROBOT, "EKA_INVALID_ROBOT"),
        (EKA_INVALID_HANDLE, "EKA_INVALID_HANDLE"),
    ];
    for (i, (s, name)) in statuses.into_iter().enumerate() {
        assert_eq!(s as i32, i as i32, "explicit discriminants");
        let got = unsafe { CStr::from_ptr(eka_status_name(s as i32)) };
        assert_eq!(got.to_str().unwrap(), name);
    }
    assert!(eka_status_name(7).is_null());
    assert!(eka_status_name(-1).is_null());
}

#[test]
fn null_pointers_are_refused_and_named() {
    assert_eq!(
        unsafe { eka_config_default(ptr::null_mut(), std::mem::size_of::<EkaConfig>()) },
        EKA_NULL_POINTER
    );
    assert_eq!(last_error(), "eka_config_default: out is NULL");

    let c = default_config();
    assert_eq!(
        unsafe { eka_allocator_new(&c, ptr::null_mut()) },
        EKA_NULL_POINTER
    );
    assert_eq!(last_error(), "eka_allocator_new: out is NULL");
    let mut out = ptr::NonNull::<EkaAllocator>::dangling().as_ptr();
    assert_eq!(
        unsafe { eka_allocator_new(ptr::null(), &mut out) },
        EKA_NULL_POINTER
    );
    assert_eq!(last_error(), "eka_allocator_new: cfg is NULL");
    assert!(out.is_null(), "*out is NULL after a failure");

    unsafe { eka_allocator_free(ptr::null_mut()) };
    assert_eq!(
        unsafe { eka_allocator_reset(ptr::null_mut()) },
        EKA_NULL_POINTER
    );
    assert_eq!(last_error(), "eka_allocator_reset: a is NULL");
    assert_eq!(unsafe { eka_allocator_n_joints(ptr::null()) }, 0);

    let a = Handle::new(&c);
    let (q, qd, mut tau, mut dq) = ([0.1; 3], [0.0; 3], [0.0; 3], [0.0; 3]);
    let cases: [(*mut EkaAllocator, *const f64, *const f64, *mut f64, &str); 4] = [
        (
            ptr::null_mut(),
            q.as_ptr(),
            qd.as_ptr(),
            tau.as_mut_ptr(),
            "a",
        ),
        (a.0, ptr::null(), qd.as_ptr(), tau.as_mut_ptr(), "q"),
        (a.0, q.as_ptr(), ptr::null(), tau.as_mut_ptr(), "qd"),
        (a.0, q.as_ptr(), qd.as_ptr(), ptr::null_mut(), "tau_out"),
    ];
    for (h, qp, qdp, taup, name) in cases {
        let st = unsafe { eka_allocator_step(h, qp, qdp, 3, 0.5, 0.1, taup, dq.as_mut_ptr()) };
        assert_eq!(st, EKA_NULL_POINTER);
        assert_eq!(last_error(), format!("eka_allocator_step: {name} is NULL"));
    }
    // dq_out may be NULL.
    let st = unsafe {
        eka_allocator_step(
            a.0,
            q.as_ptr(),
            qd.as_ptr(),
            3,
            0.5,
            0.1,
            tau.as_mut_ptr(),
            ptr::null_mut(),
        )
    };
    assert_eq!(st, EKA_OK);
}

/// A caller built against a header whose `EkaConfig` is smaller (an older version's) passes its
/// own `sizeof`: `eka_config_default` refuses it and writes nothing, not even `struct_size`, and
/// `eka_allocator_new` refuses such a struct however its other fields are filled. Before the
/// size argument, the library wrote its own 696 bytes into the caller's smaller struct.
#[test]
fn a_smaller_callers_struct_is_refused_and_not_written() {
    const CANARY: u8 = 0xA5;
    let ours = std::mem::size_of::<EkaConfig>();
    for theirs in [ours - 8, ours - 64, 4, 0, ours + 8] {
        // The caller's struct at the start of a buffer whose tail past it is a canary. Aligned
        // for an EkaConfig, as the caller's own struct would be.
        let mut buf = vec![0u64; ours.div_ceil(8) + 16];
        let bytes =
            unsafe { std::slice::from_raw_parts_mut(buf.as_mut_ptr().cast::<u8>(), buf.len() * 8) };
        bytes.fill(CANARY);
        let st = unsafe { eka_config_default(buf.as_mut_ptr().cast::<EkaConfig>(), theirs) };
        assert_eq!(st, EKA_INVALID_CONFIG, "size {theirs}");
        assert_eq!(
            last_error(),
            format!(
                "eka_config_default: the caller's EkaConfig has {theirs} bytes but this library's \
                 has {ours}: build against this library's header, and pass sizeof(EkaConfig) as \
                 the caller sees it"
            )
        );
        let bytes = unsafe { std::slice::from_raw_parts(buf.as_ptr().cast::<u8>(), buf.len() * 8) };
        assert!(
            bytes.iter().all(|&b| b == CANARY),
            "a refused eka_config_default wrote into the caller's memory (size {theirs})"
        );
    }
    // The struct a careful caller of an older header fills by hand: its own size first.
    let mut c = default_config();
    for theirs in [ours - 8, 0, u32::MAX as usize] {
        c.struct_size = theirs as u32;
        let mut out = ptr::NonNull::<EkaAllocator>::dangling().as_ptr();
        assert_eq!(
            unsafe { eka_allocator_new(&c, &mut out) },
            EKA_INVALID_CONFIG
        );
        assert!(out.is_null());
        assert!(last_error().starts_with(&format!(
            "eka_allocator_new: cfg: struct_size: the caller's EkaConfig has {} bytes",
            theirs as u32
        )));
    }
}

#[test]
fn invalid_config_fields_are_named() {
    type Edit = fn(&mut EkaConfig);
    // The enum fields hold any int a C caller stores (tests/c/native_driver.c stores the same
    // out-of-range values through the C enum types): each is refused, never read as an enum.
    let cases: [(Edit, &str); 32] = [
        (|c| c.struct_size -= 8, "struct_size"),
        (|c| c.method = 7, "method = 7"),
        (|c| c.method = -1, "method = -1"),
        (|c| c.method = i32::MIN, "method = -2147483648"),
        (|c| c.method = i32::MAX, "method = 2147483647"),
        (|c| c.w_saturation = -1, "w_saturation = -1"),
        (|c| c.w_saturation = i32::MAX, "w_saturation = 2147483647"),
        (|c| c.null_space = -1, "null_space = -1"),
        (|c| c.null_space = i32::MIN, "null_space = -2147483648"),
        (|c| c.n_joints = 0, "n_joints = 0"),
        (|c| c.n_joints = 65, "n_joints = 65"),
        (|c| c.lengths[1] = -0.4, "lengths"),
        (|c| c.n_joints = 4, "lengths"), // lengths[3] is 0
        (|c| c.kw = f64::NAN, "Kw"),
        (|c| c.ts = 0.0, "Ts"),
        (|c| c.qd_sat = f64::INFINITY, "qd_sat"),
        (|c| c.w_sat = -1.0, "w_sat"),
        (|c| c.w_saturation = 2, "w_saturation = 2"),
        (|c| c.clamp_state = 2, "clamp_state = 2"),
        (|c| c.q[0] = -1e-6, "Q[1]"),
        (|c| c.q[2] = f64::NAN, "Q[3]"),
        (|c| c.p0 = 0.0, "P0"),
        (|c| c.r_model = 0.0, "R_model"),
        (|c| c.r_square = f64::NEG_INFINITY, "R_square"),
        (|c| c.r_sat = f64::NAN, "R_sat"),
        (|c| c.f[1] = 1.5, "F[2]"),
        (|c| c.null_space = 3, "null_space = 3"),
        (|c| c.k_scale = -1.0, "k_scale"),
        (|c| c.dls_lambda = 0.0, "dls_lambda"),
        (|c| c.dls_lambda_max = f64::NAN, "dls_lambda_max"),
        (|c| c.dls_sigma_eps = -0.1, "dls_sigma_eps"),
        (|c| c.gradient_gain = -1.0, "gradient_gain"),
    ];
    for (edit, field) in cases {
        let mut c = default_config();
        edit(&mut c);
        let mut out = ptr::NonNull::<EkaAllocator>::dangling().as_ptr();
        assert_eq!(
            unsafe { eka_allocator_new(&c, &mut out) },
            EKA_INVALID_CONFIG,
            "{field}"
        );
        assert!(out.is_null());
        let msg = last_error();
        assert!(
            msg.starts_with("eka_allocator_new: cfg: ") && msg.contains(field),
            "{field}: {msg}"
        );
    }
    // Lengths past n_joints are not read; every method builds.
    let mut c = default_config();
    c.lengths[10] = f64::NAN;
    for m in Method::ALL {
        c.method = m as i32;
        Handle::new(&c);
    }
}

#[test]
fn bad_step_inputs_are_refused_named_and_change_nothing() {
    let a = Handle::new(&default_config());
    let b = Handle::new(&default_config());
    let q = [0.1, 0.7, 0.9];
    let qd = [0.2, -0.1, 0.3];
    let y = [0.5, 0.2];
    let (mut ta, mut da, mut tb, mut db) = ([0.0; 3], [0.0; 3], [0.0; 3], [0.0; 3]);
    // Warm both up so the EKF has a state to lose.
    for _ in 0..5 {
        assert_eq!(a.step(&q, &qd, y, &mut ta, &mut da), EKA_OK);
        assert_eq!(b.step(&q, &qd, y, &mut tb, &mut db), EKA_OK);
    }
    let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
    let mut refusals = Vec::new();
    for v in bad {
        for i in 0..3 {
            let mut qb = q;
            qb[i] = v;
            refusals.push((qb.to_vec(), qd.to_vec(), y, format!("q[{i}] is {v}")));
            let mut qdb = qd;
            qdb[i] = v;
            refusals.push((q.to_vec(), qdb.to_vec(), y, format!("qd[{i}] is {v}")));
        }
        refusals.push((
            q.to_vec(),
            qd.to_vec(),
            [v, y[1]],
            format!("y_ref_x is {v}"),
        ));
        refusals.push((
            q.to_vec(),
            qd.to_vec(),
            [y[0], v],
            format!("y_ref_y is {v}"),
        ));
    }
    refusals.push((
        q[..2].to_vec(),
        qd[..2].to_vec(),
        y,
        "n = 2, but the allocator has 3 joints".into(),
    ));
    refusals.push((
        vec![0.1; 4],
        vec![0.0; 4],
        y,
        "n = 4, but the allocator has 3 joints".into(),
    ));
    for (qx, qdx, yx, want) in &refusals {
        let (mut t, mut d) = (vec![-7.0; qx.len()], vec![-7.0; qx.len()]);
        assert_eq!(
            a.step(qx, qdx, *yx, &mut t, &mut d),
            EKA_INVALID_INPUT,
            "{want}"
        );
        let msg = last_error();
        assert_eq!(
            msg,
            format!(
                "eka_allocator_step: {want}{}",
                if want.starts_with('n') {
                    ""
                } else {
                    " (inputs must be finite)"
                }
            )
        );
        assert!(
            t.iter().chain(&d).all(|x| *x == -7.0),
            "outputs untouched: {want}"
        );
    }
    // After all those refusals, `a` continues exactly as `b`, which saw none.
    for k in 0..50 {
        let qk = [0.1 + 1e-3 * k as f64, 0.7, 0.9 - 2e-3 * k as f64];
        assert_eq!(a.step(&qk, &qd, y, &mut ta, &mut da), EKA_OK);
        assert_eq!(b.step(&qk, &qd, y, &mut tb, &mut db), EKA_OK);
        assert_eq!(bits(&ta), bits(&tb), "tau at {k}");
        assert_eq!(bits(&da), bits(&db), "dq at {k}");
    }
}

/// Outputs finite, or an error (issue 23): with every method, a step whose torque would overflow
/// (qd = 1e308, or kw = 1e308 with qd = 100) is refused with EKA_INVALID_INPUT and a message,
/// writes no output, and is undone: the allocator then steps as a twin that never saw it.
#[test]
fn a_step_whose_torque_would_overflow_is_refused_and_undone() {
    let (q, y) = ([0.1, 0.7, 0.9], [0.5, 0.2]);
    for method in Method::ALL {
        for (kw, qd) in [(3.0, [0.2, 1e308, 0.3]), (1e308, [100.0; 3])] {
            let mut c = default_config();
            c.method = method as i32;
            c.kw = kw;
            let (a, b) = (Handle::new(&c), Handle::new(&c));
            let (mut t, mut d) = ([-7.0; 3], [-7.0; 3]);
            let what = format!("{}, kw = {kw:e}, qd = {qd:?}", method.name());
            assert_eq!(
                a.step(&q, &qd, y, &mut t, &mut d),
                EKA_INVALID_INPUT,
                "{what}"
            );
            let msg = last_error();
            assert!(
                msg.contains("would not be finite") && msg.contains("tau["),
                "{what}: {msg}"
            );
            assert!(
                t.iter().chain(&d).all(|x| *x == -7.0),
                "{what}: outputs written"
            );
            if kw > 1e300 {
                continue; // every step of this configuration overflows
            }
            let (mut ta, mut da, mut tb, mut db) = ([0.0; 3], [0.0; 3], [0.0; 3], [0.0; 3]);
            for k in 0..20 {
                let qk = [0.1 + 1e-3 * k as f64, 0.7, 0.9];
                assert_eq!(a.step(&qk, &[0.0; 3], y, &mut ta, &mut da), EKA_OK);
                assert_eq!(b.step(&qk, &[0.0; 3], y, &mut tb, &mut db), EKA_OK);
                assert_eq!(
                    (bits(&ta), bits(&da)),
                    (bits(&tb), bits(&db)),
                    "{what}: at {k}"
                );
            }
        }
    }
}

#[test]
fn api_equals_controller_sample_to_the_bit() {
    for method in Method::ALL {
        let trace = paper_trace(method, 400);
        let mut c = default_config();
        c.method = method as i32;
        let a = Handle::new(&c);
        let (mut tau, mut dq) = ([0.0; 3], [0.0; 3]);
        for (k, (q, qd, target, tau_ref, dq_ref)) in trace.iter().enumerate() {
            assert_eq!(
                a.step(q, qd, [target.x, target.y], &mut tau, &mut dq),
                EKA_OK
            );
            assert_eq!(bits(&tau), bits(tau_ref), "{}: tau at {k}", method.name());
            assert_eq!(bits(&dq), bits(dq_ref), "{}: dq at {k}", method.name());
            assert!(tau.iter().all(|x| x.is_finite()));
        }
    }
}

#[test]
fn reset_returns_to_the_fresh_state() {
    let trace = paper_trace(Method::Ekf2, 200);
    let a = Handle::new(&default_config());
    let (mut tau, mut dq) = ([0.0; 3], [0.0; 3]);
    let run = |tau: &mut [f64], dq: &mut [f64]| {
        for (q, qd, target, tau_ref, dq_ref) in &trace {
            assert_eq!(a.step(q, qd, [target.x, target.y], tau, dq), EKA_OK);
            assert_eq!(bits(tau), bits(tau_ref));
            assert_eq!(bits(dq), bits(dq_ref));
        }
    };
    run(&mut tau, &mut dq);
    assert_eq!(unsafe { eka_allocator_reset(a.0) }, EKA_OK);
    run(&mut tau, &mut dq);
}

#[test]
fn outputs_may_alias_inputs() {
    let a = Handle::new(&default_config());
    let b = Handle::new(&default_config());
    let q = [0.3, 1.1, -0.4];
    let qd = [0.1, 0.0, -0.2];
    let (mut tau, mut dq) = ([0.0; 3], [0.0; 3]);
    assert_eq!(b.step(&q, &qd, [0.4, 0.3], &mut tau, &mut dq), EKA_OK);
    let (mut q2, mut qd2) = (q, qd);
    let st = unsafe {
        eka_allocator_step(
            a.0,
            q2.as_ptr(),
            qd2.as_ptr(),
            3,
            0.4,
            0.3,
            q2.as_mut_ptr(),
            qd2.as_mut_ptr(),
        )
    };
    assert_eq!(st, EKA_OK);
    assert_eq!(bits(&q2), bits(&tau));
    assert_eq!(bits(&qd2), bits(&dq));
}

#[test]
fn a_successful_step_allocates_nothing() {
    let a = Handle::new(&default_config());
    let trace = paper_trace(Method::Ekf2, 100);
    let (mut tau, mut dq) = ([0.0; 3], [0.0; 3]);
    let count = allocations(|| {
        for (q, qd, target, _, _) in &trace {
            assert_eq!(
                a.step(q, qd, [target.x, target.y], &mut tau, &mut dq),
                EKA_OK
            );
        }
        let st = unsafe {
            eka_allocator_step(
                a.0,
                trace[0].0.as_ptr(),
                trace[0].1.as_ptr(),
                3,
                0.0,
                0.0,
                tau.as_mut_ptr(),
                ptr::null_mut(),
            )
        };
        assert_eq!(st, EKA_OK);
    });
    assert_eq!(count, 0);
}

#[test]
fn last_error_truncates_and_reports_the_full_length() {
    let a = Handle::new(&default_config());
    let (q, qd, mut tau, mut dq) = ([0.1, f64::NAN, 0.0], [0.0; 3], [0.0; 3], [0.0; 3]);
    assert_eq!(
        a.step(&q, &qd, [0.0, 0.0], &mut tau, &mut dq),
        EKA_INVALID_INPUT
    );
    let full = "eka_allocator_step: q[1] is NaN (inputs must be finite)";
    assert_eq!(last_error(), full);
    let mut buf = [1 as c_char; 8];
    assert_eq!(
        unsafe { eka_last_error(buf.as_mut_ptr(), buf.len()) },
        full.len()
    );
    assert_eq!(
        unsafe { CStr::from_ptr(buf.as_ptr()) }.to_str().unwrap(),
        &full[..7]
    );
    // len 0 writes nothing, even with a buffer.
    let mut one = [5 as c_char; 1];
    assert_eq!(unsafe { eka_last_error(one.as_mut_ptr(), 0) }, full.len());
    assert_eq!(one[0], 5);
    assert_eq!(unsafe { eka_last_error(one.as_mut_ptr(), 1) }, full.len());
    assert_eq!(one[0], 0);
    // A success leaves it; it is per thread.
    assert_eq!(
        a.step(&[0.1; 3], &qd, [0.0, 0.0], &mut tau, &mut dq),
        EKA_OK
    );
    assert_eq!(last_error(), full);
    std::thread::spawn(|| assert_eq!(last_error(), ""))
        .join()
        .unwrap();
}

#[test]
fn handles_are_independent_across_threads() {
    let trace = paper_trace(Method::Ekf2, 200);
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                let a = Handle::new(&default_config());
                let (mut tau, mut dq) = ([0.0; 3], [0.0; 3]);
                for (q, qd, target, tau_ref, _) in &trace {
                    assert_eq!(
                        a.step(q, qd, [target.x, target.y], &mut tau, &mut dq),
                        EKA_OK
                    );
                    assert_eq!(bits(&tau), bits(tau_ref));
                }
            });
        }
    });
}

/// Every name the header defines carries the API's prefix: nothing of the crate's internals
/// leaks into a C program's namespace (see cbindgen.toml).
#[test]
fn header_defines_only_prefixed_names() {
    let h = include_str!("../include/ekf_allocator.h");
    let mut names = Vec::new();
    for line in h.lines() {
        let t = line.split("//").next().unwrap().trim();
        if t.starts_with('*') || t.starts_with("/*") || t.starts_with("//") {
            continue;
        }
        if let Some(rest) = t.strip_prefix("#define ") {
            names.push(rest.split_whitespace().next().unwrap().to_owned());
        } else if let Some(rest) = t.strip_prefix("typedef ") {
            if rest.ends_with('{') {
                // Named by its closing line.
                continue;
            }
            names.push(
                rest.trim_end_matches(';')
                    .split_whitespace()
                    .last()
                    .unwrap()
                    .to_owned(),
            );
        } else if let Some(rest) = t.strip_prefix("} ") {
            names.push(rest.trim_end_matches(';').to_owned());
        } else if let Some(open) = t.find('(') {
            if !t.starts_with('#') {
                let head = t[..open].trim_end();
                names.push(head.rsplit([' ', '*']).next().unwrap().to_owned());
            }
        } else if t.contains(" = ") && t.ends_with(',') {
            names.push(t.split([' ', '=', ',']).next().unwrap().to_owned());
        }
    }
    names.retain(|n| n != "EKF_ALLOCATOR_H");
    assert!(names.len() > 20, "parsed {names:?}");
    for n in &names {
        assert!(
            n.starts_with("eka_") || n.starts_with("Eka") || n.starts_with("EKA_"),
            "unprefixed name {n:?} in the header"
        );
    }
}
