//! The implementation of every FMI 2.0 CS function, generic over the registered models. The
//! `fmi2*` symbols themselves are defined by [`crate::export_fmi2!`], each forwarding here.
//!
//! # Safety
//! Every function takes the pointers of the C API. Beyond NULL, which is checked, they must be
//! what the FMI 2.0 standard says: an `fmi2Component` returned by [`instantiate`] and not freed,
//! arrays of at least `nvr` elements, strings NUL-terminated, an `fmi2FMUstate` returned by this
//! library for the same instance and not freed. (A handle is also checked against a magic number,
//! which catches some, not all, foreign pointers. An `fmi2FMUstate` is never dereferenced unless
//! it is in the registry of live states, so a freed, foreign or forged one is always refused.)
#![allow(clippy::missing_safety_doc)]

use super::LOG_CATEGORIES;
use super::model::{
    BaseType, ModelEntry, ModelInfo, SetWhen, Variable, Warnings, read_reals, write_reals,
};
/// What an `fmi2FMUstate` points to: its extra the last successful time.
type Snapshot = super::state::Snapshot<f64>;
use super::types::*;
use super::xml::fnv1a_128;
use crate::resources::{Registry as Models, resource_dir};
use eka_engine::fmi::{CAT_ERROR, c_str, c_string_lossy};
use eka_engine::instance::{Checks, Logging, Lookup, Times, check_instance_name};
use eka_engine::state::{self as fmu_state, LiveStates, Stateful};
use eka_engine::{ERROR_STATE, FATAL_STATE, Framed};
use std::ffi::{CStr, CString, c_char};
use std::sync::{Mutex, MutexGuard};

// ------------------------------------------------------------------------------------------------
// States and the masks of allowed states per function.

/// The states of the CS state machine that this (synchronous) implementation can be in.
/// stepInProgress, stepFailed and stepCanceled never occur: fmi2DoStep never returns fmi2Pending
/// or fmi2Discard.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    Instantiated = 1 << 0,
    InitializationMode = 1 << 1,
    StepComplete = 1 << 2,
    StepInProgress = 1 << 3,
    Terminated = 1 << 4,
    Error = ERROR_STATE as isize,
    Fatal = FATAL_STATE as isize,
}

impl Phase {
    /// Every state, fatal last.
    pub const ALL: [Phase; 7] = [
        Phase::Instantiated,
        Phase::InitializationMode,
        Phase::StepComplete,
        Phase::StepInProgress,
        Phase::Terminated,
        Phase::Error,
        Phase::Fatal,
    ];

    fn name(self) -> &'static str {
        (PHASES.iter().find(|p| p.0 == self as u32)).map_or("fatal", |p| p.1)
    }
}

const INST: u32 = Phase::Instantiated as u32;
const INIT: u32 = Phase::InitializationMode as u32;
const STEP: u32 = Phase::StepComplete as u32;
const PROG: u32 = Phase::StepInProgress as u32;
const TERM: u32 = Phase::Terminated as u32;
const ERR: u32 = Phase::Error as u32;

/// The states a mask can allow (none allows the fatal one) with their names.
const PHASES: &[(u32, &str)] = &[
    (INST, "instantiated"),
    (INIT, "initializationMode"),
    (STEP, "stepComplete"),
    (PROG, "stepInProgress"),
    (TERM, "terminated"),
    (ERR, "error"),
];

