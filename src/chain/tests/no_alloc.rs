//! Once built, the per-step calls of the kinematics, the task maps and the dynamics allocate
//! nothing, counted by the project's counting global allocator (this test binary's alone).

mod common;

eka_testkit::counting_allocator!();

use common::{Lcg, random_q, random_urdf, random_vec};
use eka_chain::{Chain, Dynamics, Kinematics, Task};
use eka_testkit::allocations;
use nalgebra::{DMatrix, Matrix6xX, Vector3};

/// A task with its reference, output, residual and Jacobian storage.
type TaskBuffers = (Task, Vec<f64>, Vec<f64>, Vec<f64>, DMatrix<f64>);

#[test]
fn counter_sees_allocations() {
    assert!(allocations(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);
}

#[test]
fn steps_allocate_nothing() {
    let mut rng = Lcg(5);
    for n in [1, 3, 7, 12] {
        let chain = Chain::from_urdf_str(&random_urdf(&mut rng, n, "revolute"), "tip").unwrap();
        let mut kin = Kinematics::new(&chain);
        let mut dynamics = Dynamics::new(&chain);
        let mut hj = Matrix6xX::zeros(n);
        let mut m = DMatrix::zeros(n, n);
        let (mut tau, mut qdd) = (vec![0.0; n], vec![0.0; n]);
        let qs: Vec<Vec<f64>> = (0..20).map(|_| random_q(&mut rng, &chain)).collect();
        let qd = random_vec(&mut rng, n, 1.0);
        let mut outputs: Vec<TaskBuffers> = Task::ALL
            .iter()
            .map(|&t| {
                let y_ref = match t {
                    Task::Pose => vec![0.1, 0.2, 0.3, 0.5, 0.5, 0.5, 0.5],
                    _ => vec![0.1; t.output_dim()],
                };
                (
                    t,
                    y_ref,
                    vec![0.0; t.output_dim()],
                    vec![0.0; t.error_dim()],
                    DMatrix::zeros(t.error_dim(), n),
                )
            })
            .collect();
        let mut sink = 0.0;
        let count = allocations(|| {
            for q in &qs {
                kin.update(&chain, q);
                sink += kin.tip_quaternion().w;
                kin.h_matrix(&mut hj);
                for j in 0..n {
                    kin.hessian_slice(j, &mut hj);
                }
                sink += kin.feed_forward(&qd).norm();
                for (task, y_ref, y, r, jt) in outputs.iter_mut() {
                    task.output(&kin, y);
                    task.residual(&kin, y_ref, r);
                    task.jacobian(&kin, y_ref, jt);
                }
                dynamics.set_gravity(Vector3::new(0.0, 0.1, -9.81));
                dynamics.rnea(&chain, q, &qd, &qd, &mut tau);
                dynamics.gravity_torque(&chain, q, &mut tau);
                dynamics.mass_matrix(&chain, q, &mut m);
                dynamics.aba(&chain, q, &qd, &tau, &mut qdd);
                sink +=
                    dynamics.kinetic_energy(&chain, q, &qd) + dynamics.potential_energy(&chain, q);
            }
        });
        std::hint::black_box(sink);
        assert_eq!(count, 0, "n = {n}: {count} allocations");
    }
}
