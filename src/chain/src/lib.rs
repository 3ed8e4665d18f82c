//! Serial chains read from a URDF, for the EKF allocator of Evain et al., "Nonlinear Dynamic
//! Inversion for Redundant Systems using the EKF Formalism" (ACC 2016), on real robots (issue 10).
//!
//! * [`urdf`]: a reader of the URDF subset a chain needs.
//! * [`chain`]: the serial chain from the URDF's root link (or a named one) to a tip link, fixed
//!   joints folded, side branches rigidly attached at zero ([`Chain`]).
//! * [`kinematics`]: forward kinematics, the geometric Jacobian, its derivatives ∂J/∂q_j and the
//!   second-order terms of the paper's eqs. (13)–(15) ([`Kinematics`]).
//! * [`task`]: the task maps of issue 10 (planar, position, pose) and a singularity-free
//!   orientation error with its Jacobian.
//! * [`dynamics`]: Featherstone's RNEA, CRBA and ABA ([`Dynamics`]).
//! * [`spatial`]: the 6D vector algebra they share.
//! * [`targets`]: random reachable targets (the closed-loop checks' and benchmarks' generator).
//! * [`closed_loop`]: the paper's allocator (the m-dimensional EKF of `eka_core`) on a chain,
//!   the loop of Fig. 3 with gravity compensation, and the arm integrated on the ABA.
//!
//! Every per-step call of [`Kinematics`] and [`Dynamics`] works in storage allocated by their
//! `new`: nothing allocates after construction (tests/no_alloc.rs counts it).
//!
//! References: R. Featherstone, *Rigid Body Dynamics Algorithms*, Springer 2008 ("RBDA" below,
//! with its equation and table numbers); the paper's equations are cited as "eq. (n)".

// Index loops mirror the equations; iterator chains would hide them.
#![allow(clippy::needless_range_loop)]

pub mod chain;
pub mod closed_loop;
pub mod dynamics;
pub mod ik;
pub mod kinematics;
pub mod robot;
pub mod spatial;
pub mod study;
pub mod targets;
pub mod task;
pub mod urdf;

pub use chain::{Chain, Joint, JointKind, Limits};
pub use dynamics::Dynamics;
pub use kinematics::Kinematics;
pub use task::Task;

/// Why a URDF does not give a usable chain. Each message names the element and the rule.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChainError {
    #[error("cannot read {path}: {message}")]
    Io { path: String, message: String },
    #[error("malformed XML: {0}")]
    Xml(String),
    #[error("{element}: missing {what}")]
    Missing { element: String, what: String },
    #[error("{element}: attribute `{attribute}` = \"{value}\" {rule}")]
    BadNumber {
        element: String,
        attribute: String,
        value: String,
        rule: String,
    },
    #[error("joint `{joint}`: unknown joint type `{kind}`")]
    UnknownJointType { joint: String, kind: String },
    #[error("link `{0}` is defined twice")]
    DuplicateLink(String),
    #[error("joint `{0}` is defined twice")]
    DuplicateJoint(String),
    #[error("joint `{joint}`: {role} link `{link}` is not defined")]
    UnknownLink {
        joint: String,
        role: &'static str,
        link: String,
    },
    #[error(
        "link `{link}` is the child of several joints (`{first}`, `{second}`): a kinematic loop"
    )]
    SeveralParents {
        link: String,
        first: String,
        second: String,
    },
    #[error("the links form a cycle through `{0}`")]
    Cycle(String),
    #[error(
        "the chain from `{root}` to `{tip}` has {n} moving joints, more than the {max} a chain may have",
        max = crate::chain::MAX_JOINTS
    )]
    TooManyJoints { root: String, tip: String, n: usize },
    #[error("the URDF has several root links ({0}); name the root")]
    SeveralRoots(String),
    #[error("the URDF has no root link")]
    NoRoot,
    #[error("tip link `{0}` is not defined")]
    UnknownTip(String),
    #[error("root link `{0}` is not defined")]
    UnknownRoot(String),
    #[error("tip link `{tip}` is not below root link `{root}`")]
    TipNotBelowRoot { tip: String, root: String },
    #[error(
        "joint `{joint}` in the chain is of type `{kind}`; only revolute, continuous, prismatic and fixed joints are supported in a chain"
    )]
    UnsupportedJoint { joint: String, kind: &'static str },
    #[error(
        "joint `{joint}` in the chain mimics `{mimicked}`; mimic joints are not supported in a chain"
    )]
    MimicInChain { joint: String, mimicked: String },
    #[error("joint `{joint}` <limit>: {rule}")]
    BadLimit { joint: String, rule: String },
    #[error("link `{link}` <inertial>: {rule}")]
    InvalidInertial { link: String, rule: String },
    #[error("the chain from `{root}` to `{tip}` has no moving joint")]
    NoJoints { root: String, tip: String },
    #[error(
        "the mass matrix of the chain is not positive definite at q = 0 (joint `{joint}` moves no inertia)"
    )]
    SingularMass { joint: String },
}
