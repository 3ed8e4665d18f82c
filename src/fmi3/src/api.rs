//! The implementation of every FMI 3.0 function, generic over the registered models. The `fmi3*`
//! symbols themselves are defined by [`crate::export_fmi3!`], each forwarding here; every function
//! runs in one call frame inside the engine's one panic boundary ([`eka_engine::frame`]).
//!
//! # Safety
//! Every function takes the pointers of the C API. Beyond NULL, which is checked, they must be
//! what the FMI 3.0 standard says: an `fmi3Instance` returned by [`instantiate_co_simulation`]
//! and not freed (also checked against a magic number, which catches some foreign pointers),
//! arrays of the lengths given, strings NUL-terminated. An `fmi3FMUState` is never dereferenced
//! unless it is in the registry of live states, so a freed, foreign or forged one is refused.
#![allow(clippy::missing_safety_doc, clippy::too_many_arguments)]

use crate::LOG_CATEGORIES;
use crate::clock::ClockSpec;
use crate::state::{ClockState, Snapshot};
use crate::table::{Table, Ty, Var};
use crate::types::*;
use eka_engine::fmi::{CAT_ERROR, c_str, c_string_lossy};
use eka_engine::instance::{Checks, Logging, Lookup, Times, check_instance_name};
use eka_engine::state::{self as fmu_state, LiveStates, Stateful};
use eka_engine::{ERROR_STATE, FATAL_STATE, Framed, guard};
use eka_fmi2::xml::fnv1a_128;
use eka_fmi2::{Kind, Model, ModelEntry, SetWhen, Variable, Warnings};
use std::ffi::{CString, c_char};
use std::sync::{Mutex, MutexGuard};

// ------------------------------------------------------------------------------------------------
// States and the masks of allowed states per function.

/// The states of the FMI 3.0 Co-Simulation state machine (§4.2, Figure "Co-Simulation state
/// machine"). A plain FMU has no event mode (`hasEventMode="false"`, so `eventModeUsed` must be
/// false): EventMode is in the table for the functions allowed only there, and is never entered.
/// A clocked form ([`ClockSpec`]) has it, and requires `eventModeUsed = true`. Neither has a
/// configuration mode (no structural parameters), an intermediate update, or discards a step:
/// ConfigurationMode, ReconfigurationMode, IntermediateUpdateMode, StepDiscarded and
/// ClockActivationMode never occur and have no bit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    Instantiated = 1 << 0,
    InitializationMode = 1 << 1,
    EventMode = 1 << 2,
    StepMode = 1 << 3,
    Terminated = 1 << 4,
    Error = ERROR_STATE as isize,
    Fatal = FATAL_STATE as isize,
}

impl Phase {
    pub fn name(self) -> &'static str {
        (PHASES.iter().find(|p| p.0 == self as u32)).map_or("fatal", |p| p.1)
    }
}

const INST: u32 = Phase::Instantiated as u32;
const INIT: u32 = Phase::InitializationMode as u32;
const EVENT: u32 = Phase::EventMode as u32;
const STEP: u32 = Phase::StepMode as u32;
const TERM: u32 = Phase::Terminated as u32;
const ERR: u32 = Phase::Error as u32;

/// The states a mask can allow (none allows the fatal one) with their names.
const PHASES: &[(u32, &str)] = &[
    (INST, "Instantiated"),
    (INIT, "InitializationMode"),
    (EVENT, "EventMode"),
    (STEP, "StepMode"),
    (TERM, "Terminated"),
    (ERR, "error"),
];

/// Allowed states per function: the FMI 3.0 standard's Co-Simulation state machine (§4.2.1 and
/// the state tables of §3.2 / §4.2), as the Reference FMUs' fmi3Functions.c encodes it, less what
/// the standard does not list. In the error state (after an fmi3Error) the getters, the FMU-state
/// functions and fmi3SetDebugLogging stay allowed ("for debugging"), fmi3Reset and
/// fmi3FreeInstance recover; in the fatal state only fmi3FreeInstance.
pub mod mask {
    use super::*;
    pub const SET_DEBUG_LOGGING: u32 = INST | INIT | EVENT | STEP | TERM | ERR;
    pub const ENTER_INITIALIZATION_MODE: u32 = INST;
    pub const EXIT_INITIALIZATION_MODE: u32 = INIT;
    pub const TERMINATE: u32 = EVENT | STEP;
    /// fmi3EnterEventMode: from Step Mode, when eventModeUsed.
    pub const ENTER_EVENT_MODE: u32 = STEP;
    pub const UPDATE_DISCRETE_STATES: u32 = EVENT;
    pub const RESET: u32 = INST | INIT | EVENT | STEP | TERM | ERR;
    pub const GET: u32 = INIT | EVENT | STEP | TERM | ERR;
    pub const SET: u32 = INST | INIT | EVENT | STEP;
    /// fmi3GetClock / fmi3SetClock: Event Mode only (which the clocked form enters).
    pub const CLOCK: u32 = EVENT;
    pub const FMU_STATE: u32 = INST | INIT | EVENT | STEP | TERM | ERR;
    /// fmi3EnterStepMode: from Event Mode only; with eventModeUsed = false,
    /// fmi3ExitInitializationMode enters Step Mode itself.
    pub const ENTER_STEP_MODE: u32 = EVENT;
    pub const DO_STEP: u32 = STEP;
}

// ------------------------------------------------------------------------------------------------
// Models as FMI 3.0 sees them, instances and logging.

/// A model's FMI 3.0 table and instantiationToken, made once per process.
pub struct Compiled {
    pub table: Table,
    pub token: String,
    pub token_hash: u128,
    /// The clock of a clocked form: its value reference, its interval and the value reference of
    /// the parameter the interval is the start value of.
    pub clock: Option<ClockInfo>,
    /// The fast path of every get and set, by FMI 3.0 value reference.
    pub lookup: Lookup<Ty>,
}

