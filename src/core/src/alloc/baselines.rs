//! The classical allocators the paper compares itself with (§I), on the planar arm, behind the
//! same trait as the EKF.
//!
//! There is one implementation of each, [`TaskBaseline`] (any task dimension m, module
//! `task_baselines`); on the planar arm (m = 2) it handles J Jᵀ, 2 × 2, in closed form by
//! [`super::linalg2`]. This module puts its planar instance behind [`Allocator`] and holds the
//! pieces both forms of a method share. Each result is clamped to |Δq_i| ≤ q̇_sat Ts like the
//! EKF's. The paper's runs through the FMU are checked against the run before this code was
//! shared, bit for bit (tests/python/test_reference.py).

use super::task::PlanarTask;
use super::{AllocConfig, Allocator, ConfigError, Method, TaskBaseline};
use crate::kinematics::PlanarArm;
use nalgebra::{Matrix2, Vector2};

/// The baseline `method` (not an EKF) for the planar `arm`.
pub fn planar(
    method: Method,
    arm: &PlanarArm,
    cfg: &AllocConfig,
) -> Result<TaskBaseline<PlanarTask>, ConfigError> {
    TaskBaseline::new(PlanarTask::new(arm.clone()), *cfg, method, None)
}

impl Allocator for TaskBaseline<PlanarTask> {
    fn method(&self) -> Method {
        TaskBaseline::method(self)
    }
    fn n(&self) -> usize {
        self.parts().kinematics().arm().n()
    }
    fn allocate(&mut self, q: &[f64], w: &Vector2<f64>, dq: &mut [f64]) {
        TaskBaseline::allocate(self, q, &[w.x, w.y], dq)
    }
    fn reset(&mut self) {}
}

/// Maciejewski & Klein's damping for the smallest singular value `sigma_min`:
/// λ² = (1 − (σ_min/ε)²) λ_max² when σ_min < ε, else 0 (ε = `dls_sigma_eps`,
/// λ_max = `dls_lambda_max`).
pub(super) fn adaptive_damping(cfg: &AllocConfig, sigma_min: f64) -> f64 {
    let eps = cfg.dls_sigma_eps;
    if sigma_min < eps {
        (1.0 - (sigma_min / eps).powi(2)) * cfg.dls_lambda_max.powi(2)
    } else {
        0.0
    }
}

/// The determinant of a 2 × 2 matrix.
pub(super) fn det2(g: &Matrix2<f64>) -> f64 {
    g[(0, 0)] * g[(1, 1)] - g[(0, 1)] * g[(1, 0)]
}

