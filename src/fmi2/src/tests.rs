//! In-process tests of the FMI layer through its C-ABI functions, with a logger that records.

use super::api::{self, Phase};
use super::example::{self, *};
use super::model::*;
use super::types::*;
use std::ffi::{CStr, CString, c_char, c_void};
use std::ptr::{null, null_mut};
use std::sync::Mutex;

use fmi2Status::*;

// A second model, to test panics, model errors and foreign FMU states.
use super::testing::{FAULTY, FAULTY_INFO, PANIC_ON_CLONE, PANIC_ON_CREATE};

static MODELS: [&ModelEntry; 2] = [&example::ENTRY, &FAULTY];
static REGISTRY: crate::resources::Registry = crate::resources::Registry::Models(&MODELS);

// ------------------------------------------------------------------------------------------------
// A recording logger.

#[derive(Default)]
struct Log(Mutex<Vec<(fmi2Status, String, String)>>);

impl Log {
    fn take(&self) -> Vec<(fmi2Status, String, String)> {
        std::mem::take(&mut *self.0.lock().unwrap())
    }
    fn errors(&self) -> Vec<String> {
        self.take()
            .into_iter()
            .filter(|(s, ..)| *s == fmi2Error || *s == fmi2Fatal)
            .map(|(_, _, m)| m)
            .collect()
    }
}

/// Receives the variadic call with the fixed "%s" format: on x86_64 and aarch64 Linux a variadic
/// call passes its first integer/pointer arguments as a non-variadic one does, so the message is
/// the sixth argument. (Rust cannot define a C-variadic function on stable; the C driver tests
/// a real variadic logger.)
unsafe extern "C" fn record(
    env: *mut c_void,
    _name: *const c_char,
    status: fmi2Status,
    category: *const c_char,
    format: *const c_char,
    message: *const c_char,
) {
    unsafe {
        assert_eq!(CStr::from_ptr(format), c"%s");
        let log = &*(env as *const Log);
        log.0.lock().unwrap().push((
            status,
            CStr::from_ptr(category).to_string_lossy().into_owned(),
            CStr::from_ptr(message).to_string_lossy().into_owned(),
        ));
    }
}

fn callbacks(log: &Log) -> fmi2CallbackFunctions {
    type Fixed = unsafe extern "C" fn(
        *mut c_void,
        *const c_char,
        fmi2Status,
        *const c_char,
        *const c_char,
        *const c_char,
    );
    // SAFETY: see `record`.
    let logger = unsafe { std::mem::transmute::<Option<Fixed>, fmi2CallbackLogger>(Some(record)) };
    fmi2CallbackFunctions {
        logger,
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: log as *const Log as *mut c_void,
    }
}

// ------------------------------------------------------------------------------------------------
// A thin wrapper over the C functions.

struct Fmu {
    c: fmi2Component,
    log: Box<Log>,
}

// Test-only: each instance is used by one thread at a time.
unsafe impl Send for Fmu {}
unsafe impl Sync for Fmu {}

fn instantiate_raw(
    log: &Log,
    name: Option<&CStr>,
    ty: fmi2Type,
    guid: Option<&str>,
    logging_on: bool,
) -> fmi2Component {
    let guid = guid.map(|g| CString::new(g).unwrap());
    let f = callbacks(log);
    unsafe {
        api::instantiate(
            &REGISTRY,
            name.map_or(null(), |n| n.as_ptr()),
            ty,
            guid.as_ref().map_or(null(), |g| g.as_ptr()),
            null(),
            &f,
            fmi2False,
            logging_on as fmi2Boolean,
        )
    }
}

/// A Co-Simulation instance of `entry` named "inst", logging to `log` with logging off.
fn instantiate_cs(log: &Log, entry: &ModelEntry) -> fmi2Component {
    instantiate_raw(
        log,
        Some(c"inst"),
        fmi2CoSimulation,
        Some(entry.guid()),
        false,
    )
}

impl Fmu {
    fn new(entry: &ModelEntry) -> Fmu {
        let log = Box::new(Log::default());
        let c = instantiate_cs(&log, entry);
        assert!(!c.is_null(), "{:?}", log.take());
        Fmu { c, log }
    }
    fn example() -> Fmu {
        Fmu::new(&example::ENTRY)
    }
    fn phase(&self) -> Phase {
        unsafe { (*(self.c as *const api::Instance)).phase() }
    }
    fn setup(&self, stop: Option<f64>) -> fmi2Status {
        unsafe {
            api::setup_experiment(
                self.c,
                fmi2False,
                0.0,
                0.0,
                stop.is_some() as i32,
                stop.unwrap_or(0.0),
            )
        }
    }
    fn enter(&self) -> fmi2Status {
        unsafe { api::enter_initialization_mode(self.c) }
    }
    fn exit(&self) -> fmi2Status {
        unsafe { api::exit_initialization_mode(self.c) }
    }
    /// Instantiated → stepComplete with the start values.
    fn init(&self) {
        assert_eq!(self.setup(None), fmi2OK);
        assert_eq!(self.enter(), fmi2OK);
        assert_eq!(self.exit(), fmi2OK);
    }
    fn step(&self, t: f64, h: f64) -> fmi2Status {
        unsafe { api::do_step(self.c, t, h, fmi2False) }
    }
    fn set_real(&self, vr: &[u32], v: &[f64]) -> fmi2Status {
        assert_eq!(vr.len(), v.len());
        unsafe { api::set_real(self.c, vr.as_ptr(), vr.len(), v.as_ptr()) }
    }
    fn set_integer(&self, vr: &[u32], v: &[i32]) -> fmi2Status {
        unsafe { api::set_integer(self.c, vr.as_ptr(), vr.len(), v.as_ptr()) }
    }
    fn set_boolean(&self, vr: &[u32], v: &[i32]) -> fmi2Status {
        unsafe { api::set_boolean(self.c, vr.as_ptr(), vr.len(), v.as_ptr()) }
    }
    fn get_real(&self, vr: u32) -> (fmi2Status, f64) {
        let mut x = f64::NAN;
        let s = unsafe { api::get_real(self.c, &vr, 1, &mut x) };
        (s, x)
    }
    fn y(&self) -> f64 {
        let (s, y) = self.get_real(VR_Y);
        assert_eq!(s, fmi2OK);
        y
    }
    fn get_state(&self) -> fmi2FMUstate {
        let mut s: fmi2FMUstate = null_mut();
        assert_eq!(unsafe { api::get_fmu_state(self.c, &mut s) }, fmi2OK);
        assert!(!s.is_null());
        s
    }
    fn set_state(&self, s: fmi2FMUstate) -> fmi2Status {
        unsafe { api::set_fmu_state(self.c, s) }
    }
    fn free_state(&self, mut s: fmi2FMUstate) {
        assert_eq!(unsafe { api::free_fmu_state(self.c, &mut s) }, fmi2OK);
        assert!(s.is_null());
    }
    fn serialize(&self, s: fmi2FMUstate) -> Vec<u8> {
        let mut n = 0usize;
        assert_eq!(
            unsafe { api::serialized_fmu_state_size(self.c, s, &mut n) },
            fmi2OK
        );
        let mut buf = vec![0u8; n];
        assert_eq!(
            unsafe { api::serialize_fmu_state(self.c, s, buf.as_mut_ptr() as *mut c_char, n) },
            fmi2OK
        );
        buf
    }
    fn deserialize(&self, bytes: &[u8]) -> (fmi2Status, fmi2FMUstate) {
        let mut s: fmi2FMUstate = null_mut();
        let st = unsafe {
            api::de_serialize_fmu_state(
                self.c,
                bytes.as_ptr() as *const c_char,
                bytes.len(),
                &mut s,
            )
        };
        (st, s)
    }
    fn reset(&self) -> fmi2Status {
        unsafe { api::reset(self.c) }
    }
    /// The last error message, asserting there is one naming `func`.
    fn expect_error(&self, func: &str) -> String {
        let errors = self.log.errors();
        let last = errors.last().cloned().unwrap_or_default();
        assert!(
            last.starts_with(&format!("{func}: ")),
            "expected an error message of {func}, got {errors:?}"
        );
        last
    }
}