/// Allowed states per function: the FMI 2.0 CS table of §4.2.4 (the Reference FMUs' masks). In
/// the error state the getters, the FMU-state functions and fmi2SetDebugLogging stay allowed
/// ("values retrieved are for debugging"), so that a master can inspect the instance and recover
/// it from a state or from serialized bytes it kept.
pub mod mask {
    use super::*;
    pub const SET_DEBUG_LOGGING: u32 = INST | INIT | STEP | TERM | ERR;
    pub const SETUP_EXPERIMENT: u32 = INST;
    pub const ENTER_INITIALIZATION_MODE: u32 = INST;
    pub const EXIT_INITIALIZATION_MODE: u32 = INIT;
    pub const TERMINATE: u32 = STEP;
    pub const RESET: u32 = INST | INIT | STEP | TERM | ERR;
    pub const GET: u32 = INIT | STEP | TERM | ERR;
    pub const SET: u32 = INST | INIT | STEP;
    pub const GET_FMU_STATE: u32 = INST | INIT | STEP | TERM | ERR;
    pub const SET_FMU_STATE: u32 = INST | INIT | STEP | TERM | ERR;
    pub const FREE_FMU_STATE: u32 = INST | INIT | STEP | TERM | ERR;
    pub const SERIALIZE: u32 = INST | INIT | STEP | TERM | ERR;
    pub const DIRECTIONAL_DERIVATIVE: u32 = INIT | STEP | TERM | ERR;
    pub const SET_REAL_INPUT_DERIVATIVES: u32 = INST | INIT | STEP;
    pub const GET_REAL_OUTPUT_DERIVATIVES: u32 = STEP | TERM | ERR;
    pub const DO_STEP: u32 = STEP;
    pub const CANCEL_STEP: u32 = PROG;
    pub const GET_STATUS: u32 = STEP | PROG | TERM;
}

// ------------------------------------------------------------------------------------------------
// Instances and logging.

/// A communication point matches the FMU's time when within this relative tolerance (scaled by
/// max(1, |t|)); the engine's, the same in both standards.
pub use eka_engine::fmi::TIME_TOLERANCE;
pub(crate) use eka_engine::fmi::time_tol;

/// What an `fmi2Component` points to.
#[repr(C)]
pub struct Instance {
    /// First, for the engine's handle check ([`eka_engine::find`]).
    magic: u64,
    entry: &'static ModelEntry,
    /// `entry.info()` and its index by value reference, looked up once at instantiation.
    info: &'static ModelInfo,
    lookup: &'static Lookup<BaseType>,
    guid_hash: u128,
    name: CString,
    logger: fmi2CallbackLogger,
    env: fmi2ComponentEnvironment,
    logging: Logging,
    phase: Phase,
    times: Times,
    last_successful_time: f64,
    model: Box<dyn super::Model>,
}

/// The look-up of the fast path of every get and set ([`Lookup`]) of a model table, built at
/// the first instantiation of its model and kept for the process (as the table is).
fn lookup_of(info: &'static ModelInfo) -> &'static Lookup<BaseType> {
    type Lookups = Vec<(usize, &'static Lookup<BaseType>)>;
    static LOOKUPS: Mutex<Lookups> = Mutex::new(Vec::new());
    let key = info as *const ModelInfo as usize;
    // Consistent after any panic (one push).
    let mut all = LOOKUPS.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(&(_, l)) = all.iter().find(|(k, _)| *k == key) {
        return l;
    }
    let vrs: Vec<u32> = info.variables.iter().map(|v| v.value_reference).collect();
    let when = [
        (INST, SetWhen::Instantiated),
        (INIT, SetWhen::Initialization),
        (STEP, SetWhen::Stepping),
    ];
    let checks =
        (info.variables.iter()).map(|v| v.checks(v.base_type(), (v.value_reference, 1), &when));
    let l: &'static Lookup<BaseType> = Box::leak(Box::new(Lookup::new(&vrs, checks.collect())));
    all.push((key, l));
    l
}

/// Call the host's logger, the text as the argument of a `"%s"` format.
fn emit(
    logger: fmi2CallbackLogger,
    env: fmi2ComponentEnvironment,
    name: &CStr,
    status: fmi2Status,
    category: usize,
    message: &str,
) {
    if let Some(log) = logger {
        let cat = c_string_lossy(LOG_CATEGORIES[category].name);
        let msg = c_string_lossy(message);
        // SAFETY: the host's logger, called with valid NUL-terminated strings and a format that
        // consumes exactly the one string argument given.
        unsafe {
            log(
                env,
                name.as_ptr(),
                status,
                cat.as_ptr(),
                c"%s".as_ptr(),
                msg.as_ptr(),
            )
        };
    }
}

impl Instance {
    pub fn phase(&self) -> Phase {
        self.phase
    }
}

// ------------------------------------------------------------------------------------------------
// The call frame: one per export, inside the engine's one panic boundary.

/// What an export returns when a panic was caught in it, chosen by its return type (the
/// engine's, after rustls-ffi's `PanicOrDefault`): fmi2Error, or fmi2Fatal for a panic that left
/// the instance fatal; NULL for a pointer (fmi2Instantiate's `fmi2Component`, the
/// `*const c_char` of fmi2GetTypesPlatform and fmi2GetVersion); nothing for `()`
/// (fmi2FreeInstance).
pub use eka_engine::PanicOrDefault;

// The frame of the exports without an instance (fmi2GetTypesPlatform, fmi2GetVersion,
// fmi2FreeInstance): there is nobody to tell of a panic.
use eka_engine::guard as boundary;

impl Framed for Instance {
    type Status = fmi2Status;
    const OK: fmi2Status = fmi2Status::fmi2OK;
    const OK_NAME: &'static str = "fmi2OK";
    const WARNING: fmi2Status = fmi2Status::fmi2Warning;
    const ERROR: fmi2Status = fmi2Status::fmi2Error;
    const FATAL: fmi2Status = fmi2Status::fmi2Fatal;
    const MAGIC: u64 = 0x454B_4146_4D49_3249; // "EKAFMI2I"
    const PHASES: &'static [(u32, &'static str)] = PHASES;
    const IN_ERROR: &'static str = "illegal call sequence: the instance is in the error state \
        after an fmi2Error; only fmi2Reset, the FMU-state functions, the getters, \
        fmi2SetDebugLogging and fmi2FreeInstance are possible";
    const IN_FATAL: &'static str =
        "the instance is in the fatal state: only fmi2FreeInstance is possible";

    eka_engine::framed_state!(Phase);

    fn emit(&self, status: fmi2Status, category: usize, message: &str) {
        emit(self.logger, self.env, &self.name, status, category, message);
    }
}

