//! `eka-fmu tips`: the listing of a folder of URDFs ([`eka_fmu::list_tips`]), on a tree written
//! here, and the warning of an under-actuated chain ([`eka_fmu::under_actuated`]).

use eka_chain::Task;
use eka_fmu::{Tip, Tips, format_tips, list_tips, tips_of, under_actuated};
use std::path::{Path, PathBuf};
use std::process::Command;

fn link(name: &str) -> String {
    format!(
        r#"<link name="{name}"><inertial><origin xyz="0 0 0.1"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>"#
    )
}

fn joint(name: &str, kind: &str, parent: &str, child: &str, extra: &str) -> String {
    let limit = if kind == "fixed" {
        ""
    } else {
        r#"<limit lower="-2" upper="2" effort="10" velocity="2"/>"#
    };
    format!(
        r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>{limit}{extra}</joint>"#
    )
}

/// A branching tree: base → l1 → l2 (2 joints), then branch a (one more joint, then a fixed
/// joint to the leaf `tip_a`: 3 joints), branch b (4 more: `b6`, 6 joints), a finger that mimics
/// a joint (refused), a 1-joint wheel on the base and a camera fixed to it (both too short), and
/// a 2-joint branch of zero reach (its second joint and tip at the first's origin: refused, as
/// `eka-fmu robot` refuses its tables).
fn tree() -> String {
    let links = [
        "base", "l1", "l2", "a3", "tip_a", "b3", "b4", "b5", "b6", "finger", "wheel", "camera",
        "z1", "z2",
    ];
    let joints = [
        joint("j1", "revolute", "base", "l1", ""),
        joint("j2", "revolute", "l1", "l2", ""),
        joint("ja", "revolute", "l2", "a3", ""),
        joint("ja_tip", "fixed", "a3", "tip_a", ""),
        joint("jb3", "revolute", "l2", "b3", ""),
        joint("jb4", "continuous", "b3", "b4", ""),
        joint("jb5", "revolute", "b4", "b5", ""),
        joint("jb6", "prismatic", "b5", "b6", ""),
        joint("jf", "prismatic", "l2", "finger", r#"<mimic joint="j2"/>"#),
        joint("jw", "continuous", "base", "wheel", ""),
        joint("jc", "fixed", "base", "camera", ""),
        joint("jz1", "revolute", "base", "z1", ""),
        joint("jz2", "revolute", "z1", "z2", "").replace("0 0 0.2", "0 0 0"),
    ];
    let body: String = links.iter().map(|l| link(l)).chain(joints).collect();
    format!("<?xml version=\"1.0\"?>\n<robot name=\"tree\">{body}</robot>\n")
}

/// A fresh folder under cargo's temporary folder for the tests (target/tmp), removed on drop.
struct Folder(PathBuf);
impl Folder {
    fn new(name: &str) -> Self {
        let p =
            Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        Folder(p)
    }
}
impl Drop for Folder {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn tip(link: &str, joints: usize, task: Task) -> Tip {
    Tip {
        link: link.into(),
        joints,
        task,
    }
}

#[test]
fn a_tree_lists_its_leaves_of_two_or_more_joints_with_the_task_that_fits() {
    let Tips { tips, refused } = tips_of(&tree()).unwrap();
    assert_eq!(
        tips,
        [tip("tip_a", 3, Task::Position), tip("b6", 6, Task::Pose)],
        "wheel (1 joint) and camera (0) are not listed"
    );
    assert_eq!(refused.len(), 2, "{refused:?}");
    assert_eq!(refused[0].0, "finger");
    assert!(refused[0].1.contains("mimic"), "{}", refused[0].1);
    assert_eq!(refused[1].0, "z2");
    assert!(refused[1].1.contains("\"R_model\""), "{}", refused[1].1);
}

#[test]
fn a_folder_is_walked_for_urdf_files_and_each_unusable_file_gets_its_reason() {
    let f = Folder::new("eka-fmu-tips");
    let sub = f.0.join("robots/tree_description/urdf");
    std::fs::create_dir_all(&sub).unwrap();
    std::fs::create_dir_all(f.0.join("empty")).unwrap();
    std::fs::write(sub.join("tree.urdf"), tree()).unwrap();
    std::fs::write(sub.join("notes.txt"), "not a URDF").unwrap();
    std::fs::write(
        f.0.join("broken.urdf"),
        "<robot name=\"b\"><link name=\"a\">",
    )
    .unwrap();
    let two_roots = format!("<robot name=\"t\">{}{}</robot>", link("a"), link("b"));
    std::fs::write(f.0.join("robots/two_roots.urdf"), two_roots).unwrap();

    let rows = list_tips(&f.0).unwrap();
    let paths: Vec<_> = rows
        .iter()
        .map(|r| r.path.strip_prefix(&f.0).unwrap().to_owned())
        .collect();
    assert_eq!(
        paths,
        [
            PathBuf::from("broken.urdf"),
            "robots/tree_description/urdf/tree.urdf".into(),
            "robots/two_roots.urdf".into()
        ]
    );
    assert!(
        rows[0]
            .tips
            .as_ref()
            .unwrap_err()
            .starts_with("malformed XML"),
        "{:?}",
        rows[0].tips
    );
    assert_eq!(rows[1].tips.as_ref().unwrap().tips.len(), 2);
    assert!(
        rows[2]
            .tips
            .as_ref()
            .unwrap_err()
            .contains("several root links (a, b)")
    );

    let text = format_tips(&f.0, &rows);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines[0],
        format!(
            "{}: 3 URDF files, 1 with a tip of 2 or more moving joints",
            f.0.display()
        )
    );
    assert_eq!(lines[1], "robots/tree_description/urdf/tree.urdf");
    assert_eq!(
        lines[2].split_whitespace().collect::<Vec<_>>(),
        ["tip_a", "3", "joints", "position"]
    );
    assert_eq!(
        lines[3].split_whitespace().collect::<Vec<_>>(),
        ["b6", "6", "joints", "pose"]
    );
    assert!(
        lines[4].starts_with("  not usable: finger: joint `jf`"),
        "{}",
        lines[4]
    );
    assert!(lines[4].ends_with("(and 1 more leaf)"), "{}", lines[4]);
    assert!(
        lines[5].starts_with("cannot use broken.urdf: malformed XML"),
        "{}",
        lines[5]
    );
    assert!(lines[6].starts_with("cannot use robots/two_roots.urdf: the URDF has several root"));
    assert!(lines[7].starts_with("a pair of one: eka-fmu robot"));
    assert_eq!(lines.len(), 8, "{text}");

    // The executable prints the same, and refuses a folder it cannot read in one line.
    let exe = env!("CARGO_BIN_EXE_eka-fmu");
    let out = Command::new(exe).arg("tips").arg(&f.0).output().unwrap();
    assert!(out.status.success());
    assert_eq!(String::from_utf8(out.stdout).unwrap(), text);
    let out = Command::new(exe)
        .arg("tips")
        .arg(f.0.join("nowhere"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.starts_with("eka-fmu: ") && err.contains("nowhere") && err.lines().count() == 1,
        "{err}"
    );
}

#[test]
fn a_chain_with_fewer_joints_than_the_task_has_degrees_of_freedom_is_warned_of() {
    let robot = |tip: &str, task: &str| {
        eka_models::robot::Robot::from_urdf_str(&tree(), tip, task, "T").unwrap()
    };
    let w = under_actuated(&robot("wheel", "pose")).expect("1 joint, pose");
    assert!(
        w.contains("from `base` to `wheel` has 1 moving joint, fewer than the 6 degrees of freedom of the pose task")
            && w.contains("least-squares"),
        "{w}"
    );
    let w = under_actuated(&robot("l2", "position")).expect("2 joints, position");
    assert!(w.contains("has 2 moving joints, fewer than the 3"), "{w}");
    assert!(
        under_actuated(&robot("tip_a", "pose")).is_some(),
        "3 joints, pose"
    );
    for (tip, task) in [
        ("tip_a", "position"),
        ("b6", "pose"),
        ("l2", "planar"),
        ("b6", "position"),
    ] {
        assert_eq!(under_actuated(&robot(tip, task)), None, "{tip} {task}");
    }
}
