//! `<Name>Allocator` and `<Name>Arm`: the paper's loop and the rigid-body arm for any serial chain
//! of a URDF (issue 10), as co-simulation slaves. Each is built at run time from a [`Robot`] (a
//! [`Chain`], a [`Task`] and a name). The generic libraries of src/robots/ read the robot from
//! their FMU's resources ([`load_entry`], [`RobotDescription`]); eka-fmu builds the same tables
//! from the same description to write the FMU.
//!
//! * `<Name>Arm`: [`ChainPlant`] (RK4 on Featherstone's ABA, gravity) with the torques held over
//!   each step. No joint stop: the arm moves freely through its position limits, as Pinocchio's
//!   ABA does; keeping inside them is the allocator's job (its limit rows). A step longer than
//!   [`MAX_STEP`] or needing more than [`MAX_SUBSTEPS`] RK4 sub-steps is refused, the state kept.
//! * `<Name>Allocator`: [`ChainController`] (the EKF of the paper on the task, joint limits as
//!   EKF rows, or one of the classical baselines; τ = K (Δq/Ts − q̇) + g(q)) on the sample grid
//!   of [`crate::ekf_allocator`] (the same [`crate::ekf_allocator::SAMPLE_TOLERANCE`] and rule).
//!   Its FMU state holds the controller's ([`ChainController::state`]): a restored copy steps
//!   on exactly as the original.
//!
//! docs/robots.md gives the contract and the semantics.

use crate::ekf_allocator::{
    SampleGrid, allocator_values, due, enumeration, enumeration_as, read_values,
};
use crate::planar_arm::{load_arm, reset_arm_state, save_arm, show_start, step_state};
use eka_chain::closed_loop::{ChainControlConfig, ChainController, ChainPlant};
pub use eka_chain::robot::{DEFAULT_LIMIT_MARGIN, DEFAULT_T_V, TUNING, default_ts, ranges};
use eka_chain::robot::{RobotSettings, advance, check_ranges, tuning_params};
use eka_chain::{Chain, JointKind, Kinematics, Task};
use eka_core::alloc::Method;
use eka_core::params;
use eka_fmi2::state::ByteReader;
use eka_fmi2::{
    DefaultExperiment, Model, ModelInfo, Span, SpanCursor, TableBuilder, Unit, Variability,
    Variable, Warnings,
};
use nalgebra::Vector3;
use std::sync::Arc;

/// The longest communication step the arm integrates (as `PlanarArm`).
pub const MAX_STEP: f64 = crate::planar_arm::MAX_STEP;
/// The most RK4 sub-steps one communication step may take (as `PlanarArm`).
pub use eka_core::dynamics::MAX_SUBSTEPS;

/// The units the robot models use: the other models' and those of prismatic joints and gravity.
fn units() -> &'static [Unit] {
    static UNITS: std::sync::OnceLock<Vec<Unit>> = std::sync::OnceLock::new();
    UNITS.get_or_init(|| {
        let mut u = crate::units::ALL.to_vec();
        u.extend([
            Unit::new("m/s", [0, 1, -1, 0, 0, 0, 0, 0]),
            Unit::new("m/s2", [0, 1, -2, 0, 0, 0, 0, 0]),
            Unit::new("N", [1, 1, -2, 0, 0, 0, 0, 0]),
        ]);
        u
    })
}

/// The longest NAME: its FMUs' identifiers, file names and directories stay far inside every
/// file system's 255-byte name limit (`<NAME>Allocator.fmu.new<pid>` included).
pub const MAX_NAME_LEN: usize = 64;

/// A robot: the chain from the URDF's root to the tip, the task, the FMUs' name prefix, and the
/// sample period its allocator's defaults are derived for.
#[derive(Clone, Debug)]
pub struct Robot {
    pub name: String,
    pub chain: Chain,
    pub task: Task,
    /// The allocator's default Ts (s), from which its other defaults follow
    /// ([`RobotSettings::defaults_at`]); [`default_ts`] unless the robot says otherwise.
    pub ts: f64,
}

impl Robot {
    /// The robot of a URDF text; the error names what is wrong (the tip, the task, the name, or
    /// the URDF's element and rule).
    pub fn from_urdf_str(xml: &str, tip: &str, task: &str, name: &str) -> Result<Robot, String> {
        let valid_name = name.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
            && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !valid_name {
            return Err(format!(
                "NAME `{name}`: a model name starts with a letter and has only letters, digits and _"
            ));
        }
        if name.len() > MAX_NAME_LEN {
            return Err(format!(
                "NAME: {} characters, more than the {MAX_NAME_LEN} a model name may have",
                name.len()
            ));
        }
        let task = Task::from_name(task)
            .ok_or_else(|| format!("TASK `{task}`: not one of planar, position, pose"))?;
        let chain = Chain::from_urdf_str(xml, tip).map_err(|e| e.to_string())?;
        check_ranges(&chain)?;
        Ok(Robot {
            name: name.to_string(),
            chain,
            task,
            ts: default_ts(),
        })
    }

    /// The same robot with its allocator's defaults derived for the sample period `ts` (s); the
    /// error says why `ts` is no sample period of the tables' `Ts`.
    pub fn with_ts(mut self, ts: f64) -> Result<Robot, String> {
        let p = params::REAL.iter().find(|p| p.name == "Ts").unwrap();
        if !p.rule.holds(ts) {
            return Err(format!("Ts = {ts} {}", p.rule.text()));
        }
        self.ts = ts;
        Ok(self)
    }

    /// Its allocator's defaults ([`RobotSettings::defaults_at`] its chain and Ts).
    pub fn settings(&self) -> RobotSettings {
        RobotSettings::defaults_at(&self.chain, self.task, self.ts)
    }

    /// The robot of a URDF file; errors are prefixed with the file's path.
    pub fn from_urdf_file(path: &str, tip: &str, task: &str, name: &str) -> Result<Robot, String> {
        let xml = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
        Robot::from_urdf_str(&xml, tip, task, name).map_err(|e| format!("{path}: {e}"))
    }

    /// The modelIdentifier of one FMU of its pair.
    pub fn id(&self, side: Side) -> String {
        match side {
            Side::Allocator => self.allocator_id(),
            Side::Arm => self.arm_id(),
        }
    }

    pub fn allocator_id(&self) -> String {
        format!("{}Allocator", self.name)
    }

    pub fn arm_id(&self) -> String {
        format!("{}Arm", self.name)
    }

    fn n(&self) -> usize {
        self.chain.n()
    }

    fn m(&self) -> usize {
        self.task.output_dim()
    }

    fn what(&self) -> String {
        format!(
            "the {} task of the {}-joint chain of URDF robot `{}` from `{}` to `{}`",
            self.task.name(),
            self.n(),
            self.chain.robot_name(),
            self.chain.root_link(),
            self.chain.tip_link()
        )
    }

    /// The allocator's model description.
    pub fn allocator_info(&self) -> ModelInfo {
        let d = format!(
            "Control allocator of Evain et al. (ACC 2016) on {}: the EKF with joint-limit rows, velocity loop and gravity compensation",
            self.what()
        );
        info(self.allocator_id(), d, allocator_table(self).0)
    }

    /// The arm's model description.
    pub fn arm_info(&self) -> ModelInfo {
        let d = format!(
            "Rigid-body dynamics (ABA, RK4) of {}, gravity on",
            self.what()
        );
        info(self.arm_id(), d, arm_table(self).0)
    }
}

// ---------------------------------------------------------------------------------------------
// The robot an FMU carries in resources/
// ---------------------------------------------------------------------------------------------

/// The URDF in a robot FMU's `resources/`, byte for byte as its user gave it.
pub const RESOURCE_URDF: &str = "robot.urdf";
/// The rest of the robot in `resources/`: its name, tip and task ([`RobotDescription::text`]).
pub const RESOURCE_DESCRIPTION: &str = "robot.txt";
/// The largest URDF a library reads from resources/ (and the generator accepts): 16 MiB, a
/// thousand times the shipped Panda's.
pub const MAX_URDF_BYTES: u64 = 16 << 20;
/// The largest robot.txt.
const MAX_DESCRIPTION_BYTES: u64 = 4096;

/// Everything a robot's FMUs are made from: the URDF text, the tip, task and name, and the
/// allocator's sample period if it is not the default. The
/// libraries of src/robots/ read it from the FMU's resources at instantiation, and the GUID of
/// both FMUs (and the FMI 3.0 instantiationToken) is derived from all of it
/// ([`RobotDescription::salt`]).
#[derive(Clone, Debug, PartialEq)]
pub struct RobotDescription {
    pub urdf: String,
    pub tip: String,
    pub task: String,
    pub name: String,
    /// The Ts its allocator's defaults are derived for ([`Robot::with_ts`]); `None`: the
    /// tables' 1 ms (and no `ts` line in robot.txt, so that the FMUs of a description without
    /// one keep their GUIDs).
    pub ts: Option<f64>,
}

