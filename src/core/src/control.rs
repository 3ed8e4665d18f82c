//! The allocation loop of the paper's Fig. 3, as one reusable block: from the measured q, q̇ and
//! the reference y_c, w = sat(y_c − h(q)), Δq from an allocator, and the joint torques
//! u = K_w (Δq/Ts − q̇_m) of §IV-B. The native closed loop, the FMU and the C API all call this,
//! so they compute the same numbers.

use crate::alloc::{self, AllocConfig, Allocator, ConfigError, Method};
use crate::kinematics::PlanarArm;
use nalgebra::Vector2;

/// The allocation loop's parameters besides the allocator's own.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerConfig {
    pub method: Method,
    pub lengths: Vec<f64>,
    /// Velocity-loop gain K_w (N·m·s/rad), the same for every joint.
    pub kw: f64,
    pub alloc: AllocConfig,
}

impl Default for ControllerConfig {
    /// The defaults of [`crate::params`], for the paper's arm.
    fn default() -> Self {
        crate::params::defaults(crate::params::DEFAULT_LENGTHS.to_vec())
    }
}

/// What one control sample produced, besides the torques.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SampleInfo {
    /// The end effector h(q) at the measured q.
    pub y: Vector2<f64>,
    /// The saturated reference increment w.
    pub w: Vector2<f64>,
}

pub struct Controller {
    cfg: ControllerConfig,
    arm: PlanarArm,
    allocator: Box<dyn Allocator>,
    dq: Vec<f64>,
    /// The allocator's state and Δq before the sample [`Controller::try_sample`] is taking,
    /// allocated once.
    undo: Vec<f64>,
}

/// Why [`Controller::try_sample`] refused a sample.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct SampleError(pub String);