impl Drop for Fmu {
    fn drop(&mut self) {
        unsafe { api::free_instance(self.c) };
    }
}

fn lag(y0: f64, k: f64, u: f64, t_const: f64, t: f64) -> f64 {
    k * u + (y0 - k * u) * (-t / t_const).exp()
}

// ------------------------------------------------------------------------------------------------
// Tables and XML.

#[test]
fn example_table_is_valid_and_guid_is_stable() {
    validate_info(&example::INFO).unwrap();
    validate_info(&FAULTY_INFO).unwrap();
    let g = example::ENTRY.guid();
    assert_eq!(g.len(), 38);
    assert_eq!(g, super::xml::guid(&example::INFO));
    assert_ne!(g, FAULTY.guid());
    let xml = super::xml::model_description(&example::INFO);
    assert!(xml.contains(&format!("guid=\"{g}\"")));
    assert!(xml.contains("modelIdentifier=\"Example\""));
    assert!(xml.contains("<Unknown index=\"7\"/>")); // y
    assert!(xml.contains("<Unknown index=\"8\"/>")); // steps
}

#[test]
fn guid_changes_with_the_table() {
    static VARS2: [Variable; 8] = {
        let mut v = example::VARIABLES;
        v[1] = Variable::real_parameter("K", VR_K, "Gain", Variability::Tunable, 2.0, None);
        v
    };
    static INFO2: ModelInfo = ModelInfo {
        variables: &VARS2,
        ..example::INFO_TABLE
    };
    assert_ne!(super::xml::guid(&INFO2), example::ENTRY.guid());
}

#[test]
fn validate_info_rejects_illegal_tables() {
    static BAD: [Variable; 4] = [
        // input with initial
        Variable {
            initial: Some(Initial::Exact),
            ..Variable::real_input("a", 0, "", 0.0, None)
        },
        // output with a start but calculated
        Variable {
            kind: Kind::Real {
                start: Some(1.0),
                unit: Some("parsec"),
                min: None,
                max: None,
            },
            ..Variable::real_output("b", 1, "", None)
        },
        // duplicate vr and name
        Variable::real_output("b", 1, "", None),
        // fixed parameter start outside range
        Variable::real_parameter("c", 3, "", Variability::Fixed, -1.0, None)
            .with_real_range(Some(0.0), None),
    ];
    static INFO: ModelInfo = ModelInfo {
        model_identifier: "9bad",
        variables: &BAD,
        ..example::INFO_TABLE
    };
    let p = validate_info(&INFO).unwrap_err();
    let all = p.join("\n");
    for needle in [
        "not a C identifier",
        "\"a\" (vr 0): causality Input",
        "start value not allowed",
        "unit \"parsec\"",
        "name not unique",
        "value reference also used",
        "start outside [min, max]",
    ] {
        assert!(all.contains(needle), "{needle} not in\n{all}");
    }
}

// ------------------------------------------------------------------------------------------------
// Instantiation.

#[test]
fn normal_run_matches_the_closed_form() {
    let f = Fmu::example();
    assert_eq!(f.setup(Some(1.0)), fmi2OK);
    assert_eq!(f.set_real(&[VR_T, VR_Y_START], &[0.5, 0.25]), fmi2OK);
    assert_eq!(f.enter(), fmi2OK);
    assert_eq!(f.set_real(&[VR_K, VR_U], &[2.0, 1.5]), fmi2OK);
    assert_eq!(f.set_integer(&[VR_N_SUB], &[4]), fmi2OK);
    assert_eq!(f.y(), 0.25);
    assert_eq!(f.exit(), fmi2OK);
    let h = 0.1;
    for n in 0..10 {
        assert_eq!(f.step(n as f64 * h, h), fmi2OK, "{:?}", f.log.take());
    }
    assert!((f.y() - lag(0.25, 2.0, 1.5, 0.5, 1.0)).abs() < 1e-12);
    let mut steps = 0;
    assert_eq!(
        unsafe { api::get_integer(f.c, &VR_STEPS, 1, &mut steps) },
        fmi2OK
    );
    assert_eq!(steps, 10);
    assert_eq!(unsafe { api::terminate(f.c) }, fmi2OK);
    assert_eq!(f.phase(), Phase::Terminated);
    assert!(f.log.errors().is_empty());
}

#[test]
fn instantiate_rejects_bad_arguments_with_a_message() {
    let log = Log::default();
    let g = example::ENTRY.guid();
    let cases: [(Option<&CStr>, fmi2Type, Option<&str>, &str); 5] = [
        (
            Some(c"i"),
            fmi2CoSimulation,
            Some("{nope}"),
            "matches no model",
        ),
        (Some(c"i"), fmi2CoSimulation, None, "fmuGUID is NULL"),
        (Some(c"i"), fmi2ModelExchange, Some(g), "Co-Simulation"),
        (None, fmi2CoSimulation, Some(g), "instanceName is NULL"),
        (
            Some(c""),
            fmi2CoSimulation,
            Some(g),
            "instanceName is empty",
        ),
    ];
    for (name, ty, guid, needle) in cases {
        let c = instantiate_raw(&log, name, ty, guid, false);
        assert!(c.is_null());
        let e = log.errors();
        assert_eq!(e.len(), 1);
        assert!(
            e[0].starts_with("fmi2Instantiate: ") && e[0].contains(needle),
            "{e:?}"
        );
    }
    // NULL callbacks: NULL, and nobody to tell.
    let c = unsafe {
        api::instantiate(
            &REGISTRY,
            c"i".as_ptr(),
            fmi2CoSimulation,
            null(),
            null(),
            null(),
            0,
            0,
        )
    };
    assert!(c.is_null());
}

#[test]
fn a_null_logger_is_fine() {
    let f = fmi2CallbackFunctions {
        logger: None,
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: null_mut(),
    };
    let guid = CString::new(example::ENTRY.guid()).unwrap();
    let bad = unsafe {
        api::instantiate(
            &REGISTRY,
            c"i".as_ptr(),
            fmi2CoSimulation,
            c"x".as_ptr(),
            null(),
            &f,
            0,
            1,
        )
    };
    assert!(bad.is_null());
    let c = unsafe {
        api::instantiate(
            &REGISTRY,
            c"i".as_ptr(),
            fmi2CoSimulation,
            guid.as_ptr(),
            null(),
            &f,
            0,
            1,
        )
    };
    assert!(!c.is_null());
    unsafe {
        assert_eq!(api::do_step(c, 0.0, 1.0, 0), fmi2Error);
        assert_eq!(api::reset(c), fmi2OK);
        assert_eq!(api::setup_experiment(c, 0, 0.0, 0.0, 0, 0.0), fmi2OK);
        api::free_instance(c);
    }
}

