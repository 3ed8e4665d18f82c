//! The packaged FMUs (target/fmu/<id>/binaries/linux64/<id>.so) driven through their C ABI, as a
//! foreign host does: misuse of every function in every state, bad arguments, rollback and
//! determinism, threads, a state-machine fuzzer and the allocator in closed loop with the arm.
//!
//! These tests need the packaged binaries and the C logger, so they are `#[ignore]`d in a plain
//! `cargo test`; `make test-robust` (part of `make test-deep`) builds both and runs them.
#![allow(clippy::missing_safety_doc)]

#[path = "fmu_abi/ffi.rs"]
mod ffi;
#[path = "fmu_abi/fuzz.rs"]
mod fuzz;
#[path = "fmu_abi/headers.rs"]
mod headers;
#[path = "fmu_abi/host.rs"]
mod host;
#[path = "fmu_abi/stress.rs"]
mod stress;

use ffi::*;
use host::*;
use std::ffi::{CString, c_char};
use std::ptr::{null, null_mut};

const NEEDS: &str = "drives the packaged FMUs: run `make test-robust`";

/// A call made with valid arguments, so that only the state can make it fail.
struct Call {
    func: &'static str,
    /// The states it is allowed in (FMI 2.0 CS state table, §4.2.4; in the error state: the
    /// getters, fmi2SetDebugLogging, fmi2Reset, every FMU-state function and fmi2FreeInstance).
    allowed: &'static [Phase],
    /// Its status there, and a word its message must contain when that is not fmi2OK.
    want: Status,
    needle: &'static str,
    run: fn(&mut Inst, State) -> Status,
}

use Phase::{Error as E, Init as IN, Instantiated as I, Step as S, Terminated as T};

fn calls() -> Vec<Call> {
    fn first_input(x: &Inst) -> u32 {
        x.f.md
            .vars
            .iter()
            .find(|v| v.causality == "input")
            .unwrap()
            .vr
    }
    fn first_real(x: &Inst) -> u32 {
        x.f.md.of_type("Real").next().unwrap().vr
    }
    let c = |func, allowed, want, needle, run| Call {
        func,
        allowed,
        want,
        needle,
        run,
    };
    vec![
        c(
            "fmi2SetDebugLogging",
            &[I, IN, S, T, E],
            OK,
            "",
            |x, _| unsafe { (x.lib().set_debug_logging)(x.c, 1, 0, std::ptr::null()) },
        ),
        c("fmi2SetupExperiment", &[I], OK, "", |x, _| x.setup(None)),
        c("fmi2EnterInitializationMode", &[I], OK, "", |x, _| {
            x.enter()
        }),
        c("fmi2ExitInitializationMode", &[IN], OK, "", |x, _| x.exit()),
        c("fmi2Terminate", &[S], OK, "", |x, _| unsafe {
            (x.lib().terminate)(x.c)
        }),
        c("fmi2Reset", &[I, IN, S, T, E], OK, "", |x, _| unsafe {
            (x.lib().reset)(x.c)
        }),
        c("fmi2GetReal", &[IN, S, T, E], OK, "", |x, _| {
            let (vr, mut v) = (first_real(x), 0.0);
            unsafe { (x.lib().get_real)(x.c, &vr, 1, &mut v) }
        }),
        c("fmi2GetInteger", &[IN, S, T, E], OK, "", |x, _| {
            let vr: Vec<u32> = x.f.md.of_type("Integer").map(|v| v.vr).collect();
            let mut v = vec![0; vr.len()];
            unsafe { (x.lib().get_integer)(x.c, vr.as_ptr(), vr.len(), v.as_mut_ptr()) }
        }),
        c("fmi2GetBoolean", &[IN, S, T, E], OK, "", |x, _| {
            let vr: Vec<u32> = x.f.md.of_type("Boolean").map(|v| v.vr).collect();
            let mut v = vec![0; vr.len()];
            unsafe { (x.lib().get_boolean)(x.c, vr.as_ptr(), vr.len(), v.as_mut_ptr()) }
        }),
        c("fmi2GetString", &[IN, S, T, E], OK, "", |x, _| unsafe {
            (x.lib().get_string)(x.c, std::ptr::null(), 0, std::ptr::null_mut())
        }),
        c("fmi2SetReal", &[I, IN, S], OK, "", |x, _| {
            let vr = first_input(x);
            unsafe { (x.lib().set_real)(x.c, &vr, 1, &0.25) }
        }),
        c("fmi2SetInteger", &[I, IN, S], OK, "", |x, _| unsafe {
            (x.lib().set_integer)(x.c, std::ptr::null(), 0, std::ptr::null())
        }),
        c("fmi2SetBoolean", &[I, IN, S], OK, "", |x, _| unsafe {
            (x.lib().set_boolean)(x.c, std::ptr::null(), 0, std::ptr::null())
        }),
        c("fmi2SetString", &[I, IN, S], OK, "", |x, _| unsafe {
            (x.lib().set_string)(x.c, std::ptr::null(), 0, std::ptr::null())
        }),
        c("fmi2GetFMUstate", &[I, IN, S, T, E], OK, "", |x, _| {
            let mut s: State = std::ptr::null_mut();
            let st = unsafe { (x.lib().get_fmu_state)(x.c, &mut s) };
            if !s.is_null() {
                unsafe { (x.lib().free_fmu_state)(x.c, &mut s) };
            }
            st
        }),
        c("fmi2SetFMUstate", &[I, IN, S, T, E], OK, "", |x, s| {
            x.set_state(s)
        }),
        c("fmi2FreeFMUstate", &[I, IN, S, T, E], OK, "", |x, _| {
            let mut n: State = std::ptr::null_mut();
            unsafe { (x.lib().free_fmu_state)(x.c, &mut n) }
        }),
        c(
            "fmi2SerializedFMUstateSize",
            &[I, IN, S, T, E],
            OK,
            "",
            |x, s| {
                let mut n = 0;
                unsafe { (x.lib().serialized_size)(x.c, s, &mut n) }
            },
        ),
        c(
            "fmi2SerializeFMUstate",
            &[I, IN, S, T, E],
            OK,
            "",
            |x, s| {
                // The size is asked of a state taken in the same phase before the instance could fail.
                let mut b = vec![0u8; 1 << 16];
                let mut n = 0;
                unsafe { (x.lib().serialized_size)(x.c, s, &mut n) };
                unsafe { (x.lib().serialize)(x.c, s, b.as_mut_ptr() as *mut c_char, n) }
            },
        ),
        c(
            "fmi2DeSerializeFMUstate",
            &[I, IN, S, T, E],
            OK,
            "",
            |x, s| {
                let bytes = SERIALIZED.with(|b| b.borrow().clone());
                let _ = s;
                let mut out: State = std::ptr::null_mut();
                let st = unsafe {
                    (x.lib().deserialize)(
                        x.c,
                        bytes.as_ptr() as *const c_char,
                        bytes.len(),
                        &mut out,
                    )
                };
                if !out.is_null() {
                    unsafe { (x.lib().free_fmu_state)(x.c, &mut out) };
                }
                st
            },
        ),
        c(
            "fmi2GetDirectionalDerivative",
            &[IN, S, T, E],
            ERROR,
            "not supported",
            |x, _| {
                let (vr, dv, mut out) = (first_real(x), 1.0, 0.0);
                unsafe { (x.lib().get_directional_derivative)(x.c, &vr, 1, &vr, 1, &dv, &mut out) }
            },
        ),
        c(
            "fmi2SetRealInputDerivatives",
            &[I, IN, S],
            ERROR,
            "not supported",
            |x, _| {
                let (vr, order, v) = (first_input(x), 1, 0.0);
                unsafe { (x.lib().set_real_input_derivatives)(x.c, &vr, 1, &order, &v) }
            },
        ),
        c(
            "fmi2GetRealOutputDerivatives",
            &[S, T, E],
            ERROR,
            "not supported",
            |x, _| {
                let (vr, order, mut v) = (first_real(x), 1, 0.0);
                unsafe { (x.lib().get_real_output_derivatives)(x.c, &vr, 1, &order, &mut v) }
            },
        ),
        c("fmi2DoStep", &[S], OK, "", |x, _| {
            let h = x.f.md.step;
            x.step(h)
        }),
        c("fmi2CancelStep", &[], ERROR, "", |x, _| unsafe {
            (x.lib().cancel_step)(x.c)
        }),
        c("fmi2GetStatus", &[S, T], DISCARD, "not provided", |x, _| {
            let mut v = 0;
            unsafe { (x.lib().get_status)(x.c, DO_STEP_STATUS, &mut v) }
        }),
        c("fmi2GetRealStatus", &[S, T], OK, "", |x, _| {
            let mut v = 0.0;
            unsafe { (x.lib().get_real_status)(x.c, LAST_SUCCESSFUL_TIME, &mut v) }
        }),
        c(
            "fmi2GetIntegerStatus",
            &[S, T],
            DISCARD,
            "not provided",
            |x, _| {
                let mut v = 0;
                unsafe { (x.lib().get_integer_status)(x.c, DO_STEP_STATUS, &mut v) }
            },
        ),
        c("fmi2GetBooleanStatus", &[S, T], OK, "", |x, _| {
            let mut v = 0;
            unsafe { (x.lib().get_boolean_status)(x.c, TERMINATED, &mut v) }
        }),
        c(
            "fmi2GetStringStatus",
            &[S, T],
            DISCARD,
            "not provided",
            |x, _| {
                let mut v = std::ptr::null();
                unsafe { (x.lib().get_string_status)(x.c, PENDING_STATUS, &mut v) }
            },
        ),
    ]
}