#[derive(Clone, Copy)]
pub struct ClockInfo {
    pub vr: u32,
    pub interval: f64,
    pub interval_vr: u32,
    pub spec: &'static ClockSpec,
}

/// The models one library serves: plain FMUs (by instantiationToken), one clocked form, or the
/// model its FMU's resources describe (a generic library: read at every instantiation).
pub enum Forms {
    Plain(&'static [&'static ModelEntry]),
    Clocked(&'static ClockSpec),
    Resources(eka_fmi2::resources::ResourceLoader),
}

/// The [`Compiled`] plain form of `entry`, built on first use and kept for the process.
pub fn compiled(entry: &'static ModelEntry) -> &'static Compiled {
    compiled_form(entry, None)
}

/// The [`Compiled`] clocked form `spec`.
pub fn compiled_clocked(spec: &'static ClockSpec) -> &'static Compiled {
    compiled_form(spec.entry, Some(spec))
}

fn compiled_form(
    entry: &'static ModelEntry,
    clock: Option<&'static ClockSpec>,
) -> &'static Compiled {
    type Cache = std::sync::Mutex<Vec<((usize, usize), &'static Compiled)>>;
    static CACHE: std::sync::OnceLock<Cache> = std::sync::OnceLock::new();
    let key = (
        entry as *const ModelEntry as usize,
        clock.map_or(0, |c| c as *const ClockSpec as usize),
    );
    let mut cache = (CACHE.get_or_init(Default::default).lock()).unwrap_or_else(|e| e.into_inner());
    if let Some((_, c)) = cache.iter().find(|(k, _)| *k == key) {
        return c;
    }
    let (table, token) = match clock {
        None => (
            Table::new(entry.info(), None),
            crate::xml::salted_token(entry.info(), entry.salt()),
        ),
        Some(spec) => (
            crate::xml::clocked_table(spec),
            crate::xml::clocked_token(spec),
        ),
    };
    let clock = clock.map(|spec| {
        let (interval_vr, interval) = spec.interval_of().unwrap_or((u32::MAX, f64::NAN));
        ClockInfo {
            vr: table.clock_vr.expect("a clocked table has a clock"),
            interval,
            interval_vr,
            spec,
        }
    });
    let when = [
        (INST, SetWhen::Instantiated),
        (INIT, SetWhen::Initialization),
        (EVENT | STEP, SetWhen::Stepping),
    ];
    let checks = (table.vars.iter()).map(|v| match v.head() {
        Some(e) => e.checks(v.ty(), (v.first, v.len), &when),
        None => Checks::new(v.ty(), 0, (None, None), (v.first, v.len)),
    });
    let vrs: Vec<u32> = table.vars.iter().map(|v| v.vr).collect();
    let c: &'static Compiled = Box::leak(Box::new(Compiled {
        lookup: Lookup::new(&vrs, checks.collect()),
        table,
        token_hash: fnv1a_128(token.as_bytes()),
        token,
        clock,
    }));
    cache.push((key, c));
    c
}

/// A communication point matches the FMU's time within this relative tolerance (scaled by
/// max(1, |t|)), as in the FMI 2.0 layer.
pub use eka_engine::fmi::TIME_TOLERANCE;
pub(crate) use eka_engine::fmi::time_tol;

/// What an `fmi3Instance` points to.
#[repr(C)]
pub struct Instance {
    /// First, for the engine's handle check ([`eka_engine::find`]).
    magic: u64,
    entry: &'static ModelEntry,
    compiled: &'static Compiled,
    name: CString,
    logger: fmi3LogMessageCallback,
    env: fmi3InstanceEnvironment,
    logging: Logging,
    phase: Phase,
    times: Times,
    model: Box<dyn Model>,
    /// eventModeUsed of the instantiation (true exactly for a clocked form).
    event_mode_used: bool,
    /// The clock was activated in this Event Mode and fmi3UpdateDiscreteStates not yet called.
    clock_active: bool,
    /// The clock ticks handled since the start time (the next is at start + ticks interval).
    ticks: u64,
}

fn emit(
    logger: fmi3LogMessageCallback,
    env: fmi3InstanceEnvironment,
    status: fmi3Status,
    category: usize,
    message: &str,
) {
    if let Some(log) = logger {
        let cat = c_string_lossy(LOG_CATEGORIES[category].name);
        let msg = c_string_lossy(message);
        // SAFETY: the host's callback, with valid NUL-terminated strings that outlive the call.
        unsafe { log(env, status, cat.as_ptr(), msg.as_ptr()) };
    }
}

impl Instance {
    pub fn phase(&self) -> Phase {
        self.phase
    }

    pub fn time(&self) -> f64 {
        self.times.time
    }

    fn table(&self) -> &'static Table {
        &self.compiled.table
    }
}

/// What an export returns when a panic was caught in it, chosen by its return type (the
/// engine's [`eka_engine::PanicOrDefault`]): fmi3Error, or fmi3Fatal for a panic that left the
/// instance fatal; NULL for the `fmi3Instance` of the instantiate functions and the
/// `*const c_char` of fmi3GetVersion; nothing for `()` (fmi3FreeInstance).
pub use eka_engine::PanicOrDefault;

