//! The paper's allocator: an Extended Kalman Filter whose state is the allocation itself. This
//! module holds its rows and its state's format; the filter is [`TaskEkf`] (any task dimension
//! m, module `task`), and the paper's planar allocator is its instance on the planar arm,
//! [`Ekf`] (m = 2). The description below is the planar one.
//!
//! Second order (§III–IV, the default): v = (v1, v2, v3) = (Δq, Δ²q, Δy), dimension 2n + 2.
//! * Prediction, eq. (20): v1 ← f1 v1, v2 ← f2 v2, v3 ← f3 v3 + (1 − f3) w, with the paper's
//!   (f1, f2, f3) = (2/3, 4/9, 1/2), so F is diagonal and P ← F P F + Q is an elementwise scale.
//! * Measurements, eq. (21), each row processed as a scalar (R is diagonal, so the sequential
//!   update equals the batch one with no matrix inverse):
//!   - m1 (2 rows): ½ Σ_j Δq_j H'_j Δq = −J v1 − ½ H v2 + v3, the second-order Taylor model (17)
//!     with its feed-forward from the previously allocated Δq;
//!   - m2 (n rows): 0 = −v1² + v2, the internal relation Δ²q = Δq² (linearised at the prior);
//!   - m3 (n rows): k = v1, the saturation / null-space term of eqs. (22)–(23).
//!
//! First order (§II): v = (Δq, Δy), m1 is 0 = −J v1 + v3 and there is no m2.
//!
//! # Cost
//!
//! Each scalar update is P ← P − (P c)(P c)ᵀ / s, a symmetric rank-one update, so only the lower
//! triangle of P is stored up to date (half the work) and the full matrix is formed only when
//! asked for ([`Ekf::covariance`], the saved state). P c is a symmetric matrix–vector product
//! for the two dense m1 rows and a gather of one or two columns for the 2n sparse m2 and m3
//! rows. A step is therefore (2n + 2) rank-one updates of (2n + 2)²/2 entries, O(n³) with a small
//! constant, and allocates nothing. For the paper's n = 3 (and the first order at n = 3) the
//! same code is instantiated with the dimension as a constant, which lets the compiler unroll
//! every loop.
//!
//! The arithmetic of every entry is that of the straightforward implementation (a dense P
//! updated in full), except where P c reads an entry above the diagonal: it reads its mirror
//! below, which differs from it by rounding. The tests compare every sample of closed-loop runs
//! with the batch update written densely from eqs. (20)–(21) (`batch_reference`).

use super::task::{PlanarTask, TaskEkf};
use super::{AllocConfig, Allocator, ConfigError, Method};
use crate::kinematics::PlanarArm;
use nalgebra::{DMatrix, DVector, Vector2};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EkfOrder {
    First,
    Second,
}

impl EkfOrder {
    /// The allocation method of a filter of this order.
    pub fn method(self) -> Method {
        match self {
            EkfOrder::Second => Method::Ekf2,
            EkfOrder::First => Method::Ekf1,
        }
    }
}

/// The EKF allocator of the paper's planar arm: the filter of any task dimension
/// ([`TaskEkf`]) over the planar kinematics ([`PlanarTask`], m = 2), with the arm's one rate
/// limit on every joint and no joint limits. There is one implementation of the filter; this is
/// its planar instance, behind [`Allocator`] (w a [`Vector2`]).
pub type Ekf = TaskEkf<PlanarTask>;

impl Ekf {
    /// The planar filter for `arm` with `cfg` (checked as every task allocator's).
    pub fn planar(arm: PlanarArm, cfg: AllocConfig, order: EkfOrder) -> Result<Self, ConfigError> {
        TaskEkf::new(PlanarTask::new(arm), cfg, order, None, None)
    }
}

impl Allocator for Ekf {
    fn method(&self) -> Method {
        self.order.method()
    }

    fn n(&self) -> usize {
        self.n
    }

    fn allocate(&mut self, q: &[f64], w: &Vector2<f64>, dq: &mut [f64]) {
        TaskEkf::allocate(self, q, &[w.x, w.y], dq)
    }

    fn reset(&mut self) {
        TaskEkf::reset(self)
    }

    fn state_len(&self) -> usize {
        TaskEkf::state_len(self)
    }

    fn save_state(&self, out: &mut [f64]) {
        TaskEkf::save_state(self, out)
    }

    /// v, P as stored (its lower triangle and the stale entries above it) and the last Δq, three
    /// plain copies: the undo of a sample needs no symmetric P ([`TaskEkf::copy_raw_state`];
    /// [`TaskEkf::save_state`] mirrors P entry by entry, a sixth of a planar step).
    fn save_undo(&self, out: &mut [f64]) {
        self.copy_raw_state(out)
    }

    /// Either layout: both copy P whole, and only its lower triangle is read afterwards.
    fn restore_state(&mut self, s: &[f64]) {
        self.restore_raw_state(s)
    }

    fn load_state(&mut self, s: &[f64]) -> Result<(), ConfigError> {
        TaskEkf::load_state(self, s)
    }
}

