//! FMU states (fmi3GetFMUState & co.) and their serialized form.
//!
//! The envelope is the engine's ([`eka_engine::state`], shared with FMI 2.0): magic `EKAFMUST`,
//! its format version, the model's hash (here of the instantiationToken), the payload length,
//! the payload, a CRC-32 of everything before it; written and checked by its `seal` and `open`. A state of one standard's FMU is refused by the other's: the
//! hashes differ. The payload: the phase, the times, then the model's own bytes.

use eka_engine::instance::Times;
use eka_engine::state::{ByteReader, ByteWriter, open, seal};
use eka_fmi2::Model;

/// The phase an FMU state restores (a state taken in the error state restores it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum SavedPhase {
    Instantiated = 0,
    InitializationMode = 1,
    StepMode = 2,
    Terminated = 3,
    Error = 4,
    EventMode = 5,
}

/// What an `fmi3FMUState` points to: a full copy of an instance's evolving data.
pub struct Snapshot {
    pub(crate) token_hash: u128,
    pub(crate) phase: SavedPhase,
    pub(crate) times: Times,
    /// A clocked form's clock state: activated and not yet updated; ticks handled.
    pub(crate) clock_active: bool,
    pub(crate) ticks: u64,
    pub(crate) model: Box<dyn Model>,
}

impl Snapshot {
    pub fn serialize(&self) -> Vec<u8> {
        let mut model_bytes = Vec::new();
        self.model.save_state(&mut model_bytes);
        let mut payload = Vec::new();
        let mut w = ByteWriter(&mut payload);
        self.times.write(w.u8(self.phase as u8));
        w.bool(self.clock_active)
            .u64(self.ticks)
            .bytes(&model_bytes);
        seal(self.token_hash, &payload)
    }

    /// Checks the envelope (size, magic, version, length, checksum, model), then the payload,
    /// and rebuilds; `fresh` is a newly constructed model of the expected kind.
    pub fn deserialize(
        bytes: &[u8],
        token_hash: u128,
        info: &eka_fmi2::ModelInfo,
        mut fresh: Box<dyn Model>,
    ) -> Result<Snapshot, String> {
        let mut r = ByteReader::new(open(bytes, token_hash, "instantiationToken")?);
        let phase = match r.u8()? {
            0 => SavedPhase::Instantiated,
            1 => SavedPhase::InitializationMode,
            2 => SavedPhase::StepMode,
            3 => SavedPhase::Terminated,
            4 => SavedPhase::Error,
            5 => SavedPhase::EventMode,
            p => return Err(format!("serialized FMU state: unknown phase {p}")),
        };
        let (times, finite) = Times::read(&mut r)?;
        let (clock_active, ticks) = (r.bool()?, r.u64()?);
        let model_bytes = r.bytes()?;
        r.finish()?;
        if !finite {
            return Err("serialized FMU state: non-finite time".into());
        }
        let Times {
            time, start_time, ..
        } = times;
        let tol = crate::api::time_tol(time);
        if time < start_time - tol || times.stop_time.is_some_and(|stop| time > stop + tol) {
            return Err(format!(
                "serialized FMU state: time {time} outside [start time {start_time}, stop time]"
            ));
        }
        fresh
            .load_state(model_bytes)
            .map_err(|e| format!("serialized FMU state rejected by the model: {e}"))?;
        eka_fmi2::state::check_restored(info, &*fresh, time)?;
        Ok(Snapshot {
            token_hash,
            phase,
            times,
            clock_active,
            ticks,
            model: fresh,
        })
    }
}
