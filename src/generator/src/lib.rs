//! eka-fmu: a robot's FMU pair from its URDF, with no compiler (issue 19).
//!
//! The executable carries the generic robot libraries of every platform it was built with
//! ([`LIBRARIES`], embedded by build.rs). `eka-fmu robot` reads the URDF, checks everything
//! (the URDF's elements and rules, the tip, the task, the name, the libraries) before it writes
//! anything, then writes `<Name>Allocator` and `<Name>Arm`: each FMU's modelDescription.xml
//! (generated from the model's table, as every FMU of the project), the URDF exactly as given
//! and robot.txt in `resources/`, and the same generic library bytes for every robot under
//! `binaries/<platform>/`, for FMI 2.0 or FMI 3.0 (`--fmi 3`: the 3.0 XML with arrays, the
//! platform tuples, the 3.0 libraries). The GUID (instantiationToken) of each is derived from its
//! table, robot.txt and the URDF ([`eka_models::robot::RobotDescription::salt`]): the library
//! derives it again from the resources at instantiation and refuses an FMU whose resources were
//! edited.

use eka_models::robot::{
    MAX_URDF_BYTES, RESOURCE_DESCRIPTION, RESOURCE_URDF, RobotDescription, Side,
};
use eka_tools::package::{File, write_fmu};
pub use eka_tools::package::{extension, fmi3_platform};
use std::path::{Path, PathBuf};

/// The generic libraries of one platform; `None` where the platform has none for a standard
/// (aarch64 Linux in FMI 2.0, whose one 64-bit Linux folder holds the x86-64 library).
pub struct Library {
    /// The FMI 2.0 platform folder (`binaries/<platform>/`), or the FMI 3.0 platform tuple of a
    /// platform FMI 2.0 has no folder for.
    pub platform: &'static str,
    /// FMI 2.0.
    pub allocator: Option<&'static [u8]>,
    pub arm: Option<&'static [u8]>,
    /// FMI 3.0.
    pub allocator3: Option<&'static [u8]>,
    pub arm3: Option<&'static [u8]>,
}

impl Library {
    /// The library of one side for one standard, if the platform has one.
    pub fn bytes(&self, side: Side, fmi: u8) -> Option<&'static [u8]> {
        match (side, fmi) {
            (Side::Allocator, 3) => self.allocator3,
            (Side::Arm, 3) => self.arm3,
            (Side::Allocator, _) => self.allocator,
            (Side::Arm, _) => self.arm,
        }
    }
}

include!(concat!(env!("OUT_DIR"), "/libraries.rs"));

/// What `eka-fmu robot` was asked for.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotRequest {
    pub urdf: PathBuf,
    pub tip: String,
    pub task: String,
    pub name: String,
    /// The allocator's sample period (s) its defaults are derived for; `None`: 1 ms.
    pub ts: Option<f64>,
    /// 2 or 3.
    pub fmi: u8,
    pub out: Option<PathBuf>,
    pub ssp: bool,
    /// Only check the inputs; write nothing.
    pub check: bool,
}

/// The usage text.
pub const USAGE: &str = "usage:
  eka-fmu robot --urdf <file> --tip <link> --task <planar|position|pose> --name <Name>
                [--ts <s>] [--fmi 2|3] [--out <dir>] [--ssp] [--check]
      the FMU pair <Name>Allocator.fmu and <Name>Arm.fmu of the chain of <file> from its root
      to <link> (FMI 2.0 into target/fmu by default); --ts the allocator's sample period, from
      which its defaults are derived (T_v = 1.25 Ts; default 0.001); --ssp also
      <Name>System.ssp, the pair connected (FMI 2.0 only); --check reads and checks
      everything and writes nothing
  eka-fmu tips <folder>
      every *.urdf below <folder>, each with its tips worth a pair: the leaf links whose chain
      from the root has 2 or more moving joints and passes every check of `robot`, with the
      joints and the task that fits (pose from 6 joints, else position); and the files that
      give no chain, with the reason
  eka-fmu platforms [--fmi 3]
      the platforms whose libraries this executable carries for FMI 2.0 pairs (folder names),
      or with --fmi 3 for FMI 3.0 pairs (platform tuples)";

