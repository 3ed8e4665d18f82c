//! What a model file provides: a static table of variables ([`ModelInfo`]) and an implementation
//! of [`Model`] holding only its values and equations. Everything FMI (state machine, argument
//! checks, logging, time, FMU states) is done by the layer, once, for every model.

use eka_engine::instance::Checks;
use std::sync::OnceLock;

/// `causality` of a ScalarVariable (FMI 2.0 §2.2.7).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    CalculatedParameter,
    Input,
    Output,
    Local,
    Independent,
}

/// `variability` of a ScalarVariable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variability {
    Constant,
    Fixed,
    Tunable,
    Discrete,
    Continuous,
}

/// `initial` of a ScalarVariable. `None` in [`Variable::initial`] means "no attribute", which is
/// required for inputs and the independent variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Initial {
    Exact,
    Approx,
    Calculated,
}

/// The type and type-specific attributes of a ScalarVariable. `start` must be `Some` exactly when
/// the spec asks for one (initial exact/approx, or causality input) and `None` otherwise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kind {
    Real {
        start: Option<f64>,
        unit: Option<&'static str>,
        min: Option<f64>,
        max: Option<f64>,
    },
    /// An Integer, or with `enumeration` an `<Enumeration>` of that declared type (FMI 2.0
    /// §2.2.3: get and set through fmi2GetInteger/fmi2SetInteger; `min`/`max` then bound the
    /// items' values).
    Integer {
        start: Option<i32>,
        min: Option<i32>,
        max: Option<i32>,
        enumeration: Option<&'static Enumeration>,
    },
    Boolean {
        start: Option<bool>,
    },
}

/// A `<SimpleType>` of `<TypeDefinitions>` holding an `<Enumeration>`: its name and items.
#[derive(Debug, PartialEq)]
pub struct Enumeration {
    pub name: &'static str,
    pub description: &'static str,
    pub items: &'static [Item],
}

/// One `<Item>` of an [`Enumeration`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Item {
    pub name: &'static str,
    pub value: i32,
    pub description: &'static str,
}

/// The base type of a variable, as the fmi2Get/Set function families see it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BaseType {
    Real,
    Integer,
    Boolean,
    String,
}

impl BaseType {
    pub fn name(self) -> &'static str {
        match self {
            BaseType::Real => "Real",
            BaseType::Integer => "Integer",
            BaseType::Boolean => "Boolean",
            BaseType::String => "String",
        }
    }
}

/// One ScalarVariable. Value references must be unique over the whole table (FMI 2.0 only asks
/// for uniqueness per base type; the layer asks for more so that a wrong-typed call is reported as
/// such rather than silently reaching another variable).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Variable {
    pub name: &'static str,
    pub value_reference: u32,
    pub description: &'static str,
    pub causality: Causality,
    pub variability: Variability,
    pub initial: Option<Initial>,
    pub kind: Kind,
}

impl Variable {
    /// A parameter (`initial="exact"`): the table's settable constants.
    const fn parameter(
        name: &'static str,
        vr: u32,
        desc: &'static str,
        variability: Variability,
        kind: Kind,
    ) -> Self {
        let (c, i) = (Causality::Parameter, Some(Initial::Exact));
        Self::of(name, vr, desc, c, variability, i, kind)
    }

    const fn of(
        name: &'static str,
        value_reference: u32,
        description: &'static str,
        causality: Causality,
        variability: Variability,
        initial: Option<Initial>,
        kind: Kind,
    ) -> Self {
        Variable {
            name,
            value_reference,
            description,
            causality,
            variability,
            initial,
            kind,
        }
    }

    const fn real(start: Option<f64>, unit: Option<&'static str>) -> Kind {
        Kind::Real {
            start,
            unit,
            min: None,
            max: None,
        }
    }

    /// A Real parameter (`initial="exact"`) with its start value.
    pub const fn real_parameter(
        name: &'static str,
        value_reference: u32,
        description: &'static str,
        variability: Variability,
        start: f64,
        unit: Option<&'static str>,
    ) -> Self {
        let kind = Self::real(Some(start), unit);
        Self::parameter(name, value_reference, description, variability, kind)
    }

