//! Allocators: given the measured configuration q and the end-effector increment w = Δy_c wanted
//! over one sample, each returns the joint increment Δq to command over that sample.
//!
//! Every method implements [`Allocator`], so any of them drives the same closed loop, FMU or C
//! API. All of them are built once ([`build`]) with every workspace preallocated: a call to
//! [`Allocator::allocate`] allocates nothing.

mod baselines;
mod ekf;
pub mod linalg2;
mod linalgm;
pub mod task;
mod task_baselines;

pub use ekf::{Ekf, EkfOrder};
pub use task::{JointLimits, PlanarTask, TaskDls, TaskEkf, TaskKinematics};
pub use task_baselines::{TaskBaseline, TaskParts};

use crate::kinematics::PlanarArm;
use nalgebra::Vector2;

/// Which allocator; the discriminants are the values of the FMU's `method` parameter and of the
/// C API, so they never change meaning.
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Method {
    /// The paper's allocator: EKF over (Δq, Δ²q, Δy) with the second-order Taylor model (§III–IV).
    Ekf2 = 0,
    /// The first-order EKF of §II: state (Δq, Δy), model Δy = J Δq.
    Ekf1 = 1,
    /// Moore–Penrose pseudo-inverse, eq. (5).
    PseudoInverse = 2,
    /// Jacobian transpose with Buss's optimal step length.
    JacobianTranspose = 3,
    /// Damped least squares / singular robust inverse, eq. (6), with a fixed damping.
    DlsFixed = 4,
    /// Damped least squares with damping adapted to the smallest singular value.
    DlsAdaptive = 5,
    /// Pseudo-inverse plus a manipulability gradient projected on the null space of J, eq. (7).
    NullSpaceGradient = 6,
}

impl Method {
    pub const ALL: [Method; 7] = [
        Method::Ekf2,
        Method::Ekf1,
        Method::PseudoInverse,
        Method::JacobianTranspose,
        Method::DlsFixed,
        Method::DlsAdaptive,
        Method::NullSpaceGradient,
    ];

    pub fn from_i32(v: i32) -> Option<Method> {
        Method::ALL.into_iter().find(|m| *m as i32 == v)
    }

    /// A short stable name, for tables, CSV headers and command lines ([`crate::params::METHODS`]).
    pub fn name(self) -> &'static str {
        crate::params::METHODS
            .iter()
            .find(|i| i.value == self as i32)
            .map_or("", |i| i.name)
    }

    pub fn from_name(s: &str) -> Option<Method> {
        Method::ALL.into_iter().find(|m| m.name() == s)
    }
}

/// How the saturation / null-space measurement k of eqs. (22)–(23) is formed.
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NullSpaceMode {
    /// The paper read literally: k = k1 [I 0] (I − M⁺M) (1, …, 1, 0, …, 0)ᵀ.
    LiteralM = 0,
    /// Projected on the null space of J: k = k1 (I − J⁺J) 1.
    ProjectJ = 1,
    /// No null-space term: k = 0 (the measurement then only damps Δq).
    Zero = 2,
}

/// The EKF tuning, one value per block (the paper's §IV-A values are the defaults).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EkfTuning {
    /// Process noise Q, diagonal, one value per state block (Δq, Δ²q, Δy); the paper uses
    /// 4·10⁻⁶ for all three.
    pub q: [f64; 3],
    /// Initial covariance, P0 = p0 I.
    pub p0: f64,
    /// Measurement noise of the kinematic model, m1 of eq. (21).
    pub r_model: f64,
    /// Measurement noise of the constraint Δ²q = Δq², m2 of eq. (21).
    pub r_square: f64,
    /// Measurement noise of the saturation / null-space measurement k, m3 of eq. (21).
    pub r_sat: f64,
    /// Diagonal of the reference model F for the Δq, Δ²q and Δy blocks (eq. 20).
    pub f: [f64; 3],
    /// How k is formed.
    pub null_space: NullSpaceMode,
    /// A factor on k1 of eq. (23) (1 in the paper).
    pub k_scale: f64,
    /// Write the rate-saturated Δq back into the estimate v1 (the paper is silent).
    pub clamp_state: bool,
}

