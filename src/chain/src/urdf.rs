//! A reader of the subset of URDF that a serial chain needs, on top of `roxmltree`.
//!
//! Read: `<robot>`, its `<link name>` elements with the optional `<inertial>` (`<origin xyz rpy>`,
//! `<mass value>`, `<inertia ixx ixy ixz iyy iyz izz>`), and its `<joint name type>` elements
//! with `<parent link>`, `<child link>`, `<origin xyz rpy>`, `<axis xyz>`, `<limit lower upper
//! effort velocity>` and `<mimic joint>`. Everything else (visual, collision, transmission,
//! gazebo, dynamics, safety_controller, materials) is ignored. The tree structure (one root, one
//! parent per link, no cycle) is checked in [`crate::chain`], where the chain is cut out of it.
//!
//! Conventions (ROS URDF specification):
//! * `<origin xyz="x y z" rpy="r p y"/>` is the pose of the child frame in the parent frame,
//!   R = R_z(yaw) R_y(pitch) R_x(roll) (fixed-axis roll, pitch, yaw), both default 0.
//! * the inertia tensor of `<inertial>` is about the centre of mass, in the axes of the
//!   inertial `<origin>` frame.
//! * `<axis>` is in the joint frame, default (1, 0, 0); it is normalised here.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

use crate::ChainError;

/// The joint types of the URDF specification.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UrdfJointType {
    Revolute,
    Continuous,
    Prismatic,
    Fixed,
    Floating,
    Planar,
}

impl UrdfJointType {
    pub fn name(self) -> &'static str {
        match self {
            Self::Revolute => "revolute",
            Self::Continuous => "continuous",
            Self::Prismatic => "prismatic",
            Self::Fixed => "fixed",
            Self::Floating => "floating",
            Self::Planar => "planar",
        }
    }
}

/// `<inertial>`: mass, centre of mass and inertia about it, in the link frame.
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfInertial {
    pub mass: f64,
    /// Centre of mass in the link frame.
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass, in the link axes (R I Rᵀ with R the
    /// rotation of the inertial `<origin>`).
    pub inertia_com: Matrix3<f64>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct UrdfLink {
    pub name: String,
    pub inertial: Option<UrdfInertial>,
}

/// `<limit>`; absent attributes are `None`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UrdfLimit {
    pub lower: Option<f64>,
    pub upper: Option<f64>,
    pub effort: Option<f64>,
    pub velocity: Option<f64>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct UrdfJoint {
    pub name: String,
    pub kind: UrdfJointType,
    pub parent: String,
    pub child: String,
    /// Pose of the joint frame in the parent link frame.
    pub origin: Isometry3<f64>,
    /// Unit axis in the joint frame.
    pub axis: Vector3<f64>,
    pub limit: Option<UrdfLimit>,
    /// The joint this one mimics, if any.
    pub mimic: Option<String>,
}

/// The links and joints of a `<robot>`, in document order.
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfRobot {
    pub name: String,
    pub links: Vec<UrdfLink>,
    pub joints: Vec<UrdfJoint>,
}

/// The attributes of `<inertia>`, in the order of [`inertia_entries`].
pub const INERTIA_ATTRIBUTES: [&str; 6] = ["ixx", "ixy", "ixz", "iyy", "iyz", "izz"];

/// The six independent entries of a symmetric inertia, as `<inertia>` gives them: ixx, ixy, ixz,
/// iyy, iyz, izz (the upper triangle, row by row).
pub fn inertia_entries(i: &Matrix3<f64>) -> [f64; 6] {
    [
        i[(0, 0)],
        i[(0, 1)],
        i[(0, 2)],
        i[(1, 1)],
        i[(1, 2)],
        i[(2, 2)],
    ]
}

fn bad(element: &str, attribute: &str, value: &str, rule: &str) -> ChainError {
    ChainError::BadNumber {
        element: element.to_string(),
        attribute: attribute.to_string(),
        value: value.to_string(),
        rule: rule.to_string(),
    }
}

/// Parses `n` finite numbers separated by white space.
fn numbers<const N: usize>(
    element: &str,
    attribute: &str,
    text: &str,
) -> Result<[f64; N], ChainError> {
    let mut out = [0.0; N];
    let mut it = text.split_whitespace();
    for o in out.iter_mut() {
        let tok = it
            .next()
            .ok_or_else(|| bad(element, attribute, text, &format!("needs {N} numbers")))?;
        let v: f64 = tok
            .parse()
            .map_err(|_| bad(element, attribute, text, "is not a number"))?;
        if !v.is_finite() {
            return Err(bad(element, attribute, text, "must be finite"));
        }
        *o = v;
    }
    if it.next().is_some() {
        return Err(bad(
            element,
            attribute,
            text,
            &format!("needs exactly {N} numbers"),
        ));
    }
    Ok(out)
}

fn number(element: &str, attribute: &str, text: &str) -> Result<f64, ChainError> {
    numbers::<1>(element, attribute, text).map(|[v]| v)
}

fn opt_number(
    node: roxmltree::Node,
    element: &str,
    attribute: &str,
) -> Result<Option<f64>, ChainError> {
    node.attribute(attribute)
        .map(|t| number(element, attribute, t))
        .transpose()
}

fn required<'a>(
    node: roxmltree::Node<'a, '_>,
    element: &str,
    attribute: &str,
) -> Result<&'a str, ChainError> {
    node.attribute(attribute)
        .ok_or_else(|| ChainError::Missing {
            element: element.to_string(),
            what: format!("attribute `{attribute}`"),
        })
}

