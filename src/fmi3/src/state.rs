//! FMU states (fmi3GetFMUState & co.): the FMI 3.0 part of a snapshot, the state of its clock.
//!
//! The snapshot and its payload are the FMI 2.0 layer's ([`eka_fmi2::state::Snapshot`]: the
//! phase, the times, the layer's own, then the model's bytes), in the engine's envelope
//! ([`eka_engine::state`]: magic `EKAFMUST`, its format version, the model's hash (here of the
//! instantiationToken), the payload length, the payload, a CRC-32 of everything before it). A
//! state of one standard's FMU is refused by the other's: the hashes differ.

use eka_engine::instance::Times;
use eka_engine::state::{ByteReader, ByteWriter};
use eka_fmi2::state::Extra;

/// A clocked form's clock state: activated and not yet updated; the ticks handled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ClockState {
    pub active: bool,
    pub ticks: u64,
}

/// What an `fmi3FMUState` points to: a full copy of an instance's evolving data.
pub type Snapshot = eka_fmi2::state::Snapshot<ClockState>;

impl Extra for ClockState {
    fn write(&self, w: &mut ByteWriter<'_>) {
        w.bool(self.active).u64(self.ticks);
    }
    fn read(r: &mut ByteReader<'_>) -> Result<ClockState, String> {
        let (active, ticks) = (r.bool()?, r.u64()?);
        Ok(ClockState { active, ticks })
    }
    fn check(&self, times: &Times, finite: bool) -> Result<(), String> {
        if !finite {
            return Err("serialized FMU state: non-finite time".into());
        }
        let Times {
            time, start_time, ..
        } = *times;
        let tol = crate::api::time_tol(time);
        if time < start_time - tol || times.stop_time.is_some_and(|stop| time > stop + tol) {
            return Err(format!(
                "serialized FMU state: time {time} outside [start time {start_time}, stop time]"
            ));
        }
        Ok(())
    }
}