/// Which FMU of a robot's pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Allocator,
    Arm,
}

impl RobotDescription {
    /// The text of `resources/robot.txt`: one `key = value` line each for name, tip and task,
    /// and one for ts if it is given (Rust's shortest text that reads back as the same double).
    pub fn text(&self) -> String {
        let ts = self.ts.map(|t| format!("ts = {t:?}\n")).unwrap_or_default();
        format!(
            "# The robot of this FMU (eka-fmu robot): {RESOURCE_URDF} from its root to the tip, and the\n\
             # task. The FMU's GUID is derived from this file, {RESOURCE_URDF} and the model's table.\n\
             name = {}\ntip = {}\ntask = {}\n{ts}",
            self.name, self.tip, self.task
        )
    }

    /// The description of a robot.txt text and a URDF text; the error names the line.
    pub fn parse(text: &str, urdf: String) -> Result<Self, String> {
        let (mut name, mut tip, mut task, mut ts) = (None, None, None, None);
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let Some((key, value)) = line.split_once('=') else {
                return Err(format!("line {}: not `key = value`", i + 1));
            };
            let slot = match key.trim() {
                "name" => &mut name,
                "tip" => &mut tip,
                "task" => &mut task,
                "ts" => &mut ts,
                k => return Err(format!("line {}: unknown key `{k}`", i + 1)),
            };
            if slot.replace(value.trim().to_string()).is_some() {
                return Err(format!("line {}: `{}` given twice", i + 1, key.trim()));
            }
        }
        let need = |v: Option<String>, k: &str| v.ok_or_else(|| format!("no `{k} = ...` line"));
        let ts = ts
            .map(|t: String| {
                t.parse::<f64>()
                    .map_err(|_| format!("ts = {t}: not a number"))
            })
            .transpose()?;
        Ok(RobotDescription {
            name: need(name, "name")?,
            tip: need(tip, "tip")?,
            task: need(task, "task")?,
            urdf,
            ts,
        })
    }

    /// The description in an FMU's resources directory; the error names the file.
    pub fn read(dir: &std::path::Path) -> Result<Self, String> {
        let read = |file: &str, max: u64| {
            let path = dir.join(file);
            let what = || path.display().to_string();
            let len = std::fs::metadata(&path)
                .map_err(|e| format!("{}: {e}", what()))?
                .len();
            if len > max {
                return Err(format!(
                    "{}: {len} bytes, more than the {max} allowed",
                    what()
                ));
            }
            std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", what()))
        };
        let text = read(RESOURCE_DESCRIPTION, MAX_DESCRIPTION_BYTES)?;
        let urdf = read(RESOURCE_URDF, MAX_URDF_BYTES)?;
        RobotDescription::parse(&text, urdf)
            .map_err(|e| format!("{}: {e}", dir.join(RESOURCE_DESCRIPTION).display()))
    }

    /// The robot it describes; the error names what is wrong (the tip, the task, the name, or
    /// the URDF's element and rule).
    pub fn robot(&self) -> Result<Robot, String> {
        let robot = Robot::from_urdf_str(&self.urdf, &self.tip, &self.task, &self.name)?;
        match self.ts {
            Some(ts) => robot.with_ts(ts),
            None => Ok(robot),
        }
    }

    /// What the identifiers of its FMUs hash after the model description: robot.txt and the
    /// URDF text, so that every number the model uses (masses, origins, axes, limits: all in
    /// the URDF) changes them ([`eka_fmi2::ModelEntry::loaded`]).
    pub fn salt(&self) -> String {
        format!("{}\n{}", self.text(), self.urdf)
    }
}

impl Robot {
    /// The table of one FMU of its pair.
    pub fn info(&self, side: Side) -> ModelInfo {
        match side {
            Side::Allocator => self.allocator_info(),
            Side::Arm => self.arm_info(),
        }
    }

    /// A new model of one FMU of its pair.
    pub fn model(self: &Arc<Self>, side: Side) -> Box<dyn Model> {
        match side {
            Side::Allocator => Box::new(RobotAllocator::new(self.clone())),
            Side::Arm => Box::new(RobotArm::new(self.clone())),
        }
    }
}

/// The entry of the robot in an FMU's resources directory, for one side of the pair: what the
/// generic libraries of src/robots/ serve ([`eka_fmi2::resources::ResourceLoader`]). Each
/// distinct description is read into tables once per process and kept (a process that
/// instantiates one robot many times builds it once); the files are read and hashed at every
/// call, so an edited resource is never served from the cache.
pub fn load_entry(
    dir: &std::path::Path,
    side: Side,
) -> Result<&'static eka_fmi2::ModelEntry, String> {
    use std::sync::Mutex;
    type Cache = Mutex<Vec<(u128, &'static eka_fmi2::ModelEntry)>>;
    static CACHE: Cache = Mutex::new(Vec::new());
    let d = RobotDescription::read(dir)?;
    let key = eka_fmi2::xml::fnv1a_128(format!("{side:?}\n{}\n{}", d.text(), d.urdf).as_bytes());
    // A panic while the lock was held left the list as it was: every push is complete.
    let cached = CACHE
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .iter()
        .find(|(k, _)| *k == key)
        .map(|(_, e)| *e);
    if let Some(e) = cached {
        return Ok(e);
    }
    let robot = Arc::new(
        d.robot()
            .map_err(|e| format!("{}: {e}", dir.join(RESOURCE_URDF).display()))?,
    );
    let info: &'static ModelInfo = Box::leak(Box::new(robot.info(side)));
    let entry: &'static eka_fmi2::ModelEntry = Box::leak(Box::new(eka_fmi2::ModelEntry::loaded(
        info,
        d.salt(),
        move || robot.model(side),
    )));
    CACHE
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .push((key, entry));
    Ok(entry)
}

fn info(id: String, description: String, variables: &'static [Variable]) -> ModelInfo {
    let id: &'static str = Box::leak(id.into_boxed_str());
    ModelInfo {
        model_identifier: id,
        model_name: id,
        description: Box::leak(description.into_boxed_str()),
        units: units(),
        default_experiment: DefaultExperiment {
            start_time: 0.0,
            stop_time: 10.0,
            step_size: 1.0e-3,
        },
        variables,
        direct_feedthrough: false,
    }
}

fn leak(s: String) -> &'static str {
    Box::leak(s.into_boxed_str())
}

/// Per-joint units: (position, rate, effort).
fn joint_units(kind: JointKind) -> (&'static str, &'static str, &'static str) {
    if kind.is_prismatic() {
        ("m", "m/s", "N")
    } else {
        ("rad", "rad/s", "N.m")
    }
}

/// `name[1..n]`, one per joint, with the joint's unit (`pick` from [`joint_units`]) and start.
fn per_joint(
    b: &mut TableBuilder,
    robot: &Robot,
    name: &str,
    proto: impl Fn(&'static str, f64) -> Variable,
    pick: impl Fn((&'static str, &'static str, &'static str)) -> &'static str,
    start: impl Fn(usize) -> f64,
    describe: impl Fn(usize, &str) -> String,
) -> Span {
    let first = b.next_vr();
    for (i, j) in robot.chain.joints().iter().enumerate() {
        let mut v = proto(pick(joint_units(j.kind)), start(i));
        v.name = leak(format!("{name}[{}]", i + 1));
        v.description = leak(describe(i + 1, &j.name));
        b.scalar(v);
    }
    Span {
        first,
        len: robot.n() as u32,
    }
}

fn gravity_vector(b: &mut TableBuilder) -> Span {
    let g = eka_chain::robot::DEFAULT_GRAVITY;
    let first = b.next_vr();
    for (i, axis) in ["x", "y", "z"].iter().enumerate() {
        b.scalar(Variable::real_parameter(
            leak(format!("gravity[{}]", i + 1)),
            0,
            leak(format!("Gravity, {axis} of the root frame")),
            Variability::Fixed,
            g[i],
            Some("m/s2"),
        ));
    }
    Span { first, len: 3 }
}

fn task_axes(task: Task) -> &'static [&'static str] {
    match task {
        Task::Planar => &["x", "y"],
        Task::Position => &["x", "y", "z"],
        Task::Pose => &["x", "y", "z", "qw", "qx", "qy", "qz"],
    }
}

fn task_unit(task: Task, i: usize) -> Option<&'static str> {
    if task == Task::Pose && i >= 3 {
        None
    } else {
        Some("m")
    }
}

// ---------------------------------------------------------------------------------------------
// The arm
// ---------------------------------------------------------------------------------------------

/// Where each variable of a robot arm is; every variable is Real, its value reference its index.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmLayout {
    pub n: usize,
    pub q0: Span,
    pub qd0: Span,
    pub gravity: Span,
    pub tau: Span,
    pub q: Span,
    pub qd: Span,
    pub y: Span,
    pub len: usize,
}

