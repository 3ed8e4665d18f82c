//! A robot as its users configure it: a chain within physical ranges, and the settings of its
//! allocator (the paper's loop, [`ChainController`](crate::closed_loop::ChainController)) with
//! their defaults. The robot FMUs (`eka_models::robot`) and the C API (`eka_robot_*`) both read
//! these, so a robot allocator has one set of defaults and one translation into a
//! [`ChainControlConfig`] whichever way it is used.

use crate::Chain;
use crate::closed_loop::{ChainControlConfig, ChainPlant};
use crate::task::Task;
use eka_core::alloc::{EkfOrder, Method, WSaturation};
use eka_core::control::ControllerConfig;
use eka_core::dynamics::MAX_SUBSTEPS;
use eka_core::params;
use nalgebra::Vector3;

/// The tuning values of `EkfAllocator` that apply to a chain: all but the scalar q̇_sat (per
/// joint here, [`RobotSettings::qd_sat`]).
#[rustfmt::skip]
pub const TUNING: &[&str] = &[
    "Ts", "Kw", "w_sat", "Q", "P0", "R_model", "R_square", "R_sat", "F", "k_scale", "dls_lambda",
    "dls_lambda_max", "dls_sigma_eps", "gradient_gain",
];

/// The tuning tables' entries of [`TUNING`], in its order.
pub fn tuning_params() -> impl Iterator<Item = &'static params::RealParam> {
    TUNING
        .iter()
        .map(|name| params::REAL.iter().find(|p| p.name == *name).unwrap())
}

/// The velocity loop's time constant T_v in samples: the robot defaults set T_v = T_V_PER_TS · Ts
/// ([`RobotSettings::defaults_at`]). The allocator asks for the whole correction Δq within one
/// sample, so the velocity loop must follow within about one. Behind a Jacobi master (τ a
/// quarter of a sample late: the robot SSP systems) the loop with the rule's larger f1
/// ([`RobotSettings::robot_rule`]) cycles at the rate bound with T_v = 1.75 or 2 ms at Ts = 1 ms
/// and converges with 1.25 ms (f1 up to 0.99 tried) and 1 ms (up to 0.9 tried); with τ a whole
/// sample late it cycles at about 9 mm with 1.25 ms and more, and with 1 ms the arm diverges
/// (docs/paper-notes.md §15).
pub const T_V_PER_TS: f64 = 1.25;
/// The default velocity-loop time constant T_v (s) of the mass-scaled gain at the default Ts of
/// 1 ms (0: the diagonal K_w of `EkfAllocator`): a real arm's mass matrix is too spread for one
/// diagonal gain ([`ChainControlConfig::mass_scaled`]). [`T_V_PER_TS`] samples.
pub const DEFAULT_T_V: f64 = 0.00125;
/// The tuning tables' Ts (1 ms): a robot's sample period unless it is given another.
pub fn default_ts() -> f64 {
    params::defaults(params::DEFAULT_LENGTHS.to_vec()).alloc.ts
}
/// The largest Ts / T_v a robot allocator accepts (exclusive): held over a sample, the velocity
/// loop τ = M(q)(Δq/Ts − q̇)/T_v + g(q) gives q̇_{k+1} = q̇_k + (Ts/T_v)(u − q̇_k), whose pole
/// 1 − Ts/T_v leaves the unit circle at Ts/T_v = 2 (docs/paper-notes.md §15).
pub const MAX_TS_OVER_T_V: f64 = 2.0;
/// The default distance kept from each finite position limit by the EKF's limit rows.
pub const DEFAULT_LIMIT_MARGIN: f64 = 0.01;
/// The default gravity (m/s², root frame) of the compensation and of the arm.
pub const DEFAULT_GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];

/// How w = sat(r) is saturated by default for `task`: by its norm for the position task, which
/// keeps the error's direction (more targets reached within the limits, on every position-task
/// arm measured), and the paper's per-component clamp for the planar task (the paper's arm and
/// its numbers) and the pose task (the Panda reaches more with it); docs/paper-notes.md §17.
pub fn default_w_saturation(task: Task) -> WSaturation {
    match task {
        Task::Position => WSaturation::Norm,
        Task::Planar | Task::Pose => WSaturation::Componentwise,
    }
}

