//! A seeded generator of random FMI call sequences with random arguments, checked against an
//! oracle of the FMI 2.0 CS state machine (plus this project's documented model behaviour).
//!
//! Each sequence instantiates one FMU (sometimes also one of the other model, whose states and
//! bytes are then offered as foreign ones), makes 1–40 random calls and frees everything. For
//! every call the oracle computes the set of statuses the spec allows in the current state with
//! those arguments; the status returned must be in it, and every fmi2Error / fmi2Warning /
//! fmi2Discard must come with a message of that status naming the function (when its category
//! is on). After every successful step the allocator's outputs are finite and |dq_i| ≤ qd_sat Ts.
//!
//! FUZZ_SEQUENCES (default 100000) and FUZZ_SEED (default 1) choose the run.
//!
//! Why hand-written rather than proptest: the generator must know the oracle's state to make
//! useful calls (live FMU states only, communication points near the FMU's time), shrinking is of
//! little use when the failing sequence is printed whole with its seed, and 1e5 sequences must
//! run in seconds; the project's seeded SplitMix64 (`eka_core::rng`, sequence k of FUZZ_SEED s is
//! its stream (s, k)) does all of it with no new dependency.

use super::ffi::*;
use super::host::record_total;
use eka_core::rng::Rng;
use std::ffi::{CString, c_char};
use std::io::Write;

/// The oracle's view of one instance; also what an FMU state captures.
#[derive(Clone, Debug)]
struct O {
    phase: Phase,
    time: f64,
    start: f64,
    stop: Option<f64>,
    /// A parameter differs from its start value: initialisation may refuse the combination.
    dirty: bool,
    /// Extreme values were set: a step may fail (arm) and the state may not serialise back.
    wild: bool,
    ts: f64,
    /// The joint-rate bound: one value (the planar allocators' `qd_sat`) or one per joint (a
    /// robot's `qd_sat[i]`).
    qd_sat: Vec<f64>,
    /// A pose-task allocator's target quaternion (`y_ref[4..7]`, their value references and
    /// values): a sample refuses one whose norm is outside [1e-6, 1e6].
    quat: Option<([u32; 4], [f64; 4])>,
}

impl O {
    /// Whether a sample may refuse the target: a pose target whose quaternion is degenerate.
    fn target_refusable(&self) -> bool {
        self.quat.is_some_and(|(_, q)| {
            let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
            !(1e-6..=1e6).contains(&n)
        })
    }

    /// The rate bound of joint `i` (0-based).
    fn qd_sat(&self, i: usize) -> f64 {
        *self.qd_sat.get(i).or(self.qd_sat.first()).unwrap_or(&0.0)
    }
}

struct Live {
    ptr: State,
    o: O,
    foreign: bool,
}

struct Run<'a> {
    rng: Rng,
    f: &'static Fmu,
    ekf: bool,
    x: Comp,
    log: &'a LogEnv,
    o: O,
    cats: [bool; 5],
    states: Vec<Live>,
    bytes: Vec<(Vec<u8>, O, bool)>,
    calls: usize,
    statuses: [usize; 5],
    trace: Vec<String>,
}

const ALL: &[Phase] = &[
    Phase::Instantiated,
    Phase::Init,
    Phase::Step,
    Phase::Terminated,
    Phase::Error,
];
// FMI 2.0 CS, §4.2.4: in the error state the getters, fmi2SetDebugLogging and every FMU-state
// function stay allowed.
const GET: &[Phase] = &[Phase::Init, Phase::Step, Phase::Terminated, Phase::Error];
const SET: &[Phase] = &[Phase::Instantiated, Phase::Init, Phase::Step];
const STATE: &[Phase] = ALL;
const STATUS: &[Phase] = &[Phase::Step, Phase::Terminated];
const CATS: [&str; 5] = [
    "logStatusWarning",
    "logStatusDiscard",
    "logStatusError",
    "logStatusFatal",
    "logCalls",
];

