//! In-process tests of the FMI 3.0 layer through its C-ABI exports (`export_fmi3!` invoked here,
//! over the shipped allocator and arm and a model that fails on demand), with a logger that
//! records. The allowed-calls table below is written from the FMI 3.0 standard (§4.2, the
//! Co-Simulation state machine without event mode), not from [`crate::api::mask`]: every
//! function is called in every state and must succeed exactly where the table allows it.

use crate::api::{self, Phase};
use crate::types::*;
use eka_fmi2::{ModelEntry, ModelInfo};
use std::ffi::{CStr, CString, c_void};
use std::ptr::{null, null_mut};
use std::sync::Mutex;

use fmi3Status::*;

// A model that fails on demand (x = 13 panics in do_step, x = 7 fails it), whose constructor
// panics while `PANIC_ON_CREATE` is set (for the fatal state, through fmi3Reset).
use eka_fmi2::testing::{FAULTY, PANIC_ON_CREATE};

crate::export_fmi3!(&[
    &eka_models::ekf_allocator::ENTRY,
    &eka_models::planar_arm::ENTRY,
    &FAULTY,
]);
use fmi3_exports::*;

// ------------------------------------------------------------------------------------------------
// A recording logger and instances.

#[derive(Default)]
struct Log(Mutex<Vec<(fmi3Status, String, String)>>);

impl Log {
    fn text(&self) -> String {
        let v = self.0.lock().unwrap();
        v.iter()
            .map(|(s, c, m)| format!("{s:?} {c} {m}\n"))
            .collect()
    }
}

unsafe extern "C" fn record(
    env: fmi3InstanceEnvironment,
    status: fmi3Status,
    category: fmi3String,
    message: fmi3String,
) {
    let log = unsafe { &*(env as *const Log) };
    let s = |p: fmi3String| unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned();
    log.0
        .lock()
        .unwrap()
        .push((status, s(category), s(message)));
}

fn token(entry: &'static ModelEntry) -> CString {
    CString::new(api::compiled(entry).token.clone()).unwrap()
}

/// One instance with its own log; freed on drop.
struct Inst {
    c: fmi3Instance,
    log: Box<Log>,
    info: &'static ModelInfo,
}

impl Drop for Inst {
    fn drop(&mut self) {
        unsafe { fmi3FreeInstance(self.c) };
    }
}

/// fmi3InstantiateCoSimulation of `entry`, named `name`, logging to `log`.
fn instantiate(entry: &'static ModelEntry, name: &CStr, log: &Log) -> fmi3Instance {
    let (tok, env) = (token(entry), log as *const Log as *mut c_void);
    unsafe {
        fmi3InstantiateCoSimulation(
            name.as_ptr(),
            tok.as_ptr(),
            null(),
            false,
            false,
            false,
            false,
            null(),
            0,
            env,
            Some(record),
            None,
        )
    }
}

fn new(entry: &'static ModelEntry) -> Inst {
    let log = Box::<Log>::default();
    let c = instantiate(entry, c"test", &log);
    assert!(!c.is_null(), "instantiation failed: {}", log.text());
    Inst {
        c,
        log,
        info: entry.info(),
    }
}

fn alloc() -> Inst {
    new(&eka_models::ekf_allocator::ENTRY)
}

fn phase(i: &Inst) -> Phase {
    unsafe { &*(i.c as *const api::Instance) }.phase()
}

/// The FMI 3.0 value reference of a variable (an array's: its first element's).
fn vr(i: &Inst, name: &str) -> u32 {
    let first = format!("{name}[1]");
    (i.info.variables.iter())
        .find(|v| v.name == name || v.name == first)
        .unwrap_or_else(|| panic!("no variable {name}"))
        .value_reference
}

fn get_f64(i: &Inst, vrs: &[u32], n: usize) -> (fmi3Status, Vec<f64>) {
    let mut out = vec![f64::NAN; n];
    let s = unsafe { fmi3GetFloat64(i.c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr(), n) };
    (s, out)
}

fn set_f64(i: &Inst, vrs: &[u32], values: &[f64]) -> fmi3Status {
    unsafe { fmi3SetFloat64(i.c, vrs.as_ptr(), vrs.len(), values.as_ptr(), values.len()) }
}

fn enter_init(i: &Inst, stop: Option<f64>) -> fmi3Status {
    unsafe {
        fmi3EnterInitializationMode(i.c, false, 0.0, 0.0, stop.is_some(), stop.unwrap_or(0.0))
    }
}

struct StepOut {
    status: fmi3Status,
    event: bool,
    terminate: bool,
    early: bool,
    last: f64,
}

fn step(i: &Inst, t: f64, h: f64) -> StepOut {
    let (mut e, mut term, mut early, mut last) = (true, true, true, f64::NAN);
    let status = unsafe { fmi3DoStep(i.c, t, h, true, &mut e, &mut term, &mut early, &mut last) };
    StepOut {
        status,
        event: e,
        terminate: term,
        early,
        last,
    }
}

// The states a test can drive an instance into (fatal has its own test).
use crate::machine::{S, S::*, STATES, draw, next_state};

fn drive(s: S) -> Inst {
    drive_model(&eka_models::ekf_allocator::ENTRY, s)
}

fn drive_model(entry: &'static ModelEntry, s: S) -> Inst {
    let i = new(entry);
    match s {
        Inst => {}
        Init => assert_eq!(enter_init(&i, None), fmi3OK),
        Step | Term => {
            assert_eq!(enter_init(&i, None), fmi3OK);
            assert_eq!(unsafe { fmi3ExitInitializationMode(i.c) }, fmi3OK);
            assert_eq!(step(&i, 0.0, 1e-3).status, fmi3OK);
            if s == Term {
                assert_eq!(unsafe { fmi3Terminate(i.c) }, fmi3OK);
            }
        }
        Err => assert_eq!(unsafe { fmi3ExitInitializationMode(i.c) }, fmi3Error),
    }
    let expect = match s {
        Inst => Phase::Instantiated,
        Init => Phase::InitializationMode,
        Step => Phase::StepMode,
        Term => Phase::Terminated,
        Err => Phase::Error,
    };
    assert_eq!(phase(&i), expect);
    i
}

// ------------------------------------------------------------------------------------------------
// The allowed-calls table.

type Probe = fn(&Inst) -> fmi3Status;

