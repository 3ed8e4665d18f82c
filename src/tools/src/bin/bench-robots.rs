//! bench-robots: the robot benchmarks of issue 10 (`make bench-robots` runs it; docs/benchmarks.md
//! "Real robots" has the protocol and the tables).
//!
//! bench-robots --robot NAME=URDF:TIP:TASK [--robot ...] [--kdl-peer PATH] [--pin-peer PATH]
//!              [--peer-cxxflags FLAGS] [--speed] [--quality] [--ik] [--poses P] [--targets K]
//!              [--seed S] [--horizon T] [--threads N] [--calls N] [--batches R] [--tv T_v]
//!              [--headroom h]
//!              [--markdown PATH]... [--out DIR]
//! bench-robots --export-kdl URDF TIP FILE
//!
//! * Agreement, always first: FK, RNEA and forward dynamics of eka-chain against each peer given
//!   (KDL on every robot, Pinocchio on the first) at a few random configurations; the largest
//!   differences are printed, and a difference above 1e-9 stops the run before anything is timed.
//! * `--speed` (first robot): RNEA and ABA of eka-chain, KDL's ChainIdSolver_RNE /
//!   ChainFdSolver_RNE and Pinocchio's C++ rnea / aba on the same inputs, alternated: R rounds,
//!   each a batch of N calls of ours next to one of each peer, so that every ratio comes from two
//!   adjacent batches (this machine's speed swings within minutes); and the EKF step of the
//!   robot's task with and without its joint-limit rows; medians of the batches in each
//!   program's thread CPU time. `--peer-cxxflags` names the peers' compiler flags in the table.
//! * Through the C API (with `--speed` and a peer): each peer holds our `libekf_allocator.so`
//!   too (benches/robots/capi.hpp) and, in its own process, alternates batches of our
//!   `eka_robot_*` calls with its own: FK with the Jacobian, the Jacobian alone, RNEA, ABA, and
//!   beside the allocator's step (`eka_robot_allocator_step`, its defaults) KDL's
//!   ChainIkSolverVel_wdls, a different computation; the same computations in Rust here, batch
//!   next to C-API batch, show what the C API adds. Checked first in each process: our C API
//!   against the peer (FK, Jacobian, RNEA, forward dynamics) and one step against Rust.
//! * `--quality` (every robot): K random reachable targets (eka_chain::targets, the generator of
//!   examples/reach.rs), the same closed loop for every method of the chain allocator's `method`
//!   (read from its model description) and for KDL's ChainIkSolverVel_pinv and _wdls.
//!
//! * `--ik` (every robot, its pose task): position IK on TRAC-IK's protocol, P random poses
//!   (FK of q* uniform in the limits), seeds at the limits' midpoints, 1e-5, 5 ms: our allocator
//!   iterated kinematically (eka_chain::ik) against KDL's ChainIkSolverPos_NR_JL in the KDL
//!   peer, alternated in batches; block `bench-ik`, written only where its markers are.
//!
//! Without --speed, --quality or --ik, speed and quality. `--markdown` writes the blocks `bench-robots-speed` and
//! `bench-robots-quality` into each PATH (eka_tools::markdown), and `bench-robots-capi` into each
//! PATH that has its markers.

use eka_chain::closed_loop::{ChainControlConfig, ChainController, ChainPlant, ChainTask};
use eka_chain::robot::RobotSettings;
use eka_chain::targets::{Rng, random_configuration, reachable_target};
use eka_chain::task::orientation_error;
use eka_chain::{Chain, Dynamics, JointKind, Kinematics, Task};
use eka_core::alloc::TaskKinematics;
use eka_core::alloc::task::{clamp_step_per_joint, saturate_slice};
use eka_core::study::segment_distance;
use eka_fmi2::{BaseType, Kind, Model, Warnings};
use eka_models::robot::{Robot, RobotAllocator, allocator_table};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Tolerances of success (issue 10): position (m) and orientation (rad, |e_o| = 2 sin(θ/2)).
const TOL_P: f64 = 1e-4;
const TOL_O: f64 = 1e-3;
/// A miss "at a limit": some joint ends closer than this to a URDF limit (or past it): the
/// limit rows' margin (0.01) and the guard's settling.
const LIMIT_NEAR: f64 = 0.02;
/// The largest peer disagreement accepted before timing.
const AGREE: f64 = 1e-9;

// ---------------------------------------------------------------------------------------------
// Peers: the C++ programs of benches/robots/, one command line in, one answer line out.
// ---------------------------------------------------------------------------------------------

struct Peer {
    name: String,
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

impl Peer {
    fn spawn(name: &str, program: &str, args: &[String]) -> Result<Peer, String> {
        let mut child = Command::new(program)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(|e| format!("{program}: {e}"))?;
        let stdin = child.stdin.take().unwrap();
        let stdout = BufReader::new(child.stdout.take().unwrap());
        Ok(Peer {
            name: name.into(),
            child,
            stdin,
            stdout,
        })
    }

