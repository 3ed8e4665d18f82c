//! One case of the sensitivity study (issue 12; `make study`, `src/tools/src/bin/study-case.rs`): a random
//! reachable-target task for the paper's arm, closed loop with the arm's dynamics, under one
//! uncertainty at one level. The pieces the quality harness (`bench-quality`) also uses live here:
//! the random cases and the distance to the straight segment.
//!
//! # The RNG
//! [`crate::rng::Rng`], SplitMix64; its documentation gives the exact definition. A case's noise
//! is the stream [`noise_rng`]; scripts/study_case.py's FMU master does not draw it again but reads
//! it from `study-case --noise` (src/tools/src/bin/study-case.rs).
//!
//! # A case
//! The arm's true lengths are the paper's beams (0.4 m each, ρ = 3.39 kg/m; three links, or as many
//! as the start has joints, for the n-link planar pairs); the start and the target
//! come from [`make_case`]. Per sample k (Ts apart) the true end effector y = h(q) gives the
//! error |y − target|; then the allocator's [`Controller`](crate::control::Controller) is given
//! a measurement of (q, q̇) and the torques it returns are held while the arm integrates over Ts.
//! The uncertainties:
//! * `mismatch` (level e, relative, 0–0.5): the controller's link lengths are the true ones ×
//!   (1 + e);
//! * `noise` (level σ, 0–0.1): q_m = q + σ z and q̇_m = q̇ + σ z (rad, rad/s), six normals per
//!   sample in the order q₁, q₂, q₃, q̇₁, q̇₂, q̇₃, from the stream (!seed, index);
//! * `delay` (level d, an integer 0–3): the controller gets the measurement of sample k − d (that
//!   of sample 0 while k < d);
//! * `ts` (level Ts, 1e-4–0.02 s): the sample time of the controller and of the loop.
//!
//! The run lasts at most `horizon` seconds and stops early once settled (error below
//! [`TOL`] and every true |q̇_i| below 10⁻³ rad/s for 0.5 s). Success: the error ends below
//! [`TOL`] (the time to converge is the first sample from which it stays below).

use crate::alloc::Method;
use crate::control::ControllerConfig;
use crate::kinematics::PlanarArm;
use crate::rng::Rng;
use crate::scenario::{self, RunError, Sample, Scenario};
use nalgebra::{SVector, Vector2};
use std::collections::VecDeque;
use std::f64::consts::PI;
use std::ops::ControlFlow;

/// Success: the end effector within this distance of the target (m).
pub const TOL: f64 = 1e-4;
/// The paper's beams (kg/m).
pub const RHO: f64 = 3.39;
/// The longest integration of one sample (RK4 sub-steps), as the PlanarArm FMU's.
pub const MAX_SUBSTEPS: usize = crate::dynamics::MAX_SUBSTEPS;

/// How a random case starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// q = (a, π, π): the folded singularity.
    Folded,
    /// q = (a, 0, 0): the stretched singularity.
    Stretched,
    /// Uniform in [−π, π]ⁿ.
    Random,
}

/// A start configuration and a reachable target.
#[derive(Clone, Debug)]
pub struct Case {
    pub start: Start,
    pub q0: Vec<f64>,
    pub target: Vector2<f64>,
}

/// Case `i` of `seed`, from its own stream (seed, i): a tenth of the starts exactly folded
/// (i mod 10 = 0), a tenth exactly stretched (i mod 10 = 5), the rest uniform in [−π, π]ⁿ; the
/// target is h(q_t) for a uniform q_t (so it is reachable), at least 0.1 m from the start.
pub fn make_case(seed: u64, i: usize, arm: &PlanarArm) -> Case {
    let mut r = Rng::new(seed, i as u64);
    let n = arm.n();
    let start = match i % 10 {
        0 => Start::Folded,
        5 => Start::Stretched,
        _ => Start::Random,
    };
    let a = r.uniform(-PI, PI);
    let q0: Vec<f64> = match start {
        Start::Folded => (0..n).map(|k| if k == 0 { a } else { PI }).collect(),
        Start::Stretched => (0..n).map(|k| if k == 0 { a } else { 0.0 }).collect(),
        Start::Random => (0..n).map(|_| r.uniform(-PI, PI)).collect(),
    };
    let y0 = arm.forward(&q0);
    let target = loop {
        let qt: Vec<f64> = (0..n).map(|_| r.uniform(-PI, PI)).collect();
        let t = arm.forward(&qt);
        if (t - y0).norm() >= 0.1 {
            break t;
        }
    };
    Case { start, q0, target }
}

