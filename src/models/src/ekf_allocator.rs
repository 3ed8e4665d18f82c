//! `EkfAllocator`: the allocation loop of the paper's Fig. 3 ([`eka_core::control::Controller`]) as
//! a co-simulation slave. Only the variables and the glue to the core live here.
//!
//! Semantics: the allocator is a discrete-time controller on its own sample grid
//! t0 + k Ts (t0 the start time of fmi2SetupExperiment). A communication step [t, t + h) samples
//! the inputs set before it (the measurement at t) once when a grid instant not yet sampled lies
//! before its end, t0 + k Ts < t + h - ε with ε = [`SAMPLE_TOLERANCE`] Ts, and then counts every
//! grid instant before that end as sampled; otherwise it holds `tau`. After the call `tau` is the
//! torque to hold over [t, t + h]. So h = Ts samples every step, exactly as the native loop; a
//! master that trims its last step to the stop time (a step shorter than ε just before a grid
//! instant) holds; h = 2 Ts samples every step and skips the grid instants in between (sampling
//! twice on the same held inputs would count the reference increment twice); a variable step
//! samples at the start of the step that holds each grid instant. Every step returns fmi2OK.

use super::units;
use eka_core::control::{Controller, ControllerConfig};
use eka_core::params;
use eka_fmi2::state::{ByteReader, ByteWriter};
use eka_fmi2::{
    Enumeration, Item, Model, ModelEntry, ModelInfo, Span, SpanCursor, TableBuilder, Variability,
    Variable, Warnings,
};
use nalgebra::Vector2;

/// ε of the sample grid, as a fraction of Ts: far above the rounding of a master's accumulated
/// time (62,000 additions of 1 ms stay within 10⁻¹⁰ s), far below any step a master means.
pub const SAMPLE_TOLERANCE: f64 = 1e-6;

/// The sample grid t0 + k Ts of a discrete-time controller model (the module documentation gives
/// the rule); EkfAllocator and the robot allocators share it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct SampleGrid {
    /// Start time of the grid (fmi2SetupExperiment's, at initialisation).
    pub(crate) t0: f64,
    /// k of the next grid instant not yet sampled.
    pub(crate) next: u64,
}

impl SampleGrid {
    /// A grid starting at `t0`, nothing sampled yet.
    pub fn start(t0: f64) -> Self {
        SampleGrid { t0, next: 0 }
    }

    /// Whether the step [t, t + h) samples (a grid instant not yet sampled lies before its end,
    /// within ε = SAMPLE_TOLERANCE Ts); if so, every grid instant before that end counts as
    /// sampled.
    pub fn take(&mut self, t: f64, h: f64, ts: f64) -> bool {
        let end = t + h - SAMPLE_TOLERANCE * ts;
        if self.t0 + self.next as f64 * ts >= end {
            return false; // no grid instant in this step: hold tau
        }
        // Every grid instant before the end of the step is taken by this one sample.
        self.next = ((end - self.t0) / ts).ceil().max(self.next as f64 + 1.0) as u64;
        true
    }

    pub fn write(&self, w: &mut ByteWriter) {
        w.f64(self.t0).u64(self.next);
    }

    /// Whether the grid is one a run reaching `time` leaves: it starts no later than `time`
    /// and its next instant is at most one sample ahead of it (a step to `time` takes every
    /// instant before its end). A forged grid far ahead (k = 2^64 − 1, 10^15, t0 = 1e300) would
    /// hold τ for ever with fmi2OK.
    pub fn check(&self, time: f64, ts: f64, what: &str) -> Result<(), String> {
        let tol = SAMPLE_TOLERANCE * ts + 1e-9 * time.abs();
        let next = self.t0 + self.next as f64 * ts;
        if self.t0 > time + tol || next.is_nan() || next > time + ts + tol {
            return Err(format!(
                "{what} state: the sample grid (start {:e} s, next instant {next:e} s) does not \
                 belong to time {time:e} s",
                self.t0
            ));
        }
        Ok(())
    }

