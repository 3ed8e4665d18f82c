//! FMU states (fmi2GetFMUstate & co.): the FMI 2.0 snapshot and its payload. The envelope
//! around it (magic, version, model hash, length, CRC-32), the registry of live states and the
//! six functions' logic are the engine's ([`eka_engine::state`]).
//!
//! Serialized layout, all integers little-endian:
//!
//! | bytes | content |
//! |---|---|
//! | 8  | magic `EKAFMUST` |
//! | 4  | format version ([`FORMAT_VERSION`]) |
//! | 16 | the model's GUID hash ([`super::xml::fnv1a_128`] of the GUID text) |
//! | 8  | payload length n |
//! | n  | payload: layer state (phase, times) then the model's own bytes |
//! | 4  | CRC-32 (IEEE) of everything before it |
//!
//! Deserialization checks, in order: size, magic, version, length, checksum, model, payload; each
//! failure has its own message, and nothing is built from bytes that fail any check.

use super::model::{Kind, Model, ModelInfo};
use eka_engine::instance::Times;

/// The envelope, its byte helpers and the registry of live states are the engine's, one for both
/// standards; re-exported here, where the models' `save_state` and `load_state` find them.
pub use eka_engine::state::{
    ByteReader, ByteWriter, FORMAT_VERSION, LiveStates, MAGIC, crc32, open, seal,
};

/// The phase an FMU state restores. A state taken in the error state (the standard allows it)
/// restores the error state: from there fmi2Reset or another state recovers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum SavedPhase {
    Instantiated = 0,
    InitializationMode = 1,
    StepComplete = 2,
    Terminated = 3,
    Error = 4,
}

/// What an `fmi2FMUstate` points to: a full copy of an instance's evolving data.
pub struct Snapshot {
    /// Hash of the owning model's GUID: a state of one model is refused by another.
    pub(crate) guid_hash: u128,
    pub(crate) phase: SavedPhase,
    pub(crate) times: Times,
    pub(crate) last_successful_time: f64,
    pub(crate) model: Box<dyn Model>,
}

impl Snapshot {
    pub fn serialize(&self) -> Vec<u8> {
        let mut payload = Vec::new();
        let mut model_bytes = Vec::new();
        self.model.save_state(&mut model_bytes);
        let mut w = ByteWriter(&mut payload);
        self.times.write(w.u8(self.phase as u8));
        w.f64(self.last_successful_time).bytes(&model_bytes);
        seal(self.guid_hash, &payload)
    }

    /// Check the envelope and rebuild; `fresh` is a newly constructed model of the expected kind.
    pub fn deserialize(
        bytes: &[u8],
        guid_hash: u128,
        info: &ModelInfo,
        mut fresh: Box<dyn Model>,
    ) -> Result<Snapshot, String> {
        let mut r = ByteReader::new(open(bytes, guid_hash, "GUID")?);
        let phase = match r.u8()? {
            0 => SavedPhase::Instantiated,
            1 => SavedPhase::InitializationMode,
            2 => SavedPhase::StepComplete,
            3 => SavedPhase::Terminated,
            4 => SavedPhase::Error,
            p => return Err(format!("serialized FMU state: unknown phase {p}")),
        };
        let (times, finite) = Times::read(&mut r)?;
        let last_successful_time = r.f64()?;
        let model_bytes = r.bytes()?;
        r.finish()?;
        if !finite || !last_successful_time.is_finite() {
            return Err("serialized FMU state: non-finite time".into());
        }
        check_times(&times, last_successful_time)?;
        let time = times.time;
        fresh
            .load_state(model_bytes)
            .map_err(|e| format!("serialized FMU state rejected by the model: {e}"))?;
        check_restored(info, &*fresh, time)?;
        Ok(Snapshot {
            guid_hash,
            phase,
            times,
            last_successful_time,
            model: fresh,
        })
    }
}

/// The times a state can hold: startTime <= lastSuccessfulTime <= time, and time <= stopTime
/// when a stop time is defined (a CRC only proves the bytes are those written, not that they
/// were written by this library).
fn check_times(times: &Times, last_successful_time: f64) -> Result<(), String> {
    let Times {
        time,
        start_time,
        stop_time,
    } = *times;
    let tol = super::api::time_tol(time);
    if last_successful_time < start_time - tol {
        return Err(format!(
            "serialized FMU state: last successful time {last_successful_time} is before the \
             start time {start_time}"
        ));
    }
    if last_successful_time > time + tol {
        return Err(format!(
            "serialized FMU state: last successful time {last_successful_time} is after the \
             time {time}"
        ));
    }
    if let Some(stop) = stop_time
        && time > stop + tol
    {
        return Err(format!(
            "serialized FMU state: time {time} is after the stop time {stop}"
        ));
    }
    Ok(())
}

/// What a model restored from bytes must satisfy besides its own checks (its `load_state`): every
/// Real and Integer of its table within the variable's declared range, as a setter would require
/// (a forged state with `T_v = -1` is refused as fmi2SetReal refuses it), and its own schedule
/// consistent with the FMU state's time ([`Model::check_time`]). Both standards' deserializers
/// call it before a state is kept.
pub fn check_restored(info: &ModelInfo, model: &dyn Model, time: f64) -> Result<(), String> {
    use crate::model::outside_range as outside;
    for v in info.variables {
        let vr = v.value_reference;
        let bad = match v.kind {
            Kind::Real { min, max, .. } => outside(model.get_real(vr), min, max),
            Kind::Integer { min, max, .. } => outside(model.get_integer(vr), min, max),
            _ => None,
        };
        if let Some(why) = bad {
            return Err(format!("serialized FMU state: {} = {why}", v.name));
        }
    }
    model
        .check_time(time)
        .map_err(|e| format!("serialized FMU state rejected by the model: {e}"))
}
