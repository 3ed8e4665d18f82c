//! The FMI 3.0 modelDescription.xml of a model, from the same [`ModelInfo`] as the FMI 2.0 one,
//! and the instantiationToken derived from it.
//!
//! The token is the 128-bit FNV-1a hash of the XML generated with an empty token, formatted as a
//! GUID, as the FMI 2.0 layer derives its GUID: any change to the table changes it, so an FMU
//! whose modelDescription.xml and binary disagree fails at fmi3InstantiateCoSimulation.

use crate::LOG_CATEGORIES;
use crate::clock::ClockSpec;
use crate::table::{Table, Var};
use eka_fmi2::xml::{
    categories_and_experiment, esc, guid_of, integer_range, real, real_range, type_definitions,
    unit_definitions, variable_head,
};
use eka_fmi2::{Causality, Initial, Kind, ModelInfo};
use std::fmt::Write;

/// The instantiationToken of a model.
pub fn instantiation_token(info: &ModelInfo) -> String {
    salted_token(info, None)
}

/// The instantiationToken of a model whose identity is its table and, for a model read at run
/// time, the text of what else it was read from (`salt`, [`eka_fmi2::ModelEntry::loaded`]): the
/// hash of the XML without its token, then a newline and the salt (as the FMI 2.0 GUID).
pub fn salted_token(info: &ModelInfo, salt: Option<&str>) -> String {
    let xml = with_token(info, &Table::new(info, None), "", None);
    match salt {
        None => token_of(&xml),
        Some(s) => token_of(&format!("{xml}\n{s}")),
    }
}

/// The complete FMI 3.0 modelDescription.xml of a model.
pub fn model_description(info: &ModelInfo) -> String {
    model_description_with_token(info, &instantiation_token(info))
}

/// The FMI 3.0 modelDescription.xml of a model with this instantiationToken.
pub fn model_description_with_token(info: &ModelInfo, token: &str) -> String {
    with_token(info, &Table::new(info, None), token, None)
}

/// The instantiationToken of a clocked form.
pub fn clocked_token(spec: &ClockSpec) -> String {
    let info = spec.entry.info();
    token_of(&with_token(info, &clocked_table(spec), "", Some(spec)))
}

/// The modelDescription.xml of a clocked form.
pub fn clocked_model_description(spec: &ClockSpec) -> String {
    let info = spec.entry.info();
    with_token(info, &clocked_table(spec), &clocked_token(spec), Some(spec))
}

pub(crate) fn clocked_table(spec: &ClockSpec) -> Table {
    Table::new(
        spec.entry.info(),
        Some((spec.clock, spec.clock_description)),
    )
}

fn token_of(xml: &str) -> String {
    guid_of(xml)
}

/// The start attribute of a variable: its elements' starts, space-separated for an array.
fn start(v: &Var) -> Option<String> {
    let starts: Option<Vec<String>> = (v.elements.iter())
        .map(|e| match e.kind {
            Kind::Real { start, .. } => start.map(real),
            Kind::Integer { start, .. } => start.map(|s| s.to_string()),
            Kind::Boolean { start } => start.map(|s| s.to_string()),
        })
        .collect();
    starts.filter(|s| !s.is_empty()).map(|s| s.join(" "))
}