    /// A continuous Real port: an input (no `initial`) or an output (`initial="calculated"`).
    const fn port(
        name: &'static str,
        vr: u32,
        desc: &'static str,
        c: Causality,
        i: Option<Initial>,
        kind: Kind,
    ) -> Self {
        Self::of(name, vr, desc, c, Variability::Continuous, i, kind)
    }

    /// A continuous Real input with its start value.
    pub const fn real_input(
        name: &'static str,
        value_reference: u32,
        description: &'static str,
        start: f64,
        unit: Option<&'static str>,
    ) -> Self {
        let kind = Self::real(Some(start), unit);
        Self::port(
            name,
            value_reference,
            description,
            Causality::Input,
            None,
            kind,
        )
    }

    /// A continuous Real output computed by the model (`initial="calculated"`, no start).
    pub const fn real_output(
        name: &'static str,
        value_reference: u32,
        description: &'static str,
        unit: Option<&'static str>,
    ) -> Self {
        let (kind, initial) = (Self::real(None, unit), Some(Initial::Calculated));
        Self::port(
            name,
            value_reference,
            description,
            Causality::Output,
            initial,
            kind,
        )
    }

    /// An Integer parameter (`initial="exact"`) with its start value and an inclusive range.
    pub const fn integer_parameter(
        name: &'static str,
        value_reference: u32,
        description: &'static str,
        variability: Variability,
        start: i32,
        min: Option<i32>,
        max: Option<i32>,
    ) -> Self {
        let kind = Kind::Integer {
            start: Some(start),
            min,
            max,
            enumeration: None,
        };
        Self::parameter(name, value_reference, description, variability, kind)
    }

    /// An Enumeration parameter (`initial="exact"`) of type `e`, its range the items' values.
    pub fn enumeration_parameter(
        name: &'static str,
        value_reference: u32,
        description: &'static str,
        variability: Variability,
        start: i32,
        e: &'static Enumeration,
    ) -> Self {
        let kind = Kind::Integer {
            start: Some(start),
            min: e.items.iter().map(|i| i.value).min(),
            max: e.items.iter().map(|i| i.value).max(),
            enumeration: Some(e),
        };
        Self::parameter(name, value_reference, description, variability, kind)
    }

    /// A Boolean parameter (`initial="exact"`) with its start value.
    pub const fn boolean_parameter(
        name: &'static str,
        value_reference: u32,
        description: &'static str,
        variability: Variability,
        start: bool,
    ) -> Self {
        let kind = Kind::Boolean { start: Some(start) };
        Self::parameter(name, value_reference, description, variability, kind)
    }

    /// The same variable with a Real range `[min, max]` (checked by fmi2SetReal). For non-Real
    /// variables this is a no-op that [`validate_info`] reports.
    pub const fn with_real_range(mut self, min: Option<f64>, max: Option<f64>) -> Self {
        if let Kind::Real { start, unit, .. } = self.kind {
            self.kind = Kind::Real {
                start,
                unit,
                min,
                max,
            };
        }
        self
    }

    pub fn base_type(&self) -> BaseType {
        match self.kind {
            Kind::Real { .. } => BaseType::Real,
            Kind::Integer { .. } => BaseType::Integer,
            Kind::Boolean { .. } => BaseType::Boolean,
        }
    }

    fn has_start(&self) -> bool {
        match self.kind {
            Kind::Real { start, .. } => start.is_some(),
            Kind::Integer { start, .. } => start.is_some(),
            Kind::Boolean { start } => start.is_some(),
        }
    }
}

/// A `<Unit>` of UnitDefinitions with its SI base-unit exponents (`kg m s A K mol cd rad`),
/// `factor` and `offset`. Every unit a variable names must be declared.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Unit {
    pub name: &'static str,
    /// Exponents of kg, m, s, A, K, mol, cd, rad.
    pub exponents: [i32; 8],
    pub factor: f64,
    pub offset: f64,
}

impl Unit {
    /// A unit `factor * kg^e0 m^e1 s^e2 A^e3 K^e4 mol^e5 cd^e6 rad^e7`.
    pub const fn new(name: &'static str, exponents: [i32; 8]) -> Self {
        Unit {
            name,
            exponents,
            factor: 1.0,
            offset: 0.0,
        }
    }
}