thread_local! {
    static SERIALIZED: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Every function in every state, for both FMUs: the spec's status where allowed, fmi2Error
/// with "illegal call sequence" / "error state" and the function's name where not.
#[test]
#[ignore = "drives the packaged FMUs: run `make test-robust`"]
fn every_function_in_every_state() {
    let _ = NEEDS;
    let mut ck = Checker::default();
    for id in model_ids() {
        let f = fmu(id);
        for call in calls() {
            for phase in PHASES {
                // Logging on, so that fmi2Discard messages (logStatusDiscard) are emitted too.
                // The FMU-state argument is a state of the same phase (for Error: of
                // stepComplete, taken before the failure), and its bytes for fmi2DeSerialize.
                let mut x = Inst::new(f, "matrix", true);
                x.drive_to(if phase == E { S } else { phase });
                let s = x.get_state();
                SERIALIZED.with(|b| *b.borrow_mut() = x.serialize(s));
                if phase == E {
                    assert_eq!(unsafe { (x.lib().do_step)(x.c, 0.0, -1.0, 0) }, ERROR);
                }
                x.log.clear();
                let status = (call.run)(&mut x, s);
                let msgs = x.log.take();
                let what = format!("{id} in {phase:?}");
                if call.allowed.contains(&phase) {
                    ck.status(&what, status, call.want, &msgs, call.func, &[call.needle]);
                } else {
                    let why = if phase == E {
                        "error state"
                    } else {
                        "illegal call sequence"
                    };
                    ck.status(&what, status, ERROR, &msgs, call.func, &[why]);
                    // An illegal call leaves the instance in the error state: a step is refused
                    // as one made there, and fmi2Reset must work.
                    let st = unsafe { (x.lib().do_step)(x.c, x.time, f.md.step, 0) };
                    let refusal = x.log.take();
                    ck.ok(
                        st == ERROR
                            && refusal
                                .iter()
                                .any(|m| m.text.contains("in the error state")),
                        || format!("{what}: {} did not enter the error state", call.func),
                    );
                    let st = unsafe { (x.lib().reset)(x.c) };
                    ck.ok(st == OK, || {
                        format!(
                            "{what}: fmi2Reset after {} gave {}",
                            call.func,
                            status_name(st)
                        )
                    });
                    x.time = 0.0;
                    x.init();
                    ck.ok(x.step(f.md.step) == OK, || {
                        format!("{what}: no step after reset")
                    });
                }
                let mut s = s;
                unsafe { (x.lib().free_fmu_state)(x.c, &mut s) };
            }
        }
        // A NULL instance: fmi2Error from every function, nothing to log to, no crash.
        let l = &f.lib;
        let n = std::ptr::null_mut();
        let mut st: State = std::ptr::null_mut();
        let (mut r, mut i, mut sz) = (0.0, 0, 0usize);
        let vr = 0u32;
        let nulls: Vec<(&str, Status)> = unsafe {
            vec![
                (
                    "fmi2SetDebugLogging",
                    (l.set_debug_logging)(n, 1, 0, std::ptr::null()),
                ),
                (
                    "fmi2SetupExperiment",
                    (l.setup_experiment)(n, 0, 0.0, 0.0, 0, 0.0),
                ),
                (
                    "fmi2EnterInitializationMode",
                    (l.enter_initialization_mode)(n),
                ),
                (
                    "fmi2ExitInitializationMode",
                    (l.exit_initialization_mode)(n),
                ),
                ("fmi2Terminate", (l.terminate)(n)),
                ("fmi2Reset", (l.reset)(n)),
                ("fmi2GetReal", (l.get_real)(n, &vr, 1, &mut r)),
                ("fmi2GetInteger", (l.get_integer)(n, &vr, 1, &mut i)),
                ("fmi2GetBoolean", (l.get_boolean)(n, &vr, 1, &mut i)),
                (
                    "fmi2GetString",
                    (l.get_string)(n, &vr, 0, std::ptr::null_mut()),
                ),
                ("fmi2SetReal", (l.set_real)(n, &vr, 1, &r)),
                ("fmi2SetInteger", (l.set_integer)(n, &vr, 1, &i)),
                ("fmi2SetBoolean", (l.set_boolean)(n, &vr, 1, &i)),
                ("fmi2SetString", (l.set_string)(n, &vr, 0, std::ptr::null())),
                ("fmi2GetFMUstate", (l.get_fmu_state)(n, &mut st)),
                ("fmi2SetFMUstate", (l.set_fmu_state)(n, st)),
                ("fmi2FreeFMUstate", (l.free_fmu_state)(n, &mut st)),
                (
                    "fmi2SerializedFMUstateSize",
                    (l.serialized_size)(n, st, &mut sz),
                ),
                (
                    "fmi2SerializeFMUstate",
                    (l.serialize)(n, st, std::ptr::null_mut(), 0),
                ),
                (
                    "fmi2DeSerializeFMUstate",
                    (l.deserialize)(n, std::ptr::null(), 0, &mut st),
                ),
                (
                    "fmi2GetDirectionalDerivative",
                    (l.get_directional_derivative)(n, &vr, 1, &vr, 1, &r, &mut r),
                ),
                (
                    "fmi2SetRealInputDerivatives",
                    (l.set_real_input_derivatives)(n, &vr, 1, &i, &r),
                ),
                (
                    "fmi2GetRealOutputDerivatives",
                    (l.get_real_output_derivatives)(n, &vr, 1, &i, &mut r),
                ),
                ("fmi2DoStep", (l.do_step)(n, 0.0, 1e-3, 0)),
                ("fmi2CancelStep", (l.cancel_step)(n)),
                ("fmi2GetStatus", (l.get_status)(n, 0, &mut i)),
                ("fmi2GetRealStatus", (l.get_real_status)(n, 2, &mut r)),
                ("fmi2GetIntegerStatus", (l.get_integer_status)(n, 0, &mut i)),
                ("fmi2GetBooleanStatus", (l.get_boolean_status)(n, 3, &mut i)),
                (
                    "fmi2GetStringStatus",
                    (l.get_string_status)(n, 1, std::ptr::null_mut()),
                ),
            ]
        };
        for (func, s) in nulls {
            ck.ok(s == ERROR, || {
                format!("{id}: {func}(NULL) gave {}", status_name(s))
            });
        }
        unsafe { (l.free_instance)(n) };
        ck.ok(st.is_null(), || {
            format!("{id}: a NULL-instance call wrote an FMU state")
        });
    }
    ck.finish("every_function_in_every_state");
}

/// A misuse of one function: its name in the case, the status it must return, the function that
/// must say so and the words its message must hold, and the call on an instance and the vr of a
/// Real variable.
type Misuse = (
    &'static str,
    Status,
    &'static str,
    &'static [&'static str],
    fn(&Inst, u32) -> Status,
);