impl Framed for Instance {
    type Status = fmi3Status;
    const OK: fmi3Status = fmi3Status::fmi3OK;
    const OK_NAME: &'static str = "fmi3OK";
    const WARNING: fmi3Status = fmi3Status::fmi3Warning;
    const ERROR: fmi3Status = fmi3Status::fmi3Error;
    const FATAL: fmi3Status = fmi3Status::fmi3Fatal;
    const MAGIC: u64 = 0x454B_4146_4D49_3349; // "EKAFMI3I"
    const PHASES: &'static [(u32, &'static str)] = PHASES;
    const IN_ERROR: &'static str = "illegal call sequence: the instance is in the error state \
        after an fmi3Error; only fmi3Reset, fmi3SetFMUState, the getters, the other FMU-state \
        functions, fmi3SetDebugLogging and fmi3FreeInstance are possible";
    const IN_FATAL: &'static str =
        "the instance is in the fatal state: only fmi3FreeInstance is possible";

    eka_engine::framed_state!(Phase);

    /// FMI 3.0 has no instance name in the callback: the message starts with it.
    fn emit(&self, status: fmi3Status, category: usize, message: &str) {
        let name = self.name.to_string_lossy();
        let text = format!("{name}: {message}");
        emit(self.logger, self.env, status, category, &text);
    }
}

// `call(c, func, mask, body)`: the frame of every instance function that does not recover the
// instance (fmi3Reset and fmi3SetFMUState call the engine's frame with `recovers`).
eka_engine::instance_call!(Instance);

/// A function of the FMI 3.0 API this FMU does not implement (Model Exchange, Scheduled
/// Execution, clocks, configuration mode, derivatives, dependencies): fmi3Error, logged with the
/// reason, and the error state, as for any fmi3Error.
pub unsafe fn unsupported(c: fmi3Instance, func: &'static str, why: &str) -> fmi3Status {
    unsafe {
        call(c, func, mask::RESET, |_| {
            Err(format!("not supported by this FMU: {why}"))
        })
    }
}

// ------------------------------------------------------------------------------------------------
// Version, instantiation, logging.

pub fn get_version() -> *const c_char {
    guard(|| VERSION.as_ptr())
}

pub unsafe fn instantiate_co_simulation(
    forms: &'static Forms,
    instance_name: fmi3String,
    token: fmi3String,
    resource_path: fmi3String,
    _visible: fmi3Boolean,
    logging_on: fmi3Boolean,
    event_mode_used: fmi3Boolean,
    _early_return_allowed: fmi3Boolean,
    _required_intermediate: *const fmi3ValueReference,
    n_required_intermediate: usize,
    env: fmi3InstanceEnvironment,
    log_message: fmi3LogMessageCallback,
    _intermediate_update: fmi3IntermediateUpdateCallback,
) -> fmi3Instance {
    // The instance name: where a refusal or a caught panic is told.
    let host = || {
        let raw_name = unsafe { c_str(instance_name) };
        Some((c_string_lossy(raw_name.unwrap_or("")), raw_name))
    };
    let tell = |(name, _): &(CString, _), msg: &str| {
        let name = name.to_string_lossy();
        let text = format!("{name}: fmi3InstantiateCoSimulation: {msg}");
        emit(log_message, env, fmi3Status::fmi3Error, CAT_ERROR, &text);
    };
    // The checks of fmi3InstantiateCoSimulation, in order, and the new instance.
    let make = |(name, raw_name): &(CString, Option<&str>)| {
        check_instance_name(*raw_name, instance_name)?;
        let Some(token) = (unsafe { c_str(token) }) else {
            return Err("instantiationToken is NULL or not valid UTF-8".into());
        };
        let candidates: Vec<(&'static ModelEntry, &'static Compiled, &str)> = match forms {
            Forms::Plain(registry) => (registry.iter())
                .map(|e| (*e, compiled(e), e.info().model_identifier))
                .collect(),
            Forms::Clocked(spec) => {
                vec![(spec.entry, compiled_clocked(spec), spec.model_identifier)]
            }
            Forms::Resources(load) => {
                let Some(dir) = (unsafe { c_str(resource_path) }) else {
                    return Err(
                        "resourcePath is NULL or not valid UTF-8: this library reads \
                         its model from the FMU's resources"
                            .into(),
                    );
                };
                let e = load(std::path::Path::new(dir))?;
                vec![(e, compiled(e), e.info().model_identifier)]
            }
        };
        let Some(&(entry, form, _)) = candidates.iter().find(|(_, c, _)| c.token == token) else {
            let known: Vec<String> = (candidates.iter())
                .map(|(_, c, id)| format!("{id} {}", c.token))
                .collect();
            let other = match forms {
                Forms::Resources(_) => "the resources",
                _ => "the binary",
            };
            return Err(format!(
                "instantiationToken \"{token}\" matches no model of this binary (its models: {}); \
                 the modelDescription.xml and {other} do not belong together",
                known.join(", ")
            ));
        };
        match (event_mode_used, form.clock) {
            (true, None) => {
                return Err("eventModeUsed = true, but this FMU has no event mode \
                     (hasEventMode=\"false\")"
                    .into());
            }
            (false, Some(c)) => {
                return Err(format!(
                    "eventModeUsed = false, but this FMU has the clock `{}`, whose ticks are \
                     handled in Event Mode (FMI 3.0: FMUs with clocks need eventModeUsed = true)",
                    c.spec.clock
                ));
            }
            (true, Some(c)) if !c.interval.is_finite() => {
                return Err(format!(
                    "the clock's interval: {:?}",
                    c.spec.interval_of().err()
                ));
            }
            _ => {}
        }
        if n_required_intermediate != 0 {
            return Err(format!(
                "nRequiredIntermediateVariables = {n_required_intermediate}, but this FMU \
                 provides no intermediate update (providesIntermediateUpdate=\"false\")"
            ));
        }
        eka_fmi2::check_table(entry.info())?;
        let inst = Box::new(Instance {
            magic: <Instance as Framed>::MAGIC,
            entry,
            compiled: form,
            name: name.clone(),
            logger: log_message,
            env,
            logging: Logging::new(logging_on),
            phase: Phase::Instantiated,
            times: Times::default(),
            model: entry.create(),
            event_mode_used,
            clock_active: false,
            ticks: 0,
        });
        inst.log(
            fmi3Status::fmi3OK,
            format_args!(
                "fmi3InstantiateCoSimulation: {} instantiated",
                entry.info().model_identifier
            ),
        );
        Ok(Box::into_raw(inst) as fmi3Instance)
    };
    eka_engine::instantiate(host, make, tell)
}