#[test]
fn null_handles_are_harmless() {
    unsafe {
        api::free_instance(null_mut());
        assert_eq!(api::do_step(null_mut(), 0.0, 1.0, 0), fmi2Error);
        assert_eq!(api::reset(null_mut()), fmi2Error);
        assert_eq!(api::set_fmu_state(null_mut(), null_mut()), fmi2Error);
        let mut x = 0.0;
        assert_eq!(api::get_real(null_mut(), &0, 1, &mut x), fmi2Error);
    }
    let f = Fmu::example();
    unsafe {
        assert_eq!(api::free_fmu_state(f.c, null_mut()), fmi2OK);
        let mut s: fmi2FMUstate = null_mut();
        assert_eq!(api::free_fmu_state(f.c, &mut s), fmi2OK);
    }
    assert_eq!(f.phase(), Phase::Instantiated);
}

// ------------------------------------------------------------------------------------------------
// The state machine: every function in every state.

type Call = fn(&Fmu) -> fmi2Status;

/// Every state of the layer, fatal last.
const EVERY_PHASE: &[Phase] = &Phase::ALL;

/// The FMI 2.0 CS table of allowed calls (§4.2.4, "state machine of calling sequence"), for the
/// states this layer can be in, written here from the standard and not from `api::mask`: a mask
/// changed in the layer fails `every_mask_is_the_standards` and `every_function_in_every_state`
/// (`scripts/mutation-check.sh` does so in `make test`). FreeInstance, allowed everywhere, is
/// not a masked call.
fn standard_allows(func: &str, phase: Phase) -> bool {
    use Phase::*;
    const ANY_BUT_FATAL: &[Phase] = EVERY_PHASE.split_last().unwrap().1;
    let states: &[Phase] = match func {
        "fmi2SetDebugLogging"
        | "fmi2Reset"
        | "fmi2GetFMUstate"
        | "fmi2SetFMUstate"
        | "fmi2FreeFMUstate"
        | "fmi2SerializedFMUstateSize"
        | "fmi2SerializeFMUstate"
        | "fmi2DeSerializeFMUstate" => &[
            Instantiated,
            InitializationMode,
            StepComplete,
            Terminated,
            Error,
        ],
        "fmi2SetupExperiment" | "fmi2EnterInitializationMode" => &[Instantiated],
        "fmi2ExitInitializationMode" => &[InitializationMode],
        "fmi2Terminate" | "fmi2DoStep" => &[StepComplete],
        "fmi2GetReal"
        | "fmi2GetInteger"
        | "fmi2GetBoolean"
        | "fmi2GetString"
        | "fmi2GetDirectionalDerivative" => &[InitializationMode, StepComplete, Terminated, Error],
        "fmi2SetReal"
        | "fmi2SetInteger"
        | "fmi2SetBoolean"
        | "fmi2SetString"
        | "fmi2SetRealInputDerivatives" => &[Instantiated, InitializationMode, StepComplete],
        "fmi2GetRealOutputDerivatives" => &[StepComplete, Terminated, Error],
        "fmi2CancelStep" => &[StepInProgress],
        "fmi2GetStatus"
        | "fmi2GetRealStatus"
        | "fmi2GetIntegerStatus"
        | "fmi2GetBooleanStatus"
        | "fmi2GetStringStatus" => &[StepComplete, StepInProgress, Terminated],
        "fmi2FreeInstance" => ANY_BUT_FATAL,
        other => panic!("{other} is not in the table of the standard"),
    };
    states.contains(&phase)
}

#[test]
fn every_mask_is_the_standards() {
    let unsupported = [
        (
            "fmi2GetDirectionalDerivative",
            api::mask::DIRECTIONAL_DERIVATIVE,
        ),
        (
            "fmi2SetRealInputDerivatives",
            api::mask::SET_REAL_INPUT_DERIVATIVES,
        ),
        (
            "fmi2GetRealOutputDerivatives",
            api::mask::GET_REAL_OUTPUT_DERIVATIVES,
        ),
        ("fmi2SetFMUstate", api::mask::SET_FMU_STATE),
        ("fmi2SerializeFMUstate", api::mask::SERIALIZE),
        ("fmi2DeSerializeFMUstate", api::mask::SERIALIZE),
    ];
    let masked = all_calls()
        .into_iter()
        .filter(|(_, m, _)| *m != 0)
        .map(|(n, m, _)| (n, m))
        .chain(unsupported);
    let mut checked = 0;
    for (name, m) in masked {
        for &p in EVERY_PHASE {
            assert_eq!(
                m & p as u32 != 0,
                standard_allows(name, p),
                "{name} in {p:?}: the layer's mask and the standard's table differ"
            );
            checked += 1;
        }
    }
    assert!(checked >= 30 * EVERY_PHASE.len(), "{checked}");
}

/// The optional functions this FMU does not provide, as export_fmi2! writes them: each export
/// is `api::unsupported` with its name and its `api::Unsupported`.
const UNSUPPORTED: [(&str, api::Unsupported); 3] = [
    (
        "fmi2GetDirectionalDerivative",
        api::NO_DIRECTIONAL_DERIVATIVE,
    ),
    ("fmi2SetRealInputDerivatives", api::NO_INPUT_DERIVATIVES),
    ("fmi2GetRealOutputDerivatives", api::NO_OUTPUT_DERIVATIVES),
];

/// The call of [`UNSUPPORTED`]'s function `i` on `f`.
fn unsupported(f: &Fmu, i: usize) -> fmi2Status {
    let (func, what) = UNSUPPORTED[i];
    unsafe { api::unsupported(f.c, func, what) }
}

/// Each function with arguments valid in the states that allow it, and its mask.
fn all_calls() -> Vec<(&'static str, u32, Call)> {
    use api::mask;
    const ALL_BUT_FATAL: u32 = 0b011_1111;
    vec![
        ("fmi2SetDebugLogging", mask::SET_DEBUG_LOGGING, |f| unsafe {
            api::set_debug_logging(f.c, 0, 0, null())
        }),
        ("fmi2SetupExperiment", mask::SETUP_EXPERIMENT, |f| {
            f.setup(None)
        }),
        (
            "fmi2EnterInitializationMode",
            mask::ENTER_INITIALIZATION_MODE,
            |f| f.enter(),
        ),
        (
            "fmi2ExitInitializationMode",
            mask::EXIT_INITIALIZATION_MODE,
            |f| f.exit(),
        ),
        ("fmi2Terminate", mask::TERMINATE, |f| unsafe {
            api::terminate(f.c)
        }),
        ("fmi2Reset", mask::RESET, |f| f.reset()),
        ("fmi2GetReal", mask::GET, |f| f.get_real(VR_K).0),
        ("fmi2GetInteger", mask::GET, |f| unsafe {
            let mut x = 0;
            api::get_integer(f.c, &VR_N_SUB, 1, &mut x)
        }),
        ("fmi2GetBoolean", mask::GET, |f| unsafe {
            let mut x = 0;
            api::get_boolean(f.c, &VR_CLAMP, 1, &mut x)
        }),
        ("fmi2GetString", mask::GET, |f| unsafe {
            api::get_string(f.c, null(), 0, null_mut())
        }),
        ("fmi2SetReal", mask::SET, |f| f.set_real(&[VR_U], &[0.5])),
        ("fmi2SetInteger", mask::SET, |f| unsafe {
            api::set_integer(f.c, null(), 0, null())
        }),
        ("fmi2SetBoolean", mask::SET, |f| {
            f.set_boolean(&[VR_CLAMP], &[0])
        }),
        ("fmi2SetString", mask::SET, |f| unsafe {
            api::set_string(f.c, null(), 0, null())
        }),
        ("fmi2GetFMUstate", mask::GET_FMU_STATE, |f| unsafe {
            let mut s: fmi2FMUstate = null_mut();
            let st = api::get_fmu_state(f.c, &mut s);
            if !s.is_null() {
                assert_eq!(api::free_fmu_state(f.c, &mut s), fmi2OK);
            }
            st
        }),
        ("fmi2SerializedFMUstateSize", mask::SERIALIZE, |f| unsafe {
            let mut n = 0;
            api::serialized_fmu_state_size(f.c, null_mut(), &mut n) // NULL: Error anyway
        }),
        ("fmi2GetDirectionalDerivative", 0, |f| unsupported(f, 0)),
        ("fmi2SetRealInputDerivatives", 0, |f| unsupported(f, 1)),
        ("fmi2GetRealOutputDerivatives", 0, |f| unsupported(f, 2)),
        ("fmi2DoStep", mask::DO_STEP, |f| f.step(0.0, 0.01)),
        ("fmi2CancelStep", mask::CANCEL_STEP, |f| unsafe {
            api::cancel_step(f.c)
        }),
        ("fmi2GetStatus", mask::GET_STATUS, |f| unsafe {
            let mut s = fmi2OK;
            match api::get_status(f.c, fmi2DoStepStatus, &mut s) {
                fmi2Discard => fmi2OK,
                other => other,
            }
        }),
        ("fmi2GetRealStatus", mask::GET_STATUS, |f| unsafe {
            let mut x = 0.0;
            api::get_real_status(f.c, fmi2LastSuccessfulTime, &mut x)
        }),
        ("fmi2GetIntegerStatus", mask::GET_STATUS, |f| unsafe {
            let mut x = 0;
            match api::get_integer_status(f.c, fmi2DoStepStatus, &mut x) {
                fmi2Discard => fmi2OK,
                other => other,
            }
        }),
        ("fmi2GetBooleanStatus", mask::GET_STATUS, |f| unsafe {
            let mut x = 7;
            let s = api::get_boolean_status(f.c, fmi2Terminated, &mut x);
            assert!(s != fmi2OK || x == fmi2False);
            s
        }),
        ("fmi2GetStringStatus", mask::GET_STATUS, |f| unsafe {
            let mut x = null();
            match api::get_string_status(f.c, fmi2PendingStatus, &mut x) {
                fmi2Discard => fmi2OK,
                other => other,
            }
        }),
        (
            "fmi2FreeFMUstate",
            ALL_BUT_FATAL & api::mask::FREE_FMU_STATE,
            |f| unsafe { api::free_fmu_state(f.c, null_mut()) },
        ),
    ]
}

