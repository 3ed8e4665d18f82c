//! modelDescription.xml from a [`ModelInfo`], and the GUID derived from it: one source of truth.
//!
//! The GUID is a 128-bit FNV-1a hash of the XML generated with an empty GUID, formatted as a
//! UUID. Any change to the table (a variable, a start value, a unit, a description) changes the
//! GUID, so an FMU whose modelDescription.xml and binary disagree fails at fmi2Instantiate.

use super::model::{Causality, Enumeration, Initial, Kind, ModelInfo, Unit, Variability, Variable};
use super::{LOG_CATEGORIES, LogCategory};
use std::fmt::Write;

/// FNV-1a, 128 bits.
pub fn fnv1a_128(bytes: &[u8]) -> u128 {
    const OFFSET: u128 = 0x6c62272e07bb014262b821756295c58d;
    const PRIME: u128 = 0x0000000001000000000000000000013B;
    bytes
        .iter()
        .fold(OFFSET, |h, &b| (h ^ b as u128).wrapping_mul(PRIME))
}

/// The GUID of a model: `{xxxxxxxx-xxxx-xxxx-xxxx-xxxxxxxxxxxx}` from the hash of its XML.
pub fn guid(info: &ModelInfo) -> String {
    salted_guid(info, None)
}

/// The GUID of a model whose identity is its table and, for a model read at run time, the text
/// of what else it was read from (`salt`, [`crate::ModelEntry::loaded`]): the hash of the model
/// description without its GUID, then a newline and the salt.
pub fn salted_guid(info: &ModelInfo, salt: Option<&str>) -> String {
    let xml = model_description_with_guid(info, "");
    match salt {
        None => guid_of(&xml),
        Some(s) => guid_of(&format!("{xml}\n{s}")),
    }
}

/// `{xxxxxxxx-xxxx-xxxx-xxxx-xxxxxxxxxxxx}` from the FNV-1a hash of `text` (the FMI 3.0 layer
/// makes its instantiationToken the same way).
pub fn guid_of(text: &str) -> String {
    let h = fnv1a_128(text.as_bytes());
    let x = format!("{h:032x}");
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &x[0..8],
        &x[8..12],
        &x[12..16],
        &x[16..20],
        &x[20..32]
    )
}

/// The complete modelDescription.xml of a model.
pub fn model_description(info: &ModelInfo) -> String {
    model_description_with_guid(info, &guid(info))
}

/// `<UnitDefinitions>` of `units` (none when empty), each unit with its SI base-unit exponents,
/// factor and offset: the same element in FMI 2.0 and 3.0.
pub fn unit_definitions(o: &mut String, units: &[Unit]) {
    if units.is_empty() {
        return;
    }
    o.push_str("  <UnitDefinitions>\n");
    const BASE: [&str; 8] = ["kg", "m", "s", "A", "K", "mol", "cd", "rad"];
    for u in units {
        let _ = write!(o, "    <Unit name=\"{}\">\n      <BaseUnit", esc(u.name));
        for (name, e) in BASE.iter().zip(u.exponents) {
            if e != 0 {
                let _ = write!(o, " {name}=\"{e}\"");
            }
        }
        if u.factor != 1.0 {
            let _ = write!(o, " factor=\"{}\"", real(u.factor));
        }
        if u.offset != 0.0 {
            let _ = write!(o, " offset=\"{}\"", real(u.offset));
        }
        o.push_str("/>\n    </Unit>\n");
    }
    o.push_str("  </UnitDefinitions>\n");
}

/// The `<TypeDefinitions>` of a table's enumerations, if it has any: each an `element` ("SimpleType"
/// in FMI 2.0, "EnumerationType" in 3.0) holding its items, in FMI 2.0 inside an `inner`
/// element ("Enumeration"), one level deeper.
pub fn type_definitions(o: &mut String, info: &ModelInfo, element: &str, inner: Option<&str>) {
    let enums = info.enumerations();
    if enums.is_empty() {
        return;
    }
    o.push_str("  <TypeDefinitions>\n");
    for e in enums {
        let _ = write!(o, "    <{element} name=\"{}\"", esc(e.name));
        if !e.description.is_empty() {
            let _ = write!(o, " description=\"{}\"", esc(e.description));
        }
        o.push_str(">\n");
        let indent = match inner {
            Some(inner) => {
                let _ = writeln!(o, "      <{inner}>");
                "        "
            }
            None => "      ",
        };
        for it in e.items {
            let _ = write!(
                o,
                "{indent}<Item name=\"{}\" value=\"{}\"",
                esc(it.name),
                it.value
            );
            if !it.description.is_empty() {
                let _ = write!(o, " description=\"{}\"", esc(it.description));
            }
            o.push_str("/>\n");
        }
        if let Some(inner) = inner {
            let _ = writeln!(o, "      </{inner}>");
        }
        let _ = writeln!(o, "    </{element}>");
    }
    o.push_str("  </TypeDefinitions>\n");
}

