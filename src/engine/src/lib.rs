//! The version-neutral engine that the FMI 2.0 layer (eka-fmi2), the FMI 3.0 layer (eka-fmi3)
//! and the native C API (the root crate, src/capi) sit on, as the Reference FMUs' one
//! `cosimulation.c` sits under thin `fmi2Functions.c` and `fmi3Functions.c`.
//!
//! * [`boundary`]: the one panic boundary of every export of all three ([`frame`], the only
//!   `catch_unwind` of the project's libraries), whose fallback value is chosen by the return
//!   type ([`PanicOrDefault`]), and the call frame of every FMI instance function inside it
//!   ([`call_frame`]: handle, state mask, error state, logging, over [`Framed`]).
//! * [`fmi`]: what both FMI layers share that knows no standard's types: the time tolerance,
//!   the log categories' shape and indices, C strings, the message of a refused call sequence.
//! * [`instance`]: what an instance of either layer holds and checks alike: the index of its
//!   model's variables by value reference ([`instance::VrIndex`]), its log categories' switches
//!   ([`instance::Logging`]), its times and the checks of the experiment and of a step
//!   ([`instance::Times`]).
//! * [`state`]: FMU states once for both standards: the serialized envelope (magic, version,
//!   model hash, length, CRC-32), the registry of live states, and the get / set / free / size /
//!   serialize / deserialize logic over the layer's instance ([`state::Stateful`]).

pub mod boundary;
pub mod fmi;
pub mod instance;
pub mod state;

pub use boundary::{
    ERROR_STATE, FATAL_STATE, Framed, LogStatus, PanicOrDefault, Panicked, call_frame, find, frame,
    guard, instantiate, panic_text,
};

// Catching panics at the FFI boundary is the last line of defence: it needs unwinding.
#[cfg(panic = "abort")]
compile_error!("eka-engine requires panic = \"unwind\" (it catches panics at every entry point)");
