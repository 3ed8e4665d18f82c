//! The native C API (`eka_*`), for C and C++ hosts that want the allocation loop without FMI.
//! cbindgen turns this module into include/ekf_allocator.h, so the `///` docs are written for
//! the C reader. The header's enums of codes (`EkaMethod`, `EkaNullSpace`, `EkaWSaturation`) are
//! the core's own enums, which cbindgen reads from eka-core (cbindgen.toml says how).
//!
//! Conventions, in the style of rustls-ffi:
//! * Every export catches panics (reported as `EKA_PANIC`), checks its pointers before anything
//!   else (`EKA_NULL_POINTER`), and checks every input before changing anything, so a refused
//!   call changes nothing, neither the allocator nor the output buffers.
//! * A failure's explanation goes to a thread-local string read by `eka_last_error`; success
//!   never allocates on the step path (only the error path formats a message).
//! * The allocation loop itself is [`Controller`], shared with the native closed loop and the
//!   FMUs, so the three compute the same numbers.
//! * The robot API (`eka_robot_*`, [`robot`]) is any URDF chain: its kinematics and dynamics,
//!   and the allocator of the robot FMUs ([`eka_chain::closed_loop::ChainController`]).

use eka_core::alloc::Method;
use eka_core::control::{Controller, ControllerConfig};
use eka_core::params;
use eka_engine::{PanicOrDefault, Panicked, frame};
use nalgebra::Vector2;
use std::cell::RefCell;
use std::ffi::{CString, c_char, c_int};
use std::fmt::Display;
use std::sync::OnceLock;

/// The largest number of joints an `EkaConfig` can describe (the length of `EkaConfig.lengths`).
pub const EKA_MAX_JOINTS: usize = 64;

/// `EkaConfig.method`, one of the `EKA_METHOD_*` codes of the C enum `EkaMethod` (which cbindgen
/// generates from the core's `Method`). In Rust the field is an `i32`, not the enum: a C caller
/// may store any int there, and `eka_allocator_new` refuses an unknown code.
pub type EkaMethod = i32;
/// `EkaConfig.null_space`, one of the `EKA_NULL_SPACE_*` codes of `EkaNullSpace` (the core's
/// `NullSpaceMode`); an `i32` in Rust for the same reason.
pub type EkaNullSpace = i32;
/// `EkaConfig.w_saturation`, one of the `EKA_W_SATURATION_*` codes of `EkaWSaturation` (the
/// core's `WSaturation`); an `i32` in Rust for the same reason.
pub type EkaWSaturation = i32;

/// What an `eka_*` function returned. On anything but `EKA_OK`, `eka_last_error` explains it.
///
/// Functions taking a status (`eka_status_name`) take it as an `int`, so that any value a C
/// program may hold is safe to pass.
/// cbindgen:prefix-with-name=false
#[repr(C)]
#[allow(non_camel_case_types)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EkaStatus {
    /// Success.
    EKA_OK = 0,
    /// A required pointer argument was NULL.
    EKA_NULL_POINTER = 1,
    /// `eka_allocator_new`: a field of the `EkaConfig` is out of range; the message names it.
    EKA_INVALID_CONFIG = 2,
    /// `eka_allocator_step`: `n` is not the allocator's number of joints, or an input is NaN or
    /// infinite; the message names it. Nothing was changed.
    EKA_INVALID_INPUT = 3,
    /// A bug inside the library (a Rust panic) was caught. A handle whose step panicked refuses
    /// further steps (also with `EKA_PANIC`) until `eka_allocator_reset` (or
    /// `eka_robot_allocator_reset`) succeeds.
    EKA_PANIC = 4,
    /// `eka_robot_from_urdf*`: the URDF cannot be read or breaks a rule, the tip is no link of
    /// it, or the task is not an `EKA_TASK_*` code; the message names the file, the element and
    /// the rule, as `make robot-fmus` does.
    EKA_INVALID_ROBOT = 5,
    /// An `eka_robot_*` function was given a handle that is not live (freed already, or of the
    /// other kind), or an allocator another thread is using at the same moment.
    EKA_INVALID_HANDLE = 6,
}