/// `<DefaultExperiment>`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DefaultExperiment {
    pub start_time: f64,
    pub stop_time: f64,
    pub step_size: f64,
}

/// The static description of one model: everything modelDescription.xml says, and everything the
/// layer checks calls against. Variables appear in the XML in table order, so a variable's
/// ModelStructure index is its position in `variables` plus one.
#[derive(Debug)]
pub struct ModelInfo {
    /// `modelIdentifier`: the FMU's file name and the shared library's name inside it.
    pub model_identifier: &'static str,
    pub model_name: &'static str,
    pub description: &'static str,
    pub units: &'static [Unit],
    pub default_experiment: DefaultExperiment,
    pub variables: &'static [Variable],
    /// Whether an output can change when an input is set without a step (direct feedthrough).
    /// `false` for a slave that computes its outputs in fmi2DoStep only: the XML then declares
    /// `dependencies=""` on every output, so masters see no algebraic loop through it.
    pub direct_feedthrough: bool,
}

impl ModelInfo {
    /// The variable with this value reference, if any.
    pub fn variable(&self, vr: u32) -> Option<&'static Variable> {
        self.variables.iter().find(|v| v.value_reference == vr)
    }

    /// The enumeration types the variables use, each once, in the order of first use (the
    /// `<TypeDefinitions>` of the XML).
    pub fn enumerations(&self) -> Vec<&'static Enumeration> {
        let mut out: Vec<&'static Enumeration> = Vec::new();
        for v in self.variables {
            if let Kind::Integer {
                enumeration: Some(e),
                ..
            } = v.kind
                && !out.iter().any(|f| std::ptr::eq(*f, e))
            {
                out.push(e);
            }
        }
        out
    }
}

/// Consecutive value references `first .. first + len`: a vector variable `name[1..len]` (or any
/// block of scalars), held by a model in one slice.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Span {
    pub first: u32,
    pub len: u32,
}

impl Span {
    /// The position of `vr` in the span, if it is one of its value references.
    #[inline]
    pub fn index(self, vr: u32) -> Option<usize> {
        vr.checked_sub(self.first)
            .filter(|i| *i < self.len)
            .map(|i| i as usize)
    }

    /// The span's positions as a range, e.g. into the model's values.
    #[inline]
    pub fn range(self) -> std::ops::Range<usize> {
        self.first as usize..(self.first + self.len) as usize
    }

    /// The value reference of element `i` (0-based; the variable's name says `[i + 1]`).
    pub fn vr(self, i: usize) -> u32 {
        assert!(
            i < self.len as usize,
            "element {i} of a span of {}",
            self.len
        );
        self.first + i as u32
    }
}

/// Hands out consecutive spans from value reference 0: a model's layout, computed the same way
/// its [`TableBuilder`] table is declared.
#[derive(Default)]
pub struct SpanCursor(u32);

impl SpanCursor {
    pub fn new() -> Self {
        Self::default()
    }

    /// The next `len` value references.
    pub fn take(&mut self, len: usize) -> Span {
        let s = Span {
            first: self.0,
            len: len as u32,
        };
        self.0 += len as u32;
        s
    }
}

/// Builds a variable table for a model whose size is known only when it is built (an n-link
/// arm): value references are given in declaration order, from 0, and a vector variable
/// `name[1..n]` takes n consecutive ones. Names and descriptions are made once and live as long
/// as the process (the table of [`ModelEntry::built`] does too).
#[derive(Default)]
pub struct TableBuilder {
    variables: Vec<Variable>,
}

/// A string made once for a table that lives as long as the process.
fn leak(s: String) -> &'static str {
    Box::leak(s.into_boxed_str())
}

impl TableBuilder {
    pub fn new() -> Self {
        Self::default()
    }

    /// The value reference the next variable gets.
    pub fn next_vr(&self) -> u32 {
        self.variables.len() as u32
    }