impl Default for EkfTuning {
    /// The defaults of [`crate::params`].
    fn default() -> Self {
        AllocConfig::default().ekf
    }
}

/// Everything that defines an allocator besides the arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AllocConfig {
    /// Sampling period Ts (s).
    pub ts: f64,
    /// Largest joint rate q̇_sat (rad/s): every |Δq_i| is kept ≤ q̇_sat Ts.
    pub qd_sat: f64,
    /// The bound on w (m), w_max of eq. (23).
    pub w_sat: f64,
    /// How w is bounded.
    pub w_saturation: WSaturation,
    pub ekf: EkfTuning,
    /// Damping λ of the fixed DLS (m).
    pub dls_lambda: f64,
    /// Adaptive DLS: the damping grows to `dls_lambda_max` as σ_min falls below `dls_sigma_eps`.
    pub dls_lambda_max: f64,
    pub dls_sigma_eps: f64,
    /// Gain of the manipulability gradient in the null-space method (rad per unit of gradient).
    pub gradient_gain: f64,
}

impl Default for AllocConfig {
    /// The defaults of [`crate::params`].
    fn default() -> Self {
        crate::params::defaults(Vec::new()).alloc
    }
}

/// Why an allocator could not be built.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigError(pub String);

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ConfigError {}

impl AllocConfig {
    /// Checks every value against its rule of [`crate::params::REAL`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        // The loop's values are not read: only the allocator's are checked.
        let c = crate::control::ControllerConfig {
            method: Method::Ekf2,
            lengths: Vec::new(),
            kw: 0.0,
            alloc: *self,
        };
        crate::params::validate(&c, true).map_err(ConfigError)
    }
}

/// One allocation method. Built once; `allocate` allocates nothing.
pub trait Allocator: Send {
    fn method(&self) -> Method;

    /// The number of joints n.
    fn n(&self) -> usize;

    /// Δq (into `dq`, n entries) for the measured configuration `q` and the wanted increment
    /// `w`. `w` is used as given; the caller saturates it to w_sat (see [`saturate_w`]). The
    /// result always satisfies |Δq_i| ≤ q̇_sat Ts and is finite for finite inputs.
    fn allocate(&mut self, q: &[f64], w: &Vector2<f64>, dq: &mut [f64]);

    /// Back to the state right after `build`.
    fn reset(&mut self);

    /// The length of the internal state, for FMU state save/restore; 0 for stateless methods.
    fn state_len(&self) -> usize {
        0
    }

    /// Writes the internal state into `out` (exactly [`Allocator::state_len`] entries).
    fn save_state(&self, out: &mut [f64]) {
        debug_assert!(out.is_empty());
    }

    /// Writes what [`Allocator::restore_state`] needs to undo the next sample (exactly
    /// [`Allocator::state_len`] entries, in any layout the allocator reads back itself): by
    /// default [`Allocator::save_state`]. Allocates nothing.
    fn save_undo(&self, out: &mut [f64]) {
        self.save_state(out)
    }

    /// Puts back a state this allocator wrote itself with [`Allocator::save_undo`] or
    /// [`Allocator::save_state`], unchecked (an undo: see `Controller::try_sample`); allocates
    /// nothing.
    fn restore_state(&mut self, state: &[f64]) {
        debug_assert_eq!(state.len(), self.state_len());
    }

    /// Restores a state written by [`Allocator::save_state`] of an allocator of the same method
    /// and n; a wrong length or a non-finite entry is refused and changes nothing.
    fn load_state(&mut self, state: &[f64]) -> Result<(), ConfigError> {
        if state.is_empty() {
            Ok(())
        } else {
            Err(ConfigError(format!(
                "{} keeps no state, got {} values",
                self.method().name(),
                state.len()
            )))
        }
    }
}