/// fmi3InstantiateModelExchange and fmi3InstantiateScheduledExecution: NULL, with the reason
/// logged to the host's callback.
pub unsafe fn instantiate_unsupported(
    func: &str,
    instance_name: fmi3String,
    env: fmi3InstanceEnvironment,
    log_message: fmi3LogMessageCallback,
) -> fmi3Instance {
    guard(|| {
        let name = unsafe { c_str(instance_name) }.unwrap_or("");
        let text = format!(
            "{name}: {func}: not supported: this FMU implements Co-Simulation only \
             (fmi3InstantiateCoSimulation)"
        );
        emit(log_message, env, fmi3Status::fmi3Error, CAT_ERROR, &text);
        std::ptr::null_mut()
    })
}

pub unsafe fn free_instance(c: fmi3Instance) {
    // SAFETY: as every export's handle (the module's contract).
    unsafe { fmu_state::free_instance::<Instance>(c) }
}

pub unsafe fn set_debug_logging(
    c: fmi3Instance,
    logging_on: fmi3Boolean,
    n_categories: usize,
    categories: *const fmi3String,
) -> fmi3Status {
    unsafe {
        call(c, "fmi3SetDebugLogging", mask::SET_DEBUG_LOGGING, |inst| {
            (inst
                .logging
                .set(&LOG_CATEGORIES, logging_on, n_categories, categories))
            .map(|()| fmi3Status::fmi3OK)
        })
    }
}

// ------------------------------------------------------------------------------------------------
// Initialization, termination, reset.

pub unsafe fn enter_initialization_mode(
    c: fmi3Instance,
    _tolerance_defined: fmi3Boolean,
    _tolerance: fmi3Float64,
    start_time: fmi3Float64,
    stop_time_defined: fmi3Boolean,
    stop_time: fmi3Float64,
) -> fmi3Status {
    unsafe {
        call(
            c,
            "fmi3EnterInitializationMode",
            mask::ENTER_INITIALIZATION_MODE,
            |inst| {
                let times = Times::experiment(start_time, stop_time_defined, stop_time)?;
                inst.model.enter_initialization()?;
                inst.times = times;
                inst.phase = Phase::InitializationMode;
                Ok(fmi3Status::fmi3OK)
            },
        )
    }
}

pub unsafe fn exit_initialization_mode(c: fmi3Instance) -> fmi3Status {
    unsafe {
        call(
            c,
            "fmi3ExitInitializationMode",
            mask::EXIT_INITIALIZATION_MODE,
            |inst| {
                if let Some(c) = inst.compiled.clock {
                    let value = inst.model.get_real(c.interval_vr);
                    if value != c.interval {
                        return Err(format!(
                            "{} = {value:?}, but the clock `{}` has the constant interval {:?} \
                             (its modelDescription.xml's): the clocked form samples at that \
                             interval only",
                            c.spec.interval, c.spec.clock, c.interval
                        ));
                    }
                }
                let mut w = Warnings::default();
                inst.model
                    .exit_initialization(inst.times.start_time, &mut w)?;
                // eventModeUsed = false: straight into Step Mode; else Event Mode, where the
                // clock's first tick (at the start time) is handled.
                inst.phase = if inst.event_mode_used {
                    Phase::EventMode
                } else {
                    Phase::StepMode
                };
                inst.times.time = inst.times.start_time;
                inst.ticks = 0;
                inst.clock_active = false;
                Ok(inst.warnings("fmi3ExitInitializationMode", &w.0))
            },
        )
    }
}

pub unsafe fn enter_step_mode(c: fmi3Instance) -> fmi3Status {
    unsafe {
        call(c, "fmi3EnterStepMode", mask::ENTER_STEP_MODE, |inst| {
            if inst.clock_active {
                return Err(
                    "the clock is active: fmi3UpdateDiscreteStates computes its tick \
                     before Step Mode"
                        .into(),
                );
            }
            inst.phase = Phase::StepMode;
            Ok(fmi3Status::fmi3OK)
        })
    }
}

pub unsafe fn enter_event_mode(c: fmi3Instance) -> fmi3Status {
    unsafe {
        call(c, "fmi3EnterEventMode", mask::ENTER_EVENT_MODE, |inst| {
            if !inst.event_mode_used {
                return Err(format!("not supported by this FMU: {NO_EVENT_MODE}"));
            }
            inst.phase = Phase::EventMode;
            Ok(fmi3Status::fmi3OK)
        })
    }
}

/// The time of the next clock tick: start + ticks interval.
fn next_tick(inst: &Instance, c: &ClockInfo) -> f64 {
    inst.times.start_time + inst.ticks as f64 * c.interval
}

pub unsafe fn set_clock(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *const fmi3Clock,
) -> fmi3Status {
    unsafe {
        call(c, "fmi3SetClock", mask::CLOCK, |inst| {
            let vrs = value_refs(vr, nvr, values as *const u8, nvr)?;
            check_vrs(inst, Ty::Clock, vrs, nvr)?;
            let clock = inst.compiled.clock.ok_or(NO_CLOCKS)?;
            for (i, _) in vrs.iter().enumerate() {
                let x = *(values as *const u8).add(i);
                if x > 1 {
                    return Err(format!(
                        "values[{i}] = {x} is neither true (1) nor false (0)"
                    ));
                }
                if x == 1 {
                    let next = next_tick(inst, &clock);
                    if (inst.times.time - next).abs() > time_tol(next) {
                        return Err(format!(
                            "the clock `{}` ticks every {:?} from the start time: its next tick \
                             is at {next:?}, not at the current time {:?}",
                            clock.spec.clock, clock.interval, inst.times.time
                        ));
                    }
                }
                inst.clock_active = x == 1;
            }
            Ok(fmi3Status::fmi3OK)
        })
    }
}

