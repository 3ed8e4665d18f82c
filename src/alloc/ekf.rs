//! The paper's allocator: an Extended Kalman Filter whose state is the allocation itself.
//!
//! Second order (§III–IV, the default): v = (v1, v2, v3) = (Δq, Δ²q, Δy), dimension 2n + 2.
//! * Prediction, eq. (20): v1 ← f1 v1, v2 ← f2 v2, v3 ← f3 v3 + (1 − f3) w, with the paper's
//!   (f1, f2, f3) = (2/3, 4/9, 1/2), so F is diagonal and P ← F P F + Q costs O(dim²).
//! * Measurements, eq. (21), each row processed as a scalar (R is diagonal, so the sequential
//!   update equals the batch one with no matrix inverse):
//!   - m1 (2 rows): ½ Σ_j Δq_j H'_j Δq = −J v1 − ½ H v2 + v3, the second-order Taylor model (17)
//!     with its feed-forward from the previously allocated Δq;
//!   - m2 (n rows): 0 = −v1² + v2, the internal relation Δ²q = Δq² (linearised at the prior);
//!   - m3 (n rows): k = v1, the saturation / null-space term of eqs. (22)–(23).
//!
//! First order (§II): v = (Δq, Δy), m1 is 0 = −J v1 + v3 and there is no m2.

use super::linalg2::project_null;
use super::{AllocConfig, Allocator, ConfigError, Method, NullSpaceMode, clamp_step};
use crate::kinematics::{KinematicsWorkspace, PlanarArm};
use nalgebra::{DMatrix, DVector, Vector2};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EkfOrder {
    First,
    Second,
}

/// The EKF allocator; see the module documentation.
pub struct Ekf {
    arm: PlanarArm,
    cfg: AllocConfig,
    order: EkfOrder,
    n: usize,
    /// Offsets of the Δ²q block (second order only) and of the Δy block.
    i2: usize,
    i3: usize,
    /// Estimate (posterior after `allocate`), prior, covariance.
    v: DVector<f64>,
    v_prior: DVector<f64>,
    p: DMatrix<f64>,
    /// The Δq allocated at the previous sample, for the feed-forward term.
    last_dq: Vec<f64>,
    /// Diagonals of F and Q over the whole state.
    f: DVector<f64>,
    qn: DVector<f64>,
    // Workspaces, sized once.
    kin: KinematicsWorkspace,
    j: DMatrix<f64>,
    h: DMatrix<f64>,
    m: DMatrix<f64>,
    kvec: Vec<f64>,
    k: Vec<f64>,
    pc: DVector<f64>,
    row_idx: Vec<usize>,
    row_coef: Vec<f64>,
}

impl Ekf {
    pub fn new(arm: PlanarArm, cfg: AllocConfig, order: EkfOrder) -> Self {
        let n = arm.n();
        let (i2, i3) = match order {
            EkfOrder::Second => (n, 2 * n),
            EkfOrder::First => (n, n),
        };
        let dim = i3 + 2;
        let block = |i: usize| {
            if i < n {
                0
            } else if i < i3 {
                1
            } else {
                2
            }
        };
        let f = DVector::from_fn(dim, |i, _| cfg.ekf.f[block(i)]);
        let qn = DVector::from_fn(dim, |i, _| cfg.ekf.q[block(i)]);
        let mut e = Self {
            arm,
            cfg,
            order,
            n,
            i2,
            i3,
            v: DVector::zeros(dim),
            v_prior: DVector::zeros(dim),
            p: DMatrix::zeros(dim, dim),
            last_dq: vec![0.0; n],
            f,
            qn,
            kin: KinematicsWorkspace::new(n),
            j: DMatrix::zeros(2, n),
            h: DMatrix::zeros(2, n),
            m: DMatrix::zeros(2, 2 * n),
            kvec: vec![0.0; 2 * n],
            k: vec![0.0; n],
            pc: DVector::zeros(dim),
            row_idx: Vec::with_capacity(dim),
            row_coef: Vec::with_capacity(dim),
        };
        e.reset();
        e
    }

