//! The paper's EKF for a task of any dimension m, driven by a kinematics abstraction
//! ([`TaskKinematics`]), with joint position limits as constraints of the filter (issue 10).
//!
//! [`TaskEkf`] is the filter of module `ekf` (whose documentation describes it for the planar
//! arm, m = 2) with the Δy block and the m1 rows of size m:
//!
//! * state v = (Δq, Δ²q, Δy) of dimension 2n + m (first order: (Δq, Δy), n + m);
//! * prediction, eq. (20): v ← F v + (0, 0, (1 − f3) w), P ← F P F + Q;
//! * m1 (m rows): ½ Σ_j Δq_j H'_j Δq = −J v1 − ½ H v2 + v3 (eq. 17 and 21; first order 0 = −J v1 + v3);
//! * m2 (n rows, second order): 0 = −v1² + v2;
//! * m3 (n rows): k = v1, k of eqs. (22)–(23) with k1 = k_scale |w| / w_max · q̇_sat,i Ts;
//! * m4 (joint limits, see [`JointLimits`]): for each joint whose posterior Δq_i violates
//!   γ_i (b⁻_i − q_i) ≤ Δq_i ≤ γ_i (b⁺_i − q_i) (guarded bounds b), the pseudo-measurement
//!   Δq_i = γ_i (b_i − q_i), processed as one more scalar row of the same update.
//!
//! Every row is a scalar update on the lower triangle of P (the helpers of module `ekf`). It is
//! the only implementation of the filter: the paper's planar allocator [`super::Ekf`] is
//! `TaskEkf<PlanarTask>` with the arm's one rate limit on every joint and no joint limits, and
//! the paper's runs through its FMU are checked against the run before this code was shared, bit
//! for bit (tests/python/test_reference.py). The null-space projection
//! of eq. (22) is the planar code's closed form (`linalg2::project_null`) when m = 2 and
//! otherwise a Cholesky solve with the m × m Gram matrix where it is provably well conditioned,
//! a Jacobi eigen-decomposition of it near a singularity (`linalgm::NullProjector`).
//!
//! Nothing in [`TaskEkf::allocate`] allocates: every workspace is sized in [`TaskEkf::new`].

use super::ekf::{
    Rows, cpu_has_avx, filter_rows, filter_state_len, layout, load_filter, lower, save_filter,
};
use super::linalgm::NullProjector;
use super::task_baselines::TaskParts;
use super::{AllocConfig, ConfigError, EkfOrder, NullSpaceMode, WSaturation};
use crate::kinematics::{KinematicsWorkspace, PlanarArm};
use nalgebra::{DMatrix, DVector};

/// What the m-dimensional EKF needs from the kinematics of a task: J, H (eq. 14) and the
/// feed-forward of eq. (15), all in the task's error coordinates. Implementations allocate
/// nothing in [`TaskKinematics::update`] and [`TaskKinematics::feed_forward`].
pub trait TaskKinematics: Send {
    /// The number of joints n.
    fn n(&self) -> usize;
    /// The task dimension m (the number of rows of J).
    fn m(&self) -> usize;
    /// At `q`: the task Jacobian J (m × n, Δe ≈ J Δq for the task error increment Δe) into `j`,
    /// and H of eq. (14) (m × n, H(:, i) = ∂J(:, i)/∂q_i) into `h`. Also keeps what
    /// [`TaskKinematics::feed_forward`] needs.
    fn update(&mut self, q: &[f64], j: &mut DMatrix<f64>, h: &mut DMatrix<f64>);
    /// ½ Σ_j Δq_j H'_j Δq of eq. (15) at the configuration of the last `update`, into `out` (m).
    fn feed_forward(&self, dq: &[f64], out: &mut [f64]);
}

/// The paper's planar arm as a [`TaskKinematics`] of dimension 2 (the code of
/// [`crate::kinematics`], unchanged).
#[derive(Clone, Debug)]
pub struct PlanarTask {
    arm: PlanarArm,
    ws: KinematicsWorkspace,
}

impl PlanarTask {
    pub fn new(arm: PlanarArm) -> Self {
        let ws = KinematicsWorkspace::new(arm.n());
        Self { arm, ws }
    }

    pub fn arm(&self) -> &PlanarArm {
        &self.arm
    }
}

impl TaskKinematics for PlanarTask {
    fn n(&self) -> usize {
        self.arm.n()
    }

    fn m(&self) -> usize {
        2
    }

    fn update(&mut self, q: &[f64], j: &mut DMatrix<f64>, h: &mut DMatrix<f64>) {
        self.arm.update(q, &mut self.ws);
        PlanarArm::jacobian(&self.ws, j);
        PlanarArm::h_matrix(&self.ws, h);
    }

    fn feed_forward(&self, dq: &[f64], out: &mut [f64]) {
        let ff = PlanarArm::feed_forward(&self.ws, dq);
        out[0] = ff.x;
        out[1] = ff.y;
    }
}

/// Joint position limits as constraints of the EKF (the m4 rows of the module documentation;
/// docs/paper-notes.md §11).
///
/// Joint i is kept in the guarded interval [lower_i + margin_i, upper_i − margin_i] = [b⁻, b⁺] by
/// the inequalities γ_i (b⁻_i − q_i) ≤ Δq_i ≤ γ_i (b⁺_i − q_i) (a velocity damper). After the
/// paper's rows, each joint whose posterior Δq_i violates one gets the pseudo-measurement
/// Δq_i = γ_i (b_i − q_i) with noise `r`: a near-perfect measurement, so the estimate is projected
/// onto the constraint through P, and the correlations that m1 built move the other joints to
/// keep J Δq ≈ w. Rows are repeated, joint by joint, until no inequality is violated by more than
/// 1e-12 (at most n passes); what rounding leaves is then clipped. Infinite bounds (continuous
/// joints) never act. With limits, eq. (22)'s direction is tilted away from the bounds (see
/// `TaskEkf::limit_direction`).
#[derive(Clone, Debug, PartialEq)]
pub struct JointLimits {
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// Distance kept from each bound (rad or m), ≥ 0 and less than half the range.
    pub margin: Vec<f64>,
    /// γ_i ∈ (0, 1] per joint: the step towards a guarded bound b_i is at most γ_i (b_i − q_i),
    /// a velocity damper (Faverjon & Tournassoud, 1987): the approach is geometric and, for Δq
    /// applied exactly, never overshoots. Behind a velocity loop of time constant T_i (the arm),
    /// γ_i = Ts / (4 T_i) makes the approach critically damped: see docs/paper-notes.md.
    pub gain: Vec<f64>,
    /// Measurement noise of the limit rows (much smaller than R_sat and R_model).
    pub r: f64,
    /// `false`: no rows, only the final clip of Δq to the same inequalities (the "final clamp"
    /// the issue asks to go beyond; kept for comparison).
    pub rows: bool,
}

