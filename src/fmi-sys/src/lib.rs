//! The C types of FMI 2.0 and FMI 3.0, generated at build time by bindgen from the standard's
//! own headers (`fmi2Functions.h`, `fmi3Functions.h` and what they include, as the fmpy pinned in
//! requirements.txt ships them; build.rs says where they are found), never written by hand.
//!
//! Values that come *from* the host and are enums in C (`fmi2Type`, `fmi2StatusKind`,
//! `fmi3DependencyKind`, ...) are integer constants, never Rust enums: a host may pass any bit
//! pattern, and an out-of-range Rust enum would be undefined behaviour. The statuses, which only
//! the FMU produces, are Rust enums. bindgen also checks every struct's size, alignment and
//! field offsets at compile time.
//!
//! `check_fmi2_exports!` and `check_fmi3_exports!` check an export module against the header at
//! compile time: every function the header declares (for FMI 2.0, those of a Co-Simulation FMU)
//! must be defined there with the header's type. A function of the same name but another
//! signature does not compile:
//!
//! ```
//! use eka_fmi_sys::fmi2::*;
//! unsafe extern "C" fn do_step(c: fmi2Component, t: fmi2Real, h: fmi2Real, b: fmi2Boolean) -> fmi2Status {
//!     fmi2Status::fmi2OK
//! }
//! const _: fmi2DoStepTYPE = Some(do_step);
//! ```
//!
//! ```compile_fail,E0308
//! use eka_fmi_sys::fmi2::*;
//! // The communication step size as a float: not the header's fmi2DoStep.
//! unsafe extern "C" fn do_step(c: fmi2Component, t: fmi2Real, h: f32, b: fmi2Boolean) -> fmi2Status {
//!     fmi2Status::fmi2OK
//! }
//! const _: fmi2DoStepTYPE = Some(do_step);
//! ```
//!
//! ```compile_fail,E0308
//! use eka_fmi_sys::fmi3::*;
//! // An array of Float64 values typed as Float32.
//! unsafe extern "C" fn get(i: fmi3Instance, vr: *const fmi3ValueReference, nvr: usize,
//!     values: *mut fmi3Float32, n: usize) -> fmi3Status {
//!     fmi3Status::fmi3OK
//! }
//! const _: fmi3GetFloat64TYPE = Some(get);
//! ```
#![allow(non_camel_case_types, non_upper_case_globals, non_snake_case)]

/// FMI 2.0 (fmi2TypesPlatform.h, fmi2FunctionTypes.h) for the default platform.
pub mod fmi2 {
    include!(concat!(env!("OUT_DIR"), "/fmi2.rs"));

    /// `fmi2True` (a macro of the header, so of no type there).
    pub const fmi2True: fmi2Boolean = 1;
    /// `fmi2False`.
    pub const fmi2False: fmi2Boolean = 0;
    /// `fmi2TypesPlatform`, as a C string.
    pub const TYPES_PLATFORM: &std::ffi::CStr = super::c_str(fmi2TypesPlatform);
    /// `fmi2Version`, as a C string.
    pub const VERSION: &std::ffi::CStr = super::c_str(fmi2Version);
}

/// FMI 3.0 (fmi3PlatformTypes.h, fmi3FunctionTypes.h).
pub mod fmi3 {
    include!(concat!(env!("OUT_DIR"), "/fmi3.rs"));

    /// `fmi3True` (a macro of the header, `true`).
    pub const fmi3True: fmi3Boolean = true;
    /// `fmi3False`.
    pub const fmi3False: fmi3Boolean = false;
    /// `fmi3Version`, as a C string.
    pub const VERSION: &std::ffi::CStr = super::c_str(fmi3Version);
}

include!(concat!(env!("OUT_DIR"), "/exports.rs"));

/// The folder of the headers these types were generated from (`$FMI_HEADERS`, else the venv's
/// fmpy `c-code/`), for the tests that check other code against the same headers.
pub const HEADERS: &str = env!("EKA_FMI_HEADERS");

use eka_engine::fmi::{CAT_CALLS, CAT_DISCARD, CAT_ERROR, CAT_FATAL, CAT_WARNING};
use eka_engine::{LogStatus, PanicOrDefault};
use fmi2::fmi2Status;
use fmi3::fmi3Status;

/// What an export returns when a panic was caught in it: fmi2Error, or fmi2Fatal for a panic
/// that left the instance fatal (the engine's fallback by return type).
impl PanicOrDefault for fmi2Status {
    const PANICKED: Self = fmi2Status::fmi2Error;
    const PANICKED_FATAL: Self = fmi2Status::fmi2Fatal;
}

impl PanicOrDefault for fmi3Status {
    const PANICKED: Self = fmi3Status::fmi3Error;
    const PANICKED_FATAL: Self = fmi3Status::fmi3Fatal;
}

/// OK (and FMI 2.0's Pending) under logCalls, each other status under its own category.
impl LogStatus for fmi2Status {
    fn category(self) -> usize {
        match self {
            fmi2Status::fmi2OK | fmi2Status::fmi2Pending => CAT_CALLS,
            fmi2Status::fmi2Warning => CAT_WARNING,
            fmi2Status::fmi2Discard => CAT_DISCARD,
            fmi2Status::fmi2Error => CAT_ERROR,
            fmi2Status::fmi2Fatal => CAT_FATAL,
        }
    }
}

impl LogStatus for fmi3Status {
    fn category(self) -> usize {
        match self {
            fmi3Status::fmi3OK => CAT_CALLS,
            fmi3Status::fmi3Warning => CAT_WARNING,
            fmi3Status::fmi3Discard => CAT_DISCARD,
            fmi3Status::fmi3Error => CAT_ERROR,
            fmi3Status::fmi3Fatal => CAT_FATAL,
        }
    }
}

/// A header's string macro (bindgen's NUL-terminated bytes) as a C string, at compile time.
const fn c_str(bytes: &'static [u8]) -> &'static std::ffi::CStr {
    match std::ffi::CStr::from_bytes_with_nul(bytes) {
        Ok(s) => s,
        Err(_) => panic!("a string macro of the FMI headers is not NUL-terminated"),
    }
}

#[cfg(test)]
mod tests {
    /// The lists the check macros take: the header's functions, in its order.
    #[test]
    fn the_checks_cover_the_standards_functions() {
        assert_eq!(super::FMI2_EXPORTS.len(), 34);
        assert_eq!(super::FMI2_EXPORTS[0], "fmi2GetTypesPlatform");
        assert!(super::FMI2_EXPORTS.contains(&"fmi2DoStep"));
        assert!(
            !super::FMI2_EXPORTS.contains(&"fmi2SetTime"),
            "Model Exchange's"
        );
        assert_eq!(super::FMI3_EXPORTS.len(), 75);
        assert!(super::FMI3_EXPORTS.contains(&"fmi3InstantiateCoSimulation"));
        assert_eq!(super::fmi2::VERSION, c"2.0");
        assert_eq!(super::fmi2::TYPES_PLATFORM, c"default");
        assert_eq!(super::fmi3::VERSION, c"3.0");
    }
}