    /// The state dimension (2n + 2, or n + 2 for the first order).
    pub fn dim(&self) -> usize {
        self.v.len()
    }

    /// The current estimate v and covariance P.
    pub fn estimate(&self) -> (&DVector<f64>, &DMatrix<f64>) {
        (&self.v, &self.p)
    }

    /// The last null-space / saturation measurement k of eq. (22).
    pub fn last_k(&self) -> &[f64] {
        &self.k
    }

    /// k of eqs. (22)–(23) for the current J, H and w, into `self.k`.
    fn compute_k(&mut self, w: &Vector2<f64>) {
        let c = &self.cfg;
        let k1 = c.ekf.k_scale * w.norm() / c.w_sat * c.qd_sat * c.ts;
        let n = self.n;
        match c.ekf.null_space {
            NullSpaceMode::LiteralM => {
                for (i, x) in self.kvec.iter_mut().enumerate() {
                    *x = if i < n { 1.0 } else { 0.0 };
                }
                for i in 0..n {
                    self.m[(0, i)] = self.j[(0, i)];
                    self.m[(1, i)] = self.j[(1, i)];
                    self.m[(0, n + i)] = self.h[(0, i)];
                    self.m[(1, n + i)] = self.h[(1, i)];
                }
                project_null(&self.m, &mut self.kvec);
            }
            NullSpaceMode::ProjectJ => {
                self.kvec[..n].fill(1.0);
                project_null(&self.j, &mut self.kvec[..n]);
            }
            NullSpaceMode::Zero => self.kvec[..n].fill(0.0),
        }
        for i in 0..n {
            self.k[i] = k1 * self.kvec[i];
        }
    }

    /// One scalar measurement m = r(v) + ε, ε ~ (0, r_var), linearised at the prior with the
    /// row (row_idx, row_coef); `base` = m − r(v_prior).
    fn scalar_update(&mut self, base: f64, r_var: f64) {
        let dim = self.v.len();
        // pc = P cᵀ, innovation against the current estimate (sequential processing).
        let mut dz = base;
        for (&i, &c) in self.row_idx.iter().zip(&self.row_coef) {
            dz -= c * (self.v[i] - self.v_prior[i]);
        }
        for a in 0..dim {
            let mut acc = 0.0;
            for (&i, &c) in self.row_idx.iter().zip(&self.row_coef) {
                acc += self.p[(a, i)] * c;
            }
            self.pc[a] = acc;
        }
        let mut s = r_var;
        for (&i, &c) in self.row_idx.iter().zip(&self.row_coef) {
            s += c * self.pc[i];
        }
        let gain = dz / s;
        self.v.axpy(gain, &self.pc, 1.0);
        self.p.ger(-1.0 / s, &self.pc, &self.pc, 1.0);
    }
}

impl Allocator for Ekf {
    fn method(&self) -> Method {
        match self.order {
            EkfOrder::Second => Method::Ekf2,
            EkfOrder::First => Method::Ekf1,
        }
    }

    fn n(&self) -> usize {
        self.n
    }

