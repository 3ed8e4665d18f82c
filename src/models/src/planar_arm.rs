//! `PlanarArm`: the rigid-body dynamics of the paper's arm (three uniform beams in a horizontal
//! plane, eq. 18) as a co-simulation slave: joint torques in, joint state and end effector out.
//!
//! Each `fmi2DoStep(t, h)` integrates the core's dynamics over [t, t + h] with the torques held,
//! to the accuracy the core guarantees (RK4, sub-steps ≤ 1e-4 s), whatever h up to
//! [`MAX_STEP`]; a longer step is refused rather than left to run for hours.

use super::units;
use eka_core::dynamics::ArmDynamics;
use eka_core::kinematics::PlanarArm as Kinematics;
use eka_fmi2::state::{ByteReader, ByteWriter};
use eka_fmi2::{
    Model, ModelEntry, ModelInfo, Span, SpanCursor, TableBuilder, Variability, Variable, Warnings,
};
use std::f64::consts::PI;

/// Joints of the paper's arm, the `PlanarArm` FMU's.
pub const N: usize = 3;

/// The longest communication step integrated (10⁶ RK4 sub-steps at the usual 10⁻⁴ s).
pub use eka_core::dynamics::MAX_STEP;

/// The most RK4 sub-steps one communication step may take: the core's host-facing budget.
pub use eka_core::dynamics::MAX_SUBSTEPS;

/// The paper's beams (kg/m).
pub const RHO: f64 = 3.39;

/// Where each variable of an n-link arm is. Every variable is Real, so a value reference is its
/// index into the model's values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Layout {
    pub n: usize,
    pub l: Span,
    pub rho: Span,
    pub q0: Span,
    pub qd0: Span,
    pub tau: Span,
    pub q: Span,
    pub qd: Span,
    pub y: Span,
    pub kinetic_energy: Span,
    pub len: usize,
}

impl Layout {
    pub fn new(n: usize) -> Self {
        let mut c = SpanCursor::new();
        let mut span = |len| c.take(len);
        let (l, rho, q0, qd0) = (span(n), span(1), span(n), span(n));
        let (tau, q, qd, y, kinetic_energy) = (span(n), span(n), span(n), span(2), span(1));
        Layout {
            n,
            l,
            rho,
            q0,
            qd0,
            tau,
            q,
            qd,
            y,
            kinetic_energy,
            len: (kinetic_energy.first + 1) as usize,
        }
    }

    /// The parameters: l, rho, q0, qd0.
    fn parameters(&self) -> std::ops::Range<usize> {
        0..self.tau.first as usize
    }
}

/// The start angles of the paper's folded arm: 0, then π for every further joint.
fn q0_start(i: usize) -> f64 {
    if i == 1 { 0.0 } else { PI }
}

/// The variable table of an n-link arm, declared once, vectors on consecutive references.
pub fn table(n: usize) -> (&'static [Variable], Layout) {
    let layout = Layout::new(n);
    let mut b = TableBuilder::new();
    let param = |start: f64, unit| {
        Variable::real_parameter("", 0, "", Variability::Fixed, start, Some(unit))
    };
    // FMI's min is inclusive: "> 0" is the smallest positive normal double.
    let positive = |start, unit| param(start, unit).with_real_range(Some(f64::MIN_POSITIVE), None);
    let output = |unit| Variable::real_output("", 0, "", Some(unit));
    let spans = [
        b.vector(
            "l",
            n,
            positive(0.4, "m").with_real_range(
                Some(f64::MIN_POSITIVE),
                Some(eka_core::kinematics::MAX_LINK_LENGTH),
            ),
            |i| format!("Length of link {i}"),
        ),
        b.scalar(Variable {
            name: "rho",
            description: "Mass per unit length of the beams",
            ..positive(RHO, "kg/m")
        }),
        {
            let first = b.next_vr();
            for i in 1..=n {
                let v = Variable {
                    name: Box::leak(format!("q0[{i}]").into_boxed_str()),
                    description: Box::leak(
                        format!("Initial joint angle {i} (relative)").into_boxed_str(),
                    ),
                    ..param(q0_start(i), "rad")
                };
                b.scalar(v);
            }
            Span {
                first,
                len: n as u32,
            }
        },
        b.vector("qd0", n, param(0.0, "rad/s"), |i| {
            format!("Initial joint rate {i}")
        }),
        b.vector(
            "tau",
            n,
            Variable::real_input("", 0, "", 0.0, Some("N.m")),
            |i| format!("Joint torque {i}, held over the step"),
        ),
        b.vector("q", n, output("rad"), |i| {
            format!("Joint angle {i} (relative)")
        }),
        b.vector("qd", n, output("rad/s"), |i| format!("Joint rate {i}")),
        b.vector("y", 2, output("m"), |i| {
            format!("End effector, {}", ["u_r", "v_r"][i - 1])
        }),
        b.scalar(Variable {
            name: "kinetic_energy",
            description: "Kinetic energy of the arm",
            ..output("J")
        }),
    ];
    let l = layout;
    assert_eq!(
        spans,
        [
            l.l,
            l.rho,
            l.q0,
            l.qd0,
            l.tau,
            l.q,
            l.qd,
            l.y,
            l.kinetic_energy
        ]
    );
    (b.finish(), layout)
}