impl RobotRequest {
    /// The options after `robot`; every option once, every required one given.
    pub fn parse(args: &[String]) -> Result<Self, String> {
        let (mut urdf, mut tip, mut task, mut name, mut fmi, mut out, mut ts) =
            (None, None, None, None, None, None, None);
        let (mut ssp, mut check) = (false, false);
        let mut it = args.iter();
        while let Some(a) = it.next() {
            let slot = match a.as_str() {
                "--urdf" => &mut urdf,
                "--tip" => &mut tip,
                "--task" => &mut task,
                "--name" => &mut name,
                "--fmi" => &mut fmi,
                "--out" => &mut out,
                "--ts" => &mut ts,
                "--ssp" => {
                    ssp = true;
                    continue;
                }
                "--check" => {
                    check = true;
                    continue;
                }
                other => return Err(format!("unknown option `{other}`\n{USAGE}")),
            };
            let value = it.next().ok_or_else(|| format!("{a} needs a value"))?;
            if slot.replace(value.clone()).is_some() {
                return Err(format!("{a} is given twice"));
            }
        }
        let need = |v: Option<String>, o: &str| v.ok_or_else(|| format!("{o} is missing\n{USAGE}"));
        let fmi = match fmi.as_deref() {
            None | Some("2") => 2,
            Some("3") => 3,
            Some(v) => return Err(format!("--fmi {v}: 2 or 3")),
        };
        let ts = ts
            .map(|t| {
                t.parse::<f64>()
                    .map_err(|_| format!("--ts {t}: not a number"))
            })
            .transpose()?;
        Ok(RobotRequest {
            urdf: need(urdf, "--urdf")?.into(),
            tip: need(tip, "--tip")?,
            task: need(task, "--task")?,
            name: need(name, "--name")?,
            ts,
            fmi,
            out: out.map(PathBuf::from),
            ssp,
            check,
        })
    }

    /// The output directory: `--out`, else target/fmu (FMI 2.0) or target/fmu3 (FMI 3.0).
    pub fn out_dir(&self) -> PathBuf {
        self.out.clone().unwrap_or_else(|| {
            if self.fmi == 3 {
                "target/fmu3"
            } else {
                "target/fmu"
            }
            .into()
        })
    }
}

/// One FMU to write: its identifier, files and table.
pub struct Fmu {
    pub id: String,
    pub guid: String,
    pub files: Vec<File>,
    pub info: eka_fmi2::ModelInfo,
}

/// The pair of a request: the allocator's FMU, then the arm's, and the robot they are made of.
pub struct Pair {
    pub fmus: [Fmu; 2],
    pub robot: std::sync::Arc<eka_models::robot::Robot>,
}

/// The pair of `req` with `libs`, every check made; nothing written.
pub fn robot_pair(req: &RobotRequest, libs: &[Library]) -> Result<Pair, String> {
    let path = req.urdf.display().to_string();
    let len = std::fs::metadata(&req.urdf)
        .map_err(|e| format!("{path}: {e}"))?
        .len();
    if len > MAX_URDF_BYTES {
        return Err(format!(
            "{path}: {len} bytes, more than the {MAX_URDF_BYTES} a robot FMU reads"
        ));
    }
    let urdf = std::fs::read_to_string(&req.urdf).map_err(|e| format!("{path}: {e}"))?;
    let d = RobotDescription {
        urdf,
        tip: req.tip.clone(),
        task: req.task.clone(),
        name: req.name.clone(),
        ts: req.ts,
    };
    let robot = std::sync::Arc::new(d.robot().map_err(|e| format!("{path}: {e}"))?);
    let [alloc_info, arm_info] = tables(&robot).map_err(|e| format!("{path}: {e}"))?;
    for side in [Side::Allocator, Side::Arm] {
        let id = robot.id(side);
        if eka_models::find(&id).is_some() {
            return Err(format!(
                "NAME `{}`: {id} is a model `make fmus` ships; choose another name",
                req.name
            ));
        }
    }
    if req.ssp && req.fmi == 3 {
        return Err(
            "--ssp with --fmi 3: an SSP 1.0 system is of FMI 2.0 pairs (SSP 1.0's connectors \
             are scalars, and fmpy's simulate_ssp loads FMI 1.0 and 2.0 components only)"
                .into(),
        );
    }
    if libs.is_empty() {
        return Err(
            "this eka-fmu carries no robot libraries (it was built by a plain cargo \
                    build before them): build it with `make fmus`"
                .into(),
        );
    }
    let salt = d.salt();
    let fmus = [(Side::Allocator, alloc_info), (Side::Arm, arm_info)].map(|(side, info)| {
        let (guid, xml) = if req.fmi == 3 {
            let token = eka_fmi3::xml::salted_token(&info, Some(&salt));
            let xml = eka_fmi3::xml::model_description_with_token(&info, &token);
            (token, xml)
        } else {
            let guid = eka_fmi2::xml::salted_guid(&info, Some(&salt));
            let xml = eka_fmi2::xml::model_description_with_guid(&info, &guid);
            (guid, xml)
        };
        let id = info.model_identifier.to_string();
        let mut files: Vec<File> = vec![
            ("modelDescription.xml".into(), xml.into_bytes()),
            (
                format!("resources/{RESOURCE_URDF}"),
                d.urdf.clone().into_bytes(),
            ),
            (
                format!("resources/{RESOURCE_DESCRIPTION}"),
                d.text().into_bytes(),
            ),
        ];
        for l in libs {
            let Some(bytes) = l.bytes(side, req.fmi) else {
                continue;
            };
            let folder = if req.fmi == 3 {
                fmi3_platform(l.platform)
            } else {
                l.platform
            };
            let file = format!("binaries/{folder}/{id}.{}", extension(l.platform));
            files.push((file, bytes.to_vec()));
        }
        Fmu {
            id,
            guid,
            files,
            info,
        }
    });
    Ok(Pair { fmus, robot })
}