    fn allocate(&mut self, q: &[f64], w: &Vector2<f64>, dq: &mut [f64]) {
        let n = self.n;
        let (i2, i3) = (self.i2, self.i3);
        let second = self.order == EkfOrder::Second;
        self.arm.update(q, &mut self.kin);
        PlanarArm::jacobian(&self.kin, &mut self.j);
        PlanarArm::h_matrix(&self.kin, &mut self.h);

        // Prediction (20) and P ← F P F + Q.
        let f3 = self.cfg.ekf.f[2];
        for i in 0..self.v.len() {
            self.v_prior[i] = self.f[i] * self.v[i];
        }
        self.v_prior[i3] += (1.0 - f3) * w.x;
        self.v_prior[i3 + 1] += (1.0 - f3) * w.y;
        let dim = self.v.len();
        for c in 0..dim {
            for r in 0..dim {
                self.p[(r, c)] *= self.f[r] * self.f[c];
            }
            self.p[(c, c)] += self.qn[c];
        }
        self.v.copy_from(&self.v_prior);

        // m1: the Taylor model (17), with the feed-forward of the previous allocation.
        let ff = if second {
            PlanarArm::feed_forward(&self.kin, &self.last_dq)
        } else {
            Vector2::zeros()
        };
        for r in 0..2 {
            self.row_idx.clear();
            self.row_coef.clear();
            let mut model = self.v_prior[i3 + r];
            for i in 0..n {
                self.row_idx.push(i);
                self.row_coef.push(-self.j[(r, i)]);
                model -= self.j[(r, i)] * self.v_prior[i];
            }
            if second {
                for i in 0..n {
                    self.row_idx.push(i2 + i);
                    self.row_coef.push(-0.5 * self.h[(r, i)]);
                    model -= 0.5 * self.h[(r, i)] * self.v_prior[i2 + i];
                }
            }
            self.row_idx.push(i3 + r);
            self.row_coef.push(1.0);
            self.scalar_update(ff[r] - model, self.cfg.ekf.r_model);
        }

        // m2: 0 = −v1² + v2, linearised at the prior.
        if second {
            for i in 0..n {
                let a = self.v_prior[i];
                self.row_idx.clear();
                self.row_coef.clear();
                self.row_idx.extend_from_slice(&[i, i2 + i]);
                self.row_coef.extend_from_slice(&[-2.0 * a, 1.0]);
                let model = -a * a + self.v_prior[i2 + i];
                self.scalar_update(-model, self.cfg.ekf.r_square);
            }
        }

        // m3: k = v1.
        self.compute_k(w);
        for i in 0..n {
            self.row_idx.clear();
            self.row_coef.clear();
            self.row_idx.push(i);
            self.row_coef.push(1.0);
            let base = self.k[i] - self.v_prior[i];
            self.scalar_update(base, self.cfg.ekf.r_sat);
        }

        for i in 0..n {
            dq[i] = self.v[i];
        }
        let factor = clamp_step(dq, self.cfg.qd_sat * self.cfg.ts);
        if self.cfg.ekf.clamp_state && factor != 1.0 {
            for i in 0..n {
                self.v[i] = dq[i];
            }
        }
        self.last_dq.copy_from_slice(dq);
    }

    fn reset(&mut self) {
        self.v.fill(0.0);
        self.v_prior.fill(0.0);
        self.p.fill(0.0);
        self.p.fill_diagonal(self.cfg.ekf.p0);
        self.last_dq.fill(0.0);
        self.k.fill(0.0);
    }

    fn state_len(&self) -> usize {
        let d = self.v.len();
        d + d * d + self.n
    }

    fn save_state(&self, out: &mut [f64]) {
        let d = self.v.len();
        out[..d].copy_from_slice(self.v.as_slice());
        out[d..d + d * d].copy_from_slice(self.p.as_slice());
        out[d + d * d..].copy_from_slice(&self.last_dq);
    }

    fn load_state(&mut self, s: &[f64]) -> Result<(), ConfigError> {
        if s.len() != self.state_len() {
            return Err(ConfigError(format!(
                "{} state has {} values, got {}",
                self.method().name(),
                self.state_len(),
                s.len()
            )));
        }
        if s.iter().any(|x| !x.is_finite()) {
            return Err(ConfigError("state holds a non-finite value".into()));
        }
        let d = self.v.len();
        self.v.as_mut_slice().copy_from_slice(&s[..d]);
        self.p.as_mut_slice().copy_from_slice(&s[d..d + d * d]);
        self.last_dq.copy_from_slice(&s[d + d * d..]);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::alloc::EkfTuning;

    struct Lcg(u64);
    impl Lcg {
        fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
        }
    }