/// The model description of an n-link arm named `id`.
pub fn info(id: &'static str, n: usize) -> ModelInfo {
    let beams = match n {
        3 => "three uniform beams".to_string(),
        n => format!("{n} uniform beams"),
    };
    let description = format!(
        "Rigid-body dynamics of a planar arm of {beams} in a horizontal plane (Evain et al., ACC 2016, eq. 18)"
    );
    units::info(id, description, table(n).0)
}

/// The paper's arm, three links.
pub static ENTRY: ModelEntry =
    ModelEntry::built(|| info("PlanarArm", N), || Box::new(PlanarArmModel::new(N)));

/// A 5-link planar arm (the n-link proof of issue 9).
pub static ENTRY5: ModelEntry = ModelEntry::built(
    || info("PlanarArm5", 5),
    || Box::new(PlanarArmModel::new(5)),
);

/// The built arm: its dynamics and kinematics.
#[derive(Clone, Debug)]
struct Arm {
    dynamics: ArmDynamics,
    kinematics: Kinematics,
}

#[derive(Clone, Debug)]
pub struct PlanarArmModel {
    layout: Layout,
    /// Every variable's value, indexed by value reference. The outputs y and kinetic_energy are
    /// kept current by every set before initialisation (from the parameters as they stand),
    /// init, step and load.
    values: Vec<f64>,
    arm: Option<Arm>,
    /// (q, q̇) during a step (buffers, so a step allocates nothing).
    scratch: Vec<f64>,
}

impl PlanarArmModel {
    /// An n-link arm holding the start values of its table.
    pub fn new(n: usize) -> Self {
        let layout = Layout::new(n);
        let mut values = vec![0.0; layout.len];
        values[layout.l.range()].fill(0.4);
        values[layout.rho.first as usize] = RHO;
        for i in 0..n {
            values[layout.q0.vr(i) as usize] = q0_start(i + 1);
        }
        let mut m = PlanarArmModel {
            layout,
            values,
            arm: None,
            scratch: vec![0.0; 2 * n],
        };
        m.reset_state();
        m.update_derived();
        m
    }

    fn reset_state(&mut self) {
        let l = self.layout;
        reset_arm_state(&mut self.values, [l.q0, l.qd0, l.q, l.qd]);
    }

    fn build(&self) -> Result<Arm, String> {
        let l = &self.values[self.layout.l.range()];
        let rho = self.values[self.layout.rho.first as usize];
        let dynamics = ArmDynamics::new(l, rho).ok_or_else(|| {
            format!("the link lengths {l:?} and rho = {rho} must be finite and > 0")
        })?;
        let kinematics = Kinematics::new(l).ok_or("link lengths must be finite and > 0")?;
        Ok(Arm {
            dynamics,
            kinematics,
        })
    }

    /// Recomputes y and the kinetic energy from (q, q̇). Before initialisation, with the arm the
    /// parameters describe now (the initial values they imply, which FMI 2.0 asks of outputs
    /// read in initialisation mode), or NaN while those parameters describe no arm.
    fn update_derived(&mut self) {
        let l = self.layout;
        let mut preview;
        let arm = match self.arm.as_mut() {
            Some(arm) => arm,
            None => match self.build() {
                Ok(arm) => {
                    preview = arm;
                    &mut preview
                }
                Err(_) => {
                    self.values[l.y.range()].fill(f64::NAN);
                    self.values[l.kinetic_energy.first as usize] = f64::NAN;
                    return;
                }
            },
        };
        let (q, qd) = (&self.values[l.q.range()], &self.values[l.qd.range()]);
        let y = arm.kinematics.forward(q);
        let ke = arm.dynamics.kinetic_energy(q, qd);
        self.values[l.y.range()].copy_from_slice(&[y.x, y.y]);
        self.values[l.kinetic_energy.first as usize] = ke;
    }
}

