//! The robot API (`eka_robot_*`): any serial chain of a URDF, its kinematics and dynamics, and
//! the paper's allocator on it with joint-limit rows and gravity compensation, the same loop as
//! the robot FMUs (`<Name>Allocator`, `<Name>Arm`), with the same defaults
//! ([`eka_chain::robot::RobotSettings`]) and the same numbers.
//!
//! Handles are checked, not trusted: every `eka_robot_*` function looks its handle up in the
//! library's table of live handles before touching it, so a freed handle, a handle of the other
//! kind or a pointer the library never made is refused with `EKA_INVALID_HANDLE` (read under a
//! shared lock held for the call, which `*_free` waits for). The check is by address: once a
//! new handle is given the address of a freed one, the old pointer names the new handle.

use super::{
    EkaRobotConfig, EkaStatus, Fail, check_finite, clear_out, flag_value, guard, invalid_input,
    non_null, refuse_poisoned, sample_flagged, set_codes, write_step,
};
use eka_chain::closed_loop::{ChainController, ChainPlant};
use eka_chain::robot::{RobotSettings, advance, check_ranges, tuning_params};
use eka_chain::{Chain, Dynamics, Kinematics, Task};
use eka_core::params;
use nalgebra::{DMatrix, Vector3};
use std::collections::HashMap;
use std::ffi::{CStr, c_char};
use std::fmt::Display;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{LazyLock, Mutex, PoisonError, RwLock, RwLockReadGuard};

/// The most joints an `EkaRobot` may have (the length of `EkaRobotConfig.qd_sat`): the chain
/// library's limit, far above any arm's.
pub const EKA_ROBOT_MAX_JOINTS: usize = 256;
const _: () = assert!(EKA_ROBOT_MAX_JOINTS == eka_chain::chain::MAX_JOINTS);

/// The longest step `eka_robot_integrate` takes (s), as the arm FMUs.
pub const EKA_ROBOT_MAX_STEP: f64 = 100.0;
const _: () = assert!(EKA_ROBOT_MAX_STEP == eka_core::dynamics::MAX_STEP);

/// A task code, one of the `EKA_TASK_*` codes of the C enum `EkaTask` (which cbindgen generates
/// from the chain library's `Task`); an `i32` in Rust, so that any int a C caller passes is
/// refused rather than held as an invalid enum.
pub type EkaTask = i32;

/// How many computations (`eka_robot_pose`, `eka_robot_aba`, ...) may run on one robot at once
/// without waiting: each takes one of this many workspaces, made with the robot.
const WORKSPACES: usize = 8;

/// A robot: the serial chain of a URDF from its root to a tip, and a task on the tip. Opaque;
/// made by `eka_robot_from_urdf` or `eka_robot_from_urdf_file`, freed by `eka_robot_free`.
///
/// Thread safety: its computations (`eka_robot_pose`, `eka_robot_jacobian`, `eka_robot_rnea`,
/// `eka_robot_gravity`, `eka_robot_mass_matrix`, `eka_robot_aba`, `eka_robot_integrate`) may be
/// called from several threads at once on one robot; it must not be freed while one runs.
pub struct EkaRobot {
    chain: Chain,
    task: Task,
    pool: Box<[Mutex<Work>]>,
}

/// The storage of one computation, made once per workspace.
struct Work {
    kin: Kinematics,
    dynamics: Dynamics,
    plant: ChainPlant,
    y: Vec<f64>,
    q: Vec<f64>,
    qd: Vec<f64>,
    out: Vec<f64>,
    mass: DMatrix<f64>,
}

/// An allocator on a robot: the EKF (or a baseline) with its state, the velocity loop and the
/// gravity compensation. Opaque; made by `eka_robot_allocator_new`, freed by
/// `eka_robot_allocator_free`. It keeps its own copy of the robot, which may be freed first.
///
/// Thread safety: one thread at a time; a call while another thread is inside one on the same
/// handle is refused with `EKA_INVALID_HANDLE`. Distinct handles are independent.
pub struct EkaRobotAllocator {
    ctl: ChainController,
    /// The controller's state right after construction, for `eka_robot_allocator_reset`.
    fresh: Vec<f64>,
    tau: Vec<f64>,
    busy: AtomicBool,
    /// Set while a step runs: still set afterwards means it panicked.
    poisoned: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Robot,
    Allocator,
}

/// The live handles, by address.
static LIVE: LazyLock<RwLock<HashMap<usize, Kind>>> = LazyLock::new(|| RwLock::new(HashMap::new()));

fn live() -> RwLockReadGuard<'static, HashMap<usize, Kind>> {
    LIVE.read().unwrap_or_else(PoisonError::into_inner)
}

fn register<T>(b: Box<T>, kind: Kind) -> *mut T {
    let p = Box::into_raw(b);
    LIVE.write()
        .unwrap_or_else(PoisonError::into_inner)
        .insert(p as usize, kind);
    p
}

/// Removes a live handle of `kind` from the table and frees it; `false` if it was none.
fn unregister<T>(p: *mut T, kind: Kind) -> bool {
    let mut table = LIVE.write().unwrap_or_else(PoisonError::into_inner);
    if table.get(&(p as usize)) != Some(&kind) {
        return false;
    }
    table.remove(&(p as usize));
    if table.is_empty() {
        // Its storage goes with the last handle: a program that frees what it made holds nothing
        // of the library's at exit (valgrind sees no block).
        *table = HashMap::new();
    }
    // SAFETY: a live handle of this kind came from Box::into_raw in `register`, and no call
    // holds it: each holds the table's read lock, which this write lock excludes.
    drop(unsafe { Box::from_raw(p) });
    true
}

