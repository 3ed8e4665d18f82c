//! The packaged FMI 3.0 libraries (target/fmu3/<id>/binaries/x86_64-linux/<id>.so), the robots'
//! generic ones among them, under a state-machine fuzzer, as a foreign host drives them: dlopen,
//! the instantiationToken and the variables read from each modelDescription.xml, the robot read
//! from the unpacked FMU's resources/.
//!
//! Random sequences of 40 calls (half of them the life-cycle call that leads on from the current
//! state, so that every state is visited): after each call the status is fmi3OK exactly when the
//! FMI 3.0 Co-Simulation state machine allows the call there (the table of
//! src/fmi3/src/tests.rs's in-process fuzzer, which drives the planar allocator linked in), every
//! refusal is logged with a message, and after every successful step every Float64 output is
//! finite. One of the calls sets the first input to an extreme value (±1e308, 1e300, 1e154, the
//! smallest normal, a negative subnormal): from then on a step may also refuse, with a message,
//! but never return fmi3OK with a non-finite output. Seeded (FMI3_FUZZ_SEED, default 1; FMI3_FUZZ_SEQUENCES, default 440,000 over the FMUs
//! found, so that each robot library, shared by the Panda's and the UR5's FMUs, gets 1e5 and
//! more). `#[ignore]`d in a plain `cargo test`: `make test-fuzz3` (part of `make test-deep`) packages
//! the FMUs first.
#![allow(clippy::missing_safety_doc)]

use eka_fmi3::types::*;
use fmi3Status::*;
use std::ffi::{CStr, CString, c_void};
use std::path::{Path, PathBuf};
use std::ptr::{null, null_mut};
use std::sync::Mutex;

type Inst = fmi3Instance;

/// The functions the fuzzer calls, resolved by dlsym.
struct Lib {
    instantiate: unsafe extern "C" fn(
        fmi3String,
        fmi3String,
        fmi3String,
        fmi3Boolean,
        fmi3Boolean,
        fmi3Boolean,
        fmi3Boolean,
        *const fmi3ValueReference,
        usize,
        fmi3InstanceEnvironment,
        fmi3LogMessageCallback,
        fmi3IntermediateUpdateCallback,
    ) -> Inst,
    free: unsafe extern "C" fn(Inst),
    debug: unsafe extern "C" fn(Inst, fmi3Boolean, usize, *const fmi3String) -> fmi3Status,
    enter_init: unsafe extern "C" fn(Inst, fmi3Boolean, f64, f64, fmi3Boolean, f64) -> fmi3Status,
    exit_init: unsafe extern "C" fn(Inst) -> fmi3Status,
    enter_event: unsafe extern "C" fn(Inst) -> fmi3Status,
    terminate: unsafe extern "C" fn(Inst) -> fmi3Status,
    reset: unsafe extern "C" fn(Inst) -> fmi3Status,
    get_f64: unsafe extern "C" fn(Inst, *const u32, usize, *mut f64, usize) -> fmi3Status,
    set_f64: unsafe extern "C" fn(Inst, *const u32, usize, *const f64, usize) -> fmi3Status,
    get_state: unsafe extern "C" fn(Inst, *mut fmi3FMUState) -> fmi3Status,
    set_state: unsafe extern "C" fn(Inst, fmi3FMUState) -> fmi3Status,
    free_state: unsafe extern "C" fn(Inst, *mut fmi3FMUState) -> fmi3Status,
    state_size: unsafe extern "C" fn(Inst, fmi3FMUState, *mut usize) -> fmi3Status,
    serialize: unsafe extern "C" fn(Inst, fmi3FMUState, *mut u8, usize) -> fmi3Status,
    deserialize: unsafe extern "C" fn(Inst, *const u8, usize, *mut fmi3FMUState) -> fmi3Status,
    do_step: unsafe extern "C" fn(
        Inst,
        f64,
        f64,
        fmi3Boolean,
        *mut fmi3Boolean,
        *mut fmi3Boolean,
        *mut fmi3Boolean,
        *mut f64,
    ) -> fmi3Status,
}

