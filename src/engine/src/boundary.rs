//! The one panic boundary of every export (after rustls-ffi's `ffi_panic_boundary!` and its
//! `PanicOrDefault`): [`frame`] runs an export's body inside the project's only `catch_unwind`,
//! and a caught panic returns the value its return type chose. Nothing unwinds into, or aborts,
//! the host: a panic leaving an `extern "C"` function would abort it.

use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind};

/// What an export returns when a panic was caught in it, chosen by its return type: a status
/// type says error (or fatal, when the panic left an instance fatal), NULL for a pointer, 0 for a
/// count, nothing for `()`. The status types implement it where they are defined (fmi2Status and
/// fmi3Status in eka-fmi-sys, EkaStatus in the C API).
pub trait PanicOrDefault {
    /// After a panic that leaves the instance, if there is one, in the error state.
    const PANICKED: Self;
    /// After a panic while recovering an instance (FMI's Reset and SetFMUState): the instance is
    /// then fatal. The same value as [`Self::PANICKED`] unless the type can say more.
    const PANICKED_FATAL: Self;
}

impl<T> PanicOrDefault for *mut T {
    const PANICKED: Self = std::ptr::null_mut();
    const PANICKED_FATAL: Self = std::ptr::null_mut();
}

impl<T> PanicOrDefault for *const T {
    const PANICKED: Self = std::ptr::null();
    const PANICKED_FATAL: Self = std::ptr::null();
}

impl PanicOrDefault for () {
    const PANICKED: Self = ();
    const PANICKED_FATAL: Self = ();
}

/// A count or a length (the C API's `*_n_joints`, `eka_last_error`): 0.
impl PanicOrDefault for usize {
    const PANICKED: Self = 0;
    const PANICKED_FATAL: Self = 0;
}

/// How a caught panic left the instance (what `report` of [`frame`] made of it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Panicked {
    /// In the error state, or there was no instance: `PANICKED`.
    Error,
    /// In the fatal state: `PANICKED_FATAL`.
    Fatal,
}

/// The panic boundary of every export, the only `catch_unwind` of the project's libraries:
/// `body`'s result or, if anything in it panicked, the value of `R` that `report` chose. `report`
/// gets the panic's text, tells it (a log message, the C API's last error) and sets an
/// instance's state; it must not panic (it only formats, calls a host's logger and stores), so
/// nothing unwinds out of the frame. Inlined into every export: on the hot path it costs the
/// landing pad only.
#[inline(always)]
pub fn frame<R: PanicOrDefault>(
    body: impl FnOnce() -> R,
    report: impl FnOnce(&str) -> Panicked,
) -> R {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(r) => r,
        Err(payload) => {
            let how = report(panic_text(&*payload));
            release(payload);
            match how {
                Panicked::Error => R::PANICKED,
                Panicked::Fatal => R::PANICKED_FATAL,
            }
        }
    }
}

/// [`frame`] of an export with nobody to tell of a panic (no instance, no logger): `body`'s
/// result or `R::PANICKED`.
#[inline(always)]
pub fn guard<R: PanicOrDefault>(body: impl FnOnce() -> R) -> R {
    frame(body, |_| Panicked::Error)
}

/// The frame of an instantiation (fmi2Instantiate, fmi3InstantiateCoSimulation): `host` reads
/// where a refusal can be told (None: nobody can be, and NULL is returned), `make` checks the
/// arguments in order and makes the instance, and `tell` logs a refusal, or a panic caught after
/// `host`, to that host.
pub fn instantiate<H, I>(
    host: impl FnOnce() -> Option<H>,
    make: impl FnOnce(&H) -> Result<*mut I, String>,
    tell: impl Fn(&H, &str),
) -> *mut I {
    let told: std::cell::OnceCell<H> = std::cell::OnceCell::new();
    frame(
        || {
            let Some(h) = host() else {
                return std::ptr::null_mut();
            };
            let h = told.get_or_init(|| h);
            make(h).unwrap_or_else(|msg| {
                tell(h, &msg);
                std::ptr::null_mut()
            })
        },
        |text| {
            if let Some(h) = told.get() {
                tell(h, &format!("internal error (panic caught): {text}"));
            }
            Panicked::Error
        },
    )
}

/// The bit in the masks of allowed states of the error state, the same in both standards' state
/// machines (the layers' `Phase::Error`).
pub const ERROR_STATE: u32 = 1 << 5;
/// The bit of the fatal state (the layers' `Phase::Fatal`), which no mask allows.
pub const FATAL_STATE: u32 = 1 << 6;