fn not_live(arg: &str, kind: Kind) -> Fail {
    let (ty, made) = match kind {
        Kind::Robot => ("EkaRobot", "eka_robot_from_urdf*"),
        Kind::Allocator => ("EkaRobotAllocator", "eka_robot_allocator_new"),
    };
    Fail(
        EkaStatus::EKA_INVALID_HANDLE,
        format!("{arg} is not a live {ty} (freed already, or not made by {made})"),
    )
}

/// Runs `body` on the robot `r`, checked live, with the table's read lock held.
fn with_robot<T>(
    r: *const EkaRobot,
    body: impl FnOnce(&EkaRobot) -> Result<T, Fail>,
) -> Result<T, Fail> {
    non_null(r, "r")?;
    let table = live();
    if table.get(&(r as usize)) != Some(&Kind::Robot) {
        return Err(not_live("r", Kind::Robot));
    }
    // SAFETY: live, and not freed while the read lock is held.
    let out = body(unsafe { &*r });
    drop(table);
    out
}

/// Runs `body` on the allocator `a`, checked live and not in use by another thread.
fn with_allocator<T>(
    a: *mut EkaRobotAllocator,
    body: impl FnOnce(&mut EkaRobotAllocator) -> Result<T, Fail>,
) -> Result<T, Fail> {
    non_null(a, "a")?;
    let table = live();
    if table.get(&(a as usize)) != Some(&Kind::Allocator) {
        return Err(not_live("a", Kind::Allocator));
    }
    // SAFETY: live and not freed while the read lock is held; `busy` gives this call the only
    // reference (the flag is only read through a shared reference).
    let busy = unsafe { &(*a).busy };
    if busy
        .compare_exchange(false, true, Ordering::Acquire, Ordering::Relaxed)
        .is_err()
    {
        return Err(Fail(
            EkaStatus::EKA_INVALID_HANDLE,
            "a is in use by another thread (an allocator takes one call at a time)".into(),
        ));
    }
    /// Clears the flag when the call ends, returned or unwound.
    struct Release<'a>(&'a AtomicBool);
    impl Drop for Release<'_> {
        fn drop(&mut self) {
            self.0.store(false, Ordering::Release);
        }
    }
    let _release = Release(busy);
    // SAFETY: as above; this call holds the flag, so no other reference to `*a` exists.
    let out = body(unsafe { &mut *a });
    drop(_release);
    drop(table);
    out
}

impl EkaRobot {
    fn new(chain: Chain, task: Task) -> Self {
        let n = chain.n();
        let work = || {
            Mutex::new(Work {
                kin: Kinematics::new(&chain),
                dynamics: Dynamics::new(&chain),
                plant: ChainPlant::new(chain.clone(), Vector3::zeros()),
                y: vec![0.0; task.output_dim()],
                q: vec![0.0; n],
                qd: vec![0.0; n],
                out: vec![0.0; n],
                mass: DMatrix::zeros(n, n),
            })
        };
        let pool = (0..WORKSPACES).map(|_| work()).collect();
        EkaRobot { chain, task, pool }
    }

    /// Runs `body` in a free workspace (waiting for one when all are taken); nothing allocates.
    fn with_work<T>(&self, body: impl FnOnce(&Chain, &mut Work) -> T) -> T {
        thread_local! {
            static SLOT: usize = {
                static NEXT: AtomicUsize = AtomicUsize::new(0);
                NEXT.fetch_add(1, Ordering::Relaxed)
            };
        }
        let start = SLOT.try_with(|s| *s).unwrap_or(0) % self.pool.len();
        let len = self.pool.len();
        let mut guard = (0..len)
            .find_map(|k| self.pool[(start + k) % len].try_lock().ok())
            .unwrap_or_else(|| {
                self.pool[start]
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
            });
        body(&self.chain, &mut guard)
    }

    /// Refuses `n` unless it is the robot's number of joints.
    fn check_n(&self, n: usize) -> Result<(), Fail> {
        if n == self.chain.n() {
            Ok(())
        } else {
            Err(invalid_input(format_args!(
                "n = {n}, but the robot has {} joints",
                self.chain.n()
            )))
        }
    }
}

fn invalid_robot(msg: impl Display) -> Fail {
    Fail(EkaStatus::EKA_INVALID_ROBOT, msg.to_string())
}

fn invalid_config(msg: impl Display) -> Fail {
    Fail(EkaStatus::EKA_INVALID_CONFIG, msg.to_string())
}

/// A NUL-terminated UTF-8 argument.
///
/// # Safety
/// `p` is NULL or a NUL-terminated string.
unsafe fn text<'a>(p: *const c_char, arg: &str) -> Result<&'a str, Fail> {
    non_null(p, arg)?;
    // SAFETY: non-NULL and NUL-terminated (the caller's promise).
    unsafe { CStr::from_ptr(p) }
        .to_str()
        .map_err(|e| invalid_robot(format_args!("{arg} is not UTF-8: {e}")))
}

/// `n` doubles at `p`, which must not be NULL.
///
/// # Safety
/// `p` is NULL or points to `n` readable doubles.
unsafe fn doubles<'a>(p: *const f64, n: usize, arg: &str) -> Result<&'a [f64], Fail> {
    non_null(p, arg)?;
    // SAFETY: non-NULL, and the caller provides n doubles.
    let s = unsafe { std::slice::from_raw_parts(p, n) };
    check_finite(arg, s)?;
    Ok(s)
}