impl EkaStatus {
    /// Every status (private: cbindgen would emit a public one as a C macro).
    const ALL: [EkaStatus; 7] = [
        EkaStatus::EKA_OK,
        EkaStatus::EKA_NULL_POINTER,
        EkaStatus::EKA_INVALID_CONFIG,
        EkaStatus::EKA_INVALID_INPUT,
        EkaStatus::EKA_PANIC,
        EkaStatus::EKA_INVALID_ROBOT,
        EkaStatus::EKA_INVALID_HANDLE,
    ];
}

// EkaConfig and EkaRobotConfig: one field per tuning value of eka_core::params, written by
// build.rs.
include!(concat!(env!("OUT_DIR"), "/config.rs"));

mod robot;
pub use robot::*;

impl EkaConfig {
    /// The C mirror of `c`; `None` when it has more than [`EKA_MAX_JOINTS`] joints.
    pub fn from_controller_config(c: &ControllerConfig) -> Option<Self> {
        let n = c.lengths.len();
        if n > EKA_MAX_JOINTS {
            return None;
        }
        // SAFETY: EkaConfig is plain data (integers and floats): all-zero bytes are a value.
        let mut out: EkaConfig = unsafe { std::mem::zeroed() };
        out.struct_size = std::mem::size_of::<EkaConfig>() as u32;
        out.n_joints = n as u32;
        out.lengths[..n].copy_from_slice(&c.lengths);
        for (k, p) in params::REAL.iter().enumerate() {
            out.real_field_mut(k).copy_from_slice((p.get)(c));
        }
        for (k, p) in params::ENUMS.iter().enumerate() {
            *out.enum_field_mut(k) = (p.get)(c);
        }
        for (k, p) in params::BOOLS.iter().enumerate() {
            *out.bool_field_mut(k) = u8::from((p.get)(c));
        }
        Some(out)
    }

    /// The [`ControllerConfig`] this describes. Checks the codes, the flags and `n_joints` only
    /// (a code from C is compared with the core's, never cast into its enum); the values are
    /// checked by [`Controller::new`], in the core's names.
    pub fn to_controller_config(&self) -> Result<ControllerConfig, String> {
        let n = self.n_joints as usize;
        if !(1..=EKA_MAX_JOINTS).contains(&n) {
            return Err(format!(
                "n_joints = {n} is outside 1 to EKA_MAX_JOINTS = {EKA_MAX_JOINTS}"
            ));
        }
        let mut c = params::defaults(self.lengths[..n].to_vec());
        for (k, p) in params::REAL.iter().enumerate() {
            (p.get_mut)(&mut c).copy_from_slice(self.real_field(k));
        }
        let code = |k| (*self.enum_field(k), Self::enum_prefix(k));
        set_codes(&mut c, code, |k| *self.bool_field(k))?;
        Ok(c)
    }
}