/// A status type's log category: the index of its category in the order of
/// [`crate::log_categories!`] (OK under logCalls, each other status under its own).
pub trait LogStatus: Copy {
    fn category(self) -> usize;
}

/// What an FMI layer's instance offers the call frame ([`call_frame`]) in its own words: how its
/// handle is found, its status type, its state as a bit of the masks, and how it tells the host.
/// The refusal, error, fatal error, warnings and trace are logged from these by the provided
/// methods, the same in both standards.
pub trait Framed: Sized {
    /// fmi2Status, fmi3Status. `PANICKED` is also what a NULL or foreign handle gets.
    type Status: PanicOrDefault + LogStatus + PartialEq;
    /// The status of success, traced under logCalls, and its name ("fmi2OK").
    const OK: Self::Status;
    const OK_NAME: &'static str;
    const WARNING: Self::Status;
    const ERROR: Self::Status;
    const FATAL: Self::Status;
    /// The layer's instance magic number ("EKAFMI2I", "EKAFMI3I"): the value of the instance's
    /// first field, a `u64` (the struct is `#[repr(C)]`), in every live instance and in no freed
    /// one, so that a foreign or freed handle is refused by it.
    const MAGIC: u64;
    /// The states a mask can allow, each its bit and its name, in the standard's order (the
    /// error state last).
    const PHASES: &'static [(u32, &'static str)];
    /// The refusal of a call in the error state, and in the fatal state.
    const IN_ERROR: &'static str;
    const IN_FATAL: &'static str;
    /// The instance's state, as its bit in the masks of allowed states.
    fn phase_bit(&self) -> u32;
    /// Enters the error state, or the fatal state.
    fn set_failed(&mut self, fatal: bool);
    /// Which log categories are on.
    fn logging(&self) -> &crate::instance::Logging;
    /// Tells the host's logger `message` with `status` under log category `category`.
    fn emit(&self, status: Self::Status, category: usize, message: &str);

    /// Logs under the category of `status` if it is on; the text is only formatted then (so
    /// nothing is formatted or allocated on the hot path).
    #[inline(always)]
    fn log(&self, status: Self::Status, message: std::fmt::Arguments<'_>) {
        let cat = status.category();
        if self.logging().on(cat) {
            self.emit(status, cat, &message.to_string());
        }
    }

    /// "func: fmi2OK" under logCalls if that category is on (the test inline, the rest not).
    #[inline(always)]
    fn trace_ok(&self, func: &str) {
        if self.logging().on(Self::OK.category()) {
            self.trace_now(func);
        }
    }

    #[cold]
    #[inline(never)]
    fn trace_now(&self, func: &str) {
        self.log(Self::OK, format_args!("{func}: {}", Self::OK_NAME));
    }

    /// The error of a call that `mask` does not allow in the current state (logged, the instance
    /// then in the error state).
    #[cold]
    fn refuse(&mut self, func: &str, mask: u32) -> Self::Status {
        let msg = match self.phase_bit() {
            FATAL_STATE => Self::IN_FATAL.to_string(),
            ERROR_STATE => Self::IN_ERROR.to_string(),
            bit => {
                let name = (Self::PHASES.iter().find(|p| p.0 == bit)).map_or("?", |p| p.1);
                if mask == 0 {
                    format!("illegal call sequence: not allowed in state {name}")
                } else {
                    crate::fmi::illegal_call(name, mask, Self::PHASES)
                }
            }
        };
        self.fail(func, &msg)
    }

    /// An error: logged, the instance then in the error state (fatal stays fatal).
    #[cold]
    fn fail(&mut self, func: &str, message: &str) -> Self::Status {
        self.log(Self::ERROR, format_args!("{func}: {message}"));
        if self.phase_bit() != FATAL_STATE {
            self.set_failed(false);
        }
        Self::ERROR
    }

    /// A fatal error: logged, the instance then fatal.
    #[cold]
    fn fatal(&mut self, func: &str, message: &str) -> Self::Status {
        self.log(Self::FATAL, format_args!("{func}: {message}"));
        self.set_failed(true);
        Self::FATAL
    }

    /// The status of a model call that gave `warnings`: OK if none, else each logged and
    /// the warning status.
    #[inline(always)]
    fn warnings(&self, func: &str, warnings: &[String]) -> Self::Status {
        if warnings.is_empty() {
            Self::OK
        } else {
            self.warn(func, warnings)
        }
    }

    #[cold]
    #[inline(never)]
    fn warn(&self, func: &str, warnings: &[String]) -> Self::Status {
        for m in warnings {
            self.log(Self::WARNING, format_args!("{func}: {m}"));
        }
        Self::WARNING
    }
}

