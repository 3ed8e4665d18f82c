//! The paper's control loop (Fig. 3) for a serial chain: the m-dimensional EKF of
//! [`eka_core::alloc::task`] driven by the chain's kinematics and task map, the velocity loop
//! with gravity compensation, and the arm integrated with the ABA (issue 10).
//!
//! * [`ChainTask`]: a [`Chain`] with a [`Task`] as an [`eka_core::alloc::TaskKinematics`]. J is
//!   the task Jacobian J_t ([`Task::jacobian`]); H (eq. 14) and the feed-forward (eq. 15) are the
//!   geometric ones ([`Kinematics::h_matrix`], [`Kinematics::feed_forward`]) on the task's rows,
//!   the orientation rows of the pose task multiplied by L of [`crate::task`] (ė_o = −L ω). That
//!   is the exact second-order term of the position rows; for the orientation rows it leaves out
//!   the derivative of L, which vanishes at the target (L = 1 there) and is of the order of
//!   |e_o| · |Δq|² elsewhere, well inside the filter's model noise R_model.
//! * [`ChainController`]: one sample of Fig. 3: r = y_ref ⊖ y, w = sat(r), Δq from the EKF,
//!   τ = K_w,i (Δq_i / Ts − q̇_i) + g_i(q) with g the chain's RNEA gravity torque.
//! * [`ChainPlant`]: the rigid-body arm, ABA at every stage of RK4 with sub-steps chosen as the
//!   planar arm's ([`eka_core::dynamics`]: dt ≤ 1e-4 s and dt · ω ≤ 1e-2).
//! * [`run`]: the closed loop over a schedule of targets, with a summary of the paper's figures.
//!
//! Nothing per sample allocates once these are built.
//!
//! Unlike the planar [`eka_core::control::Controller`], the target is not moved to the nearest
//! reachable point first (a chain's workspace has no closed form): an unreachable target is
//! approached as far as the EKF's least-squares behaviour and the joint-limit rows take it.

use eka_core::alloc::task::saturate_slice;
use eka_core::alloc::{
    AllocConfig, ConfigError, EkfOrder, JointLimits, Method, TaskBaseline, TaskDls, TaskEkf,
    TaskKinematics, TaskParts,
};
use eka_core::dynamics::Rk4;
use nalgebra::{DMatrix, Matrix6xX, Quaternion, UnitQuaternion, Vector3};

use crate::task::orientation_error;
use crate::{Chain, Dynamics, Kinematics, Task};

/// A chain and a task map with a reference, as the EKF's kinematics.
#[derive(Clone, Debug)]
pub struct ChainTask {
    chain: Chain,
    kin: Kinematics,
    task: Task,
    /// y_ref (output_dim entries); the pose's quaternion part is used through q_ref.
    y_ref: Vec<f64>,
    q_ref: UnitQuaternion<f64>,
    h6: Matrix6xX<f64>,
}

impl ChainTask {
    /// The task `task` on `chain`, with the reference y_ref = the output at q = 0.
    pub fn new(chain: Chain, task: Task) -> Self {
        let kin = Kinematics::new(&chain);
        let mut y_ref = vec![0.0; task.output_dim()];
        task.output(&kin, &mut y_ref);
        let n = chain.n();
        let mut t = Self {
            chain,
            kin,
            task,
            y_ref,
            q_ref: UnitQuaternion::identity(),
            h6: Matrix6xX::zeros(n),
        };
        let y = t.y_ref.clone();
        t.set_reference(&y);
        t
    }

    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    pub fn task(&self) -> Task {
        self.task
    }

    /// The kinematics of the last [`ChainTask::residual`] or `update`.
    pub fn kinematics(&self) -> &Kinematics {
        &self.kin
    }