    /// Sends `cmd` and the numbers of `args`; the numbers of the answer.
    fn ask(&mut self, cmd: &str, args: &[&[f64]]) -> Result<Vec<f64>, String> {
        let mut line = cmd.to_string();
        for x in args.iter().flat_map(|a| a.iter()) {
            line.push_str(&format!(" {x:e}"));
        }
        line.push('\n');
        let fail = |e: String| format!("{}: {e}", self.name);
        self.stdin
            .write_all(line.as_bytes())
            .and_then(|_| self.stdin.flush())
            .map_err(|e| fail(e.to_string()))?;
        let mut reply = String::new();
        self.stdout
            .read_line(&mut reply)
            .map_err(|e| fail(e.to_string()))?;
        let mut words = reply.split_whitespace();
        if words.next() != Some("ok") {
            return Err(fail(format!("`{}` answered `{}`", cmd, reply.trim())));
        }
        words
            .map(|w| w.parse::<f64>().map_err(|e| fail(format!("{w}: {e}"))))
            .collect()
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.stdin.write_all(b"quit\n");
        let _ = self.stdin.flush();
        let _ = self.child.wait();
    }
}

/// The chain in KDL's segment convention, as benches/robots/kdl_peer.cpp reads it.
fn kdl_chain_text(chain: &Chain, gravity: &Vector3<f64>) -> String {
    let nums = |xs: &[f64]| {
        xs.iter()
            .map(|x| format!("{x:e}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let mut s = format!("gravity {}\n", nums(gravity.as_slice()));
    for (j, b) in chain.joints().iter().zip(chain.bodies()) {
        let r = j.tree_rotation.transpose(); // column-major storage: the transpose is row-major
        let (c, ic) = (b.com(), b.inertia_com());
        let [ixx, ixy, ixz, iyy, iyz, izz] = eka_chain::urdf::inertia_entries(&ic);
        s += &format!(
            "joint {} {} {} {} {} {} {} {ixx} {ixy} {ixz} {iyy} {iyz} {izz}\n",
            if j.kind == JointKind::Prismatic {
                "P"
            } else {
                "R"
            },
            j.name,
            nums(j.tree_translation.as_slice()),
            nums(j.axis.as_slice()),
            nums(r.as_slice()),
            b.mass,
            nums(c.as_slice()),
        );
    }
    let (r, p) = chain.tip_offset();
    s += &format!(
        "tip {} {}\n",
        nums(r.transpose().as_slice()),
        nums(p.as_slice())
    );
    s
}

// ---------------------------------------------------------------------------------------------
// Options
// ---------------------------------------------------------------------------------------------

#[derive(Clone)]
struct RobotSpec {
    name: String,
    urdf: String,
    tip: String,
    task: Task,
}

struct Options {
    robots: Vec<RobotSpec>,
    kdl: Option<String>,
    pin: Option<String>,
    /// The compiler flags the peers were built with, for the speed table's text.
    peer_flags: Option<String>,
    speed: bool,
    quality: bool,
    /// TRAC-IK's protocol (`--ik`): `poses` random poses per robot.
    ik: bool,
    poses: usize,
    targets: usize,
    seed: u64,
    horizon: f64,
    threads: usize,
    calls: usize,
    batches: usize,
    settings: LoopSettings,
    /// `--methods a,b`: only these methods in the quality table (every method when empty).
    methods: Vec<String>,
    markdown: Vec<String>,
    out: String,
}

fn parse_robot(s: &str) -> Result<RobotSpec, String> {
    let bad = || format!("--robot {s}: give NAME=URDF:TIP:TASK");
    let (name, rest) = s.split_once('=').ok_or_else(bad)?;
    let mut parts = rest.rsplitn(3, ':');
    let task = parts.next().ok_or_else(bad)?;
    let tip = parts.next().ok_or_else(bad)?;
    let urdf = parts.next().ok_or_else(bad)?;
    let task = Task::from_name(task).ok_or_else(|| format!("--robot {s}: unknown task {task}"))?;
    Ok(RobotSpec {
        name: name.into(),
        urdf: urdf.into(),
        tip: tip.into(),
        task,
    })
}

fn parse_args(args: impl Iterator<Item = String>) -> Result<Options, String> {
    let mut o = Options {
        robots: Vec::new(),
        kdl: None,
        pin: None,
        peer_flags: None,
        speed: false,
        quality: false,
        ik: false,
        poses: 10_000,
        targets: 50,
        seed: 1,
        horizon: 10.0,
        threads: 2,
        calls: 20_000,
        batches: 15,
        // The robot allocators' defaults (the FMUs' and the C API's).
        settings: LoopSettings {
            tv: eka_chain::robot::DEFAULT_T_V,
            headroom: 0.95,
            w_saturation: None,
            scaled: false,
            overrides: &[],
            direction_rows: None,
        },
        methods: Vec::new(),
        markdown: Vec::new(),
        out: "out".into(),
    };
    let mut args = args.peekable();
    while let Some(a) = args.next() {
        let mut val = || args.next().ok_or(format!("{a} needs a value"));
        let num = |v: String| v.parse::<f64>().map_err(|e| format!("{v}: {e}"));
        match a.as_str() {
            "--robot" => o.robots.push(parse_robot(&val()?)?),
            "--kdl-peer" => o.kdl = Some(val()?),
            "--pin-peer" => o.pin = Some(val()?),
            "--peer-cxxflags" => o.peer_flags = Some(val()?),
            "--speed" => o.speed = true,
            "--quality" => o.quality = true,
            "--ik" => o.ik = true,
            "--poses" => o.poses = (num(val()?)? as usize).max(1),
            "--targets" => o.targets = num(val()?)? as usize,
            "--seed" => o.seed = num(val()?)? as u64,
            "--horizon" => o.horizon = num(val()?)?,
            "--threads" => o.threads = (num(val()?)? as usize).max(1),
            "--calls" => o.calls = (num(val()?)? as usize).max(1),
            "--batches" => o.batches = (num(val()?)? as usize).max(1),
            "--tv" => o.settings.tv = num(val()?)?,
            "--headroom" => o.settings.headroom = num(val()?)?,
            "--scaled-tuning" => o.settings.scaled = true,
            "--set" => {
                let v = val()?;
                let (name, x) = v
                    .split_once('=')
                    .ok_or(format!("--set {v}: give NAME=VALUE"))?;
                let mut all = o.settings.overrides.to_vec();
                all.push((name.to_string(), num(x.to_string())?));
                // The settings are Copy and live for the whole run.
                o.settings.overrides = Box::leak(all.into_boxed_slice());
            }
            "--direction-rows" => {
                let r = num(val()?)?;
                if !(r > 0.0 && r.is_finite()) {
                    return Err(format!("--direction-rows {r}: give a noise > 0"));
                }
                o.settings.direction_rows = Some(r);
            }
            "--w-saturation" => {
                let name = val()?;
                let p = eka_core::params::ENUMS
                    .iter()
                    .find(|p| p.name == "w_saturation");
                let item = p.and_then(|p| p.items.iter().find(|i| i.name == name));
                o.settings.w_saturation = Some(
                    item.ok_or(format!("--w-saturation {name}: not an item"))?
                        .value,
                );
            }
            "--methods" => o.methods = val()?.split(',').map(String::from).collect(),
            "--markdown" => o.markdown.push(val()?),
            "--out" => o.out = val()?,
            _ => return Err(format!("unknown argument {a}")),
        }
    }
    if !o.speed && !o.quality && !o.ik {
        (o.speed, o.quality) = (true, true);
    }
    if o.robots.is_empty() {
        return Err("give at least one --robot NAME=URDF:TIP:TASK".into());
    }
    Ok(o)
}

// ---------------------------------------------------------------------------------------------
// Agreement
// ---------------------------------------------------------------------------------------------

/// The largest differences (FK position m, FK rotation entries, RNEA N·m, forward dynamics
/// rad/s²) between eka-chain and a peer over `k` random states.
#[derive(Clone, Copy, Debug, Default)]
struct Agreement {
    fk_p: f64,
    fk_r: f64,
    rnea: f64,
    fd: f64,
}

impl Agreement {
    fn max(&self) -> f64 {
        self.fk_p.max(self.fk_r).max(self.rnea).max(self.fd)
    }
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "peer answer of the wrong length");
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// A random state: q from the targets' generator, q̇ and q̈ uniform in [−1, 1].
fn random_state(chain: &Chain, rng: &mut Rng) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let q = random_configuration(chain, rng);
    let qd = (0..chain.n()).map(|_| rng.uniform(-1.0, 1.0)).collect();
    let acc = (0..chain.n()).map(|_| rng.uniform(-1.0, 1.0)).collect();
    (q, qd, acc)
}

/// The inputs of both speed tables: the first random state of `seed` and τ = our RNEA of it,
/// with the dynamics that computed it (gravity (0, 0, −9.81)).
fn speed_inputs(chain: &Chain, seed: u64) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>, Dynamics) {
    let (q, qd, acc) = random_state(chain, &mut Rng::from_state(seed));
    let mut dynamics = Dynamics::new(chain);
    dynamics.set_gravity(Vector3::new(0.0, 0.0, -9.81));
    let mut tau = vec![0.0; chain.n()];
    dynamics.rnea(chain, &q, &qd, &acc, &mut tau);
    (q, qd, acc, tau, dynamics)
}

fn agreement(chain: &Chain, peer: &mut Peer, k: usize, seed: u64) -> Result<Agreement, String> {
    let n = chain.n();
    let mut kin = Kinematics::new(chain);
    let mut dynamics = Dynamics::new(chain);
    dynamics.set_gravity(Vector3::new(0.0, 0.0, -9.81));
    let mut rng = Rng::from_state(seed);
    let mut a = Agreement::default();
    let (mut tau, mut qdd) = (vec![0.0; n], vec![0.0; n]);
    for _ in 0..k {
        let (q, qd, acc) = random_state(chain, &mut rng);
        kin.update(chain, &q);
        let fk = peer.ask("fk", &[&q])?;
        a.fk_p = a
            .fk_p
            .max(max_diff(kin.tip_position().as_slice(), &fk[..3]));
        let r = kin.tip_rotation().transpose();
        a.fk_r = a.fk_r.max(max_diff(r.as_slice(), &fk[3..12]));
        dynamics.rnea(chain, &q, &qd, &acc, &mut tau);
        a.rnea = a
            .rnea
            .max(max_diff(&tau, &peer.ask("rnea", &[&q, &qd, &acc])?));
        dynamics.aba(chain, &q, &qd, &tau, &mut qdd);
        a.fd = a.fd.max(max_diff(&qdd, &peer.ask("fd", &[&q, &qd, &tau])?));
    }
    Ok(a)
}

// ---------------------------------------------------------------------------------------------
// Speed
// ---------------------------------------------------------------------------------------------

fn thread_seconds() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    t.tv_sec as f64 + 1e-9 * t.tv_nsec as f64
}

/// The median over `batches` batches of `calls` calls of `f`, ns per call, in the thread's CPU
/// time, after a warm-up of `calls / 10 + 1` calls (benches/robots/peer.hpp's rule, so that the
/// three programs are timed alike). For the rows that have no peer.
fn median_ns(calls: usize, batches: usize, mut f: impl FnMut() -> f64) -> f64 {
    warm_up(calls, &mut f);
    median((0..batches).map(|_| batch_ns(calls, &mut f)).collect())
}

/// `calls / 10 + 1` untimed calls of `f`.
fn warm_up(calls: usize, f: &mut impl FnMut() -> f64) {
    let mut sink = 0.0;
    for _ in 0..calls / 10 + 1 {
        sink += f();
    }
    std::hint::black_box(sink);
}

/// One timed batch of `calls` calls of `f`, ns per call in the thread's CPU time.
fn batch_ns(calls: usize, f: &mut impl FnMut() -> f64) -> f64 {
    let mut sink = 0.0;
    let t0 = thread_seconds();
    for _ in 0..calls {
        sink += f();
    }
    let t = thread_seconds() - t0;
    std::hint::black_box(sink);
    t / calls as f64 * 1e9
}

/// One computation timed in ours and in each peer, alternated: `batches` rounds, each a batch of
/// ours next to a batch of every peer in turn (ours, KDL, ours, Pinocchio), every batch after its
/// own warm-up (the peers': `bench <what> N 1`, one batch of peer.hpp's rule), the order within a
/// pair swapped every other round. The speed of a shared machine swings within minutes; two
/// adjacent batches see nearly the same machine, so each pair gives one ratio.
struct Paired {
    /// Every batch of ours, ns per call.
    ours: Vec<f64>,
    /// Per peer (in the order given), its batches and the ratios ours / peer of each pair.
    peers: Vec<Option<(Vec<f64>, Vec<f64>)>>,
}

fn paired(
    calls: usize,
    batches: usize,
    mut ours: impl FnMut() -> f64,
    peers: &mut [Option<&mut Peer>],
    what: &str,
    args: &[&[f64]],
) -> Result<Paired, String> {
    let mut out = Paired {
        ours: Vec::new(),
        peers: peers
            .iter()
            .map(|p| p.as_ref().map(|_| (Vec::new(), Vec::new())))
            .collect(),
    };
    let ask = format!("bench {what} {calls} 1");
    for round in 0..batches {
        for (p, slot) in peers.iter_mut().zip(&mut out.peers) {
            let (Some(p), Some((theirs, ratios))) = (p, slot) else {
                continue;
            };
            let mut mine = || {
                warm_up(calls, &mut ours);
                batch_ns(calls, &mut ours)
            };
            let (a, t) = if round % 2 == 0 {
                let a = mine();
                (a, p.ask(&ask, args)?[0])
            } else {
                let t = p.ask(&ask, args)?[0];
                (mine(), t)
            };
            out.ours.push(a);
            theirs.push(t);
            ratios.push(a / t);
        }
    }
    if out.ours.is_empty() {
        warm_up(calls, &mut ours);
        out.ours = (0..batches).map(|_| batch_ns(calls, &mut ours)).collect();
    }
    Ok(out)
}

/// The loop's settings shared by every method: T_v of the velocity loop and q̇_sat as a share
/// of the URDF velocity limits (the allocator's parameters `T_v` and `qd_sat`).
#[derive(Clone, Copy, Debug)]
struct LoopSettings {
    tv: f64,
    headroom: f64,
    /// `w_saturation` (a code of the core's WSaturation); `None`: the allocator's default.
    w_saturation: Option<i32>,
    /// The tuning at the robot's scale ([`RobotSettings::scale_tuning`]).
    scaled: bool,
    /// Parameters of the allocator set by name after the rest (`--set NAME=VALUE`): Real ones,
    /// and an enumeration by its code.
    overrides: &'static [(String, f64)],
    /// The EKF's direction rows with this noise (`--direction-rows R`, TaskEkf's
    /// set_direction_rows, docs/paper-notes.md §19); None: none, as the FMUs.
    direction_rows: Option<f64>,
}

/// A robot allocator with its defaults but for the settings of `s`.
fn configured_allocator(robot: &Arc<Robot>, s: LoopSettings) -> RobotAllocator {
    let mut a = RobotAllocator::new(robot.clone());
    let (vars, l) = allocator_table(robot);
    let var = |name: &str| {
        let v = vars.iter().find(|v| v.name == name);
        v.unwrap_or_else(|| panic!("the allocator has no parameter {name}"))
    };
    let vr_of = |name: &str| var(name).value_reference;
    a.set_real(l.t_v.first, s.tv).expect("T_v");
    for (vr, j) in l.qd_sat.range().zip(robot.chain.joints()) {
        let v = j.limits.velocity;
        if v.is_finite() && v > 0.0 {
            a.set_real(vr as u32, s.headroom * v).expect("qd_sat");
        }
    }
    if s.scaled {
        // At the rate bounds just set.
        let mut rs = eka_chain::robot::RobotSettings::defaults(&robot.chain, robot.task);
        for (vr, j) in l.qd_sat.range().zip(0..) {
            rs.qd_sat[j] = a.get_real(vr as u32);
        }
        rs.scale_tuning(&robot.chain);
        for (p, span) in eka_chain::robot::tuning_params().zip(&l.tuning) {
            for (vr, v) in span.range().zip((p.get)(&rs.tuning)) {
                a.set_real(vr as u32, *v).expect("scaled tuning");
            }
        }
    }
    if let Some(code) = s.w_saturation {
        a.set_integer(vr_of("w_saturation"), code)
            .expect("w_saturation");
    }
    for (name, v) in s.overrides {
        // An enumeration (null_space, method, ...) is an Integer variable: its code, set as one.
        let p = var(name);
        let set = match p.base_type() {
            BaseType::Real => a.set_real(p.value_reference, *v),
            BaseType::Integer if v.fract() == 0.0 && v.abs() <= i32::MAX as f64 => {
                a.set_integer(p.value_reference, *v as i32)
            }
            t => Err(format!("a {} parameter, not a number", t.name())),
        };
        set.unwrap_or_else(|e| panic!("--set {name}={v}: {e}"));
    }
    a
}

/// The control configuration of that allocator (the FMU's parameters).
fn allocator_config(robot: &Arc<Robot>, s: LoopSettings) -> ChainControlConfig {
    configured_allocator(robot, s)
        .to_config()
        .expect("the allocator's settings are valid")
}

/// The median time (ns per call) of a side's batches and the ratios of its pairs of adjacent
/// batches.
type Timed = (f64, Vec<f64>);

/// A row of the speed table: the medians of our batches and, per peer, of its batches with the
/// ratios ours / peer of each pair of adjacent batches.
struct SpeedRow {
    what: String,
    ours: f64,
    kdl: Option<Timed>,
    pin: Option<Timed>,
}

fn speed(
    o: &Options,
    spec: &RobotSpec,
    robot: &Arc<Robot>,
    kdl: Option<&mut Peer>,
    pin: Option<&mut Peer>,
) -> Result<String, String> {
    let chain = &robot.chain;
    let n = chain.n();
    let (q, qd, acc, tau, mut dynamics) = speed_inputs(chain, o.seed);
    let (c, b) = (o.calls, o.batches);
    let mut out = vec![0.0; n];
    let mut peers = [kdl, pin];
    let mut rows = Vec::new();
    for (what, cmd, x) in [
        ("RNEA (inverse dynamics)", "rnea", &acc),
        ("ABA (forward dynamics; KDL: ChainFdSolver_RNE)", "fd", &tau),
    ] {
        let rnea = cmd == "rnea";
        let ours = || {
            if rnea {
                dynamics.rnea(chain, &q, &qd, x, &mut out);
            } else {
                dynamics.aba(chain, &q, &qd, x, &mut out);
            }
            out[0]
        };
        let p = paired(c, b, ours, &mut peers, cmd, &[&q, &qd, x])?;
        let [kdl, pin] = [0, 1].map(|i| p.peers[i].clone().map(|(t, r)| (median(t), r)));
        rows.push(SpeedRow {
            what: what.into(),
            ours: median(p.ours),
            kdl,
            pin,
        });
    }
    // The EKF step of the task, as the allocator runs it: a kinematic loop q ← q + Δq towards
    // the first reachable target, each timed call one sample (residual, w = sat(r), allocate).
    // Three cases: the limit rows configured (active only where a joint nears its limit), every
    // joint held inside its guard band (q fixed at half the margin from its lower limit, so that
    // the rows are processed at every sample: the most a step costs), and no limit rows.
    let cfg = allocator_config(robot, o.settings);
    let margin = cfg.limit_margin.unwrap_or(0.01);
    for (limits, band) in [(true, false), (true, true), (false, false)] {
        let mut c2 = cfg.clone();
        if !limits {
            c2.limit_margin = None;
        }
        let mut ctl =
            ChainController::new(chain.clone(), spec.task, &c2).map_err(|e| e.to_string())?;
        let mut kin = Kinematics::new(chain);
        let (_, y_ref) = reachable_target(chain, spec.task, &mut kin, &mut Rng::from_state(o.seed));
        let (m, alloc) = (spec.task.error_dim(), c2.alloc);
        let (mut qk, mut r, mut y) = (chain.default_configuration(), vec![0.0; m], vec![0.0; 7]);
        if band {
            for (x, j) in qk.iter_mut().zip(chain.joints()) {
                if j.limits.lower.is_finite() {
                    *x = j.limits.lower + 0.5 * margin;
                }
            }
        }
        let mut dq = vec![0.0; n];
        let (mut active_min, mut active_max) = (usize::MAX, 0);
        let ekf = ctl.ekf_mut().expect("an EKF method");
        ekf.parts_mut().kinematics_mut().set_reference(&y_ref);
        let t = median_ns(c / 10, b, || {
            ekf.parts_mut().kinematics_mut().residual(
                &qk,
                &mut r,
                &mut y[..spec.task.output_dim()],
            );
            let mut w = [0.0; 6];
            w[..m].copy_from_slice(&r);
            saturate_slice(&mut w[..m], alloc.w_sat, alloc.w_saturation);
            ekf.allocate(&qk, &w[..m], &mut dq);
            active_min = active_min.min(ekf.active_limit_rows());
            active_max = active_max.max(ekf.active_limit_rows());
            if !band {
                for i in 0..n {
                    qk[i] += dq[i];
                }
            }
            dq[0]
        });
        let rows_text = match (limits, band) {
            (false, _) => "no limit rows".to_string(),
            (true, false) => format!(
                "{n} limit rows configured, from the midpoints ({active_min}–{active_max} processed a step)"
            ),
            (true, true) => format!(
                "every joint in its guard band ({active_min}–{active_max} limit rows processed a step)"
            ),
        };
        rows.push(SpeedRow {
            what: format!("EKF step, {} task (m = {m}): {rows_text}", spec.task.name()),
            ours: t,
            kdl: None,
            pin: None,
        });
    }
    // The part of each EKF step that is the task's kinematics (FK, J_t, H of eq. 14).
    {
        let mut task = ChainTask::new(chain.clone(), spec.task);
        let m = spec.task.error_dim();
        let (mut j, mut h) = (
            nalgebra::DMatrix::zeros(m, n),
            nalgebra::DMatrix::zeros(m, n),
        );
        let t = median_ns(c, b, || {
            task.update(&q, &mut j, &mut h);
            j[(0, 0)]
        });
        rows.push(SpeedRow {
            what: "of an EKF step: the task's kinematics alone (FK, J_t, H)".into(),
            ours: t,
            kdl: None,
            pin: None,
        });
    }
    let mut md = format!(
        "{} (`{}`, tip `{}`, n = {n}), {}, load average {} at the start; each program's thread \
         CPU time, the same inputs for all. RNEA and ABA: {b} rounds, each a batch of {c} calls \
         of ours next to one of each peer in turn (ours, KDL, ours, Pinocchio; which of a pair \
         goes first swaps every round), the medians of the batches; ours / peer is the median of the \
         ratios of the {b} adjacent pairs, their quartiles in brackets. The EKF rows: medians of \
         {b} batches of {} samples.{}\n\n\
         | what | eka-chain (Rust) | KDL | Pinocchio C++ | ours / Pinocchio | ours / KDL |\n\
         |---|---|---|---|---|---|\n",
        spec.name,
        spec.urdf.rsplit('/').next().unwrap_or(&spec.urdf),
        spec.tip,
        eka_tools::machine(),
        std::fs::read_to_string("/proc/loadavg")
            .ok()
            .and_then(|l| l.split_whitespace().next().map(String::from))
            .unwrap_or_else(|| "?".into()),
        c / 10,
        o.peer_flags.as_ref().map_or(String::new(), |f| format!(
            " The C++ peers built with `{f}`."
        ))
    );
    for r in &rows {
        md += &format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            r.what,
            fmt_ns(r.ours),
            opt_ns(&r.kdl),
            opt_ns(&r.pin),
            ratio_text(&r.pin),
            ratio_text(&r.kdl)
        );
    }
    Ok(md)
}