impl Controller {
    pub fn new(cfg: ControllerConfig) -> Result<Self, ConfigError> {
        let arm = PlanarArm::new(&cfg.lengths).ok_or_else(|| {
            ConfigError(format!(
                "link lengths must be > 0 and ≤ {:e} m, got {:?}",
                crate::kinematics::MAX_LINK_LENGTH,
                cfg.lengths
            ))
        })?;
        crate::params::validate(&cfg, false).map_err(ConfigError)?;
        let allocator = alloc::build(cfg.method, &arm, &cfg.alloc)?;
        let n = arm.n();
        let undo = vec![0.0; allocator.state_len() + n];
        Ok(Self {
            cfg,
            arm,
            allocator,
            dq: vec![0.0; n],
            undo,
        })
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    pub fn n(&self) -> usize {
        self.arm.n()
    }

    pub fn arm(&self) -> &PlanarArm {
        &self.arm
    }

    pub fn allocator(&self) -> &dyn Allocator {
        self.allocator.as_ref()
    }

    pub fn allocator_mut(&mut self) -> &mut dyn Allocator {
        self.allocator.as_mut()
    }

    /// The Δq of the last sample.
    pub fn last_dq(&self) -> &[f64] {
        &self.dq
    }

    /// One sample: torques into `tau` for the measured `q`, `qd` and the reference `y_ref`.
    /// Inputs must be finite (the FMU and C layers check); allocates nothing.
    pub fn sample(
        &mut self,
        q: &[f64],
        qd: &[f64],
        y_ref: &Vector2<f64>,
        tau: &mut [f64],
    ) -> SampleInfo {
        let y = self.arm.forward(q);
        // An unreachable target is aimed at through its nearest reachable point (see there).
        let target = alloc::nearest_reachable(*y_ref, y, self.arm.lengths());
        let w = alloc::saturate_w(
            target - y,
            self.cfg.alloc.w_sat,
            self.cfg.alloc.w_saturation,
        );
        self.allocator.allocate(q, &w, &mut self.dq);
        let ts = self.cfg.alloc.ts;
        for i in 0..self.dq.len() {
            tau[i] = self.cfg.kw * (self.dq[i] / ts - qd[i]);
        }
        SampleInfo { y, w }
    }

    /// [`Controller::sample`], all or nothing: a sample whose τ or Δq would not be finite (a rate
    /// or a gain so large that K_w (Δq/Ts − q̇) overflows) is undone, the controller left as it
    /// was, `tau` unspecified, and refused with the reason. Allocates nothing.
    pub fn try_sample(
        &mut self,
        q: &[f64],
        qd: &[f64],
        y_ref: &Vector2<f64>,
        tau: &mut [f64],
    ) -> Result<SampleInfo, SampleError> {
        let k = self.allocator.state_len();
        self.allocator.save_undo(&mut self.undo[..k]);
        self.undo[k..].copy_from_slice(&self.dq);
        let info = self.sample(q, qd, y_ref, tau);
        let bad = |v: &[f64]| v.iter().position(|x| !x.is_finite());
        let why = if let Some(i) = bad(tau) {
            format!(
                "tau[{}] = {} from Kw = {:e}, dq[{0}] = {:e} and qd[{0}] = {:e}",
                i + 1,
                tau[i],
                self.cfg.kw,
                self.dq[i],
                qd[i]
            )
        } else if let Some(i) = bad(&self.dq) {
            format!("dq[{}] = {}", i + 1, self.dq[i])
        } else if !(info.w.iter().chain(info.y.iter()).all(|x| x.is_finite())) {
            format!("y = {:?}, w = {:?}", info.y.as_slice(), info.w.as_slice())
        } else {
            return Ok(info);
        };
        self.allocator.restore_state(&self.undo[..k]);
        self.dq.copy_from_slice(&self.undo[k..]);
        Err(SampleError(format!(
            "the sample is refused and undone: it would not be finite ({why})"
        )))
    }

    pub fn reset(&mut self) {
        self.allocator.reset();
        self.dq.fill(0.0);
    }

    /// The allocator's internal state followed by the last Δq, for save/restore.
    pub fn state(&self) -> Vec<f64> {
        let k = self.allocator.state_len();
        let mut s = vec![0.0; k + self.dq.len()];
        self.allocator.save_state(&mut s[..k]);
        s[k..].copy_from_slice(&self.dq);
        s
    }

    /// Restores a [`Controller::state`] of a controller with the same configuration; a wrong
    /// length or a non-finite value is refused and changes nothing.
    pub fn set_state(&mut self, s: &[f64]) -> Result<(), ConfigError> {
        let k = self.allocator.state_len();
        if s.len() != k + self.dq.len() {
            return Err(ConfigError(format!(
                "controller state has {} values, got {}",
                k + self.dq.len(),
                s.len()
            )));
        }
        if s[k..].iter().any(|x| !x.is_finite()) {
            return Err(ConfigError("controller state holds a non-finite Δq".into()));
        }
        self.allocator.load_state(&s[..k])?;
        self.dq.copy_from_slice(&s[k..]);
        Ok(())
    }
}

impl Clone for Controller {
    /// A controller of the same configuration in the same state (allocates; not for a hot path).
    fn clone(&self) -> Self {
        let mut c = Controller::new(self.cfg.clone())
            .expect("a configuration that built once builds again");
        c.set_state(&self.state())
            .expect("a state taken from a controller of the same configuration loads");
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sample whose τ would overflow (q̇ = 1e308, or K_w = 1e308) is refused for every method,
    /// and undone: the controller then runs on exactly as a twin that never saw it.
    #[test]
    fn a_sample_that_would_not_be_finite_is_refused_and_undone() {
        for method in Method::ALL {
            for kw in [3.0, 1e308] {
                let cfg = ControllerConfig {
                    method,
                    kw,
                    ..ControllerConfig::default()
                };
                let (mut a, mut twin) = (
                    Controller::new(cfg.clone()).unwrap(),
                    Controller::new(cfg).unwrap(),
                );
                let (q, target) = ([0.3, 0.9, -0.4], Vector2::new(0.5, 0.6));
                let mut tau = [0.0; 3];
                let bad_qd = if kw > 1.0e300 {
                    [100.0; 3]
                } else {
                    [0.0, 1e308, 0.0]
                };
                let e = a.try_sample(&q, &bad_qd, &target, &mut tau).unwrap_err();
                assert!(
                    e.0.contains("not be finite") && e.0.contains("tau["),
                    "{method:?}: {e}"
                );
                if kw > 1.0e300 {
                    continue; // every sample overflows: nothing to compare
                }
                let mut tau2 = [0.0; 3];
                for k in 0..20 {
                    let qd = [0.01 * k as f64; 3];
                    a.try_sample(&q, &qd, &target, &mut tau).unwrap();
                    twin.try_sample(&q, &qd, &target, &mut tau2).unwrap();
                    assert_eq!(
                        tau.map(f64::to_bits),
                        tau2.map(f64::to_bits),
                        "{method:?} {k}"
                    );
                    assert_eq!(a.last_dq(), twin.last_dq());
                }
                assert_eq!(a.state(), twin.state());
            }
        }
    }
}

#[cfg(test)]
mod covariance_tests {
    use super::*;

    /// A filter whose covariance spans many decades (R_square or P0 at the smallest normal
    /// double, which the FMUs' min allows) saves a state that loads back: the clone that
    /// fmi2GetFMUstate makes was refused ("pivot 3 is 0": the Δy variance collapses to 0 next to
    /// variances of 4e-6) before each pivot was judged against its own entry. Found by the fuzzer.
    #[test]
    fn a_covariance_of_widely_spread_variances_loads_back() {
        for method in [Method::Ekf2, Method::Ekf1] {
            let mut cfg = ControllerConfig {
                method,
                ..ControllerConfig::default()
            };
            cfg.alloc.ekf.r_square = f64::MIN_POSITIVE;
            let mut c = Controller::new(cfg).unwrap();
            let mut tau = [0.0; 3];
            for k in 0..20 {
                let q = [0.3, 0.9 + 1e-3 * k as f64, -0.4];
                c.try_sample(&q, &[0.0; 3], &Vector2::new(0.5, 0.6), &mut tau)
                    .unwrap();
                let copy = c.clone();
                assert_eq!(copy.state(), c.state(), "{method:?} at {k}");
            }
        }
    }
}
