//! A small host on top of [`super::ffi`]: an instance with its own log recorder, driving it into
//! a state, a checker that records every case and its failures, and the allocator + arm closed
//! loop wired through the two FMUs.

use super::ffi::*;
use std::ffi::{CString, c_char};
use std::sync::OnceLock;

/// The modelIdentifier of every shipped model: the registry's (`eka_models::REGISTRY`), in its
/// order, then every robot FMU found in the FMU directory (one whose `resources/` holds a robot
/// description: the shipped Panda and UR5 pairs that `make fmus` writes, and any pair `make
/// robot-fmus` left there), sorted. A model added to either is tested and fuzzed through its
/// packaged FMU without editing the tests.
pub fn model_ids() -> Vec<&'static str> {
    static IDS: OnceLock<Vec<&'static str>> = OnceLock::new();
    IDS.get_or_init(|| {
        let mut ids: Vec<&'static str> = (eka_models::REGISTRY.iter())
            .map(|e| e.info().model_identifier)
            .collect();
        let mut robots: Vec<String> = std::fs::read_dir(fmu_dir())
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .filter(|e| {
                        let p = e
                            .path()
                            .join("resources")
                            .join(eka_models::robot::RESOURCE_DESCRIPTION);
                        p.is_file()
                    })
                    .filter_map(|e| e.file_name().into_string().ok())
                    .collect()
            })
            .unwrap_or_default();
        robots.sort();
        ids.extend(robots.into_iter().map(|s| &*Box::leak(s.into_boxed_str())));
        ids
    })
    .clone()
}

/// Whether model `id` is an allocator (a discrete controller that samples or holds over any
/// step), told from its table: it has a `method`. The others are arms, which integrate and
/// refuse a step longer than they integrate.
pub fn is_allocator(id: &str) -> bool {
    fmu(id).md.vars.iter().any(|v| v.name == "method")
}

pub struct Inst {
    pub f: &'static Fmu,
    pub c: Comp,
    pub log: Box<LogEnv>,
    pub time: f64,
}

// An instance is used by one thread at a time, as the standard requires; moving it is fine.
unsafe impl Send for Inst {}

impl Inst {
    pub fn new(f: &'static Fmu, name: &str, logging_on: bool) -> Inst {
        let log = LogEnv::new();
        let cb = log.callbacks();
        let n = CString::new(name).unwrap();
        let g = CString::new(f.md.guid.as_str()).unwrap();
        let r = CString::new(f.resource_uri()).unwrap();
        // SAFETY: valid strings and callbacks; the recorder outlives the instance (dropped after).
        let c = unsafe {
            (f.lib.instantiate)(
                n.as_ptr(),
                CS,
                g.as_ptr(),
                r.as_ptr(),
                &cb,
                0,
                logging_on as i32,
            )
        };
        assert!(
            !c.is_null(),
            "{} ({}): fmi2Instantiate failed: {:?}",
            f.md.id,
            f.lib.path.display(),
            log.take()
        );
        Inst {
            f,
            c,
            log,
            time: 0.0,
        }
    }
    pub fn lib(&self) -> &Lib {
        &self.f.lib
    }
    pub fn vr(&self, name: &str) -> u32 {
        self.f.md.vr(name)
    }