    /// Sets y_ref (output_dim entries; a pose's quaternion is normalised, either sign).
    pub fn set_reference(&mut self, y_ref: &[f64]) {
        assert_eq!(
            y_ref.len(),
            self.task.output_dim(),
            "y_ref of the {} task",
            self.task.name()
        );
        self.y_ref.copy_from_slice(y_ref);
        if self.task == Task::Pose {
            self.q_ref = UnitQuaternion::from_quaternion(Quaternion::new(
                y_ref[3], y_ref[4], y_ref[5], y_ref[6],
            ));
        }
    }

    /// The residual r = y_ref ⊖ y(q) (error_dim entries) into `r`, and y(q) into `y`.
    pub fn residual(&mut self, q: &[f64], r: &mut [f64], y: &mut [f64]) {
        self.kin.update(&self.chain, q);
        self.task.residual(&self.kin, &self.y_ref, r);
        self.task.output(&self.kin, y);
    }

    /// L of the orientation error at the configuration of the last update (pose task only).
    fn l_matrix(&self) -> nalgebra::Matrix3<f64> {
        orientation_error(&self.q_ref, &self.kin.tip_quaternion()).1
    }

    /// Rows of a 6-vector (linear, angular) onto the task's error rows.
    fn task_rows(&self, x: &[f64; 6], l: &nalgebra::Matrix3<f64>, out: &mut [f64]) {
        match self.task {
            Task::Planar => out.copy_from_slice(&x[..2]),
            Task::Position => out.copy_from_slice(&x[..3]),
            Task::Pose => {
                out[..3].copy_from_slice(&x[..3]);
                let a = l * Vector3::new(x[3], x[4], x[5]);
                out[3..6].copy_from_slice(a.as_slice());
            }
        }
    }
}

impl TaskKinematics for ChainTask {
    fn n(&self) -> usize {
        self.chain.n()
    }

    fn m(&self) -> usize {
        self.task.error_dim()
    }

    fn update(&mut self, q: &[f64], j: &mut DMatrix<f64>, h: &mut DMatrix<f64>) {
        self.kin.update(&self.chain, q);
        self.task.jacobian(&self.kin, &self.y_ref, j);
        self.kin.h_matrix(&mut self.h6);
        let l = if self.task == Task::Pose {
            self.l_matrix()
        } else {
            nalgebra::Matrix3::identity()
        };
        let m = self.task.error_dim();
        let mut col = [0.0; 6];
        let mut out = [0.0; 6];
        for i in 0..self.chain.n() {
            col.copy_from_slice(self.h6.column(i).as_slice());
            self.task_rows(&col, &l, &mut out[..m]);
            for r in 0..m {
                h[(r, i)] = out[r];
            }
        }
    }

    fn feed_forward(&self, dq: &[f64], out: &mut [f64]) {
        let ff = self.kin.feed_forward(dq);
        let l = if self.task == Task::Pose {
            self.l_matrix()
        } else {
            nalgebra::Matrix3::identity()
        };
        let mut x = [0.0; 6];
        x.copy_from_slice(ff.as_slice());
        self.task_rows(&x, &l, out);
    }
}

/// The loop's parameters besides the EKF's tuning.
#[derive(Clone, Debug, PartialEq)]
pub struct ChainControlConfig {
    pub alloc: AllocConfig,
    pub order: EkfOrder,
    /// `None`: the EKF of `order` (the paper's allocator); `Some(method)`: one of the classical
    /// baselines instead (pinv, transpose, dls, dls-adaptive, nullspace-gradient: the core's
    /// [`TaskDls`] and [`TaskBaseline`]), with no joint-limit rows and the same velocity loop.
    pub baseline: Option<Method>,
    /// Velocity-loop gain K_w,i per joint (N·m·s/rad or N·s/m).
    pub kw: Vec<f64>,
    /// `Some(T_v)`: the gain is the matrix K_w = M(q) / T_v instead (τ = M(q)(Δq/Ts − q̇)/T_v + g),
    /// so that every mode of the velocity loop has the time constant T_v (K_w above is then
    /// unused). A real arm's diagonal K_w meets the spread of its mass matrix: on the Panda,
    /// λ_max(M⁻¹ diag M) ≈ 77 at the midpoints, so a diagonal gain fast enough for the shoulder
    /// makes the sampled loop of the wrist unstable.
    pub mass_scaled: Option<f64>,
    /// Joint rate bounds q̇_sat,i; `None`: each joint's URDF velocity limit (cfg.qd_sat where the
    /// URDF gives none).
    pub qd_sat: Option<Vec<f64>>,
    /// Distance kept from each finite position limit by the EKF's limit rows; `None`: no limit
    /// rows.
    pub limit_margin: Option<f64>,
    /// γ_i of the limit rows ([`JointLimits::gain`]); `None`: Ts / T on every joint, with
    /// T = λ_max(K^-1/2 M K^-1/2) the slowest time constant of the velocity loop M q̈ = K (u − q̇)
    /// (K = diag K_w, M the mass matrix at the midpoints of the limits): the velocity damper is
    /// then no faster than the arm can follow (docs/paper-notes.md).
    pub limit_gain: Option<Vec<f64>>,
    /// Gravity of the compensation (m/s², root frame); zero: none.
    pub gravity: Vector3<f64>,
}

