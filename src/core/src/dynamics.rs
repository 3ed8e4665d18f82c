//! Rigid-body dynamics of the planar serial arm (paper §IV, eq. 18): q̈ = A(q)⁻¹ (u − Cq(q, q̇)).
//!
//! The arm is made of uniform beams of mass per unit length ρ in a horizontal plane (no gravity,
//! no friction): link i has mass m_i = ρ l_i, its centre of mass at mid-length and inertia
//! I_i = m_i l_i² / 12 about it.
//!
//! # Derivation
//!
//! In the absolute angles θ = T q (T lower-triangular ones, θ_k = q_1 + … + q_k) the velocity of
//! the centre of mass of link i is v_i = Σ_a c_ia θ̇_a e⊥(θ_a) with c_ia = l_a (a < i), l_i / 2
//! (a = i), 0 (a > i). The kinetic energy is therefore T = ½ θ̇ᵀ M(θ) θ̇ with
//!
//! * M_ab = μ_ab cos(θ_a − θ_b),  μ_ab = Σ_i m_i c_ia c_ib + δ_ab I_a, i.e. with R_b = Σ_{i>b} m_i
//!   μ_ab = l_a l_b (m_b / 2 + R_b) for a < b, and μ_aa = l_a² (m_a / 3 + R_a).
//!
//! Lagrange's equations in θ give M θ̈ + c_θ = τ_θ with c_θ,a = Σ_b μ_ab sin(θ_a − θ_b) θ̇_b², and
//! the Christoffel-form matrix is C_θ,ab = μ_ab sin(θ_a − θ_b) θ̇_b (so that Ṁ − 2C_θ has entries
//! −μ_ab sin(θ_a − θ_b)(θ̇_a + θ̇_b), skew). The joint torques do the work uᵀ q̇ = τ_θᵀ θ̇, so
//! u = Tᵀ τ_θ and, T being constant,
//!
//! * A = Tᵀ M T,  Cq = Tᵀ c_θ,  C = Tᵀ C_θ T,
//!
//! where Tᵀ x is a suffix sum and Tᵀ X T a two-dimensional suffix sum. Everything is O(n²) with n
//! sines and cosines (cos(θ_a − θ_b) and sin(θ_a − θ_b) come from those of θ_a and θ_b), and the
//! acceleration adds an O(n³) in-place Cholesky factorisation.
//!
//! [`ArmDynamics::kinetic_energy`] is computed independently, in O(n), from the velocities of the
//! centres of mass, so that it checks the inertia matrix.
//!
//! Nothing in [`ArmDynamics::mass_matrix`], [`ArmDynamics::coriolis`],
//! [`ArmDynamics::coriolis_matrix`], [`ArmDynamics::acceleration`], [`ArmDynamics::integrate`] or
//! [`ArmDynamics::kinetic_energy`] allocates: every workspace is built in [`ArmDynamics::new`].

use nalgebra::DMatrix;

/// Largest RK4 sub-step of [`ArmDynamics::integrate`], in seconds.
pub const MAX_SUBSTEP: f64 = 1e-4;
/// Smallest RK4 sub-step of [`ArmDynamics::integrate`] (bounds the cost of a call at absurd speeds).
pub const MIN_SUBSTEP: f64 = 1e-7;
/// Sub-steps satisfy dt · ω ≤ this, ω = ‖q̇‖₁ + √‖q̈‖₁ the fastest rate of the motion (1/s).
/// RK4's local error scales as (ω dt)⁵. At the paper's speeds and torques (|q̇| ≤ 10 rad/s,
/// |u| ≤ 30 N·m) ω stays below about 105/s, so dt is [`MAX_SUBSTEP`] or within a few per cent of
/// it there, and the bound acts on faster motion.
pub const SUBSTEP_RATE_BOUND: f64 = 1e-2;

/// The model constants and the trigonometry of the last configuration.
#[derive(Clone, Debug)]
struct Geometry {
    lengths: Vec<f64>,
    masses: Vec<f64>,
    /// I_i = m_i l_i² / 12.
    inertias: Vec<f64>,
    /// μ_ab of the module documentation, symmetric, n × n.
    mu: DMatrix<f64>,
    /// cos θ_k, sin θ_k and θ̇_k of the last [`Geometry::absolute`].
    cos: Vec<f64>,
    sin: Vec<f64>,
    theta_dot: Vec<f64>,
}

/// The geometry and the workspaces of one acceleration (split from the integrator's buffers, and
/// from each other, so that they can be borrowed at once).
#[derive(Clone, Debug)]
struct Model {
    geo: Geometry,
    /// A, then its Cholesky factor (lower triangle).
    a: DMatrix<f64>,
    /// Cq, then u − Cq.
    rhs: Vec<f64>,
}

impl Geometry {
    fn n(&self) -> usize {
        self.lengths.len()
    }

    /// cos θ, sin θ and θ̇ (θ̇ only when `qd` is given).
    fn absolute(&mut self, q: &[f64], qd: Option<&[f64]>) {
        let n = self.n();
        assert_eq!(q.len(), n, "q has {} entries for {} joints", q.len(), n);
        let mut theta = 0.0;
        for (k, qk) in q.iter().enumerate() {
            theta += qk;
            let (s, c) = theta.sin_cos();
            self.sin[k] = s;
            self.cos[k] = c;
        }
        if let Some(qd) = qd {
            assert_eq!(qd.len(), n, "q̇ has {} entries for {} joints", qd.len(), n);
            let mut w = 0.0;
            for (k, qdk) in qd.iter().enumerate() {
                w += qdk;
                self.theta_dot[k] = w;
            }
        }
    }