/// A symbol as the function type it has.
unsafe fn cast<F: Copy>(p: *mut c_void) -> F {
    assert_eq!(size_of::<F>(), size_of::<*mut c_void>());
    // SAFETY: the caller names the symbol's type; sizes checked.
    unsafe { std::mem::transmute_copy(&p) }
}

impl Lib {
    fn load(path: &Path) -> Lib {
        let p = CString::new(path.to_str().unwrap()).unwrap();
        // SAFETY: a path; the library stays loaded for the process (never dlclosed).
        let h = unsafe { libc::dlopen(p.as_ptr(), libc::RTLD_NOW | libc::RTLD_LOCAL) };
        assert!(!h.is_null(), "dlopen {}", path.display());
        let sym = |name: &str| {
            let n = CString::new(name).unwrap();
            // SAFETY: a live handle and a NUL-terminated name.
            let f = unsafe { libc::dlsym(h, n.as_ptr()) };
            assert!(!f.is_null(), "{}: no {name}", path.display());
            f
        };
        // SAFETY: each symbol has the FMI 3.0 signature (fmi3FunctionTypes.h) written above; the
        // FMI 3.0 C driver (tests/c/fmi3_driver.c) compiles against those headers.
        unsafe {
            Lib {
                instantiate: cast(sym("fmi3InstantiateCoSimulation")),
                free: cast(sym("fmi3FreeInstance")),
                debug: cast(sym("fmi3SetDebugLogging")),
                enter_init: cast(sym("fmi3EnterInitializationMode")),
                exit_init: cast(sym("fmi3ExitInitializationMode")),
                enter_event: cast(sym("fmi3EnterEventMode")),
                terminate: cast(sym("fmi3Terminate")),
                reset: cast(sym("fmi3Reset")),
                get_f64: cast(sym("fmi3GetFloat64")),
                set_f64: cast(sym("fmi3SetFloat64")),
                get_state: cast(sym("fmi3GetFMUState")),
                set_state: cast(sym("fmi3SetFMUState")),
                free_state: cast(sym("fmi3FreeFMUState")),
                state_size: cast(sym("fmi3SerializedFMUStateSize")),
                serialize: cast(sym("fmi3SerializeFMUState")),
                deserialize: cast(sym("fmi3DeserializeFMUState")),
                do_step: cast(sym("fmi3DoStep")),
            }
        }
    }
}

/// A Float64 variable: value reference and number of elements (an array's static size).
#[derive(Clone, Debug)]
struct Var {
    vr: u32,
    len: usize,
    causality: String,
}

/// One packaged FMU.
struct Fmu {
    id: String,
    lib: Lib,
    token: CString,
    resources: CString,
    step: f64,
    /// The first Float64 input, set with values near its start.
    input: Var,
    outputs: Vec<Var>,
    /// The robot libraries are shared: the Panda's and the UR5's FMUs count as one.
    library: String,
}

fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let i = tag.find(&key)? + key.len();
    Some(&tag[i..i + tag[i..].find('"')?])
}

