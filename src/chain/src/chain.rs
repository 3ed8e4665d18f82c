//! The serial chain from a URDF's root link to a tip link.
//!
//! # Model
//! The path of joints from the root link to the tip is cut out of the URDF tree. Its moving
//! joints (revolute, continuous, prismatic) are numbered 1..n from the root; body i is the
//! child link of joint i together with every link rigidly attached to it:
//!
//! * links below body i through fixed joints on the path (folded into their parent),
//! * every link of a side branch that leaves the path at a link of body i (Panda fingers, a
//!   sensor), with the branch's joints held at 0, whatever their type.
//!
//! Links before the first moving joint (and their branches) are the fixed base, whose inertia
//! plays no part in a fixed-base chain.
//!
//! The frame of body i is the URDF frame of the child link of joint i, and its pose in body i−1
//! is (RBDA ch. 4, X_i = X_J(q_i) X_T(i)):
//!
//! T_{i−1,i}(q_i) = T_T(i) · T_J(q_i),
//!
//! with T_T(i) the joint's `<origin>` composed after the fixed joints between body i−1's link and
//! joint i's parent link, and T_J the joint's motion along its unit axis a_i (joint-frame
//! coordinates): a rotation exp(q_i ã_i) (revolute, continuous) or a translation q_i a_i
//! (prismatic). The motion subspace in body coordinates is S_i = [a_i; 0] or [0; a_i]
//! (RBDA ch. 4, the revolute and prismatic joint models; a_i is unchanged by the joint's own motion).
//!
//! # Inertia of a body
//! Each attached link's `<inertial>` (m, c, I_c in the link frame) is carried into the body frame
//! by its pose (R, p) there: c' = R c + p, I_c' = R I_c Rᵀ; then the spatial inertias are added,
//! each written about the body origin by the parallel-axis theorem (RBDA ch. 2, spatial inertia,
//! [`SpatialInertia::to_parent`]).

use std::collections::HashMap;

use nalgebra::{Isometry3, Matrix3, Vector3, Vector6};

use crate::ChainError;
use crate::spatial::SpatialInertia;
use crate::urdf::{self, UrdfJointType, UrdfRobot};

/// The kind of a moving joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis, between position limits.
    Revolute,
    /// Rotation about the axis, without position limits.
    Continuous,
    /// Translation along the axis.
    Prismatic,
}

impl JointKind {
    pub fn is_prismatic(self) -> bool {
        self == Self::Prismatic
    }
}

/// `<limit>` of a moving joint: position (rad or m; ±∞ for a continuous joint), velocity
/// (rad/s or m/s) and effort (N·m or N; ∞ where the URDF gives none).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    pub lower: f64,
    pub upper: f64,
    pub velocity: f64,
    pub effort: f64,
}

impl Limits {
    /// The midpoint of the position limits, 0 for a continuous joint (the default q0).
    pub fn midpoint(&self) -> f64 {
        if self.lower.is_finite() && self.upper.is_finite() {
            0.5 * (self.lower + self.upper)
        } else {
            0.0
        }
    }
}

/// A moving joint of the chain.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    /// The URDF child link of the joint (the frame of body i).
    pub child_link: String,
    /// Rotation of T_T(i): joint-frame axes in body i−1 axes.
    pub tree_rotation: Matrix3<f64>,
    /// Translation of T_T(i): joint-frame origin in body i−1.
    pub tree_translation: Vector3<f64>,
    /// Unit axis a_i in the joint frame (= body i frame).
    pub axis: Vector3<f64>,
    pub limits: Limits,
    /// R_T ã and R_T ã², so that R_T exp(q ã) = R_T + sin q R_T ã + (1 − cos q) R_T ã².
    tree_k: Matrix3<f64>,
    tree_k2: Matrix3<f64>,
}

impl Joint {
    /// A joint from its parts (the products of [`Joint::local_pose`] are cached here).
    pub fn new(
        name: String,
        kind: JointKind,
        child_link: String,
        tree_rotation: Matrix3<f64>,
        tree_translation: Vector3<f64>,
        axis: Vector3<f64>,
        limits: Limits,
    ) -> Self {
        let k = crate::spatial::skew(&axis);
        Self {
            name,
            kind,
            child_link,
            tree_rotation,
            tree_translation,
            axis,
            limits,
            tree_k: tree_rotation * k,
            tree_k2: tree_rotation * k * k,
        }
    }

    /// S_i = [a; 0] (revolute) or [0; a] (prismatic), angular part first.
    pub fn motion_subspace(&self) -> Vector6<f64> {
        let a = self.axis;
        if self.kind.is_prismatic() {
            Vector6::new(0.0, 0.0, 0.0, a.x, a.y, a.z)
        } else {
            Vector6::new(a.x, a.y, a.z, 0.0, 0.0, 0.0)
        }
    }