pub unsafe fn get_clock(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *mut fmi3Clock,
) -> fmi3Status {
    unsafe {
        call(c, "fmi3GetClock", mask::CLOCK, |inst| {
            check_vrs(
                inst,
                Ty::Clock,
                value_refs(vr, nvr, values as *const u8, nvr)?,
                nvr,
            )?;
            if nvr > 0 {
                return Err(
                    "the clock of this FMU is an input clock: fmi3GetClock is for \
                     output clocks"
                        .into(),
                );
            }
            Ok(fmi3Status::fmi3OK)
        })
    }
}

pub unsafe fn update_discrete_states(
    c: fmi3Instance,
    discrete_states_need_update: *mut fmi3Boolean,
    terminate_simulation: *mut fmi3Boolean,
    nominals_changed: *mut fmi3Boolean,
    values_changed: *mut fmi3Boolean,
    next_event_time_defined: *mut fmi3Boolean,
    next_event_time: *mut fmi3Float64,
) -> fmi3Status {
    unsafe {
        call(
            c,
            "fmi3UpdateDiscreteStates",
            mask::UPDATE_DISCRETE_STATES,
            |inst| {
                for (p, name) in [
                    (discrete_states_need_update, "discreteStatesNeedUpdate"),
                    (terminate_simulation, "terminateSimulation"),
                    (nominals_changed, "nominalsOfContinuousStatesChanged"),
                    (values_changed, "valuesOfContinuousStatesChanged"),
                    (next_event_time_defined, "nextEventTimeDefined"),
                ] {
                    if p.is_null() {
                        return Err(format!("{name} is NULL"));
                    }
                    *p = false;
                }
                if next_event_time.is_null() {
                    return Err("nextEventTime is NULL".into());
                }
                *next_event_time = 0.0; // the ticks of an input clock are the importer's to know
                let mut w = Warnings::default();
                if let Some(clock) = inst.compiled.clock
                    && inst.clock_active
                {
                    // The tick: the model samples at t and holds its outputs over one interval.
                    inst.model
                        .do_step(inst.times.time, clock.interval, &mut w)?;
                    inst.ticks += 1;
                    inst.clock_active = false;
                }
                Ok(inst.warnings("fmi3UpdateDiscreteStates", &w.0))
            },
        )
    }
}

pub unsafe fn terminate(c: fmi3Instance) -> fmi3Status {
    unsafe {
        call(c, "fmi3Terminate", mask::TERMINATE, |inst| {
            inst.phase = Phase::Terminated;
            Ok(fmi3Status::fmi3OK)
        })
    }
}

/// fmi3Reset: a panic in it (the model's constructor) leaves the instance fatal.
pub unsafe fn reset(c: fmi3Instance) -> fmi3Status {
    unsafe {
        eka_engine::call_frame::<Instance>(c, "fmi3Reset", mask::RESET, true, |inst| {
            inst.model = inst.entry.create();
            inst.phase = Phase::Instantiated;
            inst.times = Times::default();
            inst.clock_active = false;
            inst.ticks = 0;
            Ok(fmi3Status::fmi3OK)
        })
    }
}

// ------------------------------------------------------------------------------------------------
// Getting and setting variable values.

/// The variable of value reference `vr` (position `index` in the call) if it has type `want`.
fn lookup(inst: &Instance, vr: u32, index: usize, want: Ty) -> Result<&'static Var, String> {
    match inst.table().get(vr) {
        None => Err(format!(
            "valueReferences[{index}] = {vr} is not a value reference of {} (FMI 3.0: an array \
             has the value reference of its first element only)",
            inst.entry.info().model_identifier
        )),
        Some(v) if v.ty() != want => Err(format!(
            "valueReferences[{index}] = {vr} (\"{}\") is a {} variable, not {}",
            v.name,
            v.ty().name(),
            want.name()
        )),
        Some(v) => Ok(v),
    }
}

/// Whether `v` may be set in `phase` (FMI 3.0 §2.2.?: the table of fmi3Set{VariableType} per
/// state for Co-Simulation without event mode; the same rules as the FMI 2.0 layer's).
fn check_settable(var: &Var, phase: Phase) -> Result<(), String> {
    let Some(v) = var.head() else {
        return Err(format!(
            "\"{}\" is the independent variable: it cannot be set",
            var.name
        ));
    };
    let when = match phase {
        Phase::Instantiated => SetWhen::Instantiated,
        Phase::InitializationMode => SetWhen::Initialization,
        Phase::StepMode | Phase::EventMode => SetWhen::Stepping,
        _ => SetWhen::Never,
    };
    if when.allows(v) {
        return Ok(());
    }
    Err(format!(
        "\"{}\" (causality {:?}, variability {:?}) cannot be set in state {}: only {} can",
        var.name,
        v.causality,
        v.variability,
        phase.name(),
        when.rule()
    ))
}

/// The value references of a get/set call, after the NULL checks.
unsafe fn value_refs<'a, T>(
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *const T,
    n_values: usize,
) -> Result<&'a [u32], String> {
    if nvr > 0 && vr.is_null() {
        return Err(format!(
            "valueReferences is NULL but nValueReferences = {nvr}"
        ));
    }
    if n_values > 0 && values.is_null() {
        return Err(format!("values is NULL but nValues = {n_values}"));
    }
    if nvr == 0 {
        return Ok(&[]);
    }
    // SAFETY: non-NULL, nvr elements per the contract.
    Ok(unsafe { std::slice::from_raw_parts(vr, nvr) })
}

