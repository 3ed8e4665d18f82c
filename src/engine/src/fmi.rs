//! The pieces both FMI layers share that know no standard's types: the communication-point
//! tolerance, the log categories' shape and indices, C-string helpers, and the message of a call
//! the state machine refuses.

use std::ffi::{CStr, CString, c_char};

/// A communication point matches the FMU's time when within this relative tolerance (scaled by
/// max(1, |t|)): masters compute `t` as `start + n h` or by accumulation, both within it.
pub const TIME_TOLERANCE: f64 = 1e-9;

/// [`TIME_TOLERANCE`] at time `t`.
#[inline]
pub fn time_tol(t: f64) -> f64 {
    TIME_TOLERANCE * t.abs().max(1.0)
}

/// A log category of the `<LogCategories>` element, selectable with fmi2SetDebugLogging /
/// fmi3SetDebugLogging.
#[derive(Clone, Copy, Debug)]
pub struct LogCategory {
    pub name: &'static str,
    pub description: &'static str,
}

/// The categories every FMU of both layers declares, in this order (the indices `CAT_*`), their
/// descriptions naming the statuses of standard `$fmi` ("fmi2", "fmi3"): one logging setup
/// serves both standards.
#[macro_export]
macro_rules! log_categories {
    ($fmi:literal) => {
        [
            $crate::fmi::LogCategory {
                name: "logStatusWarning",
                description: concat!("Messages of calls that return ", $fmi, "Warning"),
            },
            $crate::fmi::LogCategory {
                name: "logStatusDiscard",
                description: concat!("Messages of calls that return ", $fmi, "Discard"),
            },
            $crate::fmi::LogCategory {
                name: "logStatusError",
                description: concat!(
                    "Messages of calls that return ",
                    $fmi,
                    "Error (on by default)"
                ),
            },
            $crate::fmi::LogCategory {
                name: "logStatusFatal",
                description: concat!(
                    "Messages of calls that return ",
                    $fmi,
                    "Fatal (on by default)"
                ),
            },
            $crate::fmi::LogCategory {
                name: "logCalls",
                description: "A trace of every successful FMI call",
            },
        ]
    };
}

/// The indices, in both layers' `LOG_CATEGORIES`, of the categories every FMU declares in this
/// order (the same names in both standards, so one logging setup serves both).
pub const CAT_WARNING: usize = 0;
pub const CAT_DISCARD: usize = 1;
pub const CAT_ERROR: usize = 2;
pub const CAT_FATAL: usize = 3;
pub const CAT_CALLS: usize = 4;

/// `s` as a C string, a NUL in it written `\0`.
pub fn c_string_lossy(s: &str) -> CString {
    CString::new(s.replace('\0', "\\0")).unwrap_or_default()
}

/// The UTF-8 text of `p`, None for NULL or invalid UTF-8.
///
/// # Safety
/// `p` is NULL or NUL-terminated.
pub unsafe fn c_str<'a>(p: *const c_char) -> Option<&'a str> {
    if p.is_null() {
        None
    } else {
        // SAFETY: NUL-terminated per the contract.
        unsafe { CStr::from_ptr(p) }.to_str().ok()
    }
}

/// fmi2SetDebugLogging / fmi3SetDebugLogging: logging `on` for the `n` categories named at
/// `categories`, or for every one of `all` when `n` = 0; every name is checked before any
/// category changes.
///
/// # Safety
/// `categories` is NULL or points to `n` pointers, each NULL or NUL-terminated.
pub unsafe fn set_debug_logging<const N: usize>(
    enabled: &mut [bool; N],
    all: &[LogCategory; N],
    on: bool,
    n: usize,
    categories: *const *const c_char,
) -> Result<(), String> {
    if n == 0 {
        *enabled = [on; N];
        return Ok(());
    }
    if categories.is_null() {
        return Err(format!("categories is NULL but nCategories = {n}"));
    }
    // SAFETY: `n` pointers, the caller's promise.
    let cats = unsafe { std::slice::from_raw_parts(categories, n) };
    let mut which = Vec::with_capacity(n);
    for (i, &p) in cats.iter().enumerate() {
        let Some(name) = (unsafe { c_str(p) }) else {
            return Err(format!("categories[{i}] is NULL or not UTF-8"));
        };
        let Some(k) = all.iter().position(|c| c.name == name) else {
            let names: Vec<_> = all.iter().map(|c| c.name).collect();
            return Err(format!(
                "categories[{i}] = \"{name}\" is not a log category of this FMU ({})",
                names.join(", ")
            ));
        };
        which.push(k);
    }
    for k in which {
        enabled[k] = on;
    }
    Ok(())
}

/// The message of a call refused in state `current` because its mask allows only the states of
/// `phases` (each a mask bit and its name, in the standard's order) whose bit is in `mask`:
/// "illegal call sequence: called in state X, allowed in: A, B".
pub fn illegal_call(current: &str, mask: u32, phases: &[(u32, &str)]) -> String {
    let allowed: Vec<&str> = (phases.iter())
        .filter(|(bit, _)| mask & bit != 0)
        .map(|(_, name)| *name)
        .collect();
    format!(
        "illegal call sequence: called in state {current}, allowed in: {}",
        allowed.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refusal_names_the_allowed_states_in_order() {
        let phases = [(1, "A"), (2, "B"), (4, "C")];
        assert_eq!(
            illegal_call("B", 1 | 4, &phases),
            "illegal call sequence: called in state B, allowed in: A, C"
        );
    }

    #[test]
    fn the_tolerance_scales_beyond_one() {
        assert_eq!(time_tol(0.5), TIME_TOLERANCE);
        assert_eq!(time_tol(-100.0), 100.0 * TIME_TOLERANCE);
    }
}