impl ChainControlConfig {
    /// The project's defaults (params) with K_w on every joint, the URDF's rate limits, limit
    /// rows 0.01 rad or m inside every finite limit, and gravity (0, 0, −9.81).
    pub fn defaults(n: usize) -> Self {
        let cc = eka_core::control::ControllerConfig::default();
        Self {
            alloc: cc.alloc,
            order: EkfOrder::Second,
            baseline: None,
            kw: vec![cc.kw; n],
            mass_scaled: None,
            qd_sat: None,
            limit_margin: Some(0.01),
            limit_gain: None,
            gravity: Vector3::new(0.0, 0.0, -9.81),
        }
    }
}

/// The allocation method of a chain loop ([`ChainControlConfig::baseline`]); the filter boxed
/// (it is far larger than the baselines).
enum ChainAllocator {
    Ekf(Box<TaskEkf<ChainTask>>),
    Dls(TaskDls<ChainTask>),
    Baseline(TaskBaseline<ChainTask>),
}

impl ChainAllocator {
    /// The task, the configuration and the rate bounds, which every method holds alike.
    fn parts(&self) -> &TaskParts<ChainTask> {
        match self {
            ChainAllocator::Ekf(e) => e.parts(),
            ChainAllocator::Dls(d) => d.parts(),
            ChainAllocator::Baseline(b) => b.parts(),
        }
    }

    fn parts_mut(&mut self) -> &mut TaskParts<ChainTask> {
        match self {
            ChainAllocator::Ekf(e) => e.parts_mut(),
            ChainAllocator::Dls(d) => d.parts_mut(),
            ChainAllocator::Baseline(b) => b.parts_mut(),
        }
    }

    fn kinematics(&self) -> &ChainTask {
        self.parts().kinematics()
    }

    fn kinematics_mut(&mut self) -> &mut ChainTask {
        self.parts_mut().kinematics_mut()
    }

    fn allocate(&mut self, q: &[f64], w: &[f64], dq: &mut [f64]) {
        match self {
            ChainAllocator::Ekf(e) => e.allocate(q, w, dq),
            ChainAllocator::Dls(d) => d.allocate(q, w, dq),
            ChainAllocator::Baseline(b) => b.allocate(q, w, dq),
        }
    }
}

/// One sample of Fig. 3 for a chain; see the module documentation.
pub struct ChainController {
    alloc: ChainAllocator,
    cfg: ChainControlConfig,
    dynamics: Dynamics,
    kw: Vec<f64>,
    mass_scaled: Option<f64>,
    mass: DMatrix<f64>,
    compensate: bool,
    r: Vec<f64>,
    y: Vec<f64>,
    dq: Vec<f64>,
    g: Vec<f64>,
    /// τ of the sample in progress, handed out only when it is finite.
    tau: Vec<f64>,
    /// The state before the sample in progress ([`Self::save_snapshot`]), to undo one that is
    /// not finite.
    snapshot: Vec<f64>,
}