// `call(c, func, mask, body)`: the frame of every instance function that does not recover the
// instance (fmi2Reset and fmi2SetFMUstate call the engine's frame with `recovers`).
eka_engine::instance_call!(Instance);

// ------------------------------------------------------------------------------------------------
// Inquire platform and version; instantiation.

pub fn get_types_platform() -> *const c_char {
    boundary(|| TYPES_PLATFORM.as_ptr())
}

pub fn get_version() -> *const c_char {
    boundary(|| VERSION.as_ptr())
}

#[allow(clippy::too_many_arguments)]
pub unsafe fn instantiate(
    registry: &'static Models,
    instance_name: fmi2String,
    fmu_type: fmi2Type,
    fmu_guid: fmi2String,
    resource_location: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    logging_on: fmi2Boolean,
) -> fmi2Component {
    // The host's callbacks and the instance name: where a refusal or a caught panic is told.
    let host = || {
        if functions.is_null() {
            return None; // nobody to tell
        }
        // SAFETY: non-NULL, a struct of the C layout per the contract; copied, not kept.
        let f = unsafe { *functions };
        let raw_name = unsafe { c_str(instance_name) };
        Some((f, c_string_lossy(raw_name.unwrap_or("")), raw_name))
    };
    let tell = |(f, name, _): &(fmi2CallbackFunctions, CString, _), msg: &str| {
        let text = format!("fmi2Instantiate: {msg}");
        let (logger, env) = (f.logger, f.componentEnvironment);
        emit(logger, env, name, fmi2Status::fmi2Error, CAT_ERROR, &text);
    };
    // The checks of fmi2Instantiate, in order, and the new instance.
    let make = |(f, name, raw_name): &(fmi2CallbackFunctions, CString, Option<&str>)| {
        check_instance_name(*raw_name, instance_name)?;
        if fmu_type != fmi2CoSimulation {
            return Err(format!(
                "fmuType {fmu_type} is not supported: this FMU implements Co-Simulation \
                 (fmi2CoSimulation = 1) only"
            ));
        }
        let Some(guid) = (unsafe { c_str(fmu_guid) }) else {
            return Err("fmuGUID is NULL or not valid UTF-8".into());
        };
        let entry = match registry {
            Models::Models(models) => {
                let Some(entry) = models.iter().copied().find(|e| e.guid() == guid) else {
                    let known: Vec<String> = models
                        .iter()
                        .map(|e| format!("{} {}", e.info().model_identifier, e.guid()))
                        .collect();
                    return Err(format!(
                        "fmuGUID \"{guid}\" matches no model of this binary (its models: {}); \
                         the modelDescription.xml and the binary do not belong together",
                        known.join(", ")
                    ));
                };
                entry
            }
            Models::Resources(load) => {
                let Some(uri) = (unsafe { c_str(resource_location) }) else {
                    return Err(
                        "fmuResourceLocation is NULL or not valid UTF-8: this library reads its \
                         model from the FMU's resources"
                            .into(),
                    );
                };
                let entry = load(&resource_dir(uri)?)?;
                if entry.guid() != guid {
                    return Err(format!(
                        "fmuGUID \"{guid}\" matches no model of this binary: the model in \
                         {uri} is {} with GUID {}; the modelDescription.xml and the resources do \
                         not belong together",
                        entry.info().model_identifier,
                        entry.guid()
                    ));
                }
                entry
            }
        };
        let info = entry.info();
        super::check_table(info)?;
        let inst = Box::new(Instance {
            magic: <Instance as Framed>::MAGIC,
            entry,
            info,
            lookup: lookup_of(info),
            guid_hash: fnv1a_128(entry.guid().as_bytes()),
            name: name.clone(),
            logger: f.logger,
            env: f.componentEnvironment,
            logging: Logging::new(logging_on != fmi2False),
            phase: Phase::Instantiated,
            times: Times::default(),
            last_successful_time: 0.0,
            model: entry.create(),
        });
        inst.log(
            fmi2Status::fmi2OK,
            format_args!("fmi2Instantiate: {} instantiated", info.model_identifier),
        );
        Ok(Box::into_raw(inst) as fmi2Component)
    };
    eka_engine::instantiate(host, make, tell)
}

