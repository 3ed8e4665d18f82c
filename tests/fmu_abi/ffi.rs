//! The C ABI of FMI 2.0 as a foreign host sees it: types written from the standard (not taken
//! from the crate), the packaged shared libraries loaded with dlopen/dlsym, the modelDescription.xml
//! read with a tiny parser, and a C-variadic logger (tests/c/abi_logger.c) feeding a recorder.

use std::collections::HashMap;
use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

pub type Comp = *mut c_void;
pub type State = *mut c_void;
pub type Status = c_int;

pub const OK: Status = 0;
pub const WARNING: Status = 1;
pub const DISCARD: Status = 2;
pub const ERROR: Status = 3;
pub const FATAL: Status = 4;

pub fn status_name(s: Status) -> &'static str {
    [
        "fmi2OK",
        "fmi2Warning",
        "fmi2Discard",
        "fmi2Error",
        "fmi2Fatal",
        "fmi2Pending",
    ]
    .get(s as usize)
    .copied()
    .unwrap_or("(not an fmi2Status)")
}

/// `fmi2Type` and `fmi2StatusKind` are C enums; as plain integers the tests can pass values no
/// enumerator has. tests/fmu_abi/headers.rs checks that they are the size of the C enums.
pub type Type = c_int;
pub type Kind = c_int;

pub const ME: Type = 0;
pub const CS: Type = 1;

pub const DO_STEP_STATUS: Kind = 0;
pub const PENDING_STATUS: Kind = 1;
pub const LAST_SUCCESSFUL_TIME: Kind = 2;
pub const TERMINATED: Kind = 3;

#[repr(C)]
#[derive(Clone, Copy)]
pub struct Callbacks {
    pub logger: *const c_void,
    pub allocate_memory: *const c_void,
    pub free_memory: *const c_void,
    pub step_finished: *const c_void,
    pub env: *mut c_void,
}

macro_rules! fmi2_functions {
    ($($field:ident = $sym:literal : fn($($arg:ty),*) $(-> $ret:ty)?;)*) => {
        /// Every fmi2 function of one loaded shared library.
        pub struct Lib {
            pub path: PathBuf,
            $(pub $field: unsafe extern "C" fn($($arg),*) $(-> $ret)?,)*
        }

        /// Each function's symbol, parameter types and result type as written in the table
        /// (`stringify!`), for headers.rs to check against the standard's headers.
        pub const SIGNATURES: &[(&str, &str, &str)] =
            &[$(($sym, stringify!($($arg),*), stringify!($($ret)?)),)*];

        impl Lib {
            fn load(path: &Path) -> Lib {
                let cpath = CString::new(path.to_str().unwrap()).unwrap();
                // SAFETY: dlopen/dlsym on a path; the symbols are transmuted to the function types
                // of the FMI 2.0 standard, which is the contract of an FMU binary.
                unsafe {
                    let h = libc::dlopen(cpath.as_ptr(), libc::RTLD_NOW | libc::RTLD_LOCAL);
                    assert!(!h.is_null(), "dlopen {}: {}", path.display(), dl_error());
                    Lib {
                        path: path.to_path_buf(),
                        $($field: {
                            let p = libc::dlsym(h, concat!($sym, "\0").as_ptr() as *const c_char);
                            assert!(!p.is_null(), "{} does not export {}", path.display(), $sym);
                            std::mem::transmute::<*mut c_void, unsafe extern "C" fn($($arg),*) $(-> $ret)?>(p)
                        },)*
                    }
                }
            }
        }
    };
}

