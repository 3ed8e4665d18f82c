//! The singular starts of `eka_chain::targets` (paper-notes §12): Newton's method on σ_min finds
//! an exactly singular configuration inside the limits, its lost direction is J's left null
//! vector, and the target along it puts the task's residual on the lost direction of J_t.

use eka_chain::targets::{singular_start, singular_target};
use eka_chain::{Chain, Kinematics, Task};
use nalgebra::DMatrix;

fn shipped(name: &str, tip: &str) -> Chain {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../packaging/robots/").to_string() + name;
    Chain::from_urdf_file(&path, tip).expect("a shipped URDF")
}

/// |Jᵀ u| for the task rows of the geometric Jacobian at q.
fn left_null_residual(chain: &Chain, task: Task, q: &[f64], u: &[f64]) -> f64 {
    let mut kin = Kinematics::new(chain);
    kin.update(chain, q);
    let j = kin.jacobian();
    (0..chain.n())
        .map(|i| {
            (0..task.error_dim())
                .map(|a| j[(a, i)] * u[a])
                .sum::<f64>()
                .powi(2)
        })
        .sum::<f64>()
        .sqrt()
}

fn inside(chain: &Chain, q: &[f64], margin: f64) -> bool {
    q.iter().zip(chain.joints()).all(|(x, j)| {
        !(j.limits.lower.is_finite() && j.limits.upper.is_finite())
            || (*x >= j.limits.lower + margin - 1e-15 && *x <= j.limits.upper - margin + 1e-15)
    })
}

#[test]
fn the_descent_finds_the_pandas_stretched_elbow_from_the_midpoints() {
    let chain = shipped("panda.urdf", "panda_hand_tcp");
    let s = singular_start(&chain, Task::Pose, &chain.default_configuration(), 0.01);
    assert!(s.sigma_min < 1e-13, "σ_min {:e}", s.sigma_min);
    assert!(inside(&chain, &s.q, 0.01));
    // The elbow's offsets (a = ±0.0825 m, links of 0.316 and 0.384 m) put the stretch there.
    let stretched = -((0.0825f64 / 0.316).atan() + (0.0825f64 / 0.384).atan());
    assert!(
        (s.q[3] - stretched).abs() < 1e-6,
        "q4 = {} against {stretched}",
        s.q[3]
    );
    let norm: f64 = s.lost.iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!((norm - 1.0).abs() < 1e-12);
    assert!(left_null_residual(&chain, Task::Pose, &s.q, &s.lost) < 1e-12);
}

#[test]
fn the_descent_reaches_a_singularity_of_the_ur5s_position_task_inside_the_limits() {
    let chain = shipped("ur5.urdf", "tool0");
    for seed in [vec![0.0; 6], chain.default_configuration()] {
        let s = singular_start(&chain, Task::Position, &seed, 0.01);
        assert!(s.sigma_min < 1e-13, "σ_min {:e} from {seed:?}", s.sigma_min);
        assert!(inside(&chain, &s.q, 0.01));
        assert!(left_null_residual(&chain, Task::Position, &s.q, &s.lost) < 1e-12);
        // The elbow (joint 3) stretched: the singularity of the position task.
        assert!(s.q[2].abs() < 1e-6, "q3 = {}", s.q[2]);
    }
}

/// The residual r = y_ref ⊖ y at the start lies along the lost direction of the task Jacobian
/// J_t (with the orientation rows L J_ω), its position part is 0.1 u_p, and the tip is sent
/// towards the root.
#[test]
fn the_singular_target_puts_the_residual_on_the_lost_direction_of_the_task_jacobian() {
    for (urdf, tip, task) in [
        ("panda.urdf", "panda_hand_tcp", Task::Pose),
        ("ur5.urdf", "tool0", Task::Position),
    ] {
        let chain = shipped(urdf, tip);
        let s = singular_start(&chain, task, &chain.default_configuration(), 0.01);
        let y_ref = singular_target(&chain, task, &s.q, &s.lost, 0.1);
        let mut kin = Kinematics::new(&chain);
        kin.update(&chain, &s.q);
        let m = task.error_dim();
        let mut r = vec![0.0; m];
        task.residual(&kin, &y_ref, &mut r);
        let mut jt = DMatrix::zeros(m, chain.n());
        task.jacobian(&kin, &y_ref, &mut jt);
        let svd = jt.clone().svd(true, false);
        let k = (0..m)
            .min_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b]))
            .unwrap();
        assert!(
            svd.singular_values[k] < 1e-12,
            "{urdf}: J_t is singular too"
        );
        let u = svd.u.unwrap().column(k).into_owned();
        let r = nalgebra::DVector::from_vec(r);
        let off = (&r - &u * u.dot(&r)).norm();
        assert!(
            off < 1e-12 * r.norm(),
            "{urdf}: {off:e} of r off the lost direction"
        );
        // The position part is ±0.1 u_p (u_p is all of u for the position task).
        let along =
            [0.1, -0.1].map(|d| (0..3).map(|a| (r[a] - d * s.lost[a]).powi(2)).sum::<f64>());
        assert!(
            along[0].min(along[1]).sqrt() < 1e-15,
            "{urdf}: r_p is not ±0.1 u_p"
        );
        let p = kin.tip_position();
        let target = nalgebra::Vector3::new(y_ref[0], y_ref[1], y_ref[2]);
        assert!(
            target.norm() < p.norm(),
            "{urdf}: the target is nearer the root"
        );
    }
}