/// The instance behind handle `c` (`fmi2Component`, `fmi3Instance`), or None for NULL or a
/// handle whose magic number is not `I`'s. The magic is a diagnostic, at its best effort: it
/// refuses a live instance of the other standard, or a buffer of the caller's, but reading a
/// freed or unmapped pointer is already outside the contract, and a freed instance's memory
/// reused by another may pass it.
///
/// # Safety
/// `c` is NULL or a live handle of `I`; anything else breaks the standard's contract, and is
/// only caught when its first 8 bytes can be read and are not `I`'s magic.
#[inline(always)]
pub unsafe fn find<'a, I: Framed>(c: *mut std::ffi::c_void) -> Option<&'a mut I> {
    if c.is_null() {
        return None;
    }
    // SAFETY: per the contract c came from the layer's instantiate: an `I`, `#[repr(C)]` with
    // its magic number first. Read unaligned, so that a foreign pointer of any alignment is
    // refused by its bytes rather than misread.
    let magic = unsafe { (c as *const u64).read_unaligned() };
    (magic == I::MAGIC).then(|| unsafe { &mut *(c as *mut I) })
}

/// The frame of every instance function of both FMI layers, in this order: the handle (NULL or
/// foreign → `PANICKED`, the error status, with nothing to log to), the state mask, then `body`,
/// which returns the status to return or the text of an error (logged, the instance then in the
/// error state); OK is traced under logCalls. All of it runs inside the one panic boundary
/// ([`frame`]), the export's only one: a panic is logged as an internal error and leaves the
/// instance in the error state, or fatal when the function `recovers` the instance (Reset,
/// SetFMUState), as both standards require (after an error only those recover an instance, so
/// a failure in them leaves nothing to recover with).
///
/// # Safety
/// `c` as [`find`] requires.
#[inline(always)]
pub unsafe fn call_frame<I: Framed>(
    c: *mut std::ffi::c_void,
    func: &'static str,
    mask: u32,
    recovers: bool,
    body: impl FnOnce(&mut I) -> Result<I::Status, String>,
) -> I::Status {
    frame(
        || {
            // SAFETY: the caller's promise.
            let Some(inst) = (unsafe { find::<I>(c) }) else {
                return I::Status::PANICKED;
            };
            if inst.phase_bit() & mask == 0 {
                return inst.refuse(func, mask);
            }
            match body(&mut *inst) {
                Ok(status) => {
                    if status == I::OK {
                        inst.trace_ok(func);
                    }
                    status
                }
                Err(msg) => inst.fail(func, &msg),
            }
        },
        |text| {
            // SAFETY: as above; nothing can have panicked before the handle was checked, and
            // the body's borrow of the instance ended with the unwinding.
            let Some(inst) = (unsafe { find::<I>(c) }) else {
                return Panicked::Error;
            };
            let msg = format!("internal error (panic caught): {text}");
            if recovers {
                inst.fatal(func, &msg);
                Panicked::Fatal
            } else {
                inst.fail(func, &msg);
                Panicked::Error
            }
        },
    )
}

/// Defines a layer's `call(c, func, mask, body)`: [`call_frame`] for `$instance` of a function
/// that does not recover the instance (a panic leaves it in the error state). Reset and
/// SetFMUState call [`call_frame`] with `recovers` themselves.
#[macro_export]
macro_rules! instance_call {
    ($instance:ty) => {
        /// The frame of every instance function ([`eka_engine::call_frame`]) of a function
        /// that does not recover the instance: a panic leaves it in the error state.
        #[inline(always)]
        unsafe fn call(
            c: *mut ::std::ffi::c_void,
            func: &'static str,
            mask: u32,
            body: impl FnOnce(
                &mut $instance,
            ) -> Result<<$instance as $crate::Framed>::Status, String>,
        ) -> <$instance as $crate::Framed>::Status {
            // SAFETY: per the layer's contract, c is NULL or a live handle of it.
            unsafe { $crate::call_frame::<$instance>(c, func, mask, false, body) }
        }
    };
}