/// A fresh instance driven into `phase`.
fn in_phase(phase: Phase) -> Fmu {
    let f = Fmu::example();
    match phase {
        Phase::Instantiated => {}
        Phase::InitializationMode => {
            assert_eq!(f.enter(), fmi2OK);
        }
        Phase::StepComplete => f.init(),
        Phase::Terminated => {
            f.init();
            assert_eq!(unsafe { api::terminate(f.c) }, fmi2OK);
        }
        Phase::Error => {
            assert_eq!(f.step(0.0, 1.0), fmi2Error);
        }
        _ => unreachable!(),
    }
    assert_eq!(f.phase(), phase);
    f.log.take();
    f
}

#[test]
fn every_function_in_every_state() {
    let phases = [
        Phase::Instantiated,
        Phase::InitializationMode,
        Phase::StepComplete,
        Phase::Terminated,
        Phase::Error,
    ];
    let mut cases = 0;
    for (name, mask, call) in all_calls() {
        for phase in phases {
            let f = in_phase(phase);
            // From the standard's table; the optional functions this FMU does not provide
            // (mask 0) are refused in every state.
            let allowed = mask != 0 && standard_allows(name, phase);
            let status = call(&f);
            cases += 1;
            let needs_valid_state = name == "fmi2SerializedFMUstateSize";
            if allowed && !needs_valid_state {
                assert!(
                    status == fmi2OK || status == fmi2Warning,
                    "{name} in {phase:?}: {status:?} {:?}",
                    f.log.take()
                );
            } else {
                assert_eq!(status, fmi2Error, "{name} in {phase:?}");
                let msg = f.expect_error(name);
                if !allowed {
                    assert!(
                        msg.contains("illegal call sequence") || msg.contains("not supported"),
                        "{msg}"
                    );
                }
                assert_eq!(f.phase(), Phase::Error, "{name} in {phase:?}");
                // After fmi2Error, only Reset (or SetFMUstate, FreeInstance) get out.
                assert_eq!(f.step(0.0, 0.01), fmi2Error);
                assert_eq!(f.reset(), fmi2OK);
                assert_eq!(f.phase(), Phase::Instantiated);
            }
        }
    }
    assert!(cases >= 27 * 5);
}

/// An initialized example with u = 1, stepped once from 0 to 0.5: the start of the error-state
/// tests.
fn stepped_once() -> Fmu {
    let f = Fmu::example();
    f.init();
    assert_eq!(f.set_real(&[VR_U], &[1.0]), fmi2OK);
    assert_eq!(f.step(0.0, 0.5), fmi2OK);
    f
}

#[test]
fn after_an_error_a_saved_state_restores_the_run() {
    let f = stepped_once();
    let s = f.get_state();
    let y = f.y();
    assert_eq!(f.step(0.7, 0.5), fmi2Error); // wrong communication point
    f.expect_error("fmi2DoStep");
    assert_eq!(
        f.get_real(VR_Y),
        (fmi2OK, y),
        "readable in the error state, for debugging"
    );
    assert_eq!(f.set_state(s), fmi2OK);
    assert_eq!(f.phase(), Phase::StepComplete);
    assert_eq!(f.y(), y);
    assert_eq!(f.step(0.5, 0.5), fmi2OK);
    f.free_state(s);
}

/// The FMI 2.0 CS table (§4.2.4) in the error state, written here from the standard rather than
/// from the layer's masks: the getters, fmi2SetDebugLogging and every FMU-state function are
/// allowed; a master that kept only serialized bytes recovers without fmi2Reset, also after a
/// deserialization that failed; a state taken in the error state restores the error state.
#[test]
fn the_error_state_allows_getters_logging_and_every_state_function() {
    let f = stepped_once();
    let good = f.get_state();
    let bytes = f.serialize(good);
    f.free_state(good);
    let y = f.y();
    assert_eq!(f.step(0.7, 0.5), fmi2Error); // wrong communication point
    assert_eq!(f.phase(), Phase::Error);

    assert_eq!(f.get_real(VR_Y), (fmi2OK, y));
    let (mut n, mut b) = (0, 0);
    assert_eq!(
        unsafe { api::get_integer(f.c, &VR_N_SUB, 1, &mut n) },
        fmi2OK
    );
    assert_eq!(
        unsafe { api::get_boolean(f.c, &VR_CLAMP, 1, &mut b) },
        fmi2OK
    );
    assert_eq!(unsafe { api::set_debug_logging(f.c, 1, 0, null()) }, fmi2OK);
    // A state of the errored instance: it serializes, and restores the error state.
    let errored = f.get_state();
    let errored_bytes = f.serialize(errored);
    assert_eq!(
        f.phase(),
        Phase::Error,
        "the calls above leave the error state as it is"
    );

    // Bad bytes fail (the instance stays in the error state), then the good ones are accepted.
    let (st, none) = f.deserialize(&bytes[..bytes.len() - 1]);
    assert_eq!((st, none.is_null()), (fmi2Error, true));
    let (st, kept) = f.deserialize(&bytes);
    assert_eq!(st, fmi2OK, "{:?}", f.log.take());
    assert_eq!(f.set_state(kept), fmi2OK);
    assert_eq!(f.phase(), Phase::StepComplete);
    assert_eq!(f.y(), y);
    assert_eq!(
        f.step(0.5, 0.5),
        fmi2OK,
        "the run goes on without fmi2Reset"
    );

    assert_eq!(f.set_state(errored), fmi2OK);
    assert_eq!(f.phase(), Phase::Error);
    let (st, again) = f.deserialize(&errored_bytes);
    assert_eq!(st, fmi2OK);
    assert_eq!(f.set_state(again), fmi2OK);
    assert_eq!(f.phase(), Phase::Error);
    assert_eq!(f.set_state(kept), fmi2OK);
    assert_eq!(f.phase(), Phase::StepComplete);
    // fmi2DoStep and the setters stay refused in the error state.
    assert_eq!(f.step(0.7, 0.5), fmi2Error);
    assert_eq!(f.set_real(&[VR_U], &[2.0]), fmi2Error);
    assert_eq!(f.step(1.0, 0.5), fmi2Error);
    for s in [errored, kept, again] {
        f.free_state(s);
    }
}