fn fresh_o(f: &Fmu) -> O {
    let start = |n: &str| {
        f.md.vars
            .iter()
            .find(|v| v.name == n)
            .and_then(|v| v.start)
            .unwrap_or(0.0)
    };
    O {
        phase: Phase::Instantiated,
        time: 0.0,
        start: 0.0,
        stop: None,
        dirty: false,
        wild: false,
        ts: start("Ts"),
        quat: {
            let by = |n: &str| f.md.vars.iter().find(|v| v.name == n);
            let q: Vec<_> = (4..=7).filter_map(|i| by(&format!("y_ref[{i}]"))).collect();
            // y = (x, y, z, qw, qx, qy, qz): the pose task's seven components.
            let is_quat = q.len() == 4 && by("y_ref[8]").is_none();
            is_quat.then(|| {
                let vr = [q[0].vr, q[1].vr, q[2].vr, q[3].vr];
                (
                    vr,
                    vr.map(|r| f.md.by_vr(r).and_then(|v| v.start).unwrap_or(0.0)),
                )
            })
        },
        qd_sat: if f.md.vars.iter().any(|v| v.name == "qd_sat") {
            vec![start("qd_sat")]
        } else {
            (1..)
                .map_while(|i| {
                    let n = format!("qd_sat[{i}]");
                    f.md.vars.iter().any(|v| v.name == n).then(|| start(&n))
                })
                .collect()
        },
    }
}

/// `v`, or NULL when the sequence is passing NULL pointers.
fn or_null<T>(null: bool, v: &mut T) -> *mut T {
    if null { std::ptr::null_mut() } else { v }
}