/// Builds the allocator `method` for `arm` with `config` (checked by the task forms' one check,
/// `TaskParts::new`).
pub fn build(
    method: Method,
    arm: &PlanarArm,
    config: &AllocConfig,
) -> Result<Box<dyn Allocator>, ConfigError> {
    Ok(match method {
        Method::Ekf2 => Box::new(Ekf::planar(arm.clone(), *config, EkfOrder::Second)?),
        Method::Ekf1 => Box::new(Ekf::planar(arm.clone(), *config, EkfOrder::First)?),
        Method::PseudoInverse
        | Method::JacobianTranspose
        | Method::DlsFixed
        | Method::DlsAdaptive
        | Method::NullSpaceGradient => Box::new(baselines::planar(method, arm, config)?),
    })
}

/// How the "Saturation" block of Fig. 3 bounds w = y_c − y_m.
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WSaturation {
    /// Each component clamped to [−w_sat, w_sat] (a Simulink Saturation block on a vector).
    Componentwise = 0,
    /// The norm bounded by w_sat, the direction kept.
    Norm = 1,
}

/// w = sat(e) by `mode` with the bound `w_sat`.
pub fn saturate_w(e: Vector2<f64>, w_sat: f64, mode: WSaturation) -> Vector2<f64> {
    match mode {
        WSaturation::Norm => {
            let n = e.norm();
            if n > w_sat { e * (w_sat / n) } else { e }
        }
        WSaturation::Componentwise => e.map(|x| x.clamp(-w_sat, w_sat)),
    }
}

/// The point of the workspace nearest to `y_ref`: the workspace of a planar arm of `lengths` is
/// the annulus r_in ≤ |y| ≤ r_out, r_out = Σ l_i, r_in = max(0, 2 max l_i − Σ l_i); a target
/// outside it is moved radially onto it (towards `y` when the target is the base itself and
/// r_in > 0). A reachable target is returned unchanged, bit for bit.
///
/// Why the loop needs it: w = sat(y_ref − y) with the per-component clamp (the default) is not
/// parallel to y_ref − y once both components saturate. For an unreachable target the arm then
/// comes to rest where the *clamped* w is radial, which is the nearest boundary point only for
/// targets on an axis or a diagonal (target (−50, −80): rest at 45°, 0.27 m from the nearest
/// point); and at rest w stays saturated, so k1 of eq. (23) stays at its largest and the
/// null-space term keeps the joints chattering. Aiming at the nearest reachable point removes
/// both: the error then vanishes at that point.
pub fn nearest_reachable(y_ref: Vector2<f64>, y: Vector2<f64>, lengths: &[f64]) -> Vector2<f64> {
    let r_out: f64 = lengths.iter().sum();
    let r_in = (2.0 * lengths.iter().fold(0.0f64, |m, l| m.max(*l)) - r_out).max(0.0);
    let n = y_ref.x.hypot(y_ref.y); // no overflow for |y_ref| up to f64::MAX
    if n > r_out {
        (y_ref / n) * r_out
    } else if n < r_in {
        let dir = if n > 0.0 {
            y_ref / n
        } else if y.norm() > 0.0 {
            y / y.norm()
        } else {
            Vector2::new(1.0, 0.0)
        };
        dir * r_in
    } else {
        y_ref
    }
}

