//! The classical baselines the paper compares itself with (§I) for a task of any dimension m
//! and any n, driven by a [`TaskKinematics`]: the one implementation of each, which the planar
//! arm's allocators ([`super::build`], module `baselines`) and the chains' both use.
//!
//! * `pinv`: Δq = Jᵀ (J Jᵀ)⁺ w, eigenvalues of J Jᵀ below (`SINGULAR_RTOL` σ_max)² dropped (the
//!   planar rule): at an exactly singular J a task error along the lost direction gives Δq = 0,
//!   the arm is stuck there, as the paper says of the pseudo-inverse.
//! * `transpose`: Δq = α Jᵀ w with Buss's α = ⟨w, J Jᵀ w⟩ / |J Jᵀ w|² (Sciavicco & Siciliano's
//!   transpose method, [4], with the step that minimises |w − α J Jᵀ w|).
//! * `dls`: Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ w, eq. (6) with W = λ² I, λ = `dls_lambda` (the chains'
//!   closed loops use [`super::TaskDls`], a Cholesky solve, for it).
//! * `dls-adaptive`: Δq = Jᵀ (J Jᵀ + λ² I)⁺ w with Maciejewski & Klein's λ² of the smallest
//!   singular value σ_min of J; J has min(m, n) singular values, σ_min is the smallest of them
//!   (for m ≤ n the smallest eigenvalue of J Jᵀ, for m > n the n-th largest).
//! * `nullspace-gradient`: Δq = J⁺ w + (I − J⁺ J) g ∇_q μ(q) (eq. 7), μ = σ_1² ⋯ σ_r² the
//!   product of the r = min(m, n) squared singular values of J: det(J Jᵀ) when m ≤ n, as the
//!   planar method (the square of Yoshikawa's manipulability, differentiable at singularities),
//!   det(Jᵀ J) when m > n (where det(J Jᵀ) is identically 0). The gradient is by the planar
//!   method's central differences (2n kinematic updates).
//!
//! For m = 2 (n ≥ 2) every method runs the closed forms of [`super::linalg2`] on the task's J
//! (the planar arm's runs through its FMU are checked against the run before the planar and the
//! general code were one, bit for bit: tests/python/test_reference.py); otherwise J's singular values come from one-sided Jacobi
//! ([`super::linalgm::Svd`], accurate for the small ones that decide the rule above). Every Δq is then
//! scaled to |Δq_i| ≤ q̇_sat,i Ts (per joint, which is the uniform clamp for equal bounds). The baselines keep no state between samples.
//! No joint limits (peers for the tables, not the product). Nothing in
//! [`TaskBaseline::allocate`] allocates.

use super::baselines::{adaptive_damping, det2, gain_gradient};
use super::linalg2::project_null;
use super::linalg2::{gram2, mul2, mul2_t, pinv_gram2, sym2_eigen};
use super::linalgm::Svd;
use super::task::clamp_step_per_joint;
use super::{AllocConfig, ConfigError, Method, TaskKinematics};
use nalgebra::{DMatrix, Matrix2, Vector2};

/// What a task baseline holds besides its workspaces: the kinematics, the configuration and the
/// per-joint rate bounds q̇_sat,i, checked once ([`TaskBaseline`], [`super::TaskDls`]).
pub struct TaskParts<K: TaskKinematics> {
    pub(super) kin: K,
    pub(super) cfg: AllocConfig,
    pub(super) qd_sat: Vec<f64>,
}

impl<K: TaskKinematics> TaskParts<K> {
    /// `qd_sat` per joint (`None`: `cfg.qd_sat` on every joint); `cfg` validated, n, m ≥ 1.
    pub(super) fn new(
        kin: K,
        cfg: AllocConfig,
        qd_sat: Option<Vec<f64>>,
    ) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let (n, m) = (kin.n(), kin.m());
        if n == 0 || m == 0 {
            return Err(ConfigError(format!(
                "a task needs n, m ≥ 1, got n = {n}, m = {m}"
            )));
        }
        let qd_sat = qd_sat.unwrap_or_else(|| vec![cfg.qd_sat; n]);
        if qd_sat.len() != n || qd_sat.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
            return Err(ConfigError(format!(
                "qd_sat needs {n} finite values > 0, got {qd_sat:?}"
            )));
        }
        Ok(Self { kin, cfg, qd_sat })
    }

    pub fn kinematics(&self) -> &K {
        &self.kin
    }

    /// The kinematics, e.g. to set the reference of a pose task before an allocation.
    pub fn kinematics_mut(&mut self) -> &mut K {
        &mut self.kin
    }

    pub fn config(&self) -> &AllocConfig {
        &self.cfg
    }

    pub fn qd_sat(&self) -> &[f64] {
        &self.qd_sat
    }
}

