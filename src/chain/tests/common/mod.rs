//! Shared by the integration tests: a deterministic generator and random URDFs.

#![allow(dead_code)]

use std::fmt::Write;

/// A small linear congruential generator (deterministic tests, no dependency).
pub struct Lcg(pub u64);

impl Lcg {
    pub fn next_f64(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }

    pub fn below(&mut self, n: usize) -> usize {
        ((self.next_f64() * n as f64) as usize).min(n - 1)
    }

    pub fn vec3(&mut self, s: f64) -> [f64; 3] {
        [
            self.uniform(-s, s),
            self.uniform(-s, s),
            self.uniform(-s, s),
        ]
    }
}

fn v3(x: [f64; 3]) -> String {
    format!("{:?} {:?} {:?}", x[0], x[1], x[2])
}

/// An `<inertial>` with a random mass, centre of mass, principal moments (triangle inequality
/// kept) and a rotated inertial frame.
pub fn inertial(rng: &mut Lcg) -> String {
    let (a, b, c) = (
        rng.uniform(0.1, 0.2),
        rng.uniform(0.1, 0.2),
        rng.uniform(0.1, 0.2),
    );
    let rpy = rng.vec3(3.0);
    let r = nalgebra::Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]);
    // Principal moments in the inertial frame rotated once more, so that products of inertia
    // appear in the URDF too.
    let d = nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(a, b, c));
    let i = r.matrix() * d * r.matrix().transpose();
    let rpy2 = rng.vec3(3.0);
    let [ixx, ixy, ixz, iyy, iyz, izz] = eka_chain::urdf::inertia_entries(&i);
    format!(
        "<inertial><origin xyz=\"{}\" rpy=\"{}\"/><mass value=\"{:?}\"/><inertia ixx=\"{ixx:?}\" ixy=\"{ixy:?}\" ixz=\"{ixz:?}\" iyy=\"{iyy:?}\" iyz=\"{iyz:?}\" izz=\"{izz:?}\"/></inertial>",
        v3(rng.vec3(0.2)),
        v3(rpy2),
        rng.uniform(0.5, 3.0),
    )
}

/// Appends the link `link` with a random `<inertial>` and the joint `joint` of type `kind` from
/// `parent` to it at a random origin, `tail` (its axis and limit, if any) closing the joint.
fn link_and_joint(
    s: &mut String,
    rng: &mut Lcg,
    [link, joint, kind, parent]: [&str; 4],
    tail: &str,
) {
    let inertial = inertial(rng);
    let (xyz, rpy) = (v3(rng.vec3(0.5)), v3(rng.vec3(3.0)));
    writeln!(
        s,
        "<link name=\"{link}\">{inertial}</link>\n<joint name=\"{joint}\" type=\"{kind}\"><parent link=\"{parent}\"/><child link=\"{link}\"/><origin xyz=\"{xyz}\" rpy=\"{rpy}\"/>{tail}</joint>"
    )
    .unwrap();
}