pub unsafe fn free_instance(c: fmi2Component) {
    // SAFETY: as every export's handle (the module's contract).
    unsafe { fmu_state::free_instance::<Instance>(c) }
}

pub unsafe fn set_debug_logging(
    c: fmi2Component,
    logging_on: fmi2Boolean,
    n_categories: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    unsafe {
        call(c, "fmi2SetDebugLogging", mask::SET_DEBUG_LOGGING, |inst| {
            let on = logging_on != fmi2False;
            (inst
                .logging
                .set(&LOG_CATEGORIES, on, n_categories, categories))
            .map(|()| fmi2Status::fmi2OK)
        })
    }
}

// ------------------------------------------------------------------------------------------------
// Initialization, termination, reset.

pub unsafe fn setup_experiment(
    c: fmi2Component,
    _tolerance_defined: fmi2Boolean,
    _tolerance: fmi2Real,
    start_time: fmi2Real,
    stop_time_defined: fmi2Boolean,
    stop_time: fmi2Real,
) -> fmi2Status {
    unsafe {
        call(c, "fmi2SetupExperiment", mask::SETUP_EXPERIMENT, |inst| {
            let defined = stop_time_defined != fmi2False;
            inst.times = Times::experiment(start_time, defined, stop_time)?;
            inst.last_successful_time = start_time;
            Ok(fmi2Status::fmi2OK)
        })
    }
}

pub unsafe fn enter_initialization_mode(c: fmi2Component) -> fmi2Status {
    unsafe {
        call(
            c,
            "fmi2EnterInitializationMode",
            mask::ENTER_INITIALIZATION_MODE,
            |inst| {
                inst.model.enter_initialization()?;
                inst.phase = Phase::InitializationMode;
                Ok(fmi2Status::fmi2OK)
            },
        )
    }
}

pub unsafe fn exit_initialization_mode(c: fmi2Component) -> fmi2Status {
    unsafe {
        call(
            c,
            "fmi2ExitInitializationMode",
            mask::EXIT_INITIALIZATION_MODE,
            |inst| {
                let mut w = Warnings::default();
                inst.model
                    .exit_initialization(inst.times.start_time, &mut w)?;
                inst.phase = Phase::StepComplete;
                inst.times.time = inst.times.start_time;
                inst.last_successful_time = inst.times.start_time;
                Ok(inst.warnings("fmi2ExitInitializationMode", &w.0))
            },
        )
    }
}

pub unsafe fn terminate(c: fmi2Component) -> fmi2Status {
    unsafe {
        call(c, "fmi2Terminate", mask::TERMINATE, |inst| {
            inst.phase = Phase::Terminated;
            Ok(fmi2Status::fmi2OK)
        })
    }
}

