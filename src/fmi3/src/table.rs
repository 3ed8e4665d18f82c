//! The FMI 3.0 view of a model's [`ModelInfo`]: the same table, its vectors made arrays.
//!
//! A vector variable of the table, `name[1]` … `name[n]` on consecutive value references with the
//! same causality, variability, initial, type and range, becomes ONE FMI 3.0 array variable
//! `name` with `<Dimension start="n"/>`; its unit is its elements' when they share one, and it
//! has none when they differ (a pose target: metres, then a quaternion), its description then
//! giving each element's. Its value reference is the one of `name[1]`; a get or set
//! of it moves the n values of the model's scalars `first .. first + n`, in order. The other
//! value references of the vector are not FMI 3.0 value references (a call with one is refused).
//! Every other variable is a scalar of the same value reference. FMI 3.0 also needs the
//! independent variable: `time`, on the value reference after the table's largest.

use eka_engine::instance::VrIndex;
use eka_fmi2::{Causality, Enumeration, Initial, Kind, ModelInfo, Variability, Variable};

/// The FMI 3.0 type of a variable, as the fmi3Get/Set families see it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ty {
    Float32,
    Float64,
    Int8,
    UInt8,
    Int16,
    UInt16,
    Int32,
    UInt32,
    Int64,
    UInt64,
    Boolean,
    String,
    Binary,
    Clock,
}

impl Ty {
    pub fn name(self) -> &'static str {
        match self {
            Ty::Float32 => "Float32",
            Ty::Float64 => "Float64",
            Ty::Int8 => "Int8",
            Ty::UInt8 => "UInt8",
            Ty::Int16 => "Int16",
            Ty::UInt16 => "UInt16",
            Ty::Int32 => "Int32",
            Ty::UInt32 => "UInt32",
            Ty::Int64 => "Int64",
            Ty::UInt64 => "UInt64",
            Ty::Boolean => "Boolean",
            Ty::String => "String",
            Ty::Binary => "Binary",
            Ty::Clock => "Clock",
        }
    }
}

/// One FMI 3.0 variable: a scalar, an array over consecutive model scalars, or `time`.
#[derive(Clone, Debug)]
pub struct Var {
    pub name: &'static str,
    /// The FMI 3.0 value reference (= `first`, or the independent variable's own).
    pub vr: u32,
    /// The model's value references `first .. first + len`.
    pub first: u32,
    pub len: u32,
    /// `Some(n)` for an array of `<Dimension start="n"/>`.
    pub dimension: Option<u32>,
    pub description: String,
    /// The elements of the table (one for a scalar), for attributes and start values.
    pub elements: &'static [Variable],
    /// The independent variable `time` (no element of the table).
    pub independent: bool,
    /// The input clock of a clocked form (no element of the table).
    pub clock: bool,
}

impl Var {
    /// The first element: causality, variability, initial, kind are those of every element
    /// (but the unit: [`Var::unit`]).
    pub fn head(&self) -> Option<&'static Variable> {
        self.elements.first()
    }

    /// The unit of a Real: its elements' when they share one, else none.
    pub fn unit(&self) -> Option<&'static str> {
        let unit = |v: &Variable| match v.kind {
            Kind::Real { unit, .. } => unit,
            _ => None,
        };
        let first = unit(self.head()?);
        self.elements
            .iter()
            .all(|e| unit(e) == first)
            .then_some(first)?
    }

    pub fn ty(&self) -> Ty {
        if self.clock {
            return Ty::Clock;
        }
        match self.head().map(|v| v.kind) {
            None | Some(Kind::Real { .. }) => Ty::Float64,
            Some(Kind::Integer {
                enumeration: Some(_),
                ..
            }) => Ty::Int64, // FMI 3.0: an Enumeration is got and set as Int64
            Some(Kind::Integer { .. }) => Ty::Int32,
            Some(Kind::Boolean { .. }) => Ty::Boolean,
        }
    }

    pub fn enumeration(&self) -> Option<&'static Enumeration> {
        match self.head()?.kind {
            Kind::Integer { enumeration, .. } => enumeration,
            _ => None,
        }
    }

    pub fn causality(&self) -> Causality {
        self.head().map_or(Causality::Independent, |v| v.causality)
    }

    pub fn variability(&self) -> Variability {
        self.head()
            .map_or(Variability::Continuous, |v| v.variability)
    }

    pub fn initial(&self) -> Option<Initial> {
        self.head().and_then(|v| v.initial)
    }
}