/// A time per call as the tables give it.
fn fmt_ns(ns: f64) -> String {
    if ns >= 1000.0 {
        format!("{:.2} µs", ns / 1000.0)
    } else {
        format!("{ns:.0} ns")
    }
}

/// The median time of a peer's batches, "—" without that peer.
fn opt_ns(x: &Option<Timed>) -> String {
    x.as_ref().map_or("—".into(), |(t, _)| fmt_ns(*t))
}

/// The median of the pairs' ratios and, in brackets, their quartiles; "—" without them.
fn ratio_text(x: &Option<Timed>) -> String {
    x.as_ref().map_or("—".into(), |(_, r)| {
        let mut v = r.clone();
        v.sort_by(f64::total_cmp);
        let k = v.len() - 1;
        format!(
            "{:.2} ({:.2}–{:.2})",
            median(v.clone()),
            v[k / 4],
            v[k - k / 4]
        )
    })
}

// ---------------------------------------------------------------------------------------------
// Speed through the C API
// ---------------------------------------------------------------------------------------------

/// Loads our robot through the C API into a peer's process (benches/robots/capi.hpp), with the
/// allocator of eka_robot_config_default's defaults.
fn load_ours(peer: &mut Peer, spec: &RobotSpec) -> Result<(), String> {
    let cmd = format!("ours {} {} {}", spec.task as i32, spec.tip, spec.urdf);
    peer.ask(&cmd, &[])?;
    Ok(())
}