/// Why [`ChainController::sample`] refused a sample; the controller is as before it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct SampleError(pub String);

fn first_non_finite(name: &str, v: &[f64]) -> Option<String> {
    v.iter()
        .position(|x| !x.is_finite())
        .map(|i| format!("{name}[{}] = {}", i + 1, v[i]))
}

impl ChainController {
    pub fn new(chain: Chain, task: Task, cfg: &ChainControlConfig) -> Result<Self, ConfigError> {
        let n = chain.n();
        if cfg.kw.len() != n || cfg.kw.iter().any(|k| !(k.is_finite() && *k > 0.0)) {
            return Err(ConfigError(format!("Kw needs {n} finite values > 0")));
        }
        if cfg.mass_scaled.is_some_and(|t| !(t.is_finite() && t > 0.0)) {
            return Err(ConfigError("T_v must be finite and > 0".into()));
        }
        let qd_sat = cfg.qd_sat.clone().unwrap_or_else(|| {
            chain
                .joints()
                .iter()
                .map(|j| {
                    let v = j.limits.velocity;
                    if v.is_finite() { v } else { cfg.alloc.qd_sat }
                })
                .collect()
        });
        let limits = match cfg.limit_margin {
            Some(margin)
                if chain
                    .joints()
                    .iter()
                    .any(|j| j.limits.lower.is_finite() || j.limits.upper.is_finite()) =>
            {
                let lower = chain.joints().iter().map(|j| j.limits.lower).collect();
                let upper = chain.joints().iter().map(|j| j.limits.upper).collect();
                let mut l = JointLimits::new(lower, upper, margin);
                l.gain = match (&cfg.limit_gain, cfg.mass_scaled) {
                    (Some(g), _) => g.clone(),
                    (None, Some(tv)) => vec![(cfg.alloc.ts / tv).min(1.0); n],
                    (None, None) => {
                        let mut mass = DMatrix::zeros(n, n);
                        let q_mid = chain.default_configuration();
                        Dynamics::new(&chain).mass_matrix(&chain, &q_mid, &mut mass);
                        // The velocity loop M q̈ = K (u − q̇), K = diag(K_w): its time constants
                        // are the eigenvalues of K^-1/2 M K^-1/2.
                        let k = &cfg.kw;
                        let scaled =
                            DMatrix::from_fn(n, n, |a, b| mass[(a, b)] / (k[a] * k[b]).sqrt());
                        let t_max = scaled.symmetric_eigenvalues().max();
                        vec![(cfg.alloc.ts / t_max).min(1.0); n]
                    }
                };
                Some(l)
            }
            _ => None,
        };
        let mut dynamics = Dynamics::new(&chain);
        dynamics.set_gravity(cfg.gravity);
        let m = task.error_dim();
        let kin = ChainTask::new(chain, task);
        let alloc = match cfg.baseline {
            None => ChainAllocator::Ekf(Box::new(TaskEkf::new(
                kin,
                cfg.alloc,
                cfg.order,
                Some(qd_sat),
                limits,
            )?)),
            Some(Method::DlsFixed) => {
                ChainAllocator::Dls(TaskDls::new(kin, cfg.alloc, Some(qd_sat))?)
            }
            Some(b) => {
                ChainAllocator::Baseline(TaskBaseline::new(kin, cfg.alloc, b, Some(qd_sat))?)
            }
        };
        let snapshot_len = match &alloc {
            ChainAllocator::Ekf(e) => e.raw_state_len(),
            _ => 0,
        } + n
            + m
            + task.output_dim();
        Ok(Self {
            alloc,
            cfg: cfg.clone(),
            dynamics,
            kw: cfg.kw.clone(),
            mass_scaled: cfg.mass_scaled,
            mass: DMatrix::zeros(n, n),
            compensate: cfg.gravity != Vector3::zeros(),
            r: vec![0.0; m],
            y: vec![0.0; task.output_dim()],
            dq: vec![0.0; n],
            g: vec![0.0; n],
            tau: vec![0.0; n],
            snapshot: vec![0.0; snapshot_len],
        })
    }

