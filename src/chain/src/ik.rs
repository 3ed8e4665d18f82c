//! The allocator as a position IK solver (TRAC-IK's protocol, `make bench-ik`): the robot
//! allocator's EKF ([`ChainController`] with [`RobotSettings::defaults`]) iterated on a kinematic
//! plant, q ← q + Δq (Δq applied directly, q̇ = 0 at every sample, no dynamics), from a seed
//! until the pose error is within a tolerance or a wall-clock budget runs out.
//!
//! The error of a configuration is that of the task's residual r at it: the position part's
//! norm (m) and, for the pose task, the orientation angle θ (rad) of R_ref Rᵀ, from
//! |e_o| = 2 sin(θ/2) ([`crate::task`]). Success: both below the tolerance.

use std::time::{Duration, Instant};

use crate::closed_loop::ChainController;
use crate::robot::RobotSettings;
use crate::{Chain, Task};

/// The outcome of one [`PositionIk::solve`].
#[derive(Clone, Debug, PartialEq)]
pub struct IkSolution {
    /// The last configuration: the solution when `success`.
    pub q: Vec<f64>,
    pub success: bool,
    /// Wall-clock time of the solve (s).
    pub seconds: f64,
    /// Samples of the allocator run.
    pub samples: usize,
    /// The position error (m) and orientation angle (rad, 0 without orientation) at `q`.
    pub error: (f64, f64),
}

/// The allocator iterated kinematically; see the module documentation.
pub struct PositionIk {
    task: Task,
    ctl: ChainController,
    /// The controller's state when built, put back at the start of every solve.
    fresh: Vec<f64>,
    q: Vec<f64>,
    zero: Vec<f64>,
    tau: Vec<f64>,
}

/// (position norm, orientation angle) of a residual r of `task`.
fn error_of(task: Task, r: &[f64]) -> (f64, f64) {
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let k = task.error_dim().min(3);
    // |e_o| = 2 sin(θ/2) ≤ 2.
    let o = 2.0 * (0.5 * norm(&r[k..])).min(1.0).asin();
    (norm(&r[..k]), o)
}

impl PositionIk {
    /// The robot allocator of `chain` and `task` with [`RobotSettings::defaults`].
    pub fn new(chain: &Chain, task: Task) -> Result<Self, String> {
        let cfg = RobotSettings::defaults(chain, task).to_config(chain.n())?;
        let ctl = ChainController::new(chain.clone(), task, &cfg).map_err(|e| e.to_string())?;
        let n = chain.n();
        Ok(PositionIk {
            task,
            fresh: ctl.state(),
            ctl,
            q: vec![0.0; n],
            zero: vec![0.0; n],
            tau: vec![0.0; n],
        })
    }

    /// Samples from `seed` towards `y_ref` (the task's output, e.g. x y z qw qx qy qz) until the
    /// error is below `tol` in both parts or `budget` has passed. The filter starts fresh.
    pub fn solve(&mut self, y_ref: &[f64], seed: &[f64], tol: f64, budget: Duration) -> IkSolution {
        let start = Instant::now();
        let task = self.task;
        self.ctl
            .set_state(&self.fresh)
            .expect("the controller's own state");
        self.q.copy_from_slice(seed);
        let mut samples = 0;
        loop {
            // The sample's residual is that of q, before its Δq.
            let ok = self
                .ctl
                .sample(&self.q, &self.zero, y_ref, &mut self.tau)
                .is_ok();
            let error = error_of(task, self.ctl.residual());
            // A refused sample leaves the last residual: no success from it.
            let success = ok && error.0 < tol && error.1 < tol;
            let seconds = start.elapsed().as_secs_f64();
            if success || !ok || seconds >= budget.as_secs_f64() {
                return IkSolution {
                    q: self.q.clone(),
                    success,
                    seconds,
                    samples,
                    error,
                };
            }
            for (q, dq) in self.q.iter_mut().zip(self.ctl.last_dq()) {
                *q += dq;
            }
            samples += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Kinematics;
    use crate::targets::{Rng, uniform_configuration};

    /// Five random reachable targets of the planar arm: every success is real (the FK of the
    /// solution is within the tolerance of the target), and at least one solve succeeds.
    #[test]
    fn successes_on_the_planar_arm_reach_the_target() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../packaging/robots/planar3.urdf"
        );
        let chain = Chain::from_urdf_file(path, "tip").unwrap();
        let task = Task::Planar;
        let mut ik = PositionIk::new(&chain, task).unwrap();
        let mut kin = Kinematics::new(&chain);
        let mut rng = Rng::from_state(7);
        let seed = chain.default_configuration();
        let tol = 1e-5;
        let mut successes = 0;
        for _ in 0..5 {
            let q_star = uniform_configuration(&chain, &mut rng);
            kin.update(&chain, &q_star);
            let mut y_ref = vec![0.0; task.output_dim()];
            task.output(&kin, &mut y_ref);
            // A generous budget: the test is about the answer, never the speed.
            let s = ik.solve(&y_ref, &seed, tol, Duration::from_secs(5));
            if s.success {
                successes += 1;
                kin.update(&chain, &s.q);
                let mut r = vec![0.0; task.error_dim()];
                task.residual(&kin, &y_ref, &mut r);
                let (p, o) = error_of(task, &r);
                assert!(p < tol && o < tol, "claimed success at error ({p}, {o})");
            }
        }
        assert!(successes > 0, "no target reached");
    }
}
