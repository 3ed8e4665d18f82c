//! The generic `<Name>Arm` FMU library for FMI 3.0: the FMI 3.0 Co-Simulation exports for
//! the arm of whatever robot the FMU carries in `resources/`, as its FMI 2.0 twin
//! (src/robots/arm) serves it: fmi3InstantiateCoSimulation reads robot.urdf and robot.txt from
//! `resourcePath` and refuses, with the reason logged, what does not read or whose
//! instantiationToken is not the one derived from the resources.
#![allow(non_snake_case)]

fn load(dir: &std::path::Path) -> Result<&'static eka_fmi2::ModelEntry, String> {
    eka_models::robot::load_entry(dir, eka_models::robot::Side::Arm)
}

eka_fmi3::export_fmi3!(resources = load);