/// The controller the C API's allocator runs, built in Rust: eka_robot_config_default's
/// settings (the robot FMU's defaults).
fn default_controller(chain: &Chain, task: Task) -> Result<ChainController, String> {
    let cfg = RobotSettings::defaults(chain, task).to_config(chain.n())?;
    ChainController::new(chain.clone(), task, &cfg).map_err(|e| e.to_string())
}

/// The inputs of the EKF step rows: q0 (the chain's default configuration), the first reachable
/// target of the seed, and the twist that KDL's velocity IK gets (that target's residual at q0).
fn step_inputs(chain: &Chain, task: Task, seed: u64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut kin = Kinematics::new(chain);
    let (_, y_ref) = reachable_target(chain, task, &mut kin, &mut Rng::from_state(seed));
    let q0 = chain.default_configuration();
    let mut t = ChainTask::new(chain.clone(), task);
    let (mut r, mut y) = (vec![0.0; task.error_dim()], vec![0.0; task.output_dim()]);
    t.set_reference(&y_ref);
    t.residual(&q0, &mut r, &mut y);
    let mut v = [0.0; 6];
    v[..r.len()].copy_from_slice(&r);
    (q0, y_ref, v.to_vec())
}

/// The largest differences between our C API, called in a peer's process, and that peer's own
/// computations there (FK position m and rotation entries, the Jacobian, RNEA N·m, forward
/// dynamics rad/s²) over `k` random states; and between one step of the C API's allocator and
/// of the same controller in Rust (τ and Δq).
#[derive(Clone, Copy, Debug, Default)]
struct CapiAgreement {
    fk_p: f64,
    fk_r: f64,
    jac: f64,
    rnea: f64,
    fd: f64,
    step: f64,
}

impl CapiAgreement {
    fn max(&self) -> f64 {
        [self.fk_r, self.jac, self.rnea, self.fd, self.step]
            .into_iter()
            .fold(self.fk_p, f64::max)
    }
}

fn capi_agreement(
    chain: &Chain,
    task: Task,
    peer: &mut Peer,
    k: usize,
    seed: u64,
) -> Result<CapiAgreement, String> {
    let (n, m) = (chain.n(), task.output_dim());
    let mut dynamics = Dynamics::new(chain);
    dynamics.set_gravity(Vector3::new(0.0, 0.0, -9.81));
    let mut rng = Rng::from_state(seed);
    let mut a = CapiAgreement::default();
    let mut tau = vec![0.0; n];
    for _ in 0..k {
        let (q, qd, acc) = random_state(chain, &mut rng);
        // Ours: y[m] J[6n]; the peer's: p[3] R[9] (row-major) J[6n].
        let (ours, theirs) = (peer.ask("capi fk", &[&q])?, peer.ask("jac", &[&q])?);
        a.fk_p = a.fk_p.max(max_diff(&ours[..3], &theirs[..3]));
        if task == Task::Pose {
            let r = UnitQuaternion::from_quaternion(Quaternion::new(
                ours[3], ours[4], ours[5], ours[6],
            ))
            .to_rotation_matrix()
            .into_inner()
            .transpose();
            a.fk_r = a.fk_r.max(max_diff(r.as_slice(), &theirs[3..12]));
        }
        a.jac = a.jac.max(max_diff(&ours[m..], &theirs[12..]));
        let x: [&[f64]; 3] = [&q, &qd, &acc];
        a.rnea = a.rnea.max(max_diff(
            &peer.ask("capi rnea", &x)?,
            &peer.ask("rnea", &x)?,
        ));
        dynamics.rnea(chain, &q, &qd, &acc, &mut tau);
        let x: [&[f64]; 3] = [&q, &qd, &tau];
        a.fd =
            a.fd.max(max_diff(&peer.ask("capi fd", &x)?, &peer.ask("fd", &x)?));
    }
    let (q0, y_ref, _) = step_inputs(chain, task, seed);
    let zero = vec![0.0; n];
    let mut ctl = default_controller(chain, task)?;
    ctl.sample(&q0, &zero, &y_ref, &mut tau)
        .map_err(|e| e.to_string())?;
    let ours = peer.ask("capi step", &[&q0, &zero, &y_ref])?;
    a.step = max_diff(&ours[..n], &tau).max(max_diff(&ours[n..], ctl.last_dq()));
    Ok(a)
}

/// A row of the table through the C API: our C-API batches (from every peer's process), the
/// Rust-level batches paired with C-API ones (their median, the ratios C API / Rust), and
/// per peer its batches' median with the ratios ours (C API) / peer of the in-process pairs.
struct CapiRow {
    what: String,
    ours: Vec<f64>,
    /// The Rust-level median and ratios, and the median of the pairs' differences C API − Rust.
    rust: Option<(Timed, f64)>,
    kdl: Option<Timed>,
    pin: Option<Timed>,
}

/// `pair <what> N R args` of capi.hpp: R rounds in the peer's process, ours through the C API
/// next to the peer's own call; (our batches, the peer's median and the ratios ours / peer).
fn in_process(
    peer: &mut Peer,
    what: &str,
    calls: usize,
    rounds: usize,
    args: &[&[f64]],
) -> Result<(Vec<f64>, Timed), String> {
    let t = peer.ask(&format!("pair {what} {calls} {rounds}"), args)?;
    if t.len() != 2 * rounds {
        return Err(format!("{}: pair {what}: {} values", peer.name, t.len()));
    }
    let (ours, theirs) = t.split_at(rounds);
    let ratios = ours.iter().zip(theirs).map(|(a, b)| a / b).collect();
    Ok((ours.to_vec(), (median(theirs.to_vec()), ratios)))
}

fn capi_speed(
    o: &Options,
    spec: &RobotSpec,
    robot: &Arc<Robot>,
    mut kdl: Option<&mut Peer>,
    mut pin: Option<&mut Peer>,
) -> Result<String, String> {
    let chain = &robot.chain;
    let (n, task) = (chain.n(), spec.task);
    let (q, qd, acc, tau, mut dynamics) = speed_inputs(chain, o.seed);
    let mut kin = Kinematics::new(chain);
    let (mut out, mut y) = (vec![0.0; n], vec![0.0; task.output_dim()]);
    let (q0, y_ref, v) = step_inputs(chain, task, o.seed);
    let mut ctl = default_controller(chain, task)?;
    let (mut qk, zero, mut tau_k) = (q0.clone(), vec![0.0; n], vec![0.0; n]);
    let (c, b) = (o.calls, o.batches);
    let mut rows = Vec::new();
    for (k, what, label, args) in [
        (
            0,
            "fkj",
            "FK + Jacobian (the tip's pose and J)",
            vec![&q[..]],
        ),
        (1, "jac", "Jacobian alone", vec![&q[..]]),
        (
            2,
            "rnea",
            "RNEA (inverse dynamics)",
            vec![&q[..], &qd[..], &acc[..]],
        ),
        (
            3,
            "fd",
            "ABA (forward dynamics; KDL: ChainFdSolver_RNE)",
            vec![&q[..], &qd[..], &tau[..]],
        ),
        (
            4,
            "step",
            "EKF step, eka_robot_allocator_step with the defaults (KDL: one ChainIkSolverVel_wdls \
             solve, not the same computation)",
            vec![&q0[..], &y_ref[..], &v[..]],
        ),
    ] {
        let calls = if what == "step" { c / 10 } else { c };
        // Our Rust-level call of the same computation (chosen by number: no string compare per
        // timed call).
        let rust = || match k {
            0 => {
                kin.update(chain, &q);
                task.output(&kin, &mut y);
                y[0] + kin.jacobian()[(0, 0)]
            }
            1 => {
                kin.update(chain, &q);
                kin.jacobian()[(0, 0)]
            }
            2 => {
                dynamics.rnea(chain, &q, &qd, &acc, &mut out);
                out[0]
            }
            3 => {
                dynamics.aba(chain, &q, &qd, &tau, &mut out);
                out[0]
            }
            _ => {
                ctl.sample(&qk, &zero, &y_ref, &mut tau_k)
                    .expect("a step of the default controller");
                for (x, d) in qk.iter_mut().zip(ctl.last_dq()) {
                    *x += d;
                }
                ctl.last_dq()[0]
            }
        };
        let mut ours = Vec::new();
        let mut row = |peer: &mut Option<&mut Peer>| -> Result<_, String> {
            let has = what != "step" || peer.as_ref().is_some_and(|p| p.name == "kdl_peer");
            match peer {
                Some(p) if has => {
                    let (mine, theirs) = in_process(p, what, calls, b, &args)?;
                    ours.extend(mine);
                    Ok(Some(theirs))
                }
                _ => Ok(None),
            }
        };
        let (kdl_t, pin_t) = (row(&mut kdl)?, row(&mut pin)?);
        // The C API's cost over the same computation in Rust: a Rust batch here next to a C-API
        // batch in a peer's process (the first peer's), as the Rust-level table pairs programs.
        let host = kdl.as_deref_mut().or(pin.as_deref_mut());
        let rust = match host {
            Some(h) => {
                let p = paired(
                    calls,
                    b,
                    rust,
                    &mut [Some(h)],
                    &format!("capi-{what}"),
                    &args,
                )?;
                // paired's ratios are Rust / C API; its batches are in pair order on both sides.
                let (capi, r) = p.peers[0].clone().expect("a host");
                let extra = median(capi.iter().zip(&p.ours).map(|(a, b)| a - b).collect());
                Some(((median(p.ours), r.iter().map(|x| 1.0 / x).collect()), extra))
            }
            None => None,
        };
        rows.push(CapiRow {
            what: label.into(),
            ours,
            rust,
            kdl: kdl_t,
            pin: pin_t,
        });
    }
    let mut md = format!(
        "The same run, through the C API: `libekf_allocator.so` (`eka_robot_*`, include/\
         ekf_allocator.h) called from each peer's own process, {b} rounds there, each a batch of \
         {c} calls of ours next to one of the peer's (which goes first swaps every round; the \
         EKF step: {} calls), the same inputs as above. Ours, C API: the median of our batches in \
         both processes; ours / peer: the median of the {b} in-process pairs' ratios, quartiles \
         in brackets. Ours, Rust: the same computation in Rust (bench-robots), each batch next to \
         a C-API batch in the first peer's process; C API / Rust: the median of those {b} pairs' \
         ratios, quartiles in brackets, and the median of their differences per call (the \
         columns' medians come from other batches, so their quotient is not this ratio). FK + Jacobian: ours `eka_robot_kinematics` (one FK pass \
         for both), in Rust one `Kinematics::update` + the pose, KDL \
         `ChainFkSolverPos_recursive` + `ChainJntToJacSolver`, Pinocchio \
         `computeFrameJacobian(LOCAL_WORLD_ALIGNED)` (one pass that also sets the tip frame's \
         placement). Jacobian alone: `eka_robot_jacobian` (its FK pass included), \
         `Kinematics::update`, `ChainJntToJacSolver`, Pinocchio's same call. RNEA and ABA under \
         the same gravity (0, 0, −9.81) on both sides. EKF step: `eka_robot_allocator_step` of \
         the Panda's pose task with `eka_robot_config_default`'s defaults (limit rows on), in a \
         kinematic loop q ← q + Δq (q̇ = 0) from the default configuration towards the first \
         target, in Rust `ChainController::sample` with the same settings; KDL's figure beside \
         it is one `ChainIkSolverVel_wdls::CartToJnt` (KDL's defaults, the first sample's \
         residual as the twist), a velocity-IK solve and not an EKF step.\n\n\
         | what | ours, C API | ours, Rust | C API / Rust | KDL | Pinocchio C++ | ours (C API) / \
         Pinocchio | ours (C API) / KDL |\n|---|---|---|---|---|---|---|---|\n",
        c / 10
    );
    for r in &rows {
        md += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} |\n",
            r.what,
            fmt_ns(median(r.ours.clone())),
            opt_ns(&r.rust.as_ref().map(|(t, _)| t.clone())),
            r.rust.as_ref().map_or("—".into(), |(t, d)| format!(
                "{}, {d:+.0} ns",
                ratio_text(&Some(t.clone()))
            )),
            opt_ns(&r.kdl),
            opt_ns(&r.pin),
            ratio_text(&r.pin),
            ratio_text(&r.kdl)
        );
    }
    Ok(md)
}