    pub fn n(&self) -> usize {
        self.dq.len()
    }

    /// The EKF, when the loop runs it (not a baseline).
    pub fn ekf(&self) -> Option<&TaskEkf<ChainTask>> {
        match &self.alloc {
            ChainAllocator::Ekf(e) => Some(e),
            _ => None,
        }
    }

    /// The allocation method: the EKF's order, or the baseline.
    pub fn method(&self) -> Method {
        match (self.cfg.baseline, self.cfg.order) {
            (Some(m), _) => m,
            (None, order) => order.method(),
        }
    }

    /// The configuration the controller was built with.
    pub fn control_config(&self) -> &ChainControlConfig {
        &self.cfg
    }

    /// The allocator's configuration (Ts, the tuning).
    pub fn config(&self) -> &AllocConfig {
        self.alloc.parts().config()
    }

    /// The per-joint rate bounds q̇_sat,i in use.
    pub fn qd_sat(&self) -> &[f64] {
        self.alloc.parts().qd_sat()
    }

    /// How many joint-limit rows the last sample processed (0 for a baseline).
    pub fn active_limit_rows(&self) -> usize {
        self.ekf().map_or(0, |e| e.active_limit_rows())
    }

    /// The filter itself, e.g. to time its step alone (bench-robots); `None` for a baseline.
    pub fn ekf_mut(&mut self) -> Option<&mut TaskEkf<ChainTask>> {
        match &mut self.alloc {
            ChainAllocator::Ekf(e) => Some(e),
            _ => None,
        }
    }

    pub fn chain(&self) -> &Chain {
        self.alloc.kinematics().chain()
    }

    /// The Δq of the last sample.
    pub fn last_dq(&self) -> &[f64] {
        &self.dq
    }

    /// The residual r = y_ref ⊖ y of the last sample (before saturation).
    pub fn residual(&self) -> &[f64] {
        &self.r
    }

    /// The task output y of the last sample.
    pub fn output(&self) -> &[f64] {
        &self.y
    }