    /// The grid `write` wrote; a non-finite start time is refused.
    pub fn read(r: &mut ByteReader, what: &str) -> Result<Self, String> {
        let (t0, next) = (r.f64()?, r.u64()?);
        if !t0.is_finite() {
            return Err(format!("{what} state: non-finite start time"));
        }
        Ok(SampleGrid { t0, next })
    }
}

/// Joints of the paper's arm, the `EkfAllocator` FMU's.
pub const N: usize = 3;

/// Where each variable of an n-joint allocator is. The Real variables come first, so a Real's
/// value reference is its index into the model's values; then the enumerations, then the
/// Booleans (in the order of [`params::ENUMS`] and [`params::BOOLS`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    pub n: usize,
    /// One span per entry of [`params::REAL`], in its order.
    pub tuning: Vec<Span>,
    pub l: Span,
    pub y_ref: Span,
    pub q: Span,
    pub qd: Span,
    pub tau: Span,
    pub dq: Span,
    pub w: Span,
    /// The number of Real variables (= the first enumeration's value reference).
    pub n_real: u32,
    pub enums: Span,
    pub bools: Span,
}

impl Layout {
    pub fn new(n: usize) -> Self {
        let mut c = SpanCursor::new();
        let mut span = |len| c.take(len);
        let tuning = params::REAL.iter().map(|p| span(p.len())).collect();
        let (l, y_ref, q, qd) = (span(n), span(2), span(n), span(n));
        let (tau, dq, w) = (span(n), span(n), span(2));
        let enums = span(params::ENUMS.len());
        let bools = span(params::BOOLS.len());
        let n_real = enums.first;
        Layout {
            n,
            tuning,
            l,
            y_ref,
            q,
            qd,
            tau,
            dq,
            w,
            n_real,
            enums,
            bools,
        }
    }
}

/// The `<SimpleType>`s of the enumerations, made from the core's tables (the robot allocators'
/// too).
pub(crate) fn enumeration(p: &params::EnumParam) -> &'static Enumeration {
    enumeration_as(p, p.type_name, p.description)
}

/// The enumeration of `p` under the type name `name`.
pub(crate) fn enumeration_as(
    p: &params::EnumParam,
    name: &'static str,
    description: &'static str,
) -> &'static Enumeration {
    let items: Vec<Item> = p
        .items
        .iter()
        .map(|i| Item {
            name: i.name,
            value: i.value,
            description: i.description,
        })
        .collect();
    Box::leak(Box::new(Enumeration {
        name,
        description,
        items: Box::leak(items.into_boxed_slice()),
    }))
}