/// The `<LogCategories>` of `categories` and the table's `<DefaultExperiment>`, the same
/// elements in both standards.
pub fn categories_and_experiment(o: &mut String, info: &ModelInfo, categories: &[LogCategory]) {
    o.push_str("  <LogCategories>\n");
    for LogCategory { name, description } in categories {
        let _ = writeln!(
            o,
            "    <Category name=\"{}\" description=\"{}\"/>",
            esc(name),
            esc(description)
        );
    }
    o.push_str("  </LogCategories>\n");
    let e = info.default_experiment;
    let _ = writeln!(
        o,
        "  <DefaultExperiment startTime=\"{}\" stopTime=\"{}\" stepSize=\"{}\"/>",
        real(e.start_time),
        real(e.stop_time),
        real(e.step_size)
    );
}

/// `s` escaped for an XML attribute value.
pub fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// A finite f64 as xs:double, shortest form that reads back to the same bits.
pub fn real(x: f64) -> String {
    format!("{x:?}")
}

pub fn causality(c: Causality) -> &'static str {
    match c {
        Causality::Parameter => "parameter",
        Causality::CalculatedParameter => "calculatedParameter",
        Causality::Input => "input",
        Causality::Output => "output",
        Causality::Local => "local",
        Causality::Independent => "independent",
    }
}

pub fn variability(v: Variability) -> &'static str {
    match v {
        Variability::Constant => "constant",
        Variability::Fixed => "fixed",
        Variability::Tunable => "tunable",
        Variability::Discrete => "discrete",
        Variability::Continuous => "continuous",
    }
}

pub fn initial(i: Initial) -> &'static str {
    match i {
        Initial::Exact => "exact",
        Initial::Approx => "approx",
        Initial::Calculated => "calculated",
    }
}

/// The attributes every variable has in both standards, after `<{element} `: name, value
/// reference, description (if any), causality, variability, initial (if any).
pub fn variable_head(
    o: &mut String,
    element: &str,
    name: &str,
    vr: u32,
    description: &str,
    (c, v, i): (Causality, Variability, Option<Initial>),
) {
    let _ = write!(
        o,
        "    <{element} name=\"{}\" valueReference=\"{vr}\"",
        esc(name)
    );
    if !description.is_empty() {
        let _ = write!(o, " description=\"{}\"", esc(description));
    }
    let _ = write!(
        o,
        " causality=\"{}\" variability=\"{}\"",
        causality(c),
        variability(v)
    );
    if let Some(i) = i {
        let _ = write!(o, " initial=\"{}\"", initial(i));
    }
}

/// A Real's unit, min and max attributes, those it has.
pub fn real_range(o: &mut String, unit: Option<&str>, min: Option<f64>, max: Option<f64>) {
    if let Some(u) = unit {
        let _ = write!(o, " unit=\"{}\"", esc(u));
    }
    if let Some(m) = min {
        let _ = write!(o, " min=\"{}\"", real(m));
    }
    if let Some(m) = max {
        let _ = write!(o, " max=\"{}\"", real(m));
    }
}

/// An Integer's min and max attributes, those it has; of an enumeration only a range narrower
/// than its items' (the items bound the values already).
pub fn integer_range(
    o: &mut String,
    min: Option<i32>,
    max: Option<i32>,
    enumeration: Option<&Enumeration>,
) {
    let values = || {
        enumeration
            .into_iter()
            .flat_map(|e| e.items.iter().map(|i| i.value))
    };
    let (lo, hi) = (values().min(), values().max());
    if let Some(m) = min.filter(|m| Some(*m) != lo) {
        let _ = write!(o, " min=\"{m}\"");
    }
    if let Some(m) = max.filter(|m| Some(*m) != hi) {
        let _ = write!(o, " max=\"{m}\"");
    }
}

fn scalar_variable(out: &mut String, v: &Variable) {
    let head = (v.causality, v.variability, v.initial);
    variable_head(
        out,
        "ScalarVariable",
        v.name,
        v.value_reference,
        v.description,
        head,
    );
    out.push_str(">\n      ");
    match v.kind {
        Kind::Real {
            start,
            unit,
            min,
            max,
        } => {
            out.push_str("<Real");
            if let Some(s) = start {
                let _ = write!(out, " start=\"{}\"", real(s));
            }
            real_range(out, unit, min, max);
        }
        Kind::Integer {
            start,
            min,
            max,
            enumeration,
        } => {
            match enumeration {
                Some(e) => {
                    let _ = write!(out, "<Enumeration declaredType=\"{}\"", esc(e.name));
                }
                None => out.push_str("<Integer"),
            }
            if let Some(s) = start {
                let _ = write!(out, " start=\"{s}\"");
            }
            integer_range(out, min, max, enumeration);
        }
        Kind::Boolean { start } => {
            out.push_str("<Boolean");
            if let Some(s) = start {
                let _ = write!(out, " start=\"{s}\"");
            }
        }
    }
    out.push_str("/>\n    </ScalarVariable>\n");
}