    /// The batch EKF update written densely from eqs. (20)–(21): the sequential, sparse update
    /// of `Ekf::allocate` must give the same estimate and covariance.
    fn batch_reference(
        e: &Ekf,
        v0: &DVector<f64>,
        p0: &DMatrix<f64>,
        q: &[f64],
        w: &Vector2<f64>,
    ) -> (DVector<f64>, DMatrix<f64>) {
        let n = e.n;
        let dim = e.dim();
        let second = e.order == EkfOrder::Second;
        let c = &e.cfg.ekf;
        let mut kin = KinematicsWorkspace::new(n);
        e.arm.update(q, &mut kin);
        let mut j = DMatrix::zeros(2, n);
        let mut h = DMatrix::zeros(2, n);
        PlanarArm::jacobian(&kin, &mut j);
        PlanarArm::h_matrix(&kin, &mut h);
        let f = DMatrix::from_diagonal(&e.f);
        let mut vp = &f * v0;
        vp[e.i3] += (1.0 - c.f[2]) * w.x;
        vp[e.i3 + 1] += (1.0 - c.f[2]) * w.y;
        let pp = &f * p0 * &f + DMatrix::from_diagonal(&e.qn);
        let rows = if second { 2 + 2 * n } else { 2 + n };
        let mut cm = DMatrix::zeros(rows, dim);
        let mut z = DVector::zeros(rows);
        let mut rv = DVector::zeros(rows);
        let ff = if second {
            PlanarArm::feed_forward(&kin, &e.last_dq)
        } else {
            Vector2::zeros()
        };
        for r in 0..2 {
            for i in 0..n {
                cm[(r, i)] = -j[(r, i)];
                if second {
                    cm[(r, e.i2 + i)] = -0.5 * h[(r, i)];
                }
            }
            cm[(r, e.i3 + r)] = 1.0;
            z[r] = ff[r] - (cm.row(r) * &vp)[0];
            rv[r] = c.r_model;
        }
        let mut row = 2;
        if second {
            for i in 0..n {
                cm[(row, i)] = -2.0 * vp[i];
                cm[(row, e.i2 + i)] = 1.0;
                z[row] = -(-vp[i] * vp[i] + vp[e.i2 + i]);
                rv[row] = c.r_square;
                row += 1;
            }
        }
        // k from an independent dense projector.
        let k1 = c.k_scale * w.norm() / e.cfg.w_sat * e.cfg.qd_sat * e.cfg.ts;
        let ones = DVector::from_element(n, 1.0);
        let kv = match c.null_space {
            NullSpaceMode::ProjectJ => {
                let jp = j.clone().pseudo_inverse(1e-12).unwrap();
                (DMatrix::identity(n, n) - &jp * &j) * ones * k1
            }
            NullSpaceMode::LiteralM => {
                let mut m = DMatrix::zeros(2, 2 * n);
                m.view_mut((0, 0), (2, n)).copy_from(&j);
                m.view_mut((0, n), (2, n)).copy_from(&h);
                let mp = m.clone().pseudo_inverse(1e-12).unwrap();
                let mut e6 = DVector::zeros(2 * n);
                e6.rows_mut(0, n).fill(1.0);
                let p = (DMatrix::identity(2 * n, 2 * n) - &mp * &m) * e6;
                p.rows(0, n) * k1
            }
            NullSpaceMode::Zero => DVector::zeros(n),
        };
        for i in 0..n {
            cm[(row, i)] = 1.0;
            z[row] = kv[i] - vp[i];
            rv[row] = c.r_sat;
            row += 1;
        }
        let s = &cm * &pp * cm.transpose() + DMatrix::from_diagonal(&rv);
        let k = &pp * cm.transpose() * s.try_inverse().unwrap();
        let v = &vp + &k * z;
        let p = (DMatrix::identity(dim, dim) - &k * &cm) * &pp;
        (v, p)
    }

