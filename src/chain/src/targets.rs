//! Random reachable targets for a chain: the generator of the closed-loop checks on real robots
//! (examples/reach.rs, tests/python/test_chain_allocator.py) and of the robot benchmarks
//! (src/tools/src/bin/bench-robots.rs), so that both draw the same targets from the same seed.
//!
//! A target is y_ref = FK(q*) for a configuration q* drawn uniformly in the middle 80 % of each
//! joint's limits (|q| ≤ π for a continuous joint), joint 1 first.

use crate::{Chain, Kinematics, Task};

/// The project's one seeded generator (SplitMix64); the targets of seed S are the stream of
/// `Rng::from_state(S)`.
pub use eka_core::rng::Rng;

/// q*: each joint uniform in the middle 80 % of its limits, or in [−π, π) without limits.
pub fn random_configuration(chain: &Chain, rng: &mut Rng) -> Vec<f64> {
    configuration_within(chain, rng, 0.1)
}

/// q* of TRAC-IK's protocol (crate::ik, `make bench-ik`): each joint uniform within its full
/// limits, or in [−π, π) without limits.
pub fn uniform_configuration(chain: &Chain, rng: &mut Rng) -> Vec<f64> {
    configuration_within(chain, rng, 0.0)
}

/// Each joint uniform in its limits less `cut` of their span at either end, joint 1 first.
fn configuration_within(chain: &Chain, rng: &mut Rng, cut: f64) -> Vec<f64> {
    chain
        .joints()
        .iter()
        .map(|j| {
            let (lo, hi) = (j.limits.lower, j.limits.upper);
            if lo.is_finite() && hi.is_finite() {
                let c = cut * (hi - lo);
                rng.uniform(lo + c, hi - c)
            } else {
                rng.uniform(-std::f64::consts::PI, std::f64::consts::PI)
            }
        })
        .collect()
}

/// The next target: (q*, y_ref = the task output at q*), `kin` used as scratch.
pub fn reachable_target(
    chain: &Chain,
    task: Task,
    kin: &mut Kinematics,
    rng: &mut Rng,
) -> (Vec<f64>, Vec<f64>) {
    let q_star = random_configuration(chain, rng);
    kin.update(chain, &q_star);
    let mut y_ref = vec![0.0; task.output_dim()];
    task.output(kin, &mut y_ref);
    (q_star, y_ref)
}