pub unsafe fn reset(c: fmi2Component) -> fmi2Status {
    unsafe {
        eka_engine::call_frame::<Instance>(c, "fmi2Reset", mask::RESET, true, |inst| {
            inst.model = inst.entry.create();
            inst.phase = Phase::Instantiated;
            inst.times = Times::default();
            inst.last_successful_time = 0.0;
            Ok(fmi2Status::fmi2OK)
        })
    }
}

// ------------------------------------------------------------------------------------------------
// Getting and setting variable values.

/// The variable `vr[index]` of a get/set call, which must be of type `want`: the checks of the
/// slow path, made only when the fast one ([`Lookup::get`]) failed, for the message.
#[cold]
fn lookup(
    inst: &Instance,
    vr: u32,
    index: usize,
    want: BaseType,
) -> Result<&'static Variable, String> {
    let info = inst.info;
    match inst.lookup.index.get(vr).map(|i| &info.variables[i]) {
        Some(v) if v.base_type() == want => Ok(v),
        None => Err(format!(
            "vr[{index}] = {vr} is not a value reference of {}",
            info.model_identifier
        )),
        Some(v) => Err(format!(
            "vr[{index}] = {vr} (\"{}\") is a {} variable, not {}",
            v.name,
            v.base_type().name(),
            want.name()
        )),
    }
}

/// When a variable may be set in `phase` ([`SetWhen`]).
#[inline]
fn set_when(phase: Phase) -> SetWhen {
    match phase {
        Phase::Instantiated => SetWhen::Instantiated,
        Phase::InitializationMode => SetWhen::Initialization,
        Phase::StepComplete => SetWhen::Stepping,
        _ => SetWhen::Never,
    }
}

/// Whether `v` may be set in `phase` (FMI 2.0 §2.2.7, the table of fmi2SetXXX per state, for CS).
#[inline]
fn check_settable(v: &Variable, phase: Phase) -> Result<(), String> {
    if set_when(phase).allows(v) {
        Ok(())
    } else {
        Err(not_settable(v, phase))
    }
}

#[cold]
fn not_settable(v: &Variable, phase: Phase) -> String {
    format!(
        "\"{}\" (vr {}, causality {:?}, variability {:?}) cannot be set in state {}: only {} can",
        v.name,
        v.value_reference,
        v.causality,
        v.variability,
        phase.name(),
        set_when(phase).rule()
    )
}

/// The `vr` array of a get/set call, after the NULL checks (nvr = 0 needs neither array).
unsafe fn arrays<'a, T>(
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const T,
) -> Result<&'a [u32], String> {
    if nvr == 0 {
        return Ok(&[]);
    }
    if vr.is_null() {
        return Err(format!("vr is NULL but nvr = {nvr}"));
    }
    if value.is_null() {
        return Err(format!("value is NULL but nvr = {nvr}"));
    }
    // SAFETY: non-NULL, nvr elements per the contract.
    Ok(unsafe { std::slice::from_raw_parts(vr, nvr) })
}

/// fmi2Get{Real, Integer, Boolean, String}: every element checked (a variable of type `base`)
/// before `get` reads them all into `value`.
#[inline(always)]
unsafe fn get_values<T>(
    c: fmi2Component,
    func: &'static str,
    base: BaseType,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut T,
    get: impl Fn(&dyn super::Model, &[u32], &mut [T]),
) -> fmi2Status {
    unsafe {
        call(c, func, mask::GET, |inst| {
            let vrs = arrays(vr, nvr, value as *const T)?;
            // The fast path: every element found, of its type; else the message of the first not.
            if !inst.lookup.can_get::<false>(vrs, base, nvr) {
                for (i, &r) in vrs.iter().enumerate() {
                    lookup(inst, r, i, base)?;
                }
            }
            if !vrs.is_empty() {
                // SAFETY: non-NULL (`arrays`), nvr elements per the contract.
                get(
                    &*inst.model,
                    vrs,
                    std::slice::from_raw_parts_mut(value, nvr),
                );
            }
            Ok(fmi2Status::fmi2OK)
        })
    }
}

/// Each of `vrs` read by `get` into `values`.
fn each<T>(vrs: &[u32], values: &mut [T], get: impl Fn(u32) -> T) {
    for (v, &r) in values.iter_mut().zip(vrs) {
        *v = get(r);
    }
}