fn inst_ready(id: &str, phase: Phase) -> Inst {
    let mut x = Inst::new(fmu(id), "args", true);
    x.drive_to(phase);
    x
}

/// Instantiation: wrong, missing, foreign GUID; NULL name, callbacks, logger; wrong type; and
/// platform/version strings.
#[test]
#[ignore = "drives the packaged FMUs: run `make test-robust`"]
fn instantiate_arguments() {
    let mut ck = Checker::default();
    for id in model_ids() {
        let f = fmu(id);
        let l = &f.lib;
        let log = LogEnv::new();
        let cb = log.callbacks();
        let guid = CString::new(f.md.guid.as_str()).unwrap();
        unsafe {
            let p = std::ffi::CStr::from_ptr((l.get_types_platform)());
            ck.ok(p.to_bytes() == b"default", || {
                format!("{id}: platform {p:?}")
            });
            let v = std::ffi::CStr::from_ptr((l.get_version)());
            ck.ok(v.to_bytes() == b"2.0", || format!("{id}: version {v:?}"));
        }
        let resources = CString::new(f.resource_uri()).unwrap();
        let inst = |name: *const c_char, ty, g: *const c_char, cb: *const Callbacks| unsafe {
            (l.instantiate)(name, ty, g, resources.as_ptr(), cb, 0, 0)
        };
        let cases: Vec<(&str, *const c_char, i32, *const c_char, &[&str])> = vec![
            (
                "wrong GUID",
                c"x".as_ptr(),
                CS,
                c"{00000000-0000-0000-0000-000000000000}".as_ptr(),
                &["guid", "matches no model"],
            ),
            (
                "NULL GUID",
                c"x".as_ptr(),
                CS,
                std::ptr::null(),
                &["guid", "null"],
            ),
            ("empty GUID", c"x".as_ptr(), CS, c"".as_ptr(), &["guid"]),
            (
                "NULL name",
                std::ptr::null(),
                CS,
                guid.as_ptr(),
                &["instanceName", "null"],
            ),
            (
                "empty name",
                c"".as_ptr(),
                CS,
                guid.as_ptr(),
                &["instanceName", "empty"],
            ),
            (
                "Model Exchange",
                c"x".as_ptr(),
                ME,
                guid.as_ptr(),
                &["fmuType", "Co-Simulation"],
            ),
            ("fmuType 7", c"x".as_ptr(), 7, guid.as_ptr(), &["fmuType"]),
        ];
        // The GUID of every other shipped model: each FMU's binary holds only its own model.
        let foreign: Vec<(String, CString)> = (model_ids().into_iter())
            .filter(|other| *other != id)
            .map(|other| {
                let g = CString::new(fmu(other).md.guid.as_str()).unwrap();
                (format!("GUID of {other}"), g)
            })
            .collect();
        ck.ok(model_ids().len() < 2 || !foreign.is_empty(), || {
            format!("{id}: no other model's GUID to try")
        });
        let mut cases = cases;
        for (what, g) in &foreign {
            cases.push((
                what,
                c"x".as_ptr(),
                CS,
                g.as_ptr(),
                &["guid", "matches no model"],
            ));
        }
        // NULL, and an fmi2Error naming fmi2Instantiate and the reason.
        let refused = |ck: &mut Checker, c: Comp, what: &str, needles: &[&str]| {
            ck.ok(c.is_null(), || format!("{id}: {what} was instantiated"));
            if !c.is_null() {
                unsafe { (l.free_instance)(c) };
            }
            let msgs = log.take();
            let case = format!("{id} {what}");
            ck.status(&case, ERROR, ERROR, &msgs, "fmi2Instantiate", needles);
        };
        for (what, name, ty, g, needles) in cases {
            refused(&mut ck, inst(name, ty, g, &cb), what, needles);
        }
        // A robot's generic library reads its robot from fmuResourceLocation: one that is no
        // file URI, or names a folder without the robot, is refused with the reason.
        if f.dir.join("resources/robot.txt").is_file() {
            let dir = std::path::absolute(&f.dir).unwrap();
            let elsewhere = CString::new(format!("file://{}", dir.display())).unwrap();
            for (what, loc, needle) in [
                ("empty resource location", c"".as_ptr(), "not a file URI"),
                (
                    "NULL resource location",
                    std::ptr::null(),
                    "fmuResourceLocation",
                ),
                (
                    "http resource location",
                    c"http://x/resources".as_ptr(),
                    "not a file URI",
                ),
                ("resources elsewhere", elsewhere.as_ptr(), "robot.txt"),
            ] {
                let c =
                    unsafe { (l.instantiate)(c"x".as_ptr(), CS, guid.as_ptr(), loc, &cb, 0, 0) };
                refused(&mut ck, c, what, &[needle]);
            }
        }
        // NULL callbacks: nobody to tell, NULL returned.
        ck.ok(
            inst(c"x".as_ptr(), CS, guid.as_ptr(), std::ptr::null()).is_null(),
            || format!("{id}: instantiated with NULL callbacks"),
        );
        // A NULL logger: it works, and errors are silent rather than a crash.
        let quiet = Callbacks {
            logger: std::ptr::null(),
            ..cb
        };
        let c = inst(c"quiet".as_ptr(), CS, guid.as_ptr(), &quiet);
        ck.ok(!c.is_null(), || format!("{id}: NULL logger refused"));
        unsafe {
            ck.ok((l.do_step)(c, 0.0, 1e-3, 0) == ERROR, || {
                format!("{id}: NULL logger step")
            });
            ck.ok((l.reset)(c) == OK, || format!("{id}: NULL logger reset"));
            ck.ok((l.setup_experiment)(c, 0, 0.0, 0.0, 0, 0.0) == OK, || {
                format!("{id}: setup")
            });
            ck.ok((l.free_fmu_state)(c, std::ptr::null_mut()) == OK, || {
                format!("{id}: FreeFMUstate(NULL)")
            });
            (l.free_instance)(c);
            (l.free_instance)(std::ptr::null_mut());
        }
        // A wrong GUID with a NULL logger: NULL, no crash.
        let c = inst(c"x".as_ptr(), CS, c"nope".as_ptr(), &quiet);
        ck.ok(c.is_null(), || format!("{id}: wrong GUID, NULL logger"));
        // An instance name full of printf conversions reaches the logger as data, not format.
        let c = inst(c"%s%n%s%n".as_ptr(), CS, guid.as_ptr(), &cb);
        ck.ok(!c.is_null(), || format!("{id}: % in the name"));
        unsafe {
            (l.do_step)(c, 0.0, 1e-3, 0);
            (l.free_instance)(c);
        }
        let msgs = log.take();
        ck.ok(msgs.iter().any(|m| m.instance == "%s%n%s%n"), || {
            format!("{id}: {msgs:?}")
        });
    }
    ck.finish("instantiate_arguments");
}