impl Fmu {
    fn load(dir: &Path) -> Option<Fmu> {
        let id = dir.file_name()?.to_str()?.to_string();
        let xml = std::fs::read_to_string(dir.join("modelDescription.xml")).ok()?;
        if xml.contains("<Clock ") {
            return None; // the clocked form needs Event Mode: the in-process suite covers it
        }
        let root = &xml[xml.find("<fmiModelDescription")?..];
        let token = attr(&root[..root.find('>')?], "instantiationToken")?.to_string();
        let de = &xml[xml.find("<DefaultExperiment")?..];
        let step: f64 = attr(&de[..de.find('>')?], "stepSize")?.parse().ok()?;
        let mut vars = Vec::new();
        let mut rest = &xml[..];
        while let Some(i) = rest.find("<Float64 ") {
            rest = &rest[i..];
            let head_end = rest.find('>').unwrap();
            let head = &rest[..head_end];
            let body = if head.ends_with('/') {
                ""
            } else {
                &rest[head_end..rest.find("</Float64>").unwrap()]
            };
            let len = match body.find("<Dimension ") {
                Some(d) => attr(&body[d..], "start").unwrap().parse().unwrap(),
                None => 1,
            };
            vars.push(Var {
                vr: attr(head, "valueReference").unwrap().parse().unwrap(),
                len,
                causality: attr(head, "causality").unwrap_or("local").to_string(),
            });
            rest = &rest[head_end..];
        }
        let input = vars.iter().find(|v| v.causality == "input")?.clone();
        let outputs = vars
            .into_iter()
            .filter(|v| v.causality == "output")
            .collect();
        let robot = dir.join("resources/robot.txt").is_file();
        let library = match (robot, id.ends_with("Allocator")) {
            (true, true) => "robot allocator library".into(),
            (true, false) => "robot arm library".into(),
            _ => id.clone(),
        };
        let so = dir.join(format!("binaries/x86_64-linux/{id}.so"));
        let resources = std::path::absolute(dir.join("resources")).unwrap();
        Some(Fmu {
            lib: Lib::load(&so),
            token: CString::new(token).unwrap(),
            resources: CString::new(format!("{}/", resources.display())).unwrap(),
            step,
            input,
            outputs,
            library,
            id,
        })
    }
}

/// The log of one instance: (status, message).
struct Log(Mutex<Vec<(fmi3Status, String)>>);

unsafe extern "C" fn log(
    env: fmi3InstanceEnvironment,
    status: fmi3Status,
    _category: fmi3String,
    message: fmi3String,
) {
    // SAFETY: env is the Log given at instantiation; the message a NUL-terminated string.
    let (l, m) = unsafe { (&*(env as *const Log), CStr::from_ptr(message)) };
    l.0.lock()
        .unwrap()
        .push((status, m.to_string_lossy().into_owned()));
}

use eka_fmi3::machine::{S, S::*, STATES, draw, next_state};

const ALL: &[S] = &STATES;

const GET: &[S] = &[Init, Step, Term, Err];
const SET_INPUT: &[S] = &[Inst, Init, Step];
const NONE: &[S] = &[];

struct Run<'a> {
    f: &'a Fmu,
    c: Inst,
    time: f64,
    /// The draw of the current call (a probe that needs a choice takes it from here).
    r: u64,
    /// An extreme input was set since the last reset: a step may refuse what it would make of it
    /// (fmi3Error with a message) rather than give a non-finite output.
    wild: bool,
}

/// The extreme inputs a probe sets (every element the same): outputs finite, or an error.
const EXTREMES: [f64; 6] = [1e308, -1e308, 1e300, 1e154, f64::MIN_POSITIVE, -5e-324];

type Probe = fn(&mut Run) -> fmi3Status;

