//! FMU states (fmi2GetFMUstate & co.): the snapshot of both layers and its payload (the FMI 3.0
//! layer's adds its clock's state as its [`Extra`]), and the check of a restored model. The envelope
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
//! | n  | payload: phase, times, the layer's [`Extra`], then the model's own bytes |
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

/// What an FMU state holds of its layer besides the phase, the times and the model (FMI 2.0:
/// the last successful time; FMI 3.0: the state of its clock), written after the times.
pub trait Extra: Copy + Send + 'static {
    fn write(&self, w: &mut ByteWriter<'_>);
    fn read(r: &mut ByteReader<'_>) -> Result<Self, String>;
    /// The checks of a payload once read, `finite` telling whether its three times were.
    fn check(&self, times: &Times, finite: bool) -> Result<(), String>;
}

/// What an `fmi2FMUstate` (and an `fmi3FMUState`) points to: a full copy of an instance's
/// evolving data. A state taken in the error state (the standards allow it) restores the error
/// state: from there a Reset or another state recovers.
pub struct Snapshot<X> {
    /// The hash of the owning model's GUID (instantiationToken): a state of one model is refused
    /// by another.
    pub hash: u128,
    /// The phase it restores: its position in the layer's table of the phases a state holds.
    pub phase: u8,
    pub times: Times,
    pub extra: X,
    pub model: Box<dyn Model>,
}

/// The last successful time of an FMI 2.0 state (fmi2GetRealStatus).
impl Extra for f64 {
    fn write(&self, w: &mut ByteWriter<'_>) {
        w.f64(*self);
    }
    fn read(r: &mut ByteReader<'_>) -> Result<f64, String> {
        r.f64()
    }
    fn check(&self, times: &Times, finite: bool) -> Result<(), String> {
        if !finite || !self.is_finite() {
            return Err("serialized FMU state: non-finite time".into());
        }
        check_times(times, *self)
    }
}

impl<X: Extra> Snapshot<X> {
    pub fn serialize(&self) -> Vec<u8> {
        let mut model_bytes = Vec::new();
        self.model.save_state(&mut model_bytes);
        let mut payload = Vec::new();
        let mut w = ByteWriter(&mut payload);
        self.times.write(w.u8(self.phase));
        self.extra.write(&mut w);
        w.bytes(&model_bytes);
        seal(self.hash, &payload)
    }

    /// Checks the envelope (of the model of hash `hash`, named `hash_name` in messages), then
    /// the payload (a phase below `phases`, the times, the layer's [`Extra`]), and rebuilds;
    /// `fresh` is a newly constructed model of the expected kind.
    pub fn deserialize(
        bytes: &[u8],
        (hash, hash_name): (u128, &str),
        phases: usize,
        info: &ModelInfo,
        mut fresh: Box<dyn Model>,
    ) -> Result<Snapshot<X>, String> {
        let mut r = ByteReader::new(open(bytes, hash, hash_name)?);
        let phase = r.u8()?;
        if phase as usize >= phases {
            return Err(format!("serialized FMU state: unknown phase {phase}"));
        }
        let (times, finite) = Times::read(&mut r)?;
        let extra = X::read(&mut r)?;
        let model_bytes = r.bytes()?;
        r.finish()?;
        extra.check(&times, finite)?;
        fresh
            .load_state(model_bytes)
            .map_err(|e| format!("serialized FMU state rejected by the model: {e}"))?;
        check_restored(info, &*fresh, times.time)?;
        Ok(Snapshot {
            hash,
            phase,
            times,
            extra,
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