/// The distance from y to the segment a–b (from a, if the segment is a point), in the plane or
/// in space.
pub fn segment_distance<const D: usize>(
    y: SVector<f64, D>,
    a: SVector<f64, D>,
    b: SVector<f64, D>,
) -> f64 {
    let d = b - a;
    let l2 = d.norm_squared();
    let s = if l2 > 0.0 {
        ((y - a).dot(&d) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (y - (a + d * s)).norm()
}

/// What the study and the quality harness record at every sample of a run, in the plane (the
/// planar arm, `D` = 2) or in space (a robot's tip, `eka_chain::study`, `D` = 3): the distance
/// to the straight segment start–target, the largest true |q̇_i|, and since when the error is
/// within tolerance (and, with every |q̇_i| below 10⁻³ rad/s, settled).
#[derive(Clone, Debug)]
pub struct Tracker<const D: usize = 2> {
    y0: SVector<f64, D>,
    target: SVector<f64, D>,
    settle: usize,
    settled_for: usize,
    /// The first sample from which the error stayed within tolerance.
    pub below_since: Option<usize>,
    pub excursion: f64,
    pub max_rate: f64,
    /// The last sample observed.
    pub steps: usize,
}

impl<const D: usize> Tracker<D> {
    /// From the start y0 to `target`; settled after `settle` samples settled in a row.
    pub fn new(y0: SVector<f64, D>, target: SVector<f64, D>, settle: usize) -> Self {
        Self {
            y0,
            target,
            settle,
            settled_for: 0,
            below_since: None,
            excursion: 0.0,
            max_rate: 0.0,
            steps: 0,
        }
    }

    /// Sample k, at the true end effector y and joint rates qd, `ok` if its error is within
    /// tolerance: returns the largest |q̇_i|.
    pub fn track(&mut self, k: usize, y: SVector<f64, D>, qd: &[f64], ok: bool) -> f64 {
        self.excursion = self
            .excursion
            .max(segment_distance(y, self.y0, self.target));
        let rate = qd.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        self.max_rate = self.max_rate.max(rate);
        self.steps = k;
        if ok {
            self.below_since.get_or_insert(k);
        } else {
            self.below_since = None;
        }
        self.settled_for = if ok && rate < 1e-3 {
            self.settled_for + 1
        } else {
            0
        };
        rate
    }

    pub fn settled(&self) -> bool {
        self.settled_for >= self.settle
    }

    /// The outcome of a run whose final error is `err`, sampled every `ts` seconds: a success
    /// if it ended below [`TOL`] within tolerance and `ok` (the caller's further conditions).
    pub fn outcome(&self, err: f64, ok: bool, ts: f64) -> Outcome {
        let success = ok && err < TOL && self.below_since.is_some();
        Outcome {
            success,
            t_conv: match self.below_since {
                Some(k) if success => k as f64 * ts,
                _ => f64::NAN,
            },
            final_err: err,
            excursion: self.excursion,
            max_rate: self.max_rate,
            steps: self.steps,
        }
    }
}

impl Tracker {
    /// Sample k of the planar arm, within tolerance when |y − target| < [`TOL`]: returns (error,
    /// largest |q̇_i|).
    pub fn observe(&mut self, k: usize, y: Vector2<f64>, qd: &[f64]) -> (f64, f64) {
        let err = (y - self.target).norm();
        (err, self.track(k, y, qd, err < TOL))
    }
}

/// A source of uncertainty (see the module's documentation).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Uncertainty {
    Mismatch,
    Noise,
    Delay,
    Ts,
}

impl Uncertainty {
    pub const ALL: [Uncertainty; 4] = [
        Uncertainty::Mismatch,
        Uncertainty::Noise,
        Uncertainty::Delay,
        Uncertainty::Ts,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Uncertainty::Mismatch => "mismatch",
            Uncertainty::Noise => "noise",
            Uncertainty::Delay => "delay",
            Uncertainty::Ts => "ts",
        }
    }

    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|u| u.name() == s)
    }

    /// The levels allowed: (lowest, highest, integers only).
    pub fn range(self) -> (f64, f64, bool) {
        match self {
            Uncertainty::Mismatch => (0.0, 0.5, false),
            Uncertainty::Noise => (0.0, 0.1, false),
            Uncertainty::Delay => (0.0, 3.0, true),
            Uncertainty::Ts => (1e-4, 0.02, false),
        }
    }

    /// Whether `level` is allowed.
    pub fn check(self, level: f64) -> Result<(), String> {
        let (lo, hi, int) = self.range();
        if !(level >= lo && level <= hi) || (int && level.fract() != 0.0) {
            return Err(format!(
                "level {level} of {} is outside [{lo}, {hi}]{}",
                self.name(),
                if int { " (integers)" } else { "" }
            ));
        }
        Ok(())
    }
}