/// fmi2FreeInstance frees the FMU states the master still holds (no leak under valgrind); after
/// it, another instance refuses them without dereferencing them.
#[test]
fn free_instance_frees_the_states_it_made() {
    let f = Fmu::example();
    f.init();
    let held: Vec<fmi2FMUstate> = (0..3).map(|_| f.get_state()).collect();
    let (st, from_bytes) = f.deserialize(&f.serialize(held[0]));
    assert_eq!(st, fmi2OK);
    let g = Fmu::example();
    g.init();
    assert_eq!(
        g.set_state(held[1]),
        fmi2OK,
        "a live state of the same model"
    );
    drop(f); // frees all four
    for s in held.into_iter().chain([from_bytes]) {
        assert_eq!(g.reset(), fmi2OK);
        assert_eq!(g.set_state(s), fmi2Error);
        assert!(
            g.expect_error("fmi2SetFMUstate").contains("was freed"),
            "{:?}",
            g.log.errors()
        );
    }
}

// ------------------------------------------------------------------------------------------------
// Variables.

#[test]
fn bad_value_references_and_arrays() {
    let f = in_phase(Phase::StepComplete);
    type Case<'a> = (Box<dyn Fn() -> fmi2Status + 'a>, &'static str, &'static str);
    let cases: Vec<Case> = vec![
        (
            Box::new(|| unsafe {
                api::get_real(f.c, [VR_K, 99].as_ptr(), 2, [0.0; 2].as_mut_ptr())
            }),
            "fmi2GetReal",
            "vr[1] = 99 is not a value reference",
        ),
        (
            Box::new(|| unsafe { api::get_real(f.c, &VR_N_SUB, 1, [0.0].as_mut_ptr()) }),
            "fmi2GetReal",
            "is a Integer variable, not Real",
        ),
        (
            Box::new(|| unsafe { api::get_real(f.c, null(), 1, [0.0].as_mut_ptr()) }),
            "fmi2GetReal",
            "vr is NULL",
        ),
        (
            Box::new(|| unsafe { api::get_real(f.c, &VR_K, 1, null_mut()) }),
            "fmi2GetReal",
            "value is NULL",
        ),
        (
            Box::new(|| unsafe { api::set_real(f.c, &u32::MAX, 1, [1.0].as_ptr()) }),
            "fmi2SetReal",
            "4294967295 is not a value reference",
        ),
        (
            Box::new(|| unsafe {
                let mut s = null();
                api::get_string(f.c, &VR_K, 1, &mut s)
            }),
            "fmi2GetString",
            "not String",
        ),
    ];
    for (call, func, needle) in cases {
        assert_eq!(call(), fmi2Error, "{func} {needle}");
        let m = f.expect_error(func);
        assert!(m.contains(needle), "{m}");
        assert_eq!(f.reset(), fmi2OK);
        f.init();
    }
    // nvr = 0 with NULL arrays is a no-op.
    unsafe {
        assert_eq!(api::get_real(f.c, null(), 0, null_mut()), fmi2OK);
        assert_eq!(api::set_real(f.c, null(), 0, null()), fmi2OK);
        assert_eq!(api::get_boolean(f.c, null(), 0, null_mut()), fmi2OK);
    }
}

#[test]
fn settability_follows_causality_variability_and_state() {
    // (phase, vr, allowed)
    let cases = [
        (Phase::Instantiated, VR_T, true),
        (Phase::Instantiated, VR_U, true),
        (Phase::Instantiated, VR_Y, false),
        (Phase::InitializationMode, VR_T, true),
        (Phase::InitializationMode, VR_Y, false),
        (Phase::StepComplete, VR_T, false), // fixed parameter
        (Phase::StepComplete, VR_Y_START, false),
        (Phase::StepComplete, VR_K, true), // tunable parameter
        (Phase::StepComplete, VR_U, true),
        (Phase::StepComplete, VR_Y, false),
    ];
    for (phase, vr, allowed) in cases {
        let f = in_phase(phase);
        let s = f.set_real(&[vr], &[0.5]);
        if allowed {
            assert_eq!(s, fmi2OK, "{phase:?} {vr}");
            if phase != Phase::Instantiated {
                assert_eq!(f.get_real(vr).1, 0.5); // no fmi2GetXXX before initialization
            }
        } else {
            assert_eq!(s, fmi2Error, "{phase:?} {vr}");
            assert!(
                f.expect_error("fmi2SetReal")
                    .contains("cannot be set in state")
            );
        }
    }
    let f = in_phase(Phase::StepComplete);
    assert_eq!(f.set_integer(&[VR_N_SUB], &[3]), fmi2Error);
    assert!(f.expect_error("fmi2SetInteger").contains("cannot be set"));
    let f = in_phase(Phase::StepComplete);
    assert_eq!(f.set_integer(&[VR_STEPS], &[3]), fmi2Error);
    let f = in_phase(Phase::StepComplete);
    assert_eq!(f.set_boolean(&[VR_CLAMP], &[1]), fmi2OK);
}

#[test]
fn values_are_checked_and_a_rejected_set_changes_nothing() {
    let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
    for x in bad {
        let f = in_phase(Phase::StepComplete);
        assert_eq!(f.set_real(&[VR_K, VR_U], &[3.0, x]), fmi2Error);
        assert!(f.expect_error("fmi2SetReal").contains("not finite"));
        assert_eq!(f.set_state(null_mut()), fmi2Error); // still in error
        assert_eq!(f.reset(), fmi2OK);
        f.init();
        assert_eq!(f.get_real(VR_K).1, 1.0);
    }
    // Outside a variable's range: refused, the message giving the range.
    let outside: [(&str, Call, &str); 3] = [
        (
            "fmi2SetReal",
            |f| f.set_real(&[VR_T], &[0.0]),
            "outside [1e-6, inf]",
        ),
        (
            "fmi2SetInteger",
            |f| f.set_integer(&[VR_N_SUB], &[0]),
            "outside [1, 1000]",
        ),
        (
            "fmi2SetBoolean",
            |f| f.set_boolean(&[VR_CLAMP], &[2]),
            "neither fmi2True",
        ),
    ];
    for (func, set, needle) in outside {
        let f = in_phase(Phase::Instantiated);
        assert_eq!(set(&f), fmi2Error, "{func}");
        assert!(f.expect_error(func).contains(needle), "{func}");
    }
    // A model-level check at exit: clamp with |y_start| > 1.
    let f = in_phase(Phase::Instantiated);
    assert_eq!(f.set_real(&[VR_Y_START], &[2.0]), fmi2OK);
    assert_eq!(f.set_boolean(&[VR_CLAMP], &[1]), fmi2OK);
    assert_eq!(f.enter(), fmi2OK);
    assert_eq!(f.exit(), fmi2Error);
    assert!(
        f.expect_error("fmi2ExitInitializationMode")
            .contains("y_start = 2")
    );
}