    /// One sample: torques into `tau` for the measured `q`, `qd` and the reference `y_ref`
    /// (output_dim entries). Allocates nothing.
    ///
    /// A sample is all or nothing. Inputs of the wrong length, non-finite inputs and a target
    /// that [`Task::check_reference`] refuses (a pose quaternion near zero) are refused before
    /// anything runs; a sample whose Δq, τ or filter state would not be finite is undone. Either
    /// way the error says why, and the controller and `tau` are as before the call: no input
    /// leaves the filter non-finite.
    pub fn sample(
        &mut self,
        q: &[f64],
        qd: &[f64],
        y_ref: &[f64],
        tau: &mut [f64],
    ) -> Result<(), SampleError> {
        let n = self.n();
        for (name, len) in [("q", q.len()), ("qd", qd.len()), ("tau", tau.len())] {
            if len != n {
                return Err(SampleError(format!(
                    "{name} has {len} entries, not n = {n}"
                )));
            }
        }
        for (name, v) in [("q", q), ("qd", qd)] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(SampleError(format!(
                    "{name}[{}] = {} is not finite",
                    i + 1,
                    v[i]
                )));
            }
        }
        let task = self.alloc.kinematics().task();
        task.check_reference(y_ref).map_err(SampleError)?;
        self.save_snapshot();
        self.step(q, qd, y_ref);
        let bad = first_non_finite("dq", &self.dq)
            .or_else(|| first_non_finite("tau", &self.tau))
            .or_else(|| {
                self.ekf()
                    .is_some_and(|e| !e.is_finite())
                    .then(|| "the filter's state".to_string())
            });
        if let Some(what) = bad {
            self.restore_snapshot();
            return Err(SampleError(format!(
                "{what} would not be finite: the sample is refused and the controller is as \
                 before it (measured rates, gravity or the tuning too large for the velocity loop)"
            )));
        }
        tau.copy_from_slice(&self.tau);
        Ok(())
    }

    /// The filter's raw state ([`TaskEkf::copy_raw_state`]) and the last sample's Δq, r, y into
    /// `snapshot`, storage of the right size: plain copies, nothing allocated.
    fn save_snapshot(&mut self) {
        let (n, m) = (self.dq.len(), self.r.len());
        let s = &mut self.snapshot;
        let k = match &self.alloc {
            ChainAllocator::Ekf(e) => {
                let k = e.raw_state_len();
                e.copy_raw_state(&mut s[..k]);
                k
            }
            _ => 0,
        };
        s[k..k + n].copy_from_slice(&self.dq);
        s[k + n..k + n + m].copy_from_slice(&self.r);
        s[k + n + m..].copy_from_slice(&self.y);
    }

    /// Puts back what [`Self::save_snapshot`] copied, bit for bit.
    fn restore_snapshot(&mut self) {
        let (n, m) = (self.dq.len(), self.r.len());
        let s = &self.snapshot;
        let k = match &mut self.alloc {
            ChainAllocator::Ekf(e) => {
                let k = e.raw_state_len();
                e.restore_raw_state(&s[..k]);
                k
            }
            _ => 0,
        };
        self.dq.copy_from_slice(&s[k..k + n]);
        self.r.copy_from_slice(&s[k + n..k + n + m]);
        self.y.copy_from_slice(&s[k + n + m..]);
    }

    /// One sample without the checks of [`Self::sample`]: its τ into `self.tau`.
    fn step(&mut self, q: &[f64], qd: &[f64], y_ref: &[f64]) {
        let cfg = *self.alloc.parts().config();
        let task = self.alloc.kinematics_mut();
        task.set_reference(y_ref);
        task.residual(q, &mut self.r, &mut self.y);
        // w = sat(r), in r's own storage after a copy: the residual is kept for the caller.
        let m = self.r.len();
        let mut w = [0.0; 6];
        w[..m].copy_from_slice(&self.r);
        saturate_slice(&mut w[..m], cfg.w_sat, cfg.w_saturation);
        self.alloc.allocate(q, &w[..m], &mut self.dq);
        if self.compensate {
            let chain = self.alloc.kinematics().chain();
            self.dynamics.gravity_torque(chain, q, &mut self.g);
        }
        let (ts, n, tau) = (cfg.ts, self.dq.len(), &mut self.tau);
        match self.mass_scaled {
            None => {
                for i in 0..n {
                    tau[i] = self.kw[i] * (self.dq[i] / ts - qd[i]) + self.g[i];
                }
            }
            Some(tv) => {
                let chain = self.alloc.kinematics().chain();
                self.dynamics.mass_matrix(chain, q, &mut self.mass);
                for i in 0..n {
                    let mut t = 0.0;
                    for j in 0..n {
                        t += self.mass[(i, j)] * (self.dq[j] / ts - qd[j]);
                    }
                    tau[i] = t / tv + self.g[i];
                }
            }
        }
    }
}

/// The state carried between samples, for FMU state save/restore (as the planar
/// [`eka_core::control::Controller::state`]).
impl ChainController {
    /// The EKF's state ([`TaskEkf::save_state`]: v, P, its last Δq; nothing for a baseline),
    /// then the last sample's Δq, residual r and output y. The rest (the task's reference and
    /// kinematics, the torque workspaces) is recomputed at every sample.
    pub fn state(&self) -> Vec<f64> {
        let k = self.ekf().map_or(0, |e| e.state_len());
        let mut s = vec![0.0; k];
        if let Some(e) = self.ekf() {
            e.save_state(&mut s);
        }
        s.extend_from_slice(&self.dq);
        s.extend_from_slice(&self.r);
        s.extend_from_slice(&self.y);
        s
    }

