//! The models shipped as FMUs, and their registry. Each model is generic over the number of
//! links; each shipped FMU (an entry of [`REGISTRY`]) has a library of its own in src/fmus/<id>.
//!
//! To add a model: write `src/models/src/<name>.rs` with a `table(n)` (its variables, built with
//! [`eka_fmi2::TableBuilder`]), a type implementing [`eka_fmi2::Model`] + `Clone`, and a
//! `static ENTRY: ModelEntry = ModelEntry::built(|| info(..), || Box::new(..))`; list
//! `&<name>::ENTRY` in [`REGISTRY`] and add its crate src/fmus/<Id> (docs/architecture.md).
//! `make fmus` packages every registered model.

pub mod ekf_allocator;
pub mod planar_arm;
pub mod robot;
mod units;

use eka_fmi2::ModelEntry;

/// Every model shipped as an FMU. Each has a library of its own (src/fmus/<id>, exporting only
/// that model); `make fmus` packages every one.
pub static REGISTRY: [&ModelEntry; 4] = [
    &ekf_allocator::ENTRY,
    &planar_arm::ENTRY,
    &ekf_allocator::ENTRY5,
    &planar_arm::ENTRY5,
];

/// The model whose modelDescription.xml is the repository's top-level one (a test checks it is
/// current; `fmu-package --write-top-level` regenerates it).
pub const TOP_LEVEL_MODEL: &str = "EkfAllocator";

/// The registered model with this modelIdentifier.
pub fn find(model_identifier: &str) -> Option<&'static ModelEntry> {
    REGISTRY
        .iter()
        .copied()
        .find(|e| e.info().model_identifier == model_identifier)
}

#[cfg(test)]
mod tests {
    use super::*;
    use eka_fmi2::{Causality, Kind};

    /// Every registered model, freshly built, holds the start values of its table (fmi2Reset
    /// relies on it), and every Real variable of the table is readable by its value reference.
    #[test]
    fn fresh_instances_hold_the_start_values() {
        for e in REGISTRY {
            let info = e.info();
            let m = e.create();
            for v in info.variables {
                let vr = v.value_reference;
                match v.kind {
                    Kind::Real { start: Some(s), .. } => {
                        assert_eq!(m.get_real(vr).to_bits(), s.to_bits(), "{}", v.name)
                    }
                    Kind::Real { start: None, .. } => {
                        assert_eq!(v.causality, Causality::Output, "{}", v.name);
                        let _ = m.get_real(vr);
                    }
                    Kind::Integer { start: Some(s), .. } => {
                        assert_eq!(m.get_integer(vr), s, "{}", v.name)
                    }
                    Kind::Boolean { start: Some(s) } => {
                        assert_eq!(m.get_boolean(vr), s, "{}", v.name)
                    }
                    _ => {}
                }
            }
        }
    }

    #[test]
    fn registry_tables_are_valid_and_unique() {
        for (i, e) in REGISTRY.iter().enumerate() {
            eka_fmi2::validate_info(e.info())
                .unwrap_or_else(|p| panic!("{}: {}", e.info().model_identifier, p.join("\n")));
            for f in &REGISTRY[..i] {
                assert_ne!(f.info().model_identifier, e.info().model_identifier);
                assert_ne!(f.guid(), e.guid());
            }
        }
    }

    /// Both shipped models compute their outputs in fmi2DoStep only, and say so: a master that
    /// connects them in a loop (arm q → allocator → tau → arm) sees no algebraic loop.
    #[test]
    fn shipped_models_declare_no_direct_feedthrough() {
        for e in REGISTRY {
            let (info, id) = (e.info(), e.info().model_identifier);
            let xml = eka_fmi2::xml::model_description(info);
            let outputs = info
                .variables
                .iter()
                .filter(|v| v.causality == eka_fmi2::Causality::Output)
                .count();
            assert!(outputs > 0);
            assert_eq!(xml.matches("dependencies=\"\"").count(), outputs, "{id}");
        }
    }

    #[test]
    fn top_level_model_description_is_current() {
        let entry = find(TOP_LEVEL_MODEL).expect("TOP_LEVEL_MODEL is registered");
        let generated = eka_fmi2::xml::model_description(entry.info());
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../modelDescription.xml");
        let committed = std::fs::read_to_string(path).unwrap_or_default();
        assert!(
            committed == generated,
            "modelDescription.xml differs from the one generated from the {TOP_LEVEL_MODEL} table; \
             run `make model-description` (cargo run --bin fmu-package -- --write-top-level)"
        );
    }
}