// ---------------------------------------------------------------------------------------------
// Quality
// ---------------------------------------------------------------------------------------------

/// A method of the quality table: one of the chain allocator's, or a KDL solver in the same loop.
#[derive(Clone, Debug)]
enum Method {
    /// An item of the allocator's `method` enumeration (name, value).
    Allocator(&'static str, i32),
    /// KDL's ChainIkSolverVel_pinv or _wdls ("pinv", "wdls").
    Kdl(&'static str),
}

impl Method {
    fn name(&self) -> String {
        match self {
            Method::Allocator(n, _) => n.to_string(),
            Method::Kdl(s) => format!("KDL {s}"),
        }
    }
}

/// The methods of the chain allocator: the items of the `method` enumeration in its model
/// description, so that a method added there is benchmarked here without a change.
fn allocator_methods(robot: &Robot) -> Vec<Method> {
    let (vars, _) = allocator_table(robot);
    let v = vars
        .iter()
        .find(|v| v.name == "method")
        .expect("the allocator has a method parameter");
    match v.kind {
        Kind::Integer {
            enumeration: Some(e),
            ..
        } => e
            .items
            .iter()
            .map(|i| Method::Allocator(i.name, i.value))
            .collect(),
        _ => panic!("method is no enumeration"),
    }
}

/// The figures of one closed-loop run.
#[derive(Clone, Debug, Default)]
struct Outcome {
    success: bool,
    /// The first time from which the errors stay below the tolerances to the end (successes).
    t_conv: f64,
    final_p: f64,
    final_o: f64,
    /// The largest distance of the tip from the segment start–target (m).
    excursion: f64,
    /// The largest amount by which any joint went past a URDF position limit (0: none).
    overshoot: f64,
    /// max |q̇_i| / q̇_sat,i.
    rate_ratio: f64,
    /// The smallest distance of a joint to its URDF limits at the end (negative: past it).
    final_limit_distance: f64,
}

/// The Δq source of a run: the allocator model (its own velocity loop gives τ), or a KDL solver
/// whose Δq goes into the same velocity loop.
enum Controller {
    Allocator(Box<RobotAllocator>, eka_models::robot::AllocatorLayout, f64),
    Kdl(Box<KdlLoop>),
}

/// The velocity loop around a KDL solver (the protocol of docs/benchmarks.md "Real robots").
struct KdlLoop {
    which: &'static str,
    task: ChainTask,
    dynamics: Dynamics,
    cfg: ChainControlConfig,
    r: Vec<f64>,
    y: Vec<f64>,
    u: Vec<f64>,
    zero: Vec<f64>,
}

impl Controller {
    /// τ for the sample (q, q̇) with target y_ref.
    fn sample(
        &mut self,
        peer: Option<&mut Peer>,
        t: f64,
        q: &[f64],
        qd: &[f64],
        y_ref: &[f64],
        tau: &mut [f64],
    ) -> Result<(), String> {
        match self {
            Controller::Allocator(a, l, ts) => {
                let ts = *ts;
                for (span, x) in [(l.y_ref, y_ref), (l.q, q), (l.qd, qd)] {
                    for (vr, v) in span.range().zip(x) {
                        a.set_real(vr as u32, *v)?;
                    }
                }
                a.do_step(t, ts, &mut Warnings::default())?;
                for (vr, x) in l.tau.range().zip(tau.iter_mut()) {
                    *x = a.get_real(vr as u32);
                }
                Ok(())
            }
            Controller::Kdl(k) => {
                let KdlLoop {
                    which,
                    task,
                    dynamics,
                    cfg,
                    r,
                    y,
                    u,
                    zero,
                } = &mut **k;
                let peer = peer.ok_or("no KDL peer")?;
                let a = cfg.alloc;
                task.set_reference(y_ref);
                task.residual(q, r, y);
                let m = r.len();
                saturate_slice(r, a.w_sat, a.w_saturation);
                // The twist whose solution solves J_t Δq = w: the position rows as they are, the
                // orientation rows through L (ė_o = −L ω, J_t = [J_v; L J_ω]).
                let mut v = [0.0; 6];
                v[..m.min(3)].copy_from_slice(&r[..m.min(3)]);
                if m == 6 {
                    let q_ref = UnitQuaternion::from_quaternion(Quaternion::new(
                        y_ref[3], y_ref[4], y_ref[5], y_ref[6],
                    ));
                    let (_, l) = orientation_error(&q_ref, &task.kinematics().tip_quaternion());
                    let w = l.try_inverse().unwrap_or_else(nalgebra::Matrix3::identity)
                        * Vector3::new(r[3], r[4], r[5]);
                    v[3..].copy_from_slice(w.as_slice());
                }
                let ans = peer.ask(&format!("ik {which}"), &[q, &v])?;
                let n = q.len();
                let mut dq = ans[..n].to_vec();
                let qd_sat = cfg.qd_sat.as_ref().expect("the allocator's q̇_sat");
                clamp_step_per_joint(&mut dq, qd_sat, a.ts);
                let tv = cfg.mass_scaled.expect("the allocator's T_v");
                // τ = M(q) (Δq/Ts − q̇) / T_v + g(q) = RNEA(q, 0, (Δq/Ts − q̇) / T_v).
                for i in 0..n {
                    u[i] = (dq[i] / a.ts - qd[i]) / tv;
                }
                dynamics.rnea(task.chain(), q, zero, u, tau);
                Ok(())
            }
        }
    }
}

fn run_case(
    robot: &Arc<Robot>,
    method: &Method,
    peer: Option<&mut Peer>,
    y_ref: &[f64],
    horizon: f64,
    settings: LoopSettings,
) -> Result<Outcome, String> {
    let chain = &robot.chain;
    let (n, task) = (chain.n(), robot.task);
    let cfg = allocator_config(robot, settings);
    let ts = cfg.alloc.ts;
    let mut ctl = match method {
        Method::Allocator(_, value) => {
            let mut a = configured_allocator(robot, settings);
            let (_, layout) = allocator_table(robot);
            a.set_integer(layout.enums.first, *value)?;
            a.exit_initialization(0.0, &mut Warnings::default())?;
            if let Some(r) = settings.direction_rows
                && let Some(ekf) = a.controller_mut().and_then(|c| c.ekf_mut())
            {
                ekf.set_direction_rows(Some(r)).map_err(|e| e.to_string())?;
            }
            Controller::Allocator(Box::new(a), layout, ts)
        }
        Method::Kdl(which) => {
            let mut dynamics = Dynamics::new(chain);
            dynamics.set_gravity(cfg.gravity);
            Controller::Kdl(Box::new(KdlLoop {
                which,
                task: ChainTask::new(chain.clone(), task),
                dynamics,
                cfg: cfg.clone(),
                r: vec![0.0; task.error_dim()],
                y: vec![0.0; task.output_dim()],
                u: vec![0.0; n],
                zero: vec![0.0; n],
            }))
        }
    };
    let mut peer = peer;
    let mut plant = ChainPlant::new(chain.clone(), cfg.gravity);
    let mut kin = Kinematics::new(chain);
    let qd_sat = cfg.qd_sat.clone().expect("the allocator's q̇_sat");
    let mut q = chain.default_configuration();
    let mut qd: Vec<f64> = vec![0.0; n];
    let mut tau = vec![0.0; n];
    let mut r = vec![0.0; task.error_dim()];
    kin.update(chain, &q);
    let start = *kin.tip_position();
    let goal = Vector3::new(
        y_ref[0],
        y_ref[1],
        if task == Task::Planar { 0.0 } else { y_ref[2] },
    );
    let steps = (horizon / ts).round() as usize;
    let mut out = Outcome::default();
    let mut last_bad = 0.0;
    let pos = task.error_dim().min(3);
    for k in 0..=steps {
        let t = k as f64 * ts;
        kin.update(chain, &q);
        task.residual(&kin, y_ref, &mut r);
        let p = r[..pos].iter().map(|x| x * x).sum::<f64>().sqrt();
        let o = r[pos..].iter().map(|x| x * x).sum::<f64>().sqrt();
        if p >= TOL_P || o >= TOL_O {
            last_bad = t;
        }
        let tip = kin.tip_position();
        let tip = Vector3::new(tip.x, tip.y, if task == Task::Planar { 0.0 } else { tip.z });
        out.excursion = out.excursion.max(segment_distance(tip, start, goal));
        for (i, j) in chain.joints().iter().enumerate() {
            let over = (j.limits.lower - q[i]).max(q[i] - j.limits.upper);
            out.overshoot = out.overshoot.max(over);
            out.rate_ratio = out.rate_ratio.max(qd[i].abs() / qd_sat[i]);
        }
        (out.final_p, out.final_o) = (p, o);
        out.final_limit_distance = chain
            .joints()
            .iter()
            .zip(&q)
            .map(|(j, x)| (x - j.limits.lower).min(j.limits.upper - x))
            .fold(f64::INFINITY, f64::min);
        if k == steps {
            break;
        }
        ctl.sample(peer.as_deref_mut(), t, &q, &qd, y_ref, &mut tau)?;
        plant.integrate(&mut q, &mut qd, &tau, ts);
        if q.iter().chain(&qd).any(|x| !x.is_finite()) {
            out.final_p = f64::INFINITY;
            break;
        }
    }
    out.success = out.final_p < TOL_P && out.final_o < TOL_O;
    out.t_conv = if last_bad == 0.0 { 0.0 } else { last_bad + ts };
    Ok(out)
}

#[derive(Debug)]
struct QualityTable {
    robot: String,
    methods: Vec<String>,
    results: Vec<Vec<Outcome>>,
}

/// The peers of a robot's quality rows: the KDL solvers, set up as the table's protocol says.
fn kdl_setup(peer: &mut Peer, task: Task, cfg: &ChainControlConfig) -> Result<(), String> {
    let w = match task {
        Task::Pose => [1.0; 6],
        Task::Position => [1.0, 1.0, 1.0, 0.0, 0.0, 0.0],
        Task::Planar => [1.0, 1.0, 0.0, 0.0, 0.0, 0.0],
    };
    let a = cfg.alloc;
    peer.ask("ikset", &[&[a.dls_lambda_max, a.dls_sigma_eps], &w])?;
    Ok(())
}

fn quality(
    o: &Options,
    robots: &[(RobotSpec, Arc<Robot>, String)],
    progress: bool,
) -> Result<Vec<QualityTable>, String> {
    // Work items: (robot, method), each with all its targets; taken by the threads in turn.
    let mut items = Vec::new();
    let mut tables = Vec::new();
    for (ri, (spec, robot, _)) in robots.iter().enumerate() {
        let mut methods = allocator_methods(robot);
        if o.kdl.is_some() {
            methods.extend([Method::Kdl("pinv"), Method::Kdl("wdls")]);
        }
        if !o.methods.is_empty() {
            let names: Vec<String> = methods.iter().map(Method::name).collect();
            if let Some(m) = o.methods.iter().find(|m| !names.contains(m)) {
                return Err(format!("--methods: no method {m} (there are {names:?})"));
            }
            methods.retain(|m| o.methods.contains(&m.name()));
        }
        let (vars, _) = allocator_table(robot);
        if let Some((name, _)) =
            (o.settings.overrides.iter()).find(|(name, _)| !vars.iter().any(|v| v.name == *name))
        {
            return Err(format!(
                "--set {name}: {} has no such parameter (an array's element is NAME[i])",
                spec.name
            ));
        }
        let mut kin = Kinematics::new(&robot.chain);
        let mut rng = Rng::from_state(o.seed);
        let targets: Vec<Vec<f64>> = (0..o.targets)
            .map(|_| reachable_target(&robot.chain, spec.task, &mut kin, &mut rng).1)
            .collect();
        for (mi, m) in methods.iter().enumerate() {
            items.push((ri, mi, m.clone(), targets.clone()));
        }
        tables.push(QualityTable {
            robot: spec.name.clone(),
            methods: methods.iter().map(Method::name).collect(),
            results: vec![Vec::new(); methods.len()],
        });
    }
    let next = AtomicUsize::new(0);
    type Done = Result<(usize, usize, Vec<Outcome>), String>;
    let done: Vec<Done> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..o.threads)
            .map(|_| {
                s.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        let Some((ri, mi, m, targets)) = items.get(k) else {
                            break;
                        };
                        let (spec, robot, chain_file) = &robots[*ri];
                        let res = (|| {
                            let mut peer = match m {
                                Method::Kdl(_) => {
                                    let prog = o.kdl.as_ref().unwrap();
                                    let mut p = Peer::spawn(
                                        "kdl_peer",
                                        prog,
                                        std::slice::from_ref(chain_file),
                                    )?;
                                    kdl_setup(
                                        &mut p,
                                        spec.task,
                                        &allocator_config(robot, o.settings),
                                    )?;
                                    Some(p)
                                }
                                _ => None,
                            };
                            let mut outs = Vec::new();
                            for y in targets {
                                outs.push(run_case(
                                    robot,
                                    m,
                                    peer.as_mut(),
                                    y,
                                    o.horizon,
                                    o.settings,
                                )?);
                            }
                            if progress {
                                let ok = outs.iter().filter(|x| x.success).count();
                                eprintln!(
                                    "bench-robots: {} {}: {ok}/{} reached",
                                    spec.name,
                                    m.name(),
                                    outs.len()
                                );
                            }
                            Ok((*ri, *mi, outs))
                        })();
                        mine.push(res);
                    }
                    mine
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().expect("a worker panicked"))
            .collect()
    });
    for d in done {
        let (ri, mi, outs) = d?;
        tables[ri].results[mi] = outs;
    }
    Ok(tables)
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let k = v.len();
    if k % 2 == 1 {
        v[k / 2]
    } else {
        0.5 * (v[k / 2 - 1] + v[k / 2])
    }
}