/// (q, q̇) := (q0, q̇0) in the values of an arm model (the planar arm, the robot arms) whose spans
/// are `[q0, qd0, q, qd]`.
pub(crate) fn reset_arm_state(values: &mut [f64], [q0, qd0, q, qd]: [Span; 4]) {
    values.copy_within(q0.range(), q.first as usize);
    values.copy_within(qd0.range(), qd.first as usize);
}

/// A start value `value` set at `vr` shows in the state it starts before initialisation: a q0 or
/// q̇0 entry (spans as [`reset_arm_state`]'s) is copied to q or q̇. Whether `vr` was one.
pub(crate) fn show_start(
    values: &mut [f64],
    [q0, qd0, q, qd]: [Span; 4],
    vr: u32,
    value: f64,
) -> bool {
    let Some((i, state)) = q0
        .index(vr)
        .map(|i| (i, q))
        .or_else(|| qd0.index(vr).map(|i| (i, qd)))
    else {
        return false;
    };
    values[state.vr(i) as usize] = value;
    true
}

/// One communication step of an arm model whose values hold (q, q̇) and τ in the spans
/// `[q, qd, tau]`: refused beyond [`MAX_STEP`]; (q, q̇) integrated in `scratch` (2n values) by
/// `integrate`, which says whether it kept within [`MAX_SUBSTEPS`]; written back only when that
/// holds and the state stayed finite, so a refused step keeps the state before it. The planar
/// arm and the robot arms share it.
pub(crate) fn step_state(
    values: &mut [f64],
    scratch: &mut [f64],
    [q_s, qd_s, tau_s]: [Span; 3],
    h: f64,
    integrate: impl FnOnce(&mut [f64], &mut [f64], &[f64]) -> bool,
) -> Result<(), String> {
    if h > MAX_STEP {
        return Err(format!(
            "h = {h} s exceeds the longest step this model integrates ({MAX_STEP} s); use smaller communication steps"
        ));
    }
    let n = q_s.len as usize;
    scratch[..n].copy_from_slice(&values[q_s.range()]);
    scratch[n..].copy_from_slice(&values[qd_s.range()]);
    let (q, qd) = scratch.split_at_mut(n);
    let tau = &values[tau_s.range()];
    if !integrate(q, qd, tau) {
        return Err(format!(
            "the step [t, t + {h}] needs more than {MAX_SUBSTEPS} RK4 sub-steps with torques {tau:?} \
             (the arm is too fast for so long a step); the state before the step is kept"
        ));
    }
    if q.iter().chain(qd.iter()).any(|x| !x.is_finite()) {
        return Err(format!(
            "the state became non-finite over [t, t + {h}] with torques {tau:?}; the state before the step is kept"
        ));
    }
    values[q_s.range()].copy_from_slice(q);
    values[qd_s.range()].copy_from_slice(qd);
    Ok(())
}

/// The FMU state of an arm model (PlanarArm, the robot arms): its values before the outputs
/// (parameters, inputs, state) and whether it is built.
pub(crate) fn save_arm(out: &mut Vec<u8>, values: &[f64], built: bool) {
    ByteWriter(out).f64s(values).bool(built);
}

/// [`save_arm`]'s state: the `len` saved values and whether the arm was built; a non-finite value
/// is refused (`id`: the model's name, for the message).
pub(crate) fn load_arm(bytes: &[u8], len: usize, id: &str) -> Result<(Vec<f64>, bool), String> {
    let mut r = ByteReader::new(bytes);
    let saved = r.f64s(len)?;
    let built = r.bool()?;
    r.finish()?;
    if saved.iter().any(|x| !x.is_finite()) {
        return Err(format!("{id} state: non-finite value"));
    }
    Ok((saved, built))
}

impl Model for PlanarArmModel {
    fn get_real(&self, vr: u32) -> f64 {
        self.values[vr as usize]
    }