/// Scales `dq` uniformly so that every |Δq_i| ≤ `max_step`, keeping its direction; replaces a
/// non-finite result by zero (a non-finite command must never leave an allocator).
/// Returns the factor applied (1 when nothing was clipped, 0 for a non-finite input).
pub fn clamp_step(dq: &mut [f64], max_step: f64) -> f64 {
    if dq.iter().any(|x| !x.is_finite()) {
        dq.fill(0.0);
        return 0.0;
    }
    let peak = dq.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if peak > max_step {
        let s = max_step / peak;
        dq.iter_mut().for_each(|x| *x *= s);
        s
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn method_codes_round_trip() {
        for m in Method::ALL {
            assert_eq!(Method::from_i32(m as i32), Some(m));
            assert_eq!(Method::from_name(m.name()), Some(m));
        }
        assert_eq!(Method::from_i32(7), None);
        assert_eq!(Method::from_i32(-1), None);
    }

    #[test]
    fn clamp_keeps_direction_and_bound() {
        let mut d = [0.02, -0.005, 0.01];
        let s = clamp_step(&mut d, 0.01);
        assert_eq!(s, 0.5);
        assert_eq!(d, [0.01, -0.0025, 0.005]);
        let mut d = [0.001, f64::NAN, 0.0];
        assert_eq!(clamp_step(&mut d, 0.01), 0.0);
        assert_eq!(d, [0.0; 3]);
        let mut d = [0.001, 0.002];
        assert_eq!(clamp_step(&mut d, 0.01), 1.0);
        assert_eq!(d, [0.001, 0.002]);
    }

    #[test]
    fn w_saturation() {
        let w = saturate_w(Vector2::new(3.0, 4.0), 0.015, WSaturation::Norm);
        assert!((w.norm() - 0.015).abs() < 1e-15);
        assert!((w.x / w.y - 0.75).abs() < 1e-12);
        let w = saturate_w(Vector2::new(3.0, -0.01), 0.015, WSaturation::Componentwise);
        assert_eq!(w, Vector2::new(0.015, -0.01));
        let small = Vector2::new(1e-3, 0.0);
        for m in [WSaturation::Norm, WSaturation::Componentwise] {
            assert_eq!(saturate_w(small, 0.015, m), small);
        }
    }

    #[test]
    fn unreachable_targets_move_to_the_nearest_workspace_point() {
        let l = [0.4; 3];
        let y = Vector2::new(0.3, 0.1);
        for t in [
            Vector2::new(0.3, -0.2),
            Vector2::new(-1.2, 0.0),
            Vector2::zeros(),
        ] {
            assert_eq!(
                nearest_reachable(t, y, &l),
                t,
                "reachable targets are untouched"
            );
        }
        let p = nearest_reachable(Vector2::new(-50.0, -80.0), y, &l);
        assert!((p.norm() - 1.2).abs() < 1e-15);
        assert!((p.y / p.x - 80.0 / 50.0).abs() < 1e-12, "{p:?}");
        let reach: f64 = l.iter().sum();
        assert_eq!(
            nearest_reachable(Vector2::new(3.0, 0.0), y, &l),
            Vector2::new(reach, 0.0)
        );
        // A long first link leaves a hole of radius 2·1.0 − 1.5 = 0.5 around the base.
        let l = [1.0, 0.3, 0.2];
        let p = nearest_reachable(Vector2::new(0.1, 0.0), y, &l);
        assert!((p - Vector2::new(0.5, 0.0)).norm() < 1e-15);
        let p = nearest_reachable(Vector2::zeros(), Vector2::new(0.0, 2.0), &l);
        assert!((p - Vector2::new(0.0, 0.5)).norm() < 1e-15);
        let p = nearest_reachable(Vector2::new(1e300, 1e300), y, &l);
        assert!(p.iter().all(|x| x.is_finite()) && (p.norm() - 1.5).abs() < 1e-12);
    }

    #[test]
    fn config_validation_names_the_field() {
        let mut c = AllocConfig::default();
        assert!(c.validate().is_ok());
        c.ts = 0.0;
        assert!(c.validate().unwrap_err().0.contains("Ts"));
        let mut c = AllocConfig::default();
        c.ekf.r_sat = f64::NAN;
        assert!(c.validate().unwrap_err().0.contains("R_sat"));
        let mut c = AllocConfig::default();
        c.ekf.f[1] = 1.5;
        assert!(c.validate().unwrap_err().0.contains("F[2]"));
    }
}