#[test]
fn model_warnings_give_fmi2_warning() {
    let f = Fmu::example();
    unsafe { api::set_debug_logging(f.c, 1, 0, null()) };
    assert_eq!(f.set_real(&[VR_K], &[0.0]), fmi2OK);
    assert_eq!(f.enter(), fmi2OK);
    assert_eq!(f.exit(), fmi2Warning);
    assert_eq!(f.phase(), Phase::StepComplete);
    let log = f.log.take();
    assert!(log.iter().any(|(s, c, m)| *s == fmi2Warning
        && c == "logStatusWarning"
        && m.starts_with("fmi2ExitInitializationMode: K = 0")));
}

// ------------------------------------------------------------------------------------------------
// Steps.

#[test]
fn step_arguments_are_checked() {
    let cases: [(f64, f64, &str); 6] = [
        (0.0, 0.0, "must be finite and > 0"),
        (0.0, -0.1, "must be finite and > 0"),
        (0.0, f64::NAN, "must be finite and > 0"),
        (f64::NAN, 0.1, "not finite"),
        (0.5, 0.1, "is not the current time"),
        (0.0, 1.5, "past the stop time"),
    ];
    for (t, h, needle) in cases {
        let f = Fmu::example();
        assert_eq!(f.setup(Some(1.0)), fmi2OK);
        assert_eq!(f.enter(), fmi2OK);
        assert_eq!(f.exit(), fmi2OK);
        assert_eq!(f.step(t, h), fmi2Error, "{t} {h}");
        let m = f.expect_error("fmi2DoStep");
        assert!(m.contains(needle), "{m}");
        let mut last = -1.0;
        assert_eq!(f.reset(), fmi2OK);
        f.init();
        unsafe { api::get_real_status(f.c, fmi2LastSuccessfulTime, &mut last) };
        assert_eq!(last, 0.0);
    }
    // Accumulated rounding in t is tolerated; reaching the stop time exactly is fine; an
    // enormous step without stop time is the model's business.
    let f = Fmu::example();
    assert_eq!(f.setup(Some(1.0)), fmi2OK);
    assert_eq!(f.enter(), fmi2OK);
    assert_eq!(f.exit(), fmi2OK);
    let mut t = 0.0;
    for _ in 0..10 {
        assert_eq!(f.step(t, 0.1), fmi2OK);
        t += 0.1;
    }
    assert_ne!(t, 1.0);
    let mut last = 0.0;
    assert_eq!(
        unsafe { api::get_real_status(f.c, fmi2LastSuccessfulTime, &mut last) },
        fmi2OK
    );
    assert!((last - 1.0).abs() < 1e-12);
    let f = Fmu::example();
    f.init();
    assert_eq!(f.set_real(&[VR_U], &[1.0]), fmi2OK);
    assert_eq!(f.step(0.0, 1e6), fmi2OK);
    assert_eq!(f.y(), 1.0);
}

#[test]
fn model_errors_and_panics_become_fmi2_error() {
    let f = Fmu::new(&FAULTY);
    f.init();
    assert_eq!(f.set_real(&[0], &[7.0]), fmi2OK);
    assert_eq!(f.step(0.0, 0.1), fmi2Error);
    assert!(
        f.expect_error("fmi2DoStep")
            .contains("seven is not allowed")
    );
    assert_eq!(f.reset(), fmi2OK);
    f.init();
    assert_eq!(f.set_real(&[0], &[13.0]), fmi2OK);
    assert_eq!(f.step(0.0, 0.1), fmi2Error);
    let m = f.expect_error("fmi2DoStep");
    assert!(m.contains("panic caught") && m.contains("thirteen"), "{m}");
    assert_eq!(f.phase(), Phase::Error);
    assert_eq!(f.reset(), fmi2OK);
    f.init();
    assert_eq!(f.step(0.0, 0.1), fmi2OK);
}

/// A panic while recovering an instance (fmi2Reset, fmi2SetFMUstate) leaves it fatal and returns
/// fmi2Fatal, logged once under logStatusFatal; from there every call is refused with the one
/// fatal-state message, and fmi2FreeInstance still frees it.
#[test]
fn a_panic_while_recovering_leaves_the_instance_fatal() {
    let fatal_calls = |f: &Fmu| {
        let calls: [(&str, Call); 4] = [
            ("fmi2DoStep", |f| f.step(0.0, 0.1)),
            ("fmi2Reset", |f| f.reset()),
            ("fmi2SetFMUstate", |f| f.set_state(null_mut())),
            ("fmi2GetReal", |f| f.get_real(1).0),
        ];
        for (name, call) in calls {
            assert_eq!(call(f), fmi2Error, "{name}");
            let m = f.expect_error(name);
            assert!(
                m.ends_with(
                    "the instance is in the fatal state: only fmi2FreeInstance is possible"
                ),
                "{m}"
            );
            assert_eq!(f.phase(), Phase::Fatal, "{name}");
        }
    };
    // fmi2Reset: the new model's construction panics.
    let f = Fmu::new(&FAULTY);
    f.init();
    PANIC_ON_CREATE.set(true);
    let status = f.reset();
    PANIC_ON_CREATE.set(false);
    assert_eq!(status, fmi2Fatal);
    assert_eq!(f.phase(), Phase::Fatal);
    let fatal: Vec<_> = f
        .log
        .take()
        .into_iter()
        .filter(|(s, ..)| *s == fmi2Fatal)
        .collect();
    assert_eq!(fatal.len(), 1, "{fatal:?}");
    assert_eq!(fatal[0].1, "logStatusFatal");
    assert!(
        fatal[0]
            .2
            .starts_with("fmi2Reset: internal error (panic caught): construction forbidden"),
        "{fatal:?}"
    );
    fatal_calls(&f);
    drop(f);

    // fmi2SetFMUstate: restoring copies the state's model, and the copy panics.
    let f = Fmu::new(&FAULTY);
    f.init();
    let s = f.get_state();
    PANIC_ON_CLONE.set(true);
    let status = f.set_state(s);
    PANIC_ON_CLONE.set(false);
    assert_eq!(status, fmi2Fatal);
    assert_eq!(f.phase(), Phase::Fatal);
    let m = f.log.errors().pop().unwrap_or_default();
    assert!(
        m.starts_with("fmi2SetFMUstate: internal error (panic caught): cloning forbidden"),
        "{m}"
    );
    fatal_calls(&f);
    drop(f); // frees the state too

    // The same panic outside a recovery (fmi2GetFMUstate copies the model) is an fmi2Error.
    let f = Fmu::new(&FAULTY);
    f.init();
    let mut s: fmi2FMUstate = null_mut();
    PANIC_ON_CLONE.set(true);
    let status = unsafe { api::get_fmu_state(f.c, &mut s) };
    PANIC_ON_CLONE.set(false);
    assert_eq!(status, fmi2Error);
    assert!(s.is_null());
    assert!(f.expect_error("fmi2GetFMUstate").contains("panic caught"));
    assert_eq!(f.phase(), Phase::Error);
    assert_eq!(f.reset(), fmi2OK);
}

/// A panic in fmi2Instantiate (the model's construction) is caught: NULL, and the error logged.
#[test]
fn a_panic_in_instantiate_returns_null_and_is_logged() {
    let log = Log::default();
    PANIC_ON_CREATE.set(true);
    let c = instantiate_cs(&log, &FAULTY);
    PANIC_ON_CREATE.set(false);
    assert!(c.is_null());
    let errors = log.errors();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(
        errors[0]
            .starts_with("fmi2Instantiate: internal error (panic caught): construction forbidden"),
        "{errors:?}"
    );
}