fmi2_functions! {
    get_types_platform = "fmi2GetTypesPlatform": fn() -> *const c_char;
    get_version = "fmi2GetVersion": fn() -> *const c_char;
    set_debug_logging = "fmi2SetDebugLogging": fn(Comp, c_int, usize, *const *const c_char) -> Status;
    instantiate = "fmi2Instantiate": fn(*const c_char, Type, *const c_char, *const c_char, *const Callbacks, c_int, c_int) -> Comp;
    free_instance = "fmi2FreeInstance": fn(Comp);
    setup_experiment = "fmi2SetupExperiment": fn(Comp, c_int, f64, f64, c_int, f64) -> Status;
    enter_initialization_mode = "fmi2EnterInitializationMode": fn(Comp) -> Status;
    exit_initialization_mode = "fmi2ExitInitializationMode": fn(Comp) -> Status;
    terminate = "fmi2Terminate": fn(Comp) -> Status;
    reset = "fmi2Reset": fn(Comp) -> Status;
    get_real = "fmi2GetReal": fn(Comp, *const u32, usize, *mut f64) -> Status;
    get_integer = "fmi2GetInteger": fn(Comp, *const u32, usize, *mut c_int) -> Status;
    get_boolean = "fmi2GetBoolean": fn(Comp, *const u32, usize, *mut c_int) -> Status;
    get_string = "fmi2GetString": fn(Comp, *const u32, usize, *mut *const c_char) -> Status;
    set_real = "fmi2SetReal": fn(Comp, *const u32, usize, *const f64) -> Status;
    set_integer = "fmi2SetInteger": fn(Comp, *const u32, usize, *const c_int) -> Status;
    set_boolean = "fmi2SetBoolean": fn(Comp, *const u32, usize, *const c_int) -> Status;
    set_string = "fmi2SetString": fn(Comp, *const u32, usize, *const *const c_char) -> Status;
    get_fmu_state = "fmi2GetFMUstate": fn(Comp, *mut State) -> Status;
    set_fmu_state = "fmi2SetFMUstate": fn(Comp, State) -> Status;
    free_fmu_state = "fmi2FreeFMUstate": fn(Comp, *mut State) -> Status;
    serialized_size = "fmi2SerializedFMUstateSize": fn(Comp, State, *mut usize) -> Status;
    serialize = "fmi2SerializeFMUstate": fn(Comp, State, *mut c_char, usize) -> Status;
    deserialize = "fmi2DeSerializeFMUstate": fn(Comp, *const c_char, usize, *mut State) -> Status;
    get_directional_derivative = "fmi2GetDirectionalDerivative": fn(Comp, *const u32, usize, *const u32, usize, *const f64, *mut f64) -> Status;
    set_real_input_derivatives = "fmi2SetRealInputDerivatives": fn(Comp, *const u32, usize, *const c_int, *const f64) -> Status;
    get_real_output_derivatives = "fmi2GetRealOutputDerivatives": fn(Comp, *const u32, usize, *const c_int, *mut f64) -> Status;
    do_step = "fmi2DoStep": fn(Comp, f64, f64, c_int) -> Status;
    cancel_step = "fmi2CancelStep": fn(Comp) -> Status;
    get_status = "fmi2GetStatus": fn(Comp, Kind, *mut Status) -> Status;
    get_real_status = "fmi2GetRealStatus": fn(Comp, Kind, *mut f64) -> Status;
    get_integer_status = "fmi2GetIntegerStatus": fn(Comp, Kind, *mut c_int) -> Status;
    get_boolean_status = "fmi2GetBooleanStatus": fn(Comp, Kind, *mut c_int) -> Status;
    get_string_status = "fmi2GetStringStatus": fn(Comp, Kind, *mut *const c_char) -> Status;
}

fn dl_error() -> String {
    // SAFETY: dlerror returns NULL or a NUL-terminated string.
    unsafe {
        let e = libc::dlerror();
        if e.is_null() {
            "(no dlerror)".into()
        } else {
            CStr::from_ptr(e).to_string_lossy().into_owned()
        }
    }
}

// ------------------------------------------------------------------------------------------------
// modelDescription.xml, the little a host needs.

#[derive(Clone, Debug)]
pub struct Var {
    pub name: String,
    pub vr: u32,
    pub causality: String,
    pub variability: String,
    pub initial: String,
    pub ty: String,
    pub start: Option<f64>,
    pub min: Option<f64>,
    pub max: Option<f64>,
}

impl Var {
    /// FMI 2.0 §2.2.7, the fmi2SetXXX rules per state for Co-Simulation.
    pub fn settable(&self, phase: Phase) -> bool {
        let not_const = self.variability != "constant";
        match phase {
            Phase::Instantiated => {
                not_const
                    && (self.initial == "exact"
                        || self.initial == "approx"
                        || self.causality == "input")
            }
            Phase::Init => not_const && (self.initial == "exact" || self.causality == "input"),
            Phase::Step => {
                self.causality == "input"
                    || (self.causality == "parameter" && self.variability == "tunable")
            }
            _ => false,
        }
    }
    pub fn in_range(&self, x: f64) -> bool {
        !(self.min.is_some_and(|m| x < m) || self.max.is_some_and(|m| x > m))
    }
}

#[derive(Clone, Debug)]
pub struct ModelDescription {
    pub id: String,
    pub guid: String,
    pub step: f64,
    pub vars: Vec<Var>,
}

fn attr(tag: &str, key: &str) -> Option<String> {
    let pat = format!(" {key}=\"");
    let i = tag.find(&pat)? + pat.len();
    let j = tag[i..].find('"')? + i;
    Some(
        tag[i..j]
            .replace("&quot;", "\"")
            .replace("&lt;", "<")
            .replace("&gt;", ">")
            .replace("&amp;", "&"),
    )
}