fn child<'a, 'i>(node: roxmltree::Node<'a, 'i>, tag: &str) -> Option<roxmltree::Node<'a, 'i>> {
    node.children()
        .find(|c| c.is_element() && c.has_tag_name(tag))
}

/// R = R_z(yaw) R_y(pitch) R_x(roll), the URDF's fixed-axis roll-pitch-yaw.
pub fn rpy_rotation(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), pitch)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll)
}

fn origin(node: roxmltree::Node, element: &str) -> Result<Isometry3<f64>, ChainError> {
    let Some(o) = child(node, "origin") else {
        return Ok(Isometry3::identity());
    };
    let el = format!("{element} <origin>");
    let xyz = o
        .attribute("xyz")
        .map(|t| numbers::<3>(&el, "xyz", t))
        .transpose()?
        .unwrap_or([0.0; 3]);
    let rpy = o
        .attribute("rpy")
        .map(|t| numbers::<3>(&el, "rpy", t))
        .transpose()?
        .unwrap_or([0.0; 3]);
    Ok(Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        rpy_rotation(rpy[0], rpy[1], rpy[2]),
    ))
}

fn inertial(link: roxmltree::Node, name: &str) -> Result<Option<UrdfInertial>, ChainError> {
    let Some(node) = child(link, "inertial") else {
        return Ok(None);
    };
    let element = format!("link `{name}` <inertial>");
    let pose = origin(node, &element)?;
    let mass_el = child(node, "mass").ok_or_else(|| ChainError::Missing {
        element: element.clone(),
        what: "<mass>".into(),
    })?;
    let mel = format!("{element} <mass>");
    let mass = number(&mel, "value", required(mass_el, &mel, "value")?)?;
    let in_el = child(node, "inertia").ok_or_else(|| ChainError::Missing {
        element: element.clone(),
        what: "<inertia>".into(),
    })?;
    let iel = format!("{element} <inertia>");
    let mut v = [0.0; 6];
    for (k, a) in INERTIA_ATTRIBUTES.iter().enumerate() {
        v[k] = number(&iel, a, required(in_el, &iel, a)?)?;
    }
    let [ixx, ixy, ixz, iyy, iyz, izz] = v;
    let i_local = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
    let r = pose.rotation.to_rotation_matrix();
    Ok(Some(UrdfInertial {
        mass,
        com: pose.translation.vector,
        inertia_com: r.matrix() * i_local * r.matrix().transpose(),
    }))
}

