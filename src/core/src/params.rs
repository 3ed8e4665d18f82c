//! The tuning values of the allocation loop, each declared once: its name, unit, default, rule
//! and description. From these tables come the core's defaults ([`ControllerConfig::default`])
//! and validation ([`validate`]), and the FMU layer's parameters (their value references, start
//! values, get and set). A new tuning value is one entry here plus its use.
//!
//! Names are the core's: the ones the paper's symbols get in error messages and in the FMU
//! (`Ts`, `Q[2]`, `R_sat`). A vector value (one entry per EKF block) is one entry of length 3;
//! element i is named `name[i]` (from 1).

use crate::alloc::{AllocConfig, EkfTuning, Method, NullSpaceMode, WSaturation};
use crate::control::ControllerConfig;

/// What a Real tuning value must satisfy (besides being finite).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rule {
    /// > 0 (it divides, or a zero makes no sense).
    Positive,
    /// ≥ 0.
    NonNegative,
    /// In (0, 1]: a diagonal of the reference model F, invertible and not expanding (eq. 20).
    UnitInterval,
}

impl Rule {
    pub fn holds(self, v: f64) -> bool {
        v.is_finite()
            && match self {
                Rule::Positive => v > 0.0,
                Rule::NonNegative => v >= 0.0,
                Rule::UnitInterval => v > 0.0 && v <= 1.0,
            }
    }

    /// The rule as the error message states it.
    pub fn text(self) -> &'static str {
        match self {
            Rule::Positive => "must be finite and > 0",
            Rule::NonNegative => "must be finite and >= 0",
            Rule::UnitInterval => "must be in (0, 1] (F invertible and not expanding)",
        }
    }

    /// The smallest value allowed, for a host that can state a range (FMI `min`, inclusive:
    /// for "> 0" the smallest positive normal double).
    pub fn min(self) -> f64 {
        match self {
            Rule::Positive | Rule::UnitInterval => f64::MIN_POSITIVE,
            Rule::NonNegative => 0.0,
        }
    }

    /// The largest value allowed, if bounded.
    pub fn max(self) -> Option<f64> {
        match self {
            Rule::UnitInterval => Some(1.0),
            _ => None,
        }
    }
}

/// The names of the EKF's three state blocks (Δq, Δ²q, Δy), for the elements of a per-block
/// value.
pub const BLOCKS: [&str; 3] = ["dq", "dq^2", "dy"];

/// One Real tuning value (a scalar, or one value per EKF block).
pub struct RealParam {
    pub name: &'static str,
    /// The unit, as the FMU's UnitDefinitions name it; `None` for a dimensionless value.
    pub unit: Option<&'static str>,
    pub default: &'static [f64],
    pub rule: Rule,
    pub description: &'static str,
    /// Whether it belongs to the allocator ([`AllocConfig`]) rather than to the loop around it.
    pub allocator: bool,
    pub get: fn(&ControllerConfig) -> &[f64],
    pub get_mut: fn(&mut ControllerConfig) -> &mut [f64],
}

impl RealParam {
    /// The number of values: 1, or 3 for a value per EKF block.
    pub fn len(&self) -> usize {
        self.default.len()
    }

    pub fn is_empty(&self) -> bool {
        self.default.is_empty()
    }

    /// The name of element `i` (from 0): `name` for a scalar, `name[i + 1]` for a vector.
    pub fn element_name(&self, i: usize) -> String {
        if self.len() == 1 {
            self.name.to_string()
        } else {
            format!("{}[{}]", self.name, i + 1)
        }
    }

    /// The description of element `i` (from 0): a per-block value names its block.
    pub fn element_description(&self, i: usize) -> String {
        if self.len() == 1 {
            self.description.to_string()
        } else {
            format!("{}, {} block", self.description, BLOCKS[i])
        }
    }
}