/// The tables of the robot's two FMUs, allocator and arm, each checked as every FMU's table is
/// ([`eka_fmi2::validate_info`]). A table is refused, not written, when a default computed from
/// the chain falls outside its variable's range: a chain of zero reach (its joints' origins and
/// the tip at one point, as the Panda cut at `panda_link2`) gives R_model = 0.
pub fn tables(robot: &eka_models::robot::Robot) -> Result<[eka_fmi2::ModelInfo; 2], String> {
    let check = |side| {
        let info = robot.info(side);
        eka_fmi2::validate_info(&info).map(|()| info).map_err(|p| {
            format!(
                "the chain from `{}` to `{}` gives {} a table that is not valid: {}",
                robot.chain.root_link(),
                robot.chain.tip_link(),
                robot.id(side),
                p.join("; ")
            )
        })
    };
    Ok([check(Side::Allocator)?, check(Side::Arm)?])
}

/// Writes both FMUs of the pair into `out`; their paths, sizes and GUIDs.
pub fn write_pair(pair: &Pair, out: &Path) -> Result<Vec<(PathBuf, usize, String)>, String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    pair.fmus
        .iter()
        .map(|f| write_fmu(out, &f.id, &f.files).map(|(p, n)| (p, n, f.guid.clone())))
        .collect()
}

/// Communication steps per allocator sample in a robot's system: its step is Ts/4. SSP 1.0 names
/// no master, and the importers' masters are Jacobi (libcosim, ecos, fmpy's simulate_ssp), which
/// hand τ to the arm one communication step late. At a step of Ts the Panda's pose loop does not
/// settle under that delay (a limit cycle 8 mm wide through fmpy and libcosim, as the UR10's pose
/// loop: 4.9 mm), where the position loops of the UR5, UR10 and the 4-joint arm reach their
/// targets; at Ts/2 the Panda still cycles (5 mm), at Ts/4 every one of them ends within 1e-13 m
/// (docs/robots.md).
pub const SYSTEM_STEPS_PER_SAMPLE: u32 = 4;

/// The fraction of each joint's half range by which the system's target configuration lies
/// above the midpoint, where the arm starts ([`system_target`]).
pub const SYSTEM_TARGET_FRACTION: f64 = 0.25;

/// The target of a robot's system: the task's value at the configuration q* that puts every
/// joint a quarter of its half range above its midpoint (a continuous joint's range counted as
/// [−π, π]). The arm starts at rest at the midpoints, so q* is reachable and inside the limits,
/// away from them. Returns (q*, y*).
pub fn system_target(robot: &eka_models::robot::Robot) -> (Vec<f64>, Vec<f64>) {
    let q: Vec<f64> = robot
        .chain
        .joints()
        .iter()
        .map(|j| {
            let l = &j.limits;
            let half = if l.lower.is_finite() && l.upper.is_finite() {
                0.5 * (l.upper - l.lower)
            } else {
                std::f64::consts::PI
            };
            l.midpoint() + SYSTEM_TARGET_FRACTION * half
        })
        .collect();
    let mut kin = eka_chain::Kinematics::new(&robot.chain);
    kin.update(&robot.chain, &q);
    let mut y = vec![0.0; robot.task.output_dim()];
    robot.task.output(&kin, &mut y);
    (q, y)
}

