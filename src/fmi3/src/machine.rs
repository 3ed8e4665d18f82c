//! The FMI 3.0 Co-Simulation state machine as this project's fuzzers walk it: the in-process one
//! (src/fmi3/src/tests.rs) and the one over the packaged libraries (tests/fmu3_fuzz.rs). Which
//! calls each state allows is the fuzzers' table; here are the states, where a successful
//! life-cycle call leads, and the call that leads on from each state.

/// The states a host can drive an instance into (without Event Mode; fatal ends an instance).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum S {
    Inst,
    Init,
    Step,
    Term,
    Err,
}

pub const STATES: [S; 5] = [S::Inst, S::Init, S::Step, S::Term, S::Err];

/// The state after a successful call of `name` in `s` (FMI 3.0 §4.2.1: the life-cycle
/// functions move the instance, every other call leaves it where it was).
pub fn next_state(name: &str, s: S) -> S {
    match name {
        "fmi3EnterInitializationMode" => S::Init,
        "fmi3ExitInitializationMode" => S::Step,
        "fmi3Terminate" => S::Term,
        "fmi3Reset" => S::Inst,
        _ => s,
    }
}

/// The call that leads on from `s`, so that a random walk reaches every state: from Step, every
/// fourth draw `r` terminates and the others step.
pub fn onwards(s: S, r: u64) -> &'static str {
    match s {
        S::Inst => "fmi3EnterInitializationMode",
        S::Init => "fmi3ExitInitializationMode",
        S::Step if r.is_multiple_of(4) => "fmi3Terminate",
        S::Step => "fmi3DoStep",
        S::Term | S::Err => "fmi3Reset",
    }
}

/// The entry of a table of `n` calls that a random walk makes next from `s` with the draw `r`:
/// half the time the call that leads on (`index` finds it in the table), else any call.
pub fn draw(s: S, r: u64, n: usize, index: impl Fn(&str) -> usize) -> usize {
    if r.is_multiple_of(2) {
        index(onwards(s, r >> 8))
    } else {
        ((r >> 8) % n as u64) as usize
    }
}