impl Run<'_> {
    /// Before initialisation, outputs read are the values the parameters imply (PlanarArm's y,
    /// kinetic_energy): NaN when changed parameters describe no arm, which
    /// fmi2ExitInitializationMode then refuses. Everything else is finite.
    fn undefined_outputs_allowed(&self) -> bool {
        self.o.dirty
            && matches!(
                self.o.phase,
                Phase::Instantiated | Phase::Init | Phase::Error
            )
    }

    fn fail(&self, msg: String) -> ! {
        panic!(
            "fuzz: {} ({}): {msg}\ncall trace of this sequence:\n  {}",
            self.f.md.id,
            "rerun with the FUZZ_SEED printed above",
            self.trace.join("\n  ")
        );
    }

    /// [`Self::check`] of a call that must succeed when `ok` and fail with fmi2Error otherwise;
    /// whether it returned fmi2OK.
    fn passes(&mut self, func: &str, args: String, allowed: &[Phase], ok: bool, s: Status) -> bool {
        self.check(func, args, allowed, &[if ok { OK } else { ERROR }], s) == OK
    }

    /// Check one call: `want` are the statuses the spec allows; on fmi2Error the oracle enters
    /// the error state. Returns the status.
    fn check(
        &mut self,
        func: &str,
        args: String,
        allowed: &[Phase],
        want: &[Status],
        s: Status,
    ) -> Status {
        self.calls += 1;
        self.trace.push(format!(
            "{func}({args}) in {:?} -> {}",
            self.o.phase,
            status_name(s)
        ));
        let want: Vec<Status> = if allowed.contains(&self.o.phase) {
            want.to_vec()
        } else {
            vec![ERROR]
        };
        if !want.contains(&s) {
            self.fail(format!(
                "{func}({args}) in {:?} returned {}, the spec allows {:?}",
                self.o.phase,
                status_name(s),
                want.iter().map(|w| status_name(*w)).collect::<Vec<_>>()
            ));
        }
        self.statuses[s as usize] += 1;
        let msgs = self.log.take();
        let cat = match s {
            WARNING => Some(0),
            DISCARD => Some(1),
            ERROR => Some(2),
            FATAL => Some(3),
            _ => None,
        };
        if let Some(c) = cat
            && self.cats[c]
            && !msgs.iter().any(|m| {
                m.status == s && m.category == CATS[c] && m.text.starts_with(&format!("{func}: "))
            })
        {
            self.fail(format!(
                "{func} returned {} without a message naming it: {msgs:?}",
                status_name(s)
            ));
        }
        if let Some(m) = msgs.iter().find(|m| m.status >= ERROR && s < ERROR) {
            self.fail(format!(
                "{func} returned {} but logged {m:?}",
                status_name(s)
            ));
        }
        if s == ERROR {
            self.o.phase = Phase::Error;
        }
        s
    }

    fn real_value(&mut self, v: Option<&Var>) -> f64 {
        let (start, min, max) = v.map_or((0.0, None, None), |v| {
            (v.start.unwrap_or(0.0), v.min, v.max)
        });
        match self.rng.below(16) {
            0..=3 => start,
            4 => self.rng.uniform(-1.0, 1.0) + start,
            5 => self.rng.uniform(-10.0, 10.0),
            6 => self.rng.pick(&[f64::NAN, f64::INFINITY, f64::NEG_INFINITY]),
            7 => self.rng.pick(&[1e300, -1e300, 1e12, -1e12, 5e-324, -0.0]),
            8 => min.map_or(0.0, |m| m - 1e-9),
            9 => max.map_or(1.0, |m| m + 1e-9),
            10 => min.unwrap_or(-1.0),
            11 => max.unwrap_or(1.0),
            12 => self
                .rng
                .pick(&[std::f64::consts::PI, -std::f64::consts::PI, 1e4, -1e4]),
            _ => start * self.rng.pick(&[0.5, 2.0, 10.0, 0.1]),
        }
    }

    /// Value references for a get/set: valid ones of any type, unknown ones, extremes.
    fn vrs(&mut self) -> Vec<u32> {
        let n = self.rng.pick(&[0, 1, 1, 1, 2, 3, 8]);
        (0..n)
            .map(|_| match self.rng.below(10) {
                0 => self.rng.pick(&[u32::MAX, self.f.md.unknown_vr(), 99, 1000]),
                _ => self.f.md.vars[self.rng.below(self.f.md.vars.len())].vr,
            })
            .collect()
    }

    /// The oracle of a get/set: fmi2Error at the first bad element, else fmi2OK.
    fn elements_ok(&self, vr: &[u32], ty: &str, values: Option<&[f64]>) -> bool {
        for (i, r) in vr.iter().enumerate() {
            let Some(v) = self.f.md.by_vr(*r) else {
                return false;
            };
            if v.ty != ty {
                return false;
            }
            if let Some(vals) = values {
                if !v.settable(self.o.phase) {
                    return false;
                }
                let x = vals[i];
                let ok = match ty {
                    "Real" => x.is_finite() && v.in_range(x),
                    "Integer" => v.in_range(x),
                    "Boolean" => x == 0.0 || x == 1.0,
                    _ => true,
                };
                if !ok {
                    return false;
                }
            }
        }
        true
    }

    fn one_call(&mut self) -> bool {
        let l = &self.f.lib;
        let x = self.x;
        let null = self.rng.chance(0.05);
        // Steered towards progress half of the time, so that the deep states (stepping,
        // terminated, restored) are exercised and not only the error state.
        let op = if self.rng.chance(0.5) {
            match self.o.phase {
                Phase::Instantiated => self.rng.pick(&[0, 1, 9, 18]),
                Phase::Init => self.rng.pick(&[2, 9, 5]),
                Phase::Step => self.rng.pick(&[14, 14, 14, 9, 5, 18, 21, 22, 24, 3]),
                Phase::Terminated => self.rng.pick(&[4, 5, 19, 21, 24]),
                Phase::Error => self.rng.pick(&[4, 19]),
            }
        } else {
            self.rng.below(27)
        };
        match op {
            0 => {
                let start = self.rng.pick(&[0.0, 0.0, 1.5, -2.0, f64::NAN]);
                let defined = self.rng.chance(0.5);
                let stop = start
                    + self
                        .rng
                        .pick(&[10.0, 0.05, 0.0, -1.0, f64::INFINITY, f64::NAN]);
                let ok = start.is_finite() && (!defined || (stop.is_finite() && stop >= start));
                let s = unsafe { (l.setup_experiment)(x, 0, 0.0, start, defined as i32, stop) };
                if self.passes(
                    "fmi2SetupExperiment",
                    format!("{start}, {defined}, {stop}"),
                    &[Phase::Instantiated],
                    ok,
                    s,
                ) {
                    self.o.start = start;
                    self.o.time = start;
                    self.o.stop = defined.then_some(stop);
                }
            }
            1 => {
                let s = unsafe { (l.enter_initialization_mode)(x) };
                if self.check(
                    "fmi2EnterInitializationMode",
                    String::new(),
                    &[Phase::Instantiated],
                    &[OK],
                    s,
                ) == OK
                {
                    self.o.phase = Phase::Init;
                }
            }
            2 => {
                let want: &[Status] = if self.o.dirty { &[OK, ERROR] } else { &[OK] };
                let s = unsafe { (l.exit_initialization_mode)(x) };
                if self.check(
                    "fmi2ExitInitializationMode",
                    String::new(),
                    &[Phase::Init],
                    want,
                    s,
                ) == OK
                {
                    self.o.phase = Phase::Step;
                    self.o.time = self.o.start;
                }
            }
            3 => {
                let s = unsafe { (l.terminate)(x) };
                if self.check("fmi2Terminate", String::new(), &[Phase::Step], &[OK], s) == OK {
                    self.o.phase = Phase::Terminated;
                }
            }
            4 => {
                let s = unsafe { (l.reset)(x) };
                self.check("fmi2Reset", String::new(), ALL, &[OK], s);
                self.o = fresh_o(self.f);
            }
            5..=7 => {
                let ty = ["Real", "Integer", "Boolean"][self.rng.below(3)];
                let vr = self.vrs();
                let (pv, pr) = (null && self.rng.chance(0.5), null);
                let vp = if pv { std::ptr::null() } else { vr.as_ptr() };
                let mut out = vec![0f64; vr.len()];
                let mut outi = vec![0i32; vr.len()];
                let (po, pi) = if pr {
                    (std::ptr::null_mut(), std::ptr::null_mut())
                } else {
                    (out.as_mut_ptr(), outi.as_mut_ptr())
                };
                let s = unsafe {
                    match ty {
                        "Real" => (l.get_real)(x, vp, vr.len(), po),
                        "Integer" => (l.get_integer)(x, vp, vr.len(), pi),
                        _ => (l.get_boolean)(x, vp, vr.len(), pi),
                    }
                };
                let ok = vr.is_empty() || (!pv && !pr && self.elements_ok(&vr, ty, None));
                let func = format!("fmi2Get{ty}");
                if self.passes(&func, format!("{vr:?}"), GET, ok, s)
                    && out.iter().any(|v| !v.is_finite())
                    && !self.undefined_outputs_allowed()
                {
                    self.fail(format!("{func}({vr:?}) returned non-finite {out:?}"));
                }
            }
            8 => {
                let vr = self.vrs();
                let mut out = vec![std::ptr::null(); vr.len()];
                let s = unsafe { (l.get_string)(x, vr.as_ptr(), vr.len(), out.as_mut_ptr()) };
                let ok = vr.is_empty();
                self.passes("fmi2GetString", format!("{vr:?}"), GET, ok, s);
            }
            9..=12 => {
                let ty = ["Real", "Real", "Integer", "Boolean"][self.rng.below(4)];
                let vr = self.vrs();
                let vals: Vec<f64> = vr
                    .iter()
                    .map(|r| {
                        let v = self.f.md.by_vr(*r).cloned();
                        match ty {
                            "Real" => self.real_value(v.as_ref()),
                            "Integer" => self.rng.pick(&[
                                0.0,
                                1.0,
                                2.0,
                                6.0,
                                7.0,
                                -1.0,
                                3.0,
                                i32::MAX as f64,
                            ]),
                            _ => self.rng.pick(&[0.0, 1.0, 1.0, 0.0, 2.0, -1.0]),
                        }
                    })
                    .collect();
                let pv = null && self.rng.chance(0.5);
                let pval = null;
                let vp = if pv { std::ptr::null() } else { vr.as_ptr() };
                let ints: Vec<i32> = vals.iter().map(|v| *v as i32).collect();
                let (pr, pi) = if pval {
                    (std::ptr::null(), std::ptr::null())
                } else {
                    (vals.as_ptr(), ints.as_ptr())
                };
                let s = unsafe {
                    match ty {
                        "Real" => (l.set_real)(x, vp, vr.len(), pr),
                        "Integer" => (l.set_integer)(x, vp, vr.len(), pi),
                        _ => (l.set_boolean)(x, vp, vr.len(), pi),
                    }
                };
                let ok = vr.is_empty() || (!pv && !pval && self.elements_ok(&vr, ty, Some(&vals)));
                let func = format!("fmi2Set{ty}");
                if self.passes(&func, format!("{vr:?} = {vals:?}"), SET, ok, s) {
                    for (r, v) in vr.iter().zip(&vals) {
                        let var = self.f.md.by_vr(*r).unwrap();
                        if var.causality == "parameter" && var.start != Some(*v) {
                            self.o.dirty = true;
                            self.o.wild = true;
                        }
                        if v.abs() > 1e6 {
                            self.o.wild = true;
                        }
                        if let Some((vrs, q)) = &mut self.o.quat
                            && let Some(i) = vrs.iter().position(|x| x == r)
                        {
                            q[i] = *v;
                        }
                        match var.name.as_str() {
                            "Ts" => self.o.ts = *v,
                            "qd_sat" => self.o.qd_sat = vec![*v],
                            n => {
                                let joint =
                                    n.strip_prefix("qd_sat[").and_then(|i| i.strip_suffix(']'));
                                if let Some(i) = joint.and_then(|i| i.parse::<usize>().ok()) {
                                    self.o.qd_sat[i - 1] = *v;
                                }
                            }
                        }
                    }
                }
            }
            13 => {
                let s = unsafe { (l.set_string)(x, [0u32].as_ptr(), 1, [c"a".as_ptr()].as_ptr()) };
                self.check("fmi2SetString", "[0]".into(), SET, &[ERROR], s);
            }
            14..=17 => self.do_step(),
            18 => {
                // fmi2GetFMUstate, new or into an existing state of this instance.
                let reuse = self.rng.chance(0.3) && self.states.iter().any(|s| !s.foreign);
                let idx = if reuse {
                    self.states.iter().position(|s| !s.foreign)
                } else {
                    None
                };
                let mut p: State = idx.map_or(std::ptr::null_mut(), |i| self.states[i].ptr);
                let s = unsafe { (l.get_fmu_state)(x, or_null(null, &mut p)) };
                let want = if null { ERROR } else { OK };
                if self.check(
                    "fmi2GetFMUstate",
                    format!("reuse {reuse}, NULL {null}"),
                    STATE,
                    &[want],
                    s,
                ) == OK
                {
                    match idx {
                        Some(i) => self.states[i].o = self.o.clone(),
                        None => self.states.push(Live {
                            ptr: p,
                            o: self.o.clone(),
                            foreign: false,
                        }),
                    }
                }
            }
            19 => {
                let (p, o, foreign) = match self.live(null) {
                    Some(i) => (
                        self.states[i].ptr,
                        Some(self.states[i].o.clone()),
                        self.states[i].foreign,
                    ),
                    None => (std::ptr::null_mut(), None, false),
                };
                let ok = o.is_some() && !foreign;
                let s = unsafe { (l.set_fmu_state)(x, p) };
                if self.passes(
                    "fmi2SetFMUstate",
                    format!("foreign {foreign}, NULL {}", p.is_null()),
                    ALL,
                    ok,
                    s,
                ) {
                    self.o = o.unwrap();
                }
            }
            20 => {
                let i = self.live(null);
                let mut p = i.map_or(std::ptr::null_mut(), |i| self.states[i].ptr);
                let foreign = i.is_some_and(|i| self.states[i].foreign);
                let s = unsafe { (l.free_fmu_state)(x, &mut p) };
                if self.passes(
                    "fmi2FreeFMUstate",
                    format!("foreign {foreign}"),
                    ALL,
                    !foreign,
                    s,
                ) {
                    if let Some(i) = i {
                        self.states.remove(i);
                    }
                    if !p.is_null() {
                        self.fail("fmi2FreeFMUstate did not set *FMUstate to NULL".into());
                    }
                }
            }
            21 => {
                let i = self.live(null);
                let p = i.map_or(std::ptr::null_mut(), |i| self.states[i].ptr);
                let ok = i.is_some_and(|i| !self.states[i].foreign);
                let mut n = 0usize;
                let s = unsafe { (l.serialized_size)(x, p, &mut n) };
                if self.passes("fmi2SerializedFMUstateSize", String::new(), STATE, ok, s) {
                    let short = self.rng.chance(0.05);
                    let mut b = vec![0u8; n];
                    let m = if short { n - 1 } else { n };
                    let s = unsafe { (l.serialize)(x, p, b.as_mut_ptr() as *mut c_char, m) };
                    if self.passes(
                        "fmi2SerializeFMUstate",
                        format!("size {m} of {n}"),
                        STATE,
                        !short,
                        s,
                    ) {
                        let o = self.states[i.unwrap()].o.clone();
                        self.bytes.push((b, o, false));
                    }
                }
            }
            22 => self.deserialize(),
            23 => {
                let on = self.rng.chance(0.7);
                let n = self.rng.pick(&[0, 0, 1, 2, 5]);
                let names: Vec<&str> = (0..n)
                    .map(|_| {
                        if self.rng.chance(0.1) {
                            "bogus"
                        } else {
                            CATS[self.rng.below(5)]
                        }
                    })
                    .collect();
                let cs: Vec<CString> = names.iter().map(|s| CString::new(*s).unwrap()).collect();
                let ps: Vec<*const c_char> = cs.iter().map(|c| c.as_ptr()).collect();
                let pp = if null && n > 0 {
                    std::ptr::null()
                } else {
                    ps.as_ptr()
                };
                let ok = !(names.contains(&"bogus") || null && n > 0);
                let s = unsafe { (l.set_debug_logging)(x, on as i32, n, pp) };
                let allowed = ALL;
                if self.passes(
                    "fmi2SetDebugLogging",
                    format!("{on}, {names:?}"),
                    allowed,
                    ok,
                    s,
                ) {
                    if n == 0 {
                        self.cats = [on; 5];
                    } else {
                        for nm in names {
                            self.cats[CATS.iter().position(|c| *c == nm).unwrap()] = on;
                        }
                    }
                }
            }
            24 => {
                let kind = self.rng.pick(&[0, 1, 2, 3, -1, 4]);
                let which = self.rng.below(5);
                let (mut vs, mut vr, mut vi, mut vp) = (0, 0.0, 0, std::ptr::null());
                let s = unsafe {
                    match which {
                        0 => (l.get_status)(x, kind, or_null(null, &mut vs)),
                        1 => (l.get_real_status)(x, kind, or_null(null, &mut vr)),
                        2 => (l.get_integer_status)(x, kind, or_null(null, &mut vi)),
                        3 => (l.get_boolean_status)(x, kind, or_null(null, &mut vi)),
                        _ => (l.get_string_status)(x, kind, or_null(null, &mut vp)),
                    }
                };
                let want = if !(0..=3).contains(&kind) || null {
                    ERROR
                } else if (which == 1 && kind == LAST_SUCCESSFUL_TIME)
                    || (which == 3 && kind == TERMINATED)
                {
                    OK
                } else {
                    DISCARD
                };
                let func = [
                    "fmi2GetStatus",
                    "fmi2GetRealStatus",
                    "fmi2GetIntegerStatus",
                    "fmi2GetBooleanStatus",
                    "fmi2GetStringStatus",
                ][which];
                if self.check(func, format!("kind {kind}"), STATUS, &[want], s) == OK
                    && which == 1
                    && vr.to_bits() != self.o.time.to_bits()
                    && self.o.phase != Phase::Error
                {
                    // The last successful time is the FMU's time (set by setup, init and steps).
                    if (vr - self.o.time).abs() > 1e-9 * self.o.time.abs().max(1.0) {
                        self.fail(format!("fmi2LastSuccessfulTime {vr} ≠ {}", self.o.time));
                    }
                }
            }
            25 => {
                let which = self.rng.below(4);
                let (vr, o, mut r) = (0u32, 1i32, 0.0);
                let s = unsafe {
                    match which {
                        0 => (l.get_directional_derivative)(x, &vr, 1, &vr, 1, &r, &mut r),
                        1 => (l.set_real_input_derivatives)(x, &vr, 1, &o, &r),
                        2 => (l.get_real_output_derivatives)(x, &vr, 1, &o, &mut r),
                        _ => (l.cancel_step)(x),
                    }
                };
                let func = [
                    "fmi2GetDirectionalDerivative",
                    "fmi2SetRealInputDerivatives",
                    "fmi2GetRealOutputDerivatives",
                    "fmi2CancelStep",
                ][which];
                self.check(func, String::new(), ALL, &[ERROR], s);
            }
            _ => return false, // fmi2FreeInstance, in whatever state
        }
        true
    }

    /// A random live state (own or foreign), or None for a NULL one.
    fn live(&mut self, null: bool) -> Option<usize> {
        if null || self.states.is_empty() {
            None
        } else {
            Some(self.rng.below(self.states.len()))
        }
    }

    fn do_step(&mut self) {
        let l = &self.f.lib;
        let o = &self.o;
        let step = self.f.md.step;
        let t = match self.rng.below(12) {
            0 => o.time + 1e-3,
            1 => o.time - 1e-3,
            2 => f64::NAN,
            3 => o.time + 1e-13,
            _ => o.time,
        };
        let h = match self.rng.below(16) {
            0 => 0.0,
            1 => -step,
            2 => f64::NAN,
            3 => 1e6,
            4 => 150.0,
            5 => 1e-2,
            6 => 1e-6,
            _ => step,
        };
        let mut ok = t.is_finite()
            && h.is_finite()
            && h > 0.0
            && (t - o.time).abs() <= 1e-9 * o.time.abs().max(1.0);
        if let Some(stop) = o.stop
            && t + h > stop + 1e-9 * stop.abs().max(1.0)
        {
            ok = false;
        }
        let want: Vec<Status> = if !ok {
            vec![ERROR]
        } else if self.ekf && (o.wild || o.target_refusable()) {
            vec![OK, ERROR] // a sample may refuse what would not be finite, or the target
        } else if self.ekf {
            vec![OK] // any h: a sample or a hold (README, Semantics)
        } else if h > 100.0 {
            vec![ERROR]
        } else if o.wild {
            vec![OK, ERROR]
        } else {
            vec![OK]
        };
        let s = unsafe { (l.do_step)(self.x, t, h, 0) };
        if self.check(
            "fmi2DoStep",
            format!("{t:?}, {h:?}"),
            &[Phase::Step],
            &want,
            s,
        ) <= WARNING
        {
            self.o.time = t + h;
            let md = &self.f.md;
            let outs: Vec<&Var> = md.vars.iter().filter(|v| v.causality == "output").collect();
            let vr: Vec<u32> = outs.iter().map(|v| v.vr).collect();
            let mut out = vec![0.0; vr.len()];
            assert_eq!(
                unsafe { (l.get_real)(self.x, vr.as_ptr(), vr.len(), out.as_mut_ptr()) },
                OK
            );
            self.log.clear();
            if out.iter().any(|v| !v.is_finite()) {
                self.fail(format!("non-finite outputs after a step: {out:?}"));
            }
            if self.ekf {
                for (v, x) in outs.iter().zip(&out) {
                    let joint = v.name.strip_prefix("dq[").and_then(|i| i.strip_suffix(']'));
                    let Some(i) = joint.and_then(|i| i.parse::<usize>().ok()) else {
                        continue;
                    };
                    let bound = self.o.qd_sat(i - 1) * self.o.ts * (1.0 + 1e-12);
                    if x.abs() > bound {
                        self.fail(format!("{} = {x} exceeds qd_sat Ts = {bound}", v.name));
                    }
                }
            }
        }
    }

    fn deserialize(&mut self) {
        let l = &self.f.lib;
        if self.bytes.is_empty() {
            return;
        }
        let (mut b, o, foreign) = self.bytes[self.rng.below(self.bytes.len())].clone();
        let mutated = match self.rng.below(6) {
            0 => {
                let n = self.rng.below(b.len());
                b.truncate(n);
                true
            }
            1 => {
                let i = self.rng.below(b.len());
                b[i] ^= 1 + self.rng.below(255) as u8;
                true
            }
            2 => {
                for _ in 0..1 + self.rng.below(8) {
                    b.push(self.rng.next_u64() as u8);
                }
                true
            }
            _ => false,
        };
        let mut p: State = std::ptr::null_mut();
        let s = unsafe { (l.deserialize)(self.x, b.as_ptr() as *const c_char, b.len(), &mut p) };
        let want: &[Status] = if mutated || foreign {
            &[ERROR]
        } else if o.wild {
            &[OK, ERROR]
        } else {
            &[OK]
        };
        if self.check(
            "fmi2DeSerializeFMUstate",
            format!("mutated {mutated}, foreign {foreign}"),
            STATE,
            want,
            s,
        ) == OK
        {
            self.states.push(Live {
                ptr: p,
                o,
                foreign: false,
            });
        } else if !p.is_null() {
            self.fail("a refused fmi2DeSerializeFMUstate returned a state".into());
        }
    }
}