/// Copies `v` to `out` once every entry is finite; a result that is not is refused (and nothing
/// written), as the allocator's.
///
/// # Safety
/// `out` points to `v.len()` writable doubles.
unsafe fn write_finite(v: &[f64], out: *mut f64, what: &str) -> Result<(), Fail> {
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(invalid_input(format_args!(
            "{what}[{i}] would be {} (the inputs are too large for the chain): nothing is written",
            v[i]
        )));
    }
    // SAFETY: the caller's promise; `ptr::copy` allows `out` to overlap the inputs, whose
    // borrows have ended.
    unsafe { std::ptr::copy(v.as_ptr(), out, v.len()) };
    Ok(())
}

/// The gravity argument: NULL means none (zero); otherwise 3 finite values.
///
/// # Safety
/// `g` is NULL or points to 3 readable doubles.
unsafe fn gravity(g: *const f64) -> Result<Vector3<f64>, Fail> {
    if g.is_null() {
        return Ok(Vector3::zeros());
    }
    // SAFETY: the caller's promise.
    let s = unsafe { doubles(g, 3, "gravity") }?;
    Ok(Vector3::new(s[0], s[1], s[2]))
}

/// The robot of URDF text `xml` with the task `task` on `tip`, checked as the robot FMUs check
/// it (the chain's rules, then the physical ranges).
fn build_robot(xml: &str, tip: &str, task: EkaTask, out: *mut *mut EkaRobot) -> Result<(), Fail> {
    let task = Task::from_i32(task).ok_or_else(|| {
        invalid_robot(format_args!(
            "task = {task} is not an EKA_TASK_* code (0 to {})",
            Task::ALL.len() - 1
        ))
    })?;
    let chain = Chain::from_urdf_str(xml, tip).map_err(invalid_robot)?;
    check_ranges(&chain).map_err(invalid_robot)?;
    let r = register(Box::new(EkaRobot::new(chain, task)), Kind::Robot);
    // SAFETY: `out` is non-NULL and writable (checked by the callers).
    unsafe { out.write(r) };
    Ok(())
}

/// Reads a robot from the URDF file at `path` (NUL-terminated): the serial chain from the URDF's
/// root link to the link `tip`, with the task `task` (`EKA_TASK_PLANAR`, `EKA_TASK_POSITION` or
/// `EKA_TASK_POSE`) on the tip. The caller owns `*out` and frees it with `eka_robot_free`.
///
/// The URDF is checked as `make robot-fmus` checks it: on `EKA_INVALID_ROBOT` the message names
/// the file, the element and the rule (e.g. "panda.urdf: joint `j2` <limit>: velocity 0 is
/// outside [1e-6, 1e7]"). `EKA_NULL_POINTER` if an argument is NULL. On failure `*out` is NULL
/// (when `out` is not).
///
/// # Safety
/// `path` and `tip` are NULL or NUL-terminated strings; `out` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_from_urdf_file(
    path: *const c_char,
    tip: *const c_char,
    task: EkaTask,
    out: *mut *mut EkaRobot,
) -> EkaStatus {
    guard("eka_robot_from_urdf_file", || {
        // SAFETY: NULL or writable.
        unsafe { clear_out(out) }?;
        // SAFETY: the caller's promises.
        let (path, tip) = unsafe { (text(path, "path")?, text(tip, "tip")?) };
        let xml = std::fs::read_to_string(path)
            .map_err(|e| invalid_robot(format_args!("{path}: {e}")))?;
        build_robot(&xml, tip, task, out).map_err(|Fail(s, m)| Fail(s, format!("{path}: {m}")))
    })
}

/// Reads a robot from the URDF text of `len` bytes at `xml` (UTF-8; no NUL needed), as
/// `eka_robot_from_urdf_file` does from a file. The text is not kept.
///
/// # Safety
/// `xml` is NULL or points to `len` readable bytes; `tip` is NULL or a NUL-terminated string;
/// `out` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_from_urdf(
    xml: *const c_char,
    len: usize,
    tip: *const c_char,
    task: EkaTask,
    out: *mut *mut EkaRobot,
) -> EkaStatus {
    guard("eka_robot_from_urdf", || {
        // SAFETY: NULL or writable.
        unsafe { clear_out(out) }?;
        non_null(xml, "xml")?;
        // SAFETY: the caller provides len bytes at xml.
        let bytes = unsafe { std::slice::from_raw_parts(xml.cast::<u8>(), len) };
        let xml = std::str::from_utf8(bytes)
            .map_err(|e| invalid_robot(format_args!("the URDF is not UTF-8: {e}")))?;
        // SAFETY: the caller's promise.
        let tip = unsafe { text(tip, "tip") }?;
        build_robot(xml, tip, task, out)
    })
}

/// Frees a robot. NULL is harmless; a pointer that is not a live robot (freed already) is
/// ignored, and `eka_last_error` says so. Allocators made on it keep working.
///
/// # Safety
/// `r` is NULL or a pointer from `eka_robot_from_urdf*`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_free(r: *mut EkaRobot) {
    guard("eka_robot_free", || {
        if r.is_null() || unregister(r, Kind::Robot) {
            Ok(())
        } else {
            Err(not_live("r", Kind::Robot))
        }
    });
}