impl JointLimits {
    /// The limits `lower`, `upper` with `margin` on every joint and the default γ = 0.05 (a
    /// 20-sample time constant, for Δq applied exactly) and R = 1e-12. (Plain numbers rather
    /// than public constants: cbindgen would export those into the C header.)
    pub fn new(lower: Vec<f64>, upper: Vec<f64>, margin: f64) -> Self {
        let n = lower.len();
        Self {
            lower,
            upper,
            margin: vec![margin; n],
            gain: vec![0.05; n],
            r: 1e-12,
            rows: true,
        }
    }

    fn validate(&self, n: usize) -> Result<(), ConfigError> {
        if self.lower.len() != n
            || self.upper.len() != n
            || self.margin.len() != n
            || self.gain.len() != n
        {
            return Err(ConfigError(format!("joint limits need {n} entries each")));
        }
        for i in 0..n {
            let (lo, hi, mg) = (self.lower[i], self.upper[i], self.margin[i]);
            if lo.is_nan() || hi.is_nan() || lo >= hi {
                return Err(ConfigError(format!(
                    "joint {i}: limits [{lo}, {hi}] are not an interval"
                )));
            }
            if !(mg >= 0.0 && mg.is_finite()) || (hi - lo).is_finite() && 2.0 * mg >= hi - lo {
                return Err(ConfigError(format!(
                    "joint {i}: margin {mg} must be ≥ 0 and < half of [{lo}, {hi}]"
                )));
            }
        }
        if self.gain.iter().any(|g| !(*g > 0.0 && *g <= 1.0)) {
            return Err(ConfigError(format!(
                "limit gains {:?} must be in (0, 1]",
                self.gain
            )));
        }
        if !(self.r > 0.0 && self.r.is_finite()) {
            return Err(ConfigError(format!(
                "limit noise {} must be finite and > 0",
                self.r
            )));
        }
        Ok(())
    }
}

/// The m-dimensional EKF allocator; see the module documentation.
pub struct TaskEkf<K: TaskKinematics> {
    /// The kinematics, the configuration and the per-joint rate limits q̇_sat,i (rad/s or m/s),
    /// checked as every task allocator checks them.
    pub(super) parts: TaskParts<K>,
    pub(super) order: EkfOrder,
    pub(super) n: usize,
    pub(super) m: usize,
    pub(super) i2: usize,
    pub(super) i3: usize,
    /// The noise of the direction rows ([`TaskEkf::set_direction_rows`]); None: none.
    pub(super) direction_r: Option<f64>,
    pub(super) v: DVector<f64>,
    pub(super) v_prior: DVector<f64>,
    /// Covariance: only the lower triangle (row ≥ column) is kept up to date; the entries above
    /// the diagonal are stale and never read.
    pub(super) p: DMatrix<f64>,
    pub(super) last_dq: Vec<f64>,
    pub(super) f: DVector<f64>,
    pub(super) qn: DVector<f64>,
    pub(super) limits: Option<JointLimits>,
    /// The measured q, for the limit rows.
    pub(super) q_now: Vec<f64>,
    /// How many limit rows the last step processed.
    pub(super) active: usize,
    // Workspaces, sized once.
    pub(super) j: DMatrix<f64>,
    pub(super) h: DMatrix<f64>,
    pub(super) mm: DMatrix<f64>,
    pub(super) kvec: Vec<f64>,
    pub(super) k: Vec<f64>,
    pub(super) pc: Vec<f64>,
    pub(super) row: Vec<f64>,
    pub(super) ff: Vec<f64>,
    pub(super) proj: NullProjector,
    /// Whether the CPU has AVX (then the filter's step is compiled for it; read on x86-64 only).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    pub(super) avx: bool,
}

impl<K: TaskKinematics> TaskEkf<K> {
    /// The filter for `kin` with `cfg`; `qd_sat` per joint (`None`: `cfg.qd_sat` on every
    /// joint), and optional joint limits.
    pub fn new(
        kin: K,
        cfg: AllocConfig,
        order: EkfOrder,
        qd_sat: Option<Vec<f64>>,
        limits: Option<JointLimits>,
    ) -> Result<Self, ConfigError> {
        let parts = TaskParts::new(kin, cfg, qd_sat)?;
        let (n, m) = (parts.kin.n(), parts.kin.m());
        if let Some(l) = &limits {
            l.validate(n)?;
        }
        let (i2, i3, f, qn) = layout(&parts.cfg, order, n, m);
        let dim = f.len();
        let mut e = Self {
            parts,
            order,
            n,
            m,
            i2,
            i3,
            direction_r: None,
            v: DVector::zeros(dim),
            v_prior: DVector::zeros(dim),
            p: DMatrix::zeros(dim, dim),
            last_dq: vec![0.0; n],
            f,
            qn,
            limits,
            q_now: vec![0.0; n],
            active: 0,
            j: DMatrix::zeros(m, n),
            h: DMatrix::zeros(m, n),
            mm: DMatrix::zeros(m, 2 * n),
            kvec: vec![0.0; 2 * n],
            k: vec![0.0; n],
            pc: vec![0.0; dim],
            row: vec![0.0; dim],
            ff: vec![0.0; m],
            proj: NullProjector::new(m),
            avx: cpu_has_avx(),
        };
        e.reset();
        Ok(e)
    }