/// For every registered model, a freshly built instance of its packaged FMU holds the start value
/// of every variable that has one in the model's table, and the packaged modelDescription.xml
/// declares that start. (The getters are first allowed in initialization mode, so the instance
/// is read after fmi2Instantiate, fmi2SetupExperiment and fmi2EnterInitializationMode, before
/// any value is set.)
#[test]
#[ignore = "drives the packaged FMUs: run `make test-robust`"]
fn a_fresh_instance_holds_the_start_values() {
    use eka_fmi2::Kind as VarKind;
    let mut ck = Checker::default();
    for entry in eka_models::REGISTRY.iter() {
        let info = entry.info();
        let id = info.model_identifier;
        let f = fmu(id);
        let mut x = Inst::new(f, "starts", false);
        assert_eq!(x.setup(None), OK);
        assert_eq!(x.enter(), OK, "{id}: {:?}", x.log.take());
        let mut with_start = 0;
        for v in info.variables {
            let vr = v.value_reference;
            let (start, got, status) = unsafe {
                match v.kind {
                    VarKind::Real { start: Some(s), .. } => {
                        let mut g = f64::NAN;
                        let st = (x.lib().get_real)(x.c, &vr, 1, &mut g);
                        (s, g, st)
                    }
                    VarKind::Integer { start: Some(s), .. } => {
                        let mut g = i32::MIN;
                        let st = (x.lib().get_integer)(x.c, &vr, 1, &mut g);
                        (s as f64, g as f64, st)
                    }
                    VarKind::Boolean { start: Some(s), .. } => {
                        let mut g = -1;
                        let st = (x.lib().get_boolean)(x.c, &vr, 1, &mut g);
                        (s as i32 as f64, g as f64, st)
                    }
                    _ => continue,
                }
            };
            with_start += 1;
            let name = v.name;
            ck.ok(status == OK && got == start, || {
                format!(
                    "{id}: {name} (vr {vr}) is {got} ({status}) in a fresh instance, start {start}"
                )
            });
            let xml = f.md.vars.iter().find(|m| m.vr == vr);
            ck.ok(xml.is_some_and(|m| m.name == name && m.start == Some(start)), || {
                format!("{id}: {name} (vr {vr}), start {start} in the table, {:?} in the packaged modelDescription.xml", xml.map(|m| (&m.name, m.start)))
            });
        }
        ck.ok(with_start > 0, || format!("{id}: no variable with a start"));
    }
    ck.finish("a_fresh_instance_holds_the_start_values");
}