impl ArmLayout {
    pub fn new(n: usize, m: usize) -> Self {
        let mut c = SpanCursor::new();
        let mut span = |len| c.take(len);
        let (q0, qd0, gravity) = (span(n), span(n), span(3));
        let (tau, q, qd, y) = (span(n), span(n), span(n), span(m));
        ArmLayout {
            n,
            q0,
            qd0,
            gravity,
            tau,
            q,
            qd,
            y,
            len: (y.first + y.len) as usize,
        }
    }
}

/// The arm's table.
pub fn arm_table(robot: &Robot) -> (&'static [Variable], ArmLayout) {
    let (n, m) = (robot.n(), robot.m());
    let layout = ArmLayout::new(n, m);
    let q0 = robot.chain.default_configuration();
    let mut b = TableBuilder::new();
    let param =
        |unit, start| Variable::real_parameter("", 0, "", Variability::Fixed, start, Some(unit));
    let output = |unit, _| Variable::real_output("", 0, "", Some(unit));
    let spans = [
        per_joint(
            &mut b,
            robot,
            "q0",
            param,
            |u| u.0,
            |i| q0[i],
            |i, j| format!("Initial position of joint {i} ({j})"),
        ),
        per_joint(
            &mut b,
            robot,
            "qd0",
            param,
            |u| u.1,
            |_| 0.0,
            |i, j| format!("Initial rate of joint {i} ({j})"),
        ),
        gravity_vector(&mut b),
        per_joint(
            &mut b,
            robot,
            "tau",
            |unit, start| Variable::real_input("", 0, "", start, Some(unit)),
            |u| u.2,
            |_| 0.0,
            |i, j| format!("Effort of joint {i} ({j}), held over the step"),
        ),
        per_joint(
            &mut b,
            robot,
            "q",
            output,
            |u| u.0,
            |_| 0.0,
            |i, j| format!("Position of joint {i} ({j})"),
        ),
        per_joint(
            &mut b,
            robot,
            "qd",
            output,
            |u| u.1,
            |_| 0.0,
            |i, j| format!("Rate of joint {i} ({j})"),
        ),
        {
            let first = b.next_vr();
            for (i, axis) in task_axes(robot.task).iter().enumerate() {
                b.scalar(Variable::real_output(
                    leak(format!("y[{}]", i + 1)),
                    0,
                    leak(format!(
                        "Tip `{}` in the root frame, {axis}",
                        robot.chain.tip_link()
                    )),
                    task_unit(robot.task, i),
                ));
            }
            Span {
                first,
                len: m as u32,
            }
        },
    ];
    let l = layout;
    assert_eq!(spans, [l.q0, l.qd0, l.gravity, l.tau, l.q, l.qd, l.y]);
    (b.finish(), layout)
}

/// The built arm: the plant and the kinematics of y.
struct Built {
    plant: ChainPlant,
    gravity: Vector3<f64>,
}

/// `<Name>Arm`.
pub struct RobotArm {
    robot: Arc<Robot>,
    layout: ArmLayout,
    /// Every variable's value by value reference; y is kept current (before initialisation from
    /// q0, as FMI 2.0 asks of outputs read in initialisation mode).
    values: Vec<f64>,
    kin: Kinematics,
    built: Option<Built>,
    /// (q, q̇) during a step and their values before it.
    scratch: Vec<f64>,
    saved: Vec<f64>,
}

impl Clone for RobotArm {
    fn clone(&self) -> Self {
        // The plant holds nothing but buffers: a rebuilt one is the same plant.
        RobotArm {
            robot: self.robot.clone(),
            layout: self.layout,
            values: self.values.clone(),
            kin: Kinematics::new(&self.robot.chain),
            built: self.built.as_ref().map(|b| Built {
                plant: ChainPlant::new(self.robot.chain.clone(), b.gravity),
                gravity: b.gravity,
            }),
            scratch: self.scratch.clone(),
            saved: self.saved.clone(),
        }
    }
}

impl RobotArm {
    pub fn new(robot: Arc<Robot>) -> Self {
        let (n, m) = (robot.n(), robot.m());
        let layout = ArmLayout::new(n, m);
        let mut values = vec![0.0; layout.len];
        let q0 = robot.chain.default_configuration();
        values[layout.q0.range()].copy_from_slice(&q0);
        values[layout.gravity.range()].copy_from_slice(&[0.0, 0.0, -9.81]);
        let kin = Kinematics::new(&robot.chain);
        let mut a = RobotArm {
            robot,
            layout,
            values,
            kin,
            built: None,
            scratch: vec![0.0; 2 * n],
            saved: vec![0.0; 2 * n],
        };
        a.reset_state();
        a.update_y();
        a
    }

    fn reset_state(&mut self) {
        let l = self.layout;
        reset_arm_state(&mut self.values, [l.q0, l.qd0, l.q, l.qd]);
    }

    fn update_y(&mut self) {
        let l = self.layout;
        self.kin
            .update(&self.robot.chain, &self.values[l.q.range()]);
        let y = &mut self.values[l.y.range()];
        self.robot.task.output(&self.kin, y);
    }

    fn gravity(&self) -> Vector3<f64> {
        let g = &self.values[self.layout.gravity.range()];
        Vector3::new(g[0], g[1], g[2])
    }
}

impl Model for RobotArm {
    fn get_real(&self, vr: u32) -> f64 {
        self.values[vr as usize]
    }

    fn set_real(&mut self, vr: u32, value: f64) -> Result<(), String> {
        let l = self.layout;
        self.values[vr as usize] = value;
        // Before initialisation q and q̇ show the start being set up, and y follows q (only a q0
        // moves it).
        let start = self.built.is_none()
            && show_start(&mut self.values, [l.q0, l.qd0, l.q, l.qd], vr, value);
        if start && l.q0.index(vr).is_some() {
            self.update_y();
        }
        Ok(())
    }

    fn exit_initialization(&mut self, _t0: f64, _w: &mut Warnings) -> Result<(), String> {
        let gravity = self.gravity();
        self.built = Some(Built {
            plant: ChainPlant::new(self.robot.chain.clone(), gravity),
            gravity,
        });
        self.reset_state();
        self.update_y();
        Ok(())
    }

    fn do_step(&mut self, _t: f64, h: f64, _w: &mut Warnings) -> Result<(), String> {
        let l = self.layout;
        let built = self.built.as_mut().ok_or("the arm is not initialised")?;
        step_state(
            &mut self.values,
            &mut self.scratch,
            [l.q, l.qd, l.tau],
            h,
            |q, qd, tau| advance(&mut built.plant, q, qd, tau, h),
        )?;
        self.update_y();
        Ok(())
    }

