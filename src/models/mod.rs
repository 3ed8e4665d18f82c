//! The models shipped as FMUs, and the registry that the one shared library serves.
//!
//! To add a model: write `src/models/<name>.rs` with a `static INFO: ModelInfo` (the variable
//! table), a type implementing [`crate::fmi::Model`] + `Clone`, and a
//! `static ENTRY: ModelEntry = ModelEntry::new(&INFO, || Box::new(MyModel::default()))`; then
//! list `&<name>::ENTRY` in [`REGISTRY`]. `make fmus` packages every registered model.

pub mod ekf_allocator;
pub mod planar_arm;
mod units;

use crate::fmi::ModelEntry;

/// Every model this library serves; `fmi2Instantiate` picks one by GUID.
///
/// `Example` is the FMI layer's reference model, kept so that the layer's C-level tests have a
/// model whatever else is registered.
pub static REGISTRY: [&ModelEntry; 3] = [
    &ekf_allocator::ENTRY,
    &planar_arm::ENTRY,
    &crate::fmi::example::ENTRY,
];

/// The model whose modelDescription.xml is the repository's top-level one (a test checks it is
/// current; `fmu-package --write-top-level` regenerates it).
pub const TOP_LEVEL_MODEL: &str = "EkfAllocator";

crate::export_fmi2!(&REGISTRY);

/// The registered model with this modelIdentifier.
pub fn find(model_identifier: &str) -> Option<&'static ModelEntry> {
    REGISTRY
        .iter()
        .copied()
        .find(|e| e.info.model_identifier == model_identifier)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registry_tables_are_valid_and_unique() {
        for (i, e) in REGISTRY.iter().enumerate() {
            crate::fmi::validate_info(e.info)
                .unwrap_or_else(|p| panic!("{}: {}", e.info.model_identifier, p.join("\n")));
            for f in &REGISTRY[..i] {
                assert_ne!(f.info.model_identifier, e.info.model_identifier);
                assert_ne!(f.guid(), e.guid());
            }
        }
    }

    #[test]
    fn top_level_model_description_is_current() {
        let entry = find(TOP_LEVEL_MODEL).expect("TOP_LEVEL_MODEL is registered");
        let generated = crate::fmi::xml::model_description(entry.info);
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/modelDescription.xml");
        let committed = std::fs::read_to_string(path).unwrap_or_default();
        assert!(
            committed == generated,
            "modelDescription.xml differs from the one generated from the {TOP_LEVEL_MODEL} table; \
             run `make model-description` (cargo run --bin fmu-package -- --write-top-level)"
        );
    }
}