pub unsafe fn get_real(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Real,
) -> fmi2Status {
    unsafe { get_values(c, "fmi2GetReal", BaseType::Real, vr, nvr, value, read_reals) }
}

pub unsafe fn get_integer(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Integer,
) -> fmi2Status {
    let get =
        |m: &dyn super::Model, vrs: &[u32], out: &mut [i32]| each(vrs, out, |r| m.get_integer(r));
    unsafe { get_values(c, "fmi2GetInteger", BaseType::Integer, vr, nvr, value, get) }
}

pub unsafe fn get_boolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    let get = |m: &dyn super::Model, vrs: &[u32], out: &mut [fmi2Boolean]| {
        each(vrs, out, |r| {
            if m.get_boolean(r) {
                fmi2True
            } else {
                fmi2False
            }
        })
    };
    unsafe { get_values(c, "fmi2GetBoolean", BaseType::Boolean, vr, nvr, value, get) }
}

pub unsafe fn get_string(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2String,
) -> fmi2Status {
    // Never reached with nvr > 0: no model has String variables.
    let get = |_: &dyn super::Model, vrs: &[u32], out: &mut [fmi2String]| {
        each(vrs, out, |_| std::ptr::null())
    };
    unsafe { get_values(c, "fmi2GetString", BaseType::String, vr, nvr, value, get) }
}

/// Checks every element before setting any: a rejected call changes nothing. The fast path
/// checks each element by its variable's precomputed [`Checks`] (`pass`: the value's check);
/// only when one fails are the checks made again, in order, for the message of the first.
#[allow(clippy::too_many_arguments)]
unsafe fn set_values<T: Copy>(
    c: fmi2Component,
    func: &'static str,
    base: BaseType,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const T,
    pass: impl Fn(&Checks<BaseType>, T) -> bool,
    check: impl Fn(&Variable, T) -> Result<(), String>,
    set: impl Fn(&mut dyn super::Model, &[u32], &[T]) -> Result<(), (usize, String)>,
) -> fmi2Status {
    unsafe {
        call(c, func, mask::SET, |inst| {
            let vrs = arrays(vr, nvr, value)?;
            if !inst
                .lookup
                .can_set::<false, _>(vrs, base, inst.phase as u32, value, nvr, pass)
            {
                for (i, &r) in vrs.iter().enumerate() {
                    let v = lookup(inst, r, i, base)?;
                    check_settable(v, inst.phase)?;
                    check(v, *value.add(i))
                        .map_err(|e| format!("vr[{i}] = {r} (\"{}\"): {e}", v.name))?;
                }
            }
            if !vrs.is_empty() {
                // SAFETY: non-NULL (`arrays`), nvr elements per the contract.
                let values = std::slice::from_raw_parts(value, nvr);
                (set(&mut *inst.model, vrs, values))
                    .map_err(|(i, e)| format!("vr[{i}] = {}: {e}", vrs[i]))?;
            }
            Ok(fmi2Status::fmi2OK)
        })
    }
}

/// Each of `vrs` set by `set` to its value of `values`, in order; the first error and its position.
fn each_set<T: Copy>(
    vrs: &[u32],
    values: &[T],
    mut set: impl FnMut(u32, T) -> Result<(), String>,
) -> Result<(), (usize, String)> {
    for (i, (&r, &x)) in vrs.iter().zip(values).enumerate() {
        set(r, x).map_err(|e| (i, e))?;
    }
    Ok(())
}

pub unsafe fn set_real(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Real,
) -> fmi2Status {
    unsafe {
        set_values(
            c,
            "fmi2SetReal",
            BaseType::Real,
            vr,
            nvr,
            value,
            |k, x| k.within(x),
            |v, x: f64| v.check_real(x),
            write_reals,
        )
    }
}

pub unsafe fn set_integer(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Integer,
) -> fmi2Status {
    unsafe {
        set_values(
            c,
            "fmi2SetInteger",
            BaseType::Integer,
            vr,
            nvr,
            value,
            |k, x| k.within(f64::from(x)),
            |v, x: i32| v.check_integer(x),
            |m, vrs, xs| each_set(vrs, xs, |r, x| m.set_integer(r, x)),
        )
    }
}