/// Runs a count-returning query, 0 for NULL, a handle that is not live, or a panic.
fn count(r: *const EkaRobot, f: impl FnOnce(&EkaRobot) -> usize) -> usize {
    eka_engine::guard(|| {
        if r.is_null() {
            return 0;
        }
        with_robot(r, |r| Ok(f(r))).unwrap_or(0)
    })
}

/// The robot's number of joints n (the moving joints from the root to the tip); 0 for NULL or a
/// handle that is not live.
///
/// # Safety
/// `r` is NULL or a pointer from `eka_robot_from_urdf*`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_n_joints(r: *const EkaRobot) -> usize {
    count(r, |r| r.chain.n())
}

/// The task's number of values m: 2 (planar: x y), 3 (position: x y z) or 7 (pose: x y z qw
/// qx qy qz); 0 for NULL or a handle that is not live.
///
/// # Safety
/// `r` is NULL or a pointer from `eka_robot_from_urdf*`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_task_dim(r: *const EkaRobot) -> usize {
    count(r, |r| r.task.output_dim())
}

/// The joints' limits from the URDF, `n` entries each: position limits `lower` and `upper` (rad
/// or m; -inf and +inf for a continuous joint) and the velocity limit (rad/s or m/s; +inf where
/// the URDF gives none). Any output may be NULL.
///
/// # Safety
/// `r` is NULL or a pointer from `eka_robot_from_urdf*`; each output is NULL or points to `n`
/// writable doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_limits(
    r: *const EkaRobot,
    n: usize,
    lower: *mut f64,
    upper: *mut f64,
    velocity: *mut f64,
) -> EkaStatus {
    guard("eka_robot_limits", || {
        with_robot(r, |r| {
            r.check_n(n)?;
            for (i, j) in r.chain.joints().iter().enumerate() {
                for (p, v) in [
                    (lower, j.limits.lower),
                    (upper, j.limits.upper),
                    (velocity, j.limits.velocity),
                ] {
                    if !p.is_null() {
                        // SAFETY: the caller provides n writable doubles; i < n.
                        unsafe { p.add(i).write(v) };
                    }
                }
            }
            Ok(())
        })
    })
}

/// The frame of a robot computation: `r` live, `n` its joints, each input `n` finite values (and
/// `gravity` 3, or NULL for none), `out` not NULL and `len` its length where `expected` says it
/// must be; then `run` in a workspace, and `result` (its output there) written to `out` only when
/// every entry is finite.
///
/// # Safety
/// The caller's pointers are as the export's documentation says.
#[allow(clippy::too_many_arguments)]
unsafe fn compute<const K: usize>(
    r: *const EkaRobot,
    n: usize,
    inputs: [(*const f64, &str); K],
    gravity: *const f64,
    (out, out_name, len): (*mut f64, &str, usize),
    expected: impl FnOnce(&EkaRobot) -> Result<(), Fail>,
    run: impl FnOnce(&Chain, Task, &mut Work, [&[f64]; K], Vector3<f64>),
    result: fn(&Work) -> (&[f64], &'static str),
) -> Result<(), Fail> {
    with_robot(r, |r| {
        r.check_n(n)?;
        let mut read: [&[f64]; K] = [&[]; K];
        for (k, (p, name)) in inputs.into_iter().enumerate() {
            // SAFETY: the caller provides n readable doubles at each input.
            read[k] = unsafe { doubles(p, n, name) }?;
        }
        // SAFETY: NULL or 3 readable doubles.
        let g = unsafe { self::gravity(gravity) }?;
        non_null(out, out_name)?;
        expected(r)?;
        r.with_work(|chain, w| {
            run(chain, r.task, w, read, g);
            let (v, what) = result(w);
            debug_assert_eq!(v.len(), len);
            // SAFETY: `len` writable doubles at out, and v has `len` entries (checked by `expected`).
            unsafe { write_finite(v, out, what) }
        })
    })
}

/// Refuses `m` unless it is the task's number of values.
fn check_task_dim(r: &EkaRobot, m: usize) -> Result<(), Fail> {
    let dim = r.task.output_dim();
    if m == dim {
        Ok(())
    } else {
        Err(invalid_input(format_args!(
            "m = {m}, but the {} task has {dim} values",
            r.task.name()
        )))
    }
}

/// Refuses an output length other than `want` ("the 6 x n Jacobian has 6n entries").
fn check_len(len: usize, want: usize, what: std::fmt::Arguments) -> Result<(), Fail> {
    if len == want {
        Ok(())
    } else {
        Err(invalid_input(format_args!(
            "len = {len}, but {what} has {want} entries"
        )))
    }
}

/// The task output y at the joint positions `q` (n entries) into `y_out` (m =
/// `eka_robot_task_dim` entries): the tip's x y (planar), x y z (position), or x y z qw qx qy qz
/// (pose, a unit quaternion with qw >= 0), in m and the chain's root frame. Safe to call from
/// several threads on one robot.
///
/// # Safety
/// `r` is NULL or a pointer from `eka_robot_from_urdf*`; `q` is NULL or points to `n` readable
/// doubles; `y_out` is NULL or points to `m` writable doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_pose(
    r: *const EkaRobot,
    q: *const f64,
    n: usize,
    y_out: *mut f64,
    m: usize,
) -> EkaStatus {
    guard("eka_robot_pose", || unsafe {
        compute(
            r,
            n,
            [(q, "q")],
            std::ptr::null(),
            (y_out, "y_out", m),
            |r| check_task_dim(r, m),
            |chain, task, w, [q], _| {
                w.kin.update(chain, q);
                task.output(&w.kin, &mut w.y);
            },
            |w| (&w.y, "y"),
        )
    })
}

