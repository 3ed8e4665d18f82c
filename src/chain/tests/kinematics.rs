//! The kinematics and the task maps against finite differences, on random chains.

#![allow(clippy::needless_range_loop)] // index loops mirror the sums of the equations

mod common;

use common::{Lcg, random_q, random_urdf, random_vec};
use eka_chain::{Chain, Kinematics, Task};
use nalgebra::{DMatrix, Matrix3, Matrix6xX, UnitQuaternion, Vector3};

const EPS: f64 = 1e-6;

fn chains() -> Vec<Chain> {
    let mut rng = Lcg(42);
    let mut out = Vec::new();
    for n in [1, 2, 3, 5, 7] {
        for kind in ["revolute", "prismatic", "floating"] {
            let urdf = random_urdf(&mut rng, n, kind);
            out.push(Chain::from_urdf_str(&urdf, "tip").unwrap());
        }
    }
    out
}

fn at(chain: &Chain, q: &[f64]) -> Kinematics {
    let mut k = Kinematics::new(chain);
    k.update(chain, q);
    k
}

fn shifted(q: &[f64], k: usize, h: f64) -> Vec<f64> {
    let mut q = q.to_vec();
    q[k] += h;
    q
}

/// The angular velocity ω with ω̃ = Ṙ Rᵀ, from a central difference of R.
fn omega(rp: &Matrix3<f64>, rm: &Matrix3<f64>, r: &Matrix3<f64>) -> Vector3<f64> {
    let w = (rp - rm) / (2.0 * EPS) * r.transpose();
    Vector3::new(
        w[(2, 1)] - w[(1, 2)],
        w[(0, 2)] - w[(2, 0)],
        w[(1, 0)] - w[(0, 1)],
    ) * 0.5
}

/// `body(rng, chain, q, k)` at `samples` random configurations q of every chain of [`chains`]
/// (k the kinematics at q), drawn from a generator seeded `seed` that `body` may draw on too.
fn at_random_q(
    seed: u64,
    samples: usize,
    mut body: impl FnMut(&mut Lcg, &Chain, &[f64], &Kinematics),
) {
    let mut rng = Lcg(seed);
    for chain in chains() {
        for _ in 0..samples {
            let q = random_q(&mut rng, &chain);
            body(&mut rng, &chain, &q, &at(&chain, &q));
        }
    }
}

/// A second-order model's error `second` is third order in a step of norm `step` (below
/// 10 |Δq|³ + `floor`: |Δq|³ times lever arms of a metre or so), and the second-order terms remove
/// nearly all of the first-order model's error `first` (twentyfold) wherever it is above `noise`.
fn assert_third_order(what: &str, [first, second]: [f64; 2], step: f64, floor: f64, noise: f64) {
    assert!(
        second < 10.0 * step.powi(3) + floor,
        "{what}: third-order remainder {second:e}"
    );
    if first > noise {
        assert!(
            first > 20.0 * second,
            "{what}: second order must improve on first ({first:e} vs {second:e})"
        );
    }
}

#[test]
fn jacobian_is_the_derivative_of_forward_kinematics() {
    at_random_q(1, 10, |_, chain, q, k| {
        for j in 0..chain.n() {
            let (kp, km) = (
                at(chain, &shifted(q, j, EPS)),
                at(chain, &shifted(q, j, -EPS)),
            );
            let v = (kp.tip_position() - km.tip_position()) / (2.0 * EPS);
            let w = omega(kp.tip_rotation(), km.tip_rotation(), k.tip_rotation());
            let col = k.jacobian().column(j);
            assert!(
                (v - col.fixed_rows::<3>(0)).norm() < 1e-8,
                "linear column {j}"
            );
            assert!(
                (w - col.fixed_rows::<3>(3)).norm() < 1e-8,
                "angular column {j}"
            );
        }
        // The rotation is orthonormal and the quaternion is its own, with w ≥ 0.
        let r = k.tip_rotation();
        assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-13);
        let quat = k.tip_quaternion();
        assert!(quat.w >= 0.0);
        assert!((quat.to_rotation_matrix().matrix() - r).norm() < 1e-13);
    });
}

