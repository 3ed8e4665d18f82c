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
    BaseType, Causality, Initial, Kind, ModelEntry, ModelInfo, Variability, Variable, Warnings,
};
use super::state::{SavedPhase, Snapshot};
use super::types::*;
use super::xml::fnv1a_128;
use crate::resources::{Registry as Models, resource_dir};
use eka_engine::fmi::{
    self, CAT_CALLS, CAT_DISCARD, CAT_ERROR, CAT_FATAL, CAT_WARNING, c_str, c_string_lossy,
    illegal_call,
};
use eka_engine::state::{self as fmu_state, LiveStates, Stateful};
use eka_engine::{Framed, Panicked, frame};
use std::cell::OnceCell;
use std::ffi::{CStr, CString, c_char};
use std::fmt;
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
    Error = 1 << 5,
    Fatal = 1 << 6,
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
        match self {
            Phase::Instantiated => "instantiated",
            Phase::InitializationMode => "initializationMode",
            Phase::StepComplete => "stepComplete",
            Phase::StepInProgress => "stepInProgress",
            Phase::Terminated => "terminated",
            Phase::Error => "error",
            Phase::Fatal => "fatal",
        }
    }
}

const INST: u32 = Phase::Instantiated as u32;
const INIT: u32 = Phase::InitializationMode as u32;
const STEP: u32 = Phase::StepComplete as u32;
const PROG: u32 = Phase::StepInProgress as u32;
const TERM: u32 = Phase::Terminated as u32;
const ERR: u32 = Phase::Error as u32;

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

/// The states a mask can allow (none allows the fatal one) with their names, for
/// [`illegal_call`].
fn named_phases() -> Vec<(u32, &'static str)> {
    (Phase::ALL[..Phase::ALL.len() - 1].iter())
        .map(|p| (*p as u32, p.name()))
        .collect()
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
    index: &'static VrIndex,
    guid_hash: u128,
    name: CString,
    logger: Option<fmi2CallbackLogger>,
    env: fmi2ComponentEnvironment,
    log_enabled: [bool; LOG_CATEGORIES.len()],
    phase: Phase,
    time: f64,
    start_time: f64,
    stop_time: Option<f64>,
    last_successful_time: f64,
    model: Box<dyn super::Model>,
}

/// A model table's variables by value reference, in O(1): built once per table, at the first
/// instantiation of its model, and kept for the process (as the table is). `ModelInfo::variable`
/// finds the same variable (the first of that value reference) by a linear search.
pub(crate) enum VrIndex {
    /// `slots[vr]` is 1 + the variable's position in the table, 0 where no variable has `vr`:
    /// for value references below a few times the number of variables (every shipped model).
    Dense(Box<[u32]>),
    /// (vr, position), sorted by vr, for sparser value references: a binary search.
    Sorted(Box<[(u32, u32)]>),
}

impl VrIndex {
    fn build(vars: &[Variable]) -> VrIndex {
        let max = vars.iter().map(|v| v.value_reference).max().unwrap_or(0) as usize;
        if max <= 4 * vars.len() + 1024 {
            let mut slots = vec![0u32; max + 1];
            for (i, v) in vars.iter().enumerate() {
                let slot = &mut slots[v.value_reference as usize];
                if *slot == 0 {
                    *slot = i as u32 + 1;
                }
            }
            VrIndex::Dense(slots.into_boxed_slice())
        } else {
            let mut pairs: Vec<(u32, u32)> = (vars.iter().enumerate())
                .map(|(i, v)| (v.value_reference, i as u32))
                .collect();
            pairs.sort(); // by vr, then position: the first of a vr comes first
            pairs.dedup_by_key(|p| p.0);
            VrIndex::Sorted(pairs.into_boxed_slice())
        }
    }

    /// The position in the table of the (first) variable with value reference `vr`.
    #[inline]
    fn get(&self, vr: u32) -> Option<usize> {
        match self {
            VrIndex::Dense(slots) => match slots.get(vr as usize) {
                Some(&k) if k != 0 => Some(k as usize - 1),
                _ => None,
            },
            VrIndex::Sorted(pairs) => {
                (pairs.binary_search_by_key(&vr, |p| p.0).ok()).map(|k| pairs[k].1 as usize)
            }
        }
    }