/// Writes `<Name>System.ssp` into `out`: the pair as written by [`write_pair`] (read back from
/// `out`), connected by name, the arm at rest at its start q0 and the allocator's target
/// [`system_target`], for the allocator's DefaultExperiment; its path and size.
pub fn write_system(pair: &Pair, name: &str, out: &Path) -> Result<(PathBuf, usize), String> {
    let [alloc, arm] = &pair.fmus;
    let read = |f: &Fmu| {
        let path = out.join(format!("{}.fmu", f.id));
        std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))
    };
    let (alloc_fmu, arm_fmu) = (read(alloc)?, read(arm)?);
    let (q, y) = system_target(&pair.robot);
    let description = format!(
        "EKF allocator (Evain et al., ACC 2016) driving {name} from rest at the midpoints of its \
         joint limits to its {} target at q* = midpoints + {SYSTEM_TARGET_FRACTION} half ranges: \
         q* = [{}]",
        pair.robot.task.name(),
        q.iter()
            .map(|x| format!("{x:.6}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let y_ref = y
        .iter()
        .enumerate()
        .map(|(i, v)| (format!("y_ref[{}]", i + 1), *v))
        .collect();
    let system_name = format!("{name}System");
    let system = eka_tools::ssp::System {
        name: &system_name,
        description: &description,
        tool: "eka-fmu robot --ssp (src/generator)",
        components: [
            eka_tools::ssp::Component {
                name: &arm.id,
                info: &arm.info,
                fmu: &arm_fmu,
                bound: vec![],
            },
            eka_tools::ssp::Component {
                name: &alloc.id,
                info: &alloc.info,
                fmu: &alloc_fmu,
                bound: y_ref,
            },
        ],
        stop_time: alloc.info.default_experiment.stop_time,
        steps_per_sample: SYSTEM_STEPS_PER_SAMPLE,
    };
    let path = out.join(format!("{system_name}.ssp"));
    let len = eka_tools::ssp::write(&system, &path)?;
    Ok((path, len))
}

/// A warning for a chain with fewer moving joints than its task has degrees of freedom, or
/// `None`. Such a pair is written (a 2-joint arm on a position task, a 5-joint one on a pose
/// task, are legitimate machines), but it reaches only the targets of its n-dimensional
/// workspace: elsewhere the allocator's iteration settles where its weighted task error is
/// least, which is not the target the user gave.
pub fn under_actuated(robot: &eka_models::robot::Robot) -> Option<String> {
    let (n, m) = (robot.chain.n(), robot.task.error_dim());
    (n < m).then(|| {
        format!(
            "warning: the chain from `{}` to `{}` has {n} moving joint{}, fewer than the {m} \
             degrees of freedom of the {} task: the allocator is under-actuated and, for a target \
             the chain cannot reach exactly, converges to the least-squares point of the task \
             error, not to the target",
            robot.chain.root_link(),
            robot.chain.tip_link(),
            if n == 1 { "" } else { "s" },
            robot.task.name()
        )
    })
}

/// The fewest moving joints a tip's chain needs to be listed by [`list_tips`].
pub const MIN_TIP_JOINTS: usize = 2;

/// A tip worth using: a leaf link whose chain from the URDF's root passes every check of
/// `eka-fmu robot`, with its moving joints and the task that fits them (pose from 6 joints on,
/// else position).
#[derive(Clone, Debug, PartialEq)]
pub struct Tip {
    pub link: String,
    pub joints: usize,
    pub task: eka_chain::Task,
}

/// What a URDF gives: its tips, and the leaves whose chains `eka-fmu robot` would refuse (the
/// leaf, the reason).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tips {
    pub tips: Vec<Tip>,
    pub refused: Vec<(String, String)>,
}

/// One URDF file's [`Tips`], or why the file gives no chain at all.
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfTips {
    pub path: PathBuf,
    pub tips: Result<Tips, String>,
}

/// The tips of a URDF text: for every leaf link (a link that is no joint's parent) whose chain
/// from the root has at least [`MIN_TIP_JOINTS`] moving joints. A fault of the tree itself (a
/// cycle, several roots, ...) or of the XML is the error.
pub fn tips_of(xml: &str) -> Result<Tips, String> {
    use eka_chain::{ChainError as E, Task};
    let robot = eka_chain::urdf::parse(xml).map_err(|e| e.to_string())?;
    let parents: std::collections::HashSet<&str> =
        robot.joints.iter().map(|j| j.parent.as_str()).collect();
    let mut out = Tips::default();
    for leaf in robot
        .links
        .iter()
        .filter(|l| !parents.contains(l.name.as_str()))
    {
        let chain = match eka_chain::Chain::from_robot(&robot, None, &leaf.name) {
            Ok(c) => c,
            Err(
                e @ (E::DuplicateLink(_)
                | E::DuplicateJoint(_)
                | E::UnknownLink { .. }
                | E::SeveralParents { .. }
                | E::Cycle(_)
                | E::SeveralRoots(_)
                | E::NoRoot),
            ) => return Err(e.to_string()),
            Err(E::NoJoints { .. }) => continue,
            Err(e) => {
                out.refused.push((leaf.name.clone(), e.to_string()));
                continue;
            }
        };
        if chain.n() < MIN_TIP_JOINTS {
            continue;
        }
        // Every check of `eka-fmu robot` on the chain: its ranges, then both FMUs' tables.
        let (joints, task) = (
            chain.n(),
            if chain.n() >= 6 {
                Task::Pose
            } else {
                Task::Position
            },
        );
        let checked = eka_chain::robot::check_ranges(&chain).and_then(|()| {
            let name = "Robot".into();
            tables(&eka_models::robot::Robot {
                name,
                chain,
                task,
                ts: eka_models::robot::default_ts(),
            })
        });
        match checked {
            Ok(_) => out.tips.push(Tip {
                link: leaf.name.clone(),
                joints,
                task,
            }),
            Err(e) => out.refused.push((leaf.name.clone(), e)),
        }
    }
    Ok(out)
}

/// Every `*.urdf` below `dir` (symbolic links not followed), sorted, with its tips ([`tips_of`]).
/// Only an unreadable `dir` is an error; a file or subfolder that cannot be read is a row.
pub fn list_tips(dir: &Path) -> Result<Vec<UrdfTips>, String> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let entries = match std::fs::read_dir(&d) {
            Ok(e) => e,
            Err(e) if d == dir => return Err(format!("{}: {e}", dir.display())),
            Err(e) => {
                out.push(UrdfTips {
                    path: d,
                    tips: Err(e.to_string()),
                });
                continue;
            }
        };
        for entry in entries.flatten() {
            let path = entry.path();
            match entry.file_type() {
                Ok(t) if t.is_dir() => stack.push(path),
                Ok(t) if t.is_file() && path.extension().is_some_and(|x| x == "urdf") => {
                    let tips = read_urdf(&path).and_then(|xml| tips_of(&xml));
                    out.push(UrdfTips { path, tips });
                }
                _ => {}
            }
        }
    }
    out.sort_by(|a, b| a.path.cmp(&b.path));
    Ok(out)
}