fn table() -> Table {
    vec![
        ("fmi3SetDebugLogging", ALL, |r| unsafe {
            (r.f.lib.debug)(r.c, true, 0, null())
        }),
        ("fmi3EnterInitializationMode", &[Inst], |r| {
            r.time = 0.0;
            unsafe { (r.f.lib.enter_init)(r.c, false, 0.0, 0.0, false, 0.0) }
        }),
        ("fmi3ExitInitializationMode", &[Init], |r| unsafe {
            (r.f.lib.exit_init)(r.c)
        }),
        ("fmi3EnterEventMode", NONE, |r| unsafe {
            (r.f.lib.enter_event)(r.c)
        }),
        ("fmi3Terminate", &[Step], |r| unsafe {
            (r.f.lib.terminate)(r.c)
        }),
        ("fmi3Reset", ALL, |r| {
            (r.time, r.wild) = (0.0, false);
            unsafe { (r.f.lib.reset)(r.c) }
        }),
        ("fmi3GetFloat64", GET, |r| {
            let v = &r.f.input;
            let mut x = vec![0.0; v.len];
            unsafe { (r.f.lib.get_f64)(r.c, &v.vr, 1, x.as_mut_ptr(), v.len) }
        }),
        ("fmi3SetFloat64", SET_INPUT, |r| {
            let v = &r.f.input;
            let x: Vec<f64> = (0..v.len).map(|i| 0.01 * i as f64).collect();
            unsafe { (r.f.lib.set_f64)(r.c, &v.vr, 1, x.as_ptr(), v.len) }
        }),
        ("fmi3SetFloat64 extreme", SET_INPUT, |r| {
            let v = &r.f.input;
            let x = vec![EXTREMES[(r.r >> 20) as usize % EXTREMES.len()]; v.len];
            let s = unsafe { (r.f.lib.set_f64)(r.c, &v.vr, 1, x.as_ptr(), v.len) };
            if s == fmi3OK {
                r.wild = true;
            }
            s
        }),
        ("fmi3GetFMUState+Free", ALL, |r| unsafe {
            let mut s = null_mut();
            let a = (r.f.lib.get_state)(r.c, &mut s);
            let b = (r.f.lib.free_state)(r.c, &mut s);
            a.max(b)
        }),
        (
            "fmi3SerializedFMUStateSize+Serialize+Deserialize+Set",
            ALL,
            |r| unsafe {
                let l = &r.f.lib;
                let mut s = null_mut();
                let mut status = (l.get_state)(r.c, &mut s);
                let mut n = 0usize;
                status = status.max((l.state_size)(r.c, s, &mut n));
                let mut bytes = vec![0u8; n];
                status = status.max((l.serialize)(r.c, s, bytes.as_mut_ptr(), n));
                let mut back = null_mut();
                status = status.max((l.deserialize)(r.c, bytes.as_ptr(), n, &mut back));
                status = status.max((l.set_state)(r.c, back));
                (l.free_state)(r.c, &mut back);
                (l.free_state)(r.c, &mut s);
                status
            },
        ),
        ("fmi3DoStep", &[Step], |r| {
            let (mut event, mut terminate, mut early, mut last) = (false, false, false, 0.0);
            let s = unsafe {
                (r.f.lib.do_step)(
                    r.c,
                    r.time,
                    r.f.step,
                    true,
                    &mut event,
                    &mut terminate,
                    &mut early,
                    &mut last,
                )
            };
            if s == fmi3OK {
                r.time += r.f.step;
            }
            s
        }),
    ]
}

#[derive(Default)]
struct Totals {
    calls: usize,
    refused: usize,
    /// Steps refused after an extreme input.
    wild_refused: usize,
    steps: usize,
    visits: [usize; 5],
    per_library: std::collections::BTreeMap<String, usize>,
}

type Table = Vec<(&'static str, &'static [S], Probe)>;

/// Sequence `seq` of `seed`: one instance of a random FMU, 40 calls, each checked.
fn sequence(fmus: &[Fmu], table: &Table, seed: u64, seq: u64, t: &mut Totals) {
    let index = |name: &str| table.iter().position(|e| e.0 == name).unwrap();
    let mut rng = eka_core::rng::Rng::new(seed, seq);
    let f = &fmus[(rng.next_u64() % fmus.len() as u64) as usize];
    *t.per_library.entry(f.library.clone()).or_default() += 1;
    let logbook = Box::new(Log(Mutex::new(Vec::new())));
    let c = unsafe {
        (f.lib.instantiate)(
            c"fuzz".as_ptr(),
            f.token.as_ptr(),
            f.resources.as_ptr(),
            false,
            rng.next_u64().is_multiple_of(2),
            false,
            false,
            null(),
            0,
            &*logbook as *const Log as *mut c_void,
            Some(log),
            None,
        )
    };
    assert!(
        !c.is_null(),
        "{}: instantiation failed: {:?}",
        f.id,
        logbook.0.lock().unwrap()
    );
    let mut run = Run {
        f,
        c,
        time: 0.0,
        r: 0,
        wild: false,
    };
    let mut s = Inst;
    let mut trace = Vec::new();
    for k in 0..40 {
        let r = rng.next_u64();
        let pick = draw(s, r, table.len(), index);
        let (name, allowed, probe) = &table[pick];
        t.visits[ALL.iter().position(|x| *x == s).unwrap()] += 1;
        logbook.0.lock().unwrap().clear();
        run.r = r;
        let wild = run.wild;
        let status = probe(&mut run);
        trace.push(format!("{name} in {s:?} -> {status:?}"));
        // After an extreme input, a step the machine allows may still refuse it (the instance
        // then is in the error state, as after any fmi3Error).
        let wild_refusal =
            allowed.contains(&s) && wild && *name == "fmi3DoStep" && status == fmi3Error;
        let ok = allowed.contains(&s) && !wild_refusal;
        t.wild_refused += wild_refusal as usize;
        let what = || {
            format!(
                "{} sequence {seq}, call {k}:\n  {}",
                f.id,
                trace.join("\n  ")
            )
        };
        assert_eq!(status <= fmi3Warning, ok, "{}", what());
        if !ok {
            t.refused += !wild_refusal as usize;
            let l = logbook.0.lock().unwrap();
            assert!(
                l.iter().any(|(st, m)| *st >= fmi3Error && !m.is_empty()),
                "{}: refused without a message",
                what()
            );
        }
        if ok && *name == "fmi3DoStep" {
            t.steps += 1;
            for v in &f.outputs {
                let mut x = vec![0.0; v.len];
                let st = unsafe { (f.lib.get_f64)(c, &v.vr, 1, x.as_mut_ptr(), v.len) };
                assert_eq!(st, fmi3OK, "{}", what());
                assert!(x.iter().all(|y| y.is_finite()), "{}: output {x:?}", what());
            }
        }
        s = if ok { next_state(name, s) } else { Err };
        t.calls += 1;
    }
    unsafe { (f.lib.free)(c) };
}