/// The variable table of an n-joint allocator, declared once: the tuning values from the core's
/// [`params`] tables (names, units, start values, ranges, descriptions), the arm and the ports
/// as vectors.
pub fn table(n: usize) -> (&'static [Variable], Layout) {
    let layout = Layout::new(n);
    let defaults = params::defaults(params::DEFAULT_LENGTHS.to_vec());
    let mut b = TableBuilder::new();
    let fixed = |name: &'static str, desc: &'static str, start: f64, unit, lo, hi| {
        Variable::real_parameter(name, 0, desc, Variability::Fixed, start, unit)
            .with_real_range(Some(lo), hi)
    };
    for (p, span) in params::REAL.iter().zip(&layout.tuning) {
        let start = (p.get)(&defaults);
        // A per-block value: element i is `name[i + 1]`, its description naming the block.
        let first = b.next_vr();
        for i in 0..p.len() {
            let mut e = fixed(
                p.name,
                p.description,
                start[i],
                p.unit,
                p.rule.min(),
                p.rule.max(),
            );
            if p.len() > 1 {
                e.name = Box::leak(p.element_name(i).into_boxed_str());
                e.description = Box::leak(p.element_description(i).into_boxed_str());
            }
            b.scalar(e);
        }
        let got = Span {
            first,
            len: p.len() as u32,
        };
        assert_eq!(&got, span, "{}", p.name);
    }
    let length = fixed(
        "l",
        "",
        0.4,
        Some("m"),
        f64::MIN_POSITIVE,
        Some(eka_core::kinematics::MAX_LINK_LENGTH),
    );
    assert_eq!(
        b.vector("l", n, length, |i| format!("Length of link {i}")),
        layout.l
    );
    let input = |unit| Variable::real_input("", 0, "", 0.0, Some(unit));
    let output = |unit| Variable::real_output("", 0, "", Some(unit));
    let axis = ["u_r", "v_r"];
    assert_eq!(
        b.vector("y_ref", 2, input("m"), |i| format!(
            "Target end-effector position, {}",
            axis[i - 1]
        )),
        layout.y_ref
    );
    assert_eq!(
        b.vector("q", n, input("rad"), |i| format!(
            "Measured joint angle {i} (relative)"
        )),
        layout.q
    );
    assert_eq!(
        b.vector("qd", n, input("rad/s"), |i| format!(
            "Measured joint rate {i}"
        )),
        layout.qd
    );
    assert_eq!(
        b.vector("tau", n, output("N.m"), |i| format!(
            "Joint torque {i} to hold over the step"
        )),
        layout.tau
    );
    assert_eq!(
        b.vector("dq", n, output("rad"), |_| {
            "Joint increment allocated at the last sample".into()
        }),
        layout.dq
    );
    assert_eq!(
        b.vector("w", 2, output("m"), |i| format!(
            "Saturated reference increment at the last sample, {}",
            axis[i - 1]
        )),
        layout.w
    );
    assert_eq!(b.next_vr(), layout.n_real);
    let fixed_ = Variability::Fixed;
    for p in params::ENUMS {
        let (start, e) = ((p.get)(&defaults), enumeration(p));
        b.scalar(Variable::enumeration_parameter(
            p.name,
            0,
            p.description,
            fixed_,
            start,
            e,
        ));
    }
    for p in params::BOOLS {
        let start = (p.get)(&defaults);
        b.scalar(Variable::boolean_parameter(
            p.name,
            0,
            p.description,
            fixed_,
            start,
        ));
    }
    assert_eq!(b.next_vr(), layout.bools.first + layout.bools.len);
    (b.finish(), layout)
}

/// The model description of an n-joint allocator named `id`.
pub fn info(id: &'static str, n: usize) -> ModelInfo {
    let description = format!(
        "Control allocator of Evain et al. (ACC 2016): an EKF inverting the second-order kinematics of a planar {n}-joint arm"
    );
    units::info(id, description, table(n).0)
}

/// The paper's allocator, for the 3-joint arm.
pub static ENTRY: ModelEntry = ModelEntry::built(
    || info("EkfAllocator", N),
    || Box::new(EkfAllocator::new(N)),
);

/// The same allocator for a 5-joint planar arm (the n-link proof of issue 9).
pub static ENTRY5: ModelEntry = ModelEntry::built(
    || info("PlanarAllocator5", 5),
    || Box::new(EkfAllocator::new(5)),
);

/// The slave: every Real variable's value (indexed by value reference), the enumerations and
/// Booleans, and the controller once initialised.
#[derive(Clone)]
pub struct EkfAllocator {
    layout: std::sync::Arc<Layout>,
    reals: Vec<f64>,
    enums: Vec<i32>,
    bools: Vec<bool>,
    controller: Option<Controller>,
    grid: SampleGrid,
    /// The torques of the last sample (a buffer, so a step allocates nothing).
    tau: Vec<f64>,
}