fn variable(o: &mut String, v: &Var, clock: Option<&ClockSpec>) {
    if v.clock {
        let interval = clock
            .and_then(|c| c.interval_of().ok())
            .map_or(0.0, |i| i.1);
        let _ = writeln!(
            o,
            "    <Clock name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"input\" \
             variability=\"discrete\" intervalVariability=\"constant\" intervalDecimal=\"{}\"/>",
            esc(v.name),
            v.vr,
            esc(&v.description),
            real(interval)
        );
        return;
    }
    let tag = match (v.ty(), v.enumeration()) {
        (_, Some(_)) => "Enumeration",
        (ty, None) => ty.name(),
    };
    let head = (v.causality(), v.variability(), v.initial());
    variable_head(o, tag, v.name, v.vr, &v.description, head);
    match v.head().map(|h| h.kind) {
        Some(Kind::Real { min, max, .. }) => real_range(o, v.unit(), min, max),
        Some(Kind::Integer {
            min,
            max,
            enumeration,
            ..
        }) => {
            if let Some(e) = enumeration {
                let _ = write!(o, " declaredType=\"{}\"", esc(e.name));
            }
            integer_range(o, min, max, enumeration);
        }
        _ => {}
    }
    if let Some(s) = start(v) {
        let _ = write!(o, " start=\"{s}\"");
    }
    match v.dimension {
        Some(n) => {
            let _ = write!(o, ">\n      <Dimension start=\"{n}\"/>\n    </{tag}>\n");
        }
        None => o.push_str("/>\n"),
    }
}

fn with_token(info: &ModelInfo, table: &Table, token: &str, clock: Option<&ClockSpec>) -> String {
    let (identifier, description) = match clock {
        None => (info.model_identifier, info.description.to_string()),
        Some(c) => (
            c.model_identifier,
            format!(
                "{} Clocked form: a periodic input clock `{}` of interval {} samples it.",
                info.description, c.clock, c.interval
            ),
        ),
    };
    let mut o = String::new();
    o.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        o,
        "<fmiModelDescription fmiVersion=\"3.0\" modelName=\"{}\" instantiationToken=\"{}\" \
         description=\"{}\" generationTool=\"ekf_allocator FMI 3.0 layer\" \
         variableNamingConvention=\"structured\">",
        esc(if clock.is_some() {
            identifier
        } else {
            info.model_name
        }),
        esc(token),
        esc(&description)
    );
    // Every capability flag as implemented: FMU states and their serialization, any step size;
    // Event Mode for a clocked form only; no intermediate update, no early return, no
    // derivatives.
    let _ = writeln!(
        o,
        "  <CoSimulation modelIdentifier=\"{}\" needsExecutionTool=\"false\" \
         canBeInstantiatedOnlyOncePerProcess=\"false\" canGetAndSetFMUState=\"true\" \
         canSerializeFMUState=\"true\" providesDirectionalDerivatives=\"false\" \
         providesAdjointDerivatives=\"false\" providesPerElementDependencies=\"false\" \
         canHandleVariableCommunicationStepSize=\"true\" maxOutputDerivativeOrder=\"0\" \
         providesIntermediateUpdate=\"false\" mightReturnEarlyFromDoStep=\"false\" \
         canReturnEarlyAfterIntermediateUpdate=\"false\" hasEventMode=\"{}\" \
         providesEvaluateDiscreteStates=\"false\"/>",
        esc(identifier),
        clock.is_some()
    );
    unit_definitions(&mut o, info.units);
    type_definitions(&mut o, info, "EnumerationType", None);
    categories_and_experiment(&mut o, info, &LOG_CATEGORIES);
    o.push_str("  <ModelVariables>\n");
    for v in &table.vars {
        variable(&mut o, v, clock);
    }
    o.push_str("  </ModelVariables>\n  <ModelStructure>\n");
    // Outputs: `dependencies=""` when no input reaches an output without a step, else omitted
    // (depends on everything). InitialUnknowns (FMI 3.0 §2.4.8): outputs with initial approx or
    // calculated, and calculated parameters; dependencies omitted.
    let deps = if info.direct_feedthrough {
        ""
    } else {
        " dependencies=\"\""
    };
    for v in table
        .vars
        .iter()
        .filter(|v| v.causality() == Causality::Output)
    {
        let _ = writeln!(o, "    <Output valueReference=\"{}\"{deps}/>", v.vr);
    }
    for v in table.vars.iter().filter(|v| {
        (v.causality() == Causality::Output
            && matches!(v.initial(), Some(Initial::Approx | Initial::Calculated)))
            || v.causality() == Causality::CalculatedParameter
    }) {
        let _ = writeln!(o, "    <InitialUnknown valueReference=\"{}\"/>", v.vr);
    }
    o.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
    o
}