/// One item of an enumerated tuning value: its code (stable: the FMU's and the C API's value),
/// a short name and a description.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnumItem {
    pub value: i32,
    pub name: &'static str,
    pub description: &'static str,
}

/// One enumerated tuning value.
pub struct EnumParam {
    pub name: &'static str,
    /// The name of its type (the FMU's `<SimpleType>`).
    pub type_name: &'static str,
    pub description: &'static str,
    pub items: &'static [EnumItem],
    pub default: i32,
    pub get: fn(&ControllerConfig) -> i32,
    /// Sets the value; `false` (nothing changed) when `v` is no item's code.
    pub set: fn(&mut ControllerConfig, i32) -> bool,
}

/// One Boolean tuning value.
pub struct BoolParam {
    pub name: &'static str,
    pub description: &'static str,
    pub default: bool,
    pub get: fn(&ControllerConfig) -> bool,
    pub set: fn(&mut ControllerConfig, bool),
}

macro_rules! real {
    ($name:literal, $unit:expr, $rule:ident, $default:expr, $alloc:literal, $desc:literal,
     |$c:ident| $($path:tt)+) => {
        RealParam {
            name: $name,
            unit: $unit,
            default: &$default,
            rule: Rule::$rule,
            description: $desc,
            allocator: $alloc,
            get: |$c| AsSlice::as_slice(&$($path)+),
            get_mut: |$c| AsSlice::as_mut_slice(&mut $($path)+),
        }
    };
}

/// A scalar or an array field seen as a slice.
trait AsSlice {
    fn as_slice(&self) -> &[f64];
    fn as_mut_slice(&mut self) -> &mut [f64];
}

impl AsSlice for f64 {
    fn as_slice(&self) -> &[f64] {
        std::slice::from_ref(self)
    }
    fn as_mut_slice(&mut self) -> &mut [f64] {
        std::slice::from_mut(self)
    }
}

impl<const N: usize> AsSlice for [f64; N] {
    fn as_slice(&self) -> &[f64] {
        self
    }
    fn as_mut_slice(&mut self) -> &mut [f64] {
        self
    }
}

/// The Real tuning values, in the order the FMU declares them. The defaults are the working
/// ones (docs/paper-notes.md says where they differ from the paper's §IV-A, and why).
pub static REAL: &[RealParam] = &[
    real!(
        "Ts",
        Some("s"),
        Positive,
        [1.0e-3],
        true,
        "Sampling period of the allocator",
        |c| c.alloc.ts
    ),
    real!(
        "Kw",
        Some("N.m.s/rad"),
        Positive,
        [3.0],
        false,
        "Velocity-loop gain of u = Kw (dq/Ts - qd), every joint",
        |c| c.kw
    ),
    real!(
        "qd_sat",
        Some("rad/s"),
        Positive,
        [10.0],
        true,
        "Largest joint rate: |dq_i| <= qd_sat Ts",
        |c| c.alloc.qd_sat
    ),
    real!(
        "w_sat",
        Some("m"),
        Positive,
        [0.0075],
        true,
        "Bound on w = sat(y_ref - y) and w_max of eq. (23) (paper: 0.015 m; see docs/paper-notes.md)",
        |c| c.alloc.w_sat
    ),
    real!(
        "Q",
        None,
        NonNegative,
        [4.0e-6; 3],
        true,
        "EKF process noise",
        |c| c.alloc.ekf.q
    ),
    real!(
        "P0",
        None,
        Positive,
        [5.0e-5],
        true,
        "EKF initial covariance P0 = P0 I",
        |c| c.alloc.ekf.p0
    ),
    real!(
        "R_model",
        None,
        Positive,
        [1.0e-5],
        true,
        "EKF measurement noise of the Taylor model, m1 of eq. (21)",
        |c| c.alloc.ekf.r_model
    ),
    real!(
        "R_square",
        None,
        Positive,
        [1.0e-5],
        true,
        "EKF measurement noise of dq^2 = dq*dq, m2 of eq. (21)",
        |c| c.alloc.ekf.r_square
    ),
    real!(
        "R_sat",
        None,
        Positive,
        [3.0e-4],
        true,
        "EKF measurement noise of the saturation term k, m3 of eq. (21) (paper: 1.23e-5)",
        |c| c.alloc.ekf.r_sat
    ),
    real!(
        "F",
        None,
        UnitInterval,
        [2.0 / 3.0, 4.0 / 9.0, 0.5],
        true,
        "Reference model F (eq. 20)",
        |c| c.alloc.ekf.f
    ),
    real!(
        "k_scale",
        None,
        NonNegative,
        [1.0],
        true,
        "Factor on k1 of eq. (23)",
        |c| c.alloc.ekf.k_scale
    ),
    real!(
        "dls_lambda",
        Some("m"),
        Positive,
        [0.05],
        true,
        "Damping of the fixed DLS",
        |c| c.alloc.dls_lambda
    ),
    real!(
        "dls_lambda_max",
        Some("m"),
        Positive,
        [0.1],
        true,
        "Largest damping of the adaptive DLS",
        |c| c.alloc.dls_lambda_max
    ),
    real!(
        "dls_sigma_eps",
        Some("m"),
        Positive,
        [0.1],
        true,
        "Adaptive DLS: damping starts below this singular value",
        |c| c.alloc.dls_sigma_eps
    ),
    real!(
        "gradient_gain",
        None,
        NonNegative,
        [1.0e-3],
        true,
        "Gain of the manipulability gradient (null-space method)",
        |c| c.alloc.gradient_gain
    ),
];

