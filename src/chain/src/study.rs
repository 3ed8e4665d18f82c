//! One case of the sensitivity study on a robot (issue 22; `make study` with `STUDY_PAIR` a robot
//! pair, `study-case --robot`): the planar study's case (`eka_core::study`) on a URDF chain, in
//! the closed loop of [`crate::closed_loop`] with the robot allocators' defaults
//! ([`RobotSettings::defaults`], as the robot FMUs start from them).
//!
//! # A case
//! Case i of seed S ([`make_case`]) starts at rest at a configuration drawn in the middle 80 % of
//! the limits and aims at y_ref = FK(q*) of another such draw whose tip is at least 0.1 m away,
//! both from the stream `Rng::new(S, i)`. Per sample the true tip (the chain's FK) gives the
//! errors; the controller is given a measurement of (q, q̇) and its torques are held while the
//! true arm (RK4 on the ABA, gravity on and compensated) integrates over Ts. The uncertainties,
//! with the levels of `eka_core::study::Uncertainty`:
//! * `mismatch` (e, relative): the controller's chain has every joint offset (the URDF joint
//!   origins' translations and the tip's) and every body's mass and inertia scaled by 1 + e
//!   ([`Chain::scaled`]); its defaults are derived from that chain;
//! * `noise` (σ): q_m = q + σ z and q̇_m = q̇ + σ z, one normal pair per two values in the order
//!   q₁ … q_n, q̇₁ … q̇_n, from the planar study's stream (`eka_core::study::Sensor`);
//! * `delay` (d samples): the controller gets the measurement of sample k − d (sample 0's before);
//! * `ts`: the controller's and the loop's sample time, with the defaults derived for it
//!   ([`RobotSettings::defaults_at`]: T_v = 1.25 Ts), as `eka-fmu robot --ts` makes a pair.
//!
//! Success: the position error below [`TOL`] (and the orientation error below [`TOL_O`] for the
//! pose task) from some sample to the end, with no joint outside its limits at any sample (a
//! baseline has no limit rows, and a real arm stops at its limits). The run stops early once
//! settled (both below, and every |q̇_i| below 10⁻³ rad/s, for 0.5 s), or when the state stops
//! being finite or a joint runs away (|q̇_i| above ten times its URDF velocity limit): a miss,
//! final error infinite. The excursion is the tip's largest distance from the straight segment
//! start–target.

use crate::closed_loop::{ChainController, ChainPlant};
use crate::robot::RobotSettings;
use crate::targets::random_configuration;
use crate::{Chain, Kinematics, Task};
use eka_core::rng::Rng;
use eka_core::study::{Outcome, Sensor, TOL, Tracker, Uncertainty};
use nalgebra::Vector3;

/// Success on the orientation of a pose task (rad), as the robot checks' (`reach`).
pub const TOL_O: f64 = 1e-3;

/// Case `index` of `seed`: (q0, y_ref), see the module's documentation.
pub fn make_case(chain: &Chain, task: Task, seed: u64, index: u64) -> (Vec<f64>, Vec<f64>) {
    let mut r = Rng::new(seed, index);
    let mut kin = Kinematics::new(chain);
    let q0 = random_configuration(chain, &mut r);
    kin.update(chain, &q0);
    let p0 = *kin.tip_position();
    loop {
        let qt = random_configuration(chain, &mut r);
        kin.update(chain, &qt);
        if (kin.tip_position() - p0).norm() >= 0.1 {
            let mut y_ref = vec![0.0; task.output_dim()];
            task.output(&kin, &mut y_ref);
            return (q0, y_ref);
        }
    }
}

/// One robot case to run: its target is the task's y_ref.
pub type RobotSpec = eka_core::study::Spec<Vec<f64>>;