/// The tip's geometric Jacobian at `q` into `j_out`, 6 × n column-major (`len` = 6 n entries;
/// entry (i, j) at `j_out[6 j + i]`): rows 0-2 the tip point's linear velocity, rows 3-5 the
/// angular velocity, both in the root frame (Pinocchio's LOCAL_WORLD_ALIGNED). Thread-safe on one
/// robot.
///
/// # Safety
/// `r` is NULL or a pointer from `eka_robot_from_urdf*`; `q` is NULL or points to `n` readable
/// doubles; `j_out` is NULL or points to `len` writable doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_jacobian(
    r: *const EkaRobot,
    q: *const f64,
    n: usize,
    j_out: *mut f64,
    len: usize,
) -> EkaStatus {
    guard("eka_robot_jacobian", || unsafe {
        compute(
            r,
            n,
            [(q, "q")],
            std::ptr::null(),
            (j_out, "j_out", len),
            |_| check_len(len, 6 * n, format_args!("the 6 x {n} Jacobian")),
            |chain, _, w, [q], _| w.kin.update(chain, q),
            |w| (w.kin.jacobian().as_slice(), "J"),
        )
    })
}

/// The task output y and the tip's geometric Jacobian at `q` in one forward-kinematics pass:
/// `y_out` as `eka_robot_pose` gives it (m values), `j_out` as `eka_robot_jacobian` (6 n
/// entries, `len`), the same bits as the two calls for half the work. Thread-safe on one robot.
///
/// # Safety
/// `r` is NULL or a pointer from `eka_robot_from_urdf*`; `q` is NULL or points to `n` readable
/// doubles; `y_out` is NULL or points to `m` writable doubles, `j_out` to `len`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_kinematics(
    r: *const EkaRobot,
    q: *const f64,
    n: usize,
    y_out: *mut f64,
    m: usize,
    j_out: *mut f64,
    len: usize,
) -> EkaStatus {
    guard("eka_robot_kinematics", || {
        with_robot(r, |r| {
            r.check_n(n)?;
            // SAFETY: the caller provides n readable doubles at q.
            let q = unsafe { doubles(q, n, "q") }?;
            non_null(y_out, "y_out")?;
            non_null(j_out, "j_out")?;
            check_task_dim(r, m)?;
            check_len(len, 6 * n, format_args!("the 6 x {n} Jacobian"))?;
            r.with_work(|chain, w| {
                w.kin.update(chain, q);
                r.task.output(&w.kin, &mut w.y);
                let j = w.kin.jacobian().as_slice();
                if let Some(i) = w.y.iter().chain(j).position(|x| !x.is_finite()) {
                    return Err(invalid_input(format_args!(
                        "entry {i} of y and J would not be finite: nothing is written"
                    )));
                }
                // SAFETY: m writable doubles at y_out, 6 n at j_out.
                unsafe { write_finite(&w.y, y_out, "y").and_then(|()| write_finite(j, j_out, "J")) }
            })
        })
    })
}

/// Inverse dynamics (RNEA): the joint torques `tau_out` (N·m, N for a prismatic joint) that give
/// the accelerations `qdd` at (`q`, `qd`) under `gravity` (m/s², root frame, 3 values; NULL: no
/// gravity). n entries each. Thread-safe on one robot.
///
/// # Safety
/// `r` is NULL or a pointer from `eka_robot_from_urdf*`; `q`, `qd`, `qdd` are NULL or point to
/// `n` readable doubles; `gravity` is NULL or points to 3; `tau_out` is NULL or points to `n`
/// writable doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_rnea(
    r: *const EkaRobot,
    q: *const f64,
    qd: *const f64,
    qdd: *const f64,
    n: usize,
    gravity: *const f64,
    tau_out: *mut f64,
) -> EkaStatus {
    guard("eka_robot_rnea", || unsafe {
        compute(
            r,
            n,
            [(q, "q"), (qd, "qd"), (qdd, "qdd")],
            gravity,
            (tau_out, "tau_out", n),
            |_| Ok(()),
            |chain, _, w, [q, qd, qdd], g| {
                w.dynamics.set_gravity(g);
                w.dynamics.rnea(chain, q, qd, qdd, &mut w.out);
            },
            |w| (&w.out, "tau"),
        )
    })
}

/// The gravity torques g(q) (the RNEA at rest) under `gravity` (3 values; NULL: none) into
/// `tau_out` (n entries). Thread-safe on one robot.
///
/// # Safety
/// `r` is NULL or a pointer from `eka_robot_from_urdf*`; `q` is NULL or points to `n` readable
/// doubles; `gravity` is NULL or points to 3; `tau_out` is NULL or points to `n` writable doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_gravity(
    r: *const EkaRobot,
    q: *const f64,
    n: usize,
    gravity: *const f64,
    tau_out: *mut f64,
) -> EkaStatus {
    guard("eka_robot_gravity", || unsafe {
        compute(
            r,
            n,
            [(q, "q")],
            gravity,
            (tau_out, "tau_out", n),
            |_| Ok(()),
            |chain, _, w, [q], g| {
                w.dynamics.set_gravity(g);
                w.dynamics.gravity_torque(chain, q, &mut w.out);
            },
            |w| (&w.out, "tau"),
        )
    })
}