fn quality_table(t: &QualityTable, task: Task) -> String {
    let orient = task == Task::Pose;
    let mut md = format!(
        "**{}** ({} task)\n\n| method | success | success within the limits | misses: at a limit \
         / elsewhere | t_conv median / worst (s) | excursion median / max (m) | runs past a limit \
         | worst overshoot (rad) | max \\|q̇\\|/q̇_sat | final error, worst (m{}) |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
        t.robot,
        task.name(),
        if orient { " / rad" } else { "" }
    );
    for (name, res) in t.methods.iter().zip(&t.results) {
        let k = res.len();
        let ok: Vec<&Outcome> = res.iter().filter(|r| r.success).collect();
        let tc: Vec<f64> = ok.iter().map(|r| r.t_conv).collect();
        let worst_tc = tc.iter().cloned().fold(f64::NAN, f64::max);
        let ex: Vec<f64> = res.iter().map(|r| r.excursion).collect();
        let ex_max = ex.iter().cloned().fold(0.0, f64::max);
        let past = res.iter().filter(|r| r.overshoot > 0.0).count();
        let over = res.iter().map(|r| r.overshoot).fold(0.0, f64::max);
        let rate = res.iter().map(|r| r.rate_ratio).fold(0.0, f64::max);
        let fp = res.iter().map(|r| r.final_p).fold(0.0, f64::max);
        let fo = res.iter().map(|r| r.final_o).fold(0.0, f64::max);
        let clean = ok.iter().filter(|r| r.overshoot <= 0.0).count();
        let at_limit = res
            .iter()
            .filter(|r| !r.success && r.final_limit_distance < LIMIT_NEAR)
            .count();
        let tconv = if ok.is_empty() {
            "—".into()
        } else {
            format!("{:.2} / {:.2}", median(tc), worst_tc)
        };
        md += &format!(
            "| {name} | {}/{k} | {clean}/{k} | {at_limit} / {} | {tconv} | {:.3} / {:.3} | {past} | {} \
             | {rate:.2} | {fp:.1e}{} |\n",
            ok.len(),
            k - ok.len() - at_limit,
            median(ex),
            ex_max,
            if past == 0 {
                "—".into()
            } else {
                format!("{over:.3}")
            },
            if orient {
                format!(" / {fo:.1e}")
            } else {
                String::new()
            }
        );
    }
    md
}

// ---------------------------------------------------------------------------------------------

/// The markdown blocks of a run: `bench-robots-speed`, `bench-robots-capi` (the speed through the
/// C API; with --speed and a peer) and `bench-robots-quality`.
struct Tables {
    ik: Option<String>,
    speed: Option<String>,
    capi: Option<String>,
    quality: Option<String>,
}