    #[test]
    fn sequential_update_equals_batch_update() {
        let mut rng = Lcg(3);
        for order in [EkfOrder::Second, EkfOrder::First] {
            for ns in [
                NullSpaceMode::ProjectJ,
                NullSpaceMode::LiteralM,
                NullSpaceMode::Zero,
            ] {
                for n in [2, 3, 5] {
                    let lengths: Vec<f64> = (0..n).map(|_| rng.uniform(0.2, 0.6)).collect();
                    let arm = PlanarArm::new(&lengths).unwrap();
                    let mut cfg = AllocConfig::default();
                    cfg.ekf.null_space = ns;
                    let mut e = Ekf::new(arm, cfg, order);
                    // A non-trivial estimate, covariance and last Δq (small, so no clamping).
                    let dim = e.dim();
                    let a = DMatrix::from_fn(dim, dim, |_, _| rng.uniform(-1.0, 1.0));
                    e.p = (&a * a.transpose()) * 1e-6 + DMatrix::identity(dim, dim) * 1e-6;
                    e.v = DVector::from_fn(dim, |_, _| rng.uniform(-1e-3, 1e-3));
                    for x in e.last_dq.iter_mut() {
                        *x = rng.uniform(-1e-3, 1e-3);
                    }
                    let (v0, p0) = (e.v.clone(), e.p.clone());
                    let q: Vec<f64> = (0..n).map(|_| rng.uniform(-3.0, 3.0)).collect();
                    let w = Vector2::new(rng.uniform(-0.005, 0.005), rng.uniform(-0.005, 0.005));
                    let (v_ref, p_ref) = batch_reference(&e, &v0, &p0, &q, &w);
                    let mut dq = vec![0.0; n];
                    e.allocate(&q, &w, &mut dq);
                    let dv = (&e.v - &v_ref).abs().max();
                    let dp = (&e.p - &p_ref).abs().max();
                    assert!(dv < 1e-12, "{order:?} {ns:?} n={n}: |Δv| = {dv:e}");
                    assert!(dp < 1e-15, "{order:?} {ns:?} n={n}: |ΔP| = {dp:e}");
                    for i in 0..n {
                        assert_eq!(dq[i], e.v[i], "Δq is v1 when nothing is clipped");
                    }
                }
            }
        }
    }

    #[test]
    fn rates_bounded_and_finite_under_extreme_inputs() {
        let arm = PlanarArm::new(&[0.4; 3]).unwrap();
        let cfg = AllocConfig::default();
        let bound = cfg.qd_sat * cfg.ts;
        for order in [EkfOrder::Second, EkfOrder::First] {
            let mut e = Ekf::new(arm.clone(), cfg, order);
            let mut dq = [0.0; 3];
            let qs: [[f64; 3]; 5] = [
                [0.0, std::f64::consts::PI, std::f64::consts::PI],
                [0.0, 0.0, 0.0],
                [1e4, -1e4, 3.0],
                [std::f64::consts::PI, -std::f64::consts::PI, 0.0],
                [0.3, 0.2, 0.1],
            ];
            for (k, q) in qs.iter().cycle().take(500).enumerate() {
                // Unsaturated, wildly jumping w: the caller normally bounds it; the allocator must
                // still keep the rate bound.
                let w = Vector2::new(if k % 2 == 0 { 1e3 } else { -1e3 }, (k as f64).sin() * 10.0);
                e.allocate(q, &w, &mut dq);
                assert!(
                    dq.iter()
                        .all(|x| x.is_finite() && x.abs() <= bound * (1.0 + 1e-12)),
                    "{dq:?}"
                );
            }
        }
    }