/// One sequence; returns the model it drove.
fn sequence(seed: u64, seq: usize, totals: &mut (usize, [usize; 5], usize)) -> &'static str {
    let mut rng = Rng::new(seed, seq as u64);
    // Every registered model; the next one is the source of foreign states and GUIDs.
    let ids = super::host::model_ids();
    let k = rng.below(ids.len());
    let (f, other) = (fmu(ids[k]), fmu(ids[(k + 1) % ids.len()]));
    let (res, other_res) = (
        CString::new(f.resource_uri()).unwrap(),
        CString::new(other.resource_uri()).unwrap(),
    );
    let log = LogEnv::new();
    let cb = log.callbacks();
    let logging_on = rng.chance(0.5);
    // Sometimes first a refused instantiation (wrong GUID): NULL and a message.
    if rng.chance(0.05) {
        let c = unsafe {
            (f.lib.instantiate)(
                c"bad".as_ptr(),
                CS,
                c"{nope}".as_ptr(),
                res.as_ptr(),
                &cb,
                0,
                0,
            )
        };
        assert!(c.is_null(), "a wrong GUID was instantiated");
        assert!(
            log.take()
                .iter()
                .any(|m| m.text.starts_with("fmi2Instantiate: "))
        );
        totals.2 += 1;
    }
    let g = CString::new(f.md.guid.as_str()).unwrap();
    let x = unsafe {
        (f.lib.instantiate)(
            c"fuzz".as_ptr(),
            CS,
            g.as_ptr(),
            res.as_ptr(),
            &cb,
            0,
            logging_on as i32,
        )
    };
    assert!(
        !x.is_null(),
        "{}: instantiation failed: {:?}",
        f.md.id,
        log.take()
    );
    let mut r = Run {
        rng,
        f,
        ekf: super::host::is_allocator(ids[k]),
        x,
        log: &log,
        o: fresh_o(f),
        cats: [logging_on, logging_on, true, true, logging_on],
        states: Vec::new(),
        bytes: Vec::new(),
        calls: 1,
        statuses: [0; 5],
        trace: vec![format!(
            "fmi2Instantiate({}, loggingOn {logging_on}) [sequence {seq}]",
            f.md.id
        )],
    };
    log.clear();
    // Sometimes an instance of the other model, whose state and bytes are offered as foreign.
    let foreign = if r.rng.chance(0.2) {
        let olog = LogEnv::new();
        let ocb = olog.callbacks();
        let og = CString::new(other.md.guid.as_str()).unwrap();
        let y = unsafe {
            (other.lib.instantiate)(
                c"other".as_ptr(),
                CS,
                og.as_ptr(),
                other_res.as_ptr(),
                &ocb,
                0,
                0,
            )
        };
        let mut p: State = std::ptr::null_mut();
        let mut n = 0usize;
        unsafe {
            assert_eq!((other.lib.get_fmu_state)(y, &mut p), OK);
            assert_eq!((other.lib.serialized_size)(y, p, &mut n), OK);
            let mut b = vec![0u8; n];
            assert_eq!(
                (other.lib.serialize)(y, p, b.as_mut_ptr() as *mut c_char, n),
                OK
            );
            r.bytes.push((b, fresh_o(other), true));
        }
        r.states.push(Live {
            ptr: p,
            o: fresh_o(other),
            foreign: true,
        });
        Some((y, p, olog))
    } else {
        None
    };
    let n = 1 + r.rng.below(40);
    for _ in 0..n {
        if !r.one_call() {
            break;
        }
    }
    // Free every own state (in any state but fatal this works), then the instances.
    for s in std::mem::take(&mut r.states) {
        if !s.foreign {
            let mut p = s.ptr;
            let st = unsafe { (f.lib.free_fmu_state)(x, &mut p) };
            if st != OK {
                r.fail(format!(
                    "fmi2FreeFMUstate at the end gave {}",
                    status_name(st)
                ));
            }
        }
    }
    unsafe { (f.lib.free_instance)(x) };
    r.calls += 1;
    if let Some((y, mut p, _olog)) = foreign {
        unsafe {
            assert_eq!((other.lib.free_fmu_state)(y, &mut p), OK);
            (other.lib.free_instance)(y);
        }
    }
    totals.0 += r.calls;
    for i in 0..5 {
        totals.1[i] += r.statuses[i];
    }
    ids[k]
}

