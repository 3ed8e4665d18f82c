//! The units the models' variables use, as `<UnitDefinitions>` declares them.

use eka_core::alloc::Method;
use eka_core::scenario::Scenario;
use eka_fmi2::{DefaultExperiment, ModelInfo, Unit, Variable};

/// Exponents of kg, m, s, A, K, mol, cd, rad.
pub static ALL: &[Unit] = &[
    Unit::new("s", [0, 0, 1, 0, 0, 0, 0, 0]),
    Unit::new("m", [0, 1, 0, 0, 0, 0, 0, 0]),
    Unit::new("rad", [0, 0, 0, 0, 0, 0, 0, 1]),
    Unit::new("rad/s", [0, 0, -1, 0, 0, 0, 0, 1]),
    Unit::new("N.m", [1, 2, -2, 0, 0, 0, 0, 0]),
    Unit::new("N.m.s/rad", [1, 2, -1, 0, 0, 0, 0, -1]),
    Unit::new("kg/m", [1, -1, 0, 0, 0, 0, 0, 0]),
    Unit::new("J", [1, 2, -2, 0, 0, 0, 0, 0]),
];

/// The model description of a model of the paper's experiment (until the end of its scenario,
/// 62 s: [`Scenario::paper`], at 1 ms, these units).
pub fn info(id: &'static str, description: String, variables: &'static [Variable]) -> ModelInfo {
    ModelInfo {
        model_identifier: id,
        model_name: id,
        description: Box::leak(description.into_boxed_str()),
        units: ALL,
        default_experiment: DefaultExperiment {
            start_time: 0.0,
            stop_time: Scenario::paper(Method::Ekf2)
                .targets
                .last()
                .expect("the paper's scenario has a target")
                .0,
            step_size: 1.0e-3,
        },
        variables,
        direct_feedthrough: false,
    }
}