/// The joint-space mass matrix M(q) (CRBA) into `m_out`, n × n (`len` = n² entries; symmetric,
/// so row- and column-major alike). Thread-safe on one robot.
///
/// # Safety
/// `r` is NULL or a pointer from `eka_robot_from_urdf*`; `q` is NULL or points to `n` readable
/// doubles; `m_out` is NULL or points to `len` writable doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_mass_matrix(
    r: *const EkaRobot,
    q: *const f64,
    n: usize,
    m_out: *mut f64,
    len: usize,
) -> EkaStatus {
    guard("eka_robot_mass_matrix", || unsafe {
        compute(
            r,
            n,
            [(q, "q")],
            std::ptr::null(),
            (m_out, "m_out", len),
            |_| check_len(len, n * n, format_args!("the {n} x {n} mass matrix")),
            |chain, _, w, [q], _| w.dynamics.mass_matrix(chain, q, &mut w.mass),
            |w| (w.mass.as_slice(), "M"),
        )
    })
}

/// Forward dynamics (Featherstone's ABA): the accelerations `qdd_out` of the arm at (`q`, `qd`)
/// under the torques `tau` and `gravity` (m/s², root frame, 3 values; NULL: none), n entries
/// each. Thread-safe on one robot.
///
/// # Safety
/// `r` is NULL or a pointer from `eka_robot_from_urdf*`; `q`, `qd`, `tau` are NULL or point to
/// `n` readable doubles; `gravity` is NULL or points to 3; `qdd_out` is NULL or points to `n`
/// writable doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_aba(
    r: *const EkaRobot,
    q: *const f64,
    qd: *const f64,
    tau: *const f64,
    n: usize,
    gravity: *const f64,
    qdd_out: *mut f64,
) -> EkaStatus {
    guard("eka_robot_aba", || unsafe {
        compute(
            r,
            n,
            [(q, "q"), (qd, "qd"), (tau, "tau")],
            gravity,
            (qdd_out, "qdd_out", n),
            |_| Ok(()),
            |chain, _, w, [q, qd, tau], g| {
                w.dynamics.set_gravity(g);
                w.dynamics.aba(chain, q, qd, tau, &mut w.out);
            },
            |w| (&w.out, "qdd"),
        )
    })
}

/// Advances the arm from (`q`, `qd`) by `h` seconds under the torques `tau` held and `gravity`
/// (3 values; NULL: none) into `q_out`, `qd_out` (n entries each; they may be `q` and `qd`):
/// RK4 on the ABA with the sub-steps of the robot FMUs' `<Name>Arm`, which this computes bit
/// for bit. The plant of a closed loop in C.
///
/// `EKA_INVALID_INPUT` (nothing written) if `h` is not within (0, `EKA_ROBOT_MAX_STEP`], the step
/// needs more than the arm FMU's sub-step budget, or the state would not be finite.
/// Thread-safe on one robot.
///
/// # Safety
/// `r` is NULL or a pointer from `eka_robot_from_urdf*`; `q`, `qd`, `tau` are NULL or point to
/// `n` readable doubles; `gravity` is NULL or points to 3; `q_out` and `qd_out` are NULL or point
/// to `n` writable doubles.
#[unsafe(no_mangle)]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn eka_robot_integrate(
    r: *const EkaRobot,
    q: *const f64,
    qd: *const f64,
    tau: *const f64,
    n: usize,
    gravity: *const f64,
    h: f64,
    q_out: *mut f64,
    qd_out: *mut f64,
) -> EkaStatus {
    guard("eka_robot_integrate", || {
        with_robot(r, |r| {
            r.check_n(n)?;
            // SAFETY: the caller's promises.
            let (q, qd, tau, g) = unsafe {
                (
                    doubles(q, n, "q")?,
                    doubles(qd, n, "qd")?,
                    doubles(tau, n, "tau")?,
                    self::gravity(gravity)?,
                )
            };
            non_null(q_out, "q_out")?;
            non_null(qd_out, "qd_out")?;
            if !(h > 0.0 && h <= EKA_ROBOT_MAX_STEP) {
                return Err(invalid_input(format_args!(
                    "h = {h} is not within (0, {EKA_ROBOT_MAX_STEP}] s"
                )));
            }
            r.with_work(|_, w| {
                w.q.copy_from_slice(q);
                w.qd.copy_from_slice(qd);
                w.plant.set_gravity(g);
                if !advance(&mut w.plant, &mut w.q, &mut w.qd, tau, h) {
                    return Err(invalid_input(format_args!(
                        "the step of {h} s needs more RK4 sub-steps than the arm's budget (the arm \
                         is too fast for so long a step): nothing is written"
                    )));
                }
                if let Some(what) = [("q", &w.q), ("qd", &w.qd)]
                    .into_iter()
                    .find_map(|(name, v)| v.iter().any(|x| !x.is_finite()).then_some(name))
                {
                    return Err(invalid_input(format_args!(
                        "{what} would not be finite after the step: nothing is written"
                    )));
                }
                // SAFETY: n writable doubles at each; copy allows aliasing the inputs.
                unsafe {
                    std::ptr::copy(w.q.as_ptr(), q_out, n);
                    std::ptr::copy(w.qd.as_ptr(), qd_out, n);
                }
                Ok(())
            })
        })
    })
}

// ------------------------------------------------------------------------------------------------
// The allocator.

