//! The paper's own results (§IV-B), from the native closed loop with the default formulation.

use eka_core::alloc::{Method, NullSpaceMode, WSaturation};
use eka_core::scenario::{self, Plant, Scenario, Summary};

fn run(s: &Scenario) -> Summary {
    scenario::run(s, |_| {}).expect("the run completes")
}

/// The paper's numbers (§IV-B): within 3e-4 m of both targets, within 1 cm of the v_r-axis.
fn assert_meets_the_paper(m: &Summary) {
    assert_eq!(m.final_errors.len(), 2);
    assert!(
        m.final_errors[0] < 3e-4,
        "error at 31 s: {:e} m",
        m.final_errors[0]
    );
    assert!(
        m.final_errors[1] < 3e-4,
        "error at 62 s: {:e} m",
        m.final_errors[1]
    );
    assert!(m.max_vr < 0.01, "largest v_r excursion {} m", m.max_vr);
}

#[test]
fn ekf2_reaches_both_singular_targets_from_the_folded_start() {
    let s = Scenario::paper(Method::Ekf2);
    let mut first_escape = None;
    let m = scenario::run(&s, |x| {
        let e = (x.y - x.target).norm();
        if first_escape.is_none() && x.k < 31_000 && e < 1.0 {
            first_escape = Some(x.t);
        }
    })
    .unwrap();
    println!("ekf2: {m:?}, error below 1 m from t = {first_escape:?} s");
    assert_meets_the_paper(&m);
    let bound = s.controller.alloc.qd_sat;
    assert!(
        m.max_commanded_rate <= bound * (1.0 + 1e-12),
        "commanded rate {}",
        m.max_commanded_rate
    );
}

#[test]
fn commanded_rates_never_exceed_qd_sat_for_any_method() {
    for method in Method::ALL {
        let s = Scenario::paper(method);
        let bound = s.controller.alloc.qd_sat * s.controller.alloc.ts * (1.0 + 1e-12);
        let mut worst: f64 = 0.0;
        scenario::run(&s, |x| {
            for d in x.dq {
                worst = worst.max(d.abs());
            }
        })
        .unwrap();
        assert!(worst <= bound, "{}: |Δq| reached {worst}", method.name());
    }
}

/// The paper's point: the pseudo-inverse cannot leave the folded singularity, whose only
/// achievable first-order direction is perpendicular to the target.
#[test]
fn pseudo_inverse_stays_folded() {
    let s = Scenario::paper(Method::PseudoInverse);
    let mut least = f64::INFINITY;
    scenario::run(&s, |x| {
        if x.k < 31_000 {
            least = least.min((x.y - x.target).norm());
        }
    })
    .unwrap();
    assert!(
        least > 1.0,
        "the pseudo-inverse came within {least} m of the first target"
    );
}

/// Fixed DLS produces no motion out of the singularity by itself: its first increments are at
/// the level of the round-off in J(0, π, π) (sin π ≈ 1.2e-16 in binary64). The folded
/// configuration is an unstable equilibrium of the DLS loop, though, so that round-off grows
/// until the arm leaves (docs/paper-notes.md gives the time); this test pins both facts.
#[test]
fn dls_moves_only_through_amplified_round_off() {
    let s = Scenario::paper(Method::DlsFixed);
    let mut first_steps: f64 = 0.0;
    let mut left_at = None;
    scenario::run(&s, |x| {
        if x.k < 100 {
            for d in x.dq {
                first_steps = first_steps.max(d.abs());
            }
        }
        if left_at.is_none() && (x.y - x.target).norm() < 1.0 {
            left_at = Some(x.t);
        }
    })
    .unwrap();
    assert!(
        first_steps < 1e-14,
        "first 100 increments reach {first_steps:e} rad"
    );
    let t = left_at.expect("round-off is amplified until the arm leaves");
    assert!(
        t > 0.1,
        "left the fold at t = {t} s, too soon for growth from round-off"
    );
}

/// The paper read literally (k from the null space of M, R_sat = 1.23e-5, w_sat = 0.015 by
/// norm) never settles: the behaviour the issue warned of, kept as a regression of the notes.
#[test]
fn literal_reading_does_not_settle() {
    let mut s = Scenario::paper(Method::Ekf2);
    let a = &mut s.controller.alloc;
    a.ekf.null_space = NullSpaceMode::LiteralM;
    a.ekf.r_sat = 1.23e-5;
    a.w_sat = 0.015;
    a.w_saturation = WSaturation::Norm;
    let m = run(&s);
    println!("literal: {m:?}");
    assert!(
        m.final_errors[0] > 0.1,
        "error at 31 s {:e}",
        m.final_errors[0]
    );
}

/// The paper's own tuning (w_sat = 0.015 m, R_sat = 1.23e-5; per-component clamp, k on null(J))
/// meets the paper's numbers with an ideal velocity loop (q ← q + Δq) and not on the arm of
/// §IV-B with K_w = 3, where the lag of the slow joints takes the end effector off the line
/// (docs/paper-notes.md §13; `examples/paper_tuning.rs` runs every other reading).
#[test]
fn paper_tuning_meets_the_paper_only_with_an_ideal_velocity_loop() {
    let mut s = Scenario::paper(Method::Ekf2);
    s.controller.alloc.w_sat = 0.015;
    s.controller.alloc.ekf.r_sat = 1.23e-5;
    s.plant = Plant::Kinematic;
    let m = run(&s);
    println!("paper's tuning, ideal velocity loop: {m:?}");
    assert_meets_the_paper(&m);
    s.plant = Plant::Dynamic;
    let m = run(&s);
    println!("paper's tuning, the arm: {m:?}");
    assert!(m.max_vr > 0.05, "largest v_r excursion {} m", m.max_vr);
}