// ------------------------------------------------------------------------------------------------
// The hot path allocates nothing.

thread_local! {
    /// Heap allocations counted on this thread while `COUNTING` is set (by [`allocations_in`]).
    static ALLOCATED: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
    static COUNTING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// The system allocator, counting the allocations of the threads that ask ([`allocations_in`]).
struct CountingAllocator;

// SAFETY: forwards to the system allocator unchanged.
unsafe impl std::alloc::GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        if COUNTING.get() {
            ALLOCATED.set(ALLOCATED.get() + 1);
        }
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn dealloc(&self, p: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(p, layout) }
    }
    unsafe fn realloc(&self, p: *mut u8, layout: std::alloc::Layout, size: usize) -> *mut u8 {
        if COUNTING.get() {
            ALLOCATED.set(ALLOCATED.get() + 1);
        }
        unsafe { std::alloc::System.realloc(p, layout, size) }
    }
}

#[global_allocator]
static COUNTING_ALLOCATOR: CountingAllocator = CountingAllocator;

fn allocations_in(f: impl FnOnce()) -> usize {
    ALLOCATED.set(0);
    COUNTING.set(true);
    f();
    COUNTING.set(false);
    ALLOCATED.get()
}

/// A master's step through the frame (fmi2SetReal, fmi2DoStep, fmi2GetReal, logging off)
/// allocates nothing once the instance is built; the counter does see an allocation.
#[test]
fn a_step_through_the_frame_allocates_nothing() {
    assert_eq!(
        allocations_in(|| drop(std::hint::black_box(vec![1u8; 8]))),
        1
    );
    let f = Fmu::example();
    f.init();
    let h = 0.01;
    let mut t = 0.0;
    let n = allocations_in(|| {
        for k in 0..100 {
            assert_eq!(f.set_real(&[VR_U], &[k as f64 * 0.01]), fmi2OK);
            assert_eq!(f.step(t, h), fmi2OK);
            t += h;
            let (s, y) = f.get_real(VR_Y);
            assert_eq!(s, fmi2OK);
            std::hint::black_box(y);
        }
    });
    assert_eq!(n, 0, "{n} allocations in 100 steps");
}

/// The value a caught panic returns comes from the return type (`PanicOrDefault`).
#[test]
fn the_panic_fallback_is_chosen_by_the_return_type() {
    use api::PanicOrDefault;
    assert_eq!(<fmi2Status as PanicOrDefault>::PANICKED, fmi2Error);
    assert_eq!(<fmi2Status as PanicOrDefault>::PANICKED_FATAL, fmi2Fatal);
    assert!(<fmi2Component as PanicOrDefault>::PANICKED.is_null());
    assert!(<*const c_char as PanicOrDefault>::PANICKED.is_null());
}

// ------------------------------------------------------------------------------------------------
// FMU states.

fn run(f: &Fmu, t0: f64, n: usize) -> Vec<u64> {
    let mut out = Vec::new();
    for i in 0..n {
        let t = t0 + i as f64 * 0.01;
        assert_eq!(f.set_real(&[VR_U], &[(3.0 * t).sin()]), fmi2OK);
        assert_eq!(f.step(t, 0.01), fmi2OK);
        out.push(f.y().to_bits());
    }
    out
}

/// An initialized example that ran `n` samples of [`run`] from t = 0.
fn ran(n: usize) -> Fmu {
    let f = Fmu::example();
    f.init();
    run(&f, 0.0, n);
    f
}

#[test]
fn get_set_state_round_trip_is_bit_exact() {
    let f = ran(10);
    let s = f.get_state();
    let a = run(&f, 0.1, 20);
    assert_eq!(f.set_state(s), fmi2OK);
    let b = run(&f, 0.1, 20);
    assert_eq!(a, b);
    // Reusing *FMUstate overwrites it in place.
    let mut s2 = s;
    assert_eq!(unsafe { api::get_fmu_state(f.c, &mut s2) }, fmi2OK);
    assert_eq!(s2, s);
    assert_eq!(f.set_state(s), fmi2OK);
    assert_eq!(run(&f, 0.3, 1).len(), 1);
    f.free_state(s);
}

#[test]
fn serialized_state_restores_in_a_fresh_instance() {
    let f = Fmu::example();
    assert_eq!(f.set_real(&[VR_T], &[0.3]), fmi2OK);
    f.init();
    run(&f, 0.0, 10);
    let s = f.get_state();
    let bytes = f.serialize(s);
    let a = run(&f, 0.1, 20);
    let g = Fmu::example();
    let (st, s2) = g.deserialize(&bytes);
    assert_eq!(st, fmi2OK, "{:?}", g.log.take());
    assert_eq!(g.set_state(s2), fmi2OK);
    assert_eq!(g.phase(), Phase::StepComplete);
    assert_eq!(run(&g, 0.1, 20), a);
    // The serialization of a deserialized state is the same bytes.
    assert_eq!(g.serialize(s2), bytes);
    f.free_state(s);
    g.free_state(s2);
}

#[test]
fn garbage_truncated_corrupted_and_foreign_states_are_rejected() {
    let f = ran(3);
    let s = f.get_state();
    let good = f.serialize(s);
    f.free_state(s);
    let other = Fmu::new(&FAULTY);
    other.init();
    let os = other.get_state();
    let foreign = other.serialize(os);

    let mut cases: Vec<(Vec<u8>, &str)> = vec![
        (vec![], "too short"),
        (vec![0xAB; 200], "bad magic"),
        (good[..good.len() - 1].to_vec(), "truncated"),
        (good[..40].to_vec(), "truncated"),
        (foreign.clone(), "another model"),
    ];
    let mut version = good.clone();
    version[8] = 9;
    cases.push((version, "format version 9"));
    for i in [36, 50, good.len() - 2] {
        let mut c = good.clone();
        c[i] ^= 0x10;
        cases.push((c, "checksum"));
    }
    // A valid checksum over inconsistent times (payload: phase u8 at 36, then the f64s time,
    // start time, the stop-defined byte, stop time, last successful time).
    let times = |time: f64, start: f64, stop: Option<f64>, last: f64| {
        let mut c = good.clone();
        c[37..45].copy_from_slice(&time.to_le_bytes());
        c[45..53].copy_from_slice(&start.to_le_bytes());
        c[53] = u8::from(stop.is_some());
        c[54..62].copy_from_slice(&stop.unwrap_or(0.0).to_le_bytes());
        c[62..70].copy_from_slice(&last.to_le_bytes());
        let n = c.len() - 4;
        let crc = super::state::crc32(&c[..n]);
        c[n..].copy_from_slice(&crc.to_le_bytes());
        c
    };
    let t = f64::from_le_bytes(good[37..45].try_into().unwrap());
    assert!(t > 0.0, "the state was taken after some steps");
    cases.push((times(t, 0.0, None, t + 0.01), "is after the time"));
    cases.push((times(t, 0.0, Some(t / 2.0), t), "is after the stop time"));
    cases.push((times(t, t / 2.0, None, t / 4.0), "is before the start time"));
    // The same layout writes consistent times that are accepted, so the cases above fail only
    // for their times.
    let g = Fmu::example();
    let (st, ok) = g.deserialize(&times(t, 0.0, Some(2.0 * t), t));
    assert_eq!(st, fmi2OK, "{:?}", g.log.take());
    g.free_state(ok);
    for (bytes, needle) in cases {
        let g = Fmu::example();
        let (st, s) = g.deserialize(&bytes);
        assert_eq!(st, fmi2Error, "{needle}");
        assert!(s.is_null());
        let m = g.expect_error("fmi2DeSerializeFMUstate");
        assert!(m.contains(needle), "{needle}: {m}");
    }
    // Size mismatch when serializing; a state of another model given to SetFMUstate.
    let g = Fmu::example();
    let s = g.get_state();
    let mut buf = vec![0u8; 4];
    assert_eq!(
        unsafe { api::serialize_fmu_state(g.c, s, buf.as_mut_ptr() as *mut c_char, 4) },
        fmi2Error
    );
    assert!(g.expect_error("fmi2SerializeFMUstate").contains("size = 4"));
    assert_eq!(g.reset(), fmi2OK);
    assert_eq!(g.set_state(os), fmi2Error);
    assert!(g.expect_error("fmi2SetFMUstate").contains("another model"));
    g.free_state(s);
    other.free_state(os);
}