    /// Adds `v` (its `value_reference` is replaced by the next one); returns its span of 1.
    pub fn scalar(&mut self, mut v: Variable) -> Span {
        let first = self.next_vr();
        v.value_reference = first;
        self.variables.push(v);
        Span { first, len: 1 }
    }

    /// Adds `name[1]` … `name[n]`, each a copy of `v` with the description `describe(i)` (i from
    /// 1), on n consecutive value references; returns their span.
    pub fn vector(
        &mut self,
        name: &str,
        n: usize,
        v: Variable,
        describe: impl Fn(usize) -> String,
    ) -> Span {
        let first = self.next_vr();
        for i in 1..=n {
            let mut e = v;
            e.name = leak(format!("{name}[{i}]"));
            e.description = leak(describe(i));
            e.value_reference = self.next_vr();
            self.variables.push(e);
        }
        Span {
            first,
            len: n as u32,
        }
    }

    /// The variables, in declaration order.
    pub fn finish(self) -> &'static [Variable] {
        Box::leak(self.variables.into_boxed_slice())
    }
}

/// Warnings a model reports from a step or from initialization: the call then returns
/// fmi2Warning and each text is logged under `logStatusWarning`.
#[derive(Debug, Default)]
pub struct Warnings(pub Vec<String>);

impl Warnings {
    pub fn warn(&mut self, message: impl Into<String>) {
        self.0.push(message.into());
    }
}

/// Cloning into a box, implemented for every `Model + Clone`: a model only derives `Clone`.
pub trait CloneModel {
    fn clone_box(&self) -> Box<dyn Model>;
}

impl<T: Model + Clone> CloneModel for T {
    fn clone_box(&self) -> Box<dyn Model> {
        Box::new(self.clone())
    }
}

/// The Reals of `vrs` (checked value references of the model's Reals) into `values` (as many):
/// read in place from [`Model::reals`], else by [`Model::get_reals`].
#[inline(always)]
pub fn read_reals(m: &dyn Model, vrs: &[u32], values: &mut [f64]) {
    match m.reals() {
        Some(reals) => {
            for (v, &vr) in values.iter_mut().zip(vrs) {
                *v = reals[vr as usize];
            }
        }
        None => m.get_reals(vrs, values),
    }
}

/// The Reals of `vrs` (checked, as [`read_reals`]) set to `values` (as many), in order: written
/// in place into [`Model::reals_mut`], else by [`Model::set_reals`], whose first error this is.
#[inline(always)]
pub fn write_reals(m: &mut dyn Model, vrs: &[u32], values: &[f64]) -> Result<(), (usize, String)> {
    match m.reals_mut() {
        Some(reals) => {
            for (&vr, &x) in vrs.iter().zip(values) {
                reals[vr as usize] = x;
            }
            Ok(())
        }
        None => m.set_reals(vrs, values),
    }
}