/// The physical rules for an `<inertial>` that counts (one of a moving body, see
/// [`crate::chain`]): m ≥ 0 and a rotational inertia about the centre of mass that is positive
/// semi-definite (principal moments ≥ −1e-9 of their sum). The triangle inequality of the
/// principal moments (I_a ≤ I_b + I_c, true of every real mass distribution) is not enforced:
/// published URDFs break it (example-robot-data's PR2, `sensor_mount_link`), Pinocchio accepts
/// them, and the algorithms only need M(q) positive definite, which [`crate::Chain`] checks.
pub fn check_inertial(link: &str, inertial: &UrdfInertial) -> Result<(), ChainError> {
    let fail = |rule: String| {
        Err(ChainError::InvalidInertial {
            link: link.to_string(),
            rule,
        })
    };
    if inertial.mass < 0.0 {
        return fail(format!("mass {} is negative", inertial.mass));
    }
    let eig = inertial.inertia_com.symmetric_eigenvalues();
    let tol = 1e-9 * eig.sum().abs().max(f64::MIN_POSITIVE);
    if eig.iter().any(|e| *e < -tol) {
        return fail(format!(
            "inertia is not positive semi-definite (principal moments {:.3e}, {:.3e}, {:.3e})",
            eig[0], eig[1], eig[2]
        ));
    }
    Ok(())
}

fn joint(node: roxmltree::Node) -> Result<UrdfJoint, ChainError> {
    let name = required(node, "<joint>", "name")?.to_string();
    let element = format!("joint `{name}`");
    let type_text = required(node, &element, "type")?;
    let kind = match type_text {
        "revolute" => UrdfJointType::Revolute,
        "continuous" => UrdfJointType::Continuous,
        "prismatic" => UrdfJointType::Prismatic,
        "fixed" => UrdfJointType::Fixed,
        "floating" => UrdfJointType::Floating,
        "planar" => UrdfJointType::Planar,
        other => {
            return Err(ChainError::UnknownJointType {
                joint: name,
                kind: other.to_string(),
            });
        }
    };
    let link_of = |tag: &str| -> Result<String, ChainError> {
        let el = child(node, tag).ok_or_else(|| ChainError::Missing {
            element: element.clone(),
            what: format!("<{tag}>"),
        })?;
        Ok(required(el, &format!("{element} <{tag}>"), "link")?.to_string())
    };
    let parent = link_of("parent")?;
    let child_link = link_of("child")?;
    let origin = origin(node, &element)?;
    let axis = match child(node, "axis") {
        None => Vector3::x(),
        Some(a) => {
            let el = format!("{element} <axis>");
            let v = numbers::<3>(&el, "xyz", required(a, &el, "xyz")?)?;
            let v = Vector3::new(v[0], v[1], v[2]);
            let norm = v.norm();
            if matches!(
                kind,
                UrdfJointType::Revolute | UrdfJointType::Continuous | UrdfJointType::Prismatic
            ) && norm <= 1e-12
            {
                return Err(bad(
                    &el,
                    "xyz",
                    required(a, &el, "xyz")?,
                    "must not be zero",
                ));
            }
            if norm > 0.0 { v / norm } else { Vector3::x() }
        }
    };
    let limit = match child(node, "limit") {
        None => None,
        Some(l) => {
            let el = format!("{element} <limit>");
            Some(UrdfLimit {
                lower: opt_number(l, &el, "lower")?,
                upper: opt_number(l, &el, "upper")?,
                effort: opt_number(l, &el, "effort")?,
                velocity: opt_number(l, &el, "velocity")?,
            })
        }
    };
    let mimic = child(node, "mimic")
        .map(|m| required(m, &format!("{element} <mimic>"), "joint").map(str::to_string))
        .transpose()?;
    Ok(UrdfJoint {
        name,
        kind,
        parent,
        child: child_link,
        origin,
        axis,
        limit,
        mimic,
    })
}

/// Parses a URDF document.
pub fn parse(xml: &str) -> Result<UrdfRobot, ChainError> {
    let doc = roxmltree::Document::parse(xml).map_err(|e| ChainError::Xml(e.to_string()))?;
    let robot = doc.root_element();
    if !robot.has_tag_name("robot") {
        return Err(ChainError::Missing {
            element: "document".into(),
            what: format!(
                "a <robot> root element (found <{}>)",
                robot.tag_name().name()
            ),
        });
    }
    let name = robot.attribute("name").unwrap_or("").to_string();
    let mut links = Vec::new();
    let mut joints = Vec::new();
    for node in robot.children().filter(|c| c.is_element()) {
        if node.has_tag_name("link") {
            let lname = required(node, "<link>", "name")?.to_string();
            let inertial = inertial(node, &lname)?;
            links.push(UrdfLink {
                name: lname,
                inertial,
            });
        } else if node.has_tag_name("joint") {
            joints.push(joint(node)?);
        }
    }
    Ok(UrdfRobot {
        name,
        links,
        joints,
    })
}