/// One of the baselines `pinv`, `transpose`, `dls-adaptive`, `nullspace-gradient` on a task;
/// see the module documentation (the fixed DLS is [`super::TaskDls`]).
pub struct TaskBaseline<K: TaskKinematics> {
    parts: TaskParts<K>,
    method: Method,
    j: DMatrix<f64>,
    h: DMatrix<f64>,
    svd: Svd,
    /// The perturbed q and the gradient term (n), for the gradient method.
    qs: Vec<f64>,
    xv: Vec<f64>,
}

impl<K: TaskKinematics> TaskBaseline<K> {
    /// `method` on `kin` with `cfg`; `qd_sat` per joint (`None`: `cfg.qd_sat` on every joint).
    /// The EKFs and the fixed DLS are refused (they are [`super::TaskEkf`], [`super::TaskDls`]).
    pub fn new(
        kin: K,
        cfg: AllocConfig,
        method: Method,
        qd_sat: Option<Vec<f64>>,
    ) -> Result<Self, ConfigError> {
        if !Self::handles(method) {
            return Err(ConfigError(format!(
                "{} is not a baseline of TaskBaseline",
                method.name()
            )));
        }
        let (n, m) = (kin.n(), kin.m());
        Ok(Self {
            parts: TaskParts::new(kin, cfg, qd_sat)?,
            method,
            j: DMatrix::zeros(m, n),
            h: DMatrix::zeros(m, n),
            svd: Svd::new(m, n),
            qs: vec![0.0; n],
            xv: vec![0.0; n],
        })
    }

    /// Whether `method` is one of this type's.
    pub fn handles(method: Method) -> bool {
        matches!(
            method,
            Method::PseudoInverse
                | Method::JacobianTranspose
                | Method::DlsFixed
                | Method::DlsAdaptive
                | Method::NullSpaceGradient
        )
    }

    pub fn method(&self) -> Method {
        self.method
    }

    /// The kinematics, the configuration and the rate bounds.
    pub fn parts(&self) -> &TaskParts<K> {
        &self.parts
    }

    pub fn parts_mut(&mut self) -> &mut TaskParts<K> {
        &mut self.parts
    }

    /// The planar closed forms apply: two task rows and at least two joints.
    fn planar(&self) -> bool {
        self.j.nrows() == 2 && self.j.ncols() >= 2
    }

    /// Δq (n entries) for the measured `q` and the saturated task increment `w` (m entries).
    /// |Δq_i| ≤ q̇_sat,i Ts; finite for finite inputs. Allocates nothing.
    pub fn allocate(&mut self, q: &[f64], w: &[f64], dq: &mut [f64]) {
        let (m, n) = self.j.shape();
        assert_eq!(q.len(), n, "q has {} entries for {n} joints", q.len());
        assert_eq!(w.len(), m, "w has {} entries for m = {m}", w.len());
        if self.method == Method::NullSpaceGradient {
            self.gradient(q);
        }
        self.parts.kin.update(q, &mut self.j, &mut self.h);
        match self.method {
            Method::PseudoInverse => self.damped(w, 0.0, dq),
            Method::JacobianTranspose => self.transpose(w, dq),
            Method::DlsFixed => {
                let lambda = self.parts.cfg.dls_lambda;
                self.damped(w, lambda * lambda, dq);
            }
            Method::DlsAdaptive => {
                let sigma_min = self.sigma_min();
                let lambda2 = adaptive_damping(&self.parts.cfg, sigma_min);
                self.damped(w, lambda2, dq);
            }
            Method::NullSpaceGradient => {
                self.damped(w, 0.0, dq);
                if self.planar() {
                    project_null(&self.j, &mut self.xv);
                } else {
                    self.svd.project_null(&mut self.xv);
                }
                for (d, x) in dq.iter_mut().zip(&self.xv) {
                    *d += x;
                }
            }
            _ => unreachable!("refused in new"),
        }
        let p = &self.parts;
        clamp_step_per_joint(dq, &p.qd_sat, p.cfg.ts);
    }

