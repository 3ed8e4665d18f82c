//! The generic `<Name>Arm` FMU library: the FMI 2.0 Co-Simulation exports for the arm of
//! whatever robot the FMU carries in `resources/` (robot.urdf and robot.txt, written by
//! `eka-fmu robot`). fmi2Instantiate reads them from `fmuResourceLocation`, builds the tables,
//! and refuses (NULL, with the reason logged) a missing or unreadable resource, a robot that does
//! not read, and an fmuGUID that is not the one derived from the resources. One library, the same
//! bytes in every robot's FMU.
#![allow(non_snake_case)]

fn load(dir: &std::path::Path) -> Result<&'static eka_fmi2::ModelEntry, String> {
    eka_models::robot::load_entry(dir, eka_models::robot::Side::Arm)
}

eka_fmi2::export_fmi2!(resources = load);