impl EkaRobotConfig {
    /// The C mirror of `s` for a robot of `n` joints.
    fn from_settings(s: &RobotSettings, n: usize) -> Self {
        // SAFETY: plain data (integers and floats): all-zero bytes are a value.
        let mut out: EkaRobotConfig = unsafe { std::mem::zeroed() };
        out.struct_size = std::mem::size_of::<EkaRobotConfig>() as u32;
        out.n_joints = n as u32;
        for p in tuning_params() {
            out.real_field_mut(real_index(p))
                .copy_from_slice((p.get)(&s.tuning));
        }
        for (k, p) in params::ENUMS.iter().enumerate() {
            *out.enum_field_mut(k) = (p.get)(&s.tuning);
        }
        for (k, p) in params::BOOLS.iter().enumerate() {
            *out.bool_field_mut(k) = u8::from((p.get)(&s.tuning));
        }
        out.qd_sat[..n].copy_from_slice(&s.qd_sat);
        out.gravity = s.gravity;
        out.t_v = s.t_v;
        out.limit_margin = s.limit_margin;
        out.joint_limits = u8::from(s.joint_limits);
        out
    }

    /// The settings this describes for a robot of `n` joints; checks the codes, the flags and
    /// `n_joints` (the values are checked by [`RobotSettings::to_config`] and the controller).
    fn settings(&self, n: usize) -> Result<RobotSettings, String> {
        if self.n_joints as usize != n {
            return Err(format!(
                "n_joints = {}, but the robot has {n} joints (fill the config with \
                 eka_robot_config_default for this robot)",
                self.n_joints
            ));
        }
        let mut c = params::defaults(params::DEFAULT_LENGTHS.to_vec());
        for p in tuning_params() {
            (p.get_mut)(&mut c).copy_from_slice(self.real_field(real_index(p)));
        }
        let code = |k| (*self.enum_field(k), Self::enum_prefix(k));
        set_codes(&mut c, code, |k| *self.bool_field(k))?;
        Ok(RobotSettings {
            tuning: c,
            qd_sat: self.qd_sat[..n].to_vec(),
            gravity: self.gravity,
            t_v: self.t_v,
            limit_margin: self.limit_margin,
            joint_limits: flag_value("joint_limits", self.joint_limits)?,
        })
    }
}

/// The index of a Real tuning value in `params::REAL`, by which the struct's accessors go.
fn real_index(p: &params::RealParam) -> usize {
    params::REAL
        .iter()
        .position(|q| q.name == p.name)
        .expect("a tuning value of the tables")
}

/// Refuses a caller's struct of `size` bytes unless it is this library's `EkaRobotConfig`.
fn check_robot_config_size(size: usize) -> Result<(), Fail> {
    let ours = std::mem::size_of::<EkaRobotConfig>();
    if size == ours {
        Ok(())
    } else {
        Err(invalid_config(format_args!(
            "the caller's EkaRobotConfig has {size} bytes but this library's has {ours}: build \
             against this library's header, and pass sizeof(EkaRobotConfig) as the caller sees it"
        )))
    }
}

/// Fills `*cfg` with the defaults of an allocator on `r`, those of the robot's `<Name>Allocator`
/// FMU: method `EKA_METHOD_EKF2` and the paper's tuning with R_model and f1 at the robot's scale
/// (docs/paper-notes.md §15, computed from the URDF's reach and rates, the same at every Ts:
/// setting `qd_sat` or `Ts` afterwards does not move it), w saturated by its norm for the
/// position task and by component for the others (§17), each joint's URDF velocity limit as its
/// rate bound, gravity (0, 0, -9.81), Ts = 0.001 s and T_v = 1.25 Ts = 0.00125 s (a `ts` set at
/// or above 2 `t_v` is refused by `eka_robot_allocator_new`: set `t_v` with it), the joint-limit
/// rows on with a margin of 0.01. Call it as `eka_robot_config_default(r, &cfg, sizeof cfg)`.
///
/// `EKA_NULL_POINTER` if `r` or `cfg` is NULL, `EKA_INVALID_HANDLE` if `r` is not a live robot,
/// `EKA_INVALID_CONFIG` if `size` is not this library's `sizeof(EkaRobotConfig)`. On failure
/// nothing is written.
///
/// # Safety
/// `r` is NULL or a pointer from `eka_robot_from_urdf*`; `cfg` is NULL or points to `size`
/// writable bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_config_default(
    r: *const EkaRobot,
    cfg: *mut EkaRobotConfig,
    size: usize,
) -> EkaStatus {
    guard("eka_robot_config_default", || {
        with_robot(r, |r| {
            non_null(cfg, "cfg")?;
            check_robot_config_size(size)?;
            let c = EkaRobotConfig::from_settings(
                &RobotSettings::defaults(&r.chain, r.task),
                r.chain.n(),
            );
            // SAFETY: non-NULL, and `size` (this struct's size) writable bytes.
            unsafe { cfg.write(c) };
            Ok(())
        })
    })
}