    /// Restores a [`ChainController::state`] of a controller of the same configuration; a
    /// wrong length or a non-finite value is refused and changes nothing.
    pub fn set_state(&mut self, s: &[f64]) -> Result<(), ConfigError> {
        let k = self.ekf().map_or(0, |e| e.state_len());
        let (n, m, o) = (self.dq.len(), self.r.len(), self.y.len());
        if s.len() != k + n + m + o {
            return Err(ConfigError(format!(
                "{} controller state has {} values, got {}",
                self.method().name(),
                k + n + m + o,
                s.len()
            )));
        }
        if s[k..].iter().any(|x| !x.is_finite()) {
            return Err(ConfigError(
                "controller state holds a non-finite value".into(),
            ));
        }
        if let ChainAllocator::Ekf(e) = &mut self.alloc {
            e.load_state(&s[..k])?;
        }
        self.dq.copy_from_slice(&s[k..k + n]);
        self.r.copy_from_slice(&s[k + n..k + n + m]);
        self.y.copy_from_slice(&s[k + n + m..]);
        Ok(())
    }
}

impl Clone for ChainController {
    /// A controller of the same configuration in the same state (allocates; not for a hot path).
    fn clone(&self) -> Self {
        let (chain, task) = (self.chain().clone(), self.alloc.kinematics().task());
        let mut c = ChainController::new(chain, task, &self.cfg)
            .expect("a configuration that built once builds again");
        c.set_state(&self.state())
            .expect("a state taken from a controller of the same configuration loads");
        c
    }
}

/// The rigid-body arm of a chain, integrated by RK4 on the ABA with the planar arm's sub-step
/// rule; allocation-free per step.
pub struct ChainPlant {
    chain: Chain,
    dynamics: Dynamics,
    rk4: Rk4,
}

impl ChainPlant {
    pub fn new(chain: Chain, gravity: Vector3<f64>) -> Self {
        let n = chain.n();
        let mut dynamics = Dynamics::new(&chain);
        dynamics.set_gravity(gravity);
        Self {
            chain,
            dynamics,
            rk4: Rk4::new(n),
        }
    }

    /// The gravity of the arm (m/s², root frame).
    pub fn set_gravity(&mut self, g: Vector3<f64>) {
        self.dynamics.set_gravity(g);
    }

    /// Advances (q, q̇) by `h` under the torques `tau` held; returns the number of sub-steps.
    /// Sub-steps: dt = h / ⌈h / dt*⌉ with dt* = clamp(1e-2 / ω, 1e-7, 1e-4),
    /// ω = ‖q̇‖₁ + √‖q̈‖₁ (as [`eka_core::dynamics::ArmDynamics::integrate`]).
    pub fn integrate(&mut self, q: &mut [f64], qd: &mut [f64], tau: &[f64], h: f64) -> usize {
        let (chain, dynamics) = (&self.chain, &mut self.dynamics);
        let taken = (self.rk4).integrate(q, qd, h, usize::MAX, |q, qd, qdd| {
            dynamics.aba(chain, q, qd, tau, qdd)
        });
        taken.unwrap_or(usize::MAX) // an unbounded budget does not run out
    }
}

/// One sample of [`run`], for the observer.
pub struct ChainSample<'a> {
    pub k: usize,
    pub t: f64,
    pub q: &'a [f64],
    pub qd: &'a [f64],
    pub tau: &'a [f64],
    pub dq: &'a [f64],
    /// The task output y and the residual r = y_ref ⊖ y at q.
    pub y: &'a [f64],
    pub r: &'a [f64],
    /// How many joint-limit rows the EKF processed at this sample.
    pub limit_rows: usize,
}

/// The figures of a run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ChainSummary {
    /// |r| (position part, m) at the end of each target's interval.
    pub final_errors: Vec<f64>,
    /// |r| of the orientation part (rad, pose task; 0 otherwise) at the end of each interval.
    pub final_orientation_errors: Vec<f64>,
    /// The largest |y_2| over the run (the planar excursion along v_r).
    pub max_y2: f64,
    /// The largest measured |q̇_i| and the largest |q̇_i| / q̇_sat,i.
    pub max_rate: f64,
    pub max_rate_ratio: f64,
    /// The largest commanded |Δq_i| / Ts.
    pub max_commanded_rate: f64,
    /// The smallest distance of any joint to its position limits over the run (∞: none).
    pub min_limit_distance: f64,
}