#[test]
fn hessian_slices_are_the_derivatives_of_the_jacobian() {
    at_random_q(2, 10, |_, chain, q, k| {
        let n = chain.n();
        let (mut hj, mut h) = (Matrix6xX::zeros(n), Matrix6xX::zeros(n));
        k.h_matrix(&mut h);
        for j in 0..n {
            let fd = (at(chain, &shifted(q, j, EPS)).jacobian()
                - at(chain, &shifted(q, j, -EPS)).jacobian())
                / (2.0 * EPS);
            k.hessian_slice(j, &mut hj);
            let err = (&fd - &hj).abs().max();
            assert!(err < 1e-7, "H_{j} of n = {n}: {err:e}");
            // H(:, j) = H_j(:, j) (eq. 14).
            assert_eq!(h.column(j), hj.column(j));
        }
        // The linear rows are a Hessian (symmetric), the angular rows are not in general.
        for i in 0..n {
            for j in 0..n {
                let (a, b) = (k.hessian_entry(i, j), k.hessian_entry(j, i));
                assert!((a.fixed_rows::<3>(0) - b.fixed_rows::<3>(0)).norm() < 1e-14);
                if j >= i {
                    assert_eq!(
                        a.fixed_rows::<3>(3).norm(),
                        0.0,
                        "∂ω_{i}/∂q_{j}, j ≥ i, is 0"
                    );
                }
            }
        }
    });
}

/// eq. (15) against its definition with explicit H'_j, and the second-order Taylor model of the
/// tip position: Δp = J_v Δq + ½ H_v Δq² + ff_v + O(|Δq|³).
#[test]
fn feed_forward_is_eq_15_and_completes_the_taylor_model() {
    at_random_q(3, 10, |rng, chain, q, k| {
        let n = chain.n();
        let (mut hj, mut h) = (Matrix6xX::zeros(n), Matrix6xX::zeros(n));
        let dq = random_vec(rng, n, 0.3);
        let dqv = nalgebra::DVector::from_column_slice(&dq);
        let mut sum = nalgebra::Vector6::zeros();
        for j in 0..n {
            k.hessian_slice(j, &mut hj);
            hj.column_mut(j).fill(0.0);
            sum += 0.5 * dq[j] * (&hj * &dqv);
        }
        let ff = k.feed_forward(&dq);
        assert!((ff - sum).norm() < 1e-14 * (1.0 + sum.norm()));

        let small: Vec<f64> = dq.iter().map(|x| x * 1e-2).collect();
        let qn: Vec<f64> = q.iter().zip(&small).map(|(a, b)| a + b).collect();
        let kn = at(chain, &qn);
        let dp = kn.tip_position() - k.tip_position();
        // The angular rows: the rotation vector of R(q + Δq) R(q)ᵀ to second order (BCH).
        let dr = nalgebra::Rotation3::from_matrix_unchecked(
            kn.tip_rotation() * k.tip_rotation().transpose(),
        )
        .scaled_axis();
        let sv = nalgebra::DVector::from_column_slice(&small);
        let w1 = (k.jacobian() * &sv).fixed_rows::<3>(3).into_owned();
        let w2 = w1 + k.feed_forward(&small).fixed_rows::<3>(3);
        let r = [(dr - w1).norm(), (dr - w2).norm()];
        assert_third_order("rotation (the BCH term)", r, sv.norm(), 1e-10, 1e-9);
        k.h_matrix(&mut h);
        let first = (k.jacobian() * &sv).fixed_rows::<3>(0).into_owned();
        let second = (0.5 * &h * sv.map(|x| x * x))
            .fixed_rows::<3>(0)
            .into_owned()
            + k.feed_forward(&small).fixed_rows::<3>(0);
        let p = [(dp - first).norm(), (dp - first - second).norm()];
        assert_third_order("position", p, sv.norm(), 1e-15, 1e-12);
    });
}