/// The checks of the slow path, made only when the fast one ([`Lookup`]) failed, for the
/// message: every value reference of a variable of type `want`, and the number of values they
/// hold `n_values` (FMI 3.0: the sum of the variables' sizes).
#[cold]
fn check_vrs(inst: &Instance, want: Ty, vrs: &[u32], n_values: usize) -> Result<(), String> {
    let mut total = 0usize;
    for (i, &r) in vrs.iter().enumerate() {
        total += lookup(inst, r, i, want)?.len as usize;
    }
    if total != n_values {
        return Err(format!(
            "nValues = {n_values}, but the {} value references hold {total} values",
            vrs.len()
        ));
    }
    Ok(())
}

/// A value type of the fmi3Get/Set families: how it is read from and written to a model.
pub trait Value: Copy {
    const TY: Ty;
    /// Element `vr` (a model value reference) of a variable of type `TY`.
    fn get(m: &dyn Model, vr: u32) -> Self;
    /// Checks `x` against the element's attributes.
    fn check(v: &Variable, x: Self) -> Result<(), String>;
    /// The fast path's check of `x` ([`Lookup::can_set`]): true only if [`Value::check`] holds
    /// (false leaves it to that check).
    fn pass(_: &Checks<Ty>, _: Self) -> bool {
        false
    }
    fn set(m: &mut dyn Model, vr: u32, x: Self) -> Result<(), String>;
    /// The model's elements of type `TY` as one array, read and written in place
    /// ([`Model::reals`]); None (the default): one [`Value::get`] or [`Value::set`] an element.
    fn in_place(_: &dyn Model) -> Option<&[Self]> {
        None
    }
    /// [`Value::in_place`], to write.
    fn in_place_mut(_: &mut dyn Model) -> Option<&mut [Self]> {
        None
    }
}

impl Value for f64 {
    const TY: Ty = Ty::Float64;
    fn get(m: &dyn Model, vr: u32) -> f64 {
        m.get_real(vr)
    }
    fn in_place(m: &dyn Model) -> Option<&[f64]> {
        m.reals()
    }
    fn in_place_mut(m: &mut dyn Model) -> Option<&mut [f64]> {
        m.reals_mut()
    }
    fn check(v: &Variable, x: f64) -> Result<(), String> {
        v.check_real(x)
    }
    fn pass(c: &Checks<Ty>, x: f64) -> bool {
        c.within(x)
    }
    fn set(m: &mut dyn Model, vr: u32, x: f64) -> Result<(), String> {
        m.set_real(vr, x)
    }
}

impl Value for i32 {
    const TY: Ty = Ty::Int32;
    fn get(m: &dyn Model, vr: u32) -> i32 {
        m.get_integer(vr)
    }
    fn check(v: &Variable, x: i32) -> Result<(), String> {
        v.check_integer(x)
    }
    fn pass(c: &Checks<Ty>, x: i32) -> bool {
        c.within(f64::from(x))
    }
    fn set(m: &mut dyn Model, vr: u32, x: i32) -> Result<(), String> {
        m.set_integer(vr, x)
    }
}

/// Enumerations: FMI 3.0 gets and sets them as Int64; the table's values are i32.
impl Value for i64 {
    const TY: Ty = Ty::Int64;
    fn get(m: &dyn Model, vr: u32) -> i64 {
        m.get_integer(vr) as i64
    }
    fn check(v: &Variable, x: i64) -> Result<(), String> {
        let Ok(y) = i32::try_from(x) else {
            return Err(format!("value {x} is no item of the enumeration"));
        };
        v.check_integer(y)?;
        match v.kind {
            Kind::Integer {
                enumeration: Some(e),
                ..
            } if !e.items.iter().any(|i| i.value == y) => {
                Err(format!("value {x} is no item of {}", e.name))
            }
            _ => Ok(()),
        }
    }
    fn set(m: &mut dyn Model, vr: u32, x: i64) -> Result<(), String> {
        m.set_integer(vr, x as i32)
    }
}

/// Booleans as the host passes them: bytes, checked to be 0 or 1 before anything reads them as
/// `bool`.
impl Value for u8 {
    const TY: Ty = Ty::Boolean;
    fn get(m: &dyn Model, vr: u32) -> u8 {
        m.get_boolean(vr) as u8
    }
    fn check(_: &Variable, x: u8) -> Result<(), String> {
        if x <= 1 {
            Ok(())
        } else {
            Err(format!("value {x} is neither true (1) nor false (0)"))
        }
    }
    fn pass(_: &Checks<Ty>, x: u8) -> bool {
        x <= 1
    }
    fn set(m: &mut dyn Model, vr: u32, x: u8) -> Result<(), String> {
        m.set_boolean(vr, x == 1)
    }
}

/// The types of which no model of this layer has a variable: every get or set of one is refused
/// by the look-up (no variable has the type), before any of these is reached.
macro_rules! no_variables {
    ($($t:ty => $ty:expr),* $(,)?) => {$(
        impl Value for $t {
            const TY: Ty = $ty;
            fn get(_: &dyn Model, vr: u32) -> $t {
                unreachable!("no {} variable {vr}", $ty.name())
            }
            fn check(_: &Variable, _: $t) -> Result<(), String> {
                Err(format!("no {} variables", $ty.name()))
            }
            fn set(_: &mut dyn Model, vr: u32, _: $t) -> Result<(), String> {
                unreachable!("no {} variable {vr}", $ty.name())
            }
        }
    )*};
}

/// Marker types for the pointer-valued families, so that they share the generic code.
#[derive(Clone, Copy)]
pub struct StringValue(pub fmi3String);
#[derive(Clone, Copy)]
pub struct BinaryValue(pub fmi3Binary);