    /// The index of `info`, built on its first use.
    fn of(info: &'static ModelInfo) -> &'static VrIndex {
        type Indexes = Vec<(usize, &'static VrIndex)>;
        static INDEXES: std::sync::Mutex<Indexes> = std::sync::Mutex::new(Vec::new());
        let key = info as *const ModelInfo as usize;
        // Consistent after any panic (one push).
        let mut all = INDEXES.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(&(_, ix)) = all.iter().find(|(k, _)| *k == key) {
            return ix;
        }
        let ix: &'static VrIndex = Box::leak(Box::new(VrIndex::build(info.variables)));
        all.push((key, ix));
        ix
    }
}

/// Call the host's logger, the text as the argument of a `"%s"` format.
fn emit(
    logger: Option<fmi2CallbackLogger>,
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

fn category_of(status: fmi2Status) -> usize {
    match status {
        fmi2Status::fmi2OK | fmi2Status::fmi2Pending => CAT_CALLS,
        fmi2Status::fmi2Warning => CAT_WARNING,
        fmi2Status::fmi2Discard => CAT_DISCARD,
        fmi2Status::fmi2Error => CAT_ERROR,
        fmi2Status::fmi2Fatal => CAT_FATAL,
    }
}

impl Instance {
    /// Logs under the category of `status` if it is enabled; the text is only formatted then.
    fn log(&self, status: fmi2Status, message: fmt::Arguments<'_>) {
        let cat = category_of(status);
        if self.log_enabled[cat] {
            emit(
                self.logger,
                self.env,
                &self.name,
                status,
                cat,
                &message.to_string(),
            );
        }
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    fn saved_phase(&self) -> Option<SavedPhase> {
        match self.phase {
            Phase::Instantiated => Some(SavedPhase::Instantiated),
            Phase::InitializationMode => Some(SavedPhase::InitializationMode),
            Phase::StepComplete => Some(SavedPhase::StepComplete),
            Phase::Terminated => Some(SavedPhase::Terminated),
            Phase::Error => Some(SavedPhase::Error),
            Phase::StepInProgress | Phase::Fatal => None,
        }
    }
}

// ------------------------------------------------------------------------------------------------
// The call frame: one per export, inside the engine's one panic boundary.

/// The refusal of every call in the fatal state, written once.
const FATAL_STATE: &str = "the instance is in the fatal state: only fmi2FreeInstance is possible";

/// What an export returns when a panic was caught in it, chosen by its return type (the
/// engine's, after rustls-ffi's `PanicOrDefault`): fmi2Error, or fmi2Fatal for a panic that left
/// the instance fatal; NULL for a pointer (fmi2Instantiate's `fmi2Component`, the
/// `*const c_char` of fmi2GetTypesPlatform and fmi2GetVersion); nothing for `()`
/// (fmi2FreeInstance).
pub use eka_engine::PanicOrDefault;

impl PanicOrDefault for fmi2Status {
    const PANICKED: Self = fmi2Status::fmi2Error;
    const PANICKED_FATAL: Self = fmi2Status::fmi2Fatal;
}

// The frame of the exports without an instance (fmi2GetTypesPlatform, fmi2GetVersion,
// fmi2FreeInstance): there is nobody to tell of a panic.
use eka_engine::guard as boundary;

impl Framed for Instance {
    type Status = fmi2Status;
    const OK: fmi2Status = fmi2Status::fmi2OK;
    const MAGIC: u64 = 0x454B_4146_4D49_3249; // "EKAFMI2I"

    #[inline(always)]
    fn phase_bit(&self) -> u32 {
        self.phase as u32
    }

    /// The fmi2Error of a call its mask does not allow in the current state.
    #[cold]
    fn refuse(&mut self, func: &str, mask: u32) -> fmi2Status {
        let msg = match self.phase {
            Phase::Fatal => FATAL_STATE.to_string(),
            Phase::Error => "illegal call sequence: the instance is in the error state after an \
                 fmi2Error; only fmi2Reset, the FMU-state functions, the getters, \
                 fmi2SetDebugLogging and fmi2FreeInstance are possible"
                .to_string(),
            phase => illegal_call(phase.name(), mask, &named_phases()),
        };
        self.fail(func, &msg)
    }

    /// Record an error: log it and enter the error state (fatal stays fatal).
    #[cold]
    fn fail(&mut self, func: &str, message: &str) -> fmi2Status {
        self.log(fmi2Status::fmi2Error, format_args!("{func}: {message}"));
        if self.phase != Phase::Fatal {
            self.phase = Phase::Error;
        }
        fmi2Status::fmi2Error
    }

    #[cold]
    fn fatal(&mut self, func: &str, message: &str) -> fmi2Status {
        self.log(fmi2Status::fmi2Fatal, format_args!("{func}: {message}"));
        self.phase = Phase::Fatal;
        fmi2Status::fmi2Fatal
    }

    #[inline(always)]
    fn trace_ok(&self, func: &str) {
        // `log` formats only if logCalls is on.
        self.log(fmi2Status::fmi2OK, format_args!("{func}: fmi2OK"));
    }
}

// `call(c, func, mask, body)`: the frame of every instance function that does not recover the
// instance (fmi2Reset and fmi2SetFMUstate call the engine's frame with `recovers`).
eka_engine::instance_call!(Instance);

/// Log warnings of a model call and turn them into a status.
fn warnings_status(inst: &Instance, func: &str, w: Warnings) -> fmi2Status {
    if w.0.is_empty() {
        return fmi2Status::fmi2OK;
    }
    for m in &w.0 {
        inst.log(fmi2Status::fmi2Warning, format_args!("{func}: {m}"));
    }
    fmi2Status::fmi2Warning
}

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
    // The host's callbacks and the instance name, once read: where a refusal or a caught panic
    // is told (before, nobody can be).
    let host: OnceCell<(fmi2CallbackFunctions, CString)> = OnceCell::new();
    let error = |msg: fmt::Arguments<'_>| {
        if let Some((f, name)) = host.get() {
            let text = format!("fmi2Instantiate: {msg}");
            emit(
                f.logger,
                f.componentEnvironment,
                name,
                fmi2Status::fmi2Error,
                CAT_ERROR,
                &text,
            );
        }
    };
    frame(
        || {
            if functions.is_null() {
                return std::ptr::null_mut(); // nobody to tell
            }
            // SAFETY: non-NULL, a struct of the C layout per the contract; copied, not kept.
            let f = unsafe { *functions };
            let raw_name = unsafe { c_str(instance_name) };
            let (_, name) = host.get_or_init(|| (f, c_string_lossy(raw_name.unwrap_or(""))));
            let made = unsafe {
                new_instance(
                    registry,
                    instance_name,
                    raw_name,
                    fmu_type,
                    fmu_guid,
                    resource_location,
                    f,
                    name,
                    logging_on,
                )
            };
            made.unwrap_or_else(|msg| {
                error(format_args!("{msg}"));
                std::ptr::null_mut()
            })
        },
        |text| {
            error(format_args!("internal error (panic caught): {text}"));
            Panicked::Error
        },
    )
}

/// The checks of fmi2Instantiate, in order, and the new instance.
#[allow(clippy::too_many_arguments)]
unsafe fn new_instance(
    registry: &'static Models,
    instance_name: fmi2String,
    raw_name: Option<&str>,
    fmu_type: fmi2Type,
    fmu_guid: fmi2String,
    resource_location: fmi2String,
    f: fmi2CallbackFunctions,
    name: &CString,
    logging_on: fmi2Boolean,
) -> Result<fmi2Component, String> {
    match raw_name {
        Some(n) if !n.is_empty() => {}
        Some(_) => return Err("instanceName is empty".into()),
        None if instance_name.is_null() => return Err("instanceName is NULL".into()),
        None => return Err("instanceName is not valid UTF-8".into()),
    }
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
    if let Err(problems) = super::validate_info(info) {
        return Err(format!(
            "the variable table of {} is invalid: {}",
            info.model_identifier,
            problems.join("; ")
        ));
    }
    let on = logging_on != fmi2False;
    let mut log_enabled = [on; LOG_CATEGORIES.len()];
    log_enabled[CAT_ERROR] = true;
    log_enabled[CAT_FATAL] = true;
    let inst = Box::new(Instance {
        magic: <Instance as Framed>::MAGIC,
        entry,
        info,
        index: VrIndex::of(info),
        guid_hash: fnv1a_128(entry.guid().as_bytes()),
        name: name.clone(),
        logger: f.logger,
        env: f.componentEnvironment,
        log_enabled,
        phase: Phase::Instantiated,
        time: 0.0,
        start_time: 0.0,
        stop_time: None,
        last_successful_time: 0.0,
        model: entry.create(),
    });
    inst.log(
        fmi2Status::fmi2OK,
        format_args!("fmi2Instantiate: {} instantiated", info.model_identifier),
    );
    Ok(Box::into_raw(inst) as fmi2Component)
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
            let (enabled, n) = (&mut inst.log_enabled, n_categories);
            fmi::set_debug_logging(enabled, &LOG_CATEGORIES, on, n, categories)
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
            if !start_time.is_finite() {
                return Err(format!("startTime = {start_time} is not finite"));
            }
            let stop = if stop_time_defined != fmi2False {
                if !stop_time.is_finite() || stop_time < start_time {
                    return Err(format!(
                        "stopTime = {stop_time} must be finite and >= startTime = {start_time}"
                    ));
                }
                Some(stop_time)
            } else {
                None
            };
            inst.start_time = start_time;
            inst.time = start_time;
            inst.last_successful_time = start_time;
            inst.stop_time = stop;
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
                inst.model.exit_initialization(inst.start_time, &mut w)?;
                inst.phase = Phase::StepComplete;
                inst.time = inst.start_time;
                inst.last_successful_time = inst.start_time;
                Ok(warnings_status(inst, "fmi2ExitInitializationMode", w))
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
            inst.time = 0.0;
            inst.start_time = 0.0;
            inst.stop_time = None;
            inst.last_successful_time = 0.0;
            Ok(fmi2Status::fmi2OK)
        })
    }
}