    fn save_state(&self, out: &mut Vec<u8>) {
        let l = self.layout;
        save_arm(
            out,
            &self.values[..l.y.first as usize],
            self.built.is_some(),
        );
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let l = self.layout;
        let id = self.robot.arm_id();
        let (saved, built) = load_arm(bytes, l.y.first as usize, &id)?;
        let mut m = RobotArm::new(self.robot.clone());
        m.values[..saved.len()].copy_from_slice(&saved);
        if built {
            m.exit_initialization(0.0, &mut Warnings::default())?;
            m.values[..saved.len()].copy_from_slice(&saved);
            m.update_y();
        }
        *self = m;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// The allocator
// ---------------------------------------------------------------------------------------------

/// The enumerations after `method`, from the core's table.
fn other_enums() -> impl Iterator<Item = &'static params::EnumParam> {
    params::ENUMS.iter().filter(|p| p.name != "method")
}

/// Where each variable of a robot allocator is: the Reals first (a Real's value reference is
/// its index), then `method` and the other enumerations, then the Booleans.
#[derive(Clone, Debug, PartialEq)]
pub struct AllocatorLayout {
    pub n: usize,
    pub m: usize,
    /// One span per entry of [`TUNING`].
    pub tuning: Vec<Span>,
    pub qd_sat: Span,
    pub gravity: Span,
    pub t_v: Span,
    pub limit_margin: Span,
    pub y_ref: Span,
    pub q: Span,
    pub qd: Span,
    pub tau: Span,
    pub dq: Span,
    pub n_real: u32,
    /// `method`, then the core's other enumerations.
    pub enums: Span,
    /// clamp_state (the core's), then joint_limits.
    pub bools: Span,
}

impl AllocatorLayout {
    pub fn new(n: usize, m: usize) -> Self {
        let mut c = SpanCursor::new();
        let mut span = |len| c.take(len);
        let tuning = tuning_params().map(|p| span(p.len())).collect();
        let (qd_sat, gravity, t_v, limit_margin) = (span(n), span(3), span(1), span(1));
        let (y_ref, q, qd, tau, dq) = (span(m), span(n), span(n), span(n), span(n));
        let enums = span(1 + other_enums().count());
        let bools = span(params::BOOLS.len() + 1);
        AllocatorLayout {
            n,
            m,
            tuning,
            qd_sat,
            gravity,
            t_v,
            limit_margin,
            y_ref,
            q,
            qd,
            tau,
            dq,
            n_real: enums.first,
            enums,
            bools,
        }
    }
}

/// The allocator's table.
pub fn allocator_table(robot: &Robot) -> (&'static [Variable], AllocatorLayout) {
    let (n, m) = (robot.n(), robot.m());
    let layout = AllocatorLayout::new(n, m);
    let settings = robot.settings();
    let defaults = &settings.tuning;
    let mut b = TableBuilder::new();
    let fixed = |name: &'static str, desc: &'static str, start: f64, unit, lo, hi| {
        Variable::real_parameter(name, 0, desc, Variability::Fixed, start, unit)
            .with_real_range(Some(lo), hi)
    };
    for (p, span) in tuning_params().zip(&layout.tuning) {
        let start = (p.get)(defaults);
        let first = b.next_vr();
        for i in 0..p.len() {
            let (lo, hi) = (p.rule.min(), p.rule.max());
            let mut e = fixed(p.name, p.description, start[i], p.unit, lo, hi);
            if p.len() > 1 {
                e.name = leak(p.element_name(i));
                e.description = leak(p.element_description(i));
            }
            b.scalar(e);
        }
        assert_eq!(
            Span {
                first,
                len: p.len() as u32
            },
            *span
        );
    }
    let qd_sat = settings.qd_sat.clone();
    let positive =
        |unit: &'static str, start: f64| fixed("", "", start, Some(unit), f64::MIN_POSITIVE, None);
    let input = |unit, start| Variable::real_input("", 0, "", start, Some(unit));
    let output = |unit, _| Variable::real_output("", 0, "", Some(unit));
    let spans = [
        per_joint(&mut b, robot, "qd_sat", positive, |u| u.1, |i| qd_sat[i], |i, j| {
            format!("Rate bound of joint {i} ({j}); the default is its URDF velocity limit")
        }),
        gravity_vector(&mut b),
        b.scalar(fixed(
            "T_v",
            "Time constant of the mass-scaled velocity loop tau = M(q)(dq/Ts - qd)/T_v + g(q), above Ts/2 (the default: 1.25 Ts); 0: the diagonal gain tau_i = Kw (dq_i/Ts - qd_i) + g_i(q)",
            settings.t_v,
            Some("s"),
            0.0,
            None,
        )),
        b.scalar(fixed(
            "limit_margin",
            "Distance (rad or m) the EKF's joint-limit rows keep from each finite position limit",
            DEFAULT_LIMIT_MARGIN,
            None,
            0.0,
            None,
        )),
        {
            let first = b.next_vr();
            for (i, axis) in task_axes(robot.task).iter().enumerate() {
                b.scalar(Variable::real_input(
                    leak(format!("y_ref[{}]", i + 1)),
                    0,
                    leak(format!("Target of the tip in the root frame, {axis}")),
                    if robot.task == Task::Pose && i == 3 {
                        1.0
                    } else {
                        0.0
                    },
                    task_unit(robot.task, i),
                ));
            }
            Span {
                first,
                len: m as u32,
            }
        },
        per_joint(&mut b, robot, "q", input, |u| u.0, |_| 0.0, |i, j| {
            format!("Measured position of joint {i} ({j})")
        }),
        per_joint(&mut b, robot, "qd", input, |u| u.1, |_| 0.0, |i, j| {
            format!("Measured rate of joint {i} ({j})")
        }),
        per_joint(&mut b, robot, "tau", output, |u| u.2, |_| 0.0, |i, j| {
            format!("Effort of joint {i} ({j}) to hold over the step")
        }),
        per_joint(&mut b, robot, "dq", output, |u| u.0, |_| 0.0, |i, j| {
            format!("Increment of joint {i} ({j}) allocated at the last sample")
        }),
    ];
    let l = &layout;
    assert_eq!(
        spans,
        [
            l.qd_sat,
            l.gravity,
            l.t_v,
            l.limit_margin,
            l.y_ref,
            l.q,
            l.qd,
            l.tau,
            l.dq
        ]
    );
    assert_eq!(b.next_vr(), layout.n_real);
    let method = params::ENUMS.iter().find(|p| p.name == "method").unwrap();
    b.scalar(Variable::enumeration_parameter(
        "method",
        0,
        method.description,
        Variability::Fixed,
        (method.get)(defaults),
        // Every method of the core, under its own type name (the robot FMUs' since they had
        // only three; the EKFs have the joint-limit rows, the baselines none).
        enumeration_as(
            method,
            "ChainMethod",
            "Allocation method of a chain allocator (the baselines have no joint-limit rows)",
        ),
    ));
    for p in other_enums() {
        let (start, e) = ((p.get)(defaults), enumeration(p));
        b.scalar(Variable::enumeration_parameter(
            p.name,
            0,
            p.description,
            Variability::Fixed,
            start,
            e,
        ));
    }
    for p in params::BOOLS {
        b.scalar(Variable::boolean_parameter(
            p.name,
            0,
            p.description,
            Variability::Fixed,
            (p.get)(defaults),
        ));
    }
    b.scalar(Variable::boolean_parameter(
        "joint_limits",
        0,
        "Joint position limits as rows of the EKF (false: no limit rows)",
        Variability::Fixed,
        true,
    ));
    assert_eq!(b.next_vr(), layout.bools.first + layout.bools.len);
    (b.finish(), layout)
}

/// `<Name>Allocator`.
pub struct RobotAllocator {
    robot: Arc<Robot>,
    layout: Arc<AllocatorLayout>,
    reals: Vec<f64>,
    enums: Vec<i32>,
    bools: Vec<bool>,
    controller: Option<ChainController>,
    grid: SampleGrid,
    tau: Vec<f64>,
}

impl Clone for RobotAllocator {
    fn clone(&self) -> Self {
        RobotAllocator {
            robot: self.robot.clone(),
            layout: self.layout.clone(),
            reals: self.reals.clone(),
            enums: self.enums.clone(),
            bools: self.bools.clone(),
            // The same configuration in the same state (ChainController's Clone).
            controller: self.controller.clone(),
            grid: self.grid,
            tau: self.tau.clone(),
        }
    }
}

impl RobotAllocator {
    /// The controller built at initialisation (None before): for experiments on the filter that
    /// are no parameter of the FMU (bench-robots' `--direction-rows`).
    pub fn controller_mut(&mut self) -> Option<&mut ChainController> {
        self.controller.as_mut()
    }

    pub fn new(robot: Arc<Robot>) -> Self {
        let (n, m) = (robot.n(), robot.m());
        let layout = AllocatorLayout::new(n, m);
        let d = robot.settings();
        let mut reals = vec![0.0; layout.n_real as usize];
        for (p, span) in tuning_params().zip(&layout.tuning) {
            reals[span.range()].copy_from_slice((p.get)(&d.tuning));
        }
        reals[layout.qd_sat.range()].copy_from_slice(&d.qd_sat);
        reals[layout.gravity.range()].copy_from_slice(&d.gravity);
        reals[layout.t_v.first as usize] = d.t_v;
        reals[layout.limit_margin.first as usize] = d.limit_margin;
        if robot.task == Task::Pose {
            reals[layout.y_ref.vr(3) as usize] = 1.0;
        }
        let method = params::ENUMS.iter().find(|p| p.name == "method").unwrap();
        let mut enums = vec![(method.get)(&d.tuning)];
        enums.extend(other_enums().map(|p| (p.get)(&d.tuning)));
        let mut bools: Vec<bool> = params::BOOLS.iter().map(|p| (p.get)(&d.tuning)).collect();
        bools.push(d.joint_limits);
        RobotAllocator {
            robot,
            layout: Arc::new(layout),
            reals,
            enums,
            bools,
            controller: None,
            grid: SampleGrid::default(),
            tau: vec![0.0; n],
        }
    }