/// xv = gain ∇f(q) by central differences of step 1e-6 (2n evaluations of `f`), with `qs` (n)
/// as the perturbed configuration.
pub(super) fn gain_gradient(
    q: &[f64],
    qs: &mut [f64],
    xv: &mut [f64],
    gain: f64,
    mut f: impl FnMut(&[f64]) -> f64,
) {
    let eps = 1e-6;
    qs.copy_from_slice(q);
    for i in 0..q.len() {
        qs[i] = q[i] + eps;
        let up = f(qs);
        qs[i] = q[i] - eps;
        let down = f(qs);
        qs[i] = q[i];
        xv[i] = gain * (up - down) / (2.0 * eps);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::alloc::linalg2::{gram2, mul2, project_null, sym2_eigen};
    use crate::kinematics::KinematicsWorkspace;
    use nalgebra::DMatrix;

    fn arm() -> PlanarArm {
        PlanarArm::new(&[0.4, 0.4, 0.4]).unwrap()
    }

    fn j_at(q: &[f64]) -> DMatrix<f64> {
        let mut kin = KinematicsWorkspace::new(3);
        arm().update(q, &mut kin);
        let mut j = DMatrix::zeros(2, 3);
        PlanarArm::jacobian(&kin, &mut j);
        j
    }

    fn make(method: Method, cfg: AllocConfig) -> Box<dyn Allocator> {
        Box::new(planar(method, &arm(), &cfg).unwrap())
    }

    /// The Δq of a fresh `method` with `cfg` at [`REGULAR`] for [`W`].
    fn regular_step(method: Method, cfg: AllocConfig) -> [f64; 3] {
        let mut dq = [0.0; 3];
        make(method, cfg).allocate(&REGULAR, &W, &mut dq);
        dq
    }

    /// det(J Jᵀ) at `q` (the square of Yoshikawa's manipulability).
    fn manipulability2(q: &[f64]) -> f64 {
        det2(&gram2(&j_at(q)))
    }

    const REGULAR: [f64; 3] = [0.3, 1.1, -0.7];
    const W: Vector2<f64> = Vector2::new(0.002, -0.003);

    #[test]
    fn pseudo_inverse_solves_the_task_with_least_norm() {
        let dq = regular_step(Method::PseudoInverse, AllocConfig::default());
        let j = j_at(&REGULAR);
        assert!((mul2(&j, &dq) - W).norm() < 1e-15);
        // Least norm: Δq has no component in the null space of J.
        let mut null = dq;
        project_null(&j, &mut null);
        assert!(null.iter().all(|x| x.abs() < 1e-15), "{null:?}");
    }

    #[test]
    fn pseudo_inverse_gives_nothing_at_the_folded_singularity() {
        let mut a = make(Method::PseudoInverse, AllocConfig::default());
        let mut dq = [1.0; 3];
        let pi = std::f64::consts::PI;
        a.allocate(&[0.0, pi, pi], &Vector2::new(-0.0075, 0.0), &mut dq);
        assert!(dq.iter().all(|x| x.abs() < 1e-12), "{dq:?}");
    }

    #[test]
    fn dls_tends_to_pinv_and_is_shorter() {
        let mut cfg = AllocConfig::default();
        let pinv = regular_step(Method::PseudoInverse, cfg);
        let norm = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>().sqrt();
        for lambda in [0.3, 0.05, 1e-4] {
            cfg.dls_lambda = lambda;
            let dq = regular_step(Method::DlsFixed, cfg);
            assert!(norm(&dq) <= norm(&pinv) * (1.0 + 1e-12));
            if lambda == 1e-4 {
                for (a, b) in dq.iter().zip(&pinv) {
                    assert!((a - b).abs() < 1e-6 * norm(&pinv), "{dq:?} vs {pinv:?}");
                }
            }
        }
    }

    #[test]
    fn adaptive_damping_only_near_singularity() {
        let cfg = AllocConfig::default();
        let sigma_min = |q: &[f64]| sym2_eigen(&gram2(&j_at(q))).1.max(0.0).sqrt();
        assert_eq!(adaptive_damping(&cfg, sigma_min(&REGULAR)), 0.0);
        let pi = std::f64::consts::PI;
        let lm = cfg.dls_lambda_max;
        let folded = adaptive_damping(&cfg, sigma_min(&[0.0, pi, pi]));
        assert!((folded - lm * lm).abs() < 1e-12);
    }

    #[test]
    fn transpose_step_is_the_best_along_j_jt_w() {
        let dq = regular_step(Method::JacobianTranspose, AllocConfig::default());
        let j = j_at(&REGULAR);
        let best = (W - mul2(&j, &dq)).norm();
        for s in [0.9, 1.1] {
            let scaled: Vec<f64> = dq.iter().map(|x| x * s).collect();
            assert!((W - mul2(&j, &scaled)).norm() > best);
        }
        // And it moves towards w.
        assert!(mul2(&j, &dq).dot(&W) > 0.0);
    }

    #[test]
    fn gradient_term_lives_in_the_null_space_and_raises_manipulability() {
        let cfg = AllocConfig::default();
        let mut g = make(Method::NullSpaceGradient, cfg);
        let mut p = make(Method::PseudoInverse, cfg);
        let (mut dq, mut pinv) = ([0.0; 3], [0.0; 3]);
        let q = [0.2, 2.6, 0.4]; // a poorly conditioned but regular configuration
        let w = W * 0.1;
        g.allocate(&q, &w, &mut dq);
        p.allocate(&q, &w, &mut pinv);
        let extra: Vec<f64> = dq.iter().zip(&pinv).map(|(a, b)| a - b).collect();
        let j = j_at(&q);
        let size = extra.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(size > 1e-9, "no gradient motion: {extra:?}");
        assert!(
            dq.iter().all(|x| x.abs() < cfg.qd_sat * cfg.ts),
            "clipped: {dq:?}"
        );
        assert!(
            mul2(&j, &extra).norm() < 1e-12 * size,
            "{:e}",
            mul2(&j, &extra).norm()
        );
        let m0 = manipulability2(&q);
        let moved: Vec<f64> = q.iter().zip(&extra).map(|(a, b)| a + b).collect();
        assert!(manipulability2(&moved) > m0);
    }
}