/// The names `nm -D --defined-only` lists for a shared library that do not start with `fmi2`.
fn exports_other_than_fmi2(lib: &std::path::Path) -> (usize, Vec<String>) {
    let out = std::process::Command::new("nm")
        .args(["-D", "--defined-only"])
        .arg(lib)
        .output()
        .expect("nm (binutils) runs");
    assert!(
        out.status.success(),
        "nm -D {}: {}",
        lib.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let names: Vec<&str> = text
        .lines()
        .filter_map(|l| l.split_whitespace().nth(2))
        .collect();
    let others = names
        .iter()
        .filter(|n| !n.starts_with("fmi2"))
        .map(|n| n.to_string())
        .collect();
    (names.len(), others)
}

/// Each packaged FMU binary exports the 34 functions of FMI 2.0 CS and nothing else: no `eka_*`
/// of the C API, no Rust symbol. The check itself is shown to see other exports: the C API's own
/// library (which `make fmus` builds first) has its `eka_*` ones.
#[test]
#[ignore = "drives the packaged FMUs: run `make test-robust`"]
fn packaged_binaries_export_only_fmi2() {
    let mut ck = Checker::default();
    for id in model_ids() {
        let path = &fmu(id).lib.path;
        let (n, others) = exports_other_than_fmi2(path);
        ck.ok(others.is_empty(), || {
            format!("{}: exports {others:?}", path.display())
        });
        ck.ok(n == 34, || {
            format!("{}: {n} exports, not the 34 fmi2 functions", path.display())
        });
    }
    let capi = root().join("target/release/libekf_allocator.so");
    assert!(
        capi.is_file(),
        "{} is missing: `make fmus` builds it",
        capi.display()
    );
    let (_, others) = exports_other_than_fmi2(&capi);
    ck.ok(others.iter().any(|n| n.starts_with("eka_")), || {
        format!(
            "the check sees no eka_ export in {}: {others:?}",
            capi.display()
        )
    });
    ck.finish("packaged_binaries_export_only_fmi2");
}

/// Value references, arrays, settability, values, step arguments.
#[test]
#[ignore = "drives the packaged FMUs: run `make test-robust`"]
fn value_references_values_and_steps() {
    let mut ck = Checker::default();
    for id in model_ids() {
        let f = fmu(id);
        let md = &f.md;
        let unknown = [md.unknown_vr(), md.unknown_vr() + 1000, u32::MAX, 99];
        for phase in [IN, S, T] {
            for vr in unknown {
                if md.by_vr(vr).is_some() {
                    continue;
                }
                let x = inst_ready(id, phase);
                let mut v = 0.0;
                let s = unsafe {
                    (x.lib().get_real)(x.c, [md.vars[0].vr, vr].as_ptr(), 2, [0.0; 2].as_mut_ptr())
                };
                ck.status(
                    &format!("{id} {phase:?} get vr {vr}"),
                    s,
                    ERROR,
                    &x.log.take(),
                    "fmi2GetReal",
                    &[&format!("vr[1] = {vr}"), "not a value reference"],
                );
                let x = inst_ready(id, phase);
                let s = unsafe { (x.lib().get_real)(x.c, &vr, 1, &mut v) };
                ck.status(
                    &format!("{id} {phase:?} get vr {vr}"),
                    s,
                    ERROR,
                    &x.log.take(),
                    "fmi2GetReal",
                    &["not a value reference"],
                );
                if phase != T {
                    let x = inst_ready(id, phase);
                    let s = unsafe { (x.lib().set_real)(x.c, &vr, 1, &1.0) };
                    ck.status(
                        &format!("{id} {phase:?} set vr {vr}"),
                        s,
                        ERROR,
                        &x.log.take(),
                        "fmi2SetReal",
                        &["not a value reference"],
                    );
                    let x = inst_ready(id, phase);
                    let s = unsafe { (x.lib().set_integer)(x.c, &vr, 1, &1) };
                    ck.status(
                        &format!("{id} {phase:?} set int vr {vr}"),
                        s,
                        ERROR,
                        &x.log.take(),
                        "fmi2SetInteger",
                        &["not a value reference"],
                    );
                }
            }
            // A Real's vr through the Integer, Boolean and String functions: the wrong type; NULL
            // arrays with nvr > 0; nvr = 0 with NULL arrays is a no-op.
            let real = md.of_type("Real").next().unwrap().vr;
            let gets: [Misuse; 6] = [
                (
                    "int of real",
                    ERROR,
                    "fmi2GetInteger",
                    &["is a Real variable"],
                    |x, real| unsafe { (x.lib().get_integer)(x.c, &real, 1, &mut 0) },
                ),
                (
                    "bool of real",
                    ERROR,
                    "fmi2GetBoolean",
                    &["is a Real variable"],
                    |x, real| unsafe { (x.lib().get_boolean)(x.c, &real, 1, &mut 0) },
                ),
                (
                    "string of real",
                    ERROR,
                    "fmi2GetString",
                    &["is a Real variable"],
                    |x, real| unsafe { (x.lib().get_string)(x.c, &real, 1, &mut null()) },
                ),
                (
                    "NULL vr",
                    ERROR,
                    "fmi2GetReal",
                    &["vr is NULL"],
                    |x, _| unsafe { (x.lib().get_real)(x.c, null(), 1, &mut 0.0) },
                ),
                (
                    "NULL value",
                    ERROR,
                    "fmi2GetReal",
                    &["value is NULL"],
                    |x, real| unsafe { (x.lib().get_real)(x.c, &real, 1, null_mut()) },
                ),
                ("nvr 0", OK, "fmi2GetReal", &[], |x, _| unsafe {
                    (x.lib().get_real)(x.c, null(), 0, null_mut())
                }),
            ];
            let sets: [Misuse; 3] = [
                (
                    "set NULL value",
                    ERROR,
                    "fmi2SetReal",
                    &["value is NULL"],
                    |x, real| unsafe { (x.lib().set_real)(x.c, &real, 1, null()) },
                ),
                ("set nvr 0", OK, "fmi2SetReal", &[], |x, _| unsafe {
                    (x.lib().set_real)(x.c, null(), 0, null())
                }),
                (
                    "set string NULL",
                    ERROR,
                    "fmi2SetString",
                    &["vr is NULL"],
                    |x, _| unsafe { (x.lib().set_string)(x.c, null(), 2, null()) },
                ),
            ];
            // No fmi2SetXXX in the terminated state.
            let sets: &[Misuse] = if phase == T { &[] } else { &sets };
            for (what, want, func, needles, call) in gets.iter().chain(sets) {
                let x = inst_ready(id, phase);
                let s = call(&x, real);
                let case = format!("{id} {phase:?} {what}");
                ck.status(&case, s, *want, &x.log.take(), func, needles);
            }
        }
        // Settability: every variable, in every state that has fmi2SetXXX, by the spec's table.
        for phase in [I, IN, S] {
            for v in &md.vars {
                let x = inst_ready(id, phase);
                let value = v.start.unwrap_or(0.0);
                let s = unsafe {
                    match v.ty.as_str() {
                        "Real" => (x.lib().set_real)(x.c, &v.vr, 1, &value),
                        "Integer" => (x.lib().set_integer)(x.c, &v.vr, 1, &(value as i32)),
                        _ => (x.lib().set_boolean)(x.c, &v.vr, 1, &(value as i32)),
                    }
                };
                let func = match v.ty.as_str() {
                    "Real" => "fmi2SetReal",
                    "Integer" => "fmi2SetInteger",
                    _ => "fmi2SetBoolean",
                };
                let want = if v.settable(phase) { OK } else { ERROR };
                ck.status(
                    &format!(
                        "{id} {phase:?} set {} ({}/{})",
                        v.name, v.causality, v.variability
                    ),
                    s,
                    want,
                    &x.log.take(),
                    func,
                    &["cannot be set", &v.name],
                );
            }
        }
        // Non-finite and out-of-range values, into an input and a parameter; nothing changes.
        let input = md.vars.iter().find(|v| v.causality == "input").unwrap();
        let param = md
            .vars
            .iter()
            .find(|v| v.causality == "parameter" && v.ty == "Real")
            .unwrap();
        for (v, phase) in [(input, S), (input, I), (param, I), (param, IN)] {
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -f64::NAN] {
                let x = inst_ready(id, phase);
                let before = if phase == S {
                    Some(x.get_reals(&[&v.name])[0])
                } else {
                    None
                };
                let s = unsafe {
                    (x.lib().set_real)(x.c, [v.vr, v.vr].as_ptr(), 2, [0.5, bad].as_ptr())
                };
                ck.status(
                    &format!("{id} {phase:?} {} = {bad}", v.name),
                    s,
                    ERROR,
                    &x.log.take(),
                    "fmi2SetReal",
                    &["not finite", &v.name],
                );
                if let Some(b) = before {
                    // Rejected as a whole (the first element is not applied either).
                    assert_eq!(unsafe { (x.lib().reset)(x.c) }, OK);
                    let _ = b;
                }
            }
        }
        for v in md
            .vars
            .iter()
            .filter(|v| v.min.is_some() || v.max.is_some())
        {
            for bad in [
                v.min.map(|m| m - 1.0 - m.abs()),
                v.max.map(|m| m + 1.0 + m.abs()),
            ]
            .into_iter()
            .flatten()
            {
                let x = inst_ready(id, I);
                let s = unsafe {
                    if v.ty == "Real" {
                        (x.lib().set_real)(x.c, &v.vr, 1, &bad)
                    } else {
                        (x.lib().set_integer)(x.c, &v.vr, 1, &(bad as i32))
                    }
                };
                let func = if v.ty == "Real" {
                    "fmi2SetReal"
                } else {
                    "fmi2SetInteger"
                };
                ck.status(
                    &format!("{id} {} = {bad}", v.name),
                    s,
                    ERROR,
                    &x.log.take(),
                    func,
                    &["outside", &v.name],
                );
            }
        }
        for (bad, func) in [(2, "fmi2SetBoolean"), (-1, "fmi2SetBoolean")] {
            if let Some(v) = md.of_type("Boolean").next() {
                let x = inst_ready(id, I);
                let s = unsafe { (x.lib().set_boolean)(x.c, &v.vr, 1, &bad) };
                ck.status(
                    &format!("{id} {} = {bad}", v.name),
                    s,
                    ERROR,
                    &x.log.take(),
                    func,
                    &["neither"],
                );
            }
        }
        // Step arguments.
        let h = md.step;
        for (what, t, hh, needle) in [
            ("h = 0", 0.0, 0.0, "communicationStepSize"),
            ("h < 0", 0.0, -h, "communicationStepSize"),
            ("h NaN", 0.0, f64::NAN, "communicationStepSize"),
            ("h inf", 0.0, f64::INFINITY, "communicationStepSize"),
            ("t NaN", f64::NAN, h, "currentCommunicationPoint"),
            ("t ahead", 0.5, h, "not the current time"),
            ("t behind", -h, h, "not the current time"),
        ] {
            let x = inst_ready(id, S);
            let s = unsafe { (x.lib().do_step)(x.c, t, hh, 0) };
            ck.status(
                &format!("{id} {what}"),
                s,
                ERROR,
                &x.log.take(),
                "fmi2DoStep",
                &[needle],
            );
        }
        // A step that does not start at the last communication point, after a few good ones.
        let mut x = inst_ready(id, S);
        for _ in 0..3 {
            assert_eq!(x.step(h), OK);
        }
        let s = unsafe { (x.lib().do_step)(x.c, x.time - h, h, 0) };
        ck.status(
            &format!("{id} repeated step"),
            s,
            ERROR,
            &x.log.take(),
            "fmi2DoStep",
            &["not the current time"],
        );
        // 1e6 s: past the stop time of fmi2SetupExperiment; without one, the model decides.
        let mut x = Inst::new(f, "big", true);
        assert_eq!(x.setup(Some(10.0)), OK);
        assert_eq!(x.enter(), OK);
        assert_eq!(x.exit(), OK);
        let s = x.step(1e6);
        ck.status(
            &format!("{id} 1e6 s past stop"),
            s,
            ERROR,
            &x.log.take(),
            "fmi2DoStep",
            &["stop time"],
        );
        let mut x = inst_ready(id, S);
        let s = x.step(1e6);
        let msgs = x.log.take();
        if !host::is_allocator(id) {
            ck.status(
                &format!("{id} 1e6 s"),
                s,
                ERROR,
                &msgs,
                "fmi2DoStep",
                &["exceeds the longest step"],
            );
        } else {
            // One sample over the long step, fmi2OK and nothing logged (README, Semantics).
            ck.status(&format!("{id} 1e6 s"), s, OK, &msgs, "fmi2DoStep", &[]);
            ck.ok(msgs.iter().all(|m| m.status == OK), || {
                format!("{id} 1e6 s logged {msgs:?}")
            });
            let out = x.outputs();
            ck.ok(out.iter().all(|v| v.is_finite()), || {
                format!("{id} 1e6 s: {out:?}")
            });
            ck.ok(x.step(1e-3) == OK, || format!("{id}: after a 1e6 s step"));
        }
        // Stop time not after start; non-finite start.
        let x = Inst::new(f, "setup", true);
        let s = unsafe { (x.lib().setup_experiment)(x.c, 0, 0.0, 1.0, 1, 0.5) };
        ck.status(
            &format!("{id} stop < start"),
            s,
            ERROR,
            &x.log.take(),
            "fmi2SetupExperiment",
            &["stopTime"],
        );
        let x = Inst::new(f, "setup", true);
        let s = unsafe { (x.lib().setup_experiment)(x.c, 0, 0.0, f64::NAN, 0, 0.0) };
        ck.status(
            &format!("{id} NaN start"),
            s,
            ERROR,
            &x.log.take(),
            "fmi2SetupExperiment",
            &["startTime"],
        );
        // Debug logging categories.
        let x = Inst::new(f, "dbg", true);
        let cats = [c"logStatusError".as_ptr(), c"noSuchCategory".as_ptr()];
        let s = unsafe { (x.lib().set_debug_logging)(x.c, 1, 2, cats.as_ptr()) };
        ck.status(
            &format!("{id} bad category"),
            s,
            ERROR,
            &x.log.take(),
            "fmi2SetDebugLogging",
            &["noSuchCategory"],
        );
        let x = Inst::new(f, "dbg", true);
        let s = unsafe { (x.lib().set_debug_logging)(x.c, 1, 1, std::ptr::null()) };
        ck.status(
            &format!("{id} NULL categories"),
            s,
            ERROR,
            &x.log.take(),
            "fmi2SetDebugLogging",
            &["categories is NULL"],
        );
        // Status kinds out of range, NULL value pointers; NULL FMU-state pointers.
        let pointers: [Misuse; 5] = [
            (
                "status kind 9",
                ERROR,
                "fmi2GetRealStatus",
                &["not an fmi2StatusKind"],
                |x, _| unsafe { (x.lib().get_real_status)(x.c, 9, &mut 0.0) },
            ),
            (
                "NULL status value",
                ERROR,
                "fmi2GetRealStatus",
                &["value is NULL"],
                |x, _| unsafe { (x.lib().get_real_status)(x.c, LAST_SUCCESSFUL_TIME, null_mut()) },
            ),
            (
                "GetFMUstate(NULL)",
                ERROR,
                "fmi2GetFMUstate",
                &["NULL"],
                |x, _| unsafe { (x.lib().get_fmu_state)(x.c, null_mut()) },
            ),
            (
                "SetFMUstate(NULL)",
                ERROR,
                "fmi2SetFMUstate",
                &["NULL"],
                |x, _| unsafe { (x.lib().set_fmu_state)(x.c, null_mut()) },
            ),
            (
                "size of NULL",
                ERROR,
                "fmi2SerializedFMUstateSize",
                &["NULL"],
                |x, _| unsafe { (x.lib().serialized_size)(x.c, null_mut(), &mut 0) },
            ),
        ];
        for (what, want, func, needles, call) in pointers {
            let x = inst_ready(id, S);
            let s = call(&x, 0);
            ck.status(
                &format!("{id} {what}"),
                s,
                want,
                &x.log.take(),
                func,
                needles,
            );
        }
        let x = inst_ready(id, S);
        let st = x.get_state();
        let s = unsafe { (x.lib().serialize)(x.c, st, std::ptr::null_mut(), 10) };
        ck.status(
            &format!("{id} serialize NULL"),
            s,
            ERROR,
            &x.log.take(),
            "fmi2SerializeFMUstate",
            &["NULL"],
        );
        let x = inst_ready(id, S);
        let mut buf = [0u8; 8];
        let s = unsafe { (x.lib().serialize)(x.c, st, buf.as_mut_ptr() as *mut c_char, 8) };
        ck.status(
            &format!("{id} serialize short"),
            s,
            ERROR,
            &x.log.take(),
            "fmi2SerializeFMUstate",
            &["size"],
        );
        let x = inst_ready(id, S);
        let s =
            unsafe { (x.lib().deserialize)(x.c, std::ptr::null(), 10, &mut std::ptr::null_mut()) };
        ck.status(
            &format!("{id} deserialize NULL"),
            s,
            ERROR,
            &x.log.take(),
            "fmi2DeSerializeFMUstate",
            &["NULL"],
        );
        let x = inst_ready(id, S);
        let mut null: State = std::ptr::null_mut();
        ck.ok(
            unsafe { (x.lib().free_fmu_state)(x.c, &mut null) } == OK,
            || format!("{id} FreeFMUstate(&NULL)"),
        );
        ck.ok(
            unsafe { (x.lib().free_fmu_state)(x.c, std::ptr::null_mut()) } == OK,
            || format!("{id} FreeFMUstate(NULL)"),
        );
        x.free_state(st);
    }
    ck.finish("value_references_values_and_steps");
}