/// Every function of the FMI 3.0 API that takes an instance, called with valid arguments, and
/// the states in which the FMI 3.0 standard allows it for a Co-Simulation FMU without event mode
/// (hasEventMode = false, so Event Mode is never entered and what is allowed only there is
/// allowed nowhere), no clocks, no structural parameters, no derivatives. The probes use a
/// variable the state allows: `q` is an input (settable in Instantiated, InitializationMode and
/// StepMode), `method` and `clamp_state` are fixed parameters (settable before StepMode only).
fn table() -> Vec<(&'static str, &'static [S], Probe)> {
    const ALL: &[S] = &[Inst, Init, Step, Term, Err];
    const GET: &[S] = &[Init, Step, Term, Err];
    const SET_INPUT: &[S] = &[Inst, Init, Step];
    const SET_FIXED: &[S] = &[Inst, Init];
    const NONE: &[S] = &[];
    let mut t: Vec<(&'static str, &'static [S], Probe)> = vec![
        ("fmi3SetDebugLogging", ALL, |i| unsafe {
            fmi3SetDebugLogging(i.c, true, 0, null())
        }),
        ("fmi3EnterInitializationMode", &[Inst], |i| {
            enter_init(i, None)
        }),
        ("fmi3ExitInitializationMode", &[Init], |i| unsafe {
            fmi3ExitInitializationMode(i.c)
        }),
        ("fmi3EnterEventMode", NONE, |i| unsafe {
            fmi3EnterEventMode(i.c)
        }),
        ("fmi3Terminate", &[Step], |i| unsafe { fmi3Terminate(i.c) }),
        ("fmi3Reset", ALL, |i| unsafe { fmi3Reset(i.c) }),
        ("fmi3GetFloat64", GET, |i| get_f64(i, &[vr(i, "q")], 3).0),
        ("fmi3SetFloat64", SET_INPUT, |i| {
            set_f64(i, &[vr(i, "q")], &[0.1, 0.2, 0.3])
        }),
        ("fmi3GetInt64", GET, |i| {
            let mut x = 0i64;
            unsafe { fmi3GetInt64(i.c, &vr(i, "method"), 1, &mut x, 1) }
        }),
        ("fmi3SetInt64", SET_FIXED, |i| unsafe {
            fmi3SetInt64(i.c, &vr(i, "method"), 1, &1i64, 1)
        }),
        ("fmi3GetBoolean", GET, |i| {
            let mut x = false;
            unsafe { fmi3GetBoolean(i.c, &vr(i, "clamp_state"), 1, &mut x, 1) }
        }),
        ("fmi3SetBoolean", SET_FIXED, |i| unsafe {
            fmi3SetBoolean(i.c, &vr(i, "clamp_state"), 1, &true, 1)
        }),
        // No variable of these types: with no value reference the call is legal and empty.
        ("fmi3GetFloat32", GET, |i| unsafe {
            fmi3GetFloat32(i.c, null(), 0, null_mut(), 0)
        }),
        ("fmi3SetUInt64", SET_INPUT, |i| unsafe {
            fmi3SetUInt64(i.c, null(), 0, null(), 0)
        }),
        ("fmi3GetString", GET, |i| unsafe {
            fmi3GetString(i.c, null(), 0, null_mut(), 0)
        }),
        ("fmi3SetBinary", SET_INPUT, |i| unsafe {
            fmi3SetBinary(i.c, null(), 0, null(), null(), 0)
        }),
        // Clocks: Event Mode only.
        ("fmi3GetClock", NONE, |i| unsafe {
            fmi3GetClock(i.c, null(), 0, null_mut())
        }),
        ("fmi3SetClock", NONE, |i| unsafe {
            fmi3SetClock(i.c, null(), 0, null())
        }),
        ("fmi3GetFMUState+Free", ALL, |i| unsafe {
            let mut s = null_mut();
            let a = fmi3GetFMUState(i.c, &mut s);
            let b = fmi3FreeFMUState(i.c, &mut s);
            a.max(b)
        }),
        (
            "fmi3SerializedFMUStateSize+Serialize+Deserialize",
            ALL,
            |i| unsafe {
                let mut s = null_mut();
                let mut status = fmi3GetFMUState(i.c, &mut s);
                let mut n = 0usize;
                status = status.max(fmi3SerializedFMUStateSize(i.c, s, &mut n));
                let mut bytes = vec![0u8; n];
                status = status.max(fmi3SerializeFMUState(i.c, s, bytes.as_mut_ptr(), n));
                let mut back = null_mut();
                status = status.max(fmi3DeserializeFMUState(i.c, bytes.as_ptr(), n, &mut back));
                status = status.max(fmi3SetFMUState(i.c, back));
                fmi3FreeFMUState(i.c, &mut back);
                fmi3FreeFMUState(i.c, &mut s);
                status
            },
        ),
        ("fmi3EnterStepMode", NONE, |i| unsafe {
            fmi3EnterStepMode(i.c)
        }),
        ("fmi3DoStep", &[Step], |i| {
            let t = unsafe { &*(i.c as *const api::Instance) }.time();
            step(i, t, 1e-3).status
        }),
    ];
    // Not supported by this FMU in any state (the capability flags say so).
    let unsupported: Vec<(&'static str, Probe)> = vec![
        ("fmi3GetNumberOfVariableDependencies", |i| unsafe {
            fmi3GetNumberOfVariableDependencies(i.c, 0, &mut 0)
        }),
        ("fmi3GetDirectionalDerivative", |i| unsafe {
            fmi3GetDirectionalDerivative(i.c, null(), 0, null(), 0, null(), 0, null_mut(), 0)
        }),
        ("fmi3GetAdjointDerivative", |i| unsafe {
            fmi3GetAdjointDerivative(i.c, null(), 0, null(), 0, null(), 0, null_mut(), 0)
        }),
        ("fmi3EnterConfigurationMode", |i| unsafe {
            fmi3EnterConfigurationMode(i.c)
        }),
        ("fmi3ExitConfigurationMode", |i| unsafe {
            fmi3ExitConfigurationMode(i.c)
        }),
        ("fmi3GetIntervalDecimal", |i| unsafe {
            fmi3GetIntervalDecimal(i.c, null(), 0, null_mut(), null_mut())
        }),
        ("fmi3SetShiftFraction", |i| unsafe {
            fmi3SetShiftFraction(i.c, null(), 0, null(), null())
        }),
        ("fmi3EvaluateDiscreteStates", |i| unsafe {
            fmi3EvaluateDiscreteStates(i.c)
        }),
        ("fmi3UpdateDiscreteStates", |i| unsafe {
            let mut b = [false; 5];
            let mut t = 0.0;
            let [a, c, d, e, f] = &mut b;
            fmi3UpdateDiscreteStates(i.c, a, c, d, e, f, &mut t)
        }),
        ("fmi3EnterContinuousTimeMode", |i| unsafe {
            fmi3EnterContinuousTimeMode(i.c)
        }),
        ("fmi3SetTime", |i| unsafe { fmi3SetTime(i.c, 0.0) }),
        ("fmi3GetNumberOfContinuousStates", |i| unsafe {
            fmi3GetNumberOfContinuousStates(i.c, &mut 0)
        }),
        ("fmi3GetEventIndicators", |i| unsafe {
            fmi3GetEventIndicators(i.c, null_mut(), 0)
        }),
        ("fmi3GetOutputDerivatives", |i| unsafe {
            fmi3GetOutputDerivatives(i.c, null(), 0, null(), null_mut(), 0)
        }),
        ("fmi3ActivateModelPartition", |i| unsafe {
            fmi3ActivateModelPartition(i.c, 0, 0.0)
        }),
    ];
    for (name, probe) in unsupported {
        t.push((name, NONE, probe));
    }
    t
}

/// One probe's outcome in state `s`: success where `allowed` has `s`; else fmi3Error, the error
/// state, and the function named in the log.
fn check_probe<St: PartialEq + std::fmt::Debug>(
    name: &str,
    s: St,
    allowed: &[St],
    status: fmi3Status,
    i: &Inst,
) {
    let log = i.log.text();
    if allowed.contains(&s) {
        assert!(
            status <= fmi3Warning,
            "{name} in {s:?}: {status:?}, the standard allows it\n{log}"
        );
    } else {
        assert_eq!(status, fmi3Error, "{name} in {s:?} must be refused");
        assert_eq!(phase(i), Phase::Error, "{name} in {s:?}: the error state");
        let func = name.split('+').next().unwrap();
        assert!(log.contains(func), "{name} in {s:?}: logged\n{log}");
    }
}