    /// The chain loop's configuration the parameters describe ([`RobotSettings::to_config`]).
    pub fn to_config(&self) -> Result<ChainControlConfig, String> {
        let l = &*self.layout;
        let mut c = params::defaults(params::DEFAULT_LENGTHS.to_vec());
        for (p, span) in tuning_params().zip(&l.tuning) {
            (p.get_mut)(&mut c).copy_from_slice(&self.reals[span.range()]);
        }
        let code = self.enums[0];
        c.method = Method::from_i32(code)
            .ok_or_else(|| format!("method = {code} is no item of ChainMethod"))?;
        for (p, v) in other_enums().zip(&self.enums[1..]) {
            if !(p.set)(&mut c, *v) {
                return Err(format!("{} = {v} is no item of {}", p.name, p.type_name));
            }
        }
        for (p, v) in params::BOOLS.iter().zip(&self.bools) {
            (p.set)(&mut c, *v);
        }
        let g = &self.reals[l.gravity.range()];
        RobotSettings {
            tuning: c,
            qd_sat: self.reals[l.qd_sat.range()].to_vec(),
            gravity: [g[0], g[1], g[2]],
            t_v: self.reals[l.t_v.first as usize],
            limit_margin: self.reals[l.limit_margin.first as usize],
            joint_limits: self.bools[params::BOOLS.len()],
        }
        .to_config(l.n)
    }
}

impl Model for RobotAllocator {
    allocator_values!();

    fn exit_initialization(&mut self, t0: f64, _w: &mut Warnings) -> Result<(), String> {
        let cfg = self.to_config()?;
        let (chain, task) = (self.robot.chain.clone(), self.robot.task);
        let ctl = ChainController::new(chain, task, &cfg).map_err(|e| e.to_string())?;
        self.controller = Some(ctl);
        let l = &*self.layout;
        self.reals[l.tau.range()].fill(0.0);
        self.reals[l.dq.range()].fill(0.0);
        self.grid = SampleGrid::start(t0);
        Ok(())
    }

    fn do_step(&mut self, t: f64, h: f64, _w: &mut Warnings) -> Result<(), String> {
        // EkfAllocator's sample grid.
        let ts = |c: &ChainController| c.config().ts;
        let Some((ctl, grid)) = due(&mut self.controller, &mut self.grid, (t, h), ts)? else {
            return Ok(());
        };
        let l = &*self.layout;
        let r = &self.reals;
        // A refused sample (a target quaternion near zero, a τ that would not be finite)
        // changes nothing: the controller undoes it, the grid is put back, the outputs hold.
        if let Err(e) = ctl.sample(
            &r[l.q.range()],
            &r[l.qd.range()],
            &r[l.y_ref.range()],
            &mut self.tau,
        ) {
            self.grid = grid;
            return Err(format!("sample at t = {t:?}: {e}"));
        }
        self.reals[l.dq.range()].copy_from_slice(ctl.last_dq());
        self.reals[l.tau.range()].copy_from_slice(&self.tau);
        Ok(())
    }

    fn check_time(&self, time: f64) -> Result<(), String> {
        match &self.controller {
            Some(c) => self
                .grid
                .check(time, c.config().ts, &self.robot.allocator_id()),
            None => Ok(()), // the grid starts at fmi2ExitInitializationMode
        }
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let mut r = ByteReader::new(bytes);
        let mut m = RobotAllocator::new(self.robot.clone());
        read_values(&mut r, (&mut m.reals, &mut m.enums, &mut m.bools))?;
        let id = self.robot.allocator_id();
        m.grid = SampleGrid::read(&mut r, &id)?;
        if m.reals.iter().any(|x| !x.is_finite()) {
            return Err(format!("{id} state: non-finite value"));
        }
        if r.bool()? {
            // The controller the restored parameters build, in the saved state (as
            // EkfAllocator's).
            let cfg = m.to_config().map_err(|e| format!("{id} state: {e}"))?;
            let (chain, task) = (m.robot.chain.clone(), m.robot.task);
            let mut c =
                ChainController::new(chain, task, &cfg).map_err(|e| format!("{id} state: {e}"))?;
            let len = c.state().len();
            c.set_state(&r.f64s(len)?)
                .map_err(|e| format!("{id} state: {e}"))?;
            m.controller = Some(c);
        }
        r.finish()?;
        *self = m;
        Ok(())
    }
}

#[cfg(test)]
eka_testkit::counting_allocator!();

#[cfg(test)]
mod tests {
    use super::*;
    use eka_chain::Dynamics;
    use eka_chain::closed_loop::ChainTask;
    use eka_core::alloc::TaskDls;
    use eka_core::alloc::task::saturate_slice;
    use eka_fmi2::Kind;
    use nalgebra::DMatrix;

    /// The paper's planar arm as a URDF (the text src/chain/tests/common builds).
    fn planar_urdf() -> String {
        include_str!("../../../packaging/robots/planar3.urdf").into()
    }

    fn robot(task: &str) -> Arc<Robot> {
        Arc::new(Robot::from_urdf_str(&planar_urdf(), "tip", task, "P").unwrap())
    }

    #[test]
    fn bad_names_tasks_and_tips_are_refused() {
        let u = planar_urdf();
        let e = Robot::from_urdf_str(&u, "tip", "twist", "P").unwrap_err();
        assert!(e.contains("TASK"), "{e}");
        let e = Robot::from_urdf_str(&u, "nowhere", "pose", "P").unwrap_err();
        assert!(e.contains("nowhere"), "{e}");
        let e = Robot::from_urdf_str(&u, "tip", "pose", "9P").unwrap_err();
        assert!(e.contains("NAME"), "{e}");
    }