    fn set_real(&mut self, vr: u32, value: f64) -> Result<(), String> {
        let l = self.layout;
        self.values[vr as usize] = value;
        if l.parameters().contains(&(vr as usize)) {
            // Before initialisation the outputs show the initial state being set up.
            show_start(&mut self.values, [l.q0, l.qd0, l.q, l.qd], vr, value);
            if self.arm.is_none() {
                self.update_derived();
            }
        }
        Ok(())
    }

    fn exit_initialization(&mut self, _t0: f64, _w: &mut Warnings) -> Result<(), String> {
        self.arm = Some(self.build()?);
        self.reset_state();
        self.update_derived();
        Ok(())
    }

    fn do_step(&mut self, _t: f64, h: f64, _w: &mut Warnings) -> Result<(), String> {
        let l = self.layout;
        let arm = self.arm.as_mut().ok_or("the arm is not initialised")?;
        let (q, qd, tau) = (l.q, l.qd, l.tau);
        step_state(
            &mut self.values,
            &mut self.scratch,
            [q, qd, tau],
            h,
            |q, qd, tau| {
                arm.dynamics
                    .integrate_within(q, qd, tau, h, MAX_SUBSTEPS)
                    .is_ok()
            },
        )?;
        self.update_derived();
        Ok(())
    }