/// Sets the enumerated and Boolean tuning values of `c` from a C config's codes (`code(k)`: that
/// of `params::ENUMS[k]` and its C prefix) and flags (`flag(k)`: that of `params::BOOLS[k]`): a
/// code is compared with the core's, never cast into its enum, and an unknown code or a flag other
/// than 0 or 1 is refused by name. For `EkaConfig` and `EkaRobotConfig` alike.
fn set_codes(
    c: &mut ControllerConfig,
    code: impl Fn(usize) -> (i32, &'static str),
    flag: impl Fn(usize) -> u8,
) -> Result<(), String> {
    for (k, p) in params::ENUMS.iter().enumerate() {
        let (v, prefix) = code(k);
        if !(p.set)(c, v) {
            let lo = p.items.iter().map(|i| i.value).min().unwrap_or(0);
            let hi = p.items.iter().map(|i| i.value).max().unwrap_or(0);
            return Err(format!(
                "{} = {v} is not an {prefix}_* code ({lo} to {hi})",
                p.name
            ));
        }
    }
    for (k, p) in params::BOOLS.iter().enumerate() {
        (p.set)(c, flag_value(p.name, flag(k))?);
    }
    Ok(())
}

/// The C flag `name` = `v`: 0 or 1, anything else refused by name.
fn flag_value(name: &str, v: u8) -> Result<bool, String> {
    match v {
        0 => Ok(false),
        1 => Ok(true),
        v => Err(format!("{name} = {v} is not 0 or 1")),
    }
}

/// An allocator: the allocation loop of one arm, with its state (the EKF's estimate and
/// covariance). Opaque; made by `eka_allocator_new`, freed by `eka_allocator_free`.
///
/// Thread safety: a handle may move between threads but must be used by one thread at a time;
/// distinct handles are independent (the library's mutable global state is the per-thread error
/// message and the table of live robot handles, behind a lock).
pub struct EkaAllocator {
    ctl: Controller,
    /// The torques of the sample being computed, copied out once complete.
    tau: Vec<f64>,
    /// Set while `sample` runs: still set afterwards means it panicked, and the state is suspect.
    poisoned: bool,
}

/// Compiles only while `EkaStatus::ALL` names every variant: a new one is a compile error here,
/// to be listed there. (The tuning enums' lists are checked the same way in eka_core::params.)
#[allow(dead_code)]
fn every_variant_listed(s: EkaStatus) {
    match s {
        EkaStatus::EKA_OK
        | EkaStatus::EKA_NULL_POINTER
        | EkaStatus::EKA_INVALID_CONFIG
        | EkaStatus::EKA_INVALID_INPUT
        | EkaStatus::EKA_PANIC
        | EkaStatus::EKA_INVALID_ROBOT
        | EkaStatus::EKA_INVALID_HANDLE => {}
    }
}

// ------------------------------------------------------------------------------------------------
// Errors.

thread_local! {
    static LAST_ERROR: RefCell<String> = const { RefCell::new(String::new()) };
}

/// A refused call: its status and the explanation (without the function's name).
struct Fail(EkaStatus, String);

fn null(arg: &str) -> Fail {
    Fail(EkaStatus::EKA_NULL_POINTER, format!("{arg} is NULL"))
}

/// Refuses a NULL pointer argument `arg`.
fn non_null<T>(p: *const T, arg: &str) -> Result<(), Fail> {
    if p.is_null() { Err(null(arg)) } else { Ok(()) }
}

fn invalid_input(msg: impl Display) -> Fail {
    Fail(EkaStatus::EKA_INVALID_INPUT, msg.to_string())
}

fn set_last_error(msg: String) {
    // During thread teardown the slot may be gone; the status still tells the caller.
    // try_borrow_mut: this also runs after a caught panic, where nothing may panic again.
    let _ = LAST_ERROR.try_with(|e| {
        if let Ok(mut slot) = e.try_borrow_mut() {
            *slot = msg;
        }
    });
}

/// What an export returns when a panic was caught in it (the engine's [`PanicOrDefault`]):
/// `EKA_PANIC` for a status; the engine's own impls give NULL for the `eka_*_name` strings and 0
/// for the counts.
impl PanicOrDefault for EkaStatus {
    const PANICKED: Self = EkaStatus::EKA_PANIC;
    const PANICKED_FATAL: Self = EkaStatus::EKA_PANIC;
}

/// Runs the body of export `func` in the engine's one panic boundary: a refusal or a panic
/// becomes its status and the thread's last error, "func: problem".
fn guard(func: &str, body: impl FnOnce() -> Result<(), Fail>) -> EkaStatus {
    frame(
        || match body() {
            Ok(()) => EkaStatus::EKA_OK,
            Err(Fail(status, msg)) => {
                set_last_error(format!("{func}: {msg}"));
                status
            }
        },
        |text| {
            set_last_error(format!("{func}: internal error (panic): {text}"));
            Panicked::Error
        },
    )
}

/// A step's outputs: `tau` to `tau_out` and, unless it is NULL, `dq` to `dq_out`.
///
/// # Safety
/// `tau_out` points to `tau.len()` writable doubles, `dq_out` is NULL or points to `dq.len()`;
/// `ptr::copy` allows them to overlap the step's inputs, whose borrows have ended.
unsafe fn write_step(tau: &[f64], dq: &[f64], tau_out: *mut f64, dq_out: *mut f64) {
    // SAFETY: the caller's promise.
    unsafe {
        std::ptr::copy(tau.as_ptr(), tau_out, tau.len());
        if !dq_out.is_null() {
            std::ptr::copy(dq.as_ptr(), dq_out, dq.len());
        }
    }
}

/// Refuses a NULL `out`, then sets `*out` to NULL, so that a call that fails leaves NULL there.
///
/// # Safety
/// `out` is NULL or writable.
unsafe fn clear_out<T>(out: *mut *mut T) -> Result<(), Fail> {
    non_null(out, "out")?;
    // SAFETY: non-NULL and writable (the caller's promise).
    unsafe { out.write(std::ptr::null_mut()) };
    Ok(())
}

/// Refuses a step on a handle whose last step panicked (`poisoned`), until `reset` clears it.
fn refuse_poisoned(poisoned: bool, reset: &str) -> Result<(), Fail> {
    if poisoned {
        Err(Fail(
            EkaStatus::EKA_PANIC,
            format!("a previous step panicked; call {reset} first"),
        ))
    } else {
        Ok(())
    }
}

/// Runs a handle's sample with its `poisoned` flag set, so that a sample that panics (reported
/// by the export's guard) leaves the handle refusing steps; a refused sample, undone, is
/// `EKA_INVALID_INPUT` with its reason.
fn sample_flagged<T, E: Display>(
    poisoned: &mut bool,
    sample: impl FnOnce() -> Result<T, E>,
) -> Result<T, Fail> {
    *poisoned = true;
    let sampled = sample();
    *poisoned = false;
    sampled.map_err(|e| invalid_input(format_args!("{e}")))
}

/// Refuses a non-finite entry of `x`, naming it (`name[i]`).
fn check_finite(name: &str, x: &[f64]) -> Result<(), Fail> {
    match x.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(invalid_input(format_args!(
            "{name}[{i}] is {} (inputs must be finite)",
            x[i]
        ))),
    }
}

