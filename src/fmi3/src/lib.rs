//! The generic FMI 3.0 Co-Simulation layer, beside the FMI 2.0 one and over the same models: a
//! model implements [`eka_fmi2::Model`] and declares its [`eka_fmi2::ModelInfo`] once, and serves
//! both standards.
//!
//! * [`export_fmi3!`] defines every function of the FMI 3.0 API (fmi3Functions.h) with its exact
//!   C name and signature, each inside one panic boundary (the engine's) with a fallback value
//!   by return type ([`api::PanicOrDefault`]);
//!   the Co-Simulation functions are implemented, Model Exchange, Scheduled Execution, clocks,
//!   configuration mode and derivatives return fmi3Error ("not supported", logged).
//! * [`api`] holds the call frame (handle, state mask, logging, the error state, inside the
//!   engine's one panic boundary [`eka_engine::frame`], caught once per export) and the state
//!   machine of FMI 3.0 Co-Simulation: Instantiated, InitializationMode, StepMode, Terminated,
//!   the error and fatal states, and EventMode for the clocked form only (a plain FMU has no
//!   event mode) ([`api::mask`]).
//! * [`table`] is the FMI 3.0 view of a table: a vector `name[1..n]` on consecutive value
//!   references is ONE array variable `name` of `<Dimension start="n"/>`, its value reference
//!   that of `name[1]`, mapped to the n scalars of the model; plus the independent `time`.
//! * [`xml`] writes modelDescription.xml and the instantiationToken from the same table.
//! * [`state`] holds what the FMI 3.0 snapshot adds to the FMI 2.0 layer's (the state of its
//!   clock), serialized in the engine's envelope ([`eka_engine::state`]: magic, version, model
//!   hash, length, CRC-32); the six FMU-state functions are the engine's, over this layer's
//!   instance.

pub mod api;
pub mod clock;
pub mod machine;
pub use eka_fmi2::ModelEntry;
mod export;
pub mod state;
pub mod table;
pub mod types;
pub mod xml;

#[cfg(test)]
mod tests;

// The engine refuses to build with panic = "abort": its one boundary catches panics at every
// entry point.

/// A log category of the `<LogCategories>` element, selectable with fmi3SetDebugLogging (the
/// engine's type, shared with FMI 2.0).
pub use eka_engine::fmi::LogCategory;

/// The categories every FMI 3.0 FMU of this layer declares, in this order (indices used by
/// [`api`]); the names of the FMI 2.0 layer's, so one logging setup serves both.
pub const LOG_CATEGORIES: [LogCategory; 5] = eka_engine::log_categories!("fmi3");