    /// Issue 23: physically meaningless URDFs that used to be accepted (and fail later, or
    /// never) are refused when the robot is read, each with the joint or body and the rule.
    #[test]
    fn urdfs_outside_the_physical_ranges_are_refused_with_the_rule() {
        let u = planar_urdf();
        let first = |s: &str, old: &str, new: &str| {
            assert!(s.contains(old), "{old}");
            s.replacen(old, new, 1)
        };
        let limited = |limit: &str| {
            first(
                &u,
                r#"<joint name="q1" type="continuous"><parent link="base"/><child link="link1"/><origin xyz="0.0 0 0"/><axis xyz="0 0 1"/>"#,
                &format!(
                    r#"<joint name="q1" type="revolute"><parent link="base"/><child link="link1"/><origin xyz="0.0 0 0"/><axis xyz="0 0 1"/>{limit}"#
                ),
            )
        };
        let cases = [
            (
                first(&u, r#"<mass value="1.356"/>"#, r#"<mass value="1e-300"/>"#),
                "mass 1e-300 kg",
            ),
            (
                first(&u, r#"<mass value="1.356"/>"#, r#"<mass value="1e9"/>"#),
                "mass 1e9 kg",
            ),
            (
                // Every link's: one alone would leave the others' joints moving no inertia in
                // comparison, which the chain refuses first.
                u.replace(
                    r#"iyy="0.018080000000000002" iyz="0" izz="0.018080000000000002""#,
                    r#"iyy="1e14" iyz="0" izz="1e14""#,
                ),
                "inertia entry",
            ),
            (
                first(
                    &u,
                    r#"<origin xyz="0.4 0 0"/></joint>
</robot>"#,
                    r#"<origin xyz="1e308 0 0"/></joint>
</robot>"#,
                ),
                "tip link `tip`",
            ),
            (
                first(
                    &u,
                    r#"<child link="link2"/><origin xyz="0.4 0 0"/>"#,
                    r#"<child link="link2"/><origin xyz="5000 0 0"/>"#,
                ),
                "joint `q2` <origin>",
            ),
            (
                limited(r#"<limit lower="-1" upper="1" effort="1" velocity="1e-300"/>"#),
                "velocity 1e-300",
            ),
            (
                limited(r#"<limit lower="0.5" upper="0.5" effort="1" velocity="1"/>"#),
                "the range [0.5, 0.5]",
            ),
            (
                limited(r#"<limit lower="-1e300" upper="1" effort="1" velocity="1"/>"#),
                "lower -1e300",
            ),
        ];
        for (urdf, wanted) in cases {
            let e = Robot::from_urdf_str(&urdf, "tip", "planar", "P").unwrap_err();
            assert!(e.contains(wanted), "{wanted}: {e}");
        }
        // Inside the ranges: read as before.
        let ok = limited(r#"<limit lower="-1" upper="1" effort="1" velocity="1e-3"/>"#);
        Robot::from_urdf_str(&ok, "tip", "planar", "P").unwrap();
    }

    /// Both tables are valid, named as the contract says, and a fresh model holds their starts.
    #[test]
    fn tables_are_valid_and_hold_their_start_values() {
        for task in ["planar", "position", "pose"] {
            let r = robot(task);
            let m = r.task.output_dim();
            for (info, model) in [
                (
                    r.arm_info(),
                    Box::new(RobotArm::new(r.clone())) as Box<dyn Model>,
                ),
                (r.allocator_info(), Box::new(RobotAllocator::new(r.clone()))),
            ] {
                eka_fmi2::validate_info(&info).unwrap_or_else(|p| panic!("{}", p.join("\n")));
                for (i, v) in info.variables.iter().enumerate() {
                    assert_eq!(v.value_reference, i as u32);
                    match v.kind {
                        Kind::Real { start: Some(s), .. } => {
                            assert_eq!(
                                model.get_real(i as u32).to_bits(),
                                s.to_bits(),
                                "{}",
                                v.name
                            )
                        }
                        Kind::Integer { start: Some(s), .. } => {
                            assert_eq!(model.get_integer(i as u32), s, "{}", v.name)
                        }
                        Kind::Boolean { start: Some(s) } => {
                            assert_eq!(model.get_boolean(i as u32), s, "{}", v.name)
                        }
                        _ => {}
                    }
                }
                let names: Vec<&str> = info.variables.iter().map(|v| v.name).collect();
                let wanted: &[&str] = if info.model_identifier == "PArm" {
                    &["q0[3]", "qd0[1]", "gravity[3]", "tau[3]", "q[1]", "qd[3]"]
                } else {
                    &[
                        "y_ref[1]",
                        "q[3]",
                        "qd[1]",
                        "tau[3]",
                        "dq[1]",
                        "qd_sat[3]",
                        "gravity[1]",
                        "method",
                    ]
                };
                for w in wanted {
                    assert!(names.contains(w), "{w} in {}", info.model_identifier);
                }
                let last = if info.model_identifier == "PArm" {
                    "y"
                } else {
                    "y_ref"
                };
                assert!(names.contains(&format!("{last}[{m}]").as_str()));
                assert!(!names.contains(&format!("{last}[{}]", m + 1).as_str()));
            }
        }
    }

    /// One Gauss–Seidel step of the pair at t = k Ts (Ts = 1 ms).
    fn pair_step(alloc: &mut RobotAllocator, arm: &mut RobotArm, k: usize) {
        // The models' own layouts (an Arc and a Copy): a new AllocatorLayout would allocate.
        let (al, am) = (alloc.layout.clone(), arm.layout);
        let n = al.n;
        let (t, mut w) = (k as f64 * 1e-3, Warnings::default());
        for i in 0..n {
            alloc.reals[al.q.vr(i) as usize] = arm.get_real(am.q.vr(i));
            alloc.reals[al.qd.vr(i) as usize] = arm.get_real(am.qd.vr(i));
        }
        alloc.do_step(t, 1e-3, &mut w).unwrap();
        for i in 0..n {
            arm.set_real(am.tau.vr(i), alloc.get_real(al.tau.vr(i)))
                .unwrap();
        }
        arm.do_step(t, 1e-3, &mut w).unwrap();
    }

    /// The allocator samples as the chain controller does, to the bit, and the arm integrates as
    /// the chain plant does, to the bit: the FMU pair is the native loop, for every method.
    #[test]
    fn the_pair_equals_the_native_loop() {
        let r = robot("planar");
        let y_ref = [0.3, 0.5];
        for method in Method::ALL {
            let (mut alloc, mut arm) = pair("planar", method, &y_ref);
            let am = arm.layout;
            let cfg = alloc.to_config().unwrap();
            let mut ctl = ChainController::new(r.chain.clone(), r.task, &cfg).unwrap();
            assert_eq!(ctl.method(), method);
            let mut plant = ChainPlant::new(r.chain.clone(), cfg.gravity);
            let mut q = r.chain.default_configuration();
            let mut qd = vec![0.0; 3];
            let mut tau = vec![0.0; 3];
            for k in 0..1000 {
                pair_step(&mut alloc, &mut arm, k);
                ctl.sample(&q, &qd, &y_ref, &mut tau).unwrap();
                plant.integrate(&mut q, &mut qd, &tau, 1e-3);
                for i in 0..3 {
                    assert_eq!(
                        arm.get_real(am.q.vr(i)).to_bits(),
                        q[i].to_bits(),
                        "{method:?} step {k}"
                    );
                    assert_eq!(arm.get_real(am.qd.vr(i)).to_bits(), qd[i].to_bits());
                }
            }
            assert!(
                q.iter()
                    .zip(r.chain.default_configuration())
                    .any(|(a, b)| *a != b),
                "{method:?}: the arm moved"
            );
        }
    }

    #[test]
    fn a_step_too_long_is_refused_and_keeps_the_state() {
        let r = robot("planar");
        let mut arm = RobotArm::new(r);
        let mut w = Warnings::default();
        arm.exit_initialization(0.0, &mut w).unwrap();
        let before = arm.values.clone();
        let e = arm.do_step(0.0, 1e6, &mut w).unwrap_err();
        assert!(e.contains("exceeds"), "{e}");
        for vr in 0..3 {
            arm.set_real(ArmLayout::new(3, 2).tau.vr(vr), 1e6).unwrap();
        }
        let e = arm.do_step(0.0, MAX_STEP, &mut w).unwrap_err();
        assert!(e.contains("sub-steps"), "{e}");
        let l = ArmLayout::new(3, 2);
        assert_eq!(before[l.q.range()], arm.values[l.q.range()]);
    }

    #[test]
    fn a_method_code_of_no_method_is_refused_at_initialisation() {
        for code in [7, -1] {
            let mut a = RobotAllocator::new(robot("planar"));
            let vr = a.layout.enums.first;
            a.set_integer(vr, code).unwrap();
            let e = a
                .exit_initialization(0.0, &mut Warnings::default())
                .unwrap_err();
            assert!(e.contains("method") && e.contains("ChainMethod"), "{e}");
        }
    }

    /// Issue 22: a Ts at which the velocity loop is unstable (Ts/T_v >= 2) is refused at
    /// initialisation with the rule, and T_v above Ts/2 is accepted; the diagonal gain
    /// (T_v = 0) has no such bound.
    #[test]
    fn a_ts_the_velocity_loop_cannot_follow_is_refused_at_initialisation() {
        let init = |ts: f64, t_v: f64| {
            let mut a = RobotAllocator::new(robot("pose"));
            let (l, ts_vr) = (a.layout.clone(), a.layout.tuning[0].first);
            a.set_real(ts_vr, ts).unwrap();
            a.set_real(l.t_v.first, t_v).unwrap();
            a.exit_initialization(0.0, &mut Warnings::default())
        };
        assert_eq!(DEFAULT_T_V, 1.25e-3);
        for ts in [2.5e-3, 5e-3] {
            let e = init(ts, DEFAULT_T_V).unwrap_err();
            assert!(e.contains("unstable") && e.contains("Ts/T_v"), "{e}");
        }
        init(2.4e-3, DEFAULT_T_V).unwrap();
        init(5e-3, 1.25 * 5e-3).unwrap();
        init(5e-3, 0.0).unwrap();
    }

    /// A robot's description may carry the Ts its allocator's defaults are derived for: the
    /// table's starts are then `RobotSettings::defaults_at` that Ts (T_v = 1.25 Ts), robot.txt
    /// reads back as it was written, and a description without one writes no `ts` line.
    #[test]
    fn a_description_with_a_ts_derives_the_defaults_for_it() {
        let d = RobotDescription {
            urdf: planar_urdf(),
            tip: "tip".into(),
            task: "pose".into(),
            name: "P".into(),
            ts: None,
        };
        assert!(!d.text().contains("ts ="), "{}", d.text());
        assert_eq!(
            RobotDescription::parse(&d.text(), d.urdf.clone()).unwrap(),
            d
        );
        let d5 = RobotDescription {
            ts: Some(5e-3),
            ..d.clone()
        };
        assert!(d5.text().contains("ts = 0.005\n"), "{}", d5.text());
        assert_eq!(
            RobotDescription::parse(&d5.text(), d.urdf.clone()).unwrap(),
            d5
        );
        assert_ne!(d5.salt(), d.salt());
        let r = Arc::new(d5.robot().unwrap());
        assert_eq!(r.ts, 5e-3);
        let want = RobotSettings::defaults_at(&r.chain, r.task, 5e-3);
        assert_eq!(want.t_v, 1.25 * 5e-3);
        let a = RobotAllocator::new(r.clone());
        let l = &a.layout;
        assert_eq!(a.reals[l.tuning[0].first as usize], 5e-3);
        assert_eq!(a.reals[l.t_v.first as usize], want.t_v);
        assert_eq!(a.to_config().unwrap(), want.to_config(l.n).unwrap());
        let info = r.allocator_info();
        let start = |name: &str| {
            let v = info.variables.iter().find(|v| v.name == name).unwrap();
            match v.kind {
                Kind::Real { start, .. } => start,
                _ => None,
            }
        };
        assert_eq!(start("Ts"), Some(5e-3));
        assert_eq!(start("T_v"), Some(want.t_v));
        assert_eq!(start("R_model"), Some(want.tuning.alloc.ekf.r_model));
        for bad in ["ts = fast", "ts = 0", "ts = -1e-3", "ts = inf"] {
            let text = d.text() + bad + "\n";
            let e = RobotDescription::parse(&text, d.urdf.clone())
                .and_then(|d| d.robot().map(|_| ()))
                .unwrap_err();
            assert!(e.contains("ts") || e.contains("Ts"), "{bad}: {e}");
        }
    }

    /// The method enumeration of a robot allocator holds every method of the core.
    #[test]
    fn every_method_is_an_item_of_chain_method() {
        let info = robot("planar").allocator_info();
        let v = info.variables.iter().find(|v| v.name == "method").unwrap();
        let Kind::Integer {
            enumeration: Some(ty),
            ..
        } = v.kind
        else {
            panic!("method is not an enumeration")
        };
        assert_eq!(ty.name, "ChainMethod");
        let items: Vec<(i32, &str)> = ty.items.iter().map(|i| (i.value, i.name)).collect();
        let all: Vec<(i32, &str)> = Method::ALL.iter().map(|m| (*m as i32, m.name())).collect();
        assert_eq!(items, all);
    }

    /// A pair at `task` with `method`, initialised, aiming at `target` (its first m entries).
    fn pair(task: &str, method: Method, target: &[f64]) -> (RobotAllocator, RobotArm) {
        let r = robot(task);
        let mut alloc = RobotAllocator::new(r.clone());
        let al = alloc.layout.clone();
        alloc.set_integer(al.enums.first, method as i32).unwrap();
        let mut arm = RobotArm::new(r.clone());
        let mut w = Warnings::default();
        alloc.exit_initialization(0.0, &mut w).unwrap();
        arm.exit_initialization(0.0, &mut w).unwrap();
        for i in 0..al.m {
            alloc.set_real(al.y_ref.vr(i), target[i]).unwrap();
        }
        (alloc, arm)
    }

    /// Every value of both models, as bits.
    fn bits(alloc: &RobotAllocator, arm: &RobotArm) -> Vec<u64> {
        alloc
            .reals
            .iter()
            .chain(&arm.values)
            .map(|x| x.to_bits())
            .collect()
    }

    const TARGET: [f64; 7] = [0.3, 0.5, 0.0, 1.0, 0.0, 0.0, 0.0];

    /// The FMU state of an initialised allocator is exact, for every method and task: k steps,
    /// the state taken (fmi2GetFMUstate's copy, and serialized in the FMU state envelope and
    /// read back), on for j steps, then each restored and on for the same j steps: the same
    /// outputs to the bit.
    #[test]
    fn the_state_of_an_initialised_allocator_is_exact() {
        use eka_fmi2::state::{open, seal};
        let hash = 0x5eed_u128;
        for task in ["planar", "position", "pose"] {
            for method in Method::ALL {
                let (mut alloc, mut arm) = pair(task, method, &TARGET);
                for k in 0..150 {
                    pair_step(&mut alloc, &mut arm, k);
                }
                let copies = (alloc.clone(), arm.clone());
                let (mut ab, mut mb) = (Vec::new(), Vec::new());
                alloc.save_state(&mut ab);
                arm.save_state(&mut mb);
                let (ab, mb) = (seal(hash, &ab), seal(hash, &mb));
                let mut on = Vec::new();
                for k in 150..400 {
                    pair_step(&mut alloc, &mut arm, k);
                    on.push(bits(&alloc, &arm));
                }
                let r = robot(task);
                let mut read = (RobotAllocator::new(r.clone()), RobotArm::new(r));
                read.0.load_state(open(&ab, hash, "GUID").unwrap()).unwrap();
                read.1.load_state(open(&mb, hash, "GUID").unwrap()).unwrap();
                for (how, (mut a, mut m)) in [("copy", copies), ("serialized", read)] {
                    for k in 150..400 {
                        pair_step(&mut a, &mut m, k);
                        assert_eq!(
                            bits(&a, &m),
                            on[k - 150],
                            "{task} {method:?} {how}: step {k}"
                        );
                    }
                }
                assert_ne!(on[0], on[on.len() - 1], "{task} {method:?}: nothing moved");
            }
        }
    }

    /// Issue 23's high finding: a target quaternion of (0, 0, 0, 0) for one sample poisoned the
    /// filter for ever (Δq = 0 with fmi2OK at every later step, the state unsavable). Now the
    /// step is refused with a message and changes nothing, for every method; a near-zero or
    /// huge quaternion likewise, and a measured rate that would make τ infinite; after the
    /// target is valid again, the allocator runs as its twin that never saw the bad input, to
    /// the bit, and moves.
    #[test]
    fn a_bad_target_or_rate_is_refused_and_poisons_nothing() {
        let zero = [0.0; 4];
        let tiny = [1e-7, 0.0, 0.0, 1e-7];
        let huge = [1e200, 0.0, 0.0, 0.0];
        for method in Method::ALL {
            let (mut alloc, mut arm) = pair("pose", method, &TARGET);
            for k in 0..50 {
                pair_step(&mut alloc, &mut arm, k);
            }
            let (mut twin, mut twin_arm) = (alloc.clone(), arm.clone());
            let al = alloc.layout.clone();
            let mut before = Vec::new();
            alloc.save_state(&mut before);
            let bad_inputs: [(&[f64], u32, &str); 4] = [
                (&zero, al.y_ref.vr(3), "quaternion"),
                (&tiny, al.y_ref.vr(3), "quaternion"),
                (&huge, al.y_ref.vr(3), "quaternion"),
                (&[1e308], al.qd.first, "tau[1]"),
            ];
            for (values, first, wanted) in bad_inputs {
                let saved: Vec<f64> = (0..values.len() as u32)
                    .map(|i| alloc.get_real(first + i))
                    .collect();
                for (i, v) in values.iter().enumerate() {
                    alloc.set_real(first + i as u32, *v).unwrap();
                }
                let e = alloc
                    .do_step(0.05, 1e-3, &mut Warnings::default())
                    .unwrap_err();
                assert!(e.contains(wanted), "{method:?} {values:?}: {e}");
                for (i, v) in saved.iter().enumerate() {
                    alloc.set_real(first + i as u32, *v).unwrap();
                }
                let mut after = Vec::new();
                alloc.save_state(&mut after);
                assert_eq!(
                    after, before,
                    "{method:?} {values:?}: the refused step changed the state"
                );
            }
            let mut moved = 0.0f64;
            for k in 50..150 {
                pair_step(&mut alloc, &mut arm, k);
                pair_step(&mut twin, &mut twin_arm, k);
                assert_eq!(
                    bits(&alloc, &arm),
                    bits(&twin, &twin_arm),
                    "{method:?} step {k}"
                );
                moved = moved.max(
                    alloc.reals[al.dq.range()]
                        .iter()
                        .fold(0.0, |a, x| a.max(x.abs())),
                );
            }
            assert!(moved > 0.0, "{method:?}: the allocator no longer moves");
        }
    }

    /// Issue 23: forged states that pass the envelope (a valid checksum) but hold what no run
    /// reaches are refused: a parameter outside its declared range (T_v = -1, which
    /// fmi2SetReal refuses), a sample grid far ahead of or behind the state's time (it held τ
    /// for ever with fmi2OK), an EKF covariance of zeros or of -1e3 (not positive semi-definite).
    #[test]
    fn forged_states_that_no_run_reaches_are_refused() {
        use eka_fmi2::state::check_restored;
        let (mut alloc, mut arm) = pair("pose", Method::Ekf2, &TARGET);
        for k in 0..20 {
            pair_step(&mut alloc, &mut arm, k);
        }
        let time = 0.02;
        let info = alloc.robot.allocator_info();
        let l = alloc.layout.clone();
        let load = |bytes: &[u8]| -> Result<(), String> {
            let mut m = RobotAllocator::new(alloc.robot.clone());
            m.load_state(bytes)?;
            check_restored(&info, &m, time)
        };
        let mut good = Vec::new();
        alloc.save_state(&mut good);
        load(&good).unwrap();
        let forge = |edit: &dyn Fn(&mut RobotAllocator)| {
            let mut m = alloc.clone();
            edit(&mut m);
            let mut b = Vec::new();
            m.save_state(&mut b);
            b
        };
        // The controller's state closes the bytes: v, P (d × d), the filter's Δq, then Δq, r, y.
        let with_covariance = |p: f64| {
            let ctl = alloc.controller.as_ref().unwrap();
            let mut st = ctl.state();
            let (n, m, o) = (l.n, 6, l.m);
            let k = ctl.ekf().unwrap().state_len();
            let d = ((1.0 + 4.0 * (k - n) as f64).sqrt() as usize - 1) / 2;
            assert_eq!(d + d * d + n, k);
            st[d..d + d * d].fill(p);
            let mut b = good.clone();
            let at = b.len() - 8 * (k + n + m + o);
            for (i, x) in st.iter().enumerate() {
                b[at + 8 * i..at + 8 * i + 8].copy_from_slice(&x.to_le_bytes());
            }
            b
        };
        let cases: Vec<(Vec<u8>, &str)> = vec![
            (forge(&|m| m.reals[l.t_v.first as usize] = -1.0), "T_v = -1"),
            (forge(&|m| m.grid.next = u64::MAX), "sample grid"),
            (
                forge(&|m| m.grid.next = 1_000_000_000_000_000),
                "sample grid",
            ),
            (forge(&|m| m.grid.t0 = 1e300), "sample grid"),
            (with_covariance(0.0), "covariance"),
            (with_covariance(-1e3), "covariance"),
        ];
        for (bytes, wanted) in cases {
            let e = load(&bytes).unwrap_err();
            assert!(e.contains(wanted), "{wanted}: {e}");
        }
    }

    /// Forged, truncated and foreign states are refused with a message, and change nothing.
    #[test]
    fn bad_states_of_an_initialised_allocator_are_refused() {
        use eka_fmi2::state::{open, seal};
        let (mut alloc, mut arm) = pair("pose", Method::Ekf2, &TARGET);
        for k in 0..20 {
            pair_step(&mut alloc, &mut arm, k);
        }
        let mut good = Vec::new();
        alloc.save_state(&mut good);
        let hash = 7u128;
        let sealed = seal(hash, &good);
        let mut forged = sealed.clone();
        forged[sealed.len() / 2] ^= 1;
        let e = open(&forged, hash, "GUID").unwrap_err();
        assert!(e.contains("checksum"), "{e}");
        let e = open(&sealed[..sealed.len() - 5], hash, "GUID").unwrap_err();
        assert!(e.contains("truncated"), "{e}");
        let e = open(&sealed, hash + 1, "GUID").unwrap_err();
        assert!(e.contains("another model"), "{e}");
        // Payloads that pass the envelope but not the model.
        let n_real = alloc.reals.len();
        let method_at = 8 + 8 * n_real;
        let mut other_method = good.clone();
        other_method[method_at..method_at + 4]
            .copy_from_slice(&(Method::PseudoInverse as i32).to_le_bytes());
        let mut nan_in_filter = good.clone();
        let last = nan_in_filter.len() - 8 * 30;
        nan_in_filter[last..last + 8].copy_from_slice(&f64::NAN.to_bits().to_le_bytes());
        let before = bits(&alloc, &arm);
        for (bytes, wanted) in [
            (&good[..good.len() - 8], "truncated"),
            (&other_method[..], "expected"),
            (&nan_in_filter[..], "non-finite"),
            (&[good.clone(), vec![0]].concat()[..], "trailing"),
        ] {
            let e = alloc.load_state(bytes).unwrap_err();
            assert!(e.contains(wanted), "{wanted}: {e}");
            assert_eq!(
                bits(&alloc, &arm),
                before,
                "a refused state changes nothing"
            );
        }
        alloc.load_state(&good).unwrap();
        pair_step(&mut alloc, &mut arm, 20);
    }

    /// Once initialised, the steps and the get/set of both models allocate nothing, for every
    /// task (counted by the project's counting allocator, per thread).
    #[test]
    fn steps_and_get_set_allocate_nothing() {
        use eka_testkit::allocations;
        assert!(allocations(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);
        for (task, method) in ["planar", "position", "pose"]
            .into_iter()
            .flat_map(|t| Method::ALL.map(|m| (t, m)))
        {
            let r = robot(task);
            let (n, m) = (r.n(), r.m());
            let (al, am) = (AllocatorLayout::new(n, m), ArmLayout::new(n, m));
            let mut alloc = RobotAllocator::new(r.clone());
            alloc.set_integer(al.enums.first, method as i32).unwrap();
            let mut arm = RobotArm::new(r.clone());
            let mut w = Warnings::default();
            alloc.exit_initialization(0.0, &mut w).unwrap();
            arm.exit_initialization(0.0, &mut w).unwrap();
            let target = [0.3, 0.5, 0.0, 1.0, 0.0, 0.0, 0.0];
            for i in 0..m {
                alloc.set_real(al.y_ref.vr(i), target[i]).unwrap();
            }
            let mut step = |k: usize| {
                pair_step(&mut alloc, &mut arm, k);
                std::hint::black_box(arm.get_real(am.y.first));
                std::hint::black_box(alloc.get_integer(al.enums.first));
            };
            step(0);
            let count = allocations(|| (1..200).for_each(&mut step));
            assert_eq!(
                count, 0,
                "{task} {method:?}: {count} allocations in 199 steps"
            );
        }
    }

    /// `method = dls`: the pair runs the DLS loop, its torque the velocity loop on the core's
    /// TaskDls step, to the bit, for the mass-scaled and the diagonal gain.
    #[test]
    fn the_dls_method_is_the_core_dls_in_the_velocity_loop() {
        let r = robot("planar");
        for t_v in [DEFAULT_T_V, 0.0] {
            let mut alloc = RobotAllocator::new(r.clone());
            let mut arm = RobotArm::new(r.clone());
            let al = alloc.layout.clone();
            alloc
                .set_integer(al.enums.first, Method::DlsFixed as i32)
                .unwrap();
            alloc.set_real(al.t_v.first, t_v).unwrap();
            alloc.set_real(al.y_ref.first, 0.3).unwrap();
            alloc.set_real(al.y_ref.vr(1), 0.5).unwrap();
            let mut w = Warnings::default();
            alloc.exit_initialization(0.0, &mut w).unwrap();
            arm.exit_initialization(0.0, &mut w).unwrap();
            let cfg = alloc.to_config().unwrap();
            let mut dls = TaskDls::new(
                ChainTask::new(r.chain.clone(), r.task),
                cfg.alloc,
                cfg.qd_sat.clone(),
            )
            .unwrap();
            let mut dynamics = Dynamics::new(&r.chain);
            dynamics.set_gravity(cfg.gravity);
            let (mut mass, mut g, mut dq) = (DMatrix::zeros(3, 3), vec![0.0; 3], vec![0.0; 3]);
            let (mut rr, mut y) = (vec![0.0; 2], vec![0.0; 2]);
            for k in 0..300 {
                let am = arm.layout;
                let q: Vec<f64> = (0..3).map(|i| arm.get_real(am.q.vr(i))).collect();
                let qd: Vec<f64> = (0..3).map(|i| arm.get_real(am.qd.vr(i))).collect();
                pair_step(&mut alloc, &mut arm, k);
                let task = dls.parts_mut().kinematics_mut();
                task.set_reference(&[0.3, 0.5]);
                task.residual(&q, &mut rr, &mut y);
                saturate_slice(&mut rr, cfg.alloc.w_sat, cfg.alloc.w_saturation);
                dls.allocate(&q, &rr, &mut dq);
                dynamics.gravity_torque(&r.chain, &q, &mut g);
                dynamics.mass_matrix(&r.chain, &q, &mut mass);
                for i in 0..3 {
                    let u = |j: usize| dq[j] / cfg.alloc.ts - qd[j];
                    let tau = if t_v > 0.0 {
                        (0..3).map(|j| mass[(i, j)] * u(j)).sum::<f64>() / t_v + g[i]
                    } else {
                        cfg.kw[i] * u(i) + g[i]
                    };
                    assert_eq!(
                        alloc.get_real(al.tau.vr(i)).to_bits(),
                        tau.to_bits(),
                        "step {k}"
                    );
                    assert_eq!(alloc.get_real(al.dq.vr(i)).to_bits(), dq[i].to_bits());
                }
            }
        }
    }
}