    /// The pose (R, p) of body i in body i−1 at joint position q: T_T(i) · T_J(q).
    #[inline]
    pub fn local_pose(&self, q: f64) -> (Matrix3<f64>, Vector3<f64>) {
        if self.kind.is_prismatic() {
            (
                self.tree_rotation,
                self.tree_translation + self.tree_rotation * (self.axis * q),
            )
        } else {
            let (sn, cs) = q.sin_cos();
            (
                self.tree_rotation + self.tree_k * sn + self.tree_k2 * (1.0 - cs),
                self.tree_translation,
            )
        }
    }
}

/// exp(q ã) for a unit axis a (Rodrigues): 1 + sin q ã + (1 − cos q) ã².
#[inline]
pub fn axis_rotation(a: &Vector3<f64>, q: f64) -> Matrix3<f64> {
    let (s, c) = q.sin_cos();
    let k = crate::spatial::skew(a);
    Matrix3::identity() + k * s + k * k * (1.0 - c)
}

/// A serial chain cut out of a URDF.
#[derive(Clone, Debug, PartialEq)]
pub struct Chain {
    robot: String,
    root: String,
    tip: String,
    joints: Vec<Joint>,
    bodies: Vec<SpatialInertia>,
    tip_rotation: Matrix3<f64>,
    tip_translation: Vector3<f64>,
}

fn iso_parts(t: &Isometry3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
    (
        *t.rotation.to_rotation_matrix().matrix(),
        t.translation.vector,
    )
}

impl Chain {
    /// The chain from the URDF's root link to `tip`, from the text of a URDF.
    pub fn from_urdf_str(xml: &str, tip: &str) -> Result<Self, ChainError> {
        Self::from_robot(&urdf::parse(xml)?, None, tip)
    }

    /// The chain from link `root` to `tip` (the links above `root` are the fixed world).
    pub fn from_urdf_str_with_root(xml: &str, root: &str, tip: &str) -> Result<Self, ChainError> {
        Self::from_robot(&urdf::parse(xml)?, Some(root), tip)
    }

    /// [`Chain::from_urdf_str`] on a file.
    pub fn from_urdf_file(
        path: impl AsRef<std::path::Path>,
        tip: &str,
    ) -> Result<Self, ChainError> {
        let path = path.as_ref();
        let xml = std::fs::read_to_string(path).map_err(|e| ChainError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_urdf_str(&xml, tip)
    }

    /// The chain from `root` (default: the URDF's one root link) to `tip` in a parsed URDF.
    pub fn from_robot(
        robot: &UrdfRobot,
        root: Option<&str>,
        tip: &str,
    ) -> Result<Self, ChainError> {
        let mut link_index = HashMap::new();
        for (k, l) in robot.links.iter().enumerate() {
            if link_index.insert(l.name.as_str(), k).is_some() {
                return Err(ChainError::DuplicateLink(l.name.clone()));
            }
        }
        let nl = robot.links.len();
        let mut joint_names = HashMap::new();
        // parent_joint[link] = the joint whose child it is.
        let mut parent_joint: Vec<Option<usize>> = vec![None; nl];
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); nl];
        for (k, j) in robot.joints.iter().enumerate() {
            if joint_names.insert(j.name.as_str(), k).is_some() {
                return Err(ChainError::DuplicateJoint(j.name.clone()));
            }
            let find = |link: &str, role| {
                link_index
                    .get(link)
                    .copied()
                    .ok_or_else(|| ChainError::UnknownLink {
                        joint: j.name.clone(),
                        role,
                        link: link.to_string(),
                    })
            };
            let p = find(&j.parent, "parent")?;
            let c = find(&j.child, "child")?;
            if let Some(first) = parent_joint[c] {
                return Err(ChainError::SeveralParents {
                    link: j.child.clone(),
                    first: robot.joints[first].name.clone(),
                    second: j.name.clone(),
                });
            }
            parent_joint[c] = Some(k);
            children[p].push(k);
        }
        // Every link reaches a parentless link, or there is a cycle: each walk up the parents
        // stops at a link already known to reach a root, so every link is visited once (linear
        // in the links, where a walk from every link would be quadratic on a deep tree).
        let parent_link: Vec<usize> = (robot.joints.iter())
            .map(|j| link_index[j.parent.as_str()])
            .collect();
        // 0: not yet seen; 1: on the current walk; 2: reaches a root.
        let mut state = vec![0u8; nl];
        let mut walk = Vec::new();
        for start in 0..nl {
            let mut l = start;
            while state[l] == 0 {
                state[l] = 1;
                walk.push(l);
                match parent_joint[l] {
                    Some(j) => l = parent_link[j],
                    None => break,
                }
            }
            if state[l] == 1 && parent_joint[l].is_some() {
                return Err(ChainError::Cycle(robot.links[l].name.clone()));
            }
            for k in walk.drain(..) {
                state[k] = 2;
            }
        }
        let tip_idx = *link_index
            .get(tip)
            .ok_or_else(|| ChainError::UnknownTip(tip.to_string()))?;
        let root_idx = match root {
            Some(r) => *link_index
                .get(r)
                .ok_or_else(|| ChainError::UnknownRoot(r.to_string()))?,
            None => {
                let roots: Vec<usize> = (0..nl).filter(|&l| parent_joint[l].is_none()).collect();
                match roots.len() {
                    0 => return Err(ChainError::NoRoot),
                    1 => roots[0],
                    _ => {
                        let names: Vec<&str> = roots
                            .iter()
                            .map(|&l| robot.links[l].name.as_str())
                            .collect();
                        return Err(ChainError::SeveralRoots(names.join(", ")));
                    }
                }
            }
        };
        let root_name = robot.links[root_idx].name.clone();
        // The path, tip → root, then reversed.
        let mut path = Vec::new();
        let mut l = tip_idx;
        while l != root_idx {
            let Some(j) = parent_joint[l] else {
                return Err(ChainError::TipNotBelowRoot {
                    tip: tip.to_string(),
                    root: root_name,
                });
            };
            path.push(j);
            l = link_index[robot.joints[j].parent.as_str()];
        }
        path.reverse();