/// A model's values and equations. The layer calls these only with value references of the
/// model's table, of the right base type, in a state where the call is legal, with finite values
/// inside the table's min/max: a model checks only what the table cannot say (e.g. relations
/// between parameters, in `exit_initialization`).
///
/// An `Err(text)` makes the FMI function return fmi2Error with the text logged; a panic is caught
/// and reported the same way, but is a bug.
///
/// The values a model holds right after construction are the start values of the table
/// (fmi2Reset replaces the model by a freshly constructed one).
pub trait Model: CloneModel + Send + 'static {
    fn get_real(&self, vr: u32) -> f64;
    fn set_real(&mut self, vr: u32, value: f64) -> Result<(), String>;
    /// The model's Reals as one array indexed by value reference, where getting and setting a
    /// Real is reading and writing its element and nothing else: both standards' getters and
    /// setters then read and write it in place, with no call a value ([`read_reals`],
    /// [`write_reals`]). None (the default): they call [`Model::get_reals`] and
    /// [`Model::set_reals`].
    fn reals(&self) -> Option<&[f64]> {
        None
    }
    /// [`Model::reals`], to write: Some exactly when it is.
    fn reals_mut(&mut self) -> Option<&mut [f64]> {
        None
    }
    /// [`Model::get_real`] of each of `vrs` into `values` (as many): what fmi2GetReal calls, in
    /// one call rather than one per value, for a model without [`Model::reals`].
    fn get_reals(&self, vrs: &[u32], values: &mut [f64]) {
        for (v, &vr) in values.iter_mut().zip(vrs) {
            *v = self.get_real(vr);
        }
    }
    /// [`Model::set_real`] of each of `vrs` to `values` (as many), in order: what fmi2SetReal
    /// calls, once checked, for a model without [`Model::reals_mut`]. The first error, with the
    /// position of its value reference.
    fn set_reals(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), (usize, String)> {
        for (i, (&vr, &x)) in vrs.iter().zip(values).enumerate() {
            self.set_real(vr, x).map_err(|e| (i, e))?;
        }
        Ok(())
    }
    fn get_integer(&self, vr: u32) -> i32 {
        panic!("model has no Integer variable {vr} (get_integer not implemented)")
    }
    fn set_integer(&mut self, vr: u32, value: i32) -> Result<(), String> {
        let _ = value;
        panic!("model has no Integer variable {vr} (set_integer not implemented)")
    }
    fn get_boolean(&self, vr: u32) -> bool {
        panic!("model has no Boolean variable {vr} (get_boolean not implemented)")
    }
    fn set_boolean(&mut self, vr: u32, value: bool) -> Result<(), String> {
        let _ = value;
        panic!("model has no Boolean variable {vr} (set_boolean not implemented)")
    }

    /// fmi2EnterInitializationMode, after the layer's own checks.
    fn enter_initialization(&mut self) -> Result<(), String> {
        Ok(())
    }
    /// fmi2ExitInitializationMode: validate the parameters together and build the internals.
    /// `start_time` is the one of fmi2SetupExperiment (0 if it was not called).
    fn exit_initialization(
        &mut self,
        start_time: f64,
        warnings: &mut Warnings,
    ) -> Result<(), String>;
    /// fmi2DoStep: advance from `t` to `t + h` (`h > 0`, finite, `t` the current communication
    /// point, checked by the layer), using the inputs set before the call.
    fn do_step(&mut self, t: f64, h: f64, warnings: &mut Warnings) -> Result<(), String>;

    /// Append everything needed to rebuild this model (parameters, inputs, outputs, internal
    /// state) to `out`. The layer wraps it in a versioned, checksummed envelope; see
    /// [`crate::state::ByteWriter`] for helpers.
    fn save_state(&self, out: &mut Vec<u8>);
    /// Rebuild from bytes written by `save_state` of the same model (the envelope was checked).
    /// Must reject anything inconsistent with `Err`, leaving `self` unchanged or valid.
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String>;
    /// Whether a state restored from bytes is consistent with the FMU state's time `time`: a
    /// model with a schedule of its own (a sample grid) checks that it is not ahead of or behind
    /// the time it will step from. The default: nothing to check.
    fn check_time(&self, time: f64) -> Result<(), String> {
        let _ = time;
        Ok(())
    }
}

/// A model as the registry holds it: its table and its constructor.
///
/// The table is either a `static` ([`ModelEntry::new`]) or built once, on first use, by a
/// function ([`ModelEntry::built`]): a model generic over its size (an n-link arm) declares its
/// variables for its n there. Either way [`ModelEntry::info`] is `&'static` and costs one load.
/// A model read from its FMU's resources at instantiation ([`ModelEntry::loaded`]: a robot of a
/// generic library) has its table, its GUID and a constructor that owns what it was read from.
pub struct ModelEntry {
    source: InfoSource,
    info: OnceLock<&'static ModelInfo>,
    create: Create,
    salt: Option<String>,
    guid: OnceLock<String>,
}

enum InfoSource {
    Static(&'static ModelInfo),
    Built(fn() -> ModelInfo),
}

/// The constructor of an entry: a function, or a closure over what the model was loaded from.
type Constructor = Box<dyn Fn() -> Box<dyn Model> + Send + Sync>;

enum Create {
    Fn(fn() -> Box<dyn Model>),
    Closure(Constructor),
}

impl ModelEntry {
    pub const fn new(info: &'static ModelInfo, create: fn() -> Box<dyn Model>) -> Self {
        ModelEntry {
            source: InfoSource::Static(info),
            info: OnceLock::new(),
            create: Create::Fn(create),
            salt: None,
            guid: OnceLock::new(),
        }
    }