/// Everything a robot allocator takes besides its chain and task: the robot FMU's parameters
/// and the C API's `EkaRobotConfig`.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotSettings {
    /// The method, the [`TUNING`] values, the other enumerations and the Booleans of the tuning
    /// tables (its `lengths` and scalar `qd_sat` are not used).
    pub tuning: ControllerConfig,
    /// q̇_sat per joint (rad/s or m/s).
    pub qd_sat: Vec<f64>,
    /// Gravity of the compensation (m/s², root frame); zero: none.
    pub gravity: [f64; 3],
    /// The mass-scaled velocity loop's time constant (s), above Ts / [`MAX_TS_OVER_T_V`]; 0 for
    /// the diagonal gain.
    pub t_v: f64,
    pub limit_margin: f64,
    /// The EKF's joint-limit rows on (the baselines have none).
    pub joint_limits: bool,
}

impl RobotSettings {
    /// The defaults: the tuning tables' (the paper's) with R_model and f1 at the robot's scale
    /// ([`RobotSettings::robot_rule`]), each joint's URDF velocity limit as its q̇_sat (the
    /// tables' q̇_sat where the URDF gives none), [`DEFAULT_GRAVITY`], [`DEFAULT_T_V`] (the
    /// tables' Ts of 1 ms), [`DEFAULT_LIMIT_MARGIN`], the limit rows on and the saturation of w
    /// of `task` ([`default_w_saturation`]). On the paper's arm (three links of 0.4 m, no
    /// velocity limits in its URDF, the planar task) these are the paper's values exactly.
    pub fn defaults(chain: &Chain, task: Task) -> Self {
        Self::defaults_at(chain, task, default_ts())
    }

    /// The defaults for the sample period `ts` (s): [`RobotSettings::defaults`] with Ts = `ts`
    /// and T_v = [`T_V_PER_TS`] · `ts`; the rule of [`RobotSettings::robot_rule`] compares rates
    /// and gives the same R_model and f1 at every Ts ([`RobotSettings::scales`]). At the tables'
    /// Ts of 1 ms they are [`RobotSettings::defaults`] to the bit. `ts` is checked by
    /// [`RobotSettings::to_config`].
    pub fn defaults_at(chain: &Chain, task: Task, ts: f64) -> Self {
        let mut tuning = params::defaults(params::DEFAULT_LENGTHS.to_vec());
        tuning.alloc.ts = ts;
        tuning.alloc.w_saturation = default_w_saturation(task);
        let qd_sat = chain
            .joints()
            .iter()
            .map(|j| {
                let v = j.limits.velocity;
                if v.is_finite() && v > 0.0 {
                    v
                } else {
                    tuning.alloc.qd_sat
                }
            })
            .collect();
        let mut s = RobotSettings {
            tuning,
            qd_sat,
            gravity: DEFAULT_GRAVITY,
            t_v: T_V_PER_TS * ts,
            limit_margin: DEFAULT_LIMIT_MARGIN,
            joint_limits: true,
        };
        s.robot_rule(chain);
        s
    }