    /// Δq = Jᵀ (J Jᵀ + λ² I)⁺ w (λ² = 0: the pseudo-inverse, as the planar code computes it).
    fn damped(&mut self, w: &[f64], lambda2: f64, dq: &mut [f64]) {
        if self.planar() {
            let g = gram2(&self.j);
            // The DLS damps G (the adaptive one also by λ² = 0), the others do not.
            let g = if matches!(self.method, Method::DlsFixed | Method::DlsAdaptive) {
                g + Matrix2::identity() * lambda2
            } else {
                g
            };
            let (gi, _) = pinv_gram2(&g);
            mul2_t(&self.j, &(gi * Vector2::new(w[0], w[1])), dq);
            return;
        }
        // The DLS factored J for σ_min already.
        if self.method != Method::DlsAdaptive {
            self.svd.factor(&self.j);
        }
        self.svd.solve(w, lambda2, dq);
    }

    /// Δq = α Jᵀ w, α = ⟨w, J Jᵀ w⟩ / |J Jᵀ w|² (0 when J Jᵀ w = 0).
    fn transpose(&mut self, w: &[f64], dq: &mut [f64]) {
        let alpha = if self.planar() {
            let w2 = Vector2::new(w[0], w[1]);
            mul2_t(&self.j, &w2, dq);
            let jjtw = mul2(&self.j, dq);
            let den = jjtw.norm_squared();
            if den > 0.0 { w2.dot(&jjtw) / den } else { 0.0 }
        } else {
            let (m, n) = self.j.shape();
            for (c, d) in dq.iter_mut().enumerate() {
                let mut s = 0.0;
                for r in 0..m {
                    s += self.j[(r, c)] * w[r];
                }
                *d = s;
            }
            // ⟨w, J Jᵀ w⟩ and |J Jᵀ w|², row by row of J Jᵀ w.
            let (mut num, mut den) = (0.0, 0.0);
            for r in 0..m {
                let mut s = 0.0;
                for c in 0..n {
                    s += self.j[(r, c)] * dq[c];
                }
                num += w[r] * s;
                den += s * s;
            }
            if den > 0.0 { num / den } else { 0.0 }
        };
        dq.iter_mut().for_each(|x| *x *= alpha);
    }

    /// σ_min of J at the last update (the smallest of its min(m, n) singular values).
    fn sigma_min(&mut self) -> f64 {
        if self.planar() {
            let (_, l_min, _) = sym2_eigen(&gram2(&self.j));
            return l_min.max(0.0).sqrt();
        }
        let (m, n) = self.j.shape();
        self.svd.factor(&self.j);
        self.svd.sorted()[m.min(n) - 1]
    }