    /// An entry whose table `build` makes on first use (once per process; the table then lives
    /// as long as the process, as a static one does).
    pub const fn built(build: fn() -> ModelInfo, create: fn() -> Box<dyn Model>) -> Self {
        ModelEntry {
            source: InfoSource::Built(build),
            info: OnceLock::new(),
            create: Create::Fn(create),
            salt: None,
            guid: OnceLock::new(),
        }
    }

    /// An entry of a model read at run time (a generic library's, from its FMU's resources):
    /// its table, the text of everything else it was read from (`salt`: the GUID and the FMI
    /// 3.0 instantiationToken hash it after the model description, so that a change of any of
    /// it changes them), and a constructor owning that data.
    pub fn loaded(
        info: &'static ModelInfo,
        salt: String,
        create: impl Fn() -> Box<dyn Model> + Send + Sync + 'static,
    ) -> Self {
        ModelEntry {
            source: InfoSource::Static(info),
            info: OnceLock::new(),
            create: Create::Closure(Box::new(create)),
            salt: Some(salt),
            guid: OnceLock::new(),
        }
    }

    /// What the identifiers of a [`ModelEntry::loaded`] entry hash besides its table.
    pub fn salt(&self) -> Option<&str> {
        self.salt.as_deref()
    }

    /// The model's table.
    pub fn info(&self) -> &'static ModelInfo {
        match self.source {
            InfoSource::Static(info) => info,
            InfoSource::Built(build) => self.info.get_or_init(|| Box::leak(Box::new(build()))),
        }
    }

    /// The GUID, derived from the table and the salt (see [`crate::xml::salted_guid`]);
    /// computed once.
    pub fn guid(&self) -> &str {
        self.guid
            .get_or_init(|| crate::xml::salted_guid(self.info(), self.salt()))
    }

    /// A new model in its start state.
    pub fn create(&self) -> Box<dyn Model> {
        match &self.create {
            Create::Fn(f) => f(),
            Create::Closure(f) => f(),
        }
    }
}

/// When a Co-Simulation FMU's variable may be set: the table of fmi2SetXXX per state (FMI 2.0
/// §2.2.7), which FMI 3.0's fmi3Set{VariableType} repeats for Co-Simulation (Event Mode as Step
/// Mode); in any other state, never.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SetWhen {
    Instantiated,
    Initialization,
    Stepping,
    Never,
}

impl SetWhen {
    /// Whether `v` may be set then.
    #[inline]
    pub fn allows(self, v: &Variable) -> bool {
        match self {
            SetWhen::Instantiated => {
                v.variability != Variability::Constant
                    && (matches!(v.initial, Some(Initial::Exact | Initial::Approx))
                        || v.causality == Causality::Input)
            }
            SetWhen::Initialization => {
                v.variability != Variability::Constant
                    && (v.initial == Some(Initial::Exact) || v.causality == Causality::Input)
            }
            SetWhen::Stepping => {
                v.causality == Causality::Input
                    || (v.causality == Causality::Parameter
                        && v.variability == Variability::Tunable)
            }
            SetWhen::Never => false,
        }
    }

    /// What may be set then, for the refusal's message.
    pub fn rule(self) -> &'static str {
        match self {
            SetWhen::Instantiated => "variables with initial exact/approx and inputs",
            SetWhen::Initialization => "variables with initial exact and inputs",
            _ => "inputs and tunable parameters",
        }
    }
}

/// [`validate_info`] as an instantiation refuses a table: "the variable table of X is invalid:
/// …".
pub fn check_table(info: &ModelInfo) -> Result<(), String> {
    validate_info(info).map_err(|problems| {
        format!(
            "the variable table of {} is invalid: {}",
            info.model_identifier,
            problems.join("; ")
        )
    })
}