        // body_of[link] and the pose of the link in its body's frame, for the links of the path.
        let mut body_of: Vec<Option<usize>> = vec![None; nl];
        let mut pose_in_body: Vec<Isometry3<f64>> = vec![Isometry3::identity(); nl];
        body_of[root_idx] = Some(0);
        let mut joints = Vec::new();
        for &jk in &path {
            let j = &robot.joints[jk];
            let p = link_index[j.parent.as_str()];
            let c = link_index[j.child.as_str()];
            let parent_pose = pose_in_body[p];
            let kind = match j.kind {
                UrdfJointType::Fixed => {
                    body_of[c] = body_of[p];
                    pose_in_body[c] = parent_pose * j.origin;
                    continue;
                }
                UrdfJointType::Revolute => JointKind::Revolute,
                UrdfJointType::Continuous => JointKind::Continuous,
                UrdfJointType::Prismatic => JointKind::Prismatic,
                other => {
                    return Err(ChainError::UnsupportedJoint {
                        joint: j.name.clone(),
                        kind: other.name(),
                    });
                }
            };
            if let Some(m) = &j.mimic {
                return Err(ChainError::MimicInChain {
                    joint: j.name.clone(),
                    mimicked: m.clone(),
                });
            }
            let limits = limits_of(j, kind)?;
            let (tree_rotation, tree_translation) = iso_parts(&(parent_pose * j.origin));
            joints.push(Joint::new(
                j.name.clone(),
                kind,
                j.child.clone(),
                tree_rotation,
                tree_translation,
                j.axis,
                limits,
            ));
            body_of[c] = Some(joints.len());
            pose_in_body[c] = Isometry3::identity();
        }
        let n = joints.len();
        if n == 0 {
            return Err(ChainError::NoJoints {
                root: root_name,
                tip: tip.to_string(),
            });
        }
        if n > MAX_JOINTS {
            return Err(ChainError::TooManyJoints {
                root: root_name,
                tip: tip.to_string(),
                n,
            });
        }
        // Side branches, depth first from every link of the path, joints at 0.
        let on_path: Vec<bool> = body_of.iter().map(Option::is_some).collect();
        let mut stack: Vec<usize> = (0..nl).filter(|&l| on_path[l]).collect();
        while let Some(l) = stack.pop() {
            for &jk in &children[l] {
                let j = &robot.joints[jk];
                let c = link_index[j.child.as_str()];
                if on_path[c] {
                    continue;
                }
                body_of[c] = body_of[l];
                pose_in_body[c] = pose_in_body[l] * j.origin;
                stack.push(c);
            }
        }
        let mut bodies = vec![SpatialInertia::zero(); n];
        for (l, link) in robot.links.iter().enumerate() {
            let (Some(b), Some(inertial)) = (body_of[l], &link.inertial) else {
                continue;
            };
            if b == 0 {
                continue; // the fixed base: its inertia plays no part, whatever it is
            }
            urdf::check_inertial(&link.name, inertial)?;
            let (r, p) = iso_parts(&pose_in_body[l]);
            let own = SpatialInertia::from_com(inertial.mass, &inertial.com, &inertial.inertia_com);
            bodies[b - 1] = bodies[b - 1] + own.to_parent(&r, &p);
        }
        let (tip_rotation, tip_translation) = iso_parts(&pose_in_body[tip_idx]);
        let chain = Self {
            robot: robot.name.clone(),
            root: root_name,
            tip: tip.to_string(),
            joints,
            bodies,
            tip_rotation,
            tip_translation,
        };
        // Each joint must move some inertia, or M(q) is singular (and ABA divides by zero).
        let mut dynamics = crate::Dynamics::new(&chain);
        let mut m = nalgebra::DMatrix::zeros(n, n);
        dynamics.mass_matrix(&chain, &vec![0.0; n], &mut m);
        if let Some(k) = first_bad_pivot(&m) {
            return Err(ChainError::SingularMass {
                joint: chain.joints[k].name.clone(),
            });
        }
        Ok(chain)
    }

    /// The number n of moving joints.
    pub fn n(&self) -> usize {
        self.joints.len()
    }

    /// The `<robot name>`.
    pub fn robot_name(&self) -> &str {
        &self.robot
    }

    pub fn root_link(&self) -> &str {
        &self.root
    }

    pub fn tip_link(&self) -> &str {
        &self.tip
    }

    /// Joints 1..n (zero-based here).
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The spatial inertia of bodies 1..n, each in its own frame.
    pub fn bodies(&self) -> &[SpatialInertia] {
        &self.bodies
    }

    /// The pose (R, p) of the tip link in the frame of body n.
    pub fn tip_offset(&self) -> (&Matrix3<f64>, &Vector3<f64>) {
        (&self.tip_rotation, &self.tip_translation)
    }

    /// The same chain with every joint's offset (the translation of its URDF origin) and the
    /// tip's scaled by `offsets`, and every body's mass and inertia by `masses` (its spatial
    /// inertia, so the centre of mass stays where it is in the body): the model mismatch of the
    /// robot study ([`crate::study`]).
    pub fn scaled(&self, offsets: f64, masses: f64) -> Chain {
        let mut c = self.clone();
        for j in &mut c.joints {
            j.tree_translation *= offsets;
        }
        c.tip_translation *= offsets;
        for b in &mut c.bodies {
            b.mass *= masses;
            b.first_moment *= masses;
            b.rotational *= masses;
        }
        c
    }

    /// The default q0 of the issue: the midpoint of each joint's limits, 0 for continuous joints.
    pub fn default_configuration(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.limits.midpoint()).collect()
    }
}