    pub fn n(&self) -> usize {
        self.n
    }

    pub fn m(&self) -> usize {
        self.m
    }

    /// The kinematics, the configuration and the rate bounds.
    pub fn parts(&self) -> &TaskParts<K> {
        &self.parts
    }

    /// The same, e.g. to set the reference of a pose task before [`TaskEkf::allocate`].
    pub fn parts_mut(&mut self) -> &mut TaskParts<K> {
        &mut self.parts
    }

    /// Direction rows (docs/paper-notes.md §19): after the task rows of each sample, m − 1 rows
    /// 0 = u_kᵀ J Δq with noise `r`, u_k an orthonormal basis of the complement of w, so that
    /// the task motion the filter commands is along w (a straight path for a saturated w that
    /// keeps its direction, `WSaturation::Norm`). None (the default, the paper's filter): no
    /// rows, and every number as before. Off the paper's method: measured, not a default.
    pub fn set_direction_rows(&mut self, r: Option<f64>) -> Result<(), ConfigError> {
        if let Some(r) = r
            && !(r > 0.0 && r.is_finite())
        {
            return Err(ConfigError(format!(
                "the direction rows' noise must be finite and > 0, not {r}"
            )));
        }
        if r.is_some() && self.m > super::ekf::MAX_DIRECTION_M {
            return Err(ConfigError(format!(
                "direction rows take a task of at most {} dimensions, not {}",
                super::ekf::MAX_DIRECTION_M,
                self.m
            )));
        }
        self.direction_r = r;
        Ok(())
    }

    pub fn limits(&self) -> Option<&JointLimits> {
        self.limits.as_ref()
    }

    /// The state dimension 2n + m (first order n + m).
    pub fn dim(&self) -> usize {
        self.v.len()
    }

    pub fn estimate(&self) -> &DVector<f64> {
        &self.v
    }

    /// P in full (allocates).
    pub fn covariance(&self) -> DMatrix<f64> {
        let d = self.dim();
        DMatrix::from_fn(d, d, |a, b| self.p.as_slice()[lower(d, a, b)])
    }

    /// The number of joint-limit rows the last [`TaskEkf::allocate`] processed.
    pub fn active_limit_rows(&self) -> usize {
        self.active
    }

    pub fn reset(&mut self) {
        self.v.fill(0.0);
        self.v_prior.fill(0.0);
        self.p.fill(0.0);
        self.p.fill_diagonal(self.parts.cfg.ekf.p0);
        self.last_dq.fill(0.0);
        self.k.fill(0.0);
        self.active = 0;
    }

    /// Δq (n entries, into `dq`) for the measured `q` and the saturated task increment `w`
    /// (m entries, see [`saturate_slice`]). |Δq_i| ≤ q̇_sat,i Ts always; with limits, q_i + Δq_i
    /// stays in the guarded interval whenever q_i is in it. Allocates nothing.
    pub fn allocate(&mut self, q: &[f64], w: &[f64], dq: &mut [f64]) {
        let n = self.n;
        assert_eq!(q.len(), n, "q has {} entries for {n} joints", q.len());
        assert_eq!(
            w.len(),
            self.m,
            "w has {} entries for m = {}",
            w.len(),
            self.m
        );
        self.parts.kin.update(q, &mut self.j, &mut self.h);
        self.q_now.copy_from_slice(q);
        self.filter_step(w);
        self.active = 0;
        if self.limits.as_ref().is_some_and(|l| l.rows) {
            self.limit_rows();
        }
        dq[..n].copy_from_slice(&self.v.as_slice()[..n]);
        let factor = clamp_step_per_joint(dq, &self.parts.qd_sat, self.parts.cfg.ts);
        if let Some(l) = &self.limits {
            // What the sequential rows leave (rounding, a q outside its guarded interval) is
            // clipped; the scaling above only moves Δq towards 0, which keeps the rows' result.
            for i in 0..n {
                let (lo, hi) = guarded(l, i);
                let up = (l.gain[i] * (hi - q[i])).max(0.0);
                let down = (l.gain[i] * (lo - q[i])).min(0.0);
                dq[i] = dq[i].clamp(down, up);
            }
        }
        if self.parts.cfg.ekf.clamp_state && factor != 1.0 {
            self.v.as_mut_slice()[..n].copy_from_slice(&dq[..n]);
        }
        self.last_dq.copy_from_slice(dq);
    }

    /// With limits, the direction that eq. (22) projects on the null space is, instead of the
    /// paper's 1, 1 + 2 d / (1 − d²)² for every joint with finite limits, d = (q_mid − q) /
    /// half-range ∈ [−1, 1] (1 − d² floored at 1e-3): the paper's push out of singular
    /// configurations plus the gradient of the barrier 1 / (1 − d²) (Liégeois' projected
    /// gradient, Zghal's kind of criterion), which is 0 at the midpoint and grows without bound
    /// at the bounds, so that the redundancy moves a joint away from a bound long before the
    /// limit rows have to stop it; the whole direction is then scaled down to entries of at most
    /// 10 in magnitude (docs/paper-notes.md §11).
    fn limit_direction(&mut self) {
        let Some(l) = &self.limits else {
            return;
        };
        for i in 0..self.n {
            let (lo, hi) = (l.lower[i], l.upper[i]);
            if lo.is_finite() && hi.is_finite() {
                let half = 0.5 * (hi - lo);
                let d = ((0.5 * (lo + hi) - self.q_now[i]) / half).clamp(-1.0, 1.0);
                let s = (1.0 - d * d).max(1e-3);
                self.kvec[i] = 1.0 + 2.0 * d / (s * s);
            }
        }
        // The direction is scaled down to entries of at most 10 (the paper's are 1), so that k
        // stays of the order of k1 = q̇_sat Ts: the unbounded barrier made k many times the rate
        // bound next to a limit, and an arm stalled there chattered at the full rate.
        let big = self.kvec[..self.n]
            .iter()
            .fold(0.0f64, |a, x| a.max(x.abs()));
        if big > 10.0 {
            let f = 10.0 / big;
            self.kvec[..self.n].iter_mut().for_each(|x| *x *= f);
        }
    }