/// The noise stream of case `index` of the study seeded `seed`: the stream (!seed, index), of
/// which each sample draws one [`Rng::normal_pair`] per two measured values.
pub fn noise_rng(seed: u64, index: u64) -> Rng {
    Rng::new(!seed, index)
}

/// What the controller of a case measures: the true values plus noise of standard deviation
/// `sigma` (one [`Rng::normal_pair`] of the case's [`noise_rng`] per two values, in their order),
/// then `delay` samples late (the first measurement stands in before there are enough). Shared
/// by the planar case and the robot case (`eka_chain::study`).
pub struct Sensor {
    sigma: f64,
    delay: usize,
    noise: Rng,
    /// The last `delay` measurements, oldest first (filled with the first one at sample 0).
    past: VecDeque<Vec<f64>>,
}

impl Sensor {
    pub fn new(sigma: f64, delay: usize, seed: u64, index: u64) -> Self {
        Self {
            sigma,
            delay,
            noise: noise_rng(seed, index),
            past: VecDeque::with_capacity(delay),
        }
    }

    /// Turns the true values `m` (an even number of them) into the measurement, in place.
    pub fn measure(&mut self, m: &mut [f64]) {
        if self.sigma > 0.0 {
            for pair in m.chunks_mut(2) {
                let (z0, z1) = self.noise.normal_pair();
                pair[0] += self.sigma * z0;
                pair[1] += self.sigma * z1;
            }
        }
        if self.delay > 0 {
            if self.past.is_empty() {
                self.past
                    .extend(std::iter::repeat_n(m.to_vec(), self.delay));
            }
            // Hand out the oldest, keep the newest in its buffer.
            let mut oldest = self.past.pop_front().expect("delay > 0 measurements kept");
            m.swap_with_slice(&mut oldest);
            self.past.push_back(oldest);
        }
    }
}

/// One case to run; `T` is its target: the planar arm's point, or a robot's y_ref
/// (`eka_chain::study`).
#[derive(Clone, Debug)]
pub struct Spec<T = Vector2<f64>> {
    pub method: Method,
    pub uncertainty: Uncertainty,
    pub level: f64,
    /// The study's seed and the case's index: the noise stream is (!seed, index).
    pub seed: u64,
    pub index: u64,
    pub q0: Vec<f64>,
    pub target: T,
}

/// What one case gave.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Outcome {
    pub success: bool,
    /// The time after which the error stayed below [`TOL`] (s); NaN on a miss.
    pub t_conv: f64,
    /// |y − target| at the end (m); infinite when the state diverged.
    pub final_err: f64,
    /// The largest distance of y from the straight segment start–target (m).
    pub excursion: f64,
    /// The largest true |q̇_i| (rad/s).
    pub max_rate: f64,
    /// The last sample index reached.
    pub steps: usize,
}

/// The true lengths of an arm of `n` links: the paper's beams, 0.4 m each (the planar FMU
/// pairs' defaults, whatever their n).
pub fn true_lengths(n: usize) -> Vec<f64> {
    vec![ControllerConfig::default().lengths[0]; n]
}