/// The most moving joints a chain may have: far above any arm's (the longest root-to-tip chain
/// of example-robot-data's robots has a few dozen), and the n × n matrices of the dynamics and
/// the allocator stay small (a chain of 20,000 joints asked for gigabytes).
pub const MAX_JOINTS: usize = 256;

fn limits_of(j: &urdf::UrdfJoint, kind: JointKind) -> Result<Limits, ChainError> {
    let bad = |rule: String| ChainError::BadLimit {
        joint: j.name.clone(),
        rule,
    };
    let l = j.limit.clone().unwrap_or_default();
    if kind != JointKind::Continuous && j.limit.is_none() {
        return Err(ChainError::Missing {
            element: format!("joint `{}`", j.name),
            what: format!("<limit> (required for a {} joint)", j.kind.name()),
        });
    }
    let velocity = l.velocity.unwrap_or(f64::INFINITY);
    let effort = l.effort.unwrap_or(f64::INFINITY);
    if velocity.is_nan() || velocity <= 0.0 {
        return Err(bad(format!("velocity {velocity} must be positive")));
    }
    if effort < 0.0 {
        return Err(bad(format!("effort {effort} must not be negative")));
    }
    let (lower, upper) = if kind == JointKind::Continuous {
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        (l.lower.unwrap_or(0.0), l.upper.unwrap_or(0.0))
    };
    if lower > upper {
        return Err(bad(format!("lower {lower} is above upper {upper}")));
    }
    Ok(Limits {
        lower,
        upper,
        velocity,
        effort,
    })
}

/// The index of the first non-positive pivot of a Cholesky factorisation, if any.
fn first_bad_pivot(m: &nalgebra::DMatrix<f64>) -> Option<usize> {
    let n = m.nrows();
    let scale = (0..n).map(|k| m[(k, k)].abs()).fold(0.0, f64::max);
    let mut l = m.clone();
    // A pivot passes above 1e-12 of the largest diagonal entry and finite (NaN fails both).
    eka_core::dynamics::cholesky_lower(&mut l, |d| d > 1e-12 * scale && d.is_finite()).err()
}