    /// sin(θ_a − θ_b) from the last [`Geometry::absolute`].
    fn sin_diff(&self, a: usize, b: usize) -> f64 {
        self.sin[a] * self.cos[b] - self.cos[a] * self.sin[b]
    }

    /// A = Tᵀ M T into `out`, from the last [`Geometry::absolute`].
    fn fill_mass(&self, out: &mut DMatrix<f64>) {
        let n = self.n();
        assert_eq!(out.shape(), (n, n), "A must be {n} × {n}");
        for b in 0..n {
            for a in 0..n {
                out[(a, b)] = if a == b {
                    self.mu[(a, a)]
                } else {
                    self.mu[(a, b)] * (self.cos[a] * self.cos[b] + self.sin[a] * self.sin[b])
                };
            }
        }
        congruence_t(out);
    }

    /// Cq = Tᵀ c_θ into `out`, from the last [`Geometry::absolute`] with velocities.
    fn fill_coriolis(&self, out: &mut [f64]) {
        let n = self.n();
        assert_eq!(out.len(), n, "Cq must have {n} entries");
        for (a, o) in out.iter_mut().enumerate() {
            let mut s = 0.0;
            for b in 0..n {
                if b != a {
                    let w = self.theta_dot[b];
                    s += self.mu[(a, b)] * self.sin_diff(a, b) * w * w;
                }
            }
            *o = s;
        }
        suffix_sum(out);
    }
}

impl Model {
    /// q̈ = A⁻¹ (u − Cq): A and Cq at (q, q̇), Cholesky in place on `self.a`, two triangular solves.
    fn acceleration(&mut self, q: &[f64], qd: &[f64], u: &[f64], qdd: &mut [f64]) {
        let n = self.geo.n();
        assert_eq!(u.len(), n, "u has {} entries for {} joints", u.len(), n);
        assert_eq!(qdd.len(), n, "q̈ has {} entries for {} joints", qdd.len(), n);
        self.geo.absolute(q, Some(qd));
        self.geo.fill_mass(&mut self.a);
        self.geo.fill_coriolis(&mut self.rhs);
        for (r, ui) in self.rhs.iter_mut().zip(u) {
            *r = ui - *r;
        }
        if cholesky_in_place(&mut self.a) {
            cholesky_solve(&self.a, &self.rhs, qdd);
        } else {
            // A is positive definite for positive masses; only non-finite inputs get here.
            qdd.fill(f64::NAN);
        }
    }
}

/// X ← Tᵀ X T with T lower-triangular ones: (Tᵀ X T)_jk = Σ_{a ≥ j} Σ_{b ≥ k} X_ab.
fn congruence_t(x: &mut DMatrix<f64>) {
    let (r, c) = x.shape();
    for b in 0..c {
        for a in (0..r.saturating_sub(1)).rev() {
            x[(a, b)] += x[(a + 1, b)];
        }
    }
    for b in (0..c.saturating_sub(1)).rev() {
        for a in 0..r {
            x[(a, b)] += x[(a, b + 1)];
        }
    }
}

/// x ← Tᵀ x: x_j ← Σ_{a ≥ j} x_a.
fn suffix_sum(x: &mut [f64]) {
    for j in (0..x.len().saturating_sub(1)).rev() {
        x[j] += x[j + 1];
    }
}

/// Cholesky A = L Lᵀ on the lower triangle of `a` (the strict upper triangle is left as is);
/// `false` when a pivot is not positive and finite.
fn cholesky_in_place(a: &mut DMatrix<f64>) -> bool {
    cholesky_lower(a, |d| d > 0.0 && d.is_finite()).is_ok()
}

/// Cholesky A = L Lᵀ on the lower triangle of `a` (the strict upper triangle is left as is),
/// stopped at the first pivot d_j (before its square root) that `pivot_ok` refuses: `Err(j)`.
/// Allocates nothing.
pub fn cholesky_lower(a: &mut DMatrix<f64>, pivot_ok: impl Fn(f64) -> bool) -> Result<(), usize> {
    let n = a.nrows();
    for j in 0..n {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= a[(j, k)] * a[(j, k)];
        }
        if !pivot_ok(d) {
            return Err(j);
        }
        let d = d.sqrt();
        a[(j, j)] = d;
        for i in j + 1..n {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= a[(i, k)] * a[(j, k)];
            }
            a[(i, j)] = s / d;
        }
    }
    Ok(())
}

/// x = (L Lᵀ)⁻¹ b with L the lower triangle of `l`.
fn cholesky_solve(l: &DMatrix<f64>, b: &[f64], x: &mut [f64]) {
    let n = l.nrows();
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[(i, k)] * x[k];
        }
        x[i] = s / l[(i, i)];
    }
    for i in (0..n).rev() {
        let mut s = x[i];
        for k in i + 1..n {
            s -= l[(k, i)] * x[k];
        }
        x[i] = s / l[(i, i)];
    }
}

/// The most RK4 sub-steps one integration of a host-facing model may take (about a second of
/// CPU): the sub-step shrinks when the arm is fast, so a step under huge torques is refused on
/// this budget rather than left to stall the host (the PlanarArm FMU and the study use it).
pub const MAX_SUBSTEPS: usize = 2_000_000;