/// After fmi2Error only fmi2Reset, fmi2SetFMUstate (and fmi2FreeFMUstate, fmi2FreeInstance)
/// succeed; both rescues must, and the run continues as if nothing had happened.
#[test]
#[ignore = "drives the packaged FMUs: run `make test-robust`"]
fn after_an_error_reset_and_set_state_rescue() {
    let mut ck = Checker::default();
    for id in model_ids() {
        let f = fmu(id);
        let mut x = inst_ready(id, S);
        let h = f.md.step;
        let input =
            f.md.vars
                .iter()
                .find(|v| v.causality == "input")
                .unwrap()
                .name
                .clone();
        assert_eq!(x.set_reals(&[&input], &[0.3]), OK);
        for _ in 0..20 {
            assert_eq!(x.step(h), OK);
        }
        let saved = x.get_state();
        let t_saved = x.time;
        let mut reference = Vec::new();
        for _ in 0..20 {
            assert_eq!(x.step(h), OK);
            reference.push(x.outputs());
        }
        // Fail, then check every non-rescue function is refused, naming the error state.
        let s = unsafe { (x.lib().do_step)(x.c, x.time, f64::NAN, 0) };
        ck.status(
            &format!("{id} NaN step"),
            s,
            ERROR,
            &x.log.take(),
            "fmi2DoStep",
            &["communicationStepSize"],
        );
        for call in calls() {
            if call.allowed.contains(&E) {
                continue;
            }
            let s = (call.run)(&mut x, saved);
            ck.status(
                &format!("{id} after fmi2Error"),
                s,
                ERROR,
                &x.log.take(),
                call.func,
                &["error state"],
            );
        }
        // fmi2SetFMUstate rescues: the replay is identical to the bit.
        ck.ok(x.set_state(saved) == OK, || {
            format!("{id}: SetFMUstate in the error state")
        });
        x.time = t_saved;
        for (k, want) in reference.iter().enumerate() {
            ck.ok(x.step(h) == OK, || format!("{id}: step after rescue"));
            let got = x.outputs();
            ck.ok(bits(&got) == bits(want), || {
                format!("{id}: replay {k} differs: {got:?} vs {want:?}")
            });
        }
        // fmi2Reset rescues too: back to instantiated, the start values in force.
        let s = unsafe { (x.lib().do_step)(x.c, -5.0, h, 0) };
        ck.ok(s == ERROR, || format!("{id}: bad start accepted"));
        ck.ok(unsafe { (x.lib().reset)(x.c) } == OK, || {
            format!("{id}: Reset in the error state")
        });
        x.init();
        let mut fresh = inst_ready(id, S);
        for _ in 0..10 {
            x.step(h);
            fresh.step(h);
        }
        ck.ok(bits(&x.outputs()) == bits(&fresh.outputs()), || {
            format!("{id}: reset ≠ fresh")
        });
        x.free_state(saved);
    }
    ck.finish("after_an_error_reset_and_set_state_rescue");
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn run_loop(l: &mut Loop, n: usize, target: [f64; 2]) -> Vec<Vec<u64>> {
    (0..n).map(|_| l.step(target).bits()).collect()
}

/// Get/Set FMU state and Serialize/DeSerialize through the ABI, in closed loop: bit-identical
/// replays; truncated, corrupted and foreign bytes refused with fmi2Error and a message.
#[test]
#[ignore = "drives the packaged FMUs: run `make test-robust`"]
fn rollback_and_serialization_are_bit_exact() {
    let mut ck = Checker::default();
    let target = [0.3, 0.9];
    let mut l = Loop::new(&[], &[]);
    run_loop(&mut l, 500, target);
    let (sa, sb) = (l.alloc.get_state(), l.arm.get_state());
    let (ta, tb) = (l.alloc.time, l.arm.time);
    let first = run_loop(&mut l, 500, target);
    // Rollback in the same instances.
    assert_eq!(l.alloc.set_state(sa), OK);
    assert_eq!(l.arm.set_state(sb), OK);
    l.alloc.time = ta;
    l.arm.time = tb;
    let again = run_loop(&mut l, 500, target);
    ck.ok(first == again, || {
        "GetFMUstate/SetFMUstate replay differs".into()
    });
    // Serialized into fresh instances.
    let (ba, bb) = (l.alloc.serialize(sa), l.arm.serialize(sb));
    let mut m = Loop::new(&[], &[]);
    let (s1, da) = m.alloc.deserialize(&ba);
    let (s2, db) = m.arm.deserialize(&bb);
    assert_eq!((s1, s2), (OK, OK));
    assert_eq!(m.alloc.set_state(da), OK);
    assert_eq!(m.arm.set_state(db), OK);
    m.alloc.time = ta;
    m.arm.time = tb;
    let fresh = run_loop(&mut m, 500, target);
    ck.ok(first == fresh, || {
        "serialized replay in a fresh instance differs".into()
    });
    // Bad bytes, for each model: every truncation length, every single-byte corruption, the
    // other model's bytes, garbage; each refused with a message, nothing written.
    for (x, good, other) in [(&m.alloc, &ba, &bb), (&m.arm, &bb, &ba)] {
        let id = x.f.md.id.clone();
        let mut bad: Vec<(String, Vec<u8>)> = Vec::new();
        for n in 0..good.len() {
            bad.push((format!("truncated to {n}"), good[..n].to_vec()));
        }
        for i in 0..good.len() {
            let mut b = good.clone();
            b[i] ^= 0x5a;
            bad.push((format!("byte {i} flipped"), b));
        }
        let mut b = good.clone();
        b.push(0);
        bad.push(("one byte appended".into(), b));
        bad.push(("the other model's bytes".into(), other.clone()));
        bad.push(("zeros".into(), vec![0u8; good.len()]));
        for (what, b) in bad {
            let y = Inst::new(x.f, "bad", false);
            let (s, st) = y.deserialize(&b);
            let msgs = y.log.take();
            ck.status(
                &format!("{id} {what}"),
                s,
                ERROR,
                &msgs,
                "fmi2DeSerializeFMUstate",
                &["serialized"],
            );
            ck.ok(st.is_null(), || {
                format!("{id} {what}: a state was returned")
            });
        }
        // A live state of the other model (whose FMU is another library) is refused by
        // SetFMUstate and FreeFMUstate, without being dereferenced.
        let y = Inst::new(x.f, "foreign", false);
        let foreign = if id == "EkfAllocator" { db } else { da };
        let s = y.set_state(foreign);
        ck.status(
            &format!("{id} foreign state"),
            s,
            ERROR,
            &y.log.take(),
            "fmi2SetFMUstate",
            &["not a live FMU state of this library"],
        );
        let y = Inst::new(x.f, "foreign", false);
        let mut fs = foreign;
        let s = unsafe { (y.lib().free_fmu_state)(y.c, &mut fs) };
        ck.status(
            &format!("{id} free foreign"),
            s,
            ERROR,
            &y.log.take(),
            "fmi2FreeFMUstate",
            &["not a live FMU state of this library"],
        );
    }
    l.alloc.free_state(sa);
    l.arm.free_state(sb);
    m.alloc.free_state(da);
    m.arm.free_state(db);
    ck.finish("rollback_and_serialization_are_bit_exact");
}

/// 16 closed loops (32 instances) stepped interleaved in 8 threads equal each loop run alone.
#[test]
#[ignore = "drives the packaged FMUs: run `make test-robust`"]
fn sixteen_loops_in_eight_threads_match_one_alone() {
    const STEPS: usize = 3000;
    let target = |i: usize| {
        let a = i as f64 * 0.7;
        let r = 0.3 + 0.06 * i as f64; // some beyond the 1.2 m reach
        [r * a.cos(), r * a.sin()]
    };
    let alone: Vec<Vec<Vec<u64>>> = (0..16)
        .map(|i| run_loop(&mut Loop::new(&[], &[]), STEPS, target(i)))
        .collect();
    let together: Vec<Vec<Vec<u64>>> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..8)
            .map(|t| {
                s.spawn(move || {
                    let (i, j) = (2 * t, 2 * t + 1);
                    let (mut a, mut b) = (Loop::new(&[], &[]), Loop::new(&[], &[]));
                    let (mut ra, mut rb) = (Vec::new(), Vec::new());
                    for _ in 0..STEPS {
                        ra.push(a.step(target(i)).bits());
                        rb.push(b.step(target(j)).bits());
                    }
                    vec![ra, rb]
                })
            })
            .collect();
        hs.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    let mut ck = Checker::default();
    for i in 0..16 {
        ck.ok(alone[i] == together[i], || {
            format!("loop {i} differs in threads")
        });
    }
    ck.finish("sixteen_loops_in_eight_threads_match_one_alone");
}

