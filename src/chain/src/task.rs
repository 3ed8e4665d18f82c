//! The task maps of issue 10: what the allocator steers, as coordinates y of the tip, a residual
//! r = y_ref ⊖ y and the task Jacobian J_t with Δr ≈ −J_t Δq to first order.
//!
//! | task       | y (m)                          | r                         | J_t (rows × n)     |
//! |------------|--------------------------------|---------------------------|--------------------|
//! | `Planar`   | (x, y), m = 2                  | y_ref − y                 | rows x, y of J_v   |
//! | `Position` | (x, y, z), m = 3               | y_ref − y                 | J_v                |
//! | `Pose`     | (x, y, z, qw, qx, qy, qz), m = 7 | (p_ref − p, e_o), 6       | [J_v; L(q_e) J_ω]  |
//!
//! J_v, J_ω are the linear and angular rows of the geometric Jacobian ([`crate::Kinematics`]).
//!
//! # The orientation error
//! With q the tip quaternion and q_ref the target, the error rotation (root axes) is
//! q_e = q_ref ⊗ q⁻¹ = (w_e, v_e) (R_e = R_ref Rᵀ), its sign chosen so that w_e ≥ 0 (s = ±1), and
//!
//! e_o = 2 s v_e = 2 sin(θ/2) n   (θ ∈ [0, π] the angle of R_e, n its axis).
//!
//! Chosen over the rotation vector log(R_ref Rᵀ) = θ n because it needs no trigonometry and no
//! special case at θ = 0 (log needs θ / sin θ there), e_o = 0 exactly when the orientations
//! agree, ‖e_o‖ grows monotonically with θ on [0, π], and its Jacobian below is invertible
//! for every θ < π; at θ = π both forms are ambiguous (the shortest rotation has two
//! directions), a property of SO(3), not of the parametrisation.
//!
//! Its rate: with the tip's angular velocity ω (root axes), q̇ = ½ (0, ω) ⊗ q, so
//! q̇_e = −½ q_e ⊗ (0, ω) and v̇_e = −½ (w_e ω + v_e × ω), hence
//!
//! ė_o = −L ω,  L = |w_e| 1 + [s v_e]×,   det L = |w_e| (w_e² + |v_e|²) = cos(θ/2) > 0 for θ < π,
//!
//! and J_t's orientation rows are L J_ω. At the target L = 1: the rows are the geometric
//! Jacobian's, whose second-order terms ([`crate::Kinematics::hessian_slice`] etc.) the paper's
//! eqs. (13)–(15) use.

use nalgebra::{DMatrix, Matrix3, Quaternion, UnitQuaternion, Vector3};

use crate::Kinematics;
use crate::spatial::skew;

/// The smallest norm of a pose target's quaternion (qw, qx, qy, qz) that
/// [`Task::check_reference`] accepts. Far above the underflow of its squares (1e-154) and far
/// below any quaternion a user means: a unit quaternion rounded to single precision is off by
/// 1e-7 at most.
pub const MIN_QUATERNION_NORM: f64 = 1e-6;
/// The largest: far below the overflow of its squares (1.3e154).
pub const MAX_QUATERNION_NORM: f64 = 1e6;

/// The three tasks of issue 10. The codes are the C API's (`EkaTask`, whose header cbindgen
/// writes from this enum).
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Task {
    /// The tip's x and y in the root frame (m = 2).
    Planar = 0,
    /// The tip's position (m = 3).
    Position = 1,
    /// The tip's position and orientation: x y z qw qx qy qz (m = 7).
    Pose = 2,
}

impl Task {
    pub const ALL: [Task; 3] = [Task::Planar, Task::Position, Task::Pose];

    /// The task of code `code` (`Task::Pose as i32`), if any.
    pub fn from_i32(code: i32) -> Option<Task> {
        Self::ALL.into_iter().find(|t| *t as i32 == code)
    }