/// The longest communication step a host-facing arm integrates (10⁶ RK4 sub-steps at the usual
/// 10⁻⁴ s): the arm FMUs and `eka_robot_integrate` refuse a longer one.
pub const MAX_STEP: f64 = 100.0;

/// The dynamics of a planar arm of uniform beams, with the integrator's workspaces.
#[derive(Clone, Debug)]
pub struct ArmDynamics {
    model: Model,
    rho: f64,
    rk4: Rk4,
}

/// The classical RK4 of (q, q̇) under an acceleration q̈(q, q̇), with its sub-steps (see
/// [`ArmDynamics::integrate`]) and its buffers: the planar arm's and a chain's
/// (`eka_chain::closed_loop::ChainPlant`), bit for bit the same steps.
#[derive(Clone, Debug)]
pub struct Rk4 {
    /// Stage position and velocity, stage acceleration, weighted sums of the stage derivatives
    /// of q and q̇.
    stage_q: Vec<f64>,
    stage_qd: Vec<f64>,
    stage_qdd: Vec<f64>,
    sum_q: Vec<f64>,
    sum_qd: Vec<f64>,
}

impl Rk4 {
    /// The buffers for `n` joints.
    pub fn new(n: usize) -> Rk4 {
        Rk4 {
            stage_q: vec![0.0; n],
            stage_qd: vec![0.0; n],
            stage_qdd: vec![0.0; n],
            sum_q: vec![0.0; n],
            sum_qd: vec![0.0; n],
        }
    }

    /// Advances (q, q̇) by `h` with `accel(q, q̇, q̈)` in at most `max_substeps` sub-steps:
    /// `Ok(sub-steps taken)`, or `Err(max_substeps)` part of the way.
    pub fn integrate(
        &mut self,
        q: &mut [f64],
        qd: &mut [f64],
        h: f64,
        max_substeps: usize,
        mut accel: impl FnMut(&[f64], &[f64], &mut [f64]),
    ) -> Result<usize, usize> {
        let n = q.len();
        let mut remaining = h;
        let mut taken = 0usize;
        while remaining > 0.0 {
            if taken == max_substeps {
                return Err(max_substeps);
            }
            taken += 1;
            // Stage 1, which also sets the sub-step.
            accel(q, qd, &mut self.stage_qdd);
            let rate = qd.iter().map(|x| x.abs()).sum::<f64>()
                + self.stage_qdd.iter().map(|x| x.abs()).sum::<f64>().sqrt();
            let target = (SUBSTEP_RATE_BOUND / rate).clamp(MIN_SUBSTEP, MAX_SUBSTEP);
            // The relative slack keeps e.g. 1e-3 / 1e-4 from rounding up to 11 sub-steps.
            let steps = (remaining / target * (1.0 - 1e-12)).ceil().max(1.0);
            let dt = if steps <= 1.0 {
                remaining
            } else {
                remaining / steps
            };
            remaining = if steps <= 1.0 { 0.0 } else { remaining - dt };

            self.sum_q.copy_from_slice(qd);
            self.sum_qd.copy_from_slice(&self.stage_qdd);
            // Stages 2 and 3 at the midpoint, stage 4 at the end.
            for (stage, c) in [(2, 0.5 * dt), (3, 0.5 * dt), (4, dt)] {
                for i in 0..n {
                    // Per entry, the stage position uses the previous stage velocity before it is
                    // overwritten (stage 1's is q̇ itself).
                    let v_prev = if stage == 2 { qd[i] } else { self.stage_qd[i] };
                    self.stage_q[i] = q[i] + c * v_prev;
                    self.stage_qd[i] = qd[i] + c * self.stage_qdd[i];
                }
                accel(&self.stage_q, &self.stage_qd, &mut self.stage_qdd);
                let w = if stage == 4 { 1.0 } else { 2.0 };
                for i in 0..n {
                    self.sum_q[i] += w * self.stage_qd[i];
                    self.sum_qd[i] += w * self.stage_qdd[i];
                }
            }
            for i in 0..n {
                q[i] += dt / 6.0 * self.sum_q[i];
                qd[i] += dt / 6.0 * self.sum_qd[i];
            }
        }
        Ok(taken)
    }
}

impl ArmDynamics {
    /// Builds the dynamics; `None` when there is no link, or a length or ρ is not finite and positive.
    pub fn new(lengths: &[f64], rho: f64) -> Option<Self> {
        let ok = |x: f64| x.is_finite() && x > 0.0;
        if lengths.is_empty() || !ok(rho) || lengths.iter().any(|l| !ok(*l)) {
            return None;
        }
        let n = lengths.len();
        let masses: Vec<f64> = lengths.iter().map(|l| rho * l).collect();
        let inertias: Vec<f64> = masses
            .iter()
            .zip(lengths)
            .map(|(m, l)| m * l * l / 12.0)
            .collect();
        // R_b = Σ_{i > b} m_i.
        let mut tail = vec![0.0; n];
        for b in (0..n - 1).rev() {
            tail[b] = tail[b + 1] + masses[b + 1];
        }
        let mu = DMatrix::from_fn(n, n, |a, b| {
            let (a, b) = (a.min(b), a.max(b));
            if a == b {
                lengths[a] * lengths[a] * (masses[a] / 3.0 + tail[a])
            } else {
                lengths[a] * lengths[b] * (masses[b] / 2.0 + tail[b])
            }
        });
        Some(Self {
            model: Model {
                geo: Geometry {
                    lengths: lengths.to_vec(),
                    masses,
                    inertias,
                    mu,
                    cos: vec![0.0; n],
                    sin: vec![0.0; n],
                    theta_dot: vec![0.0; n],
                },
                a: DMatrix::zeros(n, n),
                rhs: vec![0.0; n],
            },
            rho,
            rk4: Rk4::new(n),
        })
    }