// ------------------------------------------------------------------------------------------------
// Exports.

/// Copies the message of the last failed `eka_*` call on this thread into `buf`, NUL-terminated
/// and truncated to `len` bytes including the NUL (at a UTF-8 character boundary), and returns
/// the full message's length in bytes, without the NUL: a return value >= `len` means it was
/// truncated. Call with `buf = NULL, len = 0` to learn the size, then allocate it + 1.
///
/// The message names the function and the problem, e.g. "eka_allocator_step: q[2] is NaN
/// (inputs must be finite)". Successful calls leave it unchanged; it is "" (length 0) on a thread
/// where nothing has failed. It is per thread: read it on the thread of the failed call.
///
/// # Safety
/// `buf` is NULL or points to at least `len` writable bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_last_error(buf: *mut c_char, len: usize) -> usize {
    eka_engine::guard(|| {
        LAST_ERROR
            .try_with(|e| {
                let msg = e.borrow();
                if !buf.is_null() && len > 0 {
                    let mut take = msg.len().min(len - 1);
                    while !msg.is_char_boundary(take) {
                        take -= 1;
                    }
                    // SAFETY: the caller provides `len` bytes at `buf`; take + 1 <= len.
                    unsafe {
                        std::ptr::copy_nonoverlapping(msg.as_ptr().cast::<c_char>(), buf, take);
                        *buf.add(take) = 0;
                    }
                }
                msg.len()
            })
            .unwrap_or(0)
    })
}

/// The NUL-terminated names of an enum's values, built once from the enum itself (no name or
/// code is written here), for the `eka_*_name` exports: static strings C never frees.
struct Names(OnceLock<Vec<(i32, CString)>>);

impl Names {
    const fn new() -> Self {
        Names(OnceLock::new())
    }

    /// The name of `code` among `values` (each a code and its name), or NULL.
    fn of<T: Copy>(
        &self,
        code: i32,
        values: &[T],
        entry: impl Fn(T) -> (i32, String),
    ) -> *const c_char {
        eka_engine::guard(|| {
            self.0
                .get_or_init(|| {
                    let entry = |v| {
                        let (c, name) = entry(v);
                        (c, CString::new(name).expect("no NUL in a name"))
                    };
                    values.iter().copied().map(entry).collect()
                })
                .iter()
                .find(|(c, _)| *c == code)
                .map_or(std::ptr::null(), |(_, name)| name.as_ptr())
        })
    }
}

/// The name of a status, e.g. "EKA_INVALID_INPUT": a static NUL-terminated string, never to be
/// freed. NULL for a value that is not an `EkaStatus`.
#[unsafe(no_mangle)]
pub extern "C" fn eka_status_name(status: c_int) -> *const c_char {
    static NAMES: Names = Names::new();
    // The variants' names are the C enumerators' (the enum opts out of cbindgen's prefix).
    NAMES.of(status, &EkaStatus::ALL, |s| (s as i32, format!("{s:?}")))
}

/// The short stable name of a method code, e.g. "ekf2" for `EKA_METHOD_EKF2` (the names the
/// crate's tools use): a static NUL-terminated string, never to be freed. NULL for an unknown
/// code.
#[unsafe(no_mangle)]
pub extern "C" fn eka_method_name(method: EkaMethod) -> *const c_char {
    static NAMES: Names = Names::new();
    NAMES.of(method, &Method::ALL, |m| (m as i32, m.name().to_owned()))
}