impl EkfAllocator {
    /// An allocator for n joints holding the start values of its table.
    pub fn new(n: usize) -> Self {
        let layout = Layout::new(n);
        let d = params::defaults(params::DEFAULT_LENGTHS.to_vec());
        let mut reals = vec![0.0; layout.n_real as usize];
        for (p, span) in params::REAL.iter().zip(&layout.tuning) {
            reals[span.range()].copy_from_slice((p.get)(&d));
        }
        reals[layout.l.range()].fill(0.4);
        EkfAllocator {
            enums: params::ENUMS.iter().map(|p| (p.get)(&d)).collect(),
            bools: params::BOOLS.iter().map(|p| (p.get)(&d)).collect(),
            layout: std::sync::Arc::new(layout),
            reals,
            controller: None,
            grid: SampleGrid::default(),
            tau: vec![0.0; n],
        }
    }

    /// The core configuration the parameters describe; the core validates it.
    fn to_config(&self) -> Result<ControllerConfig, String> {
        let l = &self.layout;
        let mut c = params::defaults(self.reals[l.l.range()].to_vec());
        for (p, span) in params::REAL.iter().zip(&l.tuning) {
            (p.get_mut)(&mut c).copy_from_slice(&self.reals[span.range()]);
        }
        for (p, v) in params::ENUMS.iter().zip(&self.enums) {
            if !(p.set)(&mut c, *v) {
                return Err(format!("{} = {v} is no item of {}", p.name, p.type_name));
            }
        }
        for (p, v) in params::BOOLS.iter().zip(&self.bools) {
            (p.set)(&mut c, *v);
        }
        Ok(c)
    }
}

/// The index of `vr` in `span` (the layer calls with value references of the table only).
pub(crate) fn slot(span: Span, vr: u32) -> usize {
    span.index(vr)
        .expect("the layer checked the value reference")
}

/// The getters, the setters and `save_state` of an allocator model (EkfAllocator, the robot
/// allocators) in its `impl Model`: Reals by value reference into `self.reals`, Enumerations and
/// Booleans by their slot in `self.layout.enums` and `self.layout.bools`; the state as
/// [`save_allocator`] writes it.
macro_rules! allocator_values {
    () => {
        fn get_real(&self, vr: u32) -> f64 {
            self.reals[vr as usize]
        }

        fn reals(&self) -> Option<&[f64]> {
            Some(&self.reals)
        }

        fn reals_mut(&mut self) -> Option<&mut [f64]> {
            Some(&mut self.reals)
        }

        fn set_real(&mut self, vr: u32, value: f64) -> Result<(), String> {
            self.reals[vr as usize] = value;
            Ok(())
        }

        fn get_integer(&self, vr: u32) -> i32 {
            self.enums[$crate::ekf_allocator::slot(self.layout.enums, vr)]
        }

        fn set_integer(&mut self, vr: u32, value: i32) -> Result<(), String> {
            self.enums[$crate::ekf_allocator::slot(self.layout.enums, vr)] = value;
            Ok(())
        }

        fn get_boolean(&self, vr: u32) -> bool {
            self.bools[$crate::ekf_allocator::slot(self.layout.bools, vr)]
        }

        fn set_boolean(&mut self, vr: u32, value: bool) -> Result<(), String> {
            self.bools[$crate::ekf_allocator::slot(self.layout.bools, vr)] = value;
            Ok(())
        }

        fn save_state(&self, out: &mut Vec<u8>) {
            let values = (&self.reals[..], &self.enums[..], &self.bools[..]);
            let controller = self.controller.as_ref().map(|c| c.state());
            $crate::ekf_allocator::save_allocator(out, values, &self.grid, controller);
        }
    };
}
pub(crate) use allocator_values;