/// Runs one case on `chain` (the true arm) for at most `horizon` seconds.
pub fn run_case(
    chain: &Chain,
    task: Task,
    spec: &RobotSpec,
    horizon: f64,
) -> Result<Outcome, String> {
    spec.uncertainty.check(spec.level)?;
    let n = chain.n();
    if spec.q0.len() != n {
        return Err(format!("q0 has {} values for {n} joints", spec.q0.len()));
    }
    task.check_reference(&spec.target)?;
    let model = match spec.uncertainty {
        Uncertainty::Mismatch => chain.scaled(1.0 + spec.level, 1.0 + spec.level),
        _ => chain.clone(),
    };
    // A robot run at another Ts gets the defaults derived for it (T_v = 1.25 Ts, R_model and
    // f1: `RobotSettings::defaults_at`), as `eka-fmu robot --ts` makes its FMUs.
    let mut settings = match spec.uncertainty {
        Uncertainty::Ts => RobotSettings::defaults_at(&model, task, spec.level),
        _ => RobotSettings::defaults(&model, task),
    };
    settings.tuning.method = spec.method;
    let (mut sigma, mut delay) = (0.0, 0usize);
    match spec.uncertainty {
        Uncertainty::Noise => sigma = spec.level,
        Uncertainty::Delay => delay = spec.level as usize,
        Uncertainty::Ts | Uncertainty::Mismatch => {}
    }
    let cfg = settings.to_config(n)?;
    let ts = cfg.alloc.ts;
    let mut ctl = ChainController::new(model, task, &cfg).map_err(|e| e.to_string())?;
    let mut plant = ChainPlant::new(chain.clone(), cfg.gravity);
    let mut sensor = Sensor::new(sigma, delay, spec.seed, spec.index);
    // The true errors, from the true chain.
    let mut kin = Kinematics::new(chain);
    let (m, pos) = (task.error_dim(), task.error_dim().min(3));
    let mut r = vec![0.0; m];
    kin.update(chain, &spec.q0);
    // The straight segment, in the plane for the planar task (its y_ref has no z).
    let planar = |p: &Vector3<f64>| {
        if task == Task::Planar {
            Vector3::new(p.x, p.y, 0.0)
        } else {
            *p
        }
    };
    let p0 = planar(kin.tip_position());
    let pt = Vector3::new(
        spec.target[0],
        spec.target[1],
        if task == Task::Planar {
            0.0
        } else {
            spec.target[2]
        },
    );
    let (mut q, mut qd): (Vec<f64>, Vec<f64>) = (spec.q0.clone(), vec![0.0; n]);
    let (mut meas, mut tau) = (vec![0.0; 2 * n], vec![0.0; n]);
    // A joint at ten times its URDF velocity limit (100 rad/s or m/s without one) is a run away
    // arm: its integration would shrink the sub-steps without end.
    let runaway_rate: Vec<f64> = (chain.joints().iter())
        .map(|j| match j.limits.velocity {
            v if v.is_finite() && v > 0.0 => 10.0 * v,
            _ => 100.0,
        })
        .collect();
    let mut track = Tracker::new(p0, pt, (0.5 / ts).round() as usize);
    let steps = (horizon / ts).round() as usize;
    let (mut err, mut left_limits) = (f64::INFINITY, false);
    for k in 0..=steps {
        kin.update(chain, &q);
        task.residual(&kin, &spec.target, &mut r);
        let p = r[..pos].iter().map(|x| x * x).sum::<f64>().sqrt();
        let o = r[pos..].iter().map(|x| x * x).sum::<f64>().sqrt();
        let runaway = qd
            .iter()
            .zip(&runaway_rate)
            .any(|(v, lim)| v.is_nan() || v.abs() > *lim);
        if !(p.is_finite() && o.is_finite()) || runaway {
            (err, track.below_since) = (f64::INFINITY, None);
            break;
        }
        track.track(k, planar(kin.tip_position()), &qd, p < TOL && o < TOL_O);
        err = p;
        left_limits |=
            (q.iter().zip(chain.joints())).any(|(x, j)| *x < j.limits.lower || *x > j.limits.upper);
        if track.settled() || k == steps {
            break;
        }
        meas[..n].copy_from_slice(&q);
        meas[n..].copy_from_slice(&qd);
        sensor.measure(&mut meas);
        if ctl
            .sample(&meas[..n], &meas[n..], &spec.target, &mut tau)
            .is_err()
        {
            (err, track.below_since) = (f64::INFINITY, None);
            break;
        }
        plant.integrate(&mut q, &mut qd, &tau, ts);
    }
    Ok(track.outcome(err, !left_limits, ts))
}