// ------------------------------------------------------------------------------------------------
// Getting and setting variable values.

/// The variable `vr[index]` of a get/set call, which must be of type `want` (the check of every
/// element of every call: O(1), and the message only built on failure).
#[inline]
fn lookup(
    inst: &Instance,
    vr: u32,
    index: usize,
    want: BaseType,
) -> Result<&'static Variable, String> {
    if let Some(i) = inst.index.get(vr) {
        let v = &inst.info.variables[i];
        if v.base_type() == want {
            return Ok(v);
        }
    }
    Err(lookup_error(inst, vr, index, want))
}

#[cold]
fn lookup_error(inst: &Instance, vr: u32, index: usize, want: BaseType) -> String {
    let info = inst.info;
    match inst.index.get(vr).map(|i| &info.variables[i]) {
        None => format!(
            "vr[{index}] = {vr} is not a value reference of {}",
            info.model_identifier
        ),
        Some(v) => format!(
            "vr[{index}] = {vr} (\"{}\") is a {} variable, not {}",
            v.name,
            v.base_type().name(),
            want.name()
        ),
    }
}

/// Whether `v` may be set in `phase` (FMI 2.0 §2.2.7, the table of fmi2SetXXX per state, for CS).
#[inline]
fn check_settable(v: &Variable, phase: Phase) -> Result<(), String> {
    let ok = match phase {
        Phase::Instantiated => {
            v.variability != Variability::Constant
                && (matches!(v.initial, Some(Initial::Exact | Initial::Approx))
                    || v.causality == Causality::Input)
        }
        Phase::InitializationMode => {
            v.variability != Variability::Constant
                && (v.initial == Some(Initial::Exact) || v.causality == Causality::Input)
        }
        Phase::StepComplete => {
            v.causality == Causality::Input
                || (v.causality == Causality::Parameter && v.variability == Variability::Tunable)
        }
        _ => false,
    };
    if ok {
        Ok(())
    } else {
        Err(not_settable(v, phase))
    }
}

