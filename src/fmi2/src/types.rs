//! The C types of the FMI 2.0 API: those bindgen generates from the standard's own headers
//! (eka-fmi-sys), for the default platform. Values that come *from* the host (`fmi2Type`,
//! `fmi2StatusKind`, `fmi2Boolean`) are plain integers, never Rust enums: a host may pass any bit
//! pattern, and an out-of-range Rust enum would be undefined behaviour. The logger's `message` is
//! a printf format: the layer always passes `"%s"` as the format and the text as its argument, so
//! a `%` in a message can never be interpreted. Every member of `fmi2CallbackFunctions` may be
//! NULL as far as this layer is concerned: a NULL logger means "do not log", and the memory
//! functions are never used (`canNotUseMemoryManagementFunctions="true"`).

/// The compile-time check of an export module against the header (`export_fmi2!` runs it).
pub use eka_fmi_sys::check_fmi2_exports;
pub use eka_fmi_sys::fmi2::*;