pub unsafe fn set_boolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Boolean,
) -> fmi2Status {
    unsafe {
        set_values(
            c,
            "fmi2SetBoolean",
            BaseType::Boolean,
            vr,
            nvr,
            value,
            |_, x| x == fmi2True || x == fmi2False,
            |_, x: fmi2Boolean| {
                if x == fmi2True || x == fmi2False {
                    Ok(())
                } else {
                    Err(format!(
                        "value {x} is neither fmi2True (1) nor fmi2False (0)"
                    ))
                }
            },
            |m, vrs, xs| each_set(vrs, xs, |r, x| m.set_boolean(r, x == fmi2True)),
        )
    }
}

pub unsafe fn set_string(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2String,
) -> fmi2Status {
    unsafe {
        set_values(
            c,
            "fmi2SetString",
            BaseType::String,
            vr,
            nvr,
            value,
            |_, _| false,
            |_, _| Ok(()),
            |_, _, _| unreachable!("no String variables"),
        )
    }
}

// ------------------------------------------------------------------------------------------------
// FMU states: the engine's ([`eka_engine::state`]), each inside this layer's call frame.

/// The phases an FMU state holds, each at its position in the serialized payload (never
/// stepInProgress or fatal: the mask excludes them).
const SAVED_PHASES: [Phase; 5] = [
    Phase::Instantiated,
    Phase::InitializationMode,
    Phase::StepComplete,
    Phase::Terminated,
    Phase::Error,
];

impl Stateful for Instance {
    type Snapshot = Snapshot;
    const STATE: &'static str = "FMUstate";
    const SIZE_FUNCTION: &'static str = "fmi2SerializedFMUstateSize";

    fn live() -> MutexGuard<'static, LiveStates<Snapshot>> {
        static LIVE: Mutex<LiveStates<Snapshot>> = Mutex::new(LiveStates::new("FMUstate"));
        LIVE.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn model_hash(&self) -> u128 {
        self.guid_hash
    }

    fn model_id(&self) -> &str {
        self.info.model_identifier
    }

    fn take(&self) -> Snapshot {
        let phase = SAVED_PHASES.iter().position(|&p| p == self.phase);
        Snapshot {
            hash: self.guid_hash,
            phase: phase.expect("the mask excludes stepInProgress and fatal") as u8,
            times: self.times,
            extra: self.last_successful_time,
            model: self.model.clone_box(),
        }
    }

    fn restore(&mut self, s: &Snapshot) {
        self.phase = SAVED_PHASES[s.phase as usize];
        self.times = s.times;
        self.last_successful_time = s.extra;
        self.model = s.model.clone_box();
    }

    fn serialize(s: &Snapshot) -> Vec<u8> {
        s.serialize()
    }

    fn deserialize(&self, bytes: &[u8]) -> Result<Snapshot, String> {
        let (hash, phases) = ((self.guid_hash, "GUID"), SAVED_PHASES.len());
        Snapshot::deserialize(bytes, hash, phases, self.info, self.entry.create())
    }
}

// The six FMU-state functions: the engine's, each in this layer's call frame.
eka_engine::state_functions!(Instance, fmi2FMUstate, fmi2Byte, de_serialize_fmu_state, [
    "fmi2GetFMUstate": mask::GET_FMU_STATE,
    "fmi2SetFMUstate": mask::SET_FMU_STATE,
    "fmi2FreeFMUstate": mask::FREE_FMU_STATE,
    "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate": mask::SERIALIZE,
]);

// ------------------------------------------------------------------------------------------------
// Unsupported optional functions.