pub(super) fn cpu_has_avx() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The index of P(a, b) in the lower triangle of a column-major `dim` × `dim` matrix.
#[inline(always)]
pub(super) fn lower(dim: usize, a: usize, b: usize) -> usize {
    if a >= b { b * dim + a } else { a * dim + b }
}

/// Σ x_i y_i with four partial sums (the reduction is otherwise a chain of dependent additions).
#[inline(always)]
fn dot(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().min(y.len());
    let (x, y) = (&x[..n], &y[..n]);
    let mut acc = [0.0; 4];
    let mut xc = x.chunks_exact(4);
    let mut yc = y.chunks_exact(4);
    for (a, b) in (&mut xc).zip(&mut yc) {
        for l in 0..4 {
            acc[l] += a[l] * b[l];
        }
    }
    let mut tail = 0.0;
    for (a, b) in xc.remainder().iter().zip(yc.remainder()) {
        tail += a * b;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// pc = P c for the symmetric P held in the lower triangle of `p` (`dim` × `dim`).
#[inline(always)]
pub(super) fn symv_lower(dim: usize, p: &[f64], c: &[f64], pc: &mut [f64]) {
    let (p, c, pc) = (&p[..dim * dim], &c[..dim], &mut pc[..dim]);
    pc.fill(0.0);
    for b in 0..dim {
        let col = &p[b * dim + b..(b + 1) * dim];
        let cb = c[b];
        // Below the diagonal, column b adds P(a, b) c_b to pc_a and P(a, b) c_a to pc_b.
        for (o, x) in pc[b + 1..].iter_mut().zip(&col[1..]) {
            *o += x * cb;
        }
        pc[b] += col[0] * cb + dot(&col[1..], &c[b + 1..]);
    }
}

/// P ← P + alpha pc pcᵀ on the lower triangle of `p`.
///
/// Column b is updated in blocks of four rows aligned on multiples of four (rows 4⌊b/4⌋ to
/// 4⌊dim/4⌋), then the last dim mod 4 rows one by one: the up to three rows above the diagonal
/// that the first block covers are stale entries nobody reads, and in exchange every column runs
/// the same aligned blocks with no remainder of its own (a loop over a column's own length pays
/// its bookkeeping and its remainder at every one of the dim columns). Each entry of the lower
/// triangle gets the same P(a, b) + (alpha pc_b) pc_a as an entry-by-entry loop.
#[inline(always)]
pub(super) fn rank1_lower(dim: usize, p: &mut [f64], pc: &[f64], alpha: f64) {
    let (p, pc) = (&mut p[..dim * dim], &pc[..dim]);
    let blocks = dim / 4;
    let (head, tail) = pc.split_at(4 * blocks);
    for b in 0..dim {
        let t = alpha * pc[b];
        let col = &mut p[b * dim..(b + 1) * dim];
        let (ch, ct) = col.split_at_mut(4 * blocks);
        for k in (b / 4)..blocks {
            let x: &mut [f64; 4] = (&mut ch[4 * k..4 * k + 4]).try_into().unwrap();
            let y: &[f64; 4] = head[4 * k..4 * k + 4].try_into().unwrap();
            *x = [
                x[0] + t * y[0],
                x[1] + t * y[1],
                x[2] + t * y[2],
                x[3] + t * y[3],
            ];
        }
        for (x, y) in ct.iter_mut().zip(tail) {
            *x += t * y;
        }
    }
}

/// The offsets (i2, i3) of the Δ²q and Δy blocks and the diagonals of F and Q for n joints and
/// an m-dimensional task (the state is 2n + m long, n + m for the first order).
pub(super) fn layout(
    cfg: &AllocConfig,
    order: EkfOrder,
    n: usize,
    m: usize,
) -> (usize, usize, DVector<f64>, DVector<f64>) {
    let (i2, i3) = match order {
        EkfOrder::Second => (n, 2 * n),
        EkfOrder::First => (n, n),
    };
    let block = |i: usize| {
        if i < n {
            0
        } else if i < i3 {
            1
        } else {
            2
        }
    };
    let f = DVector::from_fn(i3 + m, |i, _| cfg.ekf.f[block(i)]);
    let qn = DVector::from_fn(i3 + m, |i, _| cfg.ekf.q[block(i)]);
    (i2, i3, f, qn)
}

/// [`Rows`] over the fields `v`, `v_prior`, `p` (DVector, DVector, DMatrix) and `pc` of a filter
/// `$s` at state dimension `$dim` (a macro, so that the other fields stay free to borrow).
macro_rules! filter_rows {
    ($s:ident, $dim:expr) => {
        Rows {
            dim: $dim,
            v: $s.v.as_mut_slice(),
            vp: $s.v_prior.as_mut_slice(),
            p: $s.p.as_mut_slice(),
            pc: &mut $s.pc,
        }
    };
}
pub(super) use filter_rows;

/// The filter's estimate, prior, covariance (lower triangle) and P c workspace, borrowed for one
/// step: the rows of eqs. (20)–(21) of [`TaskEkf`].
pub(super) struct Rows<'a> {
    pub dim: usize,
    pub v: &'a mut [f64],
    pub vp: &'a mut [f64],
    pub p: &'a mut [f64],
    pub pc: &'a mut [f64],
}

impl Rows<'_> {
    /// Prediction (20), v ← F v + (0, 0, (1 − f3) w), and P ← F P F + Q on the lower triangle;
    /// the Δy block starts at `i3` and has `w.len()` entries.
    #[inline(always)]
    pub fn predict(&mut self, f: &[f64], qn: &[f64], i3: usize, f3: f64, w: &[f64]) {
        let dim = self.dim;
        let f = &f[..dim];
        let qn = &qn[..dim];
        let v = &mut self.v[..dim];
        let vp = &mut self.vp[..dim];
        for i in 0..dim {
            vp[i] = f[i] * v[i];
        }
        for (r, wr) in w.iter().enumerate() {
            vp[i3 + r] += (1.0 - f3) * wr;
        }
        let p = &mut self.p[..dim * dim];
        for c in 0..dim {
            let fc = f[c];
            let col = &mut p[c * dim + c..(c + 1) * dim];
            for (x, fr) in col.iter_mut().zip(&f[c..]) {
                *x *= fr * fc;
            }
            col[0] += qn[c];
        }
        v.copy_from_slice(vp);
    }

    /// The m1 rows of eq. (21), one per row of `j` (m rows): ff_r = −J_r v1 − ½ H_r v2 + v3_r
    /// (first order: 0 = −J_r v1 + v3_r). `layout` = (n, i2, i3, second order).
    #[inline(always)]
    pub fn model_rows(
        &mut self,
        layout: (usize, usize, usize, bool),
        j: &DMatrix<f64>,
        h: &DMatrix<f64>,
        ff: &[f64],
        r_model: f64,
        row: &mut [f64],
    ) {
        let (n, i2, i3, second) = layout;
        let dim = self.dim;
        for r in 0..j.nrows() {
            let v = &mut self.v[..dim];
            let vp = &self.vp[..dim];
            let row = &mut row[..dim];
            let pc = &mut self.pc[..dim];
            let p = &mut self.p[..dim * dim];
            row.fill(0.0);
            let mut model = vp[i3 + r];
            for i in 0..n {
                row[i] = -j[(r, i)];
                model -= j[(r, i)] * vp[i];
            }
            if second {
                for i in 0..n {
                    row[i2 + i] = -0.5 * h[(r, i)];
                    model -= 0.5 * h[(r, i)] * vp[i2 + i];
                }
            }
            row[i3 + r] = 1.0;
            // Innovation against the running estimate, and s = r + c P cᵀ, over the row's
            // entries in the order of the reference (Δq, Δ²q, Δy).
            let mut dz = ff[r] - model;
            let hi = if second { i2 + n } else { n };
            for i in 0..hi {
                dz -= row[i] * (v[i] - vp[i]);
            }
            dz -= v[i3 + r] - vp[i3 + r];
            symv_lower(dim, p, row, pc);
            let mut s = r_model;
            for i in 0..hi {
                s += row[i] * pc[i];
            }
            s += pc[i3 + r];
            row_update(dim, v, p, pc, dz, s);
        }
    }

    /// m2: 0 = −v1² + v2, linearised at the prior: the row is (−2 v1⁻_i, 1) on (i, i2 + i).
    #[inline(always)]
    pub fn square_rows(&mut self, n: usize, i2: usize, r_square: f64) {
        let dim = self.dim;
        for i in 0..n {
            let v = &mut self.v[..dim];
            let vp = &self.vp[..dim];
            let pc = &mut self.pc[..dim];
            let p = &mut self.p[..dim * dim];
            let a = vp[i];
            let (c0, c1) = (-2.0 * a, 1.0);
            let j2 = i2 + i;
            let model = -a * a + vp[j2];
            let mut dz = -model;
            dz -= c0 * (v[i] - vp[i]);
            dz -= c1 * (v[j2] - vp[j2]);
            // pc_b = P(b, i) c0 + P(b, j2) c1 from the lower triangle, in the three ranges of b
            // where each of the two entries lies in a row or in a column (i < j2).
            for b in 0..i {
                pc[b] = p[b * dim + i] * c0 + p[b * dim + j2] * c1;
            }
            for b in i..j2 {
                pc[b] = p[i * dim + b] * c0 + p[b * dim + j2] * c1;
            }
            for b in j2..dim {
                pc[b] = p[i * dim + b] * c0 + p[j2 * dim + b] * c1;
            }
            let s = r_square + c0 * pc[i] + c1 * pc[j2];
            row_update(dim, v, p, pc, dz, s);
        }
    }

    /// The direction rows of [`super::task::TaskEkf::set_direction_rows`]: for an orthonormal
    /// basis u_1 … u_{m−1} of the complement of w (the columns of the Householder reflection
    /// that maps w to the first axis, but the first), the rows 0 = u_kᵀ J Δq with noise `r`,
    /// linear in the state (innovation −c v against the running estimate). They ask that the
    /// task motion the filter commands be along w; nothing for w = 0 or m = 1.
    #[inline(always)]
    pub fn direction_rows(
        &mut self,
        n: usize,
        j: &DMatrix<f64>,
        w: &[f64],
        r: f64,
        row: &mut [f64],
    ) {
        let m = w.len();
        let norm = w.iter().map(|x| x * x).sum::<f64>().sqrt();
        if m < 2 || !(norm > 0.0 && norm.is_finite()) {
            return;
        }
        // v = ŵ + sign(ŵ_0) e_0, H = I − 2 v vᵀ / (vᵀ v): H's columns 1 … m−1 are orthonormal
        // and orthogonal to w (H w ∝ e_0), and the sign keeps vᵀ v ≥ 1 away from cancellation.
        let mut v = [0.0; MAX_DIRECTION_M];
        for (x, wi) in v.iter_mut().zip(w) {
            *x = wi / norm;
        }
        v[0] += if v[0] >= 0.0 { 1.0 } else { -1.0 };
        let vv: f64 = v[..m].iter().map(|x| x * x).sum();
        let dim = self.dim;
        for k in 1..m {
            // u = H e_k = e_k − 2 v_k v / vᵀv
            let mut u = [0.0; MAX_DIRECTION_M];
            for (i, x) in u[..m].iter_mut().enumerate() {
                *x = -2.0 * v[k] * v[i] / vv;
            }
            u[k] += 1.0;
            let row = &mut row[..dim];
            row.fill(0.0);
            let mut cv = 0.0;
            for i in 0..n {
                let mut c = 0.0;
                for (t, ut) in u[..m].iter().enumerate() {
                    c += ut * j[(t, i)];
                }
                row[i] = c;
                cv += c * self.v[i];
            }
            let (p, pc) = (&mut self.p[..dim * dim], &mut self.pc[..dim]);
            symv_lower(dim, p, row, pc);
            let mut s = r;
            for i in 0..n {
                s += row[i] * pc[i];
            }
            row_update(dim, &mut self.v[..dim], p, pc, -cv, s);
        }
    }

    /// A row e_i (P c is column i) with innovation `dz` and noise `r`: the m3 rows, and the
    /// joint-limit rows of [`super::task::JointLimits`]. Those are processed outside the
    /// filter's compiled step, at a run-time dimension: the shipped arms' dimensions (20, 15)
    /// are still dispatched to code compiled for them and for AVX (where the dimension is known,
    /// the match folds away). The same numbers either way (no fused multiply–add).
    #[inline(always)]
    pub fn unit_row(&mut self, i: usize, dz: f64, r: f64) {
        match self.dim {
            20 => self.unit_row_fixed::<20>(i, dz, r),
            15 => self.unit_row_fixed::<15>(i, dz, r),
            _ => self.unit_row_at::<0>(i, dz, r),
        }
    }

    #[inline(always)]
    fn unit_row_fixed<const D: usize>(&mut self, i: usize, dz: f64, r: f64) {
        #[cfg(target_arch = "x86_64")]
        if cpu_has_avx() {
            // SAFETY: the CPU has AVX.
            unsafe { self.unit_row_avx::<D>(i, dz, r) };
            return;
        }
        self.unit_row_at::<D>(i, dz, r)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn unit_row_avx<const D: usize>(&mut self, i: usize, dz: f64, r: f64) {
        self.unit_row_at::<D>(i, dz, r)
    }

    /// [`Rows::unit_row`] at the compile-time dimension `D` (0: run time), for a caller that
    /// knows it.
    #[inline(always)]
    pub fn unit_row_at<const D: usize>(&mut self, i: usize, dz: f64, r: f64) {
        let dim = if D == 0 { self.dim } else { D };
        let v = &mut self.v[..dim];
        let pc = &mut self.pc[..dim];
        let p = &mut self.p[..dim * dim];
        for (b, o) in pc[..i].iter_mut().enumerate() {
            *o = p[b * dim + i];
        }
        pc[i..].copy_from_slice(&p[i * dim + i..(i + 1) * dim]);
        let s = r + 1.0 * pc[i];
        row_update(dim, v, p, pc, dz, s);
    }
}

/// The end of every row of the filter, with P c in `pc` and s = r + c P cᵀ: v ← v + (dz / s) P c
/// and the lower triangle of P ← P − (P c)(P c)ᵀ / s.
#[inline(always)]
fn row_update(dim: usize, v: &mut [f64], p: &mut [f64], pc: &[f64], dz: f64, s: f64) {
    let gain = dz / s;
    for (x, y) in v.iter_mut().zip(pc.iter()) {
        *x += gain * y;
    }
    rank1_lower(dim, p, pc, -1.0 / s);
}

/// The largest task dimension the direction rows take (the pose task's error has 6).
pub const MAX_DIRECTION_M: usize = 8;

/// The length of a filter's state: v (d), P in full (d²), the last Δq (n).
pub(super) fn filter_state_len(d: usize, n: usize) -> usize {
    d + d * d + n
}

/// A filter's state into `out`: v, then P in full (column-major, symmetric, from the lower
/// triangle `p` keeps), then the last Δq: [`TaskEkf::save_state`].
pub(super) fn save_filter(v: &[f64], p: &[f64], last_dq: &[f64], out: &mut [f64]) {
    let d = v.len();
    out[..d].copy_from_slice(v);
    for b in 0..d {
        for a in 0..d {
            out[d + b * d + a] = p[lower(d, a, b)];
        }
    }
    out[d + d * d..].copy_from_slice(last_dq);
}

/// Whether `p` (d × d, column-major) is a covariance a filter can hold: symmetric to rounding
/// (|P_ab − P_ba| ≤ 1e-9 of the largest diagonal entry; [`save_filter`] writes it exactly
/// symmetric), with a positive diagonal entry, and positive semi-definite to rounding: its
/// smallest eigenvalue is at least −1e-9 of the largest diagonal entry. The tolerance is the
/// matrix's scale, not each entry's: a filter holds variances of widely different sizes, and
/// the update P − K H P leaves a collapsed direction (R_square at 1e-308) at the rounding of the
/// largest ones (a pivot of −7e-40 beside variances of 4e-6). A forged P of zeros would freeze
/// the filter's gain, one of −1e3 turn it around; both are refused. Allocates (a load, not a
/// step).
fn check_covariance(p: &[f64], d: usize) -> Result<(), String> {
    let scale = (0..d).map(|k| p[k * d + k]).fold(0.0, f64::max);
    if scale <= 0.0 {
        return Err("the covariance P has no positive diagonal entry".into());
    }
    for b in 0..d {
        for a in 0..b {
            if (p[b * d + a] - p[a * d + b]).abs() > 1e-9 * scale {
                return Err(format!(
                    "the covariance P is not symmetric (entries {a}, {b})"
                ));
            }
        }
    }
    let lowest = DMatrix::from_column_slice(d, d, p)
        .symmetric_eigenvalues()
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    if lowest.is_nan() || lowest < -1e-9 * scale {
        return Err(format!(
            "the covariance P is not positive semi-definite (an eigenvalue of {lowest:e}, the \
             largest variance {scale:e})"
        ));
    }
    Ok(())
}

/// Restores a state written by [`save_filter`] (P is taken whole; only its lower triangle is
/// read afterwards); a wrong length or a non-finite value is refused and changes nothing.
pub(super) fn load_filter(
    s: &[f64],
    v: &mut [f64],
    p: &mut [f64],
    last_dq: &mut [f64],
    what: &str,
) -> Result<(), ConfigError> {
    let d = v.len();
    let len = filter_state_len(d, last_dq.len());
    if s.len() != len {
        return Err(ConfigError(format!(
            "{what} state has {len} values, got {}",
            s.len()
        )));
    }
    if s.iter().any(|x| !x.is_finite()) {
        return Err(ConfigError("state holds a non-finite value".into()));
    }
    check_covariance(&s[d..d + d * d], d).map_err(|e| ConfigError(format!("{what} state: {e}")))?;
    restore_filter(s, v, p, last_dq);
    Ok(())
}

/// Copies a filter state (v, P whole, the last Δq) back, unchecked: the tail of [`load_filter`],
/// and the undo of a sample, which puts back what the filter itself held.
pub(super) fn restore_filter(s: &[f64], v: &mut [f64], p: &mut [f64], last_dq: &mut [f64]) {
    let (d, pp) = (v.len(), p.len());
    v.copy_from_slice(&s[..d]);
    p.copy_from_slice(&s[d..d + pp]);
    last_dq.copy_from_slice(&s[d + pp..]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::alloc::linalg2::project_null;
    use crate::alloc::task::TaskKinematics;
    use crate::alloc::{EkfTuning, NullSpaceMode, clamp_step};
    use crate::kinematics::KinematicsWorkspace;

    use crate::rng::Rng;

    /// How `batch_reference` projects on a null space for k of eqs. (22)–(23).
    #[derive(Clone, Copy, PartialEq)]
    enum Projector {
        /// An independent dense pseudo-inverse (nalgebra's SVD).
        Dense,
        /// The filter's own `linalg2::project_null` (2 × 2 Gram inverse): near a singularity the
        /// two differ by the conditioning of J (1e-10 at σ_min ≈ 1e-5), not by a mistake, so a
        /// check of the update itself along a closed loop through the folded start uses this.
        Shared,
    }

    /// The batch EKF update written densely from eqs. (20)–(21): the sequential, sparse update
    /// of `Ekf::allocate` must give the same estimate and covariance.
    fn batch_reference(
        e: &Ekf,
        v0: &DVector<f64>,
        p0: &DMatrix<f64>,
        q: &[f64],
        w: &Vector2<f64>,
        projector: Projector,
    ) -> (DVector<f64>, DMatrix<f64>) {
        let n = e.n;
        let dim = e.dim();
        let second = e.order == EkfOrder::Second;
        let c = &e.parts.cfg.ekf;
        let mut kin = KinematicsWorkspace::new(n);
        e.parts.kin.arm().update(q, &mut kin);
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
        let k1 = c.k_scale * w.norm() / e.parts.cfg.w_sat * e.parts.cfg.qd_sat * e.parts.cfg.ts;
        let ones = DVector::from_element(n, 1.0);
        let kv = match c.null_space {
            NullSpaceMode::ProjectJ if projector == Projector::Shared => {
                let mut x = vec![1.0; n];
                project_null(&j, &mut x);
                DVector::from_vec(x) * k1
            }
            NullSpaceMode::LiteralM if projector == Projector::Shared => {
                let mut m = DMatrix::zeros(2, 2 * n);
                m.view_mut((0, 0), (2, n)).copy_from(&j);
                m.view_mut((0, n), (2, n)).copy_from(&h);
                let mut x: Vec<f64> = (0..2 * n).map(|i| if i < n { 1.0 } else { 0.0 }).collect();
                project_null(&m, &mut x);
                DVector::from_column_slice(&x[..n]) * k1
            }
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
        let mut rng = Rng::new(3, 0);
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
                    let mut e = Ekf::planar(arm, cfg, order).unwrap();
                    // A non-trivial estimate, covariance and last Δq (small, so no clamping).
                    let dim = e.dim();
                    let a = DMatrix::from_fn(dim, dim, |_, _| rng.uniform(-1.0, 1.0));
                    e.p.copy_from(
                        &((&a * a.transpose()) * 1e-6 + DMatrix::identity(dim, dim) * 1e-6),
                    );
                    e.v = DVector::from_fn(dim, |_, _| rng.uniform(-1e-3, 1e-3));
                    for x in e.last_dq.iter_mut() {
                        *x = rng.uniform(-1e-3, 1e-3);
                    }
                    let (v0, p0) = (e.v.clone(), e.covariance());
                    let q: Vec<f64> = (0..n).map(|_| rng.uniform(-3.0, 3.0)).collect();
                    let w = Vector2::new(rng.uniform(-0.005, 0.005), rng.uniform(-0.005, 0.005));
                    let (v_ref, p_ref) = batch_reference(&e, &v0, &p0, &q, &w, Projector::Dense);
                    let mut dq = vec![0.0; n];
                    Allocator::allocate(&mut e, &q, &w, &mut dq);
                    let dv = (&e.v - &v_ref).abs().max();
                    let dp = (&e.covariance() - &p_ref).abs().max();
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
            let mut e = Ekf::planar(arm.clone(), cfg, order).unwrap();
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
                Allocator::allocate(&mut e, q, &w, &mut dq);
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
        let mut e = Ekf::planar(arm, AllocConfig::default(), EkfOrder::Second).unwrap();
        let mut dq = [0.0; 3];
        let q = [0.3, 1.0, -0.5];
        let w = Vector2::new(0.004, -0.002);
        for _ in 0..10 {
            Allocator::allocate(&mut e, &q, &w, &mut dq);
        }
        let mut s = vec![0.0; e.state_len()];
        e.save_state(&mut s);
        let mut a = [0.0; 3];
        Allocator::allocate(&mut e, &q, &w, &mut a);
        e.load_state(&s).unwrap();
        let mut b = [0.0; 3];
        Allocator::allocate(&mut e, &q, &w, &mut b);
        assert_eq!(a, b, "restored state replays to the bit");
        assert!(e.load_state(&s[1..]).is_err());
        let mut bad = s.clone();
        bad[3] = f64::NAN;
        assert!(e.load_state(&bad).is_err());
        e.reset();
        let fresh = Ekf::planar(
            PlanarArm::new(&[0.4; 3]).unwrap(),
            AllocConfig::default(),
            EkfOrder::Second,
        )
        .unwrap();
        assert_eq!(e.v, fresh.v);
        assert_eq!(e.p, fresh.p);
    }

    /// A loaded state's P must be a covariance: with no positive variance, not symmetric, or
    /// symmetric with positive variances but an eigenvalue far below zero, it is refused with
    /// the reason, and the filter keeps its state.
    #[test]
    fn a_loaded_covariance_must_be_one() {
        let arm = PlanarArm::new(&[0.4; 3]).unwrap();
        let mut e = Ekf::planar(arm, AllocConfig::default(), EkfOrder::Second).unwrap();
        let (q, w) = ([0.3, 1.0, -0.5], Vector2::new(0.004, -0.002));
        let mut dq = [0.0; 3];
        for _ in 0..10 {
            Allocator::allocate(&mut e, &q, &w, &mut dq);
        }
        let mut s = vec![0.0; e.state_len()];
        e.save_state(&mut s);
        let d = e.dim();
        // Entry (a, b) of P in the state (column-major, after v).
        let at = |a: usize, b: usize| d + b * d + a;
        let largest = (0..d).map(|k| s[at(k, k)]).fold(0.0, f64::max);
        let mut zeros = s.clone();
        (0..d * d).for_each(|k| zeros[d + k] = 0.0);
        let mut negative = s.clone();
        (0..d).for_each(|k| negative[at(k, k)] = -1e3);
        let mut skew = s.clone();
        skew[at(0, 1)] += 1e-3 * largest;
        let mut indefinite = s.clone();
        indefinite[at(0, 1)] = 10.0 * largest;
        indefinite[at(1, 0)] = 10.0 * largest;
        let cases = [
            (zeros, "no positive diagonal entry"),
            (negative, "no positive diagonal entry"),
            (skew, "not symmetric"),
            (indefinite, "not positive semi-definite"),
        ];
        let mut now = vec![0.0; s.len()];
        for (bad, reason) in cases {
            let err = e.load_state(&bad).unwrap_err().to_string();
            assert!(err.contains(reason), "{err}");
            e.save_state(&mut now);
            assert_eq!(now, s, "a refused load changed the filter");
        }
        assert!(e.load_state(&s).is_ok());
    }

    /// The increment h(q + Δq) − h(q) the EKF realises at a regular configuration after 500
    /// samples of the constant w it returns alongside.
    fn settled_increment(cfg: AllocConfig) -> (Vector2<f64>, Vector2<f64>) {
        let arm = PlanarArm::new(&[0.4; 3]).unwrap();
        let mut e = Ekf::planar(arm.clone(), cfg, EkfOrder::Second).unwrap();
        let q = [0.4, 1.2, 0.9];
        let w = Vector2::new(0.002, -0.001);
        let mut dq = [0.0; 3];
        for _ in 0..500 {
            Allocator::allocate(&mut e, &q, &w, &mut dq);
        }
        let mut qn = q;
        for i in 0..3 {
            qn[i] += dq[i];
        }
        (arm.forward(&qn) - arm.forward(&q), w)
    }

    /// At a regular configuration with a constant w, no null-space pull and a model measurement
    /// far more trusted than the priors, the EKF becomes an exact second-order inverse: the
    /// realised h(q + Δq) − h(q) equals w. (With Δ²q = Δq² trusted only as much as the paper
    /// does, the filter meets the model partly through v2 alone, which no joint motion realises.)
    #[test]
    fn tight_model_makes_an_exact_inverse() {
        let mut cfg = AllocConfig::default();
        cfg.ekf = EkfTuning {
            null_space: NullSpaceMode::Zero,
            r_model: 1e-12,
            r_square: 1e-12,
            q: [4e-6, 4e-6, 1e-12],
            ..cfg.ekf
        };
        let (dy, w) = settled_increment(cfg);
        let err = (dy - w).norm() / w.norm();
        assert!(err < 1e-3, "relative error {err:e}, Δy = {dy:?}");
    }

    /// With the paper's weights the EKF is a regularised inverse: the realised Δy is shorter than
    /// w and bent towards the better-conditioned direction of J, as damped least squares is.
    /// (This is what makes the path error of the closed loop; docs/paper-notes.md.)
    #[test]
    fn paper_weights_regularise_like_damped_least_squares() {
        let mut cfg = AllocConfig::default();
        cfg.ekf.null_space = NullSpaceMode::Zero;
        let (dy, w) = settled_increment(cfg);
        let cos = dy.dot(&w) / (dy.norm() * w.norm());
        assert!(dy.norm() < w.norm(), "|Δy| = {} ≥ |w|", dy.norm());
        assert!(cos < 0.99 && cos > 0.5, "direction cosine {cos}");
    }

    /// `batch_reference` at every sample of closed loops (the paper's folded start with the arm's
    /// dynamics, larger arms with an ideal velocity loop, one with `clamp_state`): from the
    /// filter's own estimate, covariance and last Δq, the sequential update must give the batch
    /// update's v and P, and Δq must be v1 rate-clipped, which the next sample's feed-forward
    /// then uses. This covers what the multi-step loops add to one update: w saturated (k1 at its
    /// largest) and small, Δq clipped, the state carried over thousands of samples, n up to 15
    /// (the run-time-dimension and AVX steps).
    #[test]
    fn sequential_update_equals_batch_update_over_closed_loops() {
        use crate::alloc::saturate_w;
        use crate::dynamics::ArmDynamics;
        use std::f64::consts::PI;
        let cases = [
            (
                EkfOrder::Second,
                NullSpaceMode::ProjectJ,
                3,
                true,
                false,
                6000,
            ),
            (
                EkfOrder::First,
                NullSpaceMode::ProjectJ,
                3,
                true,
                false,
                6000,
            ),
            (
                EkfOrder::Second,
                NullSpaceMode::LiteralM,
                3,
                true,
                false,
                3000,
            ),
            (
                EkfOrder::Second,
                NullSpaceMode::ProjectJ,
                3,
                true,
                true,
                3000,
            ),
            (
                EkfOrder::Second,
                NullSpaceMode::ProjectJ,
                7,
                false,
                false,
                3000,
            ),
            (EkfOrder::First, NullSpaceMode::Zero, 7, false, false, 3000),
            (
                EkfOrder::Second,
                NullSpaceMode::ProjectJ,
                15,
                false,
                false,
                1500,
            ),
        ];
        for (order, ns, n, dynamic, clamp_state, steps) in cases {
            let lengths = vec![1.2 / n as f64; n];
            let arm = PlanarArm::new(&lengths).unwrap();
            let mut cfg = AllocConfig::default();
            cfg.ekf.null_space = ns;
            cfg.ekf.clamp_state = clamp_state;
            if clamp_state {
                // A tight rate bound, so that Δq is clipped and the clipped Δq written back.
                cfg.qd_sat = 1.0;
            }
            let mut e = Ekf::planar(arm.clone(), cfg, order).unwrap();
            let mut q: Vec<f64> = (0..n).map(|i| if i == 0 { 0.0 } else { PI }).collect();
            let target = Vector2::new(-1.2 * 0.9, 0.2);
            let mut dynamics = ArmDynamics::new(&lengths, 3.39).unwrap();
            let (mut qd, mut dq, mut tau) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            let (mut worst_v, mut worst_p, mut worst_dq) = (0.0f64, 0.0f64, 0.0f64);
            let (mut clipped, mut moved) = (0, 0.0f64);
            for _ in 0..steps {
                let w = saturate_w(target - arm.forward(&q), cfg.w_sat, cfg.w_saturation);
                let (v0, p0) = (e.v.clone(), e.covariance());
                let (mut v_ref, p_ref) = batch_reference(&e, &v0, &p0, &q, &w, Projector::Shared);
                let mut dq_ref: Vec<f64> = v_ref.as_slice()[..n].to_vec();
                let factor = clamp_step(&mut dq_ref, cfg.qd_sat * cfg.ts);
                if factor != 1.0 {
                    clipped += 1;
                    if clamp_state {
                        v_ref.rows_mut(0, n).copy_from_slice(&dq_ref);
                    }
                }
                Allocator::allocate(&mut e, &q, &w, &mut dq);
                let dv = (&e.v - &v_ref).abs().max();
                worst_v = worst_v.max(dv);
                worst_p = worst_p.max((&e.covariance() - &p_ref).abs().max());
                for i in 0..n {
                    worst_dq = worst_dq
                        .max((dq[i] - dq_ref[i]).abs())
                        .max((e.last_dq[i] - dq_ref[i]).abs());
                    moved = moved.max(dq[i].abs());
                }
                if dynamic {
                    for i in 0..n {
                        tau[i] = 3.0 * (dq[i] / cfg.ts - qd[i]);
                    }
                    dynamics.integrate(&mut q, &mut qd, &tau, cfg.ts);
                } else {
                    for i in 0..n {
                        q[i] += dq[i];
                    }
                }
            }
            let tag = format!("{order:?} {ns:?} n = {n} clamp_state = {clamp_state}");
            println!(
                "{tag}: |Δv| ≤ {worst_v:.1e}, |ΔP| ≤ {worst_p:.1e}, |Δq| ≤ {worst_dq:.1e}, \
                 {clipped} of {steps} clipped"
            );
            assert!(moved > 1e-4, "{tag}: the loop hardly moved ({moved:e})");
            assert!(
                !clamp_state || clipped > 100,
                "{tag}: Δq was hardly clipped"
            );
            assert!(
                worst_v <= 1e-15 && worst_p <= 1e-18 && worst_dq <= 1e-15,
                "{tag}: |Δv| = {worst_v:e}, |ΔP| = {worst_p:e}, |Δq| = {worst_dq:e}"
            );
        }
    }

    /// The AVX build of the step and the baseline one compute the same bits (and the
    /// compile-time n = 3 path the same as the run-time one).
    #[test]
    fn avx_and_fixed_size_paths_are_bit_identical() {
        for (order, n) in [
            (EkfOrder::Second, 7),
            (EkfOrder::First, 9),
            (EkfOrder::Second, 3),
            (EkfOrder::First, 3),
        ] {
            let arm = PlanarArm::new(&vec![1.2 / n as f64; n]).unwrap();
            let cfg = AllocConfig::default();
            let mut a = Ekf::planar(arm.clone(), cfg, order).unwrap();
            let mut b = Ekf::planar(arm.clone(), cfg, order).unwrap();
            b.avx = false;
            let mut q: Vec<f64> = (0..n).map(|i| 0.2 + 0.5 * i as f64).collect();
            let (mut da, mut db) = (vec![0.0; n], vec![0.0; n]);
            let target = Vector2::new(-0.9, 0.3);
            for _ in 0..500 {
                let w =
                    crate::alloc::saturate_w(target - arm.forward(&q), cfg.w_sat, cfg.w_saturation);
                Allocator::allocate(&mut a, &q, &w, &mut da);
                if n == 3 {
                    // `allocate` with the run-time-dimension step forced.
                    TaskKinematics::update(&mut b.parts.kin, &q, &mut b.j, &mut b.h);
                    b.step::<0>(&[w.x, w.y]);
                    db.copy_from_slice(&b.v.as_slice()[..n]);
                    clamp_step(&mut db, cfg.qd_sat * cfg.ts);
                    b.last_dq.copy_from_slice(&db);
                } else {
                    Allocator::allocate(&mut b, &q, &w, &mut db);
                }
                assert_eq!(da, db, "{order:?} n = {n}");
                for i in 0..n {
                    q[i] += da[i];
                }
            }
            assert_eq!(a.v, b.v);
            assert_eq!(a.p, b.p);
        }
    }
}