    /// k of eqs. (22)–(23) for the current J, H and w, into `self.k`.
    fn compute_k(&mut self, w: &[f64]) {
        let c = self.parts.cfg;
        let mut w2 = 0.0;
        for x in w {
            w2 += x * x;
        }
        let k0 = c.ekf.k_scale * w2.sqrt() / c.w_sat;
        let n = self.n;
        match c.ekf.null_space {
            NullSpaceMode::LiteralM => {
                for (i, x) in self.kvec.iter_mut().enumerate() {
                    *x = if i < n { 1.0 } else { 0.0 };
                }
                self.limit_direction();
                for i in 0..n {
                    for r in 0..self.m {
                        self.mm[(r, i)] = self.j[(r, i)];
                        self.mm[(r, n + i)] = self.h[(r, i)];
                    }
                }
                self.proj.project(&self.mm, &mut self.kvec);
            }
            NullSpaceMode::ProjectJ => {
                self.kvec[..n].fill(1.0);
                self.limit_direction();
                self.proj.project(&self.j, &mut self.kvec[..n]);
            }
            NullSpaceMode::Zero => self.kvec[..n].fill(0.0),
        }
        for i in 0..n {
            self.k[i] = k0 * self.parts.qd_sat[i] * c.ts * self.kvec[i];
        }
    }