fn num(s: Option<String>) -> Option<f64> {
    s.map(|s| match s.as_str() {
        "true" => 1.0,
        "false" => 0.0,
        _ => s.parse().unwrap_or_else(|_| panic!("not a number: {s}")),
    })
}

impl ModelDescription {
    pub fn parse(id: &str, xml: &str) -> ModelDescription {
        let root = &xml[xml
            .find("<fmiModelDescription")
            .expect("no fmiModelDescription")..];
        let guid = attr(&root[..root.find('>').unwrap()], "guid").expect("no guid");
        let step = xml
            .find("<DefaultExperiment")
            .and_then(|i| num(attr(&xml[i..i + xml[i..].find('>').unwrap()], "stepSize")))
            .unwrap_or(1e-3);
        let mut vars = Vec::new();
        for chunk in xml.split("<ScalarVariable").skip(1) {
            let head = &chunk[..chunk.find('>').unwrap()];
            let body = chunk[chunk.find('>').unwrap() + 1..].trim_start();
            let ty: String = body[1..]
                .chars()
                .take_while(|c| c.is_ascii_alphabetic())
                .collect();
            let elem = &body[..body.find('>').unwrap()];
            // An Enumeration is an Integer to fmi2Get/SetInteger (FMI 2.0 §2.2.3), its range the
            // values of its declared type's items unless the variable narrows it.
            let (ty, items) = if ty == "Enumeration" {
                let name = attr(elem, "declaredType").expect("Enumeration without declaredType");
                let at = xml
                    .find(&format!("<SimpleType name=\"{name}\""))
                    .unwrap_or_else(|| panic!("{id}: no SimpleType {name}"));
                let def = &xml[at..at + xml[at..].find("</SimpleType>").unwrap()];
                let values: Vec<f64> = def
                    .split("<Item ")
                    .skip(1)
                    .filter_map(|i| num(attr(i, "value")))
                    .collect();
                let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                ("Integer".to_string(), Some((lo, hi)))
            } else {
                (ty, None)
            };
            let causality = attr(head, "causality").unwrap_or("local".into());
            let variability = attr(head, "variability").unwrap_or("continuous".into());
            let initial = attr(head, "initial").unwrap_or_else(|| {
                match causality.as_str() {
                    "parameter" => "exact",
                    "input" | "independent" => "",
                    _ => "calculated",
                }
                .into()
            });
            vars.push(Var {
                name: attr(head, "name").unwrap(),
                vr: attr(head, "valueReference").unwrap().parse().unwrap(),
                causality,
                variability,
                initial,
                ty,
                start: num(attr(elem, "start")),
                min: num(attr(elem, "min")).or(items.map(|r| r.0)),
                max: num(attr(elem, "max")).or(items.map(|r| r.1)),
            });
        }
        assert!(!vars.is_empty(), "{id}: no ScalarVariable");
        ModelDescription {
            id: id.into(),
            guid,
            step,
            vars,
        }
    }

    pub fn var(&self, name: &str) -> &Var {
        self.vars
            .iter()
            .find(|v| v.name == name)
            .unwrap_or_else(|| panic!("{}: no variable {name}", self.id))
    }
    pub fn vr(&self, name: &str) -> u32 {
        self.var(name).vr
    }
    pub fn of_type<'a>(&'a self, ty: &'a str) -> impl Iterator<Item = &'a Var> + 'a {
        self.vars.iter().filter(move |v| v.ty == ty)
    }
    pub fn by_vr(&self, vr: u32) -> Option<&Var> {
        self.vars.iter().find(|v| v.vr == vr)
    }
    /// A value reference that no variable has.
    pub fn unknown_vr(&self) -> u32 {
        self.vars.iter().map(|v| v.vr).max().unwrap() + 1
    }
}

// ------------------------------------------------------------------------------------------------
// The packaged FMUs and the logger library.

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub struct Fmu {
    pub lib: Lib,
    pub md: ModelDescription,
    /// The unpacked FMU's directory.
    pub dir: PathBuf,
}

impl Fmu {
    /// `fmuResourceLocation`: the file URI of the unpacked FMU's resources/, percent-encoded
    /// (RFC 3986) but for the unreserved characters and `/`. The registered models read nothing
    /// there; a robot's generic library reads its robot.
    pub fn resource_uri(&self) -> String {
        let path = std::path::absolute(self.dir.join("resources")).unwrap();
        let mut uri = String::from("file://");
        for b in path.to_string_lossy().bytes() {
            if b.is_ascii_alphanumeric() || b"-._~/".contains(&b) {
                uri.push(b as char);
            } else {
                uri.push_str(&format!("%{b:02X}"));
            }
        }
        uri
    }
}

/// Where the packaged FMUs are: $FMU_DIR, else target/fmu.
pub fn fmu_dir() -> PathBuf {
    std::env::var_os("FMU_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target/fmu"))
}

