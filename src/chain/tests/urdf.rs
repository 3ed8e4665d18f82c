//! Reading URDFs: the chain cut out of the tree, side branches and fixed joints folded with their
//! inertia, and every structured error.

mod common;

use common::{Lcg, random_urdf};
use eka_chain::{Chain, ChainError, JointKind};
use nalgebra::{Matrix3, Vector3};

const INERTIAL: &str = r#"<inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>"#;

fn link(name: &str) -> String {
    format!(r#"<link name="{name}">{INERTIAL}</link>"#)
}

fn joint(name: &str, kind: &str, parent: &str, child: &str) -> String {
    format!(
        r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="2"/></joint>"#
    )
}

fn robot(body: &[String]) -> String {
    format!("<robot name=\"r\">{}</robot>", body.concat())
}

fn two_link() -> Vec<String> {
    vec![
        link("a"),
        link("b"),
        link("c"),
        joint("j1", "revolute", "a", "b"),
        joint("j2", "prismatic", "b", "c"),
    ]
}

#[test]
fn reads_joints_limits_and_numbering() {
    let c = Chain::from_urdf_str(&robot(&two_link()), "c").unwrap();
    assert_eq!(c.n(), 2);
    assert_eq!(
        (c.root_link(), c.tip_link(), c.robot_name()),
        ("a", "c", "r")
    );
    assert_eq!(c.joints()[0].name, "j1");
    assert_eq!(c.joints()[0].kind, JointKind::Revolute);
    assert_eq!(c.joints()[1].kind, JointKind::Prismatic);
    let l = c.joints()[1].limits;
    assert_eq!(
        (l.lower, l.upper, l.effort, l.velocity),
        (-1.0, 1.0, 10.0, 2.0)
    );
    assert_eq!(c.default_configuration(), vec![0.0, 0.0]);
    // Continuous: unbounded, q0 = 0; limits optional.
    let mut b = two_link();
    b[3] = r#"<joint name="j1" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 3"/></joint>"#.into();
    let c = Chain::from_urdf_str(&robot(&b), "c").unwrap();
    let l = c.joints()[0].limits;
    assert!(
        l.lower == f64::NEG_INFINITY && l.upper == f64::INFINITY && l.velocity == f64::INFINITY
    );
    assert_eq!(
        c.joints()[0].axis,
        Vector3::new(0.0, 0.0, 1.0),
        "axis normalised"
    );
    // A chain to an intermediate link, and from a named root.
    assert_eq!(
        Chain::from_urdf_str(&robot(&two_link()), "b").unwrap().n(),
        1
    );
    assert_eq!(
        Chain::from_urdf_str_with_root(&robot(&two_link()), "b", "c")
            .unwrap()
            .n(),
        1
    );
}

/// A side branch at 0, whatever its joints, weighs exactly as if its joints were fixed; and fixed
/// joints fold into the parent's frame with the parallel-axis theorem.
#[test]
fn side_branches_and_fixed_joints_fold_their_inertia() {
    let mut rng = Lcg(9);
    for n in [1, 3, 6] {
        let urdf = random_urdf(&mut rng, n, "revolute");
        let moving = Chain::from_urdf_str(&urdf, "tip").unwrap();
        let fixed = urdf
            .replace(r#"name="jb" type="revolute""#, r#"name="jb" type="fixed""#)
            .replace(
                r#"name="jb2" type="prismatic""#,
                r#"name="jb2" type="fixed""#,
            );
        assert_ne!(fixed, urdf);
        let folded = Chain::from_urdf_str(&fixed, "tip").unwrap();
        assert_eq!(moving.n(), n);
        for (a, b) in moving.bodies().iter().zip(folded.bodies()) {
            assert!((a.mass - b.mass).abs() < 1e-14);
            assert!((a.first_moment - b.first_moment).norm() < 1e-14);
            assert!((a.rotational - b.rotational).norm() < 1e-14);
        }
        // Body 1 carries link 1 and the whole branch: three masses.
        assert!(moving.bodies()[0].mass > 1.5);
    }
    // By hand: two unit point-like masses, one at the link origin with I = 0.1·1, one 0.5 along
    // x through a fixed joint turned 90° about z, with I = diag(0.1, 0.2, 0.3) in its own axes.
    let body = vec![
        link("a"),
        link("b"),
        r#"<link name="b2"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.3"/></inertial></link>"#.into(),
        joint("j1", "revolute", "a", "b"),
        r#"<joint name="f" type="fixed"><parent link="b"/><child link="b2"/><origin xyz="0.5 0 0" rpy="0 0 1.5707963267948966"/></joint>"#.into(),
    ];
    let c = Chain::from_urdf_str(&robot(&body), "b2").unwrap();
    let i = c.bodies()[0];
    assert_eq!(i.mass, 2.0);
    assert!((i.first_moment - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-15);
    // About b's origin: 0.1·1 + R diag(0.1, 0.2, 0.3) Rᵀ + 1·(|c|² 1 − c cᵀ), c = (0.5, 0, 0).
    let expect =
        Matrix3::from_diagonal(&Vector3::new(0.1 + 0.2, 0.1 + 0.1 + 0.25, 0.1 + 0.3 + 0.25));
    assert!((i.rotational - expect).norm() < 1e-15, "{}", i.rotational);
    let (r, p) = c.tip_offset();
    assert!((p - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-15);
    assert!((r * Vector3::x() - Vector3::y()).norm() < 1e-15);
}

fn err(body: &[String], tip: &str) -> ChainError {
    Chain::from_urdf_str(&robot(body), tip).unwrap_err()
}

#[test]
fn structured_errors() {
    assert!(matches!(err(&two_link(), "nope"), ChainError::UnknownTip(t) if t == "nope"));
    assert!(matches!(
        Chain::from_urdf_str("<robot><link", "c").unwrap_err(),
        ChainError::Xml(_)
    ));
    assert!(matches!(
        Chain::from_urdf_str("<model/>", "c").unwrap_err(),
        ChainError::Missing { .. }
    ));

    let mut b = two_link();
    b.push(link("other"));
    assert!(matches!(err(&b, "c"), ChainError::SeveralRoots(s) if s.contains("other")));
    // A named root that is not above the tip.
    let e = Chain::from_urdf_str_with_root(&robot(&b), "other", "c").unwrap_err();
    assert!(matches!(e, ChainError::TipNotBelowRoot { .. }), "{e}");

    let mut b = two_link();
    b.push(joint("j3", "revolute", "c", "b"));
    assert!(matches!(err(&b, "c"), ChainError::SeveralParents { link, .. } if link == "b"));

    // A cycle without a second parent: a → b → c → a makes every link a child.
    let b = vec![
        link("a"),
        link("b"),
        joint("j1", "revolute", "a", "b"),
        joint("j2", "revolute", "b", "a"),
    ];
    assert!(matches!(err(&b, "b"), ChainError::Cycle(_)));
    // A cycle beside a valid tree: x → y → z → x, each link with one parent.
    let mut b = two_link();
    for (l, (p, c)) in [("x", ("z", "x")), ("y", ("x", "y")), ("z", ("y", "z"))] {
        b.push(link(l));
        b.push(joint(&format!("k{l}"), "fixed", p, c));
    }
    assert!(matches!(err(&b, "c"), ChainError::Cycle(_)));

    for kind in ["floating", "planar"] {
        let mut b = two_link();
        b[4] = joint("j2", kind, "b", "c");
        let e = err(&b, "c");
        assert!(
            matches!(&e, ChainError::UnsupportedJoint { joint, .. } if joint == "j2"),
            "{e}"
        );
        assert!(e.to_string().contains(kind));
    }
    let mut b = two_link();
    b[4] = joint("j2", "ball", "b", "c");
    assert!(matches!(err(&b, "c"), ChainError::UnknownJointType { .. }));

    let mut b = two_link();
    b[4] = b[4].replace("</joint>", r#"<mimic joint="j1"/></joint>"#);
    assert!(matches!(err(&b, "c"), ChainError::MimicInChain { .. }));

    let mut b = two_link();
    b[4] = b[4].replace(r#"xyz="0 0 0.1""#, r#"xyz="0 zero 0.1""#);
    let e = err(&b, "c");
    assert!(
        matches!(&e, ChainError::BadNumber { attribute, .. } if attribute == "xyz"),
        "{e}"
    );
    assert!(e.to_string().contains("j2"), "names the joint: {e}");
    let mut b = two_link();
    b[4] = b[4].replace(r#"xyz="0 0 0.1""#, r#"xyz="0 0""#);
    assert!(matches!(err(&b, "c"), ChainError::BadNumber { .. }));
    let mut b = two_link();
    b[4] = b[4].replace(r#"<axis xyz="0 0 1"/>"#, r#"<axis xyz="0 0 0"/>"#);
    assert!(matches!(err(&b, "c"), ChainError::BadNumber { .. }));
    let mut b = two_link();
    b[4] = b[4].replace(r#"lower="-1""#, r#"lower="2""#);
    assert!(matches!(err(&b, "c"), ChainError::BadLimit { .. }));
    let mut b = two_link();
    b[4] = b[4].replace(
        r#"<limit lower="-1" upper="1" effort="10" velocity="2"/>"#,
        "",
    );
    assert!(matches!(err(&b, "c"), ChainError::Missing { .. }));

    for (bad, why) in [
        (r#"<mass value="-1"/>"#, "negative"),
        (r#"<mass value="nan"/>"#, "finite"),
        (r#"<mass value="inf"/>"#, "finite"),
        (r#"<mass value="-inf"/>"#, "finite"),
    ] {
        let mut b = two_link();
        b[2] = link("c").replace(r#"<mass value="1"/>"#, bad);
        let e = err(&b, "c");
        assert!(e.to_string().contains(why), "{e}");
    }
    let mut b = two_link();
    b[2] = link("c").replace(r#"izz="0.1""#, r#"izz="-0.1""#);
    assert!(matches!(err(&b, "c"), ChainError::InvalidInertial { link, .. } if link == "c"));
    // The triangle inequality is not enforced (published URDFs break it), and the base's
    // inertia, which plays no part, is not checked at all.
    let mut b = two_link();
    b[2] = link("c").replace(r#"izz="0.1""#, r#"izz="0.5""#);
    assert!(Chain::from_urdf_str(&robot(&b), "c").is_ok());
    let mut b = two_link();
    b[0] = link("a").replace(r#"izz="0.1""#, r#"izz="-0.1""#);
    assert!(Chain::from_urdf_str(&robot(&b), "c").is_ok());
    // But a malformed number is an error on any link.
    b[0] = link("a").replace(r#"izz="0.1""#, r#"izz="x""#);
    assert!(matches!(err(&b, "c"), ChainError::BadNumber { .. }));
    let mut b = two_link();
    b[2] = link("c").replace(r#"<mass value="1"/>"#, "");
    assert!(matches!(err(&b, "c"), ChainError::Missing { .. }));

    // No moving joint; and a joint that moves no mass (singular M).
    let b = vec![link("a"), link("b"), joint("f", "fixed", "a", "b")];
    assert!(matches!(err(&b, "b"), ChainError::NoJoints { .. }));
    let b = vec![
        link("a"),
        "<link name=\"b\"/>".into(),
        joint("j1", "revolute", "a", "b"),
    ];
    assert!(matches!(err(&b, "b"), ChainError::SingularMass { joint } if joint == "j1"));
    // A prismatic joint moving a point mass is fine; a revolute joint about it is not.
    let point = r#"<link name="b"><inertial><mass value="1"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>"#;
    let b = vec![link("a"), point.into(), joint("j1", "prismatic", "a", "b")];
    assert!(Chain::from_urdf_str(&robot(&b), "b").is_ok());
    let b = vec![link("a"), point.into(), joint("j1", "revolute", "a", "b")];
    assert!(matches!(err(&b, "b"), ChainError::SingularMass { .. }));

    let mut b = two_link();
    b.push(joint("j9", "revolute", "c", "ghost"));
    assert!(matches!(err(&b, "c"), ChainError::UnknownLink { link, .. } if link == "ghost"));
    let mut b = two_link();
    b.push(link("a"));
    assert!(matches!(err(&b, "c"), ChainError::DuplicateLink(_)));

    let e = Chain::from_urdf_file("/nonexistent/robot.urdf", "c").unwrap_err();
    assert!(e.to_string().contains("/nonexistent/robot.urdf"));
}

/// Issue 23: the tree checks are linear in the links. 100,000 fixed links in a line under one
/// revolute joint read as a 1-joint chain (the former check walked up from every link: quadratic,
/// past 300 s at this size); a chain of more than MAX_JOINTS moving joints is refused before its
/// n × n matrices are made (20,000 joints used to run out of memory).
#[test]
fn deep_trees_read_in_linear_time_and_long_chains_are_refused() {
    let n = 100_000;
    let mut b = vec![
        link("base"),
        link("l0"),
        joint("j", "revolute", "base", "l0"),
    ];
    for k in 1..=n {
        b.push(format!(r#"<link name="l{k}"/>"#));
        b.push(format!(
            r#"<joint name="f{k}" type="fixed"><parent link="l{}"/><child link="l{k}"/></joint>"#,
            k - 1
        ));
    }
    let chain = Chain::from_urdf_str(&robot(&b), &format!("l{n}")).unwrap();
    assert_eq!(chain.n(), 1);

    let long = eka_chain::chain::MAX_JOINTS + 1;
    let mut b = vec![link("l0")];
    for k in 1..=long {
        b.push(link(&format!("l{k}")));
        b.push(joint(
            &format!("j{k}"),
            "revolute",
            &format!("l{}", k - 1),
            &format!("l{k}"),
        ));
    }
    let e = err(&b, &format!("l{long}"));
    assert!(
        matches!(e, ChainError::TooManyJoints { n, .. } if n == long),
        "{e}"
    );
    assert!(e.to_string().contains("257 moving joints"), "{e}");
}