    /// The number of joints n.
    pub fn n(&self) -> usize {
        self.model.geo.n()
    }

    pub fn lengths(&self) -> &[f64] {
        &self.model.geo.lengths
    }

    /// Mass per unit length ρ.
    pub fn rho(&self) -> f64 {
        self.rho
    }

    /// Link masses m_i = ρ l_i.
    pub fn masses(&self) -> &[f64] {
        &self.model.geo.masses
    }

    /// Link inertias about their centres of mass, m_i l_i² / 12.
    pub fn inertias(&self) -> &[f64] {
        &self.model.geo.inertias
    }

    /// The inertia matrix A(q) into `a` (n × n).
    pub fn mass_matrix(&mut self, q: &[f64], a: &mut DMatrix<f64>) {
        self.model.geo.absolute(q, None);
        self.model.geo.fill_mass(a);
    }

    /// The Coriolis and centrifugal vector Cq(q, q̇) into `c` (n entries).
    pub fn coriolis(&mut self, q: &[f64], qd: &[f64], c: &mut [f64]) {
        self.model.geo.absolute(q, Some(qd));
        self.model.geo.fill_coriolis(c);
    }

    /// The Christoffel-form matrix C(q, q̇) into `c` (n × n): Cq = C q̇ and Ȧ − 2C is skew.
    pub fn coriolis_matrix(&mut self, q: &[f64], qd: &[f64], c: &mut DMatrix<f64>) {
        let n = self.n();
        assert_eq!(c.shape(), (n, n), "C must be {n} × {n}");
        let m = &mut self.model.geo;
        m.absolute(q, Some(qd));
        for b in 0..n {
            for a in 0..n {
                c[(a, b)] = if a == b {
                    0.0
                } else {
                    m.mu[(a, b)] * m.sin_diff(a, b) * m.theta_dot[b]
                };
            }
        }
        congruence_t(c);
    }

    /// q̈ = A(q)⁻¹ (u − Cq(q, q̇)) into `qdd` (eq. 18).
    pub fn acceleration(&mut self, q: &[f64], qd: &[f64], u: &[f64], qdd: &mut [f64]) {
        self.model.acceleration(q, qd, u, qdd);
    }

    /// The kinetic energy, from the velocities of the centres of mass (independently of A).
    pub fn kinetic_energy(&mut self, q: &[f64], qd: &[f64]) -> f64 {
        let m = &mut self.model.geo;
        m.absolute(q, Some(qd));
        let (mut vx, mut vy) = (0.0, 0.0); // velocity of the joint at the base of link k
        let mut e = 0.0;
        for k in 0..m.lengths.len() {
            let (l, w) = (m.lengths[k], m.theta_dot[k]);
            // d/dt (l e(θ)) = l θ̇ e⊥(θ) = l θ̇ (−sin θ, cos θ).
            let (dx, dy) = (-l * w * m.sin[k], l * w * m.cos[k]);
            let (cx, cy) = (vx + 0.5 * dx, vy + 0.5 * dy);
            e += 0.5 * m.masses[k] * (cx * cx + cy * cy) + 0.5 * m.inertias[k] * w * w;
            vx += dx;
            vy += dy;
        }
        e
    }

    /// Integrates (q, q̇) over `h` ≥ 0 seconds with `u` held constant, by classical RK4.
    ///
    /// Sub-steps are chosen at the start of each one from the remaining time and the current rate
    /// ω = ‖q̇‖₁ + √‖q̈‖₁: dt = remaining / ⌈remaining / dt*⌉ with
    /// dt* = clamp([`SUBSTEP_RATE_BOUND`] / ω, [`MIN_SUBSTEP`], [`MAX_SUBSTEP`]), so the steps of one
    /// call are as even as possible and the result hardly depends on how a span is cut into calls.
    /// At the paper's speeds dt ≈ 1e-4 s and a 1 ms step is within 1e-13 rad of a 100× finer RK4.
    ///
    /// # Panics
    /// When `h` is negative or not finite, or a slice has the wrong length.
    pub fn integrate(&mut self, q: &mut [f64], qd: &mut [f64], u: &[f64], h: f64) {
        // An unbounded budget cannot run out.
        let _ = self.integrate_within(q, qd, u, h, usize::MAX);
    }