/// The FMU state of an allocator model: its variables' values (Reals, Enumerations, Booleans),
/// its sample grid, and its controller's state if it has one.
pub(crate) fn save_allocator(
    out: &mut Vec<u8>,
    (reals, enums, bools): (&[f64], &[i32], &[bool]),
    grid: &SampleGrid,
    controller: Option<Vec<f64>>,
) {
    let mut w = ByteWriter(out);
    w.f64s(reals);
    for v in enums {
        w.i32(*v);
    }
    for v in bools {
        w.bool(*v);
    }
    grid.write(&mut w);
    w.bool(controller.is_some());
    if let Some(c) = &controller {
        w.f64s(c);
    }
}

/// Whether the step [t, t + h) of an allocator samples ([`SampleGrid::take`] at its controller's
/// Ts, `ts`): then its controller and the grid as it was before the step, to put back if the
/// sample is refused; `None`, the grid unchanged, to hold tau. Not initialised: an error.
pub(crate) fn due<'a, C>(
    controller: &'a mut Option<C>,
    grid: &mut SampleGrid,
    (t, h): (f64, f64),
    ts: impl FnOnce(&C) -> f64,
) -> Result<Option<(&'a mut C, SampleGrid)>, String> {
    let ctl = controller
        .as_mut()
        .ok_or("the allocator is not initialised")?;
    let before = *grid;
    if !grid.take(t, h, ts(ctl)) {
        return Ok(None);
    }
    Ok(Some((ctl, before)))
}

/// The variables' values of [`save_allocator`]'s state back into `reals`, `enums` and `bools`
/// (their lengths the saved ones); `r` then at the sample grid.
pub(crate) fn read_values(
    r: &mut ByteReader,
    (reals, enums, bools): (&mut [f64], &mut [i32], &mut [bool]),
) -> Result<(), String> {
    reals.copy_from_slice(&r.f64s(reals.len())?);
    for v in enums.iter_mut() {
        *v = r.i32()?;
    }
    for v in bools.iter_mut() {
        *v = r.bool()?;
    }
    Ok(())
}

impl Model for EkfAllocator {
    allocator_values!();

    fn exit_initialization(&mut self, t0: f64, _w: &mut Warnings) -> Result<(), String> {
        let cfg = self.to_config()?;
        self.controller = Some(Controller::new(cfg).map_err(|e| e.to_string())?);
        let l = &self.layout;
        for s in [l.tau, l.dq, l.w] {
            self.reals[s.range()].fill(0.0);
        }
        self.grid = SampleGrid::start(t0);
        Ok(())
    }

    fn do_step(&mut self, t: f64, h: f64, _warnings: &mut Warnings) -> Result<(), String> {
        // A refused sample leaves the instance as it was before the step: the controller (undone
        // by try_sample), the grid and the outputs.
        let ts = |c: &Controller| c.config().alloc.ts;
        let Some((ctl, grid)) = due(&mut self.controller, &mut self.grid, (t, h), ts)? else {
            return Ok(()); // no grid instant in this step: hold tau
        };
        let l = &*self.layout;
        let r = &self.reals;
        let y_ref = Vector2::new(r[l.y_ref.range()][0], r[l.y_ref.range()][1]);
        let info = ctl
            .try_sample(&r[l.q.range()], &r[l.qd.range()], &y_ref, &mut self.tau)
            .map_err(|e| {
                self.grid = grid;
                e.to_string()
            })?;
        self.reals[l.tau.range()].copy_from_slice(&self.tau);
        self.reals[l.dq.range()].copy_from_slice(ctl.last_dq());
        self.reals[l.w.range()].copy_from_slice(&[info.w.x, info.w.y]);
        Ok(())
    }