    fn save_state(&self, out: &mut Vec<u8>) {
        let l = self.layout;
        save_arm(out, &self.values[..l.y.first as usize], self.arm.is_some());
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let l = self.layout;
        let (saved, built) = load_arm(bytes, l.y.first as usize, "PlanarArm")?;
        let mut m = PlanarArmModel::new(l.n);
        m.values[..saved.len()].copy_from_slice(&saved);
        if built {
            m.arm = Some(m.build()?);
        }
        m.update_derived();
        *self = m;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const L: Layout = layout();

    const fn layout() -> Layout {
        // The paper arm's layout, as Layout::new(3) computes it (checked below).
        const fn s(first: u32, len: u32) -> Span {
            Span { first, len }
        }
        Layout {
            n: 3,
            l: s(0, 3),
            rho: s(3, 1),
            q0: s(4, 3),
            qd0: s(7, 3),
            tau: s(10, 3),
            q: s(13, 3),
            qd: s(16, 3),
            y: s(19, 2),
            kinetic_energy: s(21, 1),
            len: 22,
        }
    }

    const VR_Y: u32 = L.y.first;
    const VR_KE: u32 = L.kinetic_energy.first;
    const VR_TAU: u32 = L.tau.first;
    const VR_RHO: u32 = L.rho.first;

    fn q_of(m: &PlanarArmModel) -> [f64; 3] {
        m.values[L.q.range()].try_into().unwrap()
    }

    fn qd_of(m: &PlanarArmModel) -> [f64; 3] {
        m.values[L.qd.range()].try_into().unwrap()
    }

    #[test]
    fn the_layout_is_the_tables() {
        assert_eq!(Layout::new(3), L);
        for n in [1, 3, 5, 9] {
            let (vars, l) = table(n);
            assert_eq!(vars.len(), l.len);
            for (i, v) in vars.iter().enumerate() {
                assert_eq!(v.value_reference, i as u32, "{}", v.name);
            }
            assert_eq!(vars[l.q0.vr(n - 1) as usize].name, format!("q0[{n}]"));
            assert_eq!(vars[l.kinetic_energy.first as usize].name, "kinetic_energy");
        }
    }

    fn initialised() -> PlanarArmModel {
        let mut m = PlanarArmModel::new(N);
        m.exit_initialization(0.0, &mut Warnings::default())
            .unwrap();
        m
    }

    /// FMI 2.0 InitialUnknowns: read in initialisation mode, y and the kinetic energy are the
    /// initial values the parameters imply, equal to the bit to what initialisation gives.
    #[test]
    fn outputs_before_initialisation_follow_the_parameters() {
        let mut m = PlanarArmModel::new(N);
        assert!(
            (m.get_real(VR_Y) - 0.4).abs() < 1e-15,
            "the default folded arm"
        );
        for (vr, v) in [(4, 0.3), (5, 0.2), (6, 0.1), (7, 0.5), (0, 0.5)] {
            m.set_real(vr, v).unwrap();
        }
        let before: Vec<f64> = (VR_Y..=VR_KE).map(|vr| m.get_real(vr)).collect();
        m.exit_initialization(0.0, &mut Warnings::default())
            .unwrap();
        let after: Vec<f64> = (VR_Y..=VR_KE).map(|vr| m.get_real(vr)).collect();
        assert_eq!(before, after);
        let y1 = 0.5 * 0.3f64.cos() + 0.4 * 0.5f64.cos() + 0.4 * 0.6f64.cos();
        assert!(
            (before[0] - y1).abs() < 1e-15,
            "y[1] = {}, expected {y1}",
            before[0]
        );
        assert!(before[2] > 0.0, "qd0[1] = 0.5 rad/s: the arm moves");
        // Parameters that describe no arm: NaN, not a stale value.
        let mut m = PlanarArmModel::new(N);
        m.set_real(1, -0.4).unwrap();
        assert!((VR_Y..=VR_KE).all(|vr| m.get_real(vr).is_nan()));
    }

    #[test]
    fn starts_folded_at_the_paper_configuration() {
        let m = initialised();
        assert_eq!(q_of(&m), [0.0, PI, PI]);
        assert!((m.get_real(VR_Y) - 0.4).abs() < 1e-15 && m.get_real(VR_Y + 1).abs() < 1e-15);
    }

    /// The FMU's step is the core's integration, to the bit, whatever h.
    #[test]
    fn step_equals_the_core_integration() {
        let mut m = initialised();
        let mut d = ArmDynamics::new(&[0.4; 3], 3.39).unwrap();
        let (mut q, mut qd) = ([0.0, PI, PI], [0.0; 3]);
        let tau = [0.3, -0.2, 0.05];
        for (i, t) in tau.iter().enumerate() {
            m.set_real(VR_TAU + i as u32, *t).unwrap();
        }
        for h in [1e-3, 0.37, 2.5e-4] {
            m.do_step(0.0, h, &mut Warnings::default()).unwrap();
            d.integrate(&mut q, &mut qd, &tau, h);
            assert_eq!(q_of(&m).map(f64::to_bits), q.map(f64::to_bits));
            assert_eq!(qd_of(&m).map(f64::to_bits), qd.map(f64::to_bits));
        }
    }

    #[test]
    fn too_long_a_step_is_refused_and_keeps_the_state() {
        let mut m = initialised();
        let e = m.do_step(0.0, 1e6, &mut Warnings::default()).unwrap_err();
        assert!(e.contains("exceeds"), "{e}");
        assert_eq!(q_of(&m), [0.0, PI, PI]);
    }

    /// A long step under huge torques spins the arm up until its sub-steps shrink: refused on
    /// the work budget, state kept, instead of stalling the host.
    #[test]
    fn a_step_beyond_the_work_budget_is_refused_and_keeps_the_state() {
        let mut m = initialised();
        for i in 0..N {
            m.set_real(VR_TAU + i as u32, 1e6).unwrap();
        }
        let e = m
            .do_step(0.0, MAX_STEP, &mut Warnings::default())
            .unwrap_err();
        assert!(e.contains("sub-steps"), "{e}");
        assert_eq!(q_of(&m), [0.0, PI, PI]);
        assert_eq!(qd_of(&m), [0.0; 3]);
    }

    #[test]
    fn bad_parameters_are_refused_at_initialisation() {
        let mut m = PlanarArmModel::new(N);
        m.set_real(VR_RHO, 0.0).unwrap();
        let e = m
            .exit_initialization(0.0, &mut Warnings::default())
            .unwrap_err();
        assert!(e.contains("rho"), "{e}");
    }

    #[test]
    fn state_round_trip_is_bit_exact() {
        let mut m = initialised();
        m.set_real(VR_TAU, 1.0).unwrap();
        m.do_step(0.0, 0.1, &mut Warnings::default()).unwrap();
        let mut bytes = Vec::new();
        m.save_state(&mut bytes);
        let mut fresh = PlanarArmModel::new(N);
        fresh.load_state(&bytes).unwrap();
        m.do_step(0.1, 0.1, &mut Warnings::default()).unwrap();
        fresh.do_step(0.1, 0.1, &mut Warnings::default()).unwrap();
        assert_eq!(q_of(&m).map(f64::to_bits), q_of(&fresh).map(f64::to_bits));
        assert!(fresh.load_state(&bytes[1..]).is_err());
    }
}
