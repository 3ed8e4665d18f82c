//! The C types of the FMI 3.0 API: those bindgen generates from the standard's own headers
//! (eka-fmi-sys). Values that come *from* the host and are enums in C are plain integers; a
//! host's `fmi3Boolean` arrays are read as bytes and checked, since a Rust `bool` other than 0 or
//! 1 would be undefined behaviour ([`crate::api`]). The log callback's message is a plain string
//! (no format), NULL meaning "do not log"; the intermediate-update, clock-update and preemption
//! callbacks are never called (providesIntermediateUpdate="false", no Scheduled Execution).

/// The compile-time check of an export module against the header (`export_fmi3!` runs it).
pub use eka_fmi_sys::check_fmi3_exports;
pub use eka_fmi_sys::fmi3::*;
