//! The generic FMI 2.0 Co-Simulation layer: written once, knowing nothing of any model.
//!
//! * A model file declares a static [`ModelInfo`] (its variables, units, default experiment) and
//!   implements [`Model`] (values and equations only). [`ModelEntry::new`] pairs the two.
//! * A registry, `&'static [ModelEntry]`, is handed to [`export_fmi2!`], which defines every
//!   `fmi2*` function of the FMI 2.0 CS API with its exact C name and signature. One shared
//!   library thus serves every registered model; `fmi2Instantiate` picks the model whose GUID is
//!   the `fmuGUID` argument. A generic library hands it a loader instead
//!   ([`resources::Registry::Resources`]): `fmi2Instantiate` reads the model from the FMU's
//!   `fmuResourceLocation` and serves it only if its GUID is the `fmuGUID` argument.
//! * modelDescription.xml and the GUID are generated from the same table ([`xml`]).
//!
//! The implementation ([`api`]) checks, in every function and in this order: the instance handle
//! (NULL → fmi2Error, nothing to log to), the state machine (a per-function mask of allowed
//! states, as in the Reference FMUs' fmi2Functions.c), the pointers, then the arguments (value
//! references, types, settability by causality/variability/initial and state, finite values,
//! min/max, step size, communication point, stop time). Every fmi2Error is logged under
//! `logStatusError` with the function's name and the problem, and puts the instance into the
//! *error* state, in which only fmi2Reset and fmi2SetFMUstate recover it (the getters, the other
//! FMU-state functions, fmi2SetDebugLogging and fmi2FreeInstance work there too, as the masks of
//! [`api::mask`] say). A panic anywhere below an entry point is caught and reported as an
//! fmi2Error (a panic while recovering — in fmi2Reset or fmi2SetFMUstate — as fmi2Fatal).
//!
//! Every export runs in one call frame with one panic boundary (the engine's
//! [`eka_engine::frame`], the project's only place that catches a panic; the instance
//! functions' checks above are [`eka_engine::call_frame`] over this layer's `Instance`). A
//! caught panic returns a value chosen by the return type, [`api::PanicOrDefault`]: fmi2Error
//! (fmi2Fatal when it left the instance fatal), NULL for pointers, nothing for `()`. The frame costs little on
//! the hot path: a value reference is found in O(1) (an index built once per model table, with
//! each variable's type, settable states and range, so that a setter checks each value with a
//! few comparisons and makes the full checks again only to word a refusal), and a message is
//! only formatted when its log category is on.
//!
//! Instances are independent `Box`es behind `fmi2Component`; the only global state is the
//! engine's registry of live FMU states (behind a mutex) and the per-table index of value
//! references (built once), so any number of instances may live in any threads (one thread at a
//! time per instance, as the standard requires).

pub mod api;
#[cfg(test)]
mod example;
mod export;
pub mod model;
pub mod resources;
pub mod state;
#[cfg(any(test, feature = "testing"))]
pub mod testing;
pub mod types;
pub mod xml;

#[cfg(test)]
mod tests;

pub use model::{
    BaseType, Causality, CloneModel, DefaultExperiment, Enumeration, Initial, Item, Kind, Model,
    ModelEntry, ModelInfo, SetWhen, Span, SpanCursor, TableBuilder, Unit, Variability, Variable,
    Warnings, check_table, validate_info,
};

// The engine refuses to build with panic = "abort": its one boundary catches panics at every
// entry point.

/// A log category of the `<LogCategories>` element, selectable with fmi2SetDebugLogging (the
/// engine's type, shared with FMI 3.0).
pub use eka_engine::fmi::LogCategory;

/// The categories every FMU of this layer declares, in this order (indices used by [`api`]).
pub const LOG_CATEGORIES: [LogCategory; 5] = eka_engine::log_categories!("fmi2");