#[test]
fn task_outputs_residuals_and_jacobians() {
    at_random_q(4, 5, |rng, chain, q, k| {
        let n = chain.n();
        let target = random_q(rng, chain);
        let kt = at(chain, &target);
        for task in Task::ALL {
            let (m, me) = (task.output_dim(), task.error_dim());
            let mut y = vec![0.0; m];
            let mut y_ref = vec![0.0; m];
            task.output(k, &mut y);
            task.output(&kt, &mut y_ref);
            assert_eq!(&y[..me.min(3)], &k.tip_position().as_slice()[..me.min(3)]);
            // At the target the residual vanishes and the pose Jacobian is the geometric one.
            let mut r = vec![0.0; me];
            task.residual(&kt, &y_ref, &mut r);
            assert!(
                r.iter().all(|x| x.abs() < 1e-14),
                "{task:?} residual at the target: {r:?}"
            );
            let mut jt = DMatrix::zeros(me, n);
            task.jacobian(&kt, &y_ref, &mut jt);
            for i in 0..n {
                for a in 0..me {
                    let expect = kt.jacobian()[(a, i)];
                    assert!((jt[(a, i)] - expect).abs() < 1e-14);
                }
            }
            // Away from it: Δr = −J_t Δq to first order.
            task.residual(k, &y_ref, &mut r);
            task.jacobian(k, &y_ref, &mut jt);
            for j in 0..n {
                let (mut rp, mut rm) = (vec![0.0; me], vec![0.0; me]);
                task.residual(&at(chain, &shifted(q, j, EPS)), &y_ref, &mut rp);
                task.residual(&at(chain, &shifted(q, j, -EPS)), &y_ref, &mut rm);
                for a in 0..me {
                    let fd = (rp[a] - rm[a]) / (2.0 * EPS);
                    assert!(
                        (fd + jt[(a, j)]).abs() < 1e-7,
                        "{task:?} row {a} column {j}"
                    );
                }
            }
        }
    });
}

/// The orientation error: 2 sin(θ/2) along the axis of R_ref Rᵀ, either sign of q_ref, and
/// smooth through θ = 0 (no special case there).
#[test]
fn orientation_error_is_half_angle_sine_along_the_axis() {
    let mut rng = Lcg(5);
    for _ in 0..50 {
        let q = UnitQuaternion::from_scaled_axis(Vector3::from(rng.vec3(2.0)));
        let axis = nalgebra::Unit::new_normalize(Vector3::from(rng.vec3(1.0)));
        let theta = rng.uniform(0.0, 3.1);
        let q_ref = UnitQuaternion::from_axis_angle(&axis, theta) * q;
        let (e, l) = eka_chain::task::orientation_error(&q_ref, &q);
        assert!((e - axis.into_inner() * (2.0 * (theta / 2.0).sin())).norm() < 1e-12);
        assert!(
            (l.determinant() - (theta / 2.0).cos()).abs() < 1e-12,
            "det L = cos(θ/2)"
        );
        let flipped = UnitQuaternion::new_unchecked(-q_ref.into_inner());
        assert!((eka_chain::task::orientation_error(&flipped, &q).0 - e).norm() < 1e-15);
    }
    let q = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.2, 0.1));
    for t in [1e-9, 1e-12, 0.0] {
        let q_ref = UnitQuaternion::from_scaled_axis(Vector3::new(t, 0.0, 0.0)) * q;
        let (e, _) = eka_chain::task::orientation_error(&q_ref, &q);
        assert!((e - Vector3::new(t, 0.0, 0.0)).norm() < 1e-15 + 1e-6 * t);
    }
}

/// URDF's rpy is R_z(yaw) R_y(pitch) R_x(roll).
#[test]
fn rpy_is_fixed_axis_roll_pitch_yaw() {
    let r = eka_chain::urdf::rpy_rotation(0.3, -0.7, 1.9);
    let (sr, cr) = 0.3f64.sin_cos();
    let (sp, cp) = (-0.7f64).sin_cos();
    let (sy, cy) = 1.9f64.sin_cos();
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cr, -sr, 0.0, sr, cr);
    let ry = Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
    let rz = Matrix3::new(cy, -sy, 0.0, sy, cy, 0.0, 0.0, 0.0, 1.0);
    assert!((r.to_rotation_matrix().matrix() - rz * ry * rx).norm() < 1e-15);
}
