//! EKF allocator: the control allocator of Evain et al., "Nonlinear Dynamic Inversion for
//! Redundant Systems using the EKF Formalism" (ACC 2016), with its baselines, the planar arm it is
//! demonstrated on, and both shipped as FMI 2.0 Co-Simulation units.
//!
//! Layers, each knowing only the ones above it in this list:
//! * [`kinematics`], [`dynamics`]: the planar serial arm.
//! * [`alloc`]: allocators (the paper's EKF, first- and second-order, and the baselines).
//! * [`scenario`]: the paper's closed loop (§IV-B), native; [`study`]: one case of the
//!   sensitivity study (random target, one uncertainty).
//! * [`fmi`]: the generic FMI 2.0 Co-Simulation layer (knows no model); [`models`]: the models
//!   shipped as FMUs and the registry the shared library exports.

// Index loops mirror the equations of the paper; iterator chains would hide them.
#![allow(clippy::needless_range_loop)]

pub mod alloc;
pub mod capi;
pub mod control;
pub mod dynamics;
/// cbindgen:ignore
pub mod fmi;
pub mod kinematics;
/// cbindgen:ignore
pub mod models;
pub mod scenario;
/// cbindgen:ignore
pub mod study;

#[cfg(test)]
mod test_util;