/// A random chain of `n` moving joints (revolute, continuous and prismatic, random axes and
/// origins), a fixed joint inside it, a side branch hanging off the first link (a revolute joint
/// and a prismatic one, which sit at 0), and a fixed tip link `tip`. `branch_kind` is the type of
/// the branch's first joint.
pub fn random_urdf(rng: &mut Lcg, n: usize, branch_kind: &str) -> String {
    let mut s = String::from("<?xml version=\"1.0\"?>\n<robot name=\"random\">\n");
    writeln!(s, "<link name=\"base\">{}</link>", inertial(rng)).unwrap();
    let mut parent = "base".to_string();
    for i in 1..=n {
        let kind = ["revolute", "continuous", "prismatic"][rng.below(3)];
        let axis = rng.vec3(1.0);
        let axis = [axis[0] * 2.0, axis[1] * 2.0, axis[2] * 2.0 + 0.3];
        let limit = match kind {
            "prismatic" => "<limit lower=\"-0.3\" upper=\"0.4\" effort=\"50\" velocity=\"1\"/>",
            "revolute" => "<limit lower=\"-2.5\" upper=\"2\" effort=\"80\" velocity=\"2\"/>",
            _ => "",
        };
        let (link, axis) = (format!("l{i}"), v3(axis));
        let tail = format!("<axis xyz=\"{axis}\"/>{limit}");
        link_and_joint(&mut s, rng, [&link, &format!("j{i}"), kind, &parent], &tail);
        parent = link;
        if i == 2 {
            // A fixed joint inside the chain, to a link with mass.
            link_and_joint(&mut s, rng, ["l2b", "f2", "fixed", "l2"], "");
            parent = "l2b".into();
        }
    }
    let limit = "<limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/>";
    let branch = [
        ("br", "jb", branch_kind, "l1", "0 1 0"),
        ("br2", "jb2", "prismatic", "br", "1 0 0"),
    ];
    for (link, joint, kind, parent, axis) in branch {
        let tail = format!("<axis xyz=\"{axis}\"/>{limit}");
        link_and_joint(&mut s, rng, [link, joint, kind, parent], &tail);
    }
    writeln!(
        s,
        "<link name=\"tip\"/>\n<joint name=\"ft\" type=\"fixed\"><parent link=\"{parent}\"/><child link=\"tip\"/><origin xyz=\"{}\" rpy=\"{}\"/></joint>\n</robot>",
        v3(rng.vec3(0.3)),
        v3(rng.vec3(3.0))
    )
    .unwrap();
    s
}

/// A configuration within the limits (continuous joints in [−π, π]).
pub fn random_q(rng: &mut Lcg, chain: &eka_chain::Chain) -> Vec<f64> {
    chain
        .joints()
        .iter()
        .map(|j| {
            let lo = if j.limits.lower.is_finite() {
                j.limits.lower
            } else {
                -std::f64::consts::PI
            };
            let hi = if j.limits.upper.is_finite() {
                j.limits.upper
            } else {
                std::f64::consts::PI
            };
            rng.uniform(lo, hi)
        })
        .collect()
}

pub fn random_vec(rng: &mut Lcg, n: usize, s: f64) -> Vec<f64> {
    (0..n).map(|_| rng.uniform(-s, s)).collect()
}

/// The paper's planar 3-link arm (§IV-B: three beams of 0.4 m, uniform of density ρ = 3.39 kg/m).
pub const L: f64 = 0.4;
pub const RHO: f64 = 3.39;

/// Joints about z in the xy plane, each link a uniform rod along its x axis: mass ρ l, centre at
/// l/2, I_zz = I_yy = m l²/12 about it and I_xx = 0 (a thin rod); the tip 0.4 along the last link.
pub fn planar_urdf() -> String {
    let m = RHO * L;
    let i = m * L * L / 12.0;
    let mut s = String::from("<robot name=\"planar3\"><link name=\"base\"/>");
    let mut parent = "base".to_string();
    for k in 1..=3 {
        let x = if k == 1 { 0.0 } else { L };
        s += &format!(
            "<link name=\"link{k}\"><inertial><origin xyz=\"{:?} 0 0\"/><mass value=\"{m:?}\"/><inertia ixx=\"0\" ixy=\"0\" ixz=\"0\" iyy=\"{i:?}\" iyz=\"0\" izz=\"{i:?}\"/></inertial></link>\
             <joint name=\"q{k}\" type=\"continuous\"><parent link=\"{parent}\"/><child link=\"link{k}\"/><origin xyz=\"{x:?} 0 0\"/><axis xyz=\"0 0 1\"/></joint>",
            L / 2.0
        );
        parent = format!("link{k}");
    }
    s += &format!(
        "<link name=\"tip\"/><joint name=\"tool\" type=\"fixed\"><parent link=\"link3\"/><child link=\"tip\"/><origin xyz=\"{L:?} 0 0\"/></joint></robot>"
    );
    s
}