/// The FMI 3.0 variables of one model and the index from value reference to variable.
#[derive(Debug)]
pub struct Table {
    pub vars: Vec<Var>,
    /// The index into `vars` by FMI 3.0 value reference (a look-up allocates nothing and costs
    /// a load or two).
    by_vr: VrIndex,
    /// The value reference of `time`.
    pub time_vr: u32,
    /// The value reference of the input clock, if the form has one (after `time`'s).
    pub clock_vr: Option<u32>,
}

/// `base` and `k` of a name `base[k]`.
fn element_of(name: &'static str) -> Option<(&'static str, u32)> {
    let inner = name.strip_suffix(']')?;
    let (base, k) = inner.rsplit_once('[')?;
    if base.is_empty() || base.contains('[') {
        return None;
    }
    Some((base, k.parse().ok()?))
}

/// Whether `b` is the same kind of variable as `a` but for its start, description and unit (an
/// array of elements of several units has none: [`Var::unit`]).
fn same_shape(a: &Variable, b: &Variable) -> bool {
    let kind = match (a.kind, b.kind) {
        (
            Kind::Real {
                min: mina,
                max: maxa,
                ..
            },
            Kind::Real {
                min: minb,
                max: maxb,
                ..
            },
        ) => mina == minb && maxa == maxb,
        (
            Kind::Integer {
                min: mina,
                max: maxa,
                enumeration: ea,
                ..
            },
            Kind::Integer {
                min: minb,
                max: maxb,
                enumeration: eb,
                ..
            },
        ) => mina == minb && maxa == maxb && ea.map(|e| e.name) == eb.map(|e| e.name),
        (Kind::Boolean { .. }, Kind::Boolean { .. }) => true,
        _ => false,
    };
    kind && a.causality == b.causality && a.variability == b.variability && a.initial == b.initial
}

/// One description for an array: the elements' descriptions when equal; when they differ only
/// by the element's number, that number written `i`; when they share a beginning up to a comma,
/// that beginning and each element's rest (`pos: [1] u_r, [2] v_r`); else each element's,
/// `[k] …`, joined.
/// The longest common beginning of the elements' descriptions that ends at a ", " of every one.
fn common_prefix<'a>(elements: &[Variable], first: &'a str) -> Option<&'a str> {
    first
        .match_indices(", ")
        .map(|(at, _)| &first[..at])
        .filter(|p| {
            elements
                .iter()
                .all(|e| e.description.starts_with(&format!("{p}, ")))
        })
        .last()
}