const fn item(value: i32, name: &'static str, description: &'static str) -> EnumItem {
    EnumItem {
        value,
        name,
        description,
    }
}

/// The codes, names and descriptions of [`Method`] (its discriminants are the codes).
#[rustfmt::skip]
pub static METHODS: [EnumItem; 7] = {
    use Method as M;
    [
        item(M::Ekf2 as i32, "ekf2", "EKF 2nd order (paper)"),
        item(M::Ekf1 as i32, "ekf1", "EKF 1st order"),
        item(M::PseudoInverse as i32, "pinv", "pseudo-inverse"),
        item(M::JacobianTranspose as i32, "transpose", "Jacobian transpose"),
        item(M::DlsFixed as i32, "dls", "DLS"),
        item(M::DlsAdaptive as i32, "dls-adaptive", "adaptive DLS"),
        item(M::NullSpaceGradient as i32, "nullspace-gradient", "null-space gradient"),
    ]
};

/// The codes of [`NullSpaceMode`].
#[rustfmt::skip]
pub static NULL_SPACE_MODES: [EnumItem; 3] = {
    use NullSpaceMode as N;
    [
        item(N::LiteralM as i32, "literal", "literal (null space of M)"),
        item(N::ProjectJ as i32, "project-j", "projected on the null space of J"),
        item(N::Zero as i32, "none", "none"),
    ]
};

/// The codes of [`WSaturation`].
#[rustfmt::skip]
pub static W_SATURATIONS: [EnumItem; 2] = [
    item(WSaturation::Componentwise as i32, "componentwise", "per component"),
    item(WSaturation::Norm as i32, "norm", "by norm"),
];

/// Sets `slot` to the member of `all` whose code is `v`; `false` (nothing changed) if none is.
fn set_code<T: Copy>(slot: &mut T, all: &[T], code: fn(T) -> i32, v: i32) -> bool {
    match all.iter().find(|x| code(**x) == v) {
        Some(x) => {
            *slot = *x;
            true
        }
        None => false,
    }
}

/// Compiles only while the lists below name every variant: a new one is a compile error here, to
/// be listed there (a code missing from a list would be refused as no item).
#[allow(dead_code)]
fn every_variant_listed(n: NullSpaceMode, w: WSaturation) {
    match n {
        NullSpaceMode::LiteralM | NullSpaceMode::ProjectJ | NullSpaceMode::Zero => {}
    }
    match w {
        WSaturation::Componentwise | WSaturation::Norm => {}
    }
}