// ------------------------------------------------------------------------------------------------
// Reset, logging, threads.

#[test]
fn reset_returns_to_start_values() {
    let f = Fmu::example();
    assert_eq!(f.set_real(&[VR_T, VR_Y_START], &[2.0, 0.5]), fmi2OK);
    assert_eq!(f.setup(Some(3.0)), fmi2OK);
    f.init();
    run(&f, 0.0, 5);
    assert_eq!(f.reset(), fmi2OK);
    assert_eq!(f.phase(), Phase::Instantiated);
    assert_eq!(f.enter(), fmi2OK);
    assert_eq!(f.get_real(VR_T).1, 1.0);
    assert_eq!(f.get_real(VR_Y_START).1, 0.0);
    assert_eq!(f.exit(), fmi2OK);
    // The stop time was reset too: a long step is fine.
    assert_eq!(f.step(0.0, 10.0), fmi2OK);
}

#[test]
fn debug_logging_categories_are_honoured() {
    let f = Fmu::example(); // loggingOn = false: errors only
    assert_eq!(f.setup(None), fmi2OK);
    assert!(f.log.take().is_empty());
    let on = |cats: &[&CStr], v| {
        let ptrs: Vec<_> = cats.iter().map(|c| c.as_ptr()).collect();
        unsafe { api::set_debug_logging(f.c, v, ptrs.len(), ptrs.as_ptr()) }
    };
    assert_eq!(on(&[c"logCalls"], 1), fmi2OK);
    assert_eq!(f.enter(), fmi2OK);
    let l = f.log.take();
    assert!(l.iter().any(|(s, c, m)| *s == fmi2OK
        && c == "logCalls"
        && m == "fmi2EnterInitializationMode: fmi2OK"));
    // Errors can be silenced explicitly.
    assert_eq!(on(&[c"logStatusError", c"logCalls"], 0), fmi2OK);
    assert_eq!(f.step(0.0, 1.0), fmi2Error);
    assert!(f.log.take().is_empty());
    assert_eq!(f.reset(), fmi2OK);
    // All on with nCategories = 0; unknown category is an error that names it.
    unsafe { api::set_debug_logging(f.c, 1, 0, null()) };
    assert_eq!(on(&[c"logCalls", c"logEverything"], 1), fmi2Error);
    let m = f.expect_error("fmi2SetDebugLogging");
    assert!(m.contains("\"logEverything\" is not a log category"));
    assert_eq!(f.reset(), fmi2OK);
    let p = [null()];
    assert_eq!(
        unsafe { api::set_debug_logging(f.c, 1, 1, p.as_ptr()) },
        fmi2Error
    );
    assert_eq!(f.reset(), fmi2OK);
    assert_eq!(
        unsafe { api::set_debug_logging(f.c, 1, 2, null()) },
        fmi2Error
    );
    // A message with printf directives is passed as data.
    let g = Fmu::example();
    let mut x = 0.0;
    assert_eq!(unsafe { api::get_real(g.c, &VR_K, 1, &mut x) }, fmi2Error);
    assert!(!g.expect_error("fmi2GetReal").is_empty());
}

#[test]
fn status_queries() {
    let f = in_phase(Phase::StepComplete);
    assert_eq!(f.step(0.0, 0.25), fmi2OK);
    let mut t = 0.0;
    assert_eq!(
        unsafe { api::get_real_status(f.c, fmi2LastSuccessfulTime, &mut t) },
        fmi2OK
    );
    assert_eq!(t, 0.25);
    let mut b = 1;
    assert_eq!(
        unsafe { api::get_boolean_status(f.c, fmi2Terminated, &mut b) },
        fmi2OK
    );
    assert_eq!(b, fmi2False);
    let mut s = fmi2OK;
    assert_eq!(
        unsafe { api::get_status(f.c, fmi2DoStepStatus, &mut s) },
        fmi2Discard
    );
    assert_eq!(f.phase(), Phase::StepComplete);
    assert_eq!(unsafe { api::get_real_status(f.c, 42, &mut t) }, fmi2Error);
    assert!(
        f.expect_error("fmi2GetRealStatus")
            .contains("42 is not an fmi2StatusKind")
    );
    let f = in_phase(Phase::StepComplete);
    assert_eq!(
        unsafe { api::get_real_status(f.c, fmi2LastSuccessfulTime, null_mut()) },
        fmi2Error
    );
    assert!(
        f.expect_error("fmi2GetRealStatus")
            .contains("value is NULL")
    );
}

#[test]
fn many_instances_in_threads_match_one_alone() {
    let alone = {
        let f = Fmu::example();
        f.init();
        run(&f, 0.0, 200)
    };
    let fmus: Vec<Fmu> = (0..16).map(|_| Fmu::example()).collect();
    let results = std::thread::scope(|s| {
        let handles: Vec<_> = fmus
            .chunks(2)
            .map(|pair| {
                s.spawn(move || {
                    for f in pair {
                        f.init();
                    }
                    // Interleave the two instances of this thread.
                    let mut r = vec![Vec::new(); pair.len()];
                    for i in 0..200 {
                        for (k, f) in pair.iter().enumerate() {
                            r[k].extend(run_one(f, i));
                        }
                    }
                    r
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect::<Vec<_>>()
    });
    assert_eq!(results.len(), 16);
    for r in results {
        assert_eq!(r, alone);
    }
}

fn run_one(f: &Fmu, i: usize) -> Vec<u64> {
    let t = i as f64 * 0.01;
    assert_eq!(f.set_real(&[VR_U], &[(3.0 * t).sin()]), fmi2OK);
    assert_eq!(f.step(t, 0.01), fmi2OK);
    vec![f.y().to_bits()]
}

#[test]
fn crc32_matches_the_standard_check_value() {
    assert_eq!(super::state::crc32(b"123456789"), 0xCBF4_3926);
}

/// A pointer that is not an instance of this library (a zeroed buffer larger than an instance)
/// is refused by its magic number, never used as one: every call returns fmi2Error and
/// fmi2FreeInstance leaves the buffer alone (without the check, the calls read a model pointer of
/// zeros and fmi2FreeInstance frees memory the library never allocated).
#[test]
fn a_foreign_handle_is_refused_by_its_magic() {
    let mut buf = vec![0u64; 4096];
    let c = buf.as_mut_ptr() as fmi2Component;
    unsafe {
        assert_eq!(api::do_step(c, 0.0, 1e-3, 0), fmi2Error);
        assert_eq!(api::terminate(c), fmi2Error);
        assert_eq!(api::reset(c), fmi2Error);
        let mut x = 0.0;
        assert_eq!(api::get_real(c, &0, 1, &mut x), fmi2Error);
        api::free_instance(c);
    }
    assert!(
        buf.iter().all(|w| *w == 0),
        "the foreign buffer was written"
    );
}