fn array_description(elements: &[Variable]) -> String {
    let unit = |v: &Variable| match v.kind {
        Kind::Real { unit, .. } => unit,
        _ => None,
    };
    if elements.iter().any(|e| unit(e) != unit(&elements[0])) {
        // Elements of several units: each named with its own, as the array has none.
        let first = elements[0].description;
        let prefix = common_prefix(elements, first);
        let parts: Vec<String> = (elements.iter().enumerate())
            .map(|(i, e)| {
                let d = prefix.map_or(e.description, |p| &e.description[p.len() + 2..]);
                match unit(e) {
                    Some(u) => format!("[{}] {d} ({u})", i + 1),
                    None => format!("[{}] {d}", i + 1),
                }
            })
            .collect();
        return match prefix {
            Some(p) => format!("{p}: {}", parts.join(", ")),
            None => parts.join("; "),
        };
    }
    let first = elements[0].description;
    if elements.iter().all(|e| e.description == first) {
        return first.to_string();
    }
    let generic: Vec<String> = (elements.iter().enumerate())
        .map(|(i, e)| {
            let k = (i + 1).to_string();
            e.description
                .split(' ')
                .map(|w| {
                    let (core, tail) = w.split_at(w.trim_end_matches([',', ')', ';']).len());
                    if core == k {
                        format!("i{tail}")
                    } else {
                        w.to_string()
                    }
                })
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect();
    if generic.iter().all(|g| *g == generic[0]) && generic[0] != first {
        return format!("{} (i = 1..{})", generic[0], elements.len());
    }
    match common_prefix(elements, first) {
        Some(p) => {
            let rest: Vec<String> = (elements.iter().enumerate())
                .map(|(i, e)| format!("[{}] {}", i + 1, &e.description[p.len() + 2..]))
                .collect();
            format!("{p}: {}", rest.join(", "))
        }
        None => (elements.iter().enumerate())
            .map(|(i, e)| format!("[{}] {}", i + 1, e.description))
            .collect::<Vec<_>>()
            .join("; "),
    }
}

impl Table {
    /// The table of `info`, with an input clock named `clock` (name, description) if given.
    pub fn new(info: &ModelInfo, clock: Option<(&'static str, &'static str)>) -> Table {
        let all = info.variables;
        let mut vars = Vec::new();
        let mut i = 0;
        while i < all.len() {
            let v = &all[i];
            let mut len = 1;
            let base = match element_of(v.name) {
                Some((base, 1)) => {
                    while let Some(w) = all.get(i + len) {
                        let next = element_of(w.name);
                        if next != Some((base, len as u32 + 1))
                            || w.value_reference != v.value_reference + len as u32
                            || !same_shape(v, w)
                        {
                            break;
                        }
                        len += 1;
                    }
                    Some(base)
                }
                _ => None,
            };
            let elements = &all[i..i + len];
            vars.push(Var {
                // The array's name is the beginning of its first element's (no copy).
                name: base.unwrap_or(v.name),
                vr: v.value_reference,
                first: v.value_reference,
                len: len as u32,
                dimension: base.map(|_| len as u32),
                description: if base.is_some() {
                    array_description(elements)
                } else {
                    v.description.to_string()
                },
                elements,
                independent: false,
                clock: false,
            });
            i += len;
        }
        let time_vr = all.iter().map(|v| v.value_reference + 1).max().unwrap_or(0);
        vars.insert(
            0,
            Var {
                name: "time",
                vr: time_vr,
                first: time_vr,
                len: 1,
                dimension: None,
                description: "Simulation time".into(),
                elements: &[],
                independent: true,
                clock: false,
            },
        );
        let clock_vr = clock.map(|(name, description)| {
            vars.push(Var {
                name,
                vr: time_vr + 1,
                first: time_vr + 1,
                len: 1,
                dimension: None,
                description: description.into(),
                elements: &[],
                independent: false,
                clock: true,
            });
            time_vr + 1
        });
        let vrs: Vec<u32> = vars.iter().map(|v| v.vr).collect();
        let by_vr = VrIndex::build(&vrs);
        Table {
            vars,
            by_vr,
            time_vr,
            clock_vr,
        }
    }

    /// The variable of FMI 3.0 value reference `vr`, if any.
    #[inline]
    pub fn get(&self, vr: u32) -> Option<&Var> {
        self.vars.get(self.by_vr.get(vr)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn element_names_parse() {
        assert_eq!(element_of("q[1]"), Some(("q", 1)));
        assert_eq!(element_of("y_ref[12]"), Some(("y_ref", 12)));
        assert_eq!(element_of("q"), None);
        assert_eq!(element_of("q[x]"), None);
        assert_eq!(element_of("[1]"), None);
        assert_eq!(element_of("a[1][2]"), None);
    }

    #[test]
    fn descriptions_of_arrays() {
        let v = |d: &'static str| Variable::real_input("x", 0, d, 0.0, None);
        assert_eq!(
            array_description(&[v("Joint rate 1"), v("Joint rate 2")]),
            "Joint rate i (i = 1..2)"
        );
        assert_eq!(
            array_description(&[
                v("Measured joint angle 1 (relative)"),
                v("Measured joint angle 2 (relative)")
            ]),
            "Measured joint angle i (relative) (i = 1..2)"
        );
        assert_eq!(array_description(&[v("same"), v("same")]), "same");
        assert_eq!(
            array_description(&[v("pos, u_r"), v("pos, v_r")]),
            "pos: [1] u_r, [2] v_r"
        );
        assert_eq!(
            array_description(&[v("a, b, x"), v("a, b, y"), v("a, c")]),
            "a: [1] b, x, [2] b, y, [3] c"
        );
        assert_eq!(array_description(&[v("x"), v("y")]), "[1] x; [2] y");
    }
}
