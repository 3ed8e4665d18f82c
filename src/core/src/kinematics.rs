//! Kinematics of a planar serial arm of revolute joints in relative angles (paper §IV, Fig. 2).
//!
//! With absolute link angles θ_k = q_1 + … + q_k and e(θ) = (cos θ, sin θ), the end effector is
//! h(q) = Σ_k l_k e(θ_k). Write S_i = Σ_{k ≥ i} l_k e(θ_k), the end effector seen from joint i,
//! and ⊥ for the rotation by +π/2. Then
//!
//! * J(:, i) = S_i^⊥                                  (eq. 2 / 19)
//! * H_j(:, i) = ∂J(:, i)/∂q_j = −S_{max(i, j)}      (the Hessian slices of eq. 13)
//! * H(:, i) = H_i(:, i) = −S_i                       (eq. 14)
//! * ½ Σ_j Δq_j H'_j Δq = −Σ_{i < j} Δq_i Δq_j S_j    (eq. 15, H'_j = H_j with column j zeroed)
//!
//! so every quantity the allocators need is O(n) from the S_i, and nothing here allocates.

use nalgebra::{DMatrix, Vector2};

/// A planar serial arm: link lengths only (the kinematics needs nothing else).
#[derive(Clone, Debug, PartialEq)]
pub struct PlanarArm {
    lengths: Vec<f64>,
}

/// Per-configuration kinematic quantities, computed once per step into preallocated storage.
#[derive(Clone, Debug)]
pub struct KinematicsWorkspace {
    /// S_i for i = 1..n (columns), the end effector relative to joint i.
    pub s: DMatrix<f64>,
}

impl KinematicsWorkspace {
    pub fn new(n: usize) -> Self {
        Self {
            s: DMatrix::zeros(2, n),
        }
    }
}

/// The longest link an arm may have (m): a kilometre, far beyond any arm, and far below the
/// lengths whose sums and products overflow (a link of 1e308 m made y = inf − inf = NaN).
pub const MAX_LINK_LENGTH: f64 = 1e3;

impl PlanarArm {
    /// Builds an arm; `None` when fewer than one link or a length is not in
    /// (0, [`MAX_LINK_LENGTH`]].
    pub fn new(lengths: &[f64]) -> Option<Self> {
        if lengths.is_empty() || lengths.iter().any(|l| !(*l > 0.0 && *l <= MAX_LINK_LENGTH)) {
            return None;
        }
        Some(Self {
            lengths: lengths.to_vec(),
        })
    }

    /// The number of joints n.
    pub fn n(&self) -> usize {
        self.lengths.len()
    }

    pub fn lengths(&self) -> &[f64] {
        &self.lengths
    }

    /// The reach l_1 + … + l_n.
    pub fn reach(&self) -> f64 {
        self.lengths.iter().sum()
    }

    /// Fills `ws.s` with S_i(q) and returns h(q) = S_1.
    pub fn update(&self, q: &[f64], ws: &mut KinematicsWorkspace) -> Vector2<f64> {
        let n = self.n();
        assert_eq!(q.len(), n, "q has {} entries for {} joints", q.len(), n);
        // Absolute angles forward, suffix sums backward; the angles go through ws.s row 0 first.
        let mut theta = 0.0;
        for (i, qi) in q.iter().enumerate() {
            theta += qi;
            ws.s[(0, i)] = theta;
        }
        let mut acc = Vector2::zeros();
        for i in (0..n).rev() {
            let (s, c) = ws.s[(0, i)].sin_cos();
            acc.x += self.lengths[i] * c;
            acc.y += self.lengths[i] * s;
            ws.s[(0, i)] = acc.x;
            ws.s[(1, i)] = acc.y;
        }
        acc
    }

    /// h(q), the end-effector position.
    pub fn forward(&self, q: &[f64]) -> Vector2<f64> {
        let mut theta = 0.0;
        let mut y = Vector2::zeros();
        for (l, qi) in self.lengths.iter().zip(q) {
            theta += qi;
            y.x += l * theta.cos();
            y.y += l * theta.sin();
        }
        y
    }

    /// J(q) into `j` (2 × n) from a workspace filled by [`PlanarArm::update`].
    pub fn jacobian(ws: &KinematicsWorkspace, j: &mut DMatrix<f64>) {
        for i in 0..ws.s.ncols() {
            j[(0, i)] = -ws.s[(1, i)];
            j[(1, i)] = ws.s[(0, i)];
        }
    }

    /// H(q) of eq. (14) into `h` (2 × n).
    pub fn h_matrix(ws: &KinematicsWorkspace, h: &mut DMatrix<f64>) {
        for i in 0..ws.s.ncols() {
            h[(0, i)] = -ws.s[(0, i)];
            h[(1, i)] = -ws.s[(1, i)];
        }
    }

    /// H_j(q) = ∂J/∂q_j into `hj` (2 × n); `j` is zero-based.
    pub fn hessian_slice(ws: &KinematicsWorkspace, j: usize, hj: &mut DMatrix<f64>) {
        for i in 0..ws.s.ncols() {
            let m = i.max(j);
            hj[(0, i)] = -ws.s[(0, m)];
            hj[(1, i)] = -ws.s[(1, m)];
        }
    }