/// Inside a layer's `impl Framed for Instance`: the three methods every layer's instance has
/// alike, its state from the field `phase` (of the layer's enum `$phase`, whose discriminants are
/// the bits of the masks, with the variants `Error` and `Fatal`) and its log categories from the
/// field `logging`.
#[macro_export]
macro_rules! framed_state {
    ($phase:ident) => {
        #[inline(always)]
        fn phase_bit(&self) -> u32 {
            self.phase as u32
        }

        fn set_failed(&mut self, fatal: bool) {
            self.phase = if fatal { $phase::Fatal } else { $phase::Error };
        }

        #[inline(always)]
        fn logging(&self) -> &$crate::instance::Logging {
            &self.logging
        }
    };
}

/// The text of a panic payload: the message of `panic!`, or a placeholder.
pub fn panic_text(payload: &(dyn Any + Send)) -> &str {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s
    } else {
        "(non-string panic payload)"
    }
}

/// Drops a panic payload whose `Drop` cannot panic (a string, what `panic!` makes) and leaks any
/// other: a panic while dropping it would leave the boundary.
fn release(payload: Box<dyn Any + Send>) {
    if payload.is::<&str>() || payload.is::<String>() {
        drop(payload);
    } else {
        std::mem::forget(payload);
    }
}

/// Drops each of `items`, then `last`, in turn: a panic in one `Drop` (caught by the export's
/// frame) leaks what is left instead of dropping it while unwinding, where a second panic would
/// abort the host. fmi2FreeInstance and fmi3FreeInstance drop their instance and its FMU states
/// so, each holding a model whose `Drop` is not ours to vouch for.
pub fn drop_in_turn<T, U: ?Sized>(items: Vec<T>, last: Box<U>) {
    let mut last = std::mem::ManuallyDrop::new(last);
    // Every item wrapped before any is dropped: the rest of the vector is then inert.
    let items: Vec<std::mem::ManuallyDrop<T>> =
        items.into_iter().map(std::mem::ManuallyDrop::new).collect();
    for mut item in items {
        // SAFETY: each item is dropped once, here, and not used after.
        unsafe { std::mem::ManuallyDrop::drop(&mut item) };
    }
    // SAFETY: as above.
    unsafe { std::mem::ManuallyDrop::drop(&mut last) };
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two values whose `Drop` panics, and a third: the first panic is caught, the rest leak, and
    /// the process does not abort (dropping the rest while unwinding would panic again inside the
    /// unwinding, which aborts: this test would then kill its binary).
    #[test]
    fn a_panicking_drop_leaks_the_rest_instead_of_aborting() {
        use std::sync::atomic::{AtomicUsize, Ordering};
        static DROPPED: AtomicUsize = AtomicUsize::new(0);
        struct Bomb;
        impl Drop for Bomb {
            fn drop(&mut self) {
                DROPPED.fetch_add(1, Ordering::SeqCst);
                panic!("a model's drop panicked");
            }
        }
        let r: usize = guard(|| {
            drop_in_turn(vec![Bomb, Bomb], Box::new(Bomb));
            7
        });
        assert_eq!(r, 0, "the panic reached the frame");
        assert_eq!(
            DROPPED.load(Ordering::SeqCst),
            1,
            "the first drop ran, the rest leaked"
        );
        let fine: usize = guard(|| {
            drop_in_turn(vec![1u8, 2, 3], Box::new(4u8));
            7
        });
        assert_eq!(fine, 7);
    }

    #[test]
    fn a_panic_returns_the_fallback_of_the_return_type() {
        let p: *const u8 = guard(|| panic!("boom"));
        assert!(p.is_null());
        let n: usize = guard(|| panic!("boom"));
        assert_eq!(n, 0);
        let mut told = String::new();
        let q: *mut u8 = frame(
            || panic!("fatal {}", 1),
            |t| {
                told = t.to_string();
                Panicked::Fatal
            },
        );
        assert!(q.is_null());
        assert_eq!(told, "fatal 1");
    }

    #[test]
    fn a_non_string_payload_is_told_and_leaked_not_dropped() {
        struct Loud;
        impl Drop for Loud {
            fn drop(&mut self) {
                panic!("a payload's drop must not run in the frame");
            }
        }
        let mut told = String::new();
        let () = frame(
            || std::panic::panic_any(Loud),
            |t| {
                told = t.to_string();
                Panicked::Error
            },
        );
        assert_eq!(told, "(non-string panic payload)");
    }

    #[test]
    fn no_panic_passes_the_result_through() {
        assert_eq!(guard(|| 7usize), 7);
    }
}
