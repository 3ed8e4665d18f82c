//! Once built, a step allocates nothing: every allocator, the controller and the arm dynamics,
//! counted by a global allocator of this test binary alone.

use eka_core::alloc::{self, AllocConfig, Method};
use eka_core::control::{Controller, ControllerConfig};
use eka_core::dynamics::ArmDynamics;
use eka_core::kinematics::PlanarArm;
use nalgebra::Vector2;

eka_testkit::counting_allocator!();
use eka_testkit::allocations;

#[test]
fn counter_sees_allocations() {
    assert!(allocations(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);
}

#[test]
fn allocator_steps_allocate_nothing() {
    for n in [3, 7] {
        let arm = PlanarArm::new(&vec![0.4; n]).unwrap();
        for method in Method::ALL {
            let mut a = alloc::build(method, &arm, &AllocConfig::default()).unwrap();
            let mut dq = vec![0.0; n];
            let mut q: Vec<f64> = (0..n).map(|i| 0.3 * i as f64).collect();
            let count = allocations(|| {
                for k in 0..200 {
                    let w = Vector2::new(0.005 * (k as f64).cos(), 0.004);
                    a.allocate(&q, &w, &mut dq);
                    for (qi, d) in q.iter_mut().zip(&dq) {
                        *qi += d;
                    }
                }
                a.reset();
            });
            assert_eq!(
                count,
                0,
                "{} at n = {n} allocated {count} times",
                method.name()
            );
        }
    }
}

/// The filter with its direction rows (TaskEkf::set_direction_rows), first and second order.
#[test]
fn direction_rows_allocate_nothing() {
    use eka_core::alloc::{EkfOrder, PlanarTask, TaskEkf};
    for (n, order) in [(3, EkfOrder::Second), (7, EkfOrder::First)] {
        let arm = PlanarArm::new(&vec![0.4; n]).unwrap();
        let mut e = TaskEkf::new(
            PlanarTask::new(arm),
            AllocConfig::default(),
            order,
            None,
            None,
        )
        .unwrap();
        e.set_direction_rows(Some(1e-8)).unwrap();
        let mut dq = vec![0.0; n];
        let mut q: Vec<f64> = (0..n).map(|i| 0.3 * i as f64).collect();
        let count = allocations(|| {
            for k in 0..200 {
                let w = [0.005 * (k as f64).cos(), 0.004];
                e.allocate(&q, &w, &mut dq);
                for (qi, d) in q.iter_mut().zip(&dq) {
                    *qi += d;
                }
            }
        });
        assert_eq!(count, 0, "n = {n}, {order:?}: {count} allocations");
    }
}

#[test]
fn controller_and_dynamics_steps_allocate_nothing() {
    let mut ctl = Controller::new(ControllerConfig::default()).unwrap();
    let mut dynamics = ArmDynamics::new(&[0.4; 3], 3.39).unwrap();
    let mut q = vec![0.0, std::f64::consts::PI, std::f64::consts::PI];
    let mut qd = vec![0.0; 3];
    let mut tau = vec![0.0; 3];
    let target = Vector2::new(-1.2, 0.0);
    let count = allocations(|| {
        for _ in 0..2000 {
            ctl.sample(&q, &qd, &target, &mut tau);
            dynamics.integrate(&mut q, &mut qd, &tau, 1e-3);
        }
    });
    assert_eq!(count, 0);
}