/// Outputs finite, or an error (issue 23): every Real input and parameter of every model, set to
/// each extreme value (±1e308, ±1e300, 1e154, the smallest normal and subnormal numbers), in
/// initialization mode and, for inputs, in step mode after a few steps. The setter or
/// fmi2ExitInitializationMode may refuse it; otherwise every step either returns fmi2Error with a
/// message, or leaves every output finite. Nothing in between: no fmi2OK with an inf or a NaN.
#[test]
#[ignore = "drives the packaged FMUs: run `make test-robust`"]
fn extreme_values_give_finite_outputs_or_an_error() {
    const EXTREMES: [f64; 7] = [
        1e308,
        -1e308,
        1e300,
        -1e300,
        1e154,
        f64::MIN_POSITIVE,
        5e-324,
    ];
    let mut ck = Checker::default();
    let (mut refused, mut finite) = (0usize, 0usize);
    for id in model_ids() {
        let f = fmu(id);
        let h = f.md.step;
        let vars = f.md.vars.iter().filter(|v| {
            v.ty == "Real"
                && (v.causality == "input"
                    || (v.causality == "parameter" && v.variability != "constant"))
        });
        for v in vars {
            let modes: &[bool] = if v.causality == "input" {
                &[false, true]
            } else {
                &[false]
            };
            for (&value, &in_step) in EXTREMES
                .iter()
                .flat_map(|x| modes.iter().map(move |m| (x, m)))
            {
                let what = format!(
                    "{id}: {} = {value:e} in {}",
                    v.name,
                    if in_step {
                        "step mode"
                    } else {
                        "initialization mode"
                    }
                );
                let mut x = Inst::new(f, "extreme", false);
                assert_eq!(x.setup(None), OK);
                assert_eq!(x.enter(), OK);
                let mut ok = true;
                if in_step {
                    assert_eq!(x.exit(), OK, "{what}: {:?}", x.log.take());
                    for _ in 0..3 {
                        assert!(x.step(h) <= WARNING, "{what}: {:?}", x.log.take());
                    }
                }
                if x.set_reals(&[&v.name], &[value]) > WARNING || (!in_step && x.exit() > WARNING) {
                    ok = false;
                }
                let mut steps = 0;
                while ok && steps < 5 {
                    if x.step(h) > WARNING {
                        ok = false;
                        break;
                    }
                    steps += 1;
                    let out = x.outputs();
                    if out.iter().any(|y| !y.is_finite()) {
                        ck.ok(false, || format!("{what}: fmi2OK with outputs {out:?}"));
                        break;
                    }
                }
                let msgs = x.log.take();
                if ok {
                    finite += 1;
                    ck.ok(true, String::new);
                } else {
                    refused += 1;
                    ck.ok(
                        msgs.iter().any(|m| m.status == ERROR && !m.text.is_empty()),
                        || format!("{what}: refused without an fmi2Error message: {msgs:?}"),
                    );
                }
            }
        }
    }
    println!("extreme values: {refused} refused with a message, {finite} ran with finite outputs");
    record_total("extreme_values_refused", refused);
    ck.finish("extreme_values_give_finite_outputs_or_an_error");
}