/// Runs one case for at most `horizon` seconds.
pub fn run_case(spec: &Spec, horizon: f64) -> Result<Outcome, String> {
    spec.uncertainty.check(spec.level)?;
    let n = spec.q0.len();
    if n == 0 {
        return Err("the start needs at least one joint".into());
    }
    let lengths = true_lengths(n);
    let mut cfg = ControllerConfig {
        method: spec.method,
        lengths: lengths.clone(),
        ..ControllerConfig::default()
    };
    let (mut sigma, mut delay) = (0.0, 0usize);
    match spec.uncertainty {
        Uncertainty::Mismatch => {
            for l in &mut cfg.lengths {
                *l *= 1.0 + spec.level;
            }
        }
        Uncertainty::Noise => sigma = spec.level,
        Uncertainty::Delay => delay = spec.level as usize,
        Uncertainty::Ts => cfg.alloc.ts = spec.level,
    }
    let ts = cfg.alloc.ts;
    let mut scenario = Scenario::reach(cfg, RHO, spec.q0.clone(), spec.target, horizon);
    scenario.true_lengths = Some(lengths);
    scenario.max_substeps = MAX_SUBSTEPS;
    let mut sensor = Sensor::new(sigma, delay, spec.seed, spec.index);
    let sensor = |m: &mut [f64]| sensor.measure(m);
    let y0 = PlanarArm::new(&true_lengths(n))
        .ok_or("bad arm")?
        .forward(&spec.q0);
    let mut track = Tracker::new(y0, spec.target, (0.5 / ts).round() as usize);
    let mut err = f64::INFINITY;
    let run = scenario::run_measured(&scenario, sensor, |s: &Sample| {
        err = track.observe(s.k, s.y, s.qd).0;
        if track.settled() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    });
    let diverged = match run {
        Ok(_) => false,
        Err(RunError::Diverged { .. }) => true,
        Err(RunError::Config(e)) => return Err(e),
    };
    if diverged {
        (err, track.below_since) = (f64::INFINITY, None);
    }
    Ok(track.outcome(err, true, ts))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn spec(method: Method, u: Uncertainty, level: f64) -> Spec {
        let arm = PlanarArm::new(&true_lengths(3)).unwrap();
        let c = make_case(1, 3, &arm);
        Spec {
            method,
            uncertainty: u,
            level,
            seed: 1,
            index: 3,
            q0: c.q0,
            target: c.target,
        }
    }

    #[test]
    fn nominal_case_converges_and_uncertainties_change_it() {
        let nominal = run_case(&spec(Method::Ekf2, Uncertainty::Noise, 0.0), 10.0).unwrap();
        assert!(nominal.success, "{nominal:?}");
        assert_eq!(
            nominal,
            run_case(&spec(Method::Ekf2, Uncertainty::Delay, 0.0), 10.0).unwrap()
        );
        // A 10 % longer model arm puts the true end effector centimetres off.
        let off = run_case(&spec(Method::Ekf2, Uncertainty::Mismatch, 0.1), 10.0).unwrap();
        assert!(!off.success && off.final_err > 1e-3, "{off:?}");
        let noisy = run_case(&spec(Method::Ekf2, Uncertainty::Noise, 1e-3), 2.0).unwrap();
        let again = run_case(&spec(Method::Ekf2, Uncertainty::Noise, 1e-3), 2.0).unwrap();
        // Bit for bit (NaN included, hence through the printed form).
        assert_eq!(format!("{noisy:?}"), format!("{again:?}"));
        let short = run_case(&spec(Method::Ekf2, Uncertainty::Noise, 0.0), 2.0).unwrap();
        assert_ne!(noisy.final_err, short.final_err);
    }

    #[test]
    fn the_segment_distance_is_that_of_the_nearest_point() {
        let (a, b) = (Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0));
        assert_eq!(segment_distance(Vector3::new(0.5, 2.0, 0.0), a, b), 2.0);
        assert_eq!(segment_distance(Vector3::new(-3.0, 4.0, 0.0), a, b), 5.0);
        assert_eq!(segment_distance(Vector3::new(4.0, 0.0, 4.0), a, b), 5.0);
        // A point for a segment: the distance from it.
        assert_eq!(segment_distance(Vector3::new(3.0, 4.0, 0.0), a, a), 5.0);
    }

    #[test]
    fn levels_outside_the_range_are_refused() {
        assert!(Uncertainty::Delay.check(1.5).is_err());
        assert!(Uncertainty::Delay.check(4.0).is_err());
        assert!(Uncertainty::Noise.check(-1e-3).is_err());
        assert!(Uncertainty::Ts.check(0.0).is_err());
        assert!(Uncertainty::Mismatch.check(f64::NAN).is_err());
        assert!(Uncertainty::Ts.check(0.002).is_ok());
        assert!(run_case(&spec(Method::Ekf2, Uncertainty::Delay, 7.0), 1.0).is_err());
    }
}