    pub fn name(self) -> &'static str {
        match self {
            Task::Planar => "planar",
            Task::Position => "position",
            Task::Pose => "pose",
        }
    }

    pub fn from_name(name: &str) -> Option<Task> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    /// m, the number of task coordinates y (2, 3, 7).
    pub fn output_dim(self) -> usize {
        match self {
            Task::Planar => 2,
            Task::Position => 3,
            Task::Pose => 7,
        }
    }

    /// The number of residual entries and of task-Jacobian rows (2, 3, 6).
    pub fn error_dim(self) -> usize {
        match self {
            Task::Planar => 2,
            Task::Position => 3,
            Task::Pose => 6,
        }
    }

    /// y of the configuration in `kin` into `y` (m entries; the quaternion with qw ≥ 0).
    pub fn output(self, kin: &Kinematics, y: &mut [f64]) {
        assert_eq!(
            y.len(),
            self.output_dim(),
            "y of the {} task has {} entries",
            self.name(),
            self.output_dim()
        );
        let p = kin.tip_position();
        let k = match self {
            Task::Planar => 2,
            _ => 3,
        };
        y[..k].copy_from_slice(&p.as_slice()[..k]);
        if self == Task::Pose {
            let q = kin.tip_quaternion();
            y[3] = q.w;
            y[4] = q.i;
            y[5] = q.j;
            y[6] = q.k;
        }
    }

    /// r = y_ref ⊖ y into `r` (error_dim entries); for the pose, the quaternion of `y_ref` is
    /// normalised first (either sign).
    pub fn residual(self, kin: &Kinematics, y_ref: &[f64], r: &mut [f64]) {
        self.check(y_ref, r.len());
        let p = kin.tip_position();
        let k = self.error_dim().min(3);
        for a in 0..k {
            r[a] = y_ref[a] - p[a];
        }
        if self == Task::Pose {
            let (e, _) = orientation_error(&reference_quaternion(y_ref), &kin.tip_quaternion());
            r[3..6].copy_from_slice(e.as_slice());
        }
    }

    /// J_t (error_dim × n) into `out`, with Δr ≈ −J_t Δq.
    pub fn jacobian(self, kin: &Kinematics, y_ref: &[f64], out: &mut DMatrix<f64>) {
        self.check(y_ref, self.error_dim());
        let n = kin.n();
        assert_eq!(
            out.shape(),
            (self.error_dim(), n),
            "J_t must be {} × {n}",
            self.error_dim()
        );
        let j = kin.jacobian();
        let k = self.error_dim().min(3);
        for i in 0..n {
            for a in 0..k {
                out[(a, i)] = j[(a, i)];
            }
        }
        if self == Task::Pose {
            let (_, l) = orientation_error(&reference_quaternion(y_ref), &kin.tip_quaternion());
            for i in 0..n {
                let w = Vector3::new(j[(3, i)], j[(4, i)], j[(5, i)]);
                let lw = l * w;
                for a in 0..3 {
                    out[(3 + a, i)] = lw[a];
                }
            }
        }
    }

    /// Whether `y_ref` names a target of this task: `output_dim` finite values and, for the
    /// pose, a quaternion whose norm lies in [[`MIN_QUATERNION_NORM`], [`MAX_QUATERNION_NORM`]]
    /// (either sign; it is normalised). A quaternion near zero names no orientation: normalised,
    /// it would be NaN and poison every state it reaches. The message names the entries (1-based,
    /// as the FMUs' `y_ref[i]`).
    pub fn check_reference(self, y_ref: &[f64]) -> Result<(), String> {
        if y_ref.len() != self.output_dim() {
            return Err(format!(
                "y_ref of the {} task has {} entries, got {}",
                self.name(),
                self.output_dim(),
                y_ref.len()
            ));
        }
        if let Some(i) = y_ref.iter().position(|x| !x.is_finite()) {
            return Err(format!("y_ref[{}] = {} is not finite", i + 1, y_ref[i]));
        }
        if self == Task::Pose {
            let q = &y_ref[3..7];
            let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
            if !(MIN_QUATERNION_NORM..=MAX_QUATERNION_NORM).contains(&norm) {
                return Err(format!(
                    "y_ref[4..7] = ({:e}, {:e}, {:e}, {:e}) is no orientation: the target \
                     quaternion's norm {norm:e} is outside [{MIN_QUATERNION_NORM:e}, \
                     {MAX_QUATERNION_NORM:e}]",
                    q[0], q[1], q[2], q[3]
                ));
            }
        }
        Ok(())
    }

    fn check(self, y_ref: &[f64], r_len: usize) {
        assert_eq!(
            y_ref.len(),
            self.output_dim(),
            "y_ref of the {} task has {} entries",
            self.name(),
            self.output_dim()
        );
        assert_eq!(
            r_len,
            self.error_dim(),
            "r of the {} task has {} entries",
            self.name(),
            self.error_dim()
        );
    }
}

fn reference_quaternion(y_ref: &[f64]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(y_ref[3], y_ref[4], y_ref[5], y_ref[6]))
}

/// e_o = 2 s vec(q_ref ⊗ q⁻¹) and L = |w_e| 1 + [s v_e]× (see the module documentation), so
/// that ė_o = −L ω for the angular velocity ω of q (root axes).
pub fn orientation_error(
    q_ref: &UnitQuaternion<f64>,
    q: &UnitQuaternion<f64>,
) -> (Vector3<f64>, Matrix3<f64>) {
    let qe = q_ref * q.inverse();
    let s = if qe.w < 0.0 { -1.0 } else { 1.0 };
    let v = Vector3::new(qe.i, qe.j, qe.k) * s;
    let l = Matrix3::identity() * (qe.w * s) + skew(&v);
    (v * 2.0, l)
}