#[cold]
fn not_settable(v: &Variable, phase: Phase) -> String {
    let rule = match phase {
        Phase::Instantiated => "variables with initial exact/approx and inputs",
        Phase::InitializationMode => "variables with initial exact and inputs",
        _ => "inputs and tunable parameters",
    };
    format!(
        "\"{}\" (vr {}, causality {:?}, variability {:?}) cannot be set in state {}: only {rule} can",
        v.name,
        v.value_reference,
        v.causality,
        v.variability,
        phase.name()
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

macro_rules! getter {
    ($fname:ident, $cname:literal, $ty:ty, $base:expr, |$m:ident, $vr:ident| $get:expr) => {
        pub unsafe fn $fname(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            nvr: usize,
            value: *mut $ty,
        ) -> fmi2Status {
            unsafe {
                call(c, $cname, mask::GET, |inst| {
                    let vrs = arrays(vr, nvr, value as *const $ty)?;
                    for (i, &r) in vrs.iter().enumerate() {
                        lookup(inst, r, i, $base)?;
                    }
                    let $m = &inst.model;
                    for (i, &$vr) in vrs.iter().enumerate() {
                        *value.add(i) = $get;
                    }
                    Ok(fmi2Status::fmi2OK)
                })
            }
        }
    };
}

getter!(get_real, "fmi2GetReal", fmi2Real, BaseType::Real, |m, r| m
    .get_real(r));
getter!(
    get_integer,
    "fmi2GetInteger",
    fmi2Integer,
    BaseType::Integer,
    |m, r| m.get_integer(r)
);
getter!(
    get_boolean,
    "fmi2GetBoolean",
    fmi2Boolean,
    BaseType::Boolean,
    |m, r| if m.get_boolean(r) {
        fmi2True
    } else {
        fmi2False
    }
);
getter!(
    get_string,
    "fmi2GetString",
    fmi2String,
    BaseType::String,
    |_m, _r| std::ptr::null() // never reached: no model has String variables
);

use crate::model::check_range as within;

/// Checks every element before setting any: a rejected call changes nothing.
#[allow(clippy::too_many_arguments)]
unsafe fn set_values<T: Copy>(
    c: fmi2Component,
    func: &'static str,
    base: BaseType,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const T,
    check: impl Fn(&Variable, T) -> Result<(), String>,
    set: impl Fn(&mut dyn super::Model, u32, T) -> Result<(), String>,
) -> fmi2Status {
    unsafe {
        call(c, func, mask::SET, |inst| {
            let vrs = arrays(vr, nvr, value)?;
            for (i, &r) in vrs.iter().enumerate() {
                let v = lookup(inst, r, i, base)?;
                check_settable(v, inst.phase)?;
                check(v, *value.add(i))
                    .map_err(|e| format!("vr[{i}] = {r} (\"{}\"): {e}", v.name))?;
            }
            for (i, &r) in vrs.iter().enumerate() {
                set(&mut *inst.model, r, *value.add(i))
                    .map_err(|e| format!("vr[{i}] = {r}: {e}"))?;
            }
            Ok(fmi2Status::fmi2OK)
        })
    }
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
            |v, x: f64| {
                if !x.is_finite() {
                    return Err(format!("value {x} is not finite"));
                }
                match v.kind {
                    Kind::Real { min, max, .. } => within(x, min, max),
                    _ => Ok(()),
                }
            },
            |m, r, x| m.set_real(r, x),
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
            |v, x: i32| match v.kind {
                Kind::Integer { min, max, .. } => within(x, min, max),
                _ => Ok(()),
            },
            |m, r, x| m.set_integer(r, x),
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
            |_, x: fmi2Boolean| {
                if x == fmi2True || x == fmi2False {
                    Ok(())
                } else {
                    Err(format!(
                        "value {x} is neither fmi2True (1) nor fmi2False (0)"
                    ))
                }
            },
            |m, r, x| m.set_boolean(r, x == fmi2True),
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
            |_, _| Ok(()),
            |_, _, _| unreachable!("no String variables"),
        )
    }
}