    fn check_time(&self, time: f64) -> Result<(), String> {
        match &self.controller {
            Some(c) => self.grid.check(time, c.config().alloc.ts, "allocator"),
            None => Ok(()), // the grid starts at fmi2ExitInitializationMode
        }
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let mut r = ByteReader::new(bytes);
        let mut m = EkfAllocator::new(self.layout.n);
        read_values(&mut r, (&mut m.reals, &mut m.enums, &mut m.bools))?;
        m.grid = SampleGrid::read(&mut r, "EkfAllocator")?;
        if r.bool()? {
            let mut c =
                Controller::new(m.to_config()?).map_err(|e| format!("EkfAllocator state: {e}"))?;
            let n = c.state().len();
            c.set_state(&r.f64s(n)?)
                .map_err(|e| format!("EkfAllocator state: {e}"))?;
            m.controller = Some(c);
        }
        r.finish()?;
        let io = m.layout.y_ref.first as usize..m.layout.n_real as usize;
        if m.reals[io].iter().any(|x| !x.is_finite()) {
            return Err("EkfAllocator state: non-finite input or output".into());
        }
        *self = m;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use eka_fmi2::Kind;

    fn layout() -> Layout {
        Layout::new(N)
    }

    /// The span of the tuning value `name`.
    fn tuning(name: &str) -> Span {
        let k = params::REAL.iter().position(|p| p.name == name).unwrap();
        layout().tuning[k]
    }

    fn outputs(m: &EkfAllocator) -> Vec<u64> {
        let l = layout();
        m.reals[l.tau.first as usize..l.n_real as usize]
            .iter()
            .map(|x| x.to_bits())
            .collect()
    }

    /// The table's start values are the core's defaults: one source of truth, checked.
    #[test]
    fn start_values_are_the_core_defaults() {
        for n in [N, 5, 1, 12] {
            let (variables, _) = table(n);
            let m = EkfAllocator::new(n);
            for v in variables {
                match v.kind {
                    Kind::Real { start: Some(s), .. } => {
                        assert_eq!(s, m.get_real(v.value_reference), "{}", v.name)
                    }
                    Kind::Integer { start: Some(s), .. } => {
                        assert_eq!(s, m.get_integer(v.value_reference), "{}", v.name)
                    }
                    Kind::Boolean { start: Some(s) } => {
                        assert_eq!(s, m.get_boolean(v.value_reference), "{}", v.name)
                    }
                    _ => {}
                }
            }
            let core = ControllerConfig {
                lengths: vec![0.4; n],
                ..Default::default()
            };
            assert_eq!(m.to_config().unwrap(), core, "n = {n}");
        }
    }

    /// The table of the paper's allocator names its variables as the FMU contract does, on
    /// consecutive value references, every vector `name[1..n]` in order.
    #[test]
    fn vector_variables_are_consecutive_and_named_from_one() {
        for n in [N, 5] {
            let (variables, l) = table(n);
            for (i, v) in variables.iter().enumerate() {
                assert_eq!(v.value_reference, i as u32, "{}", v.name);
            }
            for (name, span) in [
                ("l", l.l),
                ("q", l.q),
                ("qd", l.qd),
                ("tau", l.tau),
                ("dq", l.dq),
            ] {
                assert_eq!(span.len as usize, n);
                for i in 0..n {
                    assert_eq!(
                        variables[span.vr(i) as usize].name,
                        format!("{name}[{}]", i + 1)
                    );
                }
            }
            assert_eq!(variables[tuning("F").vr(2) as usize].name, "F[3]");
        }
    }

    #[test]
    fn bad_parameter_combination_is_refused_at_initialisation() {
        let mut m = EkfAllocator::new(N);
        m.set_real(tuning("Ts").first, 0.0).unwrap();
        let e = m
            .exit_initialization(0.0, &mut Warnings::default())
            .unwrap_err();
        assert!(e.contains("Ts"), "{e}");
        let mut m = EkfAllocator::new(N);
        m.set_real(tuning("F").vr(1), 0.0).unwrap();
        let e = m
            .exit_initialization(0.0, &mut Warnings::default())
            .unwrap_err();
        assert!(e.contains("F[2]"), "{e}");
    }

    /// The FMU computes what the core's controller computes, to the bit.
    #[test]
    fn step_equals_the_core_controller() {
        let mut m = EkfAllocator::new(N);
        m.exit_initialization(0.0, &mut Warnings::default())
            .unwrap();
        let mut ctl = Controller::new(ControllerConfig::default()).unwrap();
        let mut tau = [0.0; N];
        for k in 0..300 {
            let t = k as f64 * 1e-3;
            let q = [
                0.1 * t.sin(),
                std::f64::consts::PI - t,
                std::f64::consts::PI + 0.5 * t,
            ];
            let qd = [0.1 * t.cos(), -1.0, 0.5];
            let y_ref = [-1.2, 0.0];
            for i in 0..N {
                m.set_real(layout().q.vr(i), q[i]).unwrap();
                m.set_real(layout().qd.vr(i), qd[i]).unwrap();
            }
            m.set_real(layout().y_ref.first, y_ref[0]).unwrap();
            m.set_real(layout().y_ref.vr(1), y_ref[1]).unwrap();
            m.do_step(t, 1e-3, &mut Warnings::default()).unwrap();
            ctl.sample(&q, &qd, &Vector2::new(y_ref[0], y_ref[1]), &mut tau);
            for i in 0..N {
                assert_eq!(m.get_real(layout().tau.vr(i)).to_bits(), tau[i].to_bits());
                assert_eq!(
                    m.get_real(layout().dq.vr(i)).to_bits(),
                    ctl.last_dq()[i].to_bits()
                );
            }
        }
    }

    /// Inputs that change every call, so that a sample on them is told from a held `tau`.
    fn set_inputs(m: &mut EkfAllocator, t: f64) -> ([f64; N], [f64; N], [f64; 2]) {
        let q = [0.2 * t.sin(), std::f64::consts::PI - 3.0 * t, 2.0 + t];
        let qd = [0.2 * t.cos(), -3.0, 1.0];
        let y_ref = [-1.2, 0.1 * t];
        for i in 0..N {
            m.set_real(layout().q.vr(i), q[i]).unwrap();
            m.set_real(layout().qd.vr(i), qd[i]).unwrap();
        }
        m.set_real(layout().y_ref.first, y_ref[0]).unwrap();
        m.set_real(layout().y_ref.vr(1), y_ref[1]).unwrap();
        (q, qd, y_ref)
    }

    /// Steps of `hs` (in units of Ts = 1 ms) from t0, the time accumulated as a master does;
    /// checks every step against the core controller sampled where `samples` says (bit for bit,
    /// `tau` held elsewhere) and that no step warns.
    fn check_schedule(t0: f64, hs: &[f64], samples: &[bool]) {
        assert_eq!(hs.len(), samples.len());
        let ts = 1e-3;
        let mut m = EkfAllocator::new(N);
        m.exit_initialization(t0, &mut Warnings::default()).unwrap();
        let mut ctl = Controller::new(ControllerConfig::default()).unwrap();
        let mut tau = [0.0; N];
        let mut t = t0;
        for (k, (&h, &sample)) in hs.iter().zip(samples).enumerate() {
            let (q, qd, y_ref) = set_inputs(&mut m, t);
            let mut w = Warnings::default();
            m.do_step(t, h * ts, &mut w).unwrap();
            assert!(w.0.is_empty(), "step {k} warned: {:?}", w.0);
            if sample {
                ctl.sample(&q, &qd, &Vector2::new(y_ref[0], y_ref[1]), &mut tau);
            }
            for i in 0..N {
                assert_eq!(
                    m.get_real(layout().tau.vr(i)).to_bits(),
                    tau[i].to_bits(),
                    "step {k} [{t}, +{h} Ts]: sampled {sample} expected"
                );
            }
            t += h * ts;
        }
    }

    /// A master that trims its last step to the stop time (OMSimulator: 5.4e-11 s after 62,000
    /// steps of 1 ms, the paper's scenario) holds tau over it: no second sample of the held
    /// inputs, no warning.
    #[test]
    fn a_trimmed_last_step_holds_and_does_not_warn() {
        let stop = ENTRY.info().default_experiment.stop_time;
        let n = (stop / 1e-3).round() as usize;
        let mut hs = vec![1.0; n];
        let mut t = 0.0;
        for _ in 0..n {
            t += 1e-3;
        }
        let trim = stop - t; // the accumulated time falls short of the stop time (62 s)
        assert!(trim > 0.0 && trim < 1e-9, "{trim}");
        hs.push(trim / 1e-3);
        let mut samples = vec![true; n];
        samples.push(false);
        check_schedule(0.0, &hs, &samples);
        // The same at the end of a step not trimmed: a step of 5.4e-11 s just before t0 + k Ts.
        check_schedule(
            2.5,
            &[1.0, 1.0, 1.0 - 5.4e-8, 5.4e-8, 1.0],
            &[true, true, true, false, true],
        );
    }

    /// h = 2 Ts samples once per step (the grid instant inside the step is skipped, not sampled
    /// on held inputs) and returns fmi2OK.
    #[test]
    fn a_step_of_two_ts_samples_once_per_step() {
        check_schedule(0.0, &[2.0; 50], &[true; 50]);
        // and any longer step likewise, then h = Ts again on the grid
        check_schedule(0.0, &[3.0, 1e4, 1.0, 1.0], &[true; 4]);
    }

    /// A variable step: each step that holds a grid instant samples at its start, once.
    #[test]
    fn a_variable_step_samples_once_per_grid_instant_it_holds() {
        #[rustfmt::skip]
        let hs = [0.5, 0.5, 0.7, 0.3, 0.4, 1.6, 0.25, 0.25, 0.25, 0.25, 3.0, 1.0, 0.1];
        // grid instant held:  0   -    1    -    2    3    4     -     -     -   5,6,7  8    9
        let samples = [
            true, false, true, false, true, true, true, false, false, false, true, true, true,
        ];
        check_schedule(0.0, &hs, &samples);
        check_schedule(-0.25, &hs, &samples); // the grid starts at the start time
    }

    /// The step of the paper's loop (h = Ts) samples every step, bit for bit as the core.
    #[test]
    fn steps_of_ts_sample_every_step() {
        check_schedule(0.0, &[1.0; 1000], &[true; 1000]);
    }

    /// The XML says what do_step does: any step size is handled.
    #[test]
    fn model_description_declares_variable_steps() {
        let xml = eka_fmi2::xml::model_description(ENTRY.info());
        assert!(
            xml.contains("canHandleVariableCommunicationStepSize=\"true\""),
            "{xml}"
        );
    }

    #[test]
    fn state_round_trip_is_bit_exact() {
        let mut m = EkfAllocator::new(N);
        m.exit_initialization(0.0, &mut Warnings::default())
            .unwrap();
        m.set_real(layout().y_ref.first, -1.2).unwrap();
        m.set_real(layout().q.vr(1), 3.0).unwrap();
        for k in 0..50 {
            m.do_step(k as f64 * 1e-3, 1e-3, &mut Warnings::default())
                .unwrap();
        }
        let mut bytes = Vec::new();
        m.save_state(&mut bytes);
        let mut fresh = EkfAllocator::new(N);
        fresh.load_state(&bytes).unwrap();
        for k in 50..100 {
            m.do_step(k as f64 * 1e-3, 1e-3, &mut Warnings::default())
                .unwrap();
            fresh
                .do_step(k as f64 * 1e-3, 1e-3, &mut Warnings::default())
                .unwrap();
            assert_eq!(outputs(&m), outputs(&fresh));
        }
        assert!(fresh.load_state(&bytes[..bytes.len() - 3]).is_err());
        let before = outputs(&fresh);
        assert!(fresh.load_state(&[1, 2, 3]).is_err());
        assert_eq!(outputs(&fresh), before, "a refused state changes nothing");
    }
}