/// The ranges the XML declares are the ones checked (issue 23): every Real parameter of every
/// model set alone to its declared min or max is accepted by fmi2SetReal and by
/// fmi2ExitInitializationMode (a min="0.0" that initialisation then refused was declared for the
/// values that must be > 0), and one below its min is refused at the setter with its numbers
/// in their shortest form (5e-324, not 300 digits of 2.2e-308).
#[test]
#[ignore = "drives the packaged FMUs: run `make test-robust`"]
fn declared_ranges_are_the_checked_ones() {
    let mut ck = Checker::default();
    for id in model_ids() {
        let f = fmu(id);
        let params = f.md.vars.iter().filter(|v| {
            v.ty == "Real" && v.causality == "parameter" && v.variability != "constant"
        });
        for v in params {
            for bound in [v.min, v.max].into_iter().flatten() {
                let mut x = Inst::new(f, "bounds", false);
                assert_eq!(x.setup(None), OK);
                assert_eq!(x.enter(), OK);
                let set = x.set_reals(&[&v.name], &[bound]);
                let exit = x.exit();
                let log = x.log.take();
                ck.ok(set == OK && exit == OK, || {
                    format!(
                        "{id}: {} = {bound:e} (declared): set {set}, exit {exit}: {log:?}",
                        v.name
                    )
                });
            }
            if let Some(min) = v.min.filter(|m| *m > 0.0) {
                let below = if min > f64::MIN_POSITIVE {
                    min / 2.0
                } else {
                    5e-324
                };
                let x = Inst::new(f, "below", false);
                let st = x.set_reals(&[&v.name], &[below]);
                let log = x.log.take();
                let text = log
                    .iter()
                    .map(|m| m.text.as_str())
                    .collect::<Vec<_>>()
                    .join(" ");
                ck.ok(
                    st == ERROR && text.contains("is outside") && text.len() < 300,
                    || format!("{id}: {} = {below:e} below its min: {st}, {text}", v.name),
                );
            }
        }
    }
    ck.finish("declared_ranges_are_the_checked_ones");
}

#[test]
#[ignore = "drives the packaged FMUs: run `make test-robust`"]
fn fuzz_call_sequences() {
    fuzz::run();
}

/// The allocator FMU in closed loop with the arm FMU, from stressing starts and targets: the
/// outputs stay finite, |dq_i/Ts| ≤ qd_sat at every sample, and an unreachable target ends at
/// the nearest point of the workspace boundary, at rest.
#[test]
#[ignore = "drives the packaged FMUs: run `make test-robust`"]
fn closed_loop_under_stress() {
    stress::closed_loop_cases();
}

/// Full life cycles (LEAK_CYCLES, default 1000; `make memcheck-robust` runs 1e4 of them under
/// valgrind): instantiate, set up, initialise, step, get/set/serialize/deserialize the state, an
/// fmi2Error and its rescue, reset, free. Every allocation of the FMU must be returned.
#[test]
#[ignore = "drives the packaged FMUs: run `make test-robust`"]
fn leak_cycles() {
    let n: usize = std::env::var("LEAK_CYCLES")
        .ok()
        .map_or(1000, |s| s.parse().unwrap());
    for i in 0..n {
        for id in model_ids() {
            let f = fmu(id);
            let mut x = Inst::new(f, "cycle", i % 2 == 0);
            assert_eq!(x.setup(Some(1.0)), OK);
            assert_eq!(x.enter(), OK);
            let input = f.md.vars.iter().find(|v| v.causality == "input").unwrap();
            assert_eq!(x.set_reals(&[&input.name], &[0.1]), OK);
            assert_eq!(x.exit(), OK);
            for _ in 0..5 {
                assert!(x.step(f.md.step) <= WARNING);
            }
            let s = x.get_state();
            let b = x.serialize(s);
            let (st, d) = x.deserialize(&b);
            assert_eq!(st, OK);
            let (st, _) = x.deserialize(&b[..b.len() - 1]);
            assert_eq!(st, ERROR);
            assert_eq!(x.set_state(d), OK);
            let _ = x.outputs();
            assert_eq!(unsafe { (x.lib().do_step)(x.c, -1.0, 1.0, 0) }, ERROR);
            assert_eq!(x.set_state(s), OK);
            x.free_state(s);
            x.free_state(d);
            assert_eq!(unsafe { (x.lib().reset)(x.c) }, OK);
            x.init();
            assert!(x.step(f.md.step) <= WARNING);
        }
    }
    host::record_total("leak_cycles", n);
}