// ------------------------------------------------------------------------------------------------
// FMU states: the engine's ([`eka_engine::state`]), each inside this layer's call frame.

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
        Snapshot {
            guid_hash: self.guid_hash,
            phase: (self.saved_phase()).expect("the mask excludes stepInProgress and fatal"),
            time: self.time,
            start_time: self.start_time,
            stop_time: self.stop_time,
            last_successful_time: self.last_successful_time,
            model: self.model.clone_box(),
        }
    }

    fn restore(&mut self, s: &Snapshot) {
        self.phase = match s.phase {
            SavedPhase::Instantiated => Phase::Instantiated,
            SavedPhase::InitializationMode => Phase::InitializationMode,
            SavedPhase::StepComplete => Phase::StepComplete,
            SavedPhase::Terminated => Phase::Terminated,
            SavedPhase::Error => Phase::Error,
        };
        self.time = s.time;
        self.start_time = s.start_time;
        self.stop_time = s.stop_time;
        self.last_successful_time = s.last_successful_time;
        self.model = s.model.clone_box();
    }

    fn serialize(s: &Snapshot) -> Vec<u8> {
        s.serialize()
    }

    fn deserialize(&self, bytes: &[u8]) -> Result<Snapshot, String> {
        Snapshot::deserialize(bytes, self.guid_hash, self.info, self.entry.create())
    }
}

