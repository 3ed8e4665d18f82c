//! RNEA, CRBA and ABA against each other and against the energies, on random chains.

mod common;

use common::{Lcg, random_q, random_urdf, random_vec};
use eka_chain::{Chain, Dynamics};
use nalgebra::{DMatrix, DVector, Vector3};

fn chains() -> Vec<Chain> {
    let mut rng = Lcg(77);
    let mut out = Vec::new();
    for n in [1, 2, 4, 7] {
        for kind in ["revolute", "prismatic"] {
            out.push(Chain::from_urdf_str(&random_urdf(&mut rng, n, kind), "tip").unwrap());
        }
    }
    out
}

fn gravity(rng: &mut Lcg) -> Vector3<f64> {
    Vector3::new(rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0), -9.81)
}

/// `body(rng, chain, d)` on every chain of [`chains`] with its dynamics `d`, drawing from a
/// generator seeded `seed`.
fn each_chain(seed: u64, mut body: impl FnMut(&mut Lcg, &Chain, &mut Dynamics)) {
    let mut rng = Lcg(seed);
    for chain in chains() {
        body(&mut rng, &chain, &mut Dynamics::new(&chain));
    }
}

#[test]
fn aba_inverts_rnea_and_crba_is_rnea_without_bias() {
    each_chain(10, |rng, chain, d| {
        let n = chain.n();
        let mut m = DMatrix::zeros(n, n);
        let (mut tau, mut g, mut bias, mut qdd2) =
            (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for _ in 0..20 {
            d.set_gravity(gravity(rng));
            let q = random_q(rng, chain);
            let qd = random_vec(rng, n, 2.0);
            let qdd = random_vec(rng, n, 5.0);
            d.rnea(chain, &q, &qd, &qdd, &mut tau);
            d.aba(chain, &q, &qd, &tau, &mut qdd2);
            let scale = 1.0 + qdd.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            for k in 0..n {
                assert!(
                    (qdd2[k] - qdd[k]).abs() < 1e-10 * scale,
                    "ABA(RNEA(q̈)) ≠ q̈ at joint {k}"
                );
            }
            // τ = M q̈ + (C q̇ + g), with C q̇ + g = RNEA(q, q̇, 0) and g = RNEA(q, 0, 0).
            d.mass_matrix(chain, &q, &mut m);
            d.rnea(chain, &q, &qd, &vec![0.0; n], &mut bias);
            d.gravity_torque(chain, &q, &mut g);
            let mut g2 = vec![0.0; n];
            d.rnea(chain, &q, &vec![0.0; n], &vec![0.0; n], &mut g2);
            let mq = &m * DVector::from_column_slice(&qdd);
            for k in 0..n {
                assert!((tau[k] - mq[k] - bias[k]).abs() < 1e-10 * (1.0 + tau[k].abs()));
                assert!((g[k] - g2[k]).abs() < 1e-12 * (1.0 + g[k].abs()));
            }
        }
    });
}

#[test]
fn mass_matrix_is_symmetric_positive_definite_and_gives_the_kinetic_energy() {
    each_chain(11, |rng, chain, d| {
        let n = chain.n();
        let mut m = DMatrix::zeros(n, n);
        for _ in 0..20 {
            let q = random_q(rng, chain);
            d.mass_matrix(chain, &q, &mut m);
            assert_eq!(
                m,
                m.transpose(),
                "CRBA fills both triangles with the same numbers"
            );
            let eig = m.clone().symmetric_eigen().eigenvalues;
            assert!(
                eig.iter().all(|e| *e > 0.0),
                "M not positive definite: {eig}"
            );
            let qd = random_vec(rng, n, 2.0);
            let v = DVector::from_column_slice(&qd);
            let t = 0.5 * v.dot(&(&m * &v));
            let t2 = d.kinetic_energy(chain, &q, &qd);
            assert!((t - t2).abs() < 1e-12 * (1.0 + t));
        }
    });
}

/// g(q) = ∂V/∂q: the gravity torque is the gradient of the potential energy.
#[test]
fn gravity_torque_is_the_gradient_of_the_potential() {
    let h = 1e-6;
    each_chain(12, |rng, chain, d| {
        let n = chain.n();
        d.set_gravity(gravity(rng));
        let mut g = vec![0.0; n];
        for _ in 0..10 {
            let q = random_q(rng, chain);
            d.gravity_torque(chain, &q, &mut g);
            for k in 0..n {
                let (mut qp, mut qm) = (q.clone(), q.clone());
                qp[k] += h;
                qm[k] -= h;
                let fd =
                    (d.potential_energy(chain, &qp) - d.potential_energy(chain, &qm)) / (2.0 * h);
                assert!(
                    (fd - g[k]).abs() < 1e-7 * (1.0 + g[k].abs()),
                    "joint {k}: {fd} vs {}",
                    g[k]
                );
            }
        }
    });
}

/// With τ = 0, T + V is conserved along the ABA motion (RK4, 0.5 s): this checks the Coriolis
/// and centrifugal terms, which the identities above do not reach on their own.
#[test]
fn free_motion_conserves_energy() {
    each_chain(13, |rng, chain, d| {
        let n = chain.n();
        d.set_gravity(gravity(rng));
        let mut q = random_q(rng, chain);
        let mut qd = random_vec(rng, n, 1.0);
        let tau = vec![0.0; n];
        let energy = |d: &mut Dynamics, q: &[f64], qd: &[f64]| {
            d.kinetic_energy(chain, q, qd) + d.potential_energy(chain, q)
        };
        let e0 = energy(d, &q, &qd);
        let dt = 2e-4;
        let mut k = [vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        let mut scale = e0.abs();
        for _ in 0..2500 {
            let (q0, qd0) = (q.clone(), qd.clone());
            let mut stage_q = q0.clone();
            let mut stage_qd = qd0.clone();
            let mut dq_sum = vec![0.0; n];
            let mut dqd_sum = vec![0.0; n];
            for s in 0..4 {
                d.aba(chain, &stage_q, &stage_qd, &tau, &mut k[s]);
                let w = [1.0, 2.0, 2.0, 1.0][s];
                for i in 0..n {
                    dq_sum[i] += w * stage_qd[i];
                    dqd_sum[i] += w * k[s][i];
                }
                if s < 3 {
                    let c = if s < 2 { 0.5 * dt } else { dt };
                    for i in 0..n {
                        stage_q[i] = q0[i] + c * stage_qd[i];
                        stage_qd[i] = qd0[i] + c * k[s][i];
                    }
                }
            }
            for i in 0..n {
                q[i] = q0[i] + dt / 6.0 * dq_sum[i];
                qd[i] = qd0[i] + dt / 6.0 * dqd_sum[i];
            }
            scale = scale.max(d.kinetic_energy(chain, &q, &qd));
        }
        let e1 = energy(d, &q, &qd);
        assert!(
            (e1 - e0).abs() < 1e-7 * (1.0 + scale),
            "n = {n}: energy {e0} → {e1}"
        );
    });
}