/// An optional function this FMU does not provide: the states in which it is called as any other
/// function (its mask) and the model description's attribute that says it is not provided.
pub type Unsupported = (u32, &'static str);
/// fmi2GetDirectionalDerivative.
pub const NO_DIRECTIONAL_DERIVATIVE: Unsupported = (
    mask::DIRECTIONAL_DERIVATIVE,
    "providesDirectionalDerivative=\"false\"",
);
/// fmi2SetRealInputDerivatives.
pub const NO_INPUT_DERIVATIVES: Unsupported = (
    mask::SET_REAL_INPUT_DERIVATIVES,
    "canInterpolateInputs=\"false\"",
);
/// fmi2GetRealOutputDerivatives.
pub const NO_OUTPUT_DERIVATIVES: Unsupported = (
    mask::GET_REAL_OUTPUT_DERIVATIVES,
    "maxOutputDerivativeOrder=\"0\"",
);

/// The optional function `func` this FMU does not provide: fmi2Error with the reason logged, in
/// the states of its mask, as any other call.
pub unsafe fn unsupported(
    c: fmi2Component,
    func: &'static str,
    (mask, why): Unsupported,
) -> fmi2Status {
    unsafe {
        call(c, func, mask, |_| {
            Err(format!("not supported by this FMU ({why})"))
        })
    }
}

// ------------------------------------------------------------------------------------------------
// Stepping and status.

pub unsafe fn do_step(
    c: fmi2Component,
    t: fmi2Real,
    h: fmi2Real,
    _no_set_fmu_state_prior: fmi2Boolean,
) -> fmi2Status {
    unsafe {
        call(c, "fmi2DoStep", mask::DO_STEP, |inst| {
            let end = inst.times.step_end(t, h, "fmi2SetupExperiment")?;
            let mut w = Warnings::default();
            inst.model.do_step(t, h, &mut w)?;
            inst.times.time = end;
            inst.last_successful_time = end;
            Ok(inst.warnings("fmi2DoStep", &w.0))
        })
    }
}

pub unsafe fn cancel_step(c: fmi2Component) -> fmi2Status {
    unsafe {
        call(c, "fmi2CancelStep", mask::CANCEL_STEP, |_| {
            Err("no step in progress (fmi2DoStep is synchronous)".into())
        })
    }
}

fn check_kind(kind: fmi2StatusKind) -> Result<(), String> {
    if (fmi2DoStepStatus..=fmi2Terminated).contains(&kind) {
        Ok(())
    } else {
        Err(format!("{kind} is not an fmi2StatusKind"))
    }
}

fn not_provided(inst: &Instance, func: &str, kind: fmi2StatusKind) -> fmi2Status {
    inst.log(
        fmi2Status::fmi2Discard,
        format_args!("{func}: status kind {kind} is not provided by this function of this FMU"),
    );
    fmi2Status::fmi2Discard
}

/// fmi2Get*Status: the kind and the pointer checked, then `answer`'s value of the kind, or
/// fmi2Discard for a kind this function does not provide.
unsafe fn get_status_of<T>(
    c: fmi2Component,
    func: &'static str,
    kind: fmi2StatusKind,
    value: *mut T,
    answer: impl FnOnce(&Instance, fmi2StatusKind) -> Option<T>,
) -> fmi2Status {
    unsafe {
        call(c, func, mask::GET_STATUS, |inst| {
            check_kind(kind)?;
            if value.is_null() {
                return Err("value is NULL".into());
            }
            Ok(match answer(inst, kind) {
                Some(v) => {
                    *value = v;
                    fmi2Status::fmi2OK
                }
                None => not_provided(inst, func, kind),
            })
        })
    }
}

// fmi2DoStepStatus and fmi2PendingStatus are only defined after fmi2Pending, which this FMU
// never returns; it never asks to end the simulation (fmi2Terminated is false).

pub unsafe fn get_status(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Status,
) -> fmi2Status {
    unsafe { get_status_of(c, "fmi2GetStatus", kind, value, |_, _| None) }
}

pub unsafe fn get_real_status(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Real,
) -> fmi2Status {
    let answer = |i: &Instance, k| (k == fmi2LastSuccessfulTime).then_some(i.last_successful_time);
    unsafe { get_status_of(c, "fmi2GetRealStatus", kind, value, answer) }
}

pub unsafe fn get_integer_status(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Integer,
) -> fmi2Status {
    unsafe { get_status_of(c, "fmi2GetIntegerStatus", kind, value, |_, _| None) }
}

pub unsafe fn get_boolean_status(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    let answer = |_: &Instance, k| (k == fmi2Terminated).then_some(fmi2False);
    unsafe { get_status_of(c, "fmi2GetBooleanStatus", kind, value, answer) }
}

pub unsafe fn get_string_status(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2String,
) -> fmi2Status {
    unsafe { get_status_of(c, "fmi2GetStringStatus", kind, value, |_, _| None) }
}