    /// The feed-forward ½ Σ_j Δq_j H'_j Δq of eqs. (15), (17) and (21), in O(n).
    pub fn feed_forward(ws: &KinematicsWorkspace, dq: &[f64]) -> Vector2<f64> {
        let mut prefix = 0.0; // Σ_{i < j} Δq_i
        let mut out = Vector2::zeros();
        for (j, dqj) in dq.iter().enumerate() {
            let c = prefix * dqj;
            out.x -= c * ws.s[(0, j)];
            out.y -= c * ws.s[(1, j)];
            prefix += dqj;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::rng::Rng;

    fn arm(n: usize, rng: &mut Rng) -> PlanarArm {
        let l: Vec<f64> = (0..n).map(|_| rng.uniform(0.2, 1.0)).collect();
        PlanarArm::new(&l).unwrap()
    }

    #[test]
    fn rejects_bad_lengths() {
        assert!(PlanarArm::new(&[]).is_none());
        assert!(PlanarArm::new(&[0.4, 0.0]).is_none());
        assert!(PlanarArm::new(&[0.4, f64::NAN]).is_none());
        assert!(PlanarArm::new(&[0.4, -1.0]).is_none());
    }

    #[test]
    fn folded_start_of_the_paper() {
        let a = PlanarArm::new(&[0.4, 0.4, 0.4]).unwrap();
        let mut ws = KinematicsWorkspace::new(3);
        let y = a.update(&[0.0, std::f64::consts::PI, std::f64::consts::PI], &mut ws);
        assert!((y - Vector2::new(0.4, 0.0)).norm() < 1e-15);
        let mut j = DMatrix::zeros(2, 3);
        PlanarArm::jacobian(&ws, &mut j);
        // Rank one: only the v_r direction can be produced to first order.
        let expect = DMatrix::from_row_slice(2, 3, &[0.0, 0.0, 0.0, 0.4, 0.0, 0.4]);
        assert!((j - expect).abs().max() < 1e-15);
    }

    /// J, H_j, H and the feed-forward term against central finite differences of h and J.
    #[test]
    fn derivatives_match_finite_differences() {
        let mut rng = Rng::new(7, 0);
        for n in 2..=7 {
            for _ in 0..20 {
                let a = arm(n, &mut rng);
                let q: Vec<f64> = (0..n).map(|_| rng.uniform(-4.0, 4.0)).collect();
                let mut ws = KinematicsWorkspace::new(n);
                let y = a.update(&q, &mut ws);
                assert!((y - a.forward(&q)).norm() < 1e-12);
                let mut j = DMatrix::zeros(2, n);
                PlanarArm::jacobian(&ws, &mut j);
                let eps = 1e-6;
                let jac_at = |q: &[f64]| {
                    let mut w = KinematicsWorkspace::new(n);
                    a.update(q, &mut w);
                    let mut jj = DMatrix::zeros(2, n);
                    PlanarArm::jacobian(&w, &mut jj);
                    jj
                };
                for k in 0..n {
                    let mut qp = q.clone();
                    let mut qm = q.clone();
                    qp[k] += eps;
                    qm[k] -= eps;
                    let fd = (a.forward(&qp) - a.forward(&qm)) / (2.0 * eps);
                    assert!((fd - j.column(k)).norm() < 1e-8, "J column {k}, n = {n}");
                    let fd_j = (jac_at(&qp) - jac_at(&qm)) / (2.0 * eps);
                    let mut hk = DMatrix::zeros(2, n);
                    PlanarArm::hessian_slice(&ws, k, &mut hk);
                    assert!((fd_j - &hk).abs().max() < 1e-8, "H_{k}, n = {n}");
                }
                // H(:, i) = H_i(:, i), and the second-order Taylor model of eq. (15).
                let mut h = DMatrix::zeros(2, n);
                PlanarArm::h_matrix(&ws, &mut h);
                let dq: Vec<f64> = (0..n).map(|_| rng.uniform(-1e-3, 1e-3)).collect();
                let mut qn = q.clone();
                for (a, b) in qn.iter_mut().zip(&dq) {
                    *a += b;
                }
                let dy = a.forward(&qn) - y;
                let dqv = nalgebra::DVector::from_column_slice(&dq);
                let d2q = dqv.map(|x| x * x);
                let model = &j * &dqv + 0.5 * &h * &d2q;
                let ff = PlanarArm::feed_forward(&ws, &dq);
                let resid = dy - Vector2::new(model[0], model[1]) - ff;
                // Third-order remainder: |Δq|³ · reach.
                assert!(
                    resid.norm() < 1e-8,
                    "Taylor residual {} at n = {n}",
                    resid.norm()
                );
                // The first-order model alone is worse by the order of |Δq|².
                let first = dy - Vector2::new((&j * &dqv)[0], (&j * &dqv)[1]);
                assert!(first.norm() > 10.0 * resid.norm());
            }
        }
    }

    /// The feed-forward against its definition with explicit H'_j matrices.
    #[test]
    fn feed_forward_matches_definition() {
        let mut rng = Rng::new(11, 0);
        for n in 2..=7 {
            let a = arm(n, &mut rng);
            let q: Vec<f64> = (0..n).map(|_| rng.uniform(-4.0, 4.0)).collect();
            let dq: Vec<f64> = (0..n).map(|_| rng.uniform(-0.1, 0.1)).collect();
            let mut ws = KinematicsWorkspace::new(n);
            a.update(&q, &mut ws);
            let dqv = nalgebra::DVector::from_column_slice(&dq);
            let mut sum = nalgebra::DVector::zeros(2);
            let mut hj = DMatrix::zeros(2, n);
            for j in 0..n {
                PlanarArm::hessian_slice(&ws, j, &mut hj);
                hj.column_mut(j).fill(0.0);
                sum += dq[j] * &hj * &dqv;
            }
            let ff = PlanarArm::feed_forward(&ws, &dq);
            assert!((ff - Vector2::new(0.5 * sum[0], 0.5 * sum[1])).norm() < 1e-14);
        }
    }
}