pub unsafe fn get_fmu_state(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    unsafe {
        call(c, "fmi2GetFMUstate", mask::GET_FMU_STATE, |inst| {
            fmu_state::get(inst, state).map(|()| fmi2Status::fmi2OK)
        })
    }
}

pub unsafe fn set_fmu_state(c: fmi2Component, state: fmi2FMUstate) -> fmi2Status {
    unsafe {
        eka_engine::call_frame::<Instance>(
            c,
            "fmi2SetFMUstate",
            mask::SET_FMU_STATE,
            true,
            |inst| fmu_state::set(inst, state).map(|()| fmi2Status::fmi2OK),
        )
    }
}

pub unsafe fn free_fmu_state(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    unsafe {
        call(c, "fmi2FreeFMUstate", mask::FREE_FMU_STATE, |inst| {
            fmu_state::free(inst, state).map(|()| fmi2Status::fmi2OK)
        })
    }
}

pub unsafe fn serialized_fmu_state_size(
    c: fmi2Component,
    state: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    unsafe {
        call(c, "fmi2SerializedFMUstateSize", mask::SERIALIZE, |inst| {
            fmu_state::size(inst, state, size).map(|()| fmi2Status::fmi2OK)
        })
    }
}

pub unsafe fn serialize_fmu_state(
    c: fmi2Component,
    state: fmi2FMUstate,
    bytes: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    unsafe {
        call(c, "fmi2SerializeFMUstate", mask::SERIALIZE, |inst| {
            fmu_state::serialize(inst, state, bytes as *mut u8, size).map(|()| fmi2Status::fmi2OK)
        })
    }
}

pub unsafe fn de_serialize_fmu_state(
    c: fmi2Component,
    bytes: *const fmi2Byte,
    size: usize,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    unsafe {
        call(c, "fmi2DeSerializeFMUstate", mask::SERIALIZE, |inst| {
            fmu_state::deserialize(inst, bytes as *const u8, size, state)
                .map(|()| fmi2Status::fmi2OK)
        })
    }
}

// ------------------------------------------------------------------------------------------------
// Unsupported optional functions.

#[allow(clippy::too_many_arguments)]
pub unsafe fn get_directional_derivative(
    c: fmi2Component,
    _unknown: *const fmi2ValueReference,
    _n_unknown: usize,
    _known: *const fmi2ValueReference,
    _n_known: usize,
    _dv_known: *const fmi2Real,
    _dv_unknown: *mut fmi2Real,
) -> fmi2Status {
    unsafe {
        call(
            c,
            "fmi2GetDirectionalDerivative",
            mask::DIRECTIONAL_DERIVATIVE,
            |_| Err("not supported by this FMU (providesDirectionalDerivative=\"false\")".into()),
        )
    }
}