#[test]
fn every_function_in_every_state_follows_the_standards_table() {
    let mut checked = 0;
    for (name, allowed, probe) in table() {
        for s in STATES {
            let i = drive(s);
            check_probe(name, s, allowed, probe(&i), &i);
            checked += 1;
        }
    }
    assert_eq!(checked, 37 * STATES.len());
}

/// After an fmi3Error only fmi3Reset (or fmi3SetFMUState, or fmi3FreeInstance) recovers;
/// fmi3Reset brings back Instantiated with the start values.
#[test]
fn reset_recovers_from_the_error_state_with_the_start_values() {
    let i = drive(Err);
    assert_eq!(set_f64(&i, &[vr(&i, "q")], &[1.0, 2.0, 3.0]), fmi3Error);
    assert_eq!(unsafe { fmi3Reset(i.c) }, fmi3OK);
    assert_eq!(phase(&i), Phase::Instantiated);
    assert_eq!(set_f64(&i, &[vr(&i, "q")], &[1.0, 2.0, 3.0]), fmi3OK);
    assert_eq!(unsafe { fmi3Reset(i.c) }, fmi3OK);
    assert_eq!(enter_init(&i, None), fmi3OK);
    assert_eq!(get_f64(&i, &[vr(&i, "q")], 3), (fmi3OK, vec![0.0; 3]));
}

/// A model's warning is an fmi3Warning, logged under logStatusWarning (the category a status
/// maps to, eka-fmi-sys's `LogStatus`), and the step is taken.
#[test]
fn model_warnings_give_fmi3_warning_under_their_category() {
    let i = new(&FAULTY);
    assert_eq!(unsafe { fmi3SetDebugLogging(i.c, true, 0, null()) }, fmi3OK);
    assert_eq!(enter_init(&i, None), fmi3OK);
    assert_eq!(unsafe { fmi3ExitInitializationMode(i.c) }, fmi3OK);
    assert_eq!(set_f64(&i, &[0], &[5.0]), fmi3OK);
    let s = step(&i, 0.0, 0.1);
    assert_eq!((s.status, s.last), (fmi3Warning, 0.1));
    let log = i.log.0.lock().unwrap();
    assert!(
        log.iter().any(|(s, c, m)| *s == fmi3Warning
            && c == "logStatusWarning"
            && m.contains("five is a warning")),
        "{log:?}"
    );
}

/// A panic in the model is an fmi3Error, logged, never an unwind into the host; a panic while
/// recovering (a broken constructor in fmi3Reset) is fmi3Fatal, after which only
/// fmi3FreeInstance works.
#[test]
fn panics_are_errors_and_a_panic_while_recovering_is_fatal() {
    let i = new(&FAULTY);
    assert_eq!(enter_init(&i, None), fmi3OK);
    assert_eq!(unsafe { fmi3ExitInitializationMode(i.c) }, fmi3OK);
    assert_eq!(set_f64(&i, &[0], &[13.0]), fmi3OK);
    let s = step(&i, 0.0, 0.1);
    assert_eq!(s.status, fmi3Error);
    assert_eq!(s.last, 0.0, "lastSuccessfulTime stays at the step's start");
    assert!(
        i.log.text().contains("panic caught): thirteen"),
        "{}",
        i.log.text()
    );
    assert_eq!(phase(&i), Phase::Error);
    assert_eq!(unsafe { fmi3Reset(i.c) }, fmi3OK);
    assert_eq!(enter_init(&i, None), fmi3OK);
    assert_eq!(unsafe { fmi3ExitInitializationMode(i.c) }, fmi3OK);
    assert_eq!(set_f64(&i, &[0], &[7.0]), fmi3OK);
    assert_eq!(step(&i, 0.0, 0.1).status, fmi3Error);
    assert!(i.log.text().contains("seven is not allowed"));

    PANIC_ON_CREATE.set(true);
    let r = unsafe { fmi3Reset(i.c) };
    PANIC_ON_CREATE.set(false);
    assert_eq!(r, fmi3Fatal);
    assert_eq!(phase(&i), Phase::Fatal);
    assert_eq!(get_f64(&i, &[0], 1).0, fmi3Error);
    for (name, _, probe) in table() {
        if ["Float64", "Int64", "Boolean"]
            .iter()
            .any(|t| name.ends_with(t))
        {
            continue; // probes of the allocator's variables; Faulty's got above
        }
        assert_eq!(probe(&i), fmi3Error, "{name} in the fatal state");
        assert_eq!(phase(&i), Phase::Fatal, "{name}: fatal stays fatal");
    }

    // A panic while instantiating: NULL, and the host told with the instance name.
    let log = Log::default();
    PANIC_ON_CREATE.set(true);
    let c = instantiate(&FAULTY, c"faulty", &log);
    PANIC_ON_CREATE.set(false);
    assert!(c.is_null());
    let want = "faulty: fmi3InstantiateCoSimulation: internal error (panic caught): construction";
    assert!(log.text().contains(want), "{}", log.text());
}

// ------------------------------------------------------------------------------------------------
// Instantiation and arguments.

#[test]
fn instantiation_refuses_what_this_fmu_is_not() {
    let log = Box::<Log>::default();
    let env = &*log as *const Log as *mut c_void;
    let tok = token(&eka_models::ekf_allocator::ENTRY);
    let inst = |name: *const i8, tok: *const i8, event: bool, n_req: usize| unsafe {
        fmi3InstantiateCoSimulation(
            name,
            tok,
            null(),
            false,
            false,
            event,
            true,
            [1u32].as_ptr(),
            n_req,
            env,
            Some(record),
            None,
        )
    };
    assert!(inst(c"a".as_ptr(), c"{not the token}".as_ptr(), false, 0).is_null());
    assert!(inst(null(), tok.as_ptr(), false, 0).is_null());
    assert!(inst(c"".as_ptr(), tok.as_ptr(), false, 0).is_null());
    assert!(inst(c"a".as_ptr(), tok.as_ptr(), true, 0).is_null());
    assert!(inst(c"a".as_ptr(), tok.as_ptr(), false, 1).is_null());
    // the FMI 2.0 GUID of the same model is not its FMI 3.0 token
    let guid = CString::new(eka_models::ekf_allocator::ENTRY.guid()).unwrap();
    assert!(inst(c"a".as_ptr(), guid.as_ptr(), false, 0).is_null());
    let me = unsafe {
        fmi3InstantiateModelExchange(
            c"a".as_ptr(),
            tok.as_ptr(),
            null(),
            false,
            false,
            env,
            Some(record),
        )
    };
    assert!(me.is_null());
    let text = log.text();
    for needle in [
        "matches no model of this binary",
        "instanceName is NULL",
        "instanceName is empty",
        "eventModeUsed = true",
        "providesIntermediateUpdate",
        "Co-Simulation only",
    ] {
        assert!(text.contains(needle), "{needle} not in\n{text}");
    }
    // NULL instances: fmi3Error, nothing else happens
    assert_eq!(
        unsafe {
            fmi3DoStep(
                null_mut(),
                0.0,
                1.0,
                true,
                &mut false,
                &mut false,
                &mut false,
                &mut 0.0,
            )
        },
        fmi3Error
    );
    unsafe { fmi3FreeInstance(null_mut()) };
    let v = unsafe { CStr::from_ptr(fmi3GetVersion()) };
    assert_eq!(v.to_str(), Ok("3.0"));
}