const NULL_SPACE_ALL: [NullSpaceMode; 3] = [
    NullSpaceMode::LiteralM,
    NullSpaceMode::ProjectJ,
    NullSpaceMode::Zero,
];
const W_SATURATION_ALL: [WSaturation; 2] = [WSaturation::Componentwise, WSaturation::Norm];

/// The enumerated tuning values.
pub static ENUMS: &[EnumParam] = &[
    EnumParam {
        name: "method",
        type_name: "Method",
        description: "Allocator",
        items: &METHODS,
        default: Method::Ekf2 as i32,
        get: |c| c.method as i32,
        set: |c, v| set_code(&mut c.method, &Method::ALL, |m| m as i32, v),
    },
    EnumParam {
        name: "null_space",
        type_name: "NullSpaceMode",
        description: "k of eq. (22)",
        items: &NULL_SPACE_MODES,
        default: NullSpaceMode::ProjectJ as i32,
        get: |c| c.alloc.ekf.null_space as i32,
        set: |c, v| {
            set_code(
                &mut c.alloc.ekf.null_space,
                &NULL_SPACE_ALL,
                |m| m as i32,
                v,
            )
        },
    },
    EnumParam {
        name: "w_saturation",
        type_name: "WSaturation",
        description: "Saturation of w",
        items: &W_SATURATIONS,
        default: WSaturation::Componentwise as i32,
        get: |c| c.alloc.w_saturation as i32,
        set: |c, v| {
            set_code(
                &mut c.alloc.w_saturation,
                &W_SATURATION_ALL,
                |m| m as i32,
                v,
            )
        },
    },
];

/// The Boolean tuning values.
pub static BOOLS: &[BoolParam] = &[BoolParam {
    name: "clamp_state",
    description: "Write the rate-saturated dq back into the EKF estimate",
    default: false,
    get: |c| c.alloc.ekf.clamp_state,
    set: |c, v| c.alloc.ekf.clamp_state = v,
}];

/// The default link lengths (m): the paper's arm, three links of 0.4 m.
pub const DEFAULT_LENGTHS: [f64; 3] = [0.4; 3];

/// The configuration every table's defaults describe, for an arm of `lengths`.
pub fn defaults(lengths: Vec<f64>) -> ControllerConfig {
    let mut c = ControllerConfig {
        method: Method::Ekf2,
        lengths,
        kw: 0.0,
        alloc: AllocConfig {
            ts: 0.0,
            qd_sat: 0.0,
            w_sat: 0.0,
            w_saturation: WSaturation::Componentwise,
            ekf: EkfTuning {
                q: [0.0; 3],
                p0: 0.0,
                r_model: 0.0,
                r_square: 0.0,
                r_sat: 0.0,
                f: [0.0; 3],
                null_space: NullSpaceMode::ProjectJ,
                k_scale: 0.0,
                clamp_state: false,
            },
            dls_lambda: 0.0,
            dls_lambda_max: 0.0,
            dls_sigma_eps: 0.0,
            gradient_gain: 0.0,
        },
    };
    for p in REAL {
        (p.get_mut)(&mut c).copy_from_slice(p.default);
    }
    for p in ENUMS {
        let ok = (p.set)(&mut c, p.default);
        debug_assert!(ok, "{}: the default is an item", p.name);
    }
    for p in BOOLS {
        (p.set)(&mut c, p.default);
    }
    c
}