/// Fills `*out` with the crate's defaults: the paper's arm (3 links of 0.4 m), method
/// `EKA_METHOD_EKF2` and the paper's tuning. Lengths past `n_joints` are 0. Call it as
/// `eka_config_default(&cfg, sizeof cfg)`: `size` is the size of the caller's struct, never the
/// library's, so that a program built against another version's header is refused instead of
/// written past.
///
/// Returns `EKA_NULL_POINTER` if `out` is NULL, `EKA_INVALID_CONFIG` if `size` is not this
/// library's `sizeof(EkaConfig)` (the message gives both sizes). On failure nothing is written.
///
/// # Safety
/// `out` is NULL or points to at least `size` writable bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_config_default(out: *mut EkaConfig, size: usize) -> EkaStatus {
    guard("eka_config_default", || {
        non_null(out, "out")?;
        check_struct_size(size).map_err(|e| Fail(EkaStatus::EKA_INVALID_CONFIG, e))?;
        let c = EkaConfig::from_controller_config(&ControllerConfig::default())
            .expect("the default arm fits in EKA_MAX_JOINTS");
        // SAFETY: non-NULL, and the caller provides `size` writable bytes, which is the size of
        // an EkaConfig (checked above).
        unsafe { out.write(c) };
        Ok(())
    })
}

/// Refuses a caller's struct of `size` bytes unless it is this library's `EkaConfig`.
fn check_struct_size(size: usize) -> Result<(), String> {
    let ours = std::mem::size_of::<EkaConfig>();
    if size == ours {
        Ok(())
    } else {
        Err(format!(
            "the caller's EkaConfig has {size} bytes but this library's has {ours}: build \
             against this library's header, and pass sizeof(EkaConfig) as the caller sees it"
        ))
    }
}

/// Builds an allocator from `*cfg` (read, not kept) into `*out`, which the caller owns and frees
/// with `eka_allocator_free`. The allocator starts in the state of a fresh reset.
///
/// Returns `EKA_NULL_POINTER` if `cfg` or `out` is NULL, `EKA_INVALID_CONFIG` (the message names
/// the field) if a field is out of range. On failure `*out` is set to NULL (when `out` is not).
///
/// # Safety
/// `cfg` is NULL or points to an initialised `EkaConfig`; `out` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_allocator_new(
    cfg: *const EkaConfig,
    out: *mut *mut EkaAllocator,
) -> EkaStatus {
    guard("eka_allocator_new", || {
        // SAFETY: NULL or writable.
        unsafe { clear_out(out) }?;
        non_null(cfg, "cfg")?;
        let invalid = |e: &dyn Display| Fail(EkaStatus::EKA_INVALID_CONFIG, format!("cfg: {e}"));
        // The size field first, through a raw pointer: a struct from another header version may
        // be shorter than ours, and no reference to the whole of it may be formed before this.
        // SAFETY: non-NULL; struct_size is the first field in every version.
        let size = unsafe { std::ptr::addr_of!((*cfg).struct_size).read_unaligned() };
        check_struct_size(size as usize).map_err(|e| invalid(&format!("struct_size: {e}")))?;
        // SAFETY: an initialised EkaConfig of this library's size.
        let cfg = unsafe { &*cfg };
        let cc = cfg.to_controller_config().map_err(|e| invalid(&e))?;
        let ctl = Controller::new(cc).map_err(|e| invalid(&e))?;
        let n = ctl.n();
        let a = Box::new(EkaAllocator {
            ctl,
            tau: vec![0.0; n],
            poisoned: false,
        });
        // SAFETY: non-NULL (clear_out) and writable.
        unsafe { out.write(Box::into_raw(a)) };
        Ok(())
    })
}

/// Frees an allocator made by `eka_allocator_new`. NULL is harmless. `a` must not be used
/// afterwards.
///
/// # Safety
/// `a` is NULL or a handle from `eka_allocator_new` not yet freed.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_allocator_free(a: *mut EkaAllocator) {
    guard("eka_allocator_free", || {
        if !a.is_null() {
            // SAFETY: a live handle from Box::into_raw, freed once.
            drop(unsafe { Box::from_raw(a) });
        }
        Ok(())
    });
}