#[test]
fn get_and_set_check_value_references_types_counts_and_values() {
    let i = alloc();
    let q = vr(&i, "q");
    let ts = vr(&i, "Ts");
    // an element of an array has no value reference of its own
    assert_eq!(set_f64(&i, &[q + 1], &[0.0]), fmi3Error);
    assert!(i.log.text().contains("first element only"));
    unsafe { fmi3Reset(i.c) };
    // nValues must be the sum of the sizes, neither fewer nor more
    assert_eq!(set_f64(&i, &[q], &[0.0, 0.0]), fmi3Error);
    unsafe { fmi3Reset(i.c) };
    assert_eq!(set_f64(&i, &[ts], &[2e-3, 0.0]), fmi3Error);
    assert!(
        i.log
            .text()
            .contains("nValues = 2, but the 1 value references hold 1 values")
    );
    unsafe { fmi3Reset(i.c) };
    // the wrong type
    assert_eq!(
        unsafe { fmi3SetInt32(i.c, &q, 1, [1, 2, 3].as_ptr(), 3) },
        fmi3Error
    );
    assert!(i.log.text().contains("is a Float64 variable, not Int32"));
    unsafe { fmi3Reset(i.c) };
    // out of range (Ts > 0), non-finite, and atomic: nothing of a refused call is set
    assert_eq!(set_f64(&i, &[q, ts], &[1.0, 2.0, 3.0, 0.0]), fmi3Error);
    unsafe { fmi3Reset(i.c) };
    assert_eq!(set_f64(&i, &[q], &[1.0, f64::NAN, 3.0]), fmi3Error);
    unsafe { fmi3Reset(i.c) };
    // an enumeration value that is no item, a Boolean byte that is neither 0 nor 1
    let m = vr(&i, "method");
    assert_eq!(unsafe { fmi3SetInt64(i.c, &m, 1, &99, 1) }, fmi3Error);
    unsafe { fmi3Reset(i.c) };
    let k = vr(&i, "clamp_state");
    let two = 2u8;
    assert_eq!(
        unsafe { fmi3SetBoolean(i.c, &k, 1, &two as *const u8 as *const bool, 1) },
        fmi3Error
    );
    unsafe { fmi3Reset(i.c) };
    // NULL arrays with a count
    assert_eq!(
        unsafe { fmi3SetFloat64(i.c, null(), 1, [0.0].as_ptr(), 1) },
        fmi3Error
    );
    unsafe { fmi3Reset(i.c) };
    // what was refused changed nothing: the start values
    assert_eq!(enter_init(&i, None), fmi3OK);
    assert_eq!(
        get_f64(&i, &[q, ts], 4),
        (fmi3OK, vec![0.0, 0.0, 0.0, 1e-3])
    );
    let mut x = 0i64;
    assert_eq!(unsafe { fmi3GetInt64(i.c, &m, 1, &mut x, 1) }, fmi3OK);
    assert_eq!(x, 0);
    // a fixed parameter cannot be set in Step Mode, an input can
    assert_eq!(unsafe { fmi3ExitInitializationMode(i.c) }, fmi3OK);
    assert_eq!(set_f64(&i, &[q], &[0.1, 0.2, 0.3]), fmi3OK);
    assert_eq!(set_f64(&i, &[ts], &[2e-3]), fmi3Error);
    assert!(i.log.text().contains("cannot be set in state StepMode"));
}

/// fmi3GetBinary and fmi3SetBinary refuse valueSizes NULL where there are values to size; with
/// sizes, the look-up refuses any value reference (the models have no Binary variables).
#[test]
fn binary_calls_need_value_sizes() {
    let i = alloc();
    let q = vr(&i, "q");
    assert_eq!(enter_init(&i, None), fmi3OK);
    let (mut out, mut size) = ([null(); 1], 0usize);
    let (out, size) = (out.as_mut_ptr(), &mut size as *mut usize);
    let calls: [(&str, &dyn Fn() -> fmi3Status); 3] = [
        (
            "fmi3GetBinary: valueSizes is NULL but nValues = 1",
            &|| unsafe { fmi3GetBinary(i.c, &q, 1, null_mut(), out, 1) },
        ),
        (
            "fmi3SetBinary: valueSizes is NULL but nValues = 1",
            &|| unsafe { fmi3SetBinary(i.c, &q, 1, null(), out, 1) },
        ),
        ("is a Float64 variable, not Binary", &|| unsafe {
            fmi3GetBinary(i.c, &q, 1, size, out, 1)
        }),
    ];
    for (said, call) in calls {
        assert_eq!(call(), fmi3Error, "{said}");
        assert!(i.log.text().contains(said), "{said}: {}", i.log.text());
        unsafe { fmi3Reset(i.c) };
        assert_eq!(enter_init(&i, None), fmi3OK);
    }
    // no values, nothing to size: valueSizes may be NULL
    let none = unsafe { fmi3GetBinary(i.c, null(), 0, null_mut(), null_mut(), 0) };
    assert_eq!(none, fmi3OK);
    let none = unsafe { fmi3SetBinary(i.c, null(), 0, null(), null(), 0) };
    assert_eq!(none, fmi3OK);
}