    /// The chain loop's configuration for `n` joints; the tuning is checked by the tables'
    /// rules, q̇_sat and the rest here (the controller checks what depends on the chain).
    pub fn to_config(&self, n: usize) -> Result<ChainControlConfig, String> {
        let c = &self.tuning;
        params::validate(c, true)?;
        if self.qd_sat.len() != n {
            return Err(format!(
                "qd_sat has {} values for {n} joints",
                self.qd_sat.len()
            ));
        }
        if let Some(i) = self
            .qd_sat
            .iter()
            .position(|v| !(v.is_finite() && *v > 0.0))
        {
            return Err(format!("qd_sat[{}] must be finite and > 0", i + 1));
        }
        if let Some(i) = self.gravity.iter().position(|v| !v.is_finite()) {
            return Err(format!("gravity[{}] must be finite", i + 1));
        }
        if !(self.t_v.is_finite() && self.t_v >= 0.0) {
            return Err(format!("T_v = {} must be finite and >= 0", self.t_v));
        }
        let ts = c.alloc.ts;
        if self.t_v > 0.0 && ts >= MAX_TS_OVER_T_V * self.t_v {
            return Err(format!(
                "T_v = {} s with Ts = {ts} s: the velocity loop is unstable for Ts/T_v >= \
                 {MAX_TS_OVER_T_V} (here {}); set T_v above Ts/{MAX_TS_OVER_T_V} = {} s (the \
                 robot default is T_v = {T_V_PER_TS} Ts = {} s)",
                self.t_v,
                ts / self.t_v,
                ts / MAX_TS_OVER_T_V,
                T_V_PER_TS * ts
            ));
        }
        if !(self.limit_margin.is_finite() && self.limit_margin >= 0.0) {
            return Err(format!(
                "limit_margin = {} must be finite and >= 0",
                self.limit_margin
            ));
        }
        // A baseline reads the rest of the configuration; `order` is then unused.
        let (order, baseline) = match c.method {
            Method::Ekf2 => (EkfOrder::Second, None),
            Method::Ekf1 => (EkfOrder::First, None),
            b => (EkfOrder::Second, Some(b)),
        };
        let g = &self.gravity;
        Ok(ChainControlConfig {
            alloc: c.alloc,
            order,
            baseline,
            kw: vec![c.kw; n],
            mass_scaled: (self.t_v > 0.0).then_some(self.t_v),
            qd_sat: Some(self.qd_sat.clone()),
            limit_margin: self.joint_limits.then_some(self.limit_margin),
            limit_gain: None,
            gravity: Vector3::new(g[0], g[1], g[2]),
        })
    }
}

/// ρ = √(Σ_i R_i²), R_i the longest reach from joint i to the tip (the sum of the lengths of
/// the links after it, `suffix` given from the tip back): an upper bound of the position
/// Jacobian's largest singular value, and exactly it for the paper's arm stretched
/// (√(1.2² + 0.8² + 0.4²), paper-notes §2).
fn reach(suffix: impl Iterator<Item = f64>) -> f64 {
    let (mut r, mut sum) = (0.0, 0.0);
    for l in suffix {
        r += l;
        sum += r * r;
    }
    sum.sqrt()
}

impl RobotSettings {
    /// This robot's scales against the paper's arm, (s_q, s_y): Δq per paper sample at the
    /// rate bounds, d_q = Ts⁰ · mean q̇_sat,i, over the paper's d_q⁰ = 10⁻² rad, and Δy per
    /// paper sample, d_y = ρ d_q (`reach`), over the paper's d_y⁰ = 1.497 · 10⁻² m. Both are 1
    /// exactly on the paper's arm. Ts⁰ is the paper's 1 ms whatever this robot's Ts: the scales
    /// compare rates, and R_model and f1 derived from a robot's Ts (d_q = Ts · mean q̇_sat)
    /// reached 4 and 6 of 20 targets at Ts = 5 ms on the Panda and the UR5, where these reach
    /// 17 and 18 (docs/paper-notes.md §15).
    pub fn scales(&self, chain: &Chain) -> (f64, f64) {
        let paper = params::defaults(params::DEFAULT_LENGTHS.to_vec());
        let d_q0 = paper.alloc.ts * paper.alloc.qd_sat;
        let rho0 = reach(params::DEFAULT_LENGTHS.iter().rev().copied());
        let ts = paper.alloc.ts;
        let n = self.qd_sat.len() as f64;
        let d_q = ts * self.qd_sat.iter().sum::<f64>() / n;
        // Link lengths from the tip back: the tip's offset, then each joint's origin.
        let lengths = std::iter::once(chain.tip_offset().1.norm()).chain(
            chain
                .joints()
                .iter()
                .skip(1)
                .rev()
                .map(|j| j.tree_translation.norm()),
        );
        let rho = reach(lengths);
        (d_q / d_q0, d_q * rho / (d_q0 * rho0))
    }