    pub fn setup(&mut self, stop: Option<f64>) -> Status {
        self.time = 0.0;
        unsafe {
            (self.lib().setup_experiment)(
                self.c,
                0,
                0.0,
                0.0,
                stop.is_some() as i32,
                stop.unwrap_or(0.0),
            )
        }
    }
    pub fn enter(&self) -> Status {
        unsafe { (self.lib().enter_initialization_mode)(self.c) }
    }
    pub fn exit(&self) -> Status {
        unsafe { (self.lib().exit_initialization_mode)(self.c) }
    }
    pub fn init(&mut self) {
        assert_eq!(self.setup(None), OK);
        assert_eq!(self.enter(), OK);
        assert_eq!(self.exit(), OK, "{:?}", self.log.take());
    }
    pub fn step(&mut self, h: f64) -> Status {
        let s = unsafe { (self.lib().do_step)(self.c, self.time, h, 0) };
        if s <= WARNING {
            self.time += h;
        }
        s
    }
    pub fn set_reals(&self, names: &[&str], v: &[f64]) -> Status {
        let vr: Vec<u32> = names.iter().map(|n| self.vr(n)).collect();
        unsafe { (self.lib().set_real)(self.c, vr.as_ptr(), vr.len(), v.as_ptr()) }
    }
    pub fn get_reals(&self, names: &[&str]) -> Vec<f64> {
        let vr: Vec<u32> = names.iter().map(|n| self.vr(n)).collect();
        let mut v = vec![0.0; vr.len()];
        let s = unsafe { (self.lib().get_real)(self.c, vr.as_ptr(), vr.len(), v.as_mut_ptr()) };
        assert_eq!(s, OK, "fmi2GetReal {names:?}: {:?}", self.log.take());
        v
    }
    /// Every Real output, in modelDescription order.
    pub fn outputs(&self) -> Vec<f64> {
        let names: Vec<&str> = self
            .f
            .md
            .vars
            .iter()
            .filter(|v| v.causality == "output" && v.ty == "Real")
            .map(|v| v.name.as_str())
            .collect();
        self.get_reals(&names)
    }
    pub fn get_state(&self) -> State {
        let mut s: State = std::ptr::null_mut();
        assert_eq!(unsafe { (self.lib().get_fmu_state)(self.c, &mut s) }, OK);
        s
    }
    pub fn set_state(&self, s: State) -> Status {
        unsafe { (self.lib().set_fmu_state)(self.c, s) }
    }
    pub fn free_state(&self, mut s: State) {
        assert_eq!(unsafe { (self.lib().free_fmu_state)(self.c, &mut s) }, OK);
        assert!(s.is_null());
    }
    pub fn serialize(&self, s: State) -> Vec<u8> {
        let mut n = 0usize;
        assert_eq!(
            unsafe { (self.lib().serialized_size)(self.c, s, &mut n) },
            OK
        );
        let mut b = vec![0u8; n];
        let st = unsafe { (self.lib().serialize)(self.c, s, b.as_mut_ptr() as *mut c_char, n) };
        assert_eq!(st, OK);
        b
    }
    pub fn deserialize(&self, b: &[u8]) -> (Status, State) {
        let mut s: State = std::ptr::null_mut();
        let st = unsafe {
            (self.lib().deserialize)(self.c, b.as_ptr() as *const c_char, b.len(), &mut s)
        };
        (st, s)
    }

    /// Drive a fresh instance into `phase` (Error: by a step of negative size).
    pub fn drive_to(&mut self, phase: Phase) {
        match phase {
            Phase::Instantiated => {}
            Phase::Init => {
                assert_eq!(self.setup(None), OK);
                assert_eq!(self.enter(), OK);
            }
            Phase::Step => self.init(),
            Phase::Terminated => {
                self.init();
                assert_eq!(unsafe { (self.lib().terminate)(self.c) }, OK);
            }
            Phase::Error => {
                self.init();
                assert_eq!(unsafe { (self.lib().do_step)(self.c, 0.0, -1.0, 0) }, ERROR);
            }
        }
        self.log.clear();
    }
}

impl Drop for Inst {
    fn drop(&mut self) {
        unsafe { (self.f.lib.free_instance)(self.c) };
    }
}

/// Counts cases and collects failures, so that one run reports all of them.
#[derive(Default)]
pub struct Checker {
    pub cases: usize,
    pub failures: Vec<String>,
}

impl Checker {
    pub fn ok(&mut self, cond: bool, what: impl FnOnce() -> String) {
        self.cases += 1;
        if !cond {
            self.failures.push(what());
        }
    }

    /// `status` is `want`, and (for fmi2Error/fmi2Discard/fmi2Warning) a message of that status
    /// was logged that names `func` and contains every one of `needles` (case-insensitive).
    pub fn status(
        &mut self,
        what: &str,
        status: Status,
        want: Status,
        msgs: &[Msg],
        func: &str,
        needles: &[&str],
    ) {
        self.cases += 1;
        if status != want {
            self.failures.push(format!(
                "{what}: {func} returned {} instead of {}; log: {msgs:?}",
                status_name(status),
                status_name(want)
            ));
            return;
        }
        if want == OK {
            return;
        }
        let named = msgs.iter().any(|m| {
            let t = m.text.to_lowercase();
            m.status == want
                && m.text.contains(func)
                && needles.iter().all(|n| t.contains(&n.to_lowercase()))
        });
        if !named {
            self.failures.push(format!(
                "{what}: {func} returned {} but logged no {} message naming it and containing \
                 {needles:?}; log: {msgs:?}",
                status_name(status),
                status_name(want)
            ));
        }
    }