/// Every variable of both models, set in every state that allows sets to values at and past
/// the edges of its range: accepted exactly when the standard's table lets it be set then and
/// every value passes its element's check (what the fast path of the engine's `Lookup` must
/// agree with, for scalars and arrays, Float64, Int32, Int64 and Boolean).
#[test]
fn a_set_is_accepted_exactly_when_its_variable_and_values_pass_the_full_checks() {
    use crate::api::Value;
    use crate::table::Ty;
    use eka_fmi2::{Kind, SetWhen, Variable};
    fn edges(lo: Option<f64>, hi: Option<f64>, start: f64) -> Vec<f64> {
        let mut xs = vec![start, f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
        for x in lo.into_iter().chain(hi) {
            xs.extend([x, x.next_down(), x.next_up(), x - 1.0, x + 1.0]);
        }
        xs
    }
    fn candidates(v: &Variable) -> Vec<f64> {
        match v.kind {
            Kind::Real {
                min, max, start, ..
            } => edges(min, max, start.unwrap_or(0.0)),
            Kind::Integer {
                min, max, start, ..
            } => {
                let xs = edges(
                    min.map(f64::from),
                    max.map(f64::from),
                    start.unwrap_or(0) as f64,
                );
                let ints = xs.into_iter().filter(|x| x.is_finite() && x.fract() == 0.0);
                ints.chain([99.0, -1.0, f64::from(i32::MAX)]).collect()
            }
            Kind::Boolean { .. } => vec![0.0, 1.0, 2.0, 255.0],
        }
    }
    /// Sets `x` to every element of variable `name` (vr) with `set`; the status and whether
    /// the full checks accept it.
    fn probe<T: Value>(
        entry: &'static ModelEntry,
        s: S,
        var: &crate::table::Var,
        x: T,
        set: unsafe extern "C" fn(fmi3Instance, *const u32, usize, *const T, usize) -> fmi3Status,
    ) {
        let i = drive_model(entry, s);
        let when = match s {
            Inst => SetWhen::Instantiated,
            Init => SetWhen::Initialization,
            _ => SetWhen::Stepping,
        };
        let values = vec![x; var.len as usize];
        let ok = var
            .elements
            .iter()
            .all(|e| when.allows(e) && T::check(e, x).is_ok());
        let st = unsafe { set(i.c, &var.vr, 1, values.as_ptr(), values.len()) };
        let expect = if ok { fmi3OK } else { fmi3Error };
        assert_eq!(st, expect, "{} in {s:?}: {}", var.name, i.log.text());
    }
    unsafe extern "C" fn set_bool(
        c: fmi3Instance,
        vr: *const u32,
        nvr: usize,
        x: *const u8,
        n: usize,
    ) -> fmi3Status {
        // fmi3Boolean is a byte: the layer checks it is 0 or 1 before reading it as bool.
        unsafe { fmi3SetBoolean(c, vr, nvr, x as *const bool, n) }
    }
    let mut probes = 0;
    for entry in [
        &eka_models::ekf_allocator::ENTRY,
        &eka_models::planar_arm::ENTRY,
    ] {
        for var in &api::compiled(entry).table.vars {
            let Some(head) = var.head() else { continue };
            for s in [Inst, Init, Step] {
                for x in candidates(head) {
                    match var.ty() {
                        Ty::Float64 => probe(entry, s, var, x, fmi3SetFloat64),
                        Ty::Int32 => probe(entry, s, var, x as i32, fmi3SetInt32),
                        Ty::Int64 => probe(entry, s, var, x as i64, fmi3SetInt64),
                        Ty::Boolean => probe(entry, s, var, x as u8, set_bool),
                        other => panic!("{}: a {other:?} variable", var.name),
                    }
                    probes += 1;
                }
            }
        }
    }
    assert!(probes > 500, "{probes} probes");
}

#[test]
fn time_is_the_independent_variable() {
    let i = alloc();
    let time = api::compiled(&eka_models::ekf_allocator::ENTRY)
        .table
        .time_vr;
    assert_eq!(
        unsafe { fmi3EnterInitializationMode(i.c, false, 0.0, 2.5, false, 0.0) },
        fmi3OK
    );
    assert_eq!(get_f64(&i, &[time], 1), (fmi3OK, vec![2.5]));
    assert_eq!(unsafe { fmi3ExitInitializationMode(i.c) }, fmi3OK);
    assert_eq!(step(&i, 2.5, 0.5).status, fmi3OK);
    assert_eq!(get_f64(&i, &[time], 1), (fmi3OK, vec![3.0]));
    // between arrays and scalars, in place, the others' values where they are read alone
    let (q, ts) = (vr(&i, "q"), vr(&i, "Ts"));
    let (s, all) = get_f64(&i, &[q, time, ts, time], 6);
    assert_eq!(s, fmi3OK);
    assert_eq!(all[..3], get_f64(&i, &[q], 3).1[..]);
    assert_eq!(all[3..], [3.0, get_f64(&i, &[ts], 1).1[0], 3.0]);
    // a Float64: refused to the getters of other types (whose values it would not fit)
    let mut x = 0i32;
    assert_eq!(unsafe { fmi3GetInt32(i.c, &time, 1, &mut x, 1) }, fmi3Error);
    assert!(i.log.text().contains("is a Float64 variable, not Int32"));
    unsafe { fmi3Reset(i.c) };
    assert_eq!(enter_init(&i, None), fmi3OK);
    assert_eq!(set_f64(&i, &[time], &[0.0]), fmi3Error);
    assert!(i.log.text().contains("independent variable"));
}

#[test]
fn do_step_reports_its_outputs_and_checks_its_arguments() {
    let i = alloc();
    assert_eq!(enter_init(&i, Some(1.0)), fmi3OK);
    assert_eq!(unsafe { fmi3ExitInitializationMode(i.c) }, fmi3OK);
    let s = step(&i, 0.0, 0.25);
    assert_eq!(s.status, fmi3OK);
    assert!(!s.event && !s.terminate && !s.early);
    assert_eq!(s.last, 0.25);
    for (t, h, what) in [
        (0.5, 0.25, "is not the current time"),
        (0.25, 0.0, "must be finite and > 0"),
        (0.25, f64::INFINITY, "must be finite and > 0"),
        (0.25, 1.0, "goes past the stop time"),
    ] {
        let s = step(&i, t, h);
        assert_eq!(s.status, fmi3Error, "{what}");
        assert_eq!(
            s.last, 0.25,
            "{what}: lastSuccessfulTime is the current time"
        );
        assert!(i.log.text().contains(what), "{what}");
        // back to where the error happened
        unsafe { fmi3Reset(i.c) };
        assert_eq!(enter_init(&i, Some(1.0)), fmi3OK);
        assert_eq!(unsafe { fmi3ExitInitializationMode(i.c) }, fmi3OK);
        assert_eq!(step(&i, 0.0, 0.25).status, fmi3OK);
    }
    let mut b = false;
    let st = unsafe { fmi3DoStep(i.c, 0.25, 0.25, true, null_mut(), &mut b, &mut b, &mut 0.0) };
    assert_eq!(st, fmi3Error);
    assert!(i.log.text().contains("eventHandlingNeeded is NULL"));
}

#[test]
fn debug_logging_selects_categories_and_refuses_unknown_ones() {
    let i = alloc();
    let calls = c"logCalls";
    assert_eq!(
        unsafe { fmi3SetDebugLogging(i.c, true, 1, &calls.as_ptr()) },
        fmi3OK
    );
    assert_eq!(enter_init(&i, None), fmi3OK);
    assert!(
        i.log
            .text()
            .contains("logCalls test: fmi3EnterInitializationMode: fmi3OK"),
        "{}",
        i.log.text()
    );
    let bad = c"logEverything";
    assert_eq!(
        unsafe { fmi3SetDebugLogging(i.c, true, 1, &bad.as_ptr()) },
        fmi3Error
    );
    assert!(
        i.log
            .text()
            .contains("\"logEverything\" is not a log category")
    );
}

// ------------------------------------------------------------------------------------------------
// FMU states.

/// Runs `n` steps of the allocator with inputs that change every step; the outputs, bitwise.
fn run_steps(i: &Inst, t0: f64, n: usize) -> Vec<u64> {
    let (q, tau) = (vr(i, "q"), vr(i, "tau"));
    let yref = vr(i, "y_ref");
    let mut out = Vec::new();
    for k in 0..n {
        let t = t0 + k as f64 * 1e-3;
        let x = (t * 7.0).sin();
        assert_eq!(
            set_f64(i, &[q, yref], &[x, 3.0 + x, 3.0 - x, -1.0, 0.1]),
            fmi3OK
        );
        assert_eq!(step(i, t, 1e-3).status, fmi3OK);
        out.extend(get_f64(i, &[tau], 3).1.iter().map(|v| v.to_bits()));
    }
    out
}

#[test]
fn fmu_states_roll_back_and_serialize_bit_for_bit() {
    let i = alloc();
    assert_eq!(enter_init(&i, None), fmi3OK);
    assert_eq!(unsafe { fmi3ExitInitializationMode(i.c) }, fmi3OK);
    run_steps(&i, 0.0, 20);
    let mut s = null_mut();
    assert_eq!(unsafe { fmi3GetFMUState(i.c, &mut s) }, fmi3OK);
    let mut n = 0;
    assert_eq!(
        unsafe { fmi3SerializedFMUStateSize(i.c, s, &mut n) },
        fmi3OK
    );
    let mut bytes = vec![0u8; n];
    assert_eq!(
        unsafe { fmi3SerializeFMUState(i.c, s, bytes.as_mut_ptr(), n) },
        fmi3OK
    );
    let first = run_steps(&i, 0.02, 30);
    assert_eq!(unsafe { fmi3SetFMUState(i.c, s) }, fmi3OK);
    assert_eq!(run_steps(&i, 0.02, 30), first, "rollback");
    // into a fresh instance, from the bytes
    let j = alloc();
    let mut back = null_mut();
    assert_eq!(
        unsafe { fmi3DeserializeFMUState(j.c, bytes.as_ptr(), n, &mut back) },
        fmi3OK
    );
    assert_eq!(unsafe { fmi3SetFMUState(j.c, back) }, fmi3OK);
    assert_eq!(phase(&j), Phase::StepMode);
    assert_eq!(run_steps(&j, 0.02, 30), first, "deserialized");
    unsafe {
        fmi3FreeFMUState(j.c, &mut back);
        fmi3FreeFMUState(i.c, &mut s);
    }
    assert!(s.is_null() && back.is_null());
}

#[test]
fn corrupted_or_foreign_serialized_states_are_refused() {
    let i = alloc();
    let mut s = null_mut();
    assert_eq!(unsafe { fmi3GetFMUState(i.c, &mut s) }, fmi3OK);
    let mut n = 0;
    unsafe { fmi3SerializedFMUStateSize(i.c, s, &mut n) };
    let mut bytes = vec![0u8; n];
    unsafe { fmi3SerializeFMUState(i.c, s, bytes.as_mut_ptr(), n) };
    let refused = |b: &[u8], why: &str| {
        let j = alloc();
        let mut out = null_mut();
        let st = unsafe { fmi3DeserializeFMUState(j.c, b.as_ptr(), b.len(), &mut out) };
        assert_eq!(st, fmi3Error, "{why}");
        assert!(out.is_null(), "{why}");
        assert!(j.log.text().contains(why), "{why} not in\n{}", j.log.text());
    };
    for at in [0, 9, 13, 30, n / 2, n - 1] {
        let mut b = bytes.clone();
        b[at] ^= 0x40;
        let why = match at {
            0 => "bad magic",
            9 => "format version",
            30 => "truncated or padded",
            _ => "checksum mismatch",
        };
        refused(&b, why);
    }
    refused(&bytes[..n - 1], "truncated or padded");
    // a well-formed envelope (its CRC recomputed) saying Event Mode, which a plain instance
    // does not use; the phase is the payload's first byte, after the 36 of the header
    let mut forged = bytes[..n - 4].to_vec();
    forged[36] = 5;
    let crc = eka_fmi2::state::crc32(&forged);
    forged.extend_from_slice(&crc.to_le_bytes());
    refused(&forged, "Event Mode, which this instance does not use");
    forged[36] = 9;
    let crc = eka_fmi2::state::crc32(&forged[..n - 4]);
    forged[n - 4..].copy_from_slice(&crc.to_le_bytes());
    refused(&forged, "unknown phase 9");
    refused(&bytes[..10], "too short");
    // a state of another model, and a freed state
    let arm = new(&eka_models::planar_arm::ENTRY);
    let mut out = null_mut();
    assert_eq!(
        unsafe { fmi3DeserializeFMUState(arm.c, bytes.as_ptr(), n, &mut out) },
        fmi3Error
    );
    assert!(arm.log.text().contains("belongs to another model"));
    let dangling = s;
    unsafe { fmi3FreeFMUState(i.c, &mut s) };
    assert_eq!(unsafe { fmi3SetFMUState(i.c, dangling) }, fmi3Error);
    assert!(i.log.text().contains("not a live FMU state"));
}

// ------------------------------------------------------------------------------------------------
// The FMI 3.0 tables and XML.

#[test]
fn vectors_become_arrays_mapped_to_the_models_scalars() {
    for entry in [
        &eka_models::ekf_allocator::ENTRY,
        &eka_models::planar_arm::ENTRY5,
    ] {
        let info = entry.info();
        let t = &api::compiled(entry).table;
        // every scalar of the model is in exactly one FMI 3.0 variable, in order
        let covered: Vec<u32> = (t.vars.iter().filter(|v| !v.independent))
            .flat_map(|v| v.first..v.first + v.len)
            .collect();
        let all: Vec<u32> = info.variables.iter().map(|v| v.value_reference).collect();
        assert_eq!(covered, all, "{}", info.model_identifier);
        for v in &t.vars {
            assert_eq!(t.get(v.vr).map(|w| w.name), Some(v.name));
            assert_eq!(
                v.dimension.is_some(),
                !v.elements.is_empty() && v.elements.iter().all(|e| e.name.ends_with(']')),
                "{}",
                v.name
            );
            for k in 1..v.len {
                assert!(
                    t.get(v.vr + k).is_none(),
                    "{}[{}] has no value reference",
                    v.name,
                    k + 1
                );
            }
        }
        let n = if info.model_identifier == "PlanarArm5" {
            5
        } else {
            3
        };
        let q = t.vars.iter().find(|v| v.name == "q").unwrap();
        assert_eq!(q.dimension, Some(n));
        let xml = crate::xml::model_description(info);
        assert!(xml.contains(&format!("<Dimension start=\"{n}\"/>")));
        assert!(!xml.contains("name=\"q[1]\""));
    }
}

#[test]
fn the_token_is_the_hash_of_the_xml_and_differs_from_the_fmi2_guid() {
    let e = &eka_models::ekf_allocator::ENTRY;
    let xml = crate::xml::model_description(e.info());
    let token = crate::xml::instantiation_token(e.info());
    assert!(xml.contains(&format!("instantiationToken=\"{token}\"")));
    assert_eq!(token.len(), 38);
    assert_ne!(token, e.guid());
    assert_ne!(
        token,
        crate::xml::instantiation_token(eka_models::ekf_allocator::ENTRY5.info())
    );
    // the outputs are declared in ModelStructure, with no feedthrough
    let outputs = xml.matches("<Output valueReference=").count();
    assert_eq!(outputs, 3, "tau, dq, w");
    assert_eq!(xml.matches("dependencies=\"\"").count(), outputs);
    assert_eq!(
        xml.matches("<InitialUnknown valueReference=").count(),
        outputs
    );
}

// ------------------------------------------------------------------------------------------------
// The clocked form (EkfAllocatorClocked): Event Mode, the clock, the ticks.

static SPEC: crate::clock::ClockSpec =
    crate::clock::ClockSpec::sampled(&eka_models::ekf_allocator::ENTRY, "Clocked", "Ts");
static CLOCKED: api::Forms = api::Forms::Clocked(&SPEC);

fn clocked(event_mode_used: bool) -> Option<Inst> {
    let log = Box::<Log>::default();
    let tok = CString::new(api::compiled_clocked(&SPEC).token.clone()).unwrap();
    let c = unsafe {
        api::instantiate_co_simulation(
            &CLOCKED,
            c"clocked".as_ptr(),
            tok.as_ptr(),
            null(),
            false,
            false,
            event_mode_used,
            false,
            null(),
            0,
            &*log as *const Log as *mut c_void,
            Some(record),
            None,
        )
    };
    (!c.is_null()).then(|| Inst {
        c,
        log,
        info: SPEC.entry.info(),
    })
}

fn clock_vr() -> u32 {
    api::compiled_clocked(&SPEC).table.clock_vr.unwrap()
}

fn set_clock(i: &Inst, on: bool) -> fmi3Status {
    unsafe { fmi3SetClock(i.c, &clock_vr(), 1, &on) }
}

fn update(i: &Inst) -> fmi3Status {
    let mut b = [true; 5];
    let mut t = f64::NAN;
    let [a, c, d, e, f] = &mut b;
    let s = unsafe { fmi3UpdateDiscreteStates(i.c, a, c, d, e, f, &mut t) };
    assert!(s != fmi3OK || b == [false; 5], "nothing more asked: {b:?}");
    s
}

/// One tick at the current time: inputs, clock, update, Step Mode.
fn tick(i: &Inst, inputs: &[f64]) -> fmi3Status {
    let vrs = [vr(i, "q"), vr(i, "qd"), vr(i, "y_ref")];
    [
        set_f64(i, &vrs, inputs),
        set_clock(i, true),
        update(i),
        unsafe { fmi3EnterStepMode(i.c) },
    ]
    .into_iter()
    .max()
    .unwrap()
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum C {
    Inst,
    Init,
    Event,
    Step,
    Term,
    Err,
}

fn drive_clocked(s: C) -> Inst {
    let i = clocked(true).expect("instantiated");
    let inputs = [0.0, 3.0, 3.0, 0.0, 0.0, 0.0, -1.2, 0.0];
    if s != C::Inst && s != C::Err {
        assert_eq!(enter_init(&i, None), fmi3OK);
    }
    if matches!(s, C::Event | C::Step | C::Term) {
        assert_eq!(unsafe { fmi3ExitInitializationMode(i.c) }, fmi3OK);
        assert_eq!(phase(&i), Phase::EventMode);
    }
    if matches!(s, C::Step | C::Term) {
        assert_eq!(tick(&i, &inputs), fmi3OK);
        if s == C::Term {
            assert_eq!(unsafe { fmi3Terminate(i.c) }, fmi3OK);
        }
    }
    if s == C::Err {
        assert_eq!(unsafe { fmi3ExitInitializationMode(i.c) }, fmi3Error);
    }
    i
}

/// The clocked form's functions in every state, against FMI 3.0's table for Co-Simulation with
/// Event Mode: fmi3ExitInitializationMode enters Event Mode (eventModeUsed), fmi3SetClock and
/// fmi3UpdateDiscreteStates are Event Mode's, fmi3EnterStepMode leaves it, fmi3EnterEventMode
/// comes back from Step Mode, fmi3Terminate is allowed in both.
#[test]
fn clocked_form_follows_the_table_with_event_mode() {
    use C::*;
    let probes: Vec<(&str, &[C], Probe)> = vec![
        ("fmi3EnterEventMode", &[Step], |i| unsafe {
            fmi3EnterEventMode(i.c)
        }),
        ("fmi3UpdateDiscreteStates", &[Event], update),
        ("fmi3EnterStepMode", &[Event], |i| unsafe {
            fmi3EnterStepMode(i.c)
        }),
        ("fmi3SetClock", &[Event], |i| set_clock(i, false)),
        ("fmi3GetClock", &[Event], |i| unsafe {
            fmi3GetClock(i.c, null(), 0, null_mut())
        }),
        ("fmi3Terminate", &[Event, Step], |i| unsafe {
            fmi3Terminate(i.c)
        }),
        ("fmi3GetFloat64", &[Init, Event, Step, Term, Err], |i| {
            get_f64(i, &[vr(i, "tau")], 3).0
        }),
        ("fmi3SetFloat64", &[Inst, Init, Event, Step], |i| {
            set_f64(i, &[vr(i, "q")], &[0.1, 0.2, 0.3])
        }),
        ("fmi3DoStep", &[Step], |i| {
            // the tick at 0 was handled: a step to the next one is allowed
            step(i, 0.0, 1e-3).status
        }),
        (
            "fmi3GetFMUState+Free",
            &[Inst, Init, Event, Step, Term, Err],
            |i| unsafe {
                let mut s = null_mut();
                let a = fmi3GetFMUState(i.c, &mut s);
                a.max(fmi3FreeFMUState(i.c, &mut s))
            },
        ),
    ];
    for (name, allowed, probe) in probes {
        for s in [Inst, Init, Event, Step, Term, Err] {
            let i = drive_clocked(s);
            check_probe(name, s, allowed, probe(&i), &i);
        }
    }
}

#[test]
fn clocked_form_needs_event_mode_and_honoured_ticks() {
    assert!(clocked(false).is_none(), "eventModeUsed = false is refused");
    let i = drive_clocked(C::Event);
    let inputs = [0.0, 3.0, 3.0, 0.0, 0.0, 0.0, -1.2, 0.0];
    // Step Mode with the clock active but not computed
    assert_eq!(set_clock(&i, true), fmi3OK);
    assert_eq!(unsafe { fmi3EnterStepMode(i.c) }, fmi3Error);
    assert!(
        i.log
            .text()
            .contains("fmi3UpdateDiscreteStates computes its tick")
    );
    let i = drive_clocked(C::Event);
    assert_eq!(tick(&i, &inputs), fmi3OK);
    let (_, tau) = get_f64(&i, &[vr(&i, "tau")], 3);
    assert!(tau.iter().any(|x| *x != 0.0), "the tick sampled: {tau:?}");
    // a step past the next tick, and a tick at the wrong time
    assert_eq!(step(&i, 0.0, 2e-3).status, fmi3Error);
    assert!(
        i.log.text().contains("passes the tick at 0.001"),
        "{}",
        i.log.text()
    );
    let i = drive_clocked(C::Event);
    assert_eq!(tick(&i, &inputs), fmi3OK);
    assert_eq!(step(&i, 0.0, 5e-4).status, fmi3OK);
    assert_eq!(unsafe { fmi3EnterEventMode(i.c) }, fmi3OK);
    assert_eq!(set_clock(&i, true), fmi3Error);
    assert!(
        i.log.text().contains("its next tick is at 0.001"),
        "{}",
        i.log.text()
    );
    // Ts other than the clock's interval is refused at the end of initialization
    let i = clocked(true).unwrap();
    assert_eq!(set_f64(&i, &[vr(&i, "Ts")], &[2e-3]), fmi3OK);
    assert_eq!(enter_init(&i, None), fmi3OK);
    assert_eq!(unsafe { fmi3ExitInitializationMode(i.c) }, fmi3Error);
    assert!(i.log.text().contains("constant interval"));
}

/// A tick of the clocked form computes what a step of the plain form does, to the bit, over
/// many samples; and its FMU state, taken in Event Mode, rolls back to the bit.
#[test]
fn a_tick_is_a_step_of_the_plain_form_to_the_bit() {
    let plain = drive(Step);
    unsafe { fmi3Reset(plain.c) };
    assert_eq!(enter_init(&plain, None), fmi3OK);
    assert_eq!(unsafe { fmi3ExitInitializationMode(plain.c) }, fmi3OK);
    let cl = drive_clocked(C::Event);
    let vrs = [vr(&cl, "q"), vr(&cl, "qd"), vr(&cl, "y_ref")];
    let out = [vr(&cl, "tau"), vr(&cl, "dq")];
    let mut saved = null_mut();
    let mut later = Vec::new();
    for k in 0..200 {
        let t = k as f64 * 1e-3;
        let x = (t * 5.0).sin();
        let inputs = [x, 3.0 - x, 3.0, 0.1, -0.2, 0.0, -1.2, 0.05 * x];
        assert_eq!(set_f64(&plain, &vrs, &inputs), fmi3OK);
        assert_eq!(step(&plain, t, 1e-3).status, fmi3OK);
        if k > 0 {
            assert_eq!(unsafe { fmi3EnterEventMode(cl.c) }, fmi3OK);
        }
        if k == 100 {
            assert_eq!(unsafe { fmi3GetFMUState(cl.c, &mut saved) }, fmi3OK);
        }
        assert_eq!(tick(&cl, &inputs), fmi3OK);
        let a = get_f64(&plain, &out, 6).1;
        let b = get_f64(&cl, &out, 6).1;
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b), "sample {k}");
        if k >= 100 {
            later.push(b);
        }
        assert_eq!(step(&cl, t, 1e-3).status, fmi3OK);
    }
    assert_eq!(unsafe { fmi3SetFMUState(cl.c, saved) }, fmi3OK);
    assert_eq!(phase(&cl), Phase::EventMode);
    for (k, want) in (100..200).zip(&later) {
        let t = k as f64 * 1e-3;
        let x = (t * 5.0).sin();
        if k > 100 {
            assert_eq!(unsafe { fmi3EnterEventMode(cl.c) }, fmi3OK);
        }
        assert_eq!(
            tick(&cl, &[x, 3.0 - x, 3.0, 0.1, -0.2, 0.0, -1.2, 0.05 * x]),
            fmi3OK
        );
        assert_eq!(&get_f64(&cl, &out, 6).1, want, "rolled back, sample {k}");
        assert_eq!(step(&cl, t, 1e-3).status, fmi3OK);
    }
    unsafe { fmi3FreeFMUState(cl.c, &mut saved) };
}