    #[test]
    fn state_round_trip_and_reset() {
        let arm = PlanarArm::new(&[0.4; 3]).unwrap();
        let mut e = Ekf::new(arm, AllocConfig::default(), EkfOrder::Second);
        let mut dq = [0.0; 3];
        let q = [0.3, 1.0, -0.5];
        let w = Vector2::new(0.004, -0.002);
        for _ in 0..10 {
            e.allocate(&q, &w, &mut dq);
        }
        let mut s = vec![0.0; e.state_len()];
        e.save_state(&mut s);
        let mut a = [0.0; 3];
        e.allocate(&q, &w, &mut a);
        e.load_state(&s).unwrap();
        let mut b = [0.0; 3];
        e.allocate(&q, &w, &mut b);
        assert_eq!(a, b, "restored state replays to the bit");
        assert!(e.load_state(&s[1..]).is_err());
        let mut bad = s.clone();
        bad[3] = f64::NAN;
        assert!(e.load_state(&bad).is_err());
        e.reset();
        let fresh = Ekf::new(
            PlanarArm::new(&[0.4; 3]).unwrap(),
            AllocConfig::default(),
            EkfOrder::Second,
        );
        assert_eq!(e.v, fresh.v);
        assert_eq!(e.p, fresh.p);
    }

    /// At a regular configuration with a constant w, no null-space pull and a model measurement
    /// far more trusted than the priors, the EKF becomes an exact second-order inverse: the
    /// realised h(q + Δq) − h(q) equals w. (With Δ²q = Δq² trusted only as much as the paper
    /// does, the filter meets the model partly through v2 alone, which no joint motion realises.)
    #[test]
    fn tight_model_makes_an_exact_inverse() {
        let arm = PlanarArm::new(&[0.4; 3]).unwrap();
        let mut cfg = AllocConfig::default();
        cfg.ekf = EkfTuning {
            null_space: NullSpaceMode::Zero,
            r_model: 1e-12,
            r_square: 1e-12,
            q: [4e-6, 4e-6, 1e-12],
            ..cfg.ekf
        };
        let mut e = Ekf::new(arm.clone(), cfg, EkfOrder::Second);
        let q = [0.4, 1.2, 0.9];
        let w = Vector2::new(0.002, -0.001);
        let mut dq = [0.0; 3];
        for _ in 0..500 {
            e.allocate(&q, &w, &mut dq);
        }
        let mut qn = q;
        for i in 0..3 {
            qn[i] += dq[i];
        }
        let dy = arm.forward(&qn) - arm.forward(&q);
        let err = (dy - w).norm() / w.norm();
        assert!(err < 1e-3, "relative error {err:e}, Δy = {dy:?}");
    }

    /// With the paper's weights the EKF is a regularised inverse: the realised Δy is shorter than
    /// w and bent towards the better-conditioned direction of J, as damped least squares is.
    /// (This is what makes the path error of the closed loop; docs/paper-notes.md.)
    #[test]
    fn paper_weights_regularise_like_damped_least_squares() {
        let arm = PlanarArm::new(&[0.4; 3]).unwrap();
        let mut cfg = AllocConfig::default();
        cfg.ekf.null_space = NullSpaceMode::Zero;
        let mut e = Ekf::new(arm.clone(), cfg, EkfOrder::Second);
        let q = [0.4, 1.2, 0.9];
        let w = Vector2::new(0.002, -0.001);
        let mut dq = [0.0; 3];
        for _ in 0..500 {
            e.allocate(&q, &w, &mut dq);
        }
        let mut qn = q;
        for i in 0..3 {
            qn[i] += dq[i];
        }
        let dy = arm.forward(&qn) - arm.forward(&q);
        let cos = dy.dot(&w) / (dy.norm() * w.norm());
        assert!(dy.norm() < w.norm(), "|Δy| = {} ≥ |w|", dy.norm());
        assert!(cos < 0.99 && cos > 0.5, "direction cosine {cos}");
    }
}