    /// The rule of the robot defaults (docs/paper-notes.md §15): from the paper's values,
    /// R_model = R_model⁰ min(s_y, 1)², the model's noise the same fraction of what the task moves
    /// in a sample, which w_sat (the paper's) bounds however fast the joints are, and f1 = 1 − (1 − f1⁰) s_q for s_q < 1 (the paper's f1⁰ = 2/3 otherwise): the
    /// prior of eq. (20) drops the same fraction of d_q⁰ = 10⁻² rad a sample as on the paper's
    /// arm, not a third of a Δq that is 1/s_q times smaller. The other values stay the paper's.
    pub fn robot_rule(&mut self, chain: &Chain) {
        let paper = params::defaults(params::DEFAULT_LENGTHS.to_vec());
        let (s_q, s_y) = self.scales(chain);
        let ekf = &mut self.tuning.alloc.ekf;
        // Capped at the paper's: a rate bound above the paper's arm's moves the task no further
        // in a sample than w_sat lets it, and R_model x s_y² made the filter creep (finger_edu's
        // 1000 rad/s: 0 of 10 targets, against 6 of 10 at the paper's R_model; paper-notes §17).
        let s = s_y.min(1.0);
        ekf.r_model = paper.alloc.ekf.r_model * s * s;
        let f1 = paper.alloc.ekf.f[0];
        if s_q < 1.0 {
            ekf.f[0] = 1.0 - (1.0 - f1) * s_q;
        }
    }

    /// The paper's tuning made dimensionless and applied at this robot's scale (an experiment,
    /// `bench-robots --scaled-tuning`; docs/paper-notes.md §14): Δq in units of d_q, Δy in units
    /// of d_y ([`RobotSettings::scales`]). Each value of the tables is set to the paper's times
    /// the power of s_q or s_y its unit has: w_sat and R_model, Q of the Δy block by s_y and
    /// s_y², Q of the Δq and Δq² blocks by s_q² and s_q⁴, R_square by s_q⁴, R_sat and P0 by
    /// s_q²; F is the paper's. The filter then sees the same dimensionless problem as on the
    /// paper's arm; the paper's arm itself gets the paper's values (s_q = s_y = 1 exactly).
    pub fn scale_tuning(&mut self, chain: &Chain) {
        let paper = params::defaults(params::DEFAULT_LENGTHS.to_vec()).alloc;
        let (s_q, s_y) = self.scales(chain);
        let t = &mut self.tuning.alloc;
        t.w_sat = paper.w_sat * s_y;
        let (e, p) = (&mut t.ekf, &paper.ekf);
        e.q[0] = p.q[0] * s_q * s_q;
        e.q[1] = p.q[1] * s_q.powi(4);
        e.q[2] = p.q[2] * s_y * s_y;
        e.p0 = p.p0 * s_q * s_q;
        e.r_model = p.r_model * s_y * s_y;
        e.r_square = p.r_square * s_q.powi(4);
        e.r_sat = p.r_sat * s_q * s_q;
        e.f = p.f;
    }
}

/// The arm integrates a long step in pieces of at most this (s), so that the sub-step budget is
/// checked as it goes; a step of up to this is one call of [`ChainPlant::integrate`], exactly
/// as the native loop does it.
pub const PIECE: f64 = 0.01;

/// Advances the arm (q, q̇) by `h` under the torques `tau` held, as the robot arm FMU steps: in
/// pieces of at most [`PIECE`]. `false` when it needed more than [`MAX_SUBSTEPS`] RK4 sub-steps
/// (q and q̇ are then partly advanced: the caller keeps its own copy).
pub fn advance(plant: &mut ChainPlant, q: &mut [f64], qd: &mut [f64], tau: &[f64], h: f64) -> bool {
    let pieces = (h / PIECE).ceil().max(1.0);
    let piece = if pieces <= 1.0 { h } else { h / pieces };
    let mut taken = 0;
    for _ in 0..pieces as usize {
        taken += plant.integrate(q, qd, tau, piece);
        if taken > MAX_SUBSTEPS {
            return false;
        }
    }
    true
}