/// Every rule of the spec on a table that the XML generator and the layer rely on: unique names
/// and value references, legal causality/variability/initial combinations, start values present
/// exactly when required, finite numbers, ranges containing the start, declared units.
pub fn validate_info(info: &ModelInfo) -> Result<(), Vec<String>> {
    use Causality as C;
    use Initial as I;
    use Variability as V;
    let mut problems = Vec::new();
    let ident_ok = !info.model_identifier.is_empty()
        && info
            .model_identifier
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_')
        && !info
            .model_identifier
            .starts_with(|c: char| c.is_ascii_digit());
    if !ident_ok {
        problems.push(format!(
            "modelIdentifier \"{}\" is not a C identifier",
            info.model_identifier
        ));
    }
    for (i, v) in info.variables.iter().enumerate() {
        let at = format!("variable \"{}\" (vr {})", v.name, v.value_reference);
        if v.name.is_empty() || v.name.chars().any(|c| c.is_control()) {
            problems.push(format!("{at}: empty name or control character"));
        }
        for w in &info.variables[..i] {
            if w.name == v.name {
                problems.push(format!("{at}: name not unique"));
            }
            if w.value_reference == v.value_reference {
                problems.push(format!("{at}: value reference also used by \"{}\"", w.name));
            }
        }
        let legal = matches!(
            (v.causality, v.variability, v.initial),
            (C::Parameter, V::Fixed | V::Tunable, Some(I::Exact))
                | (
                    C::CalculatedParameter,
                    V::Fixed | V::Tunable,
                    Some(I::Calculated | I::Approx)
                )
                | (C::Input, V::Discrete | V::Continuous, None)
                | (C::Output, V::Constant, Some(I::Exact))
                | (C::Output, V::Discrete | V::Continuous, Some(_))
                | (C::Local, V::Constant, Some(I::Exact))
                | (
                    C::Local,
                    V::Fixed | V::Tunable,
                    Some(I::Calculated | I::Approx)
                )
                | (C::Local, V::Discrete | V::Continuous, Some(_))
                | (C::Independent, V::Continuous, None)
        );
        if !legal {
            problems.push(format!(
                "{at}: causality {:?}, variability {:?}, initial {:?} is not a legal combination",
                v.causality, v.variability, v.initial
            ));
        }
        let needs_start =
            matches!(v.initial, Some(I::Exact | I::Approx)) || v.causality == C::Input;
        if needs_start != v.has_start() {
            problems.push(format!(
                "{at}: start value {} (initial {:?}, causality {:?})",
                if needs_start {
                    "required"
                } else {
                    "not allowed"
                },
                v.initial,
                v.causality
            ));
        }
        if v.variability == V::Continuous && v.base_type() != BaseType::Real {
            problems.push(format!("{at}: only Real variables may be continuous"));
        }
        match v.kind {
            Kind::Real {
                start,
                unit,
                min,
                max,
            } => {
                for (what, x) in [("start", start), ("min", min), ("max", max)] {
                    if x.is_some_and(|x| !x.is_finite()) {
                        problems.push(format!("{at}: {what} is not finite"));
                    }
                }
                range_problems(&at, start, min, max, &mut problems);
                if let Some(u) = unit
                    && !info.units.iter().any(|d| d.name == u)
                {
                    problems.push(format!("{at}: unit \"{u}\" not in the model's units"));
                }
            }
            Kind::Integer {
                start,
                min,
                max,
                enumeration,
            } => {
                range_problems(&at, start, min, max, &mut problems);
                if let (Some(e), Some(s)) = (enumeration, start)
                    && !e.items.iter().any(|i| i.value == s)
                {
                    problems.push(format!("{at}: start {s} is no item of {}", e.name));
                }
            }
            Kind::Boolean { .. } => {}
        }
    }
    let enums = info.enumerations();
    for (i, e) in enums.iter().enumerate() {
        if enums[..i].iter().any(|f| f.name == e.name) {
            problems.push(format!("two different enumerations are named {}", e.name));
        }
        if e.items.is_empty() {
            problems.push(format!("enumeration {} has no item", e.name));
        }
        for (j, it) in e.items.iter().enumerate() {
            if e.items[..j]
                .iter()
                .any(|o| o.name == it.name || o.value == it.value)
            {
                problems.push(format!(
                    "enumeration {}: item {} repeats a name or value",
                    e.name, it.name
                ));
            }
        }
    }
    for (i, u) in info.units.iter().enumerate() {
        if info.units[..i].iter().any(|w| w.name == u.name) {
            problems.push(format!("unit \"{}\" declared twice", u.name));
        }
        if !u.factor.is_finite() || u.factor == 0.0 || !u.offset.is_finite() {
            problems.push(format!("unit \"{}\": bad factor or offset", u.name));
        }
    }
    let e = info.default_experiment;
    if !(e.start_time.is_finite()
        && e.stop_time.is_finite()
        && e.step_size.is_finite()
        && e.step_size > 0.0
        && e.stop_time > e.start_time)
    {
        problems.push("DefaultExperiment: needs finite start < stop and step > 0".into());
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(problems)
    }
}