no_variables!(
    f32 => Ty::Float32,
    i8 => Ty::Int8,
    i16 => Ty::Int16,
    u16 => Ty::UInt16,
    u32 => Ty::UInt32,
    u64 => Ty::UInt64,
    StringValue => Ty::String,
    BinaryValue => Ty::Binary,
);

/// UInt8 shares `u8` with the Booleans' bytes: a distinct wrapper.
#[derive(Clone, Copy)]
#[repr(transparent)]
pub struct UInt8Value(pub u8);
no_variables!(UInt8Value => Ty::UInt8);

/// fmi3Get{VariableType}: the values of every variable, arrays element by element, in order.
pub unsafe fn get_values<T: Value>(
    c: fmi3Instance,
    func: &'static str,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *mut T,
    n_values: usize,
) -> fmi3Status {
    unsafe {
        call(c, func, mask::GET, |inst| {
            let vrs = value_refs(vr, nvr, values as *const T, n_values)?;
            if !inst.compiled.lookup.can_get::<true>(vrs, T::TY, n_values) {
                check_vrs(inst, T::TY, vrs, n_values)?;
            }
            let (lookup, time_vr) = (&inst.compiled.lookup, inst.table().time_vr);
            let in_place = T::in_place(&*inst.model);
            let mut k = 0;
            for &r in vrs {
                if T::TY == Ty::Float64 && r == time_vr {
                    // The independent variable, a Float64 (so T is f64, and the first test is
                    // known at compile time): no scalar of the model.
                    *(values.add(k) as *mut f64) = inst.times.time;
                    k += 1;
                    continue;
                }
                let c = lookup.get(r, T::TY).expect("checked");
                let (first, len) = (c.first as usize, c.len as usize);
                // SAFETY: k + len <= n_values (checked), values points to n_values.
                let out = std::slice::from_raw_parts_mut(values.add(k), len);
                match in_place {
                    Some(all) => out.copy_from_slice(&all[first..first + len]),
                    None => {
                        for (o, e) in out.iter_mut().zip(c.first..) {
                            *o = T::get(&*inst.model, e);
                        }
                    }
                }
                k += len;
            }
            Ok(fmi3Status::fmi3OK)
        })
    }
}

/// fmi3Set{VariableType}: checks every value before setting any, so a refused call changes
/// nothing.
pub unsafe fn set_values<T: Value>(
    c: fmi3Instance,
    func: &'static str,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *const T,
    n_values: usize,
) -> fmi3Status {
    unsafe {
        call(c, func, mask::SET, |inst| {
            let vrs = value_refs(vr, nvr, values, n_values)?;
            let table = inst.table();
            let (lookup, bit) = (&inst.compiled.lookup, inst.phase as u32);
            if !lookup.can_set::<true, _>(vrs, T::TY, bit, values, n_values, T::pass) {
                check_vrs(inst, T::TY, vrs, n_values)?;
                let mut k = 0;
                for (i, &r) in vrs.iter().enumerate() {
                    let var = table.get(r).expect("checked");
                    check_settable(var, inst.phase)?;
                    for (j, e) in var.elements.iter().enumerate() {
                        T::check(e, *values.add(k)).map_err(|m| {
                            format!(
                                "valueReferences[{i}] = {r} (\"{}\"), element {}: {m}",
                                var.name,
                                j + 1
                            )
                        })?;
                        k += 1;
                    }
                }
            }
            // Each variable's elements and its values, in order (k + len <= n_values, checked).
            let mut k = 0;
            let mut runs = vrs.iter().map(|&r| {
                let c = lookup.get(r, T::TY).expect("checked");
                // SAFETY: values points to n_values.
                let new = std::slice::from_raw_parts(values.add(k), c.len as usize);
                k += new.len();
                (r, c.first, new)
            });
            let model = &mut *inst.model;
            match T::in_place_mut(model) {
                Some(all) => runs.for_each(|(_, first, new)| {
                    all[first as usize..][..new.len()].copy_from_slice(new);
                }),
                None => runs.try_for_each(|(r, first, new)| {
                    for (&x, e) in new.iter().zip(first..) {
                        T::set(&mut *model, e, x).map_err(|m| {
                            let name = &table.get(r).expect("checked").name;
                            format!("valueReference {r} (\"{name}\"): {m}")
                        })?;
                    }
                    Ok::<(), String>(())
                })?,
            }
            Ok(fmi3Status::fmi3OK)
        })
    }
}

/// fmi3GetBinary and fmi3SetBinary refuse valueSizes NULL where there are values to size, in
/// the function's frame; else None.
unsafe fn null_sizes(
    c: fmi3Instance,
    func: &'static str,
    mask: u32,
    null: bool,
    n_values: usize,
) -> Option<fmi3Status> {
    (n_values > 0 && null).then(|| unsafe {
        call(c, func, mask, |_| {
            Err(format!("valueSizes is NULL but nValues = {n_values}"))
        })
    })
}

/// fmi3GetBinary: refused by the look-up for any value reference (no Binary variables).
pub unsafe fn get_binary(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    sizes: *mut usize,
    values: *mut fmi3Binary,
    n_values: usize,
) -> fmi3Status {
    let func = "fmi3GetBinary";
    unsafe {
        null_sizes(c, func, mask::GET, sizes.is_null(), n_values)
            .unwrap_or_else(|| get_values(c, func, vr, nvr, values as *mut BinaryValue, n_values))
    }
}

/// fmi3SetBinary: refused by the look-up for any value reference (no Binary variables).
pub unsafe fn set_binary(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    sizes: *const usize,
    values: *const fmi3Binary,
    n_values: usize,
) -> fmi3Status {
    let func = "fmi3SetBinary";
    unsafe {
        null_sizes(c, func, mask::SET, sizes.is_null(), n_values)
            .unwrap_or_else(|| set_values(c, func, vr, nvr, values as *const BinaryValue, n_values))
    }
}