    pub fn finish(self, name: &str) -> usize {
        println!(
            "{name}: {} cases, {} failures",
            self.cases,
            self.failures.len()
        );
        record_total(name, self.cases);
        if !self.failures.is_empty() {
            panic!(
                "{name}: {} of {} cases failed:\n  {}",
                self.failures.len(),
                self.cases,
                self.failures.join("\n  ")
            );
        }
        self.cases
    }
}

/// Appends "name cases" to $ROBUSTNESS_TOTALS if set (the make target sums them for the docs).
pub fn record_total(name: &str, n: usize) {
    if let Some(p) = std::env::var_os("ROBUSTNESS_TOTALS") {
        use std::io::Write;
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(p)
            .unwrap();
        writeln!(f, "{name} {n}").unwrap();
    }
}

// ------------------------------------------------------------------------------------------------
// The allocator and the arm in closed loop, through the two FMUs.

pub const Q: [&str; 3] = ["q[1]", "q[2]", "q[3]"];
pub const QD: [&str; 3] = ["qd[1]", "qd[2]", "qd[3]"];
pub const TAU: [&str; 3] = ["tau[1]", "tau[2]", "tau[3]"];
pub const DQ: [&str; 3] = ["dq[1]", "dq[2]", "dq[3]"];
pub const Y: [&str; 2] = ["y[1]", "y[2]"];
pub const Y_REF: [&str; 2] = ["y_ref[1]", "y_ref[2]"];

pub struct Loop {
    pub alloc: Inst,
    pub arm: Inst,
    pub ts: f64,
}

/// One sample of the loop.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    pub y: [f64; 2],
    pub q: [f64; 3],
    pub dq: [f64; 3],
    pub tau: [f64; 3],
}

impl Sample {
    pub fn bits(&self) -> Vec<u64> {
        self.y
            .iter()
            .chain(&self.q)
            .chain(&self.dq)
            .chain(&self.tau)
            .map(|x| x.to_bits())
            .collect()
    }
}

impl Loop {
    /// Both FMUs initialised with their defaults plus `alloc_params` (name, value) on the
    /// allocator and `arm_params` on the arm.
    pub fn new(alloc_params: &[(&str, f64)], arm_params: &[(&str, f64)]) -> Loop {
        let mut alloc = Inst::new(fmu("EkfAllocator"), "allocator", false);
        let mut arm = Inst::new(fmu("PlanarArm"), "arm", false);
        for (inst, params) in [(&mut alloc, alloc_params), (&mut arm, arm_params)] {
            for (n, v) in params {
                assert_eq!(
                    inst.set_reals(&[n], &[*v]),
                    OK,
                    "{n} = {v}: {:?}",
                    inst.log.take()
                );
            }
            inst.init();
        }
        let ts = alloc.get_reals(&["Ts"])[0];
        Loop { alloc, arm, ts }
    }

    pub fn step(&mut self, y_ref: [f64; 2]) -> Sample {
        let q = self.arm.get_reals(&Q);
        let qd = self.arm.get_reals(&QD);
        let y = self.arm.get_reals(&Y);
        assert_eq!(self.alloc.set_reals(&Q, &q), OK);
        assert_eq!(self.alloc.set_reals(&QD, &qd), OK);
        assert_eq!(self.alloc.set_reals(&Y_REF, &y_ref), OK, "{y_ref:?}");
        let s = self.alloc.step(self.ts);
        assert_eq!(s, OK, "allocator step: {:?}", self.alloc.log.take());
        let tau = self.alloc.get_reals(&TAU);
        let dq = self.alloc.get_reals(&DQ);
        assert_eq!(self.arm.set_reals(&TAU, &tau), OK);
        let s = self.arm.step(self.ts);
        assert_eq!(s, OK, "arm step: {:?}", self.arm.log.take());
        Sample {
            y: [y[0], y[1]],
            q: [q[0], q[1], q[2]],
            dq: [dq[0], dq[1], dq[2]],
            tau: [tau[0], tau[1], tau[2]],
        }
    }
}