/// One control sample, to be called every Ts seconds: from the measured joint angles `q` (rad)
/// and rates `qd` (rad/s), `n` entries each, and the end-effector reference (`y_ref_x`,
/// `y_ref_y`) (m, in the arm's base frame), writes the joint torques (N·m) into `tau_out` and,
/// unless `dq_out` is NULL, the commanded joint increments dq (rad, |dq_i| <= qd_sat Ts) into
/// `dq_out`, `n` entries each. The outputs are written last, so they may alias the inputs.
///
/// Returns `EKA_NULL_POINTER` if `a`, `q`, `qd` or `tau_out` is NULL; `EKA_INVALID_INPUT` if `n`
/// is not `eka_allocator_n_joints(a)`, an input is NaN or infinite, or the sample would not be
/// finite (a `qd` or a `kw` so large that tau = kw (dq/Ts - qd) overflows: the sample is undone).
/// A refused step changes nothing: neither the allocator's state nor the output buffers. A successful step allocates no
/// memory.
///
/// # Safety
/// `a` is NULL or a live handle, used by no other thread during the call; `q`, `qd` are NULL or
/// point to `n` readable doubles; `tau_out` and `dq_out` are NULL or point to `n` writable
/// doubles.
#[unsafe(no_mangle)]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn eka_allocator_step(
    a: *mut EkaAllocator,
    q: *const f64,
    qd: *const f64,
    n: usize,
    y_ref_x: f64,
    y_ref_y: f64,
    tau_out: *mut f64,
    dq_out: *mut f64,
) -> EkaStatus {
    guard("eka_allocator_step", || {
        // SAFETY: NULL or a live handle used by this thread only.
        let a = unsafe { a.as_mut() }.ok_or_else(|| null("a"))?;
        for (p, name) in [(q, "q"), (qd, "qd"), (tau_out.cast_const(), "tau_out")] {
            non_null(p, name)?;
        }
        refuse_poisoned(a.poisoned, "eka_allocator_reset")?;
        let joints = a.ctl.n();
        if n != joints {
            return Err(invalid_input(format_args!(
                "n = {n}, but the allocator has {joints} joints"
            )));
        }
        // SAFETY: non-NULL, and the caller provides n readable doubles at each.
        let (q, qd) = unsafe {
            (
                std::slice::from_raw_parts(q, n),
                std::slice::from_raw_parts(qd, n),
            )
        };
        check_finite("q", q)?;
        check_finite("qd", qd)?;
        for (v, name) in [(y_ref_x, "y_ref_x"), (y_ref_y, "y_ref_y")] {
            if !v.is_finite() {
                return Err(invalid_input(format_args!(
                    "{name} is {v} (inputs must be finite)"
                )));
            }
        }
        let y_ref = Vector2::new(y_ref_x, y_ref_y);
        // Refused and undone: the allocator is as it was, and the outputs are not written.
        sample_flagged(&mut a.poisoned, || {
            a.ctl.try_sample(q, qd, &y_ref, &mut a.tau)
        })?;
        // SAFETY: the caller provides n writable doubles at tau_out (and at dq_out unless NULL).
        unsafe { write_step(&a.tau, a.ctl.last_dq(), tau_out, dq_out) };
        Ok(())
    })
}

/// Brings the allocator back to the state right after `eka_allocator_new` (the EKF's estimate
/// and covariance, the last dq), e.g. when the arm is re-homed. Also clears the refusal that
/// follows a panic.
///
/// # Safety
/// `a` is NULL (refused with `EKA_NULL_POINTER`) or a live handle, used by no other thread
/// during the call.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_allocator_reset(a: *mut EkaAllocator) -> EkaStatus {
    guard("eka_allocator_reset", || {
        // SAFETY: NULL or a live handle used by this thread only.
        let a = unsafe { a.as_mut() }.ok_or_else(|| null("a"))?;
        a.ctl.reset();
        a.tau.fill(0.0);
        a.poisoned = false;
        Ok(())
    })
}

/// The number of joints n of the allocator (`EkaConfig.n_joints`), the `n` that
/// `eka_allocator_step` expects; 0 for NULL.
///
/// # Safety
/// `a` is NULL or a live handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_allocator_n_joints(a: *const EkaAllocator) -> usize {
    eka_engine::guard(|| {
        // SAFETY: NULL or a live handle.
        unsafe { a.as_ref() }.map_or(0, |a| a.ctl.n())
    })
}
