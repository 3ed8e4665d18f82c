//! Once built, the FMI 3.0 hot path allocates nothing: fmi3SetFloat64 and fmi3GetFloat64 of
//! whole arrays and fmi3DoStep, the allocator and the arm in closed loop through the exports,
//! counted by the workspace's counting allocator (eka-testkit, src/testkit).

eka_testkit::counting_allocator!();
use eka_testkit::allocations;

use eka_fmi3::types::*;
use std::ptr::null;

eka_fmi3::export_fmi3!(&[
    &eka_models::ekf_allocator::ENTRY,
    &eka_models::planar_arm::ENTRY
]);
use fmi3_exports::*;

fn instantiate(entry: &'static eka_fmi3::ModelEntry) -> fmi3Instance {
    let token = std::ffi::CString::new(eka_fmi3::api::compiled(entry).token.clone()).unwrap();
    let c = unsafe {
        fmi3InstantiateCoSimulation(
            c"x".as_ptr(),
            token.as_ptr(),
            null(),
            false,
            false,
            false,
            false,
            null(),
            0,
            std::ptr::null_mut(),
            None,
            None,
        )
    };
    assert!(!c.is_null());
    assert_eq!(
        unsafe { fmi3EnterInitializationMode(c, false, 0.0, 0.0, false, 0.0) },
        fmi3Status::fmi3OK
    );
    assert_eq!(unsafe { fmi3ExitInitializationMode(c) }, fmi3Status::fmi3OK);
    c
}

/// The FMI 3.0 value reference of a variable (its first element's).
fn vr(entry: &'static eka_fmi3::ModelEntry, name: &str) -> u32 {
    let t = &eka_fmi3::api::compiled(entry).table;
    t.vars.iter().find(|v| v.name == name).unwrap().vr
}

/// One FMU's sample at `time`, each call fmi3OK: `values` set at the references `vin`, a step
/// of 1 ms, the values at `vout` read into `out`.
fn sample(c: fmi3Instance, time: f64, vin: &[u32], values: &[f64], vout: &[u32], out: &mut [f64]) {
    let ok = fmi3Status::fmi3OK;
    let (mut e, mut t, mut r, mut last) = (false, false, false, 0.0);
    unsafe {
        let set = fmi3SetFloat64(c, vin.as_ptr(), vin.len(), values.as_ptr(), values.len());
        assert_eq!(set, ok);
        let step = fmi3DoStep(c, time, 1e-3, true, &mut e, &mut t, &mut r, &mut last);
        assert_eq!(step, ok);
        let get = fmi3GetFloat64(c, vout.as_ptr(), vout.len(), out.as_mut_ptr(), out.len());
        assert_eq!(get, ok);
    }
}

#[test]
fn counter_sees_the_allocations_of_an_fmu_state() {
    let c = instantiate(&eka_models::planar_arm::ENTRY);
    let mut s = std::ptr::null_mut();
    assert!(
        allocations(|| assert_eq!(unsafe { fmi3GetFMUState(c, &mut s) }, fmi3Status::fmi3OK)) >= 1
    );
    unsafe {
        fmi3FreeFMUState(c, &mut s);
        fmi3FreeInstance(c);
    }
}

#[test]
fn closed_loop_get_set_and_step_allocate_nothing() {
    let (ea, eb) = (
        &eka_models::ekf_allocator::ENTRY,
        &eka_models::planar_arm::ENTRY,
    );
    let (alloc, arm) = (instantiate(ea), instantiate(eb));
    let alloc_in = [vr(ea, "q"), vr(ea, "qd"), vr(ea, "y_ref")];
    let alloc_out = [vr(ea, "tau"), vr(ea, "dq")];
    let (arm_in, arm_out) = ([vr(eb, "tau")], [vr(eb, "q"), vr(eb, "qd")]);
    let mut inputs = [0.0f64; 8];
    inputs[6] = -1.2;
    let mut outputs = [0.0f64; 6];
    let mut step = |k: usize| {
        let time = k as f64 * 1e-3;
        sample(alloc, time, &alloc_in, &inputs, &alloc_out, &mut outputs);
        // The allocator's τ into the arm, the arm's q and q̇ back (y_ref stays in inputs[6..]).
        let tau = &outputs[..3];
        sample(arm, time, &arm_in, tau, &arm_out, &mut inputs[..6]);
    };
    for k in 0..10 {
        step(k); // warm-up: whatever is made once is made now
    }
    let count = allocations(|| (10..2010).for_each(&mut step));
    assert_eq!(count, 0, "2000 closed-loop steps allocated {count} times");
    assert!(
        outputs[..3].iter().all(|x| *x != 0.0),
        "the loop ran: {outputs:?}"
    );
    unsafe {
        fmi3FreeInstance(alloc);
        fmi3FreeInstance(arm);
    }
}