/// The packaged FMU `id`, loaded once per process.
pub fn fmu(id: &str) -> &'static Fmu {
    static ALL: OnceLock<Mutex<HashMap<String, &'static Fmu>>> = OnceLock::new();
    let mut all = ALL.get_or_init(Default::default).lock().unwrap();
    all.entry(id.into()).or_insert_with(|| {
        let dir = fmu_dir().join(id);
        let so = dir.join(format!("binaries/linux64/{id}.so"));
        let xml = dir.join("modelDescription.xml");
        assert!(
            so.is_file() && xml.is_file(),
            "{} or {} is missing: run `make fmus` first (or `make test-robust`, which builds \
             and packages them)",
            so.display(),
            xml.display()
        );
        let md = ModelDescription::parse(id, &std::fs::read_to_string(&xml).unwrap());
        assert_eq!(md.id, id);
        Box::leak(Box::new(Fmu {
            lib: Lib::load(&so),
            md,
            dir,
        }))
    })
}

/// One logged message.
#[derive(Clone, Debug)]
pub struct Msg {
    pub instance: String,
    pub status: Status,
    pub category: String,
    pub text: String,
}

/// What a componentEnvironment points to: the C logger's sink and this recorder.
#[repr(C)]
pub struct LogEnv {
    sink: unsafe extern "C" fn(*mut c_void, *const c_char, c_int, *const c_char, *const c_char),
    user: *mut c_void,
    msgs: Mutex<Vec<Msg>>,
}

unsafe fn lossy(p: *const c_char) -> String {
    if p.is_null() {
        "(NULL)".into()
    } else {
        // SAFETY: the C logger passes NUL-terminated strings.
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
    }
}

unsafe extern "C" fn sink(
    user: *mut c_void,
    instance: *const c_char,
    status: c_int,
    category: *const c_char,
    text: *const c_char,
) {
    // SAFETY: user is the LogEnv itself, alive as long as the instance that logs to it.
    let env = unsafe { &*(user as *const LogEnv) };
    let m = unsafe {
        Msg {
            instance: lossy(instance),
            status,
            category: lossy(category),
            text: lossy(text),
        }
    };
    env.msgs.lock().unwrap().push(m);
}

impl LogEnv {
    /// A recorder, boxed so that its address (the componentEnvironment) is stable.
    pub fn new() -> Box<LogEnv> {
        let mut e = Box::new(LogEnv {
            sink,
            user: std::ptr::null_mut(),
            msgs: Mutex::new(Vec::new()),
        });
        e.user = &mut *e as *mut LogEnv as *mut c_void;
        e
    }
    pub fn callbacks(&self) -> Callbacks {
        Callbacks {
            logger: c_logger(),
            allocate_memory: std::ptr::null(),
            free_memory: std::ptr::null(),
            step_finished: std::ptr::null(),
            env: self as *const LogEnv as *mut c_void,
        }
    }
    pub fn take(&self) -> Vec<Msg> {
        std::mem::take(&mut *self.msgs.lock().unwrap())
    }
    pub fn clear(&self) {
        self.msgs.lock().unwrap().clear();
    }
}

/// The variadic logger of tests/c/abi_logger.c.
pub fn c_logger() -> *const c_void {
    struct P(*const c_void);
    // SAFETY: a code address, immutable.
    unsafe impl Send for P {}
    unsafe impl Sync for P {}
    static L: OnceLock<P> = OnceLock::new();
    L.get_or_init(|| {
        let path = std::env::var_os("ABI_LOGGER")
            .map(PathBuf::from)
            .unwrap_or_else(|| root().join("target/c/libabi_logger.so"));
        assert!(
            path.is_file(),
            "{} is missing: run `make test-robust` (it compiles tests/c/abi_logger.c)",
            path.display()
        );
        let c = CString::new(path.to_str().unwrap()).unwrap();
        // SAFETY: dlopen/dlsym of our own logger library.
        unsafe {
            let h = libc::dlopen(c.as_ptr(), libc::RTLD_NOW | libc::RTLD_LOCAL);
            assert!(!h.is_null(), "dlopen {}: {}", path.display(), dl_error());
            let f = libc::dlsym(h, c"abi_logger".as_ptr());
            assert!(!f.is_null(), "abi_logger not found in {}", path.display());
            P(f)
        }
    })
    .0
}

/// The states of the CS state machine a synchronous FMU can be in (the oracle's view).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Phase {
    Instantiated,
    Init,
    Step,
    Terminated,
    Error,
}

pub const PHASES: [Phase; 5] = [
    Phase::Instantiated,
    Phase::Init,
    Phase::Step,
    Phase::Terminated,
    Phase::Error,
];