/// The range rules shared by Real and Integer variables: min ≤ max, and start inside them.
fn range_problems<T: PartialOrd + Copy>(
    at: &str,
    start: Option<T>,
    min: Option<T>,
    max: Option<T>,
    problems: &mut Vec<String>,
) {
    if let (Some(lo), Some(hi)) = (min, max)
        && lo > hi
    {
        problems.push(format!("{at}: min > max"));
    }
    if let Some(s) = start
        && (min.is_some_and(|lo| s < lo) || max.is_some_and(|hi| s > hi))
    {
        problems.push(format!("{at}: start outside [min, max]"));
    }
}

/// `x` against an optional inclusive range: the refusal's text when `x` is outside it, its
/// numbers in their shortest form that reads back (`2.2250738585072014e-308`, not 300 digits).
/// The one range check of fmi2Set*/fmi3Set* and of a restored state.
pub fn outside_range<T: PartialOrd + std::fmt::Debug>(
    x: T,
    min: Option<T>,
    max: Option<T>,
) -> Option<String> {
    let out = min.as_ref().is_some_and(|lo| x < *lo) || max.as_ref().is_some_and(|hi| x > *hi);
    out.then(|| {
        let lo = min.map_or("-inf".to_string(), |m| format!("{m:?}"));
        let hi = max.map_or("inf".to_string(), |m| format!("{m:?}"));
        format!("{x:?} is outside [{lo}, {hi}]")
    })
}

impl Variable {
    /// The setters' check of a Real value of this variable, in both standards: finite and
    /// within its range.
    pub fn check_real(&self, x: f64) -> Result<(), String> {
        if !x.is_finite() {
            return Err(format!("value {x} is not finite"));
        }
        match self.kind {
            Kind::Real { min, max, .. } => check_range(x, min, max),
            _ => Ok(()),
        }
    }

    /// The setters' check of an Integer value of this variable: within its range.
    pub fn check_integer(&self, x: i32) -> Result<(), String> {
        match self.kind {
            Kind::Integer { min, max, .. } => check_range(x, min, max),
            _ => Ok(()),
        }
    }
}

impl Variable {
    /// The fast path's [`Checks`] of this variable as one of type `base` holding the model's
    /// scalars `scalars` (first, len):
    /// settable in the states whose bits `when` pairs with a [`SetWhen`] that allows it, in the
    /// range of a Real or an Integer.
    pub fn checks<B>(&self, base: B, scalars: (u32, u32), when: &[(u32, SetWhen)]) -> Checks<B> {
        let settable = (when.iter().filter(|(_, w)| w.allows(self))).fold(0, |m, (bit, _)| m | bit);
        let (lo, hi) = match self.kind {
            Kind::Real { min, max, .. } => (min, max),
            Kind::Integer { min, max, .. } => (min.map(f64::from), max.map(f64::from)),
            Kind::Boolean { .. } => (None, None),
        };
        Checks::new(base, settable, (lo, hi), scalars)
    }
}

/// [`outside_range`] as the setters' check: the refusal's message, `value … is outside […]`.
pub fn check_range<T: PartialOrd + std::fmt::Debug>(
    x: T,
    min: Option<T>,
    max: Option<T>,
) -> Result<(), String> {
    match outside_range(x, min, max) {
        Some(why) => Err(format!("value {why}")),
        None => Ok(()),
    }
}