pub fn run() {
    let n: usize = std::env::var("FUZZ_SEQUENCES")
        .ok()
        .map_or(100_000, |s| s.parse().expect("FUZZ_SEQUENCES"));
    let seed: u64 = std::env::var("FUZZ_SEED")
        .ok()
        .map_or(1, |s| s.parse().expect("FUZZ_SEED"));
    println!("fuzz: {n} sequences, FUZZ_SEED={seed}");
    let t0 = std::time::Instant::now();
    let mut totals = (0usize, [0usize; 5], 0usize);
    // A progress line a second, in bench-quality's form, straight to stderr: libtest captures
    // eprintln! but not the stream itself, so it shows while `make test-robust` runs.
    let mut shown = t0;
    let mut per_model = std::collections::BTreeMap::<&str, usize>::new();
    for seq in 0..n {
        *per_model
            .entry(sequence(seed, seq, &mut totals))
            .or_default() += 1;
        if shown.elapsed().as_secs_f64() >= 1.0 {
            shown = std::time::Instant::now();
            let el = t0.elapsed().as_secs_f64();
            let left = el * (n - seq - 1) as f64 / (seq + 1) as f64;
            let _ = write!(
                std::io::stderr(),
                "\rfuzz: {}/{n} sequences, {el:.0} s elapsed, ~{left:.0} s left   ",
                seq + 1
            );
        }
    }
    if shown != t0 {
        let _ = writeln!(
            std::io::stderr(),
            "\rfuzz: {n} sequences in {:.1} s{:30}",
            t0.elapsed().as_secs_f64(),
            ""
        );
    }
    let (calls, st, bad_guid) = totals;
    println!(
        "fuzz: {n} sequences, {calls} calls ({bad_guid} refused instantiations) in {:.1} s; statuses: {} OK, {} Warning, {} Discard, {} Error, {} Fatal; 0 oracle violations",
        t0.elapsed().as_secs_f64(),
        st[0],
        st[1],
        st[2],
        st[3],
        st[4]
    );
    record_total("fuzz_sequences", n);
    record_total("fuzz_calls", calls);
    // Per library: the robots' FMUs share one generic library per side (Panda and UR5 alike).
    let mut per_library = std::collections::BTreeMap::<String, usize>::new();
    for (id, count) in &per_model {
        let f = fmu(id);
        let library = if f.dir.join("resources/robot.txt").is_file() {
            let side = if super::host::is_allocator(id) {
                "allocator"
            } else {
                "arm"
            };
            format!("robot {side} library")
        } else {
            (*id).to_string()
        };
        *per_library.entry(library).or_default() += count;
    }
    for (library, count) in &per_library {
        println!("fuzz: {count} sequences on {library}");
        record_total(&format!("fuzz_sequences {library}"), *count);
    }
}