/// A URDF's text, refused as `eka-fmu robot` refuses it: too large, unreadable, not UTF-8.
fn read_urdf(path: &Path) -> Result<String, String> {
    let len = std::fs::metadata(path).map_err(|e| e.to_string())?.len();
    if len > MAX_URDF_BYTES {
        return Err(format!(
            "{len} bytes, more than the {MAX_URDF_BYTES} a robot FMU reads"
        ));
    }
    std::fs::read_to_string(path).map_err(|e| e.to_string())
}

/// The text `eka-fmu tips` prints for `dir`: each URDF (relative to `dir`) and its tips, one a
/// line; the count of leaves refused with the first reason; then the files that give no chain,
/// one a line with the reason; and how to make a pair of a tip.
pub fn format_tips(dir: &Path, rows: &[UrdfTips]) -> String {
    use std::fmt::Write;
    let rel = |p: &Path| p.strip_prefix(dir).unwrap_or(p).display().to_string();
    let with_tips = rows
        .iter()
        .filter(|r| r.tips.as_ref().is_ok_and(|t| !t.tips.is_empty()))
        .count();
    let mut s = format!(
        "{}: {} URDF files, {with_tips} with a tip of {MIN_TIP_JOINTS} or more moving joints\n",
        dir.display(),
        rows.len()
    );
    for r in rows {
        let Ok(Tips { tips, refused }) = &r.tips else {
            continue;
        };
        let _ = writeln!(s, "{}", rel(&r.path));
        if tips.is_empty() {
            let _ = writeln!(s, "  (no tip of {MIN_TIP_JOINTS} or more moving joints)");
        }
        let width = tips.iter().map(|t| t.link.len()).max().unwrap_or(0);
        for t in tips {
            let (link, n, task) = (&t.link, t.joints, t.task.name());
            let _ = writeln!(s, "  {link:<width$}  {n:>2} joints  {task}");
        }
        if let Some((leaf, why)) = refused.first() {
            let more = match refused.len() {
                1 => String::new(),
                2 => " (and 1 more leaf)".into(),
                k => format!(" (and {} more leaves)", k - 1),
            };
            let _ = writeln!(s, "  not usable: {leaf}: {why}{more}");
        }
    }
    for r in rows {
        if let Err(e) = &r.tips {
            let _ = writeln!(s, "cannot use {}: {e}", rel(&r.path));
        }
    }
    s.push_str(
        "a pair of one: eka-fmu robot --urdf <file> --tip <link> --task <task> --name <Name> \
         (or make robot-fmus URDF=... TIP=... TASK=... NAME=...)\n",
    );
    s
}