/// Checks the Real tuning values of `c` against their rules (`allocator_only`: those of the
/// allocator alone); the error names the first value that breaks its rule, in the core's terms.
pub fn validate(c: &ControllerConfig, allocator_only: bool) -> Result<(), String> {
    for p in REAL.iter().filter(|p| p.allocator || !allocator_only) {
        for (i, v) in (p.get)(c).iter().enumerate() {
            if !p.rule.holds(*v) {
                return Err(format!("{} {}, got {v}", p.element_name(i), p.rule.text()));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every accessor reaches its own field: setting one value through the table changes that
    /// value alone.
    #[test]
    fn every_accessor_reaches_a_field_of_its_own() {
        let base = defaults(DEFAULT_LENGTHS.to_vec());
        for (k, p) in REAL.iter().enumerate() {
            let mut c = base.clone();
            (p.get_mut)(&mut c)[0] = 12345.0;
            for (j, o) in REAL.iter().enumerate() {
                let changed = (o.get)(&c) != (o.get)(&base);
                assert_eq!(changed, j == k, "setting {} changed {}", p.name, o.name);
            }
            assert_eq!((p.get)(&base), p.default, "{}", p.name);
        }
        for p in ENUMS {
            assert_eq!((p.get)(&base), p.default);
            for it in p.items {
                let mut c = base.clone();
                assert!((p.set)(&mut c, it.value), "{} = {}", p.name, it.value);
                assert_eq!((p.get)(&c), it.value);
            }
            let mut c = base.clone();
            assert!(!(p.set)(&mut c, 99));
            assert_eq!(c, base, "a refused code changes nothing");
        }
    }

    #[test]
    fn names_are_unique_and_errors_name_the_value() {
        let mut names: Vec<&str> = REAL.iter().map(|p| p.name).collect();
        names.extend(ENUMS.iter().map(|p| p.name));
        names.extend(BOOLS.iter().map(|p| p.name));
        let mut sorted = names.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), names.len());
        let mut c = defaults(DEFAULT_LENGTHS.to_vec());
        c.alloc.ekf.f[1] = 0.0;
        let e = validate(&c, true).unwrap_err();
        assert!(e.starts_with("F[2] must be in (0, 1]"), "{e}");
        let mut c = defaults(DEFAULT_LENGTHS.to_vec());
        c.kw = -1.0;
        assert!(validate(&c, true).is_ok(), "Kw is not the allocator's");
        assert_eq!(
            validate(&c, false).unwrap_err(),
            "Kw must be finite and > 0, got -1"
        );
    }

    /// Each rule holds exactly on its range: at its ends (`min`, and `max` where bounded), not
    /// just outside them, and never for a non-finite value.
    #[test]
    fn every_rule_holds_exactly_on_its_range() {
        let cases: [(Rule, &[f64], &[f64]); 3] = [
            (
                Rule::Positive,
                &[f64::MIN_POSITIVE, 1.0, 1e300],
                &[0.0, -0.0, -1e-300],
            ),
            (
                Rule::NonNegative,
                &[0.0, -0.0, 1e300],
                &[-f64::MIN_POSITIVE, -1.0],
            ),
            (
                Rule::UnitInterval,
                &[f64::MIN_POSITIVE, 0.5, 1.0],
                &[0.0, -0.5, 1.0 + f64::EPSILON],
            ),
        ];
        let never = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
        for (rule, inside, outside) in cases {
            for v in inside {
                assert!(rule.holds(*v), "{rule:?} refuses {v}");
            }
            for v in outside.iter().chain(&never) {
                assert!(!rule.holds(*v), "{rule:?} accepts {v}");
            }
            assert!(rule.holds(rule.min()), "{rule:?}: min");
            if let Some(max) = rule.max() {
                assert!(rule.holds(max), "{rule:?}: max");
            }
        }
    }

    /// The method codes are the discriminants, and the names those of `Method::name`.
    #[test]
    fn method_items_are_the_enum() {
        assert_eq!(METHODS.len(), Method::ALL.len());
        for (it, m) in METHODS.iter().zip(Method::ALL) {
            assert_eq!(it.value, m as i32);
            assert_eq!(it.name, m.name());
        }
    }
}