/// The physical ranges a robot accepts, in its FMUs and in the C API (docs/robots.md lists them): far outside every
/// real arm's, and inside what keeps every product of the dynamics and the allocator finite.
pub mod ranges {
    /// A body's mass (kg): 0 (a massless link) or within [MIN_MASS, MAX_MASS].
    pub const MIN_MASS: f64 = 1e-12;
    pub const MAX_MASS: f64 = 1e6;
    /// A body's rotational inertia about its frame's origin, each entry (kg·m²).
    pub const MAX_INERTIA: f64 = 1e12;
    /// Joint origins and the tip's offset, each coordinate (m): the planar arms' longest link.
    pub const MAX_LENGTH: f64 = eka_core::kinematics::MAX_LINK_LENGTH;
    /// A joint's velocity limit (rad/s or m/s), when the URDF gives one.
    pub const MIN_VELOCITY: f64 = 1e-6;
    pub const MAX_VELOCITY: f64 = 1e7;
    /// A joint's position limits (rad or m), each.
    pub const MAX_POSITION: f64 = 1e6;
    /// The narrowest range upper − lower of a limited joint: twice the default `limit_margin`,
    /// inside which the EKF's limit rows keep it (narrower, ExitInitializationMode fails).
    pub const MIN_RANGE: f64 = 2.0 * super::DEFAULT_LIMIT_MARGIN;
}

/// The chain within [`ranges`]; the error names the joint or the body and the rule.
pub fn check_ranges(chain: &Chain) -> Result<(), String> {
    use ranges::*;
    let out = |x: f64, max: f64| x.abs() > max;
    for j in chain.joints() {
        let what = format!("joint `{}`", j.name);
        if j.tree_translation.iter().any(|x| out(*x, MAX_LENGTH)) {
            return Err(format!(
                "{what} <origin>: xyz {:?} is farther than {MAX_LENGTH:e} m",
                j.tree_translation.as_slice()
            ));
        }
        let l = &j.limits;
        if l.velocity.is_finite() && !(MIN_VELOCITY..=MAX_VELOCITY).contains(&l.velocity) {
            return Err(format!(
                "{what} <limit>: velocity {:e} is outside [{MIN_VELOCITY:e}, {MAX_VELOCITY:e}]",
                l.velocity
            ));
        }
        if l.lower.is_finite() || l.upper.is_finite() {
            if out(l.lower, MAX_POSITION) || out(l.upper, MAX_POSITION) {
                return Err(format!(
                    "{what} <limit>: lower {:e} or upper {:e} is beyond {MAX_POSITION:e}",
                    l.lower, l.upper
                ));
            }
            if l.upper - l.lower < MIN_RANGE {
                return Err(format!(
                    "{what} <limit>: the range [{}, {}] is narrower than {MIN_RANGE} (twice the \
                     margin the EKF's limit rows keep from each limit)",
                    l.lower, l.upper
                ));
            }
        }
    }
    for (j, b) in chain.joints().iter().zip(chain.bodies()) {
        let what = format!(
            "the body moved by joint `{}` (link `{}` and the links fixed to it)",
            j.name, j.child_link
        );
        if b.mass != 0.0 && !(MIN_MASS..=MAX_MASS).contains(&b.mass) {
            return Err(format!(
                "{what}: mass {:e} kg is neither 0 nor within [{MIN_MASS:e}, {MAX_MASS:e}]",
                b.mass
            ));
        }
        if b.rotational.iter().any(|x| out(*x, MAX_INERTIA)) {
            return Err(format!(
                "{what}: an inertia entry beyond {MAX_INERTIA:e} kg·m²"
            ));
        }
    }
    if chain.tip_offset().1.iter().any(|x| out(*x, MAX_LENGTH)) {
        return Err(format!(
            "tip link `{}`: its offset {:?} is farther than {MAX_LENGTH:e} m",
            chain.tip_link(),
            chain.tip_offset().1.as_slice()
        ));
    }
    Ok(())
}
