//! Test support of both FMI layers' in-process tests (this crate's, and eka-fmi3's through the
//! `testing` feature of its dev-dependency): [`FAULTY`], a model that fails on demand. x = 13
//! panics in `do_step`, x = 7 fails it, x = 5 warns; its constructions (Instantiate, Reset) and copies (Get /
//! SetFMUstate) in a thread panic while [`PANIC_ON_CREATE`] / [`PANIC_ON_CLONE`] are set there
//! (each test runs in its own thread).

use crate::model::{DefaultExperiment, Model, ModelEntry, ModelInfo, Variable, Warnings};
use crate::state::{ByteReader, ByteWriter};

#[derive(Default)]
pub struct Faulty {
    x: f64,
}

thread_local! {
    pub static PANIC_ON_CREATE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    pub static PANIC_ON_CLONE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

impl Clone for Faulty {
    fn clone(&self) -> Self {
        if PANIC_ON_CLONE.get() {
            panic!("cloning forbidden");
        }
        Faulty { x: self.x }
    }
}

fn create_faulty() -> Box<dyn Model> {
    if PANIC_ON_CREATE.get() {
        panic!("construction forbidden");
    }
    Box::new(Faulty::default())
}

const FAULTY_VARS: [Variable; 2] = [
    Variable::real_input(
        "x",
        0,
        "13 panics in do_step, 7 fails it, 5 warns",
        0.0,
        None,
    ),
    Variable::real_output("y", 1, "x", None),
];

pub static FAULTY_INFO: ModelInfo = ModelInfo {
    model_identifier: "Faulty",
    model_name: "Faulty",
    description: "Fails on demand",
    units: &[],
    default_experiment: DefaultExperiment {
        start_time: 0.0,
        stop_time: 1.0,
        step_size: 0.1,
    },
    variables: &FAULTY_VARS,
    direct_feedthrough: true,
};

pub static FAULTY: ModelEntry = ModelEntry::new(&FAULTY_INFO, create_faulty);

impl Model for Faulty {
    fn get_real(&self, _vr: u32) -> f64 {
        self.x
    }
    fn set_real(&mut self, _vr: u32, value: f64) -> Result<(), String> {
        self.x = value;
        Ok(())
    }
    fn exit_initialization(&mut self, _: f64, _: &mut Warnings) -> Result<(), String> {
        Ok(())
    }
    fn do_step(&mut self, _t: f64, _h: f64, w: &mut Warnings) -> Result<(), String> {
        if self.x == 5.0 {
            w.warn("five is a warning");
        }
        if self.x == 13.0 {
            panic!("thirteen");
        }
        if self.x == 7.0 {
            return Err("seven is not allowed".into());
        }
        Ok(())
    }
    fn save_state(&self, out: &mut Vec<u8>) {
        ByteWriter(out).f64(self.x);
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let mut r = ByteReader::new(bytes);
        self.x = r.f64()?;
        r.finish()
    }
}