    /// [`ArmDynamics::integrate`] with at most `max_substeps` RK4 sub-steps: `Ok(sub-steps
    /// taken)`, or `Err(max_substeps)` when the span needs more, with (q, q̇) advanced only part
    /// of the way (the caller restores them). A host-facing model uses this so that a long step
    /// under huge torques is refused instead of running for hours.
    ///
    /// # Panics
    /// As [`ArmDynamics::integrate`].
    pub fn integrate_within(
        &mut self,
        q: &mut [f64],
        qd: &mut [f64],
        u: &[f64],
        h: f64,
        max_substeps: usize,
    ) -> Result<usize, usize> {
        assert!(
            h.is_finite() && h >= 0.0,
            "integration span {h} must be finite and ≥ 0"
        );
        let n = self.n();
        assert_eq!(q.len(), n, "q has {} entries for {} joints", q.len(), n);
        assert_eq!(qd.len(), n, "q̇ has {} entries for {} joints", qd.len(), n);
        let model = &mut self.model;
        (self.rk4).integrate(q, qd, h, max_substeps, |q, qd, qdd| {
            model.acceleration(q, qd, u, qdd)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::rng::Rng;

    /// The arm of the paper's experiment (§IV-B): three beams of 0.4 m at 3.39 kg/m.
    fn paper_arm() -> ArmDynamics {
        ArmDynamics::new(&[0.4, 0.4, 0.4], 3.39).unwrap()
    }

    /// Plain RK4 with `steps` equal sub-steps over `h`, written independently of
    /// [`ArmDynamics::integrate`] (allocating, test-only).
    fn reference_rk4(
        d: &mut ArmDynamics,
        q: &mut [f64],
        qd: &mut [f64],
        u: &[f64],
        h: f64,
        steps: usize,
    ) {
        let n = d.n();
        let dt = h / steps as f64;
        let mut f = |x: &[f64]| -> Vec<f64> {
            let mut a = vec![0.0; n];
            d.acceleration(&x[..n], &x[n..], u, &mut a);
            x[n..].iter().copied().chain(a).collect()
        };
        let mut x: Vec<f64> = q.iter().chain(qd.iter()).copied().collect();
        let axpy = |x: &[f64], c: f64, k: &[f64]| -> Vec<f64> {
            x.iter().zip(k).map(|(a, b)| a + c * b).collect()
        };
        for _ in 0..steps {
            let k1 = f(&x);
            let k2 = f(&axpy(&x, dt / 2.0, &k1));
            let k3 = f(&axpy(&x, dt / 2.0, &k2));
            let k4 = f(&axpy(&x, dt, &k3));
            for i in 0..2 * n {
                x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        q.copy_from_slice(&x[..n]);
        qd.copy_from_slice(&x[n..]);
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    /// One 1 ms step of `d` from (q0, q̇0) under `u` against [`reference_rk4`] over it in `steps`
    /// sub-steps: [max |Δq|, max |Δq̇|] between the two, and max |q − q0|, how far the step moved.
    fn ms_step_error(
        d: &mut ArmDynamics,
        [q0, qd0]: [&[f64]; 2],
        u: &[f64],
        steps: usize,
    ) -> [f64; 3] {
        let (mut q, mut qd) = (q0.to_vec(), qd0.to_vec());
        d.integrate(&mut q, &mut qd, u, 1e-3);
        let (mut qr, mut qdr) = (q0.to_vec(), qd0.to_vec());
        reference_rk4(d, &mut qr, &mut qdr, u, 1e-3, steps);
        [max_diff(&q, &qr), max_diff(&qd, &qdr), max_diff(&q, q0)]
    }

    fn random_arm(n: usize, rng: &mut Rng) -> ArmDynamics {
        let l = rng.uniform_vec(n, 0.2, 1.0);
        ArmDynamics::new(&l, rng.uniform(1.0, 5.0)).unwrap()
    }

    fn mass(d: &mut ArmDynamics, q: &[f64]) -> DMatrix<f64> {
        let n = d.n();
        let mut a = DMatrix::zeros(n, n);
        d.mass_matrix(q, &mut a);
        a
    }

    fn cq(d: &mut ArmDynamics, q: &[f64], qd: &[f64]) -> Vec<f64> {
        let mut c = vec![0.0; d.n()];
        d.coriolis(q, qd, &mut c);
        c
    }

    fn quad(a: &DMatrix<f64>, x: &[f64]) -> f64 {
        let x = nalgebra::DVector::from_column_slice(x);
        (x.transpose() * a * &x)[0]
    }

    /// `per_n` random arms of each n = 1…7 from the generator of `seed`, each at a random state
    /// (q in ±4, q̇ in ±5): (n, arm, q, q̇).
    fn random_states(
        seed: u64,
        per_n: usize,
    ) -> impl Iterator<Item = (usize, ArmDynamics, Vec<f64>, Vec<f64>)> {
        let mut rng = Rng::new(seed, 0);
        (1..=7)
            .flat_map(move |n| (0..per_n).map(move |_| n))
            .map(move |n| {
                let d = random_arm(n, &mut rng);
                let q = rng.uniform_vec(n, -4.0, 4.0);
                let qd = rng.uniform_vec(n, -5.0, 5.0);
                (n, d, q, qd)
            })
    }

    /// Asserts |got_k − want_k| < tol at every k of `want`, naming `what` and k.
    fn assert_close(got: &[f64], want: &[f64], tol: f64, what: &str) {
        for k in 0..want.len() {
            assert!(
                (got[k] - want[k]).abs() < tol,
                "{what}, k = {k}: {got:?}, expected {want:?}"
            );
        }
    }

    /// Ȧ along q̇ at q: the central difference of A between q ± eps q̇.
    fn mass_rate(d: &mut ArmDynamics, q: &[f64], qd: &[f64], eps: f64) -> DMatrix<f64> {
        let qp: Vec<f64> = q.iter().zip(qd).map(|(a, b)| a + eps * b).collect();
        let qm: Vec<f64> = q.iter().zip(qd).map(|(a, b)| a - eps * b).collect();
        (mass(d, &qp) - mass(d, &qm)) / (2.0 * eps)
    }

    #[test]
    fn rejects_bad_parameters() {
        assert!(ArmDynamics::new(&[], 3.39).is_none());
        for bad in [0.0, -0.4, f64::NAN, f64::INFINITY] {
            assert!(
                ArmDynamics::new(&[0.4, bad], 3.39).is_none(),
                "length {bad}"
            );
            assert!(ArmDynamics::new(&[0.4, 0.4], bad).is_none(), "rho {bad}");
        }
        let d = ArmDynamics::new(&[0.4], 3.39).unwrap();
        assert_eq!(d.n(), 1);
        assert!((d.masses()[0] - 1.356).abs() < 1e-15);
    }

    /// A symmetric positive definite, and ½ q̇ᵀ A q̇ equal to the kinetic energy computed from the
    /// centre-of-mass velocities, for n = 1…7 at random configurations.
    #[test]
    fn mass_matrix_spd_and_matches_kinetic_energy() {
        for (n, mut d, q, qd) in random_states(3, 20) {
            let a = mass(&mut d, &q);
            let scale = a.abs().max();
            assert!(
                (&a - a.transpose()).abs().max() <= 1e-15 * scale,
                "A not symmetric, n = {n}"
            );
            let eig = a.clone().symmetric_eigen().eigenvalues;
            assert!(eig.min() > 0.0, "A not positive definite, n = {n}: {eig}");
            assert!(a.clone().cholesky().is_some());
            let ke = d.kinetic_energy(&q, &qd);
            assert!((0.5 * quad(&a, &qd) - ke).abs() <= 1e-13 * ke, "n = {n}");
        }
    }

    /// The textbook two-link arm with uniform rods (e.g. Spong, Hutchinson & Vidyasagar, §7.4):
    /// A11 = I1 + I2 + m1 lc1² + m2 (l1² + lc2² + 2 l1 lc2 cos q2), A12 = I2 + m2 (lc2² + l1 lc2 cos q2),
    /// A22 = I2 + m2 lc2², and with h = −m2 l1 lc2 sin q2, Cq = (h q̇2² + 2h q̇1 q̇2, −h q̇1²).
    #[test]
    fn two_link_closed_form() {
        let mut rng = Rng::new(5, 0);
        for _ in 0..50 {
            let (l1, l2, rho) = (
                rng.uniform(0.1, 1.5),
                rng.uniform(0.1, 1.5),
                rng.uniform(0.5, 5.0),
            );
            let mut d = ArmDynamics::new(&[l1, l2], rho).unwrap();
            let (m1, m2) = (rho * l1, rho * l2);
            let (lc1, lc2) = (l1 / 2.0, l2 / 2.0);
            let (i1, i2) = (m1 * l1 * l1 / 12.0, m2 * l2 * l2 / 12.0);
            let q = rng.uniform_vec(2, -4.0, 4.0);
            let qd = rng.uniform_vec(2, -10.0, 10.0);
            let c2 = q[1].cos();
            let a11 = i1 + i2 + m1 * lc1 * lc1 + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c2);
            let a12 = i2 + m2 * (lc2 * lc2 + l1 * lc2 * c2);
            let a22 = i2 + m2 * lc2 * lc2;
            let expect = DMatrix::from_row_slice(2, 2, &[a11, a12, a12, a22]);
            let a = mass(&mut d, &q);
            assert!(
                (&a - &expect).abs().max() < 1e-14 * a11,
                "A = {a}, expected {expect}"
            );
            let h = -m2 * l1 * lc2 * q[1].sin();
            let expect_c = [
                h * qd[1] * qd[1] + 2.0 * h * qd[0] * qd[1],
                -h * qd[0] * qd[0],
            ];
            let c = cq(&mut d, &q, &qd);
            let sc = m2 * l1 * lc2 * (qd[0].abs() + qd[1].abs()).powi(2);
            assert_close(&c, &expect_c, 1e-13 * sc, "Cq");
        }
    }

    /// Cq against Lagrange's equations for any n: Cq = Ȧ q̇ − ½ ∂(q̇ᵀ A q̇)/∂q, both terms by central
    /// finite differences of A (Ȧ along q̇).
    #[test]
    fn coriolis_matches_lagrange_by_finite_differences() {
        let eps = 1e-6;
        for (n, mut d, q, qd) in random_states(13, 10) {
            let shifted = |dir: &[f64], s: f64| -> Vec<f64> {
                q.iter().zip(dir).map(|(a, b)| a + s * b).collect()
            };
            let a_dot = mass_rate(&mut d, &q, &qd, eps);
            let mut expect = &a_dot * nalgebra::DVector::from_column_slice(&qd);
            for j in 0..n {
                let mut e = vec![0.0; n];
                e[j] = 1.0;
                let dke = (quad(&mass(&mut d, &shifted(&e, eps)), &qd)
                    - quad(&mass(&mut d, &shifted(&e, -eps)), &qd))
                    / (2.0 * eps);
                expect[j] -= 0.5 * dke;
            }
            let c = cq(&mut d, &q, &qd);
            let scale = mass(&mut d, &q).abs().max() * qd.iter().map(|x| x * x).sum::<f64>();
            assert_close(&c, expect.as_slice(), 1e-7 * scale, &format!("n = {n}"));
        }
    }

    /// Ȧ − 2C skew-symmetric (Ȧ by central differences along q̇), and C q̇ = Cq.
    #[test]
    fn a_dot_minus_two_c_is_skew() {
        let eps = 1e-6;
        for (n, mut d, q, qd) in random_states(17, 10) {
            let a_dot = mass_rate(&mut d, &q, &qd, eps);
            let mut c = DMatrix::zeros(n, n);
            d.coriolis_matrix(&q, &qd, &mut c);
            let nmat = &a_dot - 2.0 * &c;
            let scale = a_dot.abs().max().max(c.abs().max());
            let sym = (&nmat + nmat.transpose()).abs().max();
            assert!(
                sym < 1e-8 * scale.max(1e-12),
                "n = {n}: |N + Nᵀ| = {sym}, scale {scale}"
            );
            // Not vacuous: C is not itself skew, nor Ȧ zero, once n ≥ 2.
            if n >= 2 {
                assert!(scale > 1e-3);
            }
            let cqd = &c * nalgebra::DVector::from_column_slice(&qd);
            let v = cq(&mut d, &q, &qd);
            let sv = c.abs().max() * qd.iter().map(|x| x.abs()).sum::<f64>();
            for j in 0..n {
                assert!((cqd[j] - v[j]).abs() <= 1e-13 * sv, "C q̇ ≠ Cq at n = {n}");
            }
        }
    }

    /// The acceleration solves A q̈ + Cq = u, including for a long arm (n = 63).
    #[test]
    fn acceleration_solves_equation_of_motion() {
        let mut rng = Rng::new(19, 0);
        for n in [1, 2, 3, 5, 7, 20, 63] {
            let l = rng.uniform_vec(n, 0.2, 1.0);
            let mut d = ArmDynamics::new(&l, 3.39).unwrap();
            let q = rng.uniform_vec(n, -4.0, 4.0);
            let qd = rng.uniform_vec(n, -5.0, 5.0);
            let u = rng.uniform_vec(n, -30.0, 30.0);
            let mut qdd = vec![0.0; n];
            d.acceleration(&q, &qd, &u, &mut qdd);
            let a = mass(&mut d, &q);
            let c = cq(&mut d, &q, &qd);
            let r = &a * nalgebra::DVector::from_column_slice(&qdd);
            let scale = u.iter().chain(&c).map(|x| x.abs()).fold(0.0, f64::max);
            for j in 0..n {
                let res = (r[j] + c[j] - u[j]).abs();
                assert!(res < 1e-11 * scale, "n = {n}, j = {j}: residual {res}");
            }
        }
    }

    /// One 1 ms step against RK4 at a 100× finer sub-step (1e-6 s), at the paper's speeds and
    /// torques (|q̇| ≤ 10 rad/s, |u| ≤ 30 N·m), including the folded start q = (0, π, π).
    #[test]
    fn one_millisecond_step_matches_fine_reference() {
        use std::f64::consts::PI;
        let mut rng = Rng::new(23, 0);
        let mut d = paper_arm();
        let (mut worst_q, mut worst_qd) = (0.0f64, 0.0f64);
        for trial in 0..30 {
            let q0 = if trial < 5 {
                vec![0.0, PI, PI]
            } else {
                rng.uniform_vec(3, -PI, PI)
            };
            let qd0 = rng.uniform_vec(3, -10.0, 10.0);
            let u = rng.uniform_vec(3, -30.0, 30.0);
            let [eq, eqd, moved] = ms_step_error(&mut d, [&q0, &qd0], &u, 1000);
            worst_q = worst_q.max(eq);
            worst_qd = worst_qd.max(eqd);
            // Not vacuous: the step moves the state well beyond the tolerance.
            assert!(moved > 1e-3);
        }
        println!(
            "1 ms step vs 1e-6 s reference: max |Δq| = {worst_q:.2e} rad, max |Δq̇| = {worst_qd:.2e} rad/s"
        );
        assert!(worst_q < 1e-9, "max |Δq| = {worst_q:e}");
        assert!(worst_qd < 1e-6, "max |Δq̇| = {worst_qd:e}");
    }

    /// One call over h = 0.37 s against 370 calls of 1 ms.
    #[test]
    fn long_step_equals_many_short_ones() {
        let mut rng = Rng::new(29, 0);
        let mut d = paper_arm();
        let mut worst = 0.0f64;
        // Gentle torques, then the paper's torque scale (the arm then spins up to tens of rad/s).
        for umax in [0.5, 0.5, 30.0] {
            let q0 = rng.uniform_vec(3, -3.0, 3.0);
            let qd0 = rng.uniform_vec(3, -3.0, 3.0);
            let u = rng.uniform_vec(3, -umax, umax);
            let (mut q1, mut qd1) = (q0.clone(), qd0.clone());
            d.integrate(&mut q1, &mut qd1, &u, 0.37);
            let (mut q2, mut qd2) = (q0.clone(), qd0.clone());
            for _ in 0..370 {
                d.integrate(&mut q2, &mut qd2, &u, 1e-3);
            }
            worst = worst.max(max_diff(&q1, &q2));
            assert!(max_diff(&q1, &q0) > 0.1);
        }
        println!("h = 0.37 s vs 370 × 1 ms: max |Δq| = {worst:.2e} rad");
        assert!(worst < 1e-9, "max |Δq| = {worst:e}");
    }

    /// u = 0: the paper's arm from a random state, 10 s at h = 1 ms, conserves its kinetic energy.
    #[test]
    fn energy_conserved_without_torque() {
        let mut rng = Rng::new(31, 0);
        let mut d = paper_arm();
        let mut q = rng.uniform_vec(3, -3.0, 3.0);
        let mut qd = rng.uniform_vec(3, -5.0, 5.0);
        let u = [0.0; 3];
        let e0 = d.kinetic_energy(&q, &qd);
        let q_start = q.clone();
        let mut drift = 0.0f64;
        for _ in 0..10_000 {
            d.integrate(&mut q, &mut qd, &u, 1e-3);
            drift = drift.max((d.kinetic_energy(&q, &qd) - e0).abs() / e0);
        }
        println!("KE0 = {e0:.6} J, max relative energy drift over 10 s = {drift:.2e}");
        assert!(drift < 1e-10, "relative drift {drift:e}");
        assert!(max_diff(&q, &q_start) > 1.0, "the arm did move");
    }

    /// d(KE)/dt = uᵀ q̇: the change of KE over a short integration against the trapezoidal
    /// integral of the power.
    #[test]
    fn power_balance() {
        let mut rng = Rng::new(37, 0);
        let h = 1e-5;
        for n in [1, 2, 3, 5, 7] {
            for _ in 0..10 {
                let mut d = random_arm(n, &mut rng);
                let mut q = rng.uniform_vec(n, -3.0, 3.0);
                let mut qd = rng.uniform_vec(n, -5.0, 5.0);
                let u = rng.uniform_vec(n, -30.0, 30.0);
                let power = |qd: &[f64]| u.iter().zip(qd).map(|(a, b)| a * b).sum::<f64>();
                let (e0, p0) = (d.kinetic_energy(&q, &qd), power(&qd));
                d.integrate(&mut q, &mut qd, &u, h);
                let (e1, p1) = (d.kinetic_energy(&q, &qd), power(&qd));
                let de_dt = (e1 - e0) / h;
                let p = 0.5 * (p0 + p1);
                let scale = p0.abs().max(p1.abs()) + u.iter().map(|x| x.abs()).sum::<f64>();
                assert!(
                    (de_dt - p).abs() < 1e-6 * scale,
                    "n = {n}: dKE/dt = {de_dt}, uᵀq̇ = {p}"
                );
            }
        }
    }

    /// Well beyond the paper's regime (|q̇| ≤ 50 rad/s, |u| ≤ 300 N·m) the sub-steps shrink with the
    /// rate of the motion, and a 1 ms step stays within 1e-9 rad of a fine reference.
    #[test]
    fn fast_motion_stays_accurate() {
        let mut rng = Rng::new(41, 0);
        let mut d = paper_arm();
        let mut worst = 0.0f64;
        for _ in 0..20 {
            let q0 = rng.uniform_vec(3, -3.0, 3.0);
            let qd0 = rng.uniform_vec(3, -50.0, 50.0);
            let u = rng.uniform_vec(3, -300.0, 300.0);
            worst = worst.max(ms_step_error(&mut d, [&q0, &qd0], &u, 2000)[0]);
        }
        println!("fast motion, 1 ms step vs 5e-7 s reference: max |Δq| = {worst:.2e} rad");
        assert!(worst < 1e-9, "max |Δq| = {worst:e}");
    }

    #[test]
    fn zero_span_is_identity() {
        let mut d = paper_arm();
        let (mut q, mut qd) = (vec![0.1, 0.2, 0.3], vec![1.0, -2.0, 3.0]);
        d.integrate(&mut q, &mut qd, &[5.0, 5.0, 5.0], 0.0);
        assert_eq!((q, qd), (vec![0.1, 0.2, 0.3], vec![1.0, -2.0, 3.0]));
    }

    #[test]
    fn substep_budget_is_counted_and_enforced() {
        let mut d = paper_arm();
        let (q0, qd0) = (vec![0.1, 0.2, 0.3], vec![1.0, -2.0, 3.0]);
        let (mut q, mut qd) = (q0.clone(), qd0.clone());
        let taken = d.integrate_within(&mut q, &mut qd, &[0.0; 3], 1e-3, usize::MAX);
        assert_eq!(taken, Ok(10), "1 ms in sub-steps of 1e-4 s");
        let (mut q2, mut qd2) = (q0.clone(), qd0.clone());
        assert_eq!(
            d.integrate_within(&mut q2, &mut qd2, &[0.0; 3], 1e-3, 10),
            Ok(10)
        );
        assert_eq!(
            (&q2, &qd2),
            (&q, &qd),
            "a budget that suffices changes nothing"
        );
        let (mut q3, mut qd3) = (q0.clone(), qd0.clone());
        assert_eq!(
            d.integrate_within(&mut q3, &mut qd3, &[0.0; 3], 1e-3, 9),
            Err(9)
        );
    }

    #[test]
    #[should_panic(expected = "must be finite")]
    fn negative_span_panics() {
        let mut d = paper_arm();
        d.integrate(&mut [0.0; 3], &mut [0.0; 3], &[0.0; 3], -1e-3);
    }
}