    /// xv = g ∇_q μ(q) by central differences (the planar method's), μ of the module
    /// documentation; leaves the kinematics at a perturbed q (the caller updates at q).
    fn gradient(&mut self, q: &[f64]) {
        let gain = self.parts.cfg.gradient_gain;
        let (kin, j, h, svd) = (&mut self.parts.kin, &mut self.j, &mut self.h, &mut self.svd);
        let planar = j.nrows() == 2 && j.ncols() >= 2;
        gain_gradient(q, &mut self.qs, &mut self.xv, gain, |qs| {
            kin.update(qs, j, h);
            if planar {
                return det2(&gram2(j));
            }
            let (m, n) = j.shape();
            svd.factor(j);
            svd.sorted()[..m.min(n)].iter().map(|s| s * s).product()
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::alloc::PlanarTask;
    use crate::kinematics::PlanarArm;
    use crate::rng::Rng;
    use nalgebra::DVector;

    /// The planar arm with a third task row, the absolute angle of the tip (J row 1 … 1):
    /// an m = 3 task whose J depends on q.
    struct WithAngle(PlanarTask);

    impl TaskKinematics for WithAngle {
        fn n(&self) -> usize {
            self.0.n()
        }
        fn m(&self) -> usize {
            3
        }
        fn update(&mut self, q: &[f64], j: &mut DMatrix<f64>, h: &mut DMatrix<f64>) {
            let n = q.len();
            let (mut j2, mut h2) = (DMatrix::zeros(2, n), DMatrix::zeros(2, n));
            self.0.update(q, &mut j2, &mut h2);
            for c in 0..n {
                j[(0, c)] = j2[(0, c)];
                j[(1, c)] = j2[(1, c)];
                j[(2, c)] = 1.0;
            }
            h.fill(0.0);
        }
        fn feed_forward(&self, _: &[f64], out: &mut [f64]) {
            out.fill(0.0);
        }
    }

    /// A fixed J (m × n), whatever q.
    struct Fixed(DMatrix<f64>);

    impl TaskKinematics for Fixed {
        fn n(&self) -> usize {
            self.0.ncols()
        }
        fn m(&self) -> usize {
            self.0.nrows()
        }
        fn update(&mut self, _: &[f64], j: &mut DMatrix<f64>, h: &mut DMatrix<f64>) {
            j.copy_from(&self.0);
            h.fill(0.0);
        }
        fn feed_forward(&self, _: &[f64], out: &mut [f64]) {
            out.fill(0.0);
        }
    }

    fn unclamped() -> AllocConfig {
        AllocConfig {
            qd_sat: 1e9,
            ..Default::default()
        }
    }

    fn close(a: &[f64], b: &DVector<f64>, tol: f64, what: &str) {
        let scale = b.amax().max(1e-300);
        for i in 0..a.len() {
            assert!((a[i] - b[i]).abs() <= tol * scale, "{what}: {a:?} vs {b}");
        }
    }

    /// The m-row forms against dense references (nalgebra's SVD and LU): m = 3, 6 and m > n,
    /// full rank and with a lost direction, and m = 2 with one joint.
    #[test]
    fn m_row_forms_match_dense_references() {
        let mut rng = Rng::new(29, 0);
        let cfg = unclamped();
        for (m, n, deficient) in [
            (3, 5, false),
            (3, 5, true),
            (6, 7, false),
            (6, 7, true),
            (6, 3, false),
            (2, 1, false),
        ] {
            let mut jm = DMatrix::from_fn(m, n, |_, _| rng.uniform(-0.5, 0.5));
            if deficient {
                let r0 = jm.row(0).into_owned();
                jm.row_mut(m - 1).copy_from(&(r0 * 2.0));
            }
            let w = DVector::from_fn(m, |_, _| rng.uniform(-0.01, 0.01));
            let svd = jm.clone().svd(true, true);
            let s_max = svd.singular_values.max();
            let pinv = jm.clone().pseudo_inverse(1e-9 * s_max).unwrap();
            let mut dq = vec![0.0; n];
            let what = format!("m = {m}, n = {n}, deficient {deficient}");
            // pinv
            let mut b =
                TaskBaseline::new(Fixed(jm.clone()), cfg, Method::PseudoInverse, None).unwrap();
            b.allocate(&vec![0.0; n], w.as_slice(), &mut dq);
            close(&dq, &(&pinv * &w), 1e-10, &format!("pinv {what}"));
            // transpose
            let mut b =
                TaskBaseline::new(Fixed(jm.clone()), cfg, Method::JacobianTranspose, None).unwrap();
            b.allocate(&vec![0.0; n], w.as_slice(), &mut dq);
            let jtw = jm.transpose() * &w;
            let jjtw = &jm * &jtw;
            close(
                &dq,
                &(jtw * (w.dot(&jjtw) / jjtw.norm_squared())),
                1e-12,
                &format!("transpose {what}"),
            );
            // dls-adaptive, with ε above σ_min so that it damps.
            let mut c = cfg;
            c.dls_sigma_eps = 2.0 * s_max;
            let sigma_min = svd.singular_values.min(); // min(m, n) values
            let l2 = adaptive_damping(&c, sigma_min);
            assert!(l2 > 0.0);
            let mut b = TaskBaseline::new(Fixed(jm.clone()), c, Method::DlsAdaptive, None).unwrap();
            b.allocate(&vec![0.0; n], w.as_slice(), &mut dq);
            let g = &jm * jm.transpose() + DMatrix::identity(m, m) * l2;
            let expect = jm.transpose() * g.lu().solve(&w).unwrap();
            close(&dq, &expect, 1e-10, &format!("dls-adaptive {what}"));
            // dls (fixed λ), by the same SVD solve.
            let l2 = cfg.dls_lambda * cfg.dls_lambda;
            let mut b = TaskBaseline::new(Fixed(jm.clone()), cfg, Method::DlsFixed, None).unwrap();
            b.allocate(&vec![0.0; n], w.as_slice(), &mut dq);
            let g = &jm * jm.transpose() + DMatrix::identity(m, m) * l2;
            let expect = jm.transpose() * g.lu().solve(&w).unwrap();
            close(&dq, &expect, 1e-10, &format!("dls {what}"));
        }
    }

    /// The gradient method with m = 3 (n = 5) against a dense reference (μ = det(J Jᵀ) by LU,
    /// the same central differences, the projection by the SVD pseudo-inverse); its extra term
    /// lies in the null space of J and raises μ.
    #[test]
    fn m_row_gradient_matches_a_dense_reference_and_raises_manipulability() {
        let n = 5;
        let arm = PlanarArm::new(&[0.4; 5]).unwrap();
        let cfg = unclamped();
        let q = [0.2, 1.9, 0.4, -0.7, 0.3];
        let w = [0.001, -0.0005, 0.0002];
        let mut b = TaskBaseline::new(
            WithAngle(PlanarTask::new(arm.clone())),
            cfg,
            Method::NullSpaceGradient,
            None,
        )
        .unwrap();
        let mut dq = vec![0.0; n];
        b.allocate(&q, &w, &mut dq);
        let mut kin = WithAngle(PlanarTask::new(arm));
        let mut jac = |q: &[f64]| {
            let (mut j, mut h) = (DMatrix::zeros(3, n), DMatrix::zeros(3, n));
            kin.update(q, &mut j, &mut h);
            j
        };
        let mu = |j: &DMatrix<f64>| (j * j.transpose()).determinant();
        let eps = 1e-6;
        let mut grad = DVector::zeros(n);
        for i in 0..n {
            let (mut up, mut down) = (q.to_vec(), q.to_vec());
            up[i] += eps;
            down[i] -= eps;
            grad[i] = cfg.gradient_gain * (mu(&jac(&up)) - mu(&jac(&down))) / (2.0 * eps);
        }
        let j = jac(&q);
        let pinv = j.clone().pseudo_inverse(1e-12).unwrap();
        let wv = DVector::from_column_slice(&w);
        let null = &grad - &pinv * (&j * &grad);
        let expect = &pinv * &wv + &null;
        close(&dq, &expect, 1e-8, "gradient");
        let extra = DVector::from_column_slice(&dq) - &pinv * &wv;
        assert!(extra.amax() > 1e-9, "no gradient motion");
        assert!((&j * &extra).amax() < 1e-12 * extra.amax());
        let moved: Vec<f64> = q.iter().zip(extra.iter()).map(|(a, b)| a + b).collect();
        assert!(mu(&jac(&moved)) > mu(&j));
    }

    /// At the folded singularity of the planar arm an m = 3 task (the tip angle as third row)
    /// has lost the x direction; a task error along it gives the pseudo-inverse nothing to do,
    /// by the m-row rule as by the planar one: the arm is stuck.
    #[test]
    fn m_row_pinv_is_stuck_at_an_exact_singularity() {
        let pi = std::f64::consts::PI;
        let arm = PlanarArm::new(&[0.4; 3]).unwrap();
        let mut b = TaskBaseline::new(
            WithAngle(PlanarTask::new(arm)),
            AllocConfig::default(),
            Method::PseudoInverse,
            None,
        )
        .unwrap();
        let mut dq = [1.0; 3];
        b.allocate(&[0.0, pi, pi], &[-0.0075, 0.0, 0.0], &mut dq);
        assert!(dq.iter().all(|x| x.abs() < 1e-12), "{dq:?}");
        // Off the lost direction it moves.
        b.allocate(&[0.0, pi, pi], &[0.0, 0.0075, 0.0], &mut dq);
        assert!(dq.iter().any(|x| x.abs() > 1e-4), "{dq:?}");
    }

    #[test]
    fn the_ekfs_are_not_baselines() {
        let arm = PlanarArm::new(&[0.4; 3]).unwrap();
        for m in [Method::Ekf2, Method::Ekf1] {
            let e = TaskBaseline::new(
                PlanarTask::new(arm.clone()),
                AllocConfig::default(),
                m,
                None,
            )
            .err()
            .unwrap();
            assert!(e.0.contains(m.name()), "{e}");
        }
    }
}