fn run(o: &Options, progress: bool) -> Result<Tables, String> {
    std::fs::create_dir_all(&o.out).map_err(|e| format!("{}: {e}", o.out))?;
    let mut robots = Vec::new();
    for spec in &o.robots {
        let robot = Robot::from_urdf_file(&spec.urdf, &spec.tip, spec.task.name(), &spec.name)?;
        let file = format!("{}/kdl-chain-{}.txt", o.out, spec.name);
        let text = kdl_chain_text(&robot.chain, &Vector3::new(0.0, 0.0, -9.81));
        std::fs::write(&file, text).map_err(|e| format!("{file}: {e}"))?;
        robots.push((spec.clone(), Arc::new(robot), file));
    }
    // Agreement first: nothing is timed or compared against a peer that computes another chain.
    let mut agree_md = String::new();
    let mut pin = None;
    let mut kdl_first = None;
    for (i, (spec, robot, file)) in robots.iter().enumerate() {
        let mut peers = Vec::new();
        if let Some(k) = &o.kdl {
            peers.push(Peer::spawn("kdl_peer", k, std::slice::from_ref(file))?);
        }
        if let (Some(p), 0) = (&o.pin, i) {
            let mut args = vec![spec.urdf.clone(), spec.tip.clone()];
            args.extend(robot.chain.joints().iter().map(|j| j.name.clone()));
            peers.push(Peer::spawn("pin_peer", p, &args)?);
        }
        for mut peer in peers {
            let a = agreement(&robot.chain, &mut peer, 5, o.seed + 17)?;
            let line = format!(
                "{} against {}, 5 random states: FK position {:.1e} m, rotation {:.1e}, RNEA \
                 {:.1e} N·m, forward dynamics {:.1e} rad/s²",
                spec.name, peer.name, a.fk_p, a.fk_r, a.rnea, a.fd
            );
            eprintln!("bench-robots: {line}");
            agree_md += &format!("- {line}\n");
            if a.max().is_nan() || a.max() > AGREE {
                return Err(format!("{line}: above {AGREE:e}, nothing timed"));
            }
            match (peer.name.as_str(), i) {
                ("pin_peer", _) => pin = Some(peer),
                ("kdl_peer", 0) => kdl_first = Some(peer),
                _ => {}
            }
        }
    }
    // Our C API in each peer's process (the speed robot's peers), checked against the peer's own
    // computations there and against our Rust before anything is timed.
    let mut capi_agree_md = String::new();
    if o.speed {
        let (spec, robot, _) = &robots[0];
        for peer in [kdl_first.as_mut(), pin.as_mut()].into_iter().flatten() {
            load_ours(peer, spec)?;
            let a = capi_agreement(&robot.chain, spec.task, peer, 5, o.seed + 17)?;
            let line = format!(
                "{}, our C API in {}'s process against it, 5 random states: FK position {:.1e} \
                 m, rotation {:.1e}, Jacobian {:.1e}, RNEA {:.1e} N·m, forward dynamics {:.1e} \
                 rad/s²; one EKF step against ours in Rust: τ and Δq {:.1e}",
                spec.name, peer.name, a.fk_p, a.fk_r, a.jac, a.rnea, a.fd, a.step
            );
            eprintln!("bench-robots: {line}");
            capi_agree_md += &format!("- {line}\n");
            if a.max().is_nan() || a.max() > AGREE {
                return Err(format!("{line}: above {AGREE:e}, nothing timed"));
            }
        }
    }
    let (speed_md, capi_md) = if o.speed {
        let (spec, robot, _) = &robots[0];
        let (mut kdl, mut pin) = (kdl_first.as_mut(), pin.as_mut());
        let checked = "Agreement checked before timing:";
        let md = speed(o, spec, robot, kdl.as_deref_mut(), pin.as_deref_mut())?;
        let capi = match (kdl, pin) {
            (None, None) => None,
            (kdl, pin) => Some(format!(
                "{}\n{checked}\n\n{capi_agree_md}",
                capi_speed(o, spec, robot, kdl, pin)?
            )),
        };
        (Some(format!("{md}\n{checked}\n\n{agree_md}")), capi)
    } else {
        (None, None)
    };
    drop((kdl_first, pin));
    let quality_md = if o.quality {
        let wall = std::time::Instant::now();
        let tables = quality(o, &robots, progress)?;
        let mut md = format!(
            "{} targets per robot (seed {}, horizon {} s, T_v = {} s, q̇_sat = {} × the URDF \
             velocity limits{}), {} threads on {}: {:.0} s wall.\n\n",
            o.targets,
            o.seed,
            o.horizon,
            o.settings.tv,
            o.settings.headroom,
            match o.settings.w_saturation {
                None => String::new(),
                Some(code) => format!(", w_saturation code {code}"),
            } + if o.settings.scaled {
                ", tuning at the robot's scale"
            } else {
                ""
            } + &o
                .settings
                .overrides
                .iter()
                .map(|(k, v)| format!(", {k} = {v}"))
                .collect::<String>(),
            o.threads,
            eka_tools::machine(),
            wall.elapsed().as_secs_f64()
        );
        for (t, (spec, _, _)) in tables.iter().zip(&robots) {
            md += &quality_table(t, spec.task);
            md.push('\n');
        }
        Some(md)
    } else {
        None
    };
    let ik_md = if o.ik {
        Some(ik_bench(o, &robots, &agree_md)?)
    } else {
        None
    };
    Ok(Tables {
        ik: ik_md,
        speed: speed_md,
        capi: capi_md,
        quality: quality_md,
    })
}

// ---------------------------------------------------------------------------------------------
// Position IK on TRAC-IK's protocol (--ik)
// ---------------------------------------------------------------------------------------------

/// TRAC-IK's protocol (its README, v1.5.1): tolerance (here |Δp| in m and the angle in rad),
/// wall-clock budget per pose (s), poses per alternated batch.
const IK_TOL: f64 = 1e-5;
const IK_BUDGET: f64 = 0.005;
const IK_BATCH: usize = 100;
/// Outside the protocol: ours again with this budget (s) on the first IK_LONG_POSES poses.
const IK_LONG_BUDGET: f64 = 0.1;
const IK_LONG_POSES: usize = 200;

/// One solver's results on one robot: the solve times of the successes (s), the poses tried, and
/// the successes whose solution lies outside the URDF limits (beyond 1e-9).
#[derive(Default)]
struct IkTally {
    times: Vec<f64>,
    tried: usize,
    outside: usize,
}

impl IkTally {
    fn add(&mut self, chain: &Chain, found: bool, seconds: f64, q: &[f64]) {
        self.tried += 1;
        if found {
            self.times.push(seconds);
            let out = chain
                .joints()
                .iter()
                .zip(q)
                .any(|(j, x)| *x < j.limits.lower - 1e-9 || *x > j.limits.upper + 1e-9);
            self.outside += out as usize;
        }
    }

    fn row(&self, solver: &str, robot: &str) -> String {
        let mean = self.times.iter().sum::<f64>() / self.times.len().max(1) as f64;
        let ms = |x: f64| {
            if x.is_nan() {
                "–".into()
            } else {
                format!("{:.3}", 1e3 * x)
            }
        };
        format!(
            "| {solver} | {robot} | {:.2} | {} | {} | {} |\n",
            100.0 * self.times.len() as f64 / self.tried as f64,
            if self.times.is_empty() {
                "–".into()
            } else {
                ms(mean)
            },
            ms(median(self.times.clone())),
            self.outside
        )
    }
}

/// The error (|Δp| m, angle rad) of the tip at `q` against the target (p, R).
fn pose_error(
    chain: &Chain,
    kin: &mut Kinematics,
    q: &[f64],
    p: &Vector3<f64>,
    r: &nalgebra::Matrix3<f64>,
) -> (f64, f64) {
    kin.update(chain, q);
    let dr = r.transpose() * kin.tip_rotation();
    let c = (0.5 * (dr.trace() - 1.0)).clamp(-1.0, 1.0);
    ((kin.tip_position() - p).norm(), c.acos())
}