    /// The estimate, prior, covariance and workspace borrowed for the shared rows.
    fn rows(&mut self) -> Rows<'_> {
        filter_rows!(self, self.v.len())
    }

    /// The m4 rows of [`JointLimits`].
    fn limit_rows(&mut self) {
        let Some(l) = self.limits.take() else {
            return;
        };
        for _pass in 0..self.n {
            let mut any = false;
            for i in 0..self.n {
                let (lo, hi) = guarded(&l, i);
                let (x, q) = (self.v[i], self.q_now[i]);
                let (up, down) = (l.gain[i] * (hi - q), l.gain[i] * (lo - q));
                let target = if x > up {
                    up
                } else if x < down {
                    down
                } else {
                    continue;
                };
                if (x - target).abs() <= 1e-12 {
                    continue;
                }
                any = true;
                self.active += 1;
                self.rows().unit_row(i, target - x, l.r);
            }
            if !any {
                break;
            }
        }
        self.limits = Some(l);
    }

    /// [`TaskEkf::step`] for the state dimensions of the shipped arms at compile time (20: the
    /// Panda's pose task, n = 7, m = 6; 15: the UR5's position task, n = 6, m = 3; 8 and 5: the
    /// paper's arm, n = 3, m = 2, second and first order; the loops then unroll and lose their
    /// bounds checks), every other dimension at run time, compiled for AVX when the CPU has it. Elementwise products and sums in the same order either way (no
    /// fused multiply–add), so every path computes the same numbers to the bit.
    fn filter_step(&mut self, w: &[f64]) {
        #[cfg(target_arch = "x86_64")]
        if self.avx {
            // SAFETY: the CPU has AVX (checked in `new`).
            unsafe {
                match self.v.len() {
                    20 => self.step_avx::<20>(w),
                    15 => self.step_avx::<15>(w),
                    8 => self.step_avx::<8>(w),
                    5 => self.step_avx::<5>(w),
                    _ => self.step_avx::<0>(w),
                }
            }
            return;
        }
        match self.v.len() {
            8 => self.step::<8>(w),
            5 => self.step::<5>(w),
            _ => self.step::<0>(w),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn step_avx<const D: usize>(&mut self, w: &[f64]) {
        self.step::<D>(w)
    }

    /// Eqs. (20)–(21) for one sample at m rows; `D`
    /// is the state dimension when known at compile time, 0 when not.
    #[inline(always)]
    pub(super) fn step<const D: usize>(&mut self, w: &[f64]) {
        let dim = if D == 0 { self.v.len() } else { D };
        debug_assert_eq!(dim, self.v.len());
        let (n, i2, i3) = (self.n, self.i2, self.i3);
        let second = self.order == EkfOrder::Second;
        let f3 = self.parts.cfg.ekf.f[2];
        let (f, qn) = (self.f.as_slice(), self.qn.as_slice());
        let mut st = filter_rows!(self, dim);
        st.predict(f, qn, i3, f3, w);
        if second {
            self.parts.kin.feed_forward(&self.last_dq, &mut self.ff);
        } else {
            self.ff.fill(0.0);
        }
        let layout = (n, i2, i3, second);
        st.model_rows(
            layout,
            &self.j,
            &self.h,
            &self.ff,
            self.parts.cfg.ekf.r_model,
            &mut self.row,
        );
        if second {
            st.square_rows(n, i2, self.parts.cfg.ekf.r_square);
        }
        if let Some(r) = self.direction_r {
            st.direction_rows(n, &self.j, w, r, &mut self.row);
        }
        self.compute_k(w);
        let r_sat = self.parts.cfg.ekf.r_sat;
        let mut st = filter_rows!(self, dim);
        for i in 0..n {
            let dz = (self.k[i] - st.vp[i]) - 1.0 * (st.v[i] - st.vp[i]);
            st.unit_row_at::<D>(i, dz, r_sat);
        }
    }
}

/// The state carried between samples, for FMU state save/restore: the estimate v, the
/// covariance P and the last Δq (the feed-forward's), the layout of the planar FMU's saved
/// state ([`super::Allocator::save_state`]). Everything else is recomputed at every sample.
impl<K: TaskKinematics> TaskEkf<K> {
    /// The length of [`TaskEkf::save_state`]'s output: d + d² + n (d = [`TaskEkf::dim`]).
    pub fn state_len(&self) -> usize {
        filter_state_len(self.v.len(), self.n)
    }

    /// Whether every entry of the state (v, P, the last Δq) is finite: x · 0 is 0 for a finite
    /// x and NaN otherwise, so one sum per slice tells, without a branch per entry.
    pub fn is_finite(&self) -> bool {
        let all = |s: &[f64]| s.iter().fold(0.0, |a, x| a + x * 0.0) == 0.0;
        all(self.v.as_slice()) && all(self.p.as_slice()) && all(&self.last_dq)
    }

    /// The length of [`TaskEkf::copy_raw_state`].
    pub fn raw_state_len(&self) -> usize {
        self.v.len() + self.p.len() + self.last_dq.len()
    }

    /// v, P as stored and the last Δq into `out`, three plain copies: for undoing a step within
    /// the process ([`TaskEkf::restore_raw_state`]), where [`TaskEkf::save_state`] (P mirrored
    /// from its lower triangle) is for states that leave it.
    pub fn copy_raw_state(&self, out: &mut [f64]) {
        let (v, p) = (self.v.len(), self.p.len());
        out[..v].copy_from_slice(self.v.as_slice());
        out[v..v + p].copy_from_slice(self.p.as_slice());
        out[v + p..].copy_from_slice(&self.last_dq);
    }

    /// Puts back what [`TaskEkf::copy_raw_state`] copied, bit for bit.
    pub fn restore_raw_state(&mut self, s: &[f64]) {
        super::ekf::restore_filter(
            s,
            self.v.as_mut_slice(),
            self.p.as_mut_slice(),
            &mut self.last_dq,
        );
    }

    /// Writes the state into `out` (exactly [`TaskEkf::state_len`] entries).
    pub fn save_state(&self, out: &mut [f64]) {
        save_filter(self.v.as_slice(), self.p.as_slice(), &self.last_dq, out);
    }

    /// Restores a state written by [`TaskEkf::save_state`] of a filter of the same
    /// configuration; a wrong length or a non-finite value is refused and changes nothing.
    pub fn load_state(&mut self, s: &[f64]) -> Result<(), ConfigError> {
        let what = self.order.method().name();
        let (v, p) = (self.v.as_mut_slice(), self.p.as_mut_slice());
        load_filter(s, v, p, &mut self.last_dq, what)
    }
}

/// The fixed-damping DLS baseline (eq. 6, [`super::TaskBaseline`]'s `dls` with λ = `dls_lambda`)
/// for any task dimension: Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ w by an in-place Cholesky factorisation of
/// the m × m matrix, then the per-joint rate bound. No joint limits (it is a peer for the
/// tables, not the product). Allocates nothing in [`TaskDls::allocate`].
pub struct TaskDls<K: TaskKinematics> {
    parts: TaskParts<K>,
    j: DMatrix<f64>,
    h: DMatrix<f64>,
    g: DMatrix<f64>,
    z: Vec<f64>,
}

impl<K: TaskKinematics> TaskDls<K> {
    pub fn new(kin: K, cfg: AllocConfig, qd_sat: Option<Vec<f64>>) -> Result<Self, ConfigError> {
        let (n, m) = (kin.n(), kin.m());
        Ok(Self {
            parts: TaskParts::new(kin, cfg, qd_sat)?,
            j: DMatrix::zeros(m, n),
            h: DMatrix::zeros(m, n),
            g: DMatrix::zeros(m, m),
            z: vec![0.0; m],
        })
    }

    /// The kinematics, the configuration and the rate bounds.
    pub fn parts(&self) -> &TaskParts<K> {
        &self.parts
    }

    pub fn parts_mut(&mut self) -> &mut TaskParts<K> {
        &mut self.parts
    }

    /// Δq for the measured `q` and the saturated increment `w` (m entries).
    pub fn allocate(&mut self, q: &[f64], w: &[f64], dq: &mut [f64]) {
        self.parts.kin.update(q, &mut self.j, &mut self.h);
        let (m, n) = self.j.shape();
        let l2 = self.parts.cfg.dls_lambda * self.parts.cfg.dls_lambda;
        for r in 0..m {
            for c in 0..=r {
                let mut x = if r == c { l2 } else { 0.0 };
                for i in 0..n {
                    x += self.j[(r, i)] * self.j[(c, i)];
                }
                self.g[(r, c)] = x;
            }
        }
        // G = L Lᵀ in the lower triangle (G is positive definite for λ > 0).
        for c in 0..m {
            let mut d = self.g[(c, c)];
            for k in 0..c {
                d -= self.g[(c, k)] * self.g[(c, k)];
            }
            let d = d.max(f64::MIN_POSITIVE).sqrt();
            self.g[(c, c)] = d;
            for r in c + 1..m {
                let mut x = self.g[(r, c)];
                for k in 0..c {
                    x -= self.g[(r, k)] * self.g[(c, k)];
                }
                self.g[(r, c)] = x / d;
            }
        }
        // z = G⁻¹ w: forward then backward substitution.
        for r in 0..m {
            let mut x = w[r];
            for k in 0..r {
                x -= self.g[(r, k)] * self.z[k];
            }
            self.z[r] = x / self.g[(r, r)];
        }
        for r in (0..m).rev() {
            let mut x = self.z[r];
            for k in r + 1..m {
                x -= self.g[(k, r)] * self.z[k];
            }
            self.z[r] = x / self.g[(r, r)];
        }
        for i in 0..n {
            let mut x = 0.0;
            for r in 0..m {
                x += self.j[(r, i)] * self.z[r];
            }
            dq[i] = x;
        }
        let p = &self.parts;
        clamp_step_per_joint(dq, &p.qd_sat, p.cfg.ts);
    }
}

/// The guarded interval of joint i.
fn guarded(l: &JointLimits, i: usize) -> (f64, f64) {
    (l.lower[i] + l.margin[i], l.upper[i] - l.margin[i])
}

/// [`super::clamp_step`] with a bound per joint: Δq is scaled uniformly so that every
/// |Δq_i| ≤ `qd_sat[i]` · `ts`; a non-finite Δq becomes 0. With equal bounds the factor is the
/// same number as `clamp_step`'s (min_i c/|Δq_i| = c / max_i |Δq_i|, division being monotone).
/// Returns the factor (1 when nothing was clipped, 0 for a non-finite input).
pub fn clamp_step_per_joint(dq: &mut [f64], qd_sat: &[f64], ts: f64) -> f64 {
    if dq.iter().any(|x| !x.is_finite()) {
        dq.fill(0.0);
        return 0.0;
    }
    let mut s = f64::INFINITY;
    for (x, q) in dq.iter().zip(qd_sat) {
        let max_step = q * ts;
        if x.abs() > max_step {
            s = s.min(max_step / x.abs());
        }
    }
    if s < f64::INFINITY {
        dq.iter_mut().for_each(|x| *x *= s);
        s
    } else {
        1.0
    }
}

/// w = sat(e) in place for a task error of any length, by `mode` (as [`super::saturate_w`]).
pub fn saturate_slice(e: &mut [f64], w_sat: f64, mode: WSaturation) {
    match mode {
        WSaturation::Norm => {
            let mut s = 0.0;
            for x in e.iter() {
                s += x * x;
            }
            let n = s.sqrt();
            if n > w_sat {
                let f = w_sat / n;
                e.iter_mut().for_each(|x| *x *= f);
            }
        }
        WSaturation::Componentwise => e.iter_mut().for_each(|x| *x = x.clamp(-w_sat, w_sat)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use nalgebra::Vector2;

    /// A smooth made-up task of any (n, m): J(q)_ri = cos(q_i + 0.3 r) / (1 + r), H its
    /// derivative along q_i, a feed-forward that is ½ Σ_i H_ri Δq_i².
    struct Synthetic {
        n: usize,
        m: usize,
        h: DMatrix<f64>,
    }

    impl TaskKinematics for Synthetic {
        fn n(&self) -> usize {
            self.n
        }
        fn m(&self) -> usize {
            self.m
        }
        fn update(&mut self, q: &[f64], j: &mut DMatrix<f64>, h: &mut DMatrix<f64>) {
            for r in 0..self.m {
                for i in 0..self.n {
                    let a = q[i] + 0.3 * r as f64 + 0.1 * i as f64;
                    j[(r, i)] = a.cos() / (1.0 + r as f64);
                    h[(r, i)] = -a.sin() / (1.0 + r as f64);
                }
            }
            self.h.copy_from(h);
        }
        fn feed_forward(&self, dq: &[f64], out: &mut [f64]) {
            for (r, o) in out.iter_mut().enumerate() {
                *o = (0..self.n)
                    .map(|i| 0.5 * self.h[(r, i)] * dq[i] * dq[i])
                    .sum();
            }
        }
    }

    /// The compile-time dimensions of the shipped arms (20: n = 7, m = 6; 15: n = 6, m = 3),
    /// the run-time dimension and the AVX build give the same numbers to the bit, with and
    /// without joint limits (whose rows then act), both orders.
    #[test]
    fn fixed_size_avx_and_run_time_paths_are_bit_identical() {
        for (n, m) in [(7usize, 6usize), (6, 3), (5, 4)] {
            for order in [EkfOrder::Second, EkfOrder::First] {
                for limited in [false, true] {
                    let cfg = AllocConfig::default();
                    let limits =
                        limited.then(|| JointLimits::new(vec![-0.4; n], vec![0.4; n], 0.02));
                    let make = || {
                        let kin = Synthetic {
                            n,
                            m,
                            h: DMatrix::zeros(m, n),
                        };
                        TaskEkf::new(kin, cfg, order, None, limits.clone()).unwrap()
                    };
                    let (mut a, mut b) = (make(), make());
                    b.avx = false;
                    let mut q = vec![0.1; n];
                    let (mut da, mut db) = (vec![0.0; n], vec![0.0; n]);
                    let mut rows = 0;
                    for k in 0..400 {
                        let t = k as f64 * 0.01;
                        let mut w: Vec<f64> = (0..m).map(|r| (t + r as f64).sin() * 0.02).collect();
                        saturate_slice(&mut w, cfg.w_sat, cfg.w_saturation);
                        a.allocate(&q, &w, &mut da);
                        b.allocate(&q, &w, &mut db);
                        assert_eq!(da, db, "n = {n}, m = {m} {order:?}, sample {k}");
                        rows += a.active_limit_rows();
                        for i in 0..n {
                            q[i] += da[i];
                        }
                    }
                    assert_eq!(a.estimate(), b.estimate());
                    assert_eq!(a.covariance(), b.covariance());
                    if limited {
                        assert!(rows > 0, "n = {n}, m = {m} {order:?}: no limit row acted");
                    }
                }
            }
        }
    }

    #[test]
    fn per_joint_clamp_equals_the_uniform_clamp_for_equal_bounds() {
        let mut rng = Rng::new(3, 0);
        for _ in 0..1000 {
            let d: Vec<f64> = (0..5).map(|_| rng.uniform(-0.03, 0.03)).collect();
            let (mut a, mut b) = (d.clone(), d.clone());
            let fa = crate::alloc::clamp_step(&mut a, 10.0 * 1e-3);
            let fb = clamp_step_per_joint(&mut b, &[10.0; 5], 1e-3);
            assert_eq!((a, fa), (b, fb));
        }
    }

    /// w = sat(target − tip) of the planar arm at q, as the loop gives it to an allocator.
    fn planar_w(arm: &PlanarArm, q: &[f64], target: &Vector2<f64>, cfg: &AllocConfig) -> [f64; 2] {
        let mut w = [0.0; 2];
        w.copy_from_slice((target - arm.forward(q)).as_slice());
        saturate_slice(&mut w, cfg.w_sat, cfg.w_saturation);
        w
    }

    /// The second-order filter on `arm` with `limits`.
    fn planar_filter(
        arm: &PlanarArm,
        cfg: AllocConfig,
        limits: Option<JointLimits>,
    ) -> TaskEkf<PlanarTask> {
        TaskEkf::new(
            PlanarTask::new(arm.clone()),
            cfg,
            EkfOrder::Second,
            None,
            limits,
        )
        .unwrap()
    }

    /// With limits, a planar arm whose target pulls joint 2 past its bound keeps it inside and
    /// still brings the tip to the target with the other joints (redundancy): with the default
    /// null-space direction (the barrier of `limit_direction` does most of the work, the rows
    /// what is left) and with k = 0 (the rows alone, which must then act).
    #[test]
    fn limit_rows_keep_the_joint_inside_and_use_the_redundancy() {
        let arm = PlanarArm::new(&[0.4; 3]).unwrap();
        let limits = JointLimits::new(vec![-3.0, -0.5, -3.0], vec![3.0, 0.5, 3.0], 0.02);
        let target = Vector2::new(0.2, 0.7);
        // 20000 samples from (0.3, 0.2, 0.3): (max |q2|, limit rows, final tip error).
        let run = |cfg: AllocConfig, limits: Option<JointLimits>| {
            let mut e = planar_filter(&arm, cfg, limits);
            let (mut q, mut dq) = (vec![0.3, 0.2, 0.3], vec![0.0; 3]);
            let (mut q2_max, mut active) = (0.0f64, 0);
            for _ in 0..20000 {
                let w = planar_w(&arm, &q, &target, &cfg);
                e.allocate(&q, &w, &mut dq);
                active += e.active_limit_rows();
                for i in 0..3 {
                    q[i] += dq[i];
                }
                q2_max = q2_max.max(q[1].abs());
            }
            (q2_max, active, (target - arm.forward(&q)).norm())
        };
        for ns in [NullSpaceMode::ProjectJ, NullSpaceMode::Zero] {
            let mut cfg = AllocConfig::default();
            cfg.ekf.null_space = ns;
            // Without the limits the same run bends joint 2 past 0.5 rad.
            let (free_q2, _, free_err) = run(cfg, None);
            assert!(free_q2 > 0.5, "{ns:?}: the free run keeps |q2| ≤ {free_q2}");
            assert!(free_err < 1e-6);
            let (q2, active, err) = run(cfg, Some(limits.clone()));
            println!("{ns:?}: max |q2| {q2} (free {free_q2}), {active} limit rows, error {err:e}");
            assert!(q2 <= 0.48 + 1e-12, "{ns:?}: |q2| reached {q2}");
            if ns == NullSpaceMode::Zero {
                assert!(active > 0, "the limit rows never acted");
            }
            assert!(err < 1e-6, "{ns:?}: error {err}");
        }
    }

    /// The direction rows (paper-notes §19) make the commanded task motion J Δq parallel to w:
    /// on the planar arm, with w saturated by its norm (so it points at the target), the tip
    /// goes straight to the target, where the paper's filter curves away; both reach it. A noise
    /// that is not finite and positive is refused, and None restores the paper's filter.
    #[test]
    fn direction_rows_send_the_tip_straight() {
        let arm = PlanarArm::new(&[0.4; 3]).unwrap();
        let (start, target) = (vec![0.3, 0.9, 0.6], Vector2::new(-0.5, 0.4));
        let cfg = AllocConfig {
            w_saturation: WSaturation::Norm,
            ..Default::default()
        };
        // 3000 samples: (largest distance of the tip from the segment, largest |J Δq ⊥ w| /
        // |J Δq|, final error).
        let run = |rows: Option<f64>| {
            let mut e = planar_filter(&arm, cfg, None);
            e.set_direction_rows(rows).unwrap();
            let mut task = PlanarTask::new(arm.clone());
            let (mut j, mut h) = (DMatrix::zeros(2, 3), DMatrix::zeros(2, 3));
            let (mut q, mut dq) = (start.clone(), vec![0.0; 3]);
            let (a, b) = (arm.forward(&q), target);
            let (mut off, mut across) = (0.0f64, 0.0f64);
            for _ in 0..3000 {
                let w = planar_w(&arm, &q, &target, &cfg);
                e.allocate(&q, &w, &mut dq);
                task.update(&q, &mut j, &mut h);
                let jd =
                    Vector2::from_iterator((&j * DVector::from_column_slice(&dq)).iter().copied());
                let wn = Vector2::new(w[0], w[1]).normalize();
                if jd.norm() > 1e-9 {
                    across = across.max((jd - wn * jd.dot(&wn)).norm() / jd.norm());
                }
                for i in 0..3 {
                    q[i] += dq[i];
                }
                let p = arm.forward(&q);
                let t = ((p - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
                off = off.max((p - (a + (b - a) * t)).norm());
            }
            (off, across, (target - arm.forward(&q)).norm())
        };
        let (free_off, free_across, free_err) = run(None);
        let (off, across, err) = run(Some(1e-10));
        println!("free: {free_off:e} m off, {free_across:e} across; rows: {off:e}, {across:e}");
        assert!(free_err < 1e-9 && err < 1e-9, "{free_err} {err}");
        assert!(
            free_off > 1e-2,
            "the paper's filter went straight already: {free_off}"
        );
        assert!(
            off < 1e-2 * free_off,
            "{off} m off the segment with the rows, {free_off} without"
        );
        assert!(
            across < 1e-3 && free_across > 1e-1,
            "{across} {free_across}"
        );
        let mut e = planar_filter(&arm, cfg, None);
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(e.set_direction_rows(Some(bad)).is_err(), "{bad}");
        }
    }

    /// The limits of each joint must be an interval of some length, with a margin under half
    /// of it: an empty or reversed interval, or a margin that leaves no room, is refused.
    #[test]
    fn joint_limits_must_be_an_interval() {
        let arm = PlanarArm::new(&[0.4; 3]).unwrap();
        let new = |lower: f64, upper: f64, margin: f64| {
            let limits = JointLimits::new(vec![-1.0, lower, -1.0], vec![1.0, upper, 1.0], margin);
            let e = TaskEkf::new(
                PlanarTask::new(arm.clone()),
                AllocConfig::default(),
                EkfOrder::Second,
                None,
                Some(limits),
            );
            e.err().map(|e| e.to_string())
        };
        assert_eq!(new(-0.5, 0.5, 0.0), None);
        assert_eq!(new(-0.5, 0.5, 0.49), None);
        assert_eq!(new(f64::NEG_INFINITY, 0.5, 0.1), None);
        for (lower, upper) in [(0.5, 0.5), (0.6, 0.5), (f64::NAN, 0.5)] {
            let err = new(lower, upper, 0.0).expect("refused");
            assert!(
                err.contains("joint 1: limits") && err.contains("not an interval"),
                "{err}"
            );
        }
        // The margin is every joint's: 0.5 leaves joint 1 no room, the others none of any use.
        for (margin, joint) in [(0.5, 1), (-0.01, 0), (f64::NAN, 0)] {
            let err = new(-0.5, 0.5, margin).expect("refused");
            assert!(err.contains(&format!("joint {joint}: margin")), "{err}");
        }
    }

    /// More than a clamp: one step at a configuration where the filter's Δq would take joint 2
    /// past its bound. The rows give joint 2 its allowed step and move the others so that the
    /// tip still does more of what the free filter wanted (J Δq nearer the free J Δq); the clip
    /// alone loses joint 2's share of the motion.
    #[test]
    fn limit_rows_redistribute_the_step_a_clamp_loses() {
        let arm = PlanarArm::new(&[0.4; 3]).unwrap();
        // k = 0: the null-space push away from the bound (limit_direction) would otherwise
        // dominate this step near the bound; the test isolates the rows.
        let mut cfg = AllocConfig::default();
        cfg.ekf.null_space = NullSpaceMode::Zero;
        let q = [0.3, 0.47, 0.3];
        let limits = JointLimits::new(vec![-3.0, -0.5, -3.0], vec![3.0, 0.5, 3.0], 0.02);
        let mut kin = PlanarTask::new(arm.clone());
        let (mut j, mut h) = (DMatrix::zeros(2, 3), DMatrix::zeros(2, 3));
        kin.update(&q, &mut j, &mut h);
        // w along joint 2's own column: the free filter moves joint 2 most.
        let c2 = j.column(1).normalize() * cfg.w_sat;
        let w = [c2[0], c2[1]];
        let step = |limits: Option<JointLimits>| {
            let mut e = planar_filter(&arm, cfg, limits);
            let mut dq = vec![0.0; 3];
            let mut active = 0;
            for _ in 0..30 {
                e.allocate(&q, &w, &mut dq);
                active += e.active_limit_rows();
            }
            (DVector::from_column_slice(&dq), active)
        };
        let (free, _) = step(None);
        let (rows, active) = step(Some(limits.clone()));
        let (clip, none) = step(Some(JointLimits {
            rows: false,
            ..limits
        }));
        let bound = 0.05 * (0.48 - q[1]);
        assert!(
            free[1] > bound,
            "the free step {} does not cross {bound}",
            free[1]
        );
        assert!(active > 0 && none == 0);
        assert!(rows[1] <= bound + 1e-12 && clip[1] <= bound + 1e-12);
        let miss_rows = (&j * (&rows - &free)).norm();
        let miss_clip = (&j * (&clip - &free)).norm();
        println!(
            "tip miss: rows {miss_rows:e}, clip {miss_clip:e}; Δq free {free}, rows {rows}, clip {clip}"
        );
        // Measured (k = 0): 4.7e-4 m against 1.04e-3 m (R_model = 1e-5 against P ~ 1e-5 leaves
        // the correlations of m1 moderate, so the others take up about half of joint 2's share).
        assert!(
            miss_rows < 0.6 * miss_clip,
            "rows {miss_rows:e} vs clip {miss_clip:e}"
        );
    }

    /// The m-dimensional DLS equals the planar closed-form DLS (to rounding) on the planar arm,
    /// and solves (J Jᵀ + λ² I) z = w for m = 3 against a dense solve.
    #[test]
    fn task_dls_matches_the_planar_dls_and_a_dense_solve() {
        let mut rng = Rng::new(13, 0);
        let cfg = AllocConfig::default();
        let arm = PlanarArm::new(&[0.4; 4]).unwrap();
        let mut planar = crate::alloc::build(crate::alloc::Method::DlsFixed, &arm, &cfg).unwrap();
        let mut dls = TaskDls::new(PlanarTask::new(arm.clone()), cfg, None).unwrap();
        let (mut a, mut b) = (vec![0.0; 4], vec![0.0; 4]);
        for _ in 0..200 {
            let q: Vec<f64> = (0..4).map(|_| rng.uniform(-3.0, 3.0)).collect();
            let w = Vector2::new(rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01));
            planar.allocate(&q, &w, &mut a);
            dls.allocate(&q, &[w.x, w.y], &mut b);
            for i in 0..4 {
                assert!(
                    (a[i] - b[i]).abs() < 1e-13 * (1.0 + a[i].abs()),
                    "{a:?} vs {b:?}"
                );
            }
        }
        // m = 3: a task made of J's rows with a third row, against nalgebra's dense solve.
        struct Three(DMatrix<f64>);
        impl TaskKinematics for Three {
            fn n(&self) -> usize {
                self.0.ncols()
            }
            fn m(&self) -> usize {
                3
            }
            fn update(&mut self, _: &[f64], j: &mut DMatrix<f64>, h: &mut DMatrix<f64>) {
                j.copy_from(&self.0);
                h.fill(0.0);
            }
            fn feed_forward(&self, _: &[f64], out: &mut [f64]) {
                out.fill(0.0);
            }
        }
        let jm = DMatrix::from_fn(3, 5, |_, _| rng.uniform(-0.5, 0.5));
        let mut big = cfg;
        big.qd_sat = 1e9;
        let mut dls = TaskDls::new(Three(jm.clone()), big, None).unwrap();
        let w = [0.003, -0.002, 0.001];
        let mut dq = vec![0.0; 5];
        dls.allocate(&[0.0; 5], &w, &mut dq);
        let l2 = cfg.dls_lambda * cfg.dls_lambda;
        let g = &jm * jm.transpose() + DMatrix::identity(3, 3) * l2;
        let expect = jm.transpose() * g.lu().solve(&DVector::from_column_slice(&w)).unwrap();
        for i in 0..5 {
            assert!((dq[i] - expect[i]).abs() < 1e-13, "{dq:?} vs {expect}");
        }
    }
}