pub unsafe fn set_real_input_derivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *const fmi2Real,
) -> fmi2Status {
    unsafe {
        call(
            c,
            "fmi2SetRealInputDerivatives",
            mask::SET_REAL_INPUT_DERIVATIVES,
            |_| Err("not supported by this FMU (canInterpolateInputs=\"false\")".into()),
        )
    }
}

pub unsafe fn get_real_output_derivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *mut fmi2Real,
) -> fmi2Status {
    unsafe {
        call(
            c,
            "fmi2GetRealOutputDerivatives",
            mask::GET_REAL_OUTPUT_DERIVATIVES,
            |_| Err("not supported by this FMU (maxOutputDerivativeOrder=\"0\")".into()),
        )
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
            if !t.is_finite() {
                return Err(format!("currentCommunicationPoint = {t} is not finite"));
            }
            if !h.is_finite() || h <= 0.0 {
                return Err(format!(
                    "communicationStepSize = {h} must be finite and > 0"
                ));
            }
            if (t - inst.time).abs() > time_tol(inst.time) {
                return Err(format!(
                    "currentCommunicationPoint = {t:?} is not the current time of the FMU, \
                     {:?} (the end of the last step)",
                    inst.time
                ));
            }
            let end = t + h;
            if let Some(stop) = inst.stop_time
                && end > stop + time_tol(stop)
            {
                return Err(format!(
                    "the step [{t:?}, {end:?}] goes past the stop time {stop:?} of fmi2SetupExperiment"
                ));
            }
            let mut w = Warnings::default();
            inst.model.do_step(t, h, &mut w)?;
            inst.time = end;
            inst.last_successful_time = end;
            Ok(warnings_status(inst, "fmi2DoStep", w))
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

pub unsafe fn get_status(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Status,
) -> fmi2Status {
    unsafe {
        call(c, "fmi2GetStatus", mask::GET_STATUS, |inst| {
            check_kind(kind)?;
            if value.is_null() {
                return Err("value is NULL".into());
            }
            // fmi2DoStepStatus is only defined after fmi2Pending, which this FMU never returns.
            Ok(not_provided(inst, "fmi2GetStatus", kind))
        })
    }
}

pub unsafe fn get_real_status(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Real,
) -> fmi2Status {
    unsafe {
        call(c, "fmi2GetRealStatus", mask::GET_STATUS, |inst| {
            check_kind(kind)?;
            if value.is_null() {
                return Err("value is NULL".into());
            }
            if kind == fmi2LastSuccessfulTime {
                *value = inst.last_successful_time;
                Ok(fmi2Status::fmi2OK)
            } else {
                Ok(not_provided(inst, "fmi2GetRealStatus", kind))
            }
        })
    }
}

pub unsafe fn get_integer_status(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Integer,
) -> fmi2Status {
    unsafe {
        call(c, "fmi2GetIntegerStatus", mask::GET_STATUS, |inst| {
            check_kind(kind)?;
            if value.is_null() {
                return Err("value is NULL".into());
            }
            Ok(not_provided(inst, "fmi2GetIntegerStatus", kind))
        })
    }
}

pub unsafe fn get_boolean_status(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    unsafe {
        call(c, "fmi2GetBooleanStatus", mask::GET_STATUS, |inst| {
            check_kind(kind)?;
            if value.is_null() {
                return Err("value is NULL".into());
            }
            if kind == fmi2Terminated {
                *value = fmi2False; // this FMU never asks to end the simulation
                Ok(fmi2Status::fmi2OK)
            } else {
                Ok(not_provided(inst, "fmi2GetBooleanStatus", kind))
            }
        })
    }
}

pub unsafe fn get_string_status(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2String,
) -> fmi2Status {
    unsafe {
        call(c, "fmi2GetStringStatus", mask::GET_STATUS, |inst| {
            check_kind(kind)?;
            if value.is_null() {
                return Err("value is NULL".into());
            }
            // fmi2PendingStatus is only defined after fmi2Pending, which this FMU never returns.
            Ok(not_provided(inst, "fmi2GetStringStatus", kind))
        })
    }
}