// ------------------------------------------------------------------------------------------------
// FMU states: the engine's ([`eka_engine::state`]), each inside this layer's call frame.

/// The phases an FMU state holds, each at its position in the serialized payload (never the
/// fatal state: the mask excludes it).
const SAVED_PHASES: [Phase; 6] = [
    Phase::Instantiated,
    Phase::InitializationMode,
    Phase::StepMode,
    Phase::Terminated,
    Phase::Error,
    Phase::EventMode,
];

impl Stateful for Instance {
    type Snapshot = Snapshot;
    const STATE: &'static str = "FMUState";
    const SIZE_FUNCTION: &'static str = "fmi3SerializedFMUStateSize";

    fn live() -> MutexGuard<'static, LiveStates<Snapshot>> {
        static LIVE: Mutex<LiveStates<Snapshot>> = Mutex::new(LiveStates::new("FMUState"));
        LIVE.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn model_hash(&self) -> u128 {
        self.compiled.token_hash
    }

    fn model_id(&self) -> &str {
        self.entry.info().model_identifier
    }

    fn take(&self) -> Snapshot {
        let phase = SAVED_PHASES.iter().position(|&p| p == self.phase);
        Snapshot {
            hash: self.compiled.token_hash,
            phase: phase.expect("the mask excludes the fatal state") as u8,
            times: self.times,
            extra: ClockState {
                active: self.clock_active,
                ticks: self.ticks,
            },
            model: self.model.clone_box(),
        }
    }

    fn restore(&mut self, s: &Snapshot) {
        self.phase = SAVED_PHASES[s.phase as usize];
        self.times = s.times;
        self.clock_active = s.extra.active;
        self.ticks = s.extra.ticks;
        self.model = s.model.clone_box();
    }

    fn serialize(s: &Snapshot) -> Vec<u8> {
        s.serialize()
    }

    fn deserialize(&self, bytes: &[u8]) -> Result<Snapshot, String> {
        let snap = Snapshot::deserialize(
            bytes,
            (self.compiled.token_hash, "instantiationToken"),
            SAVED_PHASES.len(),
            self.entry.info(),
            self.entry.create(),
        )?;
        if SAVED_PHASES[snap.phase as usize] == Phase::EventMode && !self.event_mode_used {
            return Err(
                "serialized FMU state: Event Mode, which this instance does not use \
                 (eventModeUsed = false)"
                    .into(),
            );
        }
        Ok(snap)
    }
}

// The six FMU-state functions: the engine's, each in this layer's call frame.
eka_engine::state_functions!(Instance, fmi3FMUState, fmi3Byte, deserialize_fmu_state, [
    "fmi3GetFMUState": mask::FMU_STATE,
    "fmi3SetFMUState": mask::FMU_STATE,
    "fmi3FreeFMUState": mask::FMU_STATE,
    "fmi3SerializedFMUStateSize",
    "fmi3SerializeFMUState",
    "fmi3DeserializeFMUState": mask::FMU_STATE,
]);

// ------------------------------------------------------------------------------------------------
// Stepping.

pub unsafe fn do_step(
    c: fmi3Instance,
    t: fmi3Float64,
    h: fmi3Float64,
    _no_set_fmu_state_prior: fmi3Boolean,
    event_handling_needed: *mut fmi3Boolean,
    terminate_simulation: *mut fmi3Boolean,
    early_return: *mut fmi3Boolean,
    last_successful_time: *mut fmi3Float64,
) -> fmi3Status {
    unsafe {
        call(c, "fmi3DoStep", mask::DO_STEP, |inst| {
            for (p, name) in [
                (event_handling_needed, "eventHandlingNeeded"),
                (terminate_simulation, "terminateSimulation"),
                (early_return, "earlyReturn"),
            ] {
                if p.is_null() {
                    return Err(format!("{name} is NULL"));
                }
                *p = false; // no events, never ends the simulation, never returns early
            }
            if last_successful_time.is_null() {
                return Err("lastSuccessfulTime is NULL".into());
            }
            *last_successful_time = inst.times.time;
            let end = inst.times.step_end(t, h, "fmi3EnterInitializationMode")?;
            let mut w = Warnings::default();
            match inst.compiled.clock {
                None => inst.model.do_step(t, h, &mut w)?,
                // A clocked form computes at its ticks only (fmi3UpdateDiscreteStates); a step
                // holds the outputs and may not pass a tick not yet handled.
                Some(clock) => {
                    let next = next_tick(inst, &clock);
                    if end > next + time_tol(next) {
                        return Err(format!(
                            "the step [{t:?}, {end:?}] passes the tick at {next:?} of the clock \
                             `{}`, which must be handled in Event Mode first (fmi3EnterEventMode, \
                             fmi3SetClock, fmi3UpdateDiscreteStates)",
                            clock.spec.clock
                        ));
                    }
                }
            }
            inst.times.time = end;
            *last_successful_time = end;
            Ok(inst.warnings("fmi3DoStep", &w.0))
        })
    }
}

// ------------------------------------------------------------------------------------------------
// The reasons the unsupported functions give.

pub const NO_EVENT_MODE: &str = "this FMU has no event mode (hasEventMode=\"false\")";
pub const NO_DEPENDENCIES: &str =
    "no variable dependency information (providesPerElementDependencies=\"false\")";
pub const NO_CONFIGURATION: &str =
    "this FMU has no structural parameters, hence no configuration mode";
pub const NO_CLOCKS: &str = "this FMU has no clocks";
pub const MODEL_EXCHANGE: &str =
    "a Model Exchange function (this FMU implements Co-Simulation only)";
