//! SSP 1.0 systems of an allocator and its arm: `PaperSystem.ssp` (fmu-package --ssp) and a
//! robot's `<Name>System.ssp` (eka-fmu robot --ssp), written by the one function [`write`].
//!
//! The archive holds `SystemStructure.ssd` and `resources/<id>.fmu` of each component. Everything
//! the SSD names comes from the components' model tables, the source of their
//! modelDescription.xml:
//!
//! * connectors: every output of one component that the other has as an input (the arm's q and
//!   q̇ to the allocator, the allocator's τ to the arm), matched by name, plus every other output,
//!   for recording. An input that is neither connected nor bound is refused;
//! * parameter bindings (inline ssv:ParameterSet): every parameter of each FMU at its start
//!   value, then the system's bound values ([`Component::bound`]; the allocator's `y_ref`, the
//!   target, as a constant start value: `y_ref` is not a connector, so a runner never overwrites
//!   it). A bound parameter must equal its start value (ecos, below).
//!
//! The SSD keeps to what `fmpy.ssp` (0.3.32) reads: flat system, Component with source/type,
//! Connectors, Connections, ParameterBindings with inline ParameterValues/ssv:ParameterSet and a
//! DefaultExperiment. SSP 1.0 has no element for the master algorithm or its step, so the step
//! (the allocator's Ts) is written in the annotations that the importers read, each checked
//! against its sources:
//!
//! * OMSimulator: `ssd:System/ssd:Annotations/ssc:Annotation[@type="org.openmodelica"]/
//!   oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster` with a non-empty
//!   `description="oms-ma"` and `stepSize` (without it the root system has no type and the import
//!   fails with "Unable to add System"); the annotation is the system's last child, as the schema
//!   wants and as OMSimulator writes it. OMSimulator matches the prefixes `ssd:`, `ssc:` and
//!   `oms:` literally, so they are fixed here.
//! * libcosim: `ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation[@type=
//!   "com.opensimulationplatform"]/osp:Algorithm/osp:FixedStepAlgorithm/@baseStepSize`.
//! * ecos: it applies a parameter set only when `init` names it, and reads no system-level
//!   bindings, so a plain `init()` would leave every binding out. The bindings that equal the
//!   FMUs' start values need nothing; the bound inputs are repeated as an ecos scenario
//!   (`ssc:Annotation[@type="com.github.ecos-platform.scenario"]/ecos:Scenario`, the one part of
//!   the SSD that ecos applies unasked) at the start time, before the first step. A bound
//!   parameter that differs from its start value cannot be set that way after initialisation,
//!   so it is refused. Every component's set has the system's name, so that
//!   `init(parameter_set=<name>)` applies all of them (ecos merges sets by name; libcosim takes
//!   each component's first set, OMSimulator the inline bindings, whatever their name).
//!
//! fmpy's `simulate_ssp` ignores the bindings, the DefaultExperiment and the annotations, so
//! callers pass them (tests/python/test_ssp.py:ssp_run_args). It loads FMI 1.0 and 2.0
//! components only (`fmpy/ssp/simulation.py` instantiates an `FMU2Slave`), as SSP 1.0's
//! scalar connectors suit them: the systems are of FMI 2.0 pairs.

use eka_fmi2::xml::{esc, real};
use eka_fmi2::{Causality, Kind, ModelInfo, Variability, Variable};
use std::fmt::Write as _;

/// The SSD's namespaces: SSP 1.0's three, then the importers' annotation namespaces as they
/// declare them.
pub const NAMESPACES: [(&str, &str); 6] = [
    (
        "ssd",
        "http://ssp-standard.org/SSP1/SystemStructureDescription",
    ),
    ("ssc", "http://ssp-standard.org/SSP1/SystemStructureCommon"),
    (
        "ssv",
        "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    ),
    (
        "oms",
        "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
    ),
    (
        "osp",
        "http://opensimulationplatform.com/SSP/OSPAnnotations",
    ),
    (
        "ecos",
        "http://github.com/Ecos-platform/libecos/resources/schema/ScenarioConfig",
    ),
];
const OMS_ANNOTATION: &str = "org.openmodelica";
const OSP_ANNOTATION: &str = "com.opensimulationplatform";
const ECOS_ANNOTATION: &str = "com.github.ecos-platform.scenario";
const START_TIME: f64 = 0.0;

/// One FMU of the system.
pub struct Component<'a> {
    /// The component's name in the SSD (and the instance name importers give it).
    pub name: &'a str,
    /// The model's table: the FMU's variables.
    pub info: &'a ModelInfo,
    /// The `.fmu` file, stored in the archive as `resources/<modelIdentifier>.fmu`.
    pub fmu: &'a [u8],
    /// Real values bound by the system, by variable name: inputs (the target) and parameters,
    /// which must equal their start values.
    pub bound: Vec<(String, f64)>,
}