/// The modelDescription.xml of a model with this GUID (empty: the text its GUID is hashed from).
pub fn model_description_with_guid(info: &ModelInfo, guid: &str) -> String {
    let mut o = String::new();
    o.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        o,
        "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"{}\" guid=\"{}\" description=\"{}\" \
         generationTool=\"ekf_allocator FMI layer\" variableNamingConvention=\"structured\" \
         numberOfEventIndicators=\"0\">",
        esc(info.model_name),
        esc(guid),
        esc(info.description)
    );
    let _ = writeln!(
        o,
        "  <CoSimulation modelIdentifier=\"{}\" needsExecutionTool=\"false\" \
         canHandleVariableCommunicationStepSize=\"true\" canInterpolateInputs=\"false\" \
         maxOutputDerivativeOrder=\"0\" canRunAsynchronuously=\"false\" \
         canBeInstantiatedOnlyOncePerProcess=\"false\" canNotUseMemoryManagementFunctions=\"true\" \
         canGetAndSetFMUstate=\"true\" canSerializeFMUstate=\"true\" \
         providesDirectionalDerivative=\"false\"/>",
        esc(info.model_identifier)
    );
    unit_definitions(&mut o, info.units);
    type_definitions(&mut o, info, "SimpleType", Some("Enumeration"));
    categories_and_experiment(&mut o, info, &LOG_CATEGORIES);
    o.push_str("  <ModelVariables>\n");
    for (i, v) in info.variables.iter().enumerate() {
        let _ = writeln!(o, "    <!-- index {} -->", i + 1);
        scalar_variable(&mut o, v);
    }
    o.push_str("  </ModelVariables>\n  <ModelStructure>\n");
    // Outputs: `dependencies=""` (no input reaches an output without a step) when the model says
    // so, else omitted ("depends on all knowns", the conservative statement). InitialUnknowns:
    // always omitted.
    let indices = |pred: &dyn Fn(&Variable) -> bool| -> Vec<usize> {
        (info.variables.iter().enumerate())
            .filter(|(_, v)| pred(v))
            .map(|(i, _)| i + 1)
            .collect()
    };
    let outputs = indices(&|v| v.causality == Causality::Output);
    // FMI 2.0 §2.2.8: outputs with initial approx/calculated, and calculated parameters (this
    // layer declares no continuous states or derivatives).
    let initial_unknowns = indices(&|v| {
        (v.causality == Causality::Output
            && matches!(v.initial, Some(Initial::Approx | Initial::Calculated)))
            || v.causality == Causality::CalculatedParameter
    });
    for (tag, list) in [("Outputs", outputs), ("InitialUnknowns", initial_unknowns)] {
        if !list.is_empty() {
            let _ = writeln!(o, "    <{tag}>");
            let deps = if tag == "Outputs" && !info.direct_feedthrough {
                " dependencies=\"\""
            } else {
                ""
            };
            for i in list {
                let _ = writeln!(o, "      <Unknown index=\"{i}\"{deps}/>");
            }
            let _ = writeln!(o, "    </{tag}>");
        }
    }
    o.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
    o
}

/// The variables of a model as a Markdown table (name, causality, variability, type, start,
/// unit, value reference, description), generated from the same table as the XML, so that
/// documentation cannot drift from the FMU.
pub fn markdown_variables(info: &ModelInfo) -> String {
    let mut o = String::from(
        "| name | causality | variability | type | start | unit | VR | description |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for v in info.variables {
        let (ty, start, unit) = match v.kind {
            Kind::Real { start, unit, .. } => (
                "Real",
                start.map(real).unwrap_or_default(),
                unit.unwrap_or(""),
            ),
            Kind::Integer {
                start,
                enumeration: Some(e),
                ..
            } => (
                e.name,
                start
                    .map(|s| match e.items.iter().find(|i| i.value == s) {
                        Some(i) => format!("{s} ({})", i.name),
                        None => s.to_string(),
                    })
                    .unwrap_or_default(),
                "",
            ),
            Kind::Integer { start, .. } => (
                "Integer",
                start.map(|s| s.to_string()).unwrap_or_default(),
                "",
            ),
            Kind::Boolean { start } => (
                "Boolean",
                start.map(|s| s.to_string()).unwrap_or_default(),
                "",
            ),
        };
        let _ = writeln!(
            o,
            "| `{}` | {} | {} | {} | {} | {} | {} | {} |",
            v.name,
            causality(v.causality),
            variability(v.variability),
            ty,
            start,
            unit,
            v.value_reference,
            v.description.replace('|', "\\|")
        );
    }
    o
}