/// `--ik`: on every robot, `poses` targets FK(q*) with q* uniform in the joint limits, solved from
/// the limits' midpoints by our allocator iterated kinematically (eka_chain::ik) and by KDL's
/// ChainIkSolverPos_NR_JL in the KDL peer, in alternated batches of IK_BATCH poses. Every success
/// of either is checked here: the FK of its solution within IK_TOL of the target.
fn ik_bench(
    o: &Options,
    robots: &[(RobotSpec, Arc<Robot>, String)],
    agree_md: &str,
) -> Result<String, String> {
    let budget = std::time::Duration::from_secs_f64(IK_BUDGET);
    let mut rows = String::new();
    let wall = std::time::Instant::now();
    for (spec, robot, file) in robots {
        let chain = &robot.chain;
        let task = Task::Pose;
        let mut ours = eka_chain::ik::PositionIk::new(chain, task)?;
        let mut kdl = match &o.kdl {
            Some(k) => {
                let mut p = Peer::spawn("kdl_peer", k, std::slice::from_ref(file))?;
                let big = |x: f64, s: f64| if x.is_finite() { x } else { s * 1e300 };
                let lo: Vec<f64> = chain
                    .joints()
                    .iter()
                    .map(|j| big(j.limits.lower, -1.0))
                    .collect();
                let hi: Vec<f64> = chain
                    .joints()
                    .iter()
                    .map(|j| big(j.limits.upper, 1.0))
                    .collect();
                p.ask("iklimits", &[&lo, &hi])?;
                Some(p)
            }
            None => None,
        };
        let mut kin = Kinematics::new(chain);
        let mut rng = Rng::from_state(o.seed);
        let targets: Vec<(Vec<f64>, Vector3<f64>, nalgebra::Matrix3<f64>)> = (0..o.poses)
            .map(|_| {
                let q_star = eka_chain::targets::uniform_configuration(chain, &mut rng);
                kin.update(chain, &q_star);
                let mut y = vec![0.0; task.output_dim()];
                task.output(&kin, &mut y);
                (y, *kin.tip_position(), *kin.tip_rotation())
            })
            .collect();
        let seed = chain.default_configuration();
        let (mut t_ours, mut t_kdl) = (IkTally::default(), IkTally::default());
        let mut fake = 0;
        for (b, batch) in targets.chunks(IK_BATCH).enumerate() {
            for side in [b % 2, 1 - b % 2] {
                for (y, p, r) in batch {
                    if side == 0 {
                        let s = ours.solve(y, &seed, IK_TOL, budget);
                        let e = pose_error(chain, &mut kin, &s.q, p, r);
                        fake += (s.success && !(e.0 < IK_TOL && e.1 < IK_TOL)) as usize;
                        t_ours.add(chain, s.success, s.seconds, &s.q);
                    } else if let Some(peer) = kdl.as_mut() {
                        let rm: Vec<f64> = (0..9).map(|k| r[(k / 3, k % 3)]).collect();
                        let a =
                            peer.ask("iksolve", &[&[IK_TOL, IK_BUDGET], &seed, p.as_slice(), &rm])?;
                        let (found, q) = (a[0] != 0.0, &a[3..]);
                        let e = pose_error(chain, &mut kin, q, p, r);
                        // KDL's FK agrees with ours to 1e-9: a margin for the rounding.
                        fake += (found && !(e.0 < 1.01 * IK_TOL && e.1 < 1.01 * IK_TOL)) as usize;
                        t_kdl.add(chain, found, a[1], q);
                    }
                }
            }
            if b % 10 == 9 {
                eprintln!(
                    "bench-robots: ik {} {}/{} poses: ours {}, KDL {} found",
                    spec.name,
                    (b + 1) * IK_BATCH,
                    o.poses,
                    t_ours.times.len(),
                    t_kdl.times.len()
                );
            }
        }
        // Outside the protocol: how far our solver is from converging at 5 ms.
        let mut t_long = IkTally::default();
        let long = std::time::Duration::from_secs_f64(IK_LONG_BUDGET);
        for (y, p, r) in targets.iter().take(IK_LONG_POSES) {
            let s = ours.solve(y, &seed, IK_TOL, long);
            let e = pose_error(chain, &mut kin, &s.q, p, r);
            fake += (s.success && !(e.0 < IK_TOL && e.1 < IK_TOL)) as usize;
            t_long.add(chain, s.success, s.seconds, &s.q);
        }
        if fake > 0 {
            return Err(format!(
                "{}: {fake} claimed successes whose FK is not within {IK_TOL:e} of the target",
                spec.name
            ));
        }
        rows += &t_ours.row("ours (EKF allocator, kinematic)", &spec.name);
        if kdl.is_some() {
            rows += &t_kdl.row("KDL ChainIkSolverPos_NR_JL", &spec.name);
        }
        let label = format!(
            "ours, {} ms budget, first {} poses (not the protocol)",
            1e3 * IK_LONG_BUDGET,
            t_long.tried
        );
        rows += &t_long.row(&label, &spec.name);
    }
    let published = [
        ("TRAC-IK 1.5.1 (published)", "Panda", "99.88", "0.37"),
        ("TRAC-IK 1.5.1 (published)", "UR5", "99.17", "0.37"),
        ("KDL NR_JL (published by TRAC-IK)", "Panda", "62.0", "–"),
        ("KDL NR_JL (published by TRAC-IK)", "UR5", "16.5", "–"),
    ];
    for (s, r, pct, t) in published {
        rows += &format!("| {s} | {r} | {pct} | {t} | – | – |\n");
    }
    Ok(format!(
        "{} random poses per robot (seed {}; FK of q* uniform in the joint limits), seed the \
         limits' midpoints, tolerance {IK_TOL:e} (|Δp| in m and the rotation angle in rad), \
         budget {} ms wall clock per pose; ours and KDL's alternated in batches of {IK_BATCH} \
         poses, on {} while another job used the cores (timings noisy): {:.0} s wall. Times are \
         those of the successes. The published rows are TRAC-IK's README (v1.5.1), measured \
         on another machine with its own URDFs: a reference, not a measurement here.\n\n\
         | solver | robot | success % | mean (ms) | median (ms) | successes outside the limits |\n\
         |---|---|---|---|---|---|\n{rows}\nAgreement checked first:\n\n{agree_md}",
        o.poses,
        o.seed,
        1e3 * IK_BUDGET,
        eka_tools::machine(),
        wall.elapsed().as_secs_f64()
    ))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("--export-kdl") {
        let [_, urdf, tip, file] = &args[..] else {
            eprintln!("usage: bench-robots --export-kdl URDF TIP FILE");
            std::process::exit(2);
        };
        let text = Chain::from_urdf_file(urdf, tip)
            .map(|c| kdl_chain_text(&c, &Vector3::new(0.0, 0.0, -9.81)))
            .and_then(|t| {
                std::fs::write(file, t).map_err(|e| eka_chain::ChainError::Io {
                    path: file.clone(),
                    message: e.to_string(),
                })
            });
        if let Err(e) = text {
            eprintln!("bench-robots: {urdf}: {e}");
            std::process::exit(1);
        }
        return;
    }
    let o = match parse_args(args.into_iter()) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("bench-robots: {e}");
            std::process::exit(2);
        }
    };
    let tables = match run(&o, true) {
        Ok(x) => x,
        Err(e) => {
            eprintln!("bench-robots: {e}");
            std::process::exit(1);
        }
    };
    for (name, md) in [
        ("bench-ik", tables.ik),
        ("bench-robots-speed", tables.speed),
        ("bench-robots-capi", tables.capi),
        ("bench-robots-quality", tables.quality),
    ] {
        let Some(md) = md else { continue };
        print!("{md}");
        for path in &o.markdown {
            // The table through the C API goes only where its markers are (docs/benchmarks.md,
            // not the README's short speed block).
            let marked = std::fs::read_to_string(path)
                .is_ok_and(|t| t.contains(&format!("<!-- {name}:begin -->")));
            if (name == "bench-robots-capi" || name == "bench-ik") && !marked {
                continue;
            }
            eka_tools::markdown::write_block(path, name, &md)
                .unwrap_or_else(|e| panic!("{path}: {e}"));
            eprintln!("bench-robots: {name} written into {path}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PLANAR: &str = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../packaging/robots/planar3.urdf"
    );

    /// The harness without peers on the planar arm: a row for every method of the allocator's
    /// `method` enumeration, finite figures, the chain file one line per joint.
    #[test]
    fn smoke_run_without_peers() {
        let out = std::env::temp_dir().join(format!("eka-bench-robots-{}", std::process::id()));
        let robot = format!("Planar3={PLANAR}:tip:planar");
        let args = [
            "--robot",
            &robot,
            "--quality",
            "--targets",
            "2",
            "--horizon",
            "0.5",
        ];
        let mut o = parse_args(args.iter().map(|s| s.to_string())).unwrap();
        o.out = out.to_str().unwrap().into();
        let t = run(&o, false).unwrap();
        assert!(t.speed.is_none() && t.capi.is_none());
        let md = t.quality.unwrap();
        let r = Robot::from_urdf_file(PLANAR, "tip", "planar", "Planar3").unwrap();
        let methods = allocator_methods(&r);
        assert!(methods.len() >= 3, "{methods:?}");
        for m in &methods {
            let row = md
                .lines()
                .find(|l| l.starts_with(&format!("| {} |", m.name())))
                .unwrap_or_else(|| panic!("no row for {}:\n{md}", m.name()));
            assert!(row.contains("/2 |"), "{row}");
            assert!(!row.contains("NaN") && !row.contains("inf"), "{row}");
        }
        let text = std::fs::read_to_string(out.join("kdl-chain-Planar3.txt")).unwrap();
        assert_eq!(
            text.lines().filter(|l| l.starts_with("joint R q")).count(),
            3
        );
        assert!(text.lines().last().unwrap().starts_with("tip "));
        std::fs::remove_dir_all(&out).unwrap();
    }

    /// The experiment options reach the allocator: `--set` by name, `--w-saturation` by item,
    /// `--scaled-tuning` through RobotSettings::scale_tuning (the paper's arm keeps the paper's
    /// values); bad ones are refused.
    #[test]
    fn experiment_options_reach_the_allocator() {
        let robot = format!("Planar3={PLANAR}:tip:planar");
        let parse = |extra: &[&str]| {
            let mut a = vec!["--robot".to_string(), robot.clone()];
            a.extend(extra.iter().map(|s| s.to_string()));
            parse_args(a.into_iter())
        };
        let o = parse(&[
            "--set",
            "k_scale=0.5",
            "--set",
            "R_sat=1e-3",
            "--w-saturation",
            "norm",
        ])
        .unwrap();
        let r = Arc::new(Robot::from_urdf_file(PLANAR, "tip", "planar", "Planar3").unwrap());
        let c = allocator_config(&r, o.settings);
        assert_eq!((c.alloc.ekf.k_scale, c.alloc.ekf.r_sat), (0.5, 1e-3));
        assert_eq!(c.alloc.w_saturation, eka_core::alloc::WSaturation::Norm);
        let d = allocator_config(&r, parse(&[]).unwrap().settings);
        assert_eq!(
            d.alloc.w_saturation,
            eka_core::alloc::WSaturation::Componentwise
        );
        // The paper's arm (its URDF gives no velocity limits: q̇_sat stays the tables' 10 rad/s)
        // keeps the paper's tuning exactly under --scaled-tuning.
        let s = allocator_config(&r, parse(&["--scaled-tuning"]).unwrap().settings);
        assert_eq!((s.alloc, &s.kw), (d.alloc, &d.kw));
        assert!(parse(&["--set", "nonsense"]).is_err());
        assert!(parse(&["--w-saturation", "diagonal"]).is_err());
        // The direction rows (paper-notes §19) reach the quality loop's allocator; no noise ≤ 0.
        let o = parse(&["--direction-rows", "1e-8"]).unwrap();
        assert_eq!(o.settings.direction_rows, Some(1e-8));
        assert_eq!(parse(&[]).unwrap().settings.direction_rows, None);
        assert!(parse(&["--direction-rows", "0"]).is_err());
        // An enumeration by its code (an Integer variable of the FMU, set as one): it had been
        // set as a Real, out of the Real table's range, and the run panicked.
        let z = allocator_config(&r, parse(&["--set", "null_space=2"]).unwrap().settings);
        assert_eq!(z.alloc.ekf.null_space, eka_core::alloc::NullSpaceMode::Zero);
    }

    /// `--methods` keeps only the methods named, in the table's order; an unknown method or a
    /// `--set` name the allocator does not have (an array without its index) is an error
    /// naming it, not a panic of the run.
    #[test]
    fn the_quality_run_takes_a_method_list_and_refuses_unknown_names() {
        let spec = parse_robot(&format!("Planar3={PLANAR}:tip:planar")).unwrap();
        let r = Arc::new(Robot::from_urdf_file(PLANAR, "tip", "planar", "Planar3").unwrap());
        let robots = [(spec, r, String::new())];
        let robot = format!("Planar3={PLANAR}:tip:planar");
        let args = |extra: &[&str]| {
            let mut a = ["--robot", &robot, "--targets", "1", "--horizon", "0.01"].to_vec();
            a.extend(extra);
            parse_args(a.iter().map(|s| s.to_string())).unwrap()
        };
        let t = quality(&args(&["--methods", "dls,ekf2"]), &robots, false).unwrap();
        assert_eq!(t[0].methods, ["ekf2", "dls"]);
        assert_eq!(
            t[0].results.iter().map(Vec::len).collect::<Vec<_>>(),
            [1, 1]
        );
        let e = quality(&args(&["--methods", "ekf3"]), &robots, false).unwrap_err();
        assert!(e.contains("ekf3"), "{e}");
        let e = quality(&args(&["--set", "Q=1e-5"]), &robots, false).unwrap_err();
        assert!(e.contains("--set Q") && e.contains("NAME[i]"), "{e}");
        assert!(quality(&args(&["--set", "Q[1]=1e-5"]), &robots, false).is_ok());
    }
}