/// A system of two FMUs, stepped in the order given (the arm first, so that its initial outputs
/// exist).
pub struct System<'a> {
    pub name: &'a str,
    pub description: &'a str,
    /// `generationTool` of the SSD.
    pub tool: &'a str,
    pub components: [Component<'a>; 2],
    /// The DefaultExperiment's stop time (s).
    pub stop_time: f64,
    /// Communication steps per sample of the allocator: the system's step is Ts divided by it.
    /// A Jacobi master (libcosim's, ecos's, fmpy's simulate_ssp) hands the allocator's τ to the
    /// arm one communication step late; a smaller step makes that delay a fraction of Ts.
    pub steps_per_sample: u32,
}

/// A parameter binding's value, as the FMU's start values are typed.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Value {
    Real(f64),
    Integer(i32),
    Boolean(bool),
}

impl Value {
    /// An FMI 2.0 Enumeration is bound by its item's value as an ssv:Integer: the importers under
    /// test (libcosim, OMSimulator, ecos) set FMI 2.0 enumerations through fmi2SetInteger and
    /// refuse, or abort on, an ssv:Enumeration (libcosim 0.11 aborts loading the SSD).
    fn xml(self) -> String {
        match self {
            Value::Real(x) => format!("<ssv:Real value=\"{}\"/>", real(x)),
            Value::Integer(i) => format!("<ssv:Integer value=\"{i}\"/>"),
            Value::Boolean(b) => format!("<ssv:Boolean value=\"{b}\"/>"),
        }
    }
}

fn start(v: &Variable) -> Option<Value> {
    match v.kind {
        Kind::Real { start, .. } => start.map(Value::Real),
        Kind::Integer { start, .. } => start.map(Value::Integer),
        Kind::Boolean { start } => start.map(Value::Boolean),
    }
}

fn connector_type(v: &Variable) -> &'static str {
    match v.kind {
        Kind::Real { .. } => "<ssc:Real/>",
        Kind::Integer { .. } => "<ssc:Integer/>",
        Kind::Boolean { .. } => "<ssc:Boolean/>",
    }
}

fn with(info: &ModelInfo, c: Causality) -> impl Iterator<Item = &'static Variable> + '_ {
    info.variables.iter().filter(move |v| v.causality == c)
}

fn find(info: &ModelInfo, name: &str) -> Option<&'static Variable> {
    let vars: &'static [Variable] = info.variables;
    vars.iter().find(|v| v.name == name)
}