// ------------------------------------------------------------------------------------------------
// Fuzzed call sequences.

/// Random sequences of every function (seeded, so a failure is reproducible: FMI3_FUZZ_SEED and
/// FMI3_FUZZ_SEQUENCES, default 1 and 25,000 sequences of 40 calls; half the
/// calls are the life-cycle function that leads on from the current state, so that every state
/// is visited often): after each call
/// the instance's state is the one the standard's table and transitions predict, and the status
/// is OK exactly when the table allows the call.
#[test]
fn fuzzed_call_sequences_follow_the_state_machine() {
    let table = table();
    // The project's one generator: sequence k of FMI3_FUZZ_SEED is its stream (seed, k).
    let env = |name: &str, default: u64| {
        std::env::var(name)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    let (seed, sequences) = (env("FMI3_FUZZ_SEED", 1), env("FMI3_FUZZ_SEQUENCES", 25_000));
    let index = |name: &str| table.iter().position(|t| t.0 == name).unwrap();
    let mut calls = 0;
    let mut visits = [0usize; 5];
    for seq in 0..sequences {
        let mut rng = eka_core::rng::Rng::new(seed, seq);
        let i = alloc();
        let mut s = Inst;
        for k in 0..40 {
            let r = rng.next_u64();
            let pick = draw(s, r, table.len(), index);
            let (name, allowed, probe) = &table[pick];
            visits[STATES.iter().position(|t| *t == s).unwrap()] += 1;
            let status = probe(&i);
            let want = if allowed.contains(&s) {
                next_state(name, s)
            } else {
                Err
            };
            let ok = allowed.contains(&s);
            assert_eq!(
                status <= fmi3Warning,
                ok,
                "sequence {seq}, call {k}: {name} in {s:?} returned {status:?}\n{}",
                i.log.text()
            );
            let expect = match want {
                Inst => Phase::Instantiated,
                Init => Phase::InitializationMode,
                Step => Phase::StepMode,
                Term => Phase::Terminated,
                Err => Phase::Error,
            };
            assert_eq!(
                phase(&i),
                expect,
                "sequence {seq}, call {k}: {name} in {s:?}"
            );
            s = want;
            calls += 1;
        }
    }
    assert_eq!(calls, sequences * 40);
    assert!(
        visits.iter().all(|v| *v > 200),
        "calls per state {STATES:?}: {visits:?}"
    );
}

/// Instances are independent: the same run in eight threads at once, each with its own
/// instance and FMU states, gives the single-threaded outputs to the bit.
#[test]
fn instances_in_threads_are_independent() {
    fn run() -> Vec<u64> {
        let i = alloc();
        assert_eq!(enter_init(&i, None), fmi3OK);
        assert_eq!(unsafe { fmi3ExitInitializationMode(i.c) }, fmi3OK);
        let mut s = null_mut();
        let mut out = run_steps(&i, 0.0, 50);
        assert_eq!(unsafe { fmi3GetFMUState(i.c, &mut s) }, fmi3OK);
        out.extend(run_steps(&i, 0.05, 50));
        assert_eq!(unsafe { fmi3SetFMUState(i.c, s) }, fmi3OK);
        out.extend(run_steps(&i, 0.05, 50));
        assert_eq!(unsafe { fmi3FreeFMUState(i.c, &mut s) }, fmi3OK);
        out
    }
    let alone = run();
    let threads: Vec<_> = (0..8).map(|_| std::thread::spawn(run)).collect();
    for t in threads {
        assert_eq!(t.join().unwrap(), alone);
    }
}

/// A pointer that is not an instance of this library (a zeroed buffer larger than an instance)
/// is refused by its magic number, never used as one: every call returns fmi3Error and
/// fmi3FreeInstance leaves the buffer alone.
#[test]
fn a_foreign_handle_is_refused_by_its_magic() {
    let mut buf = vec![0u64; 4096];
    let c = buf.as_mut_ptr() as fmi3Instance;
    let (mut e, mut term, mut early, mut last) = (false, false, false, 0.0);
    unsafe {
        let st = fmi3DoStep(c, 0.0, 1e-3, true, &mut e, &mut term, &mut early, &mut last);
        assert_eq!(st, fmi3Error);
        assert_eq!(fmi3Terminate(c), fmi3Error);
        assert_eq!(fmi3Reset(c), fmi3Error);
        let mut x = 0.0;
        assert_eq!(fmi3GetFloat64(c, &0, 1, &mut x, 1), fmi3Error);
        fmi3FreeInstance(c);
    }
    assert!(
        buf.iter().all(|w| *w == 0),
        "the foreign buffer was written"
    );
}