/// Builds an allocator on `r` from `*cfg` (read, not kept) into `*out`, which the caller owns
/// and frees with `eka_robot_allocator_free`. It starts in the state of a fresh reset, and keeps
/// its own copy of the robot.
///
/// `EKA_NULL_POINTER` if an argument is NULL, `EKA_INVALID_HANDLE` if `r` is not a live robot,
/// `EKA_INVALID_CONFIG` (the message names the field) if a field is out of range. On failure
/// `*out` is NULL (when `out` is not).
///
/// # Safety
/// `r` is NULL or a pointer from `eka_robot_from_urdf*`; `cfg` is NULL or points to an
/// initialised `EkaRobotConfig`; `out` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_allocator_new(
    r: *const EkaRobot,
    cfg: *const EkaRobotConfig,
    out: *mut *mut EkaRobotAllocator,
) -> EkaStatus {
    guard("eka_robot_allocator_new", || {
        // SAFETY: NULL or writable.
        unsafe { clear_out(out) }?;
        let a = with_robot(r, |r| {
            non_null(cfg, "cfg")?;
            // The size first, through a raw pointer: a struct from another header version may be
            // shorter than ours. SAFETY: non-NULL; struct_size is the first field.
            let size = unsafe { std::ptr::addr_of!((*cfg).struct_size).read_unaligned() };
            check_robot_config_size(size as usize)
                .map_err(|Fail(s, m)| Fail(s, format!("cfg: struct_size: {m}")))?;
            // SAFETY: an initialised EkaRobotConfig of this library's size.
            let cfg = unsafe { &*cfg };
            let n = r.chain.n();
            let bad = |e: &dyn Display| invalid_config(format_args!("cfg: {e}"));
            let settings = cfg.settings(n).map_err(|e| bad(&e))?;
            let cc = settings.to_config(n).map_err(|e| bad(&e))?;
            let ctl = ChainController::new(r.chain.clone(), r.task, &cc).map_err(|e| bad(&e))?;
            Ok(Box::new(EkaRobotAllocator {
                fresh: ctl.state(),
                ctl,
                tau: vec![0.0; n],
                busy: AtomicBool::new(false),
                poisoned: false,
            }))
        })?;
        // Registered once the robot's read lock is released (the table's write lock waits for it).
        // SAFETY: non-NULL (clear_out) and writable.
        unsafe { out.write(register(a, Kind::Allocator)) };
        Ok(())
    })
}

/// One control sample, to be called every Ts seconds: from the measured joint positions `q` and
/// rates `qd` (n entries each) and the task reference `y_ref` (m = `eka_robot_task_dim` values;
/// a pose as x y z qw qx qy qz, the quaternion of any norm within [1e-6, 1e6]), writes the joint
/// efforts `tau_out` (n; gravity compensation included) and, unless `dq_out` is NULL, the
/// allocated increments `dq_out` (n; |dq_i| <= qd_sat_i Ts). The same sample as the robot's
/// `<Name>Allocator` FMU, bit for bit. The outputs are written last, so they may alias the
/// inputs.
///
/// `EKA_INVALID_INPUT` if `n` or `m` is not the robot's, an input is NaN or infinite, the target
/// quaternion is degenerate, or the sample would not be finite (undone). A refused step changes
/// nothing: neither the allocator's state nor the outputs. A successful step allocates no memory.
///
/// # Safety
/// `a` is NULL or a pointer from `eka_robot_allocator_new`; `q`, `qd` are NULL or point to `n`
/// readable doubles, `y_ref` to `m`; `tau_out` and `dq_out` are NULL or point to `n` writable
/// doubles.
#[unsafe(no_mangle)]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn eka_robot_allocator_step(
    a: *mut EkaRobotAllocator,
    q: *const f64,
    qd: *const f64,
    n: usize,
    y_ref: *const f64,
    m: usize,
    tau_out: *mut f64,
    dq_out: *mut f64,
) -> EkaStatus {
    guard("eka_robot_allocator_step", || {
        with_allocator(a, |a| {
            let joints = a.ctl.n();
            if n != joints {
                return Err(invalid_input(format_args!(
                    "n = {n}, but the allocator has {joints} joints"
                )));
            }
            let dim = a.ctl.output().len();
            if m != dim {
                return Err(invalid_input(format_args!(
                    "m = {m}, but the allocator's task has {dim} values"
                )));
            }
            // SAFETY: the caller's promises.
            let (q, qd, y_ref) = unsafe {
                (
                    doubles(q, n, "q")?,
                    doubles(qd, n, "qd")?,
                    doubles(y_ref, m, "y_ref")?,
                )
            };
            non_null(tau_out, "tau_out")?;
            refuse_poisoned(a.poisoned, "eka_robot_allocator_reset")?;
            sample_flagged(&mut a.poisoned, || a.ctl.sample(q, qd, y_ref, &mut a.tau))?;
            // SAFETY: n writable doubles at tau_out (and dq_out unless NULL).
            unsafe { write_step(&a.tau, a.ctl.last_dq(), tau_out, dq_out) };
            Ok(())
        })
    })
}

/// Brings the allocator back to its state right after `eka_robot_allocator_new`; also clears the
/// refusal that follows a panic.
///
/// # Safety
/// `a` is NULL or a pointer from `eka_robot_allocator_new`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_allocator_reset(a: *mut EkaRobotAllocator) -> EkaStatus {
    guard("eka_robot_allocator_reset", || {
        with_allocator(a, |a| {
            a.ctl
                .set_state(&a.fresh)
                .map_err(|e| Fail(EkaStatus::EKA_PANIC, format!("internal error: {e}")))?;
            a.tau.fill(0.0);
            a.poisoned = false;
            Ok(())
        })
    })
}

/// Frees an allocator. NULL is harmless; a pointer that is not a live allocator (freed already)
/// is ignored, and `eka_last_error` says so.
///
/// # Safety
/// `a` is NULL or a pointer from `eka_robot_allocator_new`, not in use by another thread.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn eka_robot_allocator_free(a: *mut EkaRobotAllocator) {
    guard("eka_robot_allocator_free", || {
        if a.is_null() || unregister(a, Kind::Allocator) {
            Ok(())
        } else {
            Err(not_live("a", Kind::Allocator))
        }
    });
}