/// What the SSD says of one component: its connectors and its bindings.
struct Design<'c> {
    inputs: Vec<&'static Variable>,
    outputs: Vec<&'static Variable>,
    params: Vec<(&'static Variable, Value)>,
    /// Bound inputs: what the ecos scenario sets at the start time.
    actions: Vec<(&'static str, f64)>,
    comp: &'c Component<'c>,
}

/// A connection: the index of the component it starts from, the variable, and the index of the
/// one it ends at.
type Connection = (usize, &'static str, usize);

/// The connections and each component's design; every check made.
fn design<'c>(s: &'c System<'c>) -> Result<(Vec<Connection>, Vec<Design<'c>>), String> {
    let mut connections = Vec::new();
    for (a, b) in [(0, 1), (1, 0)] {
        let (ia, ib) = (s.components[a].info, s.components[b].info);
        for v in with(ia, Causality::Output) {
            if with(ib, Causality::Input).any(|w| w.name == v.name) {
                connections.push((a, v.name, b));
            }
        }
    }
    if connections.is_empty() {
        return Err(format!(
            "{} and {} share no variable: no output of one is an input of the other",
            s.components[0].name, s.components[1].name
        ));
    }
    let mut designs = Vec::new();
    for (k, comp) in s.components.iter().enumerate() {
        let info = comp.info;
        let connected_in = |n: &str| connections.iter().any(|&(_, v, to)| to == k && v == n);
        let connected_out = |n: &str| connections.iter().any(|&(from, v, _)| from == k && v == n);
        let mut params: Vec<(&'static Variable, Value)> = info
            .variables
            .iter()
            .filter(|v| {
                v.causality == Causality::Parameter && v.variability != Variability::Constant
            })
            .filter_map(|v| start(v).map(|x| (v, x)))
            .collect();
        let mut actions = Vec::new();
        for (name, x) in &comp.bound {
            let what = format!("{}.{name}", comp.name);
            let v = find(info, name).ok_or_else(|| format!("{what}: no such variable"))?;
            if !matches!(v.kind, Kind::Real { .. }) || !x.is_finite() {
                return Err(format!("{what} = {x}: only finite Real values are bound"));
            }
            match v.causality {
                Causality::Input if connected_in(v.name) => {
                    return Err(format!("{what} is connected: it cannot also be bound"));
                }
                Causality::Input => actions.push((v.name, *x)),
                Causality::Parameter if start(v) != Some(Value::Real(*x)) => {
                    return Err(format!(
                        "{what} = {x:?} differs from its start value {:?}: ecos would not \
                         apply the binding",
                        start(v)
                    ));
                }
                Causality::Parameter => {}
                _ => return Err(format!("{what} is neither an input nor a parameter")),
            }
            match params.iter_mut().find(|(p, _)| p.name == v.name) {
                Some(slot) => slot.1 = Value::Real(*x),
                None => params.push((v, Value::Real(*x))),
            }
        }
        let mut inputs = Vec::new();
        for v in with(info, Causality::Input) {
            if connected_in(v.name) {
                inputs.push(v);
            } else if !actions.iter().any(|(n, _)| *n == v.name) {
                return Err(format!(
                    "{}.{}: an input neither connected nor bound",
                    comp.name, v.name
                ));
            }
        }
        // The connected outputs first, then the others (recorded only).
        let mut outputs: Vec<_> = with(info, Causality::Output)
            .filter(|v| connected_out(v.name))
            .collect();
        outputs.extend(with(info, Causality::Output).filter(|v| !connected_out(v.name)));
        designs.push(Design {
            inputs,
            outputs,
            params,
            actions,
            comp,
        });
    }
    Ok((connections, designs))
}

/// The step of the system: the allocator's (the component with a `Ts` parameter) sample time,
/// over [`System::steps_per_sample`].
fn step(s: &System) -> Result<f64, String> {
    if s.steps_per_sample == 0 {
        return Err("steps_per_sample is 0".into());
    }
    let ts = s
        .components
        .iter()
        .find_map(|c| find(c.info, "Ts").and_then(start))
        .and_then(|v| match v {
            Value::Real(ts) if ts > 0.0 && ts.is_finite() => Some(ts),
            _ => None,
        })
        .ok_or_else(|| "no component has a positive Real parameter Ts".to_string())?;
    Ok(ts / f64::from(s.steps_per_sample))
}

fn annotations(o: &mut String, indent: &str, list: &[(&str, Vec<String>)]) {
    let _ = writeln!(o, "{indent}<ssd:Annotations>");
    for (kind, inner) in list {
        let _ = writeln!(o, "{indent}  <ssc:Annotation type=\"{kind}\">");
        for line in inner {
            let _ = writeln!(o, "{indent}    {line}");
        }
        let _ = writeln!(o, "{indent}  </ssc:Annotation>");
    }
    let _ = writeln!(o, "{indent}</ssd:Annotations>");
}

/// The system's `SystemStructure.ssd`.
pub fn ssd(s: &System) -> Result<String, String> {
    let (connections, designs) = design(s)?;
    let step = step(s)?;
    if !(s.stop_time.is_finite() && s.stop_time > START_TIME) {
        return Err(format!("stop time {}: after 0", s.stop_time));
    }
    let name = esc(s.name);
    let mut o = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let (_, ssd_ns) = NAMESPACES[0];
    let _ = write!(o, "<ssd:SystemStructureDescription xmlns:ssd=\"{ssd_ns}\" ");
    for (prefix, uri) in &NAMESPACES[1..] {
        let _ = write!(o, "xmlns:{prefix}=\"{uri}\" ");
    }
    let _ = writeln!(
        o,
        "version=\"1.0\" name=\"{name}\" generationTool=\"{}\">",
        esc(s.tool)
    );
    let _ = writeln!(
        o,
        "  <ssd:System name=\"{name}\" description=\"{}\">",
        esc(s.description)
    );
    o.push_str("    <ssd:Elements>\n");
    for d in &designs {
        let _ = writeln!(
            o,
            "      <ssd:Component name=\"{}\" type=\"application/x-fmu-sharedlibrary\" \
             source=\"resources/{}.fmu\">",
            esc(d.comp.name),
            esc(d.comp.info.model_identifier)
        );
        o.push_str("        <ssd:Connectors>\n");
        for (kind, vars) in [("input", &d.inputs), ("output", &d.outputs)] {
            for v in vars.iter() {
                let _ = writeln!(
                    o,
                    "          <ssd:Connector name=\"{}\" kind=\"{kind}\">{}</ssd:Connector>",
                    esc(v.name),
                    connector_type(v)
                );
            }
        }
        o.push_str("        </ssd:Connectors>\n");
        o.push_str("        <ssd:ParameterBindings>\n");
        o.push_str("          <ssd:ParameterBinding type=\"application/x-ssp-parameter-set\">\n");
        o.push_str("            <ssd:ParameterValues>\n");
        let _ = writeln!(
            o,
            "              <ssv:ParameterSet version=\"1.0\" name=\"{name}\">"
        );
        o.push_str("                <ssv:Parameters>\n");
        for (v, x) in &d.params {
            let _ = writeln!(
                o,
                "                  <ssv:Parameter name=\"{}\">{}</ssv:Parameter>",
                esc(v.name),
                x.xml()
            );
        }
        o.push_str("                </ssv:Parameters>\n");
        o.push_str("              </ssv:ParameterSet>\n");
        o.push_str("            </ssd:ParameterValues>\n");
        o.push_str("          </ssd:ParameterBinding>\n");
        o.push_str("        </ssd:ParameterBindings>\n");
        o.push_str("      </ssd:Component>\n");
    }
    o.push_str("    </ssd:Elements>\n");
    o.push_str("    <ssd:Connections>\n");
    for &(from, v, to) in &connections {
        let (a, b) = (esc(s.components[from].name), esc(s.components[to].name));
        let v = esc(v);
        let _ = writeln!(
            o,
            "      <ssd:Connection startElement=\"{a}\" startConnector=\"{v}\" \
             endElement=\"{b}\" endConnector=\"{v}\"/>"
        );
    }
    o.push_str("    </ssd:Connections>\n");
    let oms = vec![
        "<oms:Annotations>".to_string(),
        "  <oms:SimulationInformation>".into(),
        format!(
            "    <oms:FixedStepMaster description=\"oms-ma\" stepSize=\"{}\" \
             relativeTolerance=\"0.0001\"/>",
            real(step)
        ),
        "  </oms:SimulationInformation>".into(),
        "</oms:Annotations>".into(),
    ];
    annotations(&mut o, "    ", &[(OMS_ANNOTATION, oms)]);
    o.push_str("  </ssd:System>\n");
    let _ = writeln!(
        o,
        "  <ssd:DefaultExperiment startTime=\"{}\" stopTime=\"{}\">",
        real(START_TIME),
        real(s.stop_time)
    );
    let osp = vec![
        "<osp:Algorithm>".to_string(),
        format!(
            "  <osp:FixedStepAlgorithm baseStepSize=\"{}\"/>",
            real(step)
        ),
        "</osp:Algorithm>".into(),
    ];
    let mut ecos = vec![
        "<ecos:Scenario name=\"bound inputs\">".to_string(),
        format!("  <ecos:action t=\"{}\">", real(START_TIME)),
    ];
    for d in &designs {
        for (n, x) in &d.actions {
            ecos.push(format!(
                "    <ecos:variable id=\"{}::{}\"><ecos:real value=\"{}\"/></ecos:variable>",
                esc(d.comp.name),
                esc(n),
                real(*x)
            ));
        }
    }
    ecos.push("  </ecos:action>".into());
    ecos.push("</ecos:Scenario>".into());
    annotations(
        &mut o,
        "    ",
        &[(OSP_ANNOTATION, osp), (ECOS_ANNOTATION, ecos)],
    );
    o.push_str("  </ssd:DefaultExperiment>\n");
    o.push_str("</ssd:SystemStructureDescription>\n");
    Ok(o)
}

/// The `.ssp` archive of the system: `SystemStructure.ssd` and the two FMUs under `resources/`.
pub fn archive(s: &System) -> Result<Vec<u8>, String> {
    let xml = ssd(s)?;
    let names: Vec<String> = s
        .components
        .iter()
        .map(|c| format!("resources/{}.fmu", c.info.model_identifier))
        .collect();
    let mut files: Vec<(&str, &[u8])> = vec![("SystemStructure.ssd", xml.as_bytes())];
    for (c, n) in s.components.iter().zip(&names) {
        files.push((n, c.fmu));
    }
    crate::package::zip_stored(&files)
}

/// Writes the system's archive to `path` (a new file renamed over the old one).
pub fn write(s: &System, path: &std::path::Path) -> Result<usize, String> {
    let zip = archive(s)?;
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| format!("{}: {e}", parent.display()))?;
    }
    crate::package::write(path, &zip)?;
    Ok(zip.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use eka_models::find as model;

    fn paper<'a>(alloc_fmu: &'a [u8], arm_fmu: &'a [u8]) -> System<'a> {
        let (alloc, arm) = (model("EkfAllocator").unwrap(), model("PlanarArm").unwrap());
        System {
            name: "S",
            description: "d",
            tool: "test",
            components: [
                Component {
                    name: "PlanarArm",
                    info: arm.info(),
                    fmu: arm_fmu,
                    bound: vec![],
                },
                Component {
                    name: "EkfAllocator",
                    info: alloc.info(),
                    fmu: alloc_fmu,
                    bound: vec![("y_ref[1]".into(), -1.2), ("y_ref[2]".into(), 0.0)],
                },
            ],
            stop_time: 31.0,
            steps_per_sample: 1,
        }
    }

    #[test]
    fn the_pair_is_connected_by_name_and_the_target_bound() {
        let xml = ssd(&paper(b"a", b"b")).unwrap();
        for n in ["q[1]", "q[3]", "qd[2]"] {
            assert!(xml.contains(&format!(
                "startElement=\"PlanarArm\" startConnector=\"{n}\" endElement=\"EkfAllocator\""
            )));
        }
        assert!(xml.contains("startElement=\"EkfAllocator\" startConnector=\"tau[3]\""));
        assert!(!xml.contains("<ssd:Connector name=\"y_ref[1]\""));
        assert!(xml.contains("id=\"EkfAllocator::y_ref[1]\"><ecos:real value=\"-1.2\"/>"));
        assert!(xml.contains("<ssv:Parameter name=\"y_ref[1]\"><ssv:Real value=\"-1.2\"/>"));
        assert!(xml.contains("baseStepSize=\"0.001\""));
        let mut quarter = paper(b"a", b"b");
        quarter.steps_per_sample = 4;
        let xml4 = ssd(&quarter).unwrap();
        assert!(xml4.contains("baseStepSize=\"0.00025\"") && xml4.contains("stepSize=\"0.00025\""));
        // the method, an Enumeration, bound by its value as an integer
        assert!(xml.contains("<ssv:Parameter name=\"method\"><ssv:Integer value="));
    }

    #[test]
    fn unbound_inputs_and_bindings_ecos_cannot_apply_are_refused() {
        // The edit of the paper's system, and what the refusal says.
        type Edit = fn(&mut System);
        let cases: [(Edit, &str); 5] = [
            (
                |s| drop(s.components[1].bound.pop()),
                "y_ref[2]: an input neither connected",
            ),
            (
                |s| s.components[0].bound.push(("q0[1]".into(), 0.5)),
                "differs from its start value",
            ),
            (
                |s| s.components[1].bound.push(("q[1]".into(), 0.5)),
                "is connected",
            ),
            (
                |s| s.components[1].bound.push(("nothing".into(), 0.5)),
                "no such variable",
            ),
            (|s| s.components[1].bound[0].1 = f64::NAN, "only finite"),
        ];
        for (edit, wanted) in cases {
            let mut s = paper(b"a", b"b");
            edit(&mut s);
            let e = ssd(&s).unwrap_err();
            assert!(e.contains(wanted), "{wanted}: {e}");
        }
    }

    #[test]
    fn the_archive_holds_the_ssd_and_both_fmus() {
        let zip = archive(&paper(b"alloc", b"arm")).unwrap();
        assert_eq!(
            crate::package::read_stored(&zip, "resources/EkfAllocator.fmu").unwrap(),
            b"alloc"
        );
        assert_eq!(
            crate::package::read_stored(&zip, "resources/PlanarArm.fmu").unwrap(),
            b"arm"
        );
        let xml = crate::package::read_stored(&zip, "SystemStructure.ssd").unwrap();
        assert!(xml.starts_with(b"<?xml"));
    }
}
