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

/// A configuration where the task's Jacobian loses rank: the start of the singular-start checks
/// (paper-notes §12; `reach --singular`).
#[derive(Clone, Debug)]
pub struct SingularStart {
    /// The configuration, inside the limits less the margin asked.
    pub q: Vec<f64>,
    /// u, the left singular vector of σ_min: the direction of the task space (the rows of the
    /// geometric Jacobian that the task uses: x, y; the position; or the position and the
    /// angular velocity) that no joint velocity moves the tip along.
    pub lost: Vec<f64>,
    /// σ_min of those rows at `q`.
    pub sigma_min: f64,
    /// The Newton steps taken.
    pub iterations: usize,
}

/// σ_min of the task's rows of J at the configuration in `kin` (its first `rows`: the planar
/// task's x and y, the position, or all six, as many as the task's error has) and u, its left
/// singular vector.
fn smallest_singular(kin: &Kinematics, rows: usize) -> (f64, Vec<f64>) {
    let j = kin.jacobian();
    let svd = nalgebra::SVD::new(
        nalgebra::DMatrix::from_fn(rows, j.ncols(), |a, i| j[(a, i)]),
        true,
        false,
    );
    let k = (0..svd.singular_values.len())
        .min_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b]))
        .expect("a task has rows");
    let u = svd.u.as_ref().expect("asked for").column(k);
    (svd.singular_values[k], u.iter().copied().collect())
}

/// The singular configuration that Gauss–Newton reaches from `seed`: the roots of
/// F(q, u) = (J(q)ᵀ u, uᵀu − 1), where J is the task rows of the geometric Jacobian and u a left
/// null vector (for m ≤ n, J loses rank exactly where such a u exists). Each step is the
/// minimum-norm solution of DF Δ = −F, DF = [G Jᵀ; 0 2uᵀ] with G_ij = uᵀ ∂J_i/∂q_j (J_i the
/// column i, its derivative the Hessian entry); the singular set is a manifold of (q, u), so the steps converge
/// quadratically near it, whatever its codimension (a redundant arm's is above 1). u starts as
/// the left singular vector of σ_min at the seed; each entry of the step in q is bounded by
/// 0.1 rad or m, and q is kept inside [lower + margin, upper − margin]. Stops when |F| < 1e-15 or
/// after 100 steps: a seed from which the descent meets a limit may end where J keeps its rank
/// (the caller checks `sigma_min`). Not a hot path: it allocates.
pub fn singular_start(chain: &Chain, task: Task, seed: &[f64], margin: f64) -> SingularStart {
    let n = chain.n();
    assert_eq!(
        seed.len(),
        n,
        "the seed has {} entries for {n} joints",
        seed.len()
    );
    let m = task.error_dim();
    let clip = |q: &mut [f64]| {
        for (x, j) in q.iter_mut().zip(chain.joints()) {
            let (lo, hi) = (j.limits.lower, j.limits.upper);
            if lo.is_finite() && hi.is_finite() {
                *x = x.clamp(lo + margin, hi - margin);
            }
        }
    };
    let mut q = seed.to_vec();
    clip(&mut q);
    let mut kin = Kinematics::new(chain);
    kin.update(chain, &q);
    let mut u = smallest_singular(&kin, m).1;
    let mut iterations = 0;
    loop {
        let j = kin.jacobian();
        // F = (Jᵀ u, uᵀu − 1) and DF, (n + 1) × (n + m).
        let mut f = nalgebra::DVector::zeros(n + 1);
        let mut df = nalgebra::DMatrix::zeros(n + 1, n + m);
        for i in 0..n {
            f[i] = (0..m).map(|a| j[(a, i)] * u[a]).sum();
            for jj in 0..n {
                let h = kin.hessian_entry(i, jj);
                df[(i, jj)] = (0..m).map(|a| h[a] * u[a]).sum();
            }
            for a in 0..m {
                df[(i, n + a)] = j[(a, i)];
            }
        }
        f[n] = u.iter().map(|x| x * x).sum::<f64>() - 1.0;
        for a in 0..m {
            df[(n, n + a)] = 2.0 * u[a];
        }
        if f.norm() < 1e-15 || iterations == 100 {
            break;
        }
        let Ok(step) = df.svd(true, true).solve(&(-f), 1e-12) else {
            break;
        };
        for (i, x) in q.iter_mut().enumerate() {
            *x += step[i].clamp(-0.1, 0.1);
        }
        clip(&mut q);
        for (a, x) in u.iter_mut().enumerate() {
            *x += step[n + a];
        }
        kin.update(chain, &q);
        iterations += 1;
    }
    let (sigma_min, lost) = smallest_singular(&kin, m);
    SingularStart {
        q,
        lost,
        sigma_min,
        iterations,
    }
}

/// The target `delta` along the lost direction `lost` from the configuration `q`, the way that
/// brings the tip nearer the root (along a stretched arm, outwards is out of reach). Chosen so
/// that the task's residual at `q` lies along the lost direction of the task Jacobian J_t (to
/// rounding), which a saturation keeping the direction keeps there: the position p + δ u_p, and
/// for the pose a turn of the tip by θ = asin(δ |u_ω|) about u_ω (root axes), since J_t's
/// orientation rows are L J_ω with L = cos(θ/2) 1 + \[v_e\]× and v_e ∥ u_ω (paper-notes §12).
pub fn singular_target(chain: &Chain, task: Task, q: &[f64], lost: &[f64], delta: f64) -> Vec<f64> {
    let mut kin = Kinematics::new(chain);
    kin.update(chain, q);
    let displaced = |d: f64| {
        let mut y = vec![0.0; task.output_dim()];
        task.output(&kin, &mut y);
        let k = task.error_dim().min(3);
        for a in 0..k {
            y[a] += d * lost[a];
        }
        if task == Task::Pose {
            let w = nalgebra::Vector3::new(lost[3], lost[4], lost[5]);
            let s = w.norm();
            let turn = if s > 0.0 {
                nalgebra::UnitQuaternion::from_scaled_axis(w * ((d * s).asin() / s))
            } else {
                nalgebra::UnitQuaternion::identity()
            };
            let r = turn * kin.tip_quaternion();
            let sign = if r.w >= 0.0 { 1.0 } else { -1.0 };
            y[3..7].copy_from_slice(&[sign * r.w, sign * r.i, sign * r.j, sign * r.k]);
        }
        y
    };
    let (a, b) = (displaced(delta), displaced(-delta));
    let norm = |y: &[f64]| {
        y[..task.error_dim().min(3)]
            .iter()
            .map(|x| x * x)
            .sum::<f64>()
    };
    if norm(&a) <= norm(&b) { a } else { b }
}