fn fmu3_dir() -> PathBuf {
    std::env::var_os("FMU3_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("target/fmu3"))
}

#[test]
#[ignore = "drives the packaged FMI 3.0 FMUs: run `make test-fuzz3`"]
fn packaged_fmi3_libraries_follow_the_state_machine() {
    let env = |name: &str, default: u64| {
        std::env::var(name)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    let (seed, sequences) = (
        env("FMI3_FUZZ_SEED", 1),
        env("FMI3_FUZZ_SEQUENCES", 440_000),
    );
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(fmu3_dir())
        .expect("target/fmu3: run `make fmus`")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("modelDescription.xml").is_file())
        .collect();
    dirs.sort();
    let fmus: Vec<Fmu> = dirs.iter().filter_map(|d| Fmu::load(d)).collect();
    assert!(
        fmus.iter().any(|f| f.library == "robot allocator library"),
        "no robot FMU in {}",
        fmu3_dir().display()
    );
    let table = table();
    let t0 = std::time::Instant::now();
    // Sequence k runs on thread k mod threads; each is its own stream (seed, k), so the result
    // does not depend on the number of threads.
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(4) as u64;
    let parts: Vec<Totals> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let (fmus, table) = (&fmus, &table);
                scope.spawn(move || {
                    let mut totals = Totals::default();
                    for seq in (t..sequences).step_by(threads as usize) {
                        sequence(fmus, table, seed, seq, &mut totals);
                    }
                    totals
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let mut all = Totals::default();
    for p in parts {
        all.calls += p.calls;
        all.refused += p.refused;
        all.wild_refused += p.wild_refused;
        all.steps += p.steps;
        for (a, b) in all.visits.iter_mut().zip(p.visits) {
            *a += b;
        }
        for (k, v) in p.per_library {
            *all.per_library.entry(k).or_default() += v;
        }
    }
    let Totals {
        calls,
        refused,
        wild_refused,
        steps,
        visits,
        per_library,
    } = all;
    println!(
        "fuzz3: {sequences} sequences, {calls} calls ({refused} refused as the state machine \
         wants, {wild_refused} steps refused after an extreme input, {steps} steps with finite \
         outputs) over {} FMUs in {:.1} s; 0 violations",
        fmus.len(),
        t0.elapsed().as_secs_f64()
    );
    for (library, count) in &per_library {
        println!("fuzz3: {count} sequences on {library}");
    }
    assert!(
        visits.iter().all(|v| *v > 200),
        "calls per state {ALL:?}: {visits:?}"
    );
}