/// The closed loop: from (q0, q̇0) at rest, the targets `targets` = (end time, y_ref) held in
/// turn, Ts from the controller; the plant integrates each sample with the torques held.
/// `observe` sees every sample before the arm moves. Allocates nothing per sample. A sample the
/// controller refuses ([`ChainController::sample`]) ends the run with its error.
pub fn run(
    ctl: &mut ChainController,
    plant: &mut ChainPlant,
    q0: &[f64],
    qd0: &[f64],
    targets: &[(f64, Vec<f64>)],
    mut observe: impl FnMut(&ChainSample),
) -> Result<ChainSummary, SampleError> {
    let n = ctl.n();
    let ts = ctl.config().ts;
    let qd_sat = ctl.qd_sat().to_vec();
    let (lower, upper): (Vec<f64>, Vec<f64>) = ctl
        .chain()
        .joints()
        .iter()
        .map(|j| (j.limits.lower, j.limits.upper))
        .unzip();
    let mut q = q0.to_vec();
    let mut qd = qd0.to_vec();
    let mut tau = vec![0.0; n];
    let mut s = ChainSummary {
        min_limit_distance: f64::INFINITY,
        ..Default::default()
    };
    let end = targets.last().map_or(0.0, |t| t.0);
    let steps = (end / ts).round() as usize;
    let mut interval = 0;
    for k in 0..=steps {
        let t = k as f64 * ts;
        let eps = 1e-9 * ts;
        // The end of a target's interval: its errors, from the residual at q for that target.
        while interval < targets.len() && t + eps >= targets[interval].0 {
            ctl.sample_residual(&q, &targets[interval].1);
            let (p, o) = ctl.error_norms();
            if ctl.output().len() > 1 {
                s.max_y2 = s.max_y2.max(ctl.output()[1].abs());
            }
            s.final_errors.push(p);
            s.final_orientation_errors.push(o);
            interval += 1;
        }
        if k == steps {
            break;
        }
        let y_ref = &targets[interval.min(targets.len() - 1)].1;
        ctl.sample(&q, &qd, y_ref, &mut tau)?;
        if ctl.output().len() > 1 {
            s.max_y2 = s.max_y2.max(ctl.output()[1].abs());
        }
        for i in 0..n {
            s.max_rate = s.max_rate.max(qd[i].abs());
            s.max_rate_ratio = s.max_rate_ratio.max(qd[i].abs() / qd_sat[i]);
            s.max_commanded_rate = s.max_commanded_rate.max(ctl.dq[i].abs() / ts);
            s.min_limit_distance = s
                .min_limit_distance
                .min(q[i] - lower[i])
                .min(upper[i] - q[i]);
        }
        observe(&ChainSample {
            k,
            t,
            q: &q,
            qd: &qd,
            tau: &tau,
            dq: &ctl.dq,
            y: &ctl.y,
            r: &ctl.r,
            limit_rows: ctl.active_limit_rows(),
        });
        plant.integrate(&mut q, &mut qd, &tau, ts);
    }
    Ok(s)
}

impl ChainController {
    /// The residual at `q` for `y_ref`, without a step of the filter (for the summary).
    fn sample_residual(&mut self, q: &[f64], y_ref: &[f64]) {
        let task = self.alloc.kinematics_mut();
        task.set_reference(y_ref);
        task.residual(q, &mut self.r, &mut self.y);
    }

    /// (|position part of r|, |orientation part of r|) of the last residual.
    pub fn error_norms(&self) -> (f64, f64) {
        let k = self.r.len().min(3);
        let mut p = 0.0;
        for x in &self.r[..k] {
            p += x * x;
        }
        let mut o = 0.0;
        for x in &self.r[k..] {
            o += x * x;
        }
        (p.sqrt(), o.sqrt())
    }
}
