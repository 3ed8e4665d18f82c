//! FMU states (fmi2GetFMUstate & co.) and their serialized form.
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

pub const MAGIC: &[u8; 8] = b"EKAFMUST";
pub const FORMAT_VERSION: u32 = 1;
const HEADER: usize = 8 + 4 + 16 + 8;
const TRAILER: usize = 4;

/// CRC-32 (IEEE 802.3, reflected, as zip uses).
pub fn crc32(bytes: &[u8]) -> u32 {
    static TABLE: std::sync::OnceLock<[u32; 256]> = std::sync::OnceLock::new();
    let table = TABLE.get_or_init(|| {
        let mut t = [0u32; 256];
        for (i, e) in t.iter_mut().enumerate() {
            let mut c = i as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
            *e = c;
        }
        t
    });
    !bytes.iter().fold(!0u32, |c, &b| {
        table[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8)
    })
}

/// Appends little-endian values; for [`Model::save_state`].
pub struct ByteWriter<'a>(pub &'a mut Vec<u8>);

impl ByteWriter<'_> {
    pub fn u8(&mut self, x: u8) -> &mut Self {
        self.0.push(x);
        self
    }
    pub fn bool(&mut self, x: bool) -> &mut Self {
        self.u8(x as u8)
    }
    pub fn u32(&mut self, x: u32) -> &mut Self {
        self.0.extend_from_slice(&x.to_le_bytes());
        self
    }
    pub fn i32(&mut self, x: i32) -> &mut Self {
        self.0.extend_from_slice(&x.to_le_bytes());
        self
    }
    pub fn u64(&mut self, x: u64) -> &mut Self {
        self.0.extend_from_slice(&x.to_le_bytes());
        self
    }
    /// Bit-exact: a NaN or -0.0 survives.
    pub fn f64(&mut self, x: f64) -> &mut Self {
        self.u64(x.to_bits())
    }
    pub fn f64s(&mut self, xs: &[f64]) -> &mut Self {
        self.u64(xs.len() as u64);
        for &x in xs {
            self.f64(x);
        }
        self
    }
    pub fn bytes(&mut self, xs: &[u8]) -> &mut Self {
        self.u64(xs.len() as u64);
        self.0.extend_from_slice(xs);
        self
    }
}

/// Reads what [`ByteWriter`] wrote, every read bounds-checked; for [`Model::load_state`].
pub struct ByteReader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> ByteReader<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        ByteReader { bytes, pos: 0 }
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        if self.bytes.len() - self.pos < n {
            return Err(format!(
                "state data truncated: needed {n} bytes at offset {}, {} left",
                self.pos,
                self.bytes.len() - self.pos
            ));
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    pub fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }
    pub fn bool(&mut self) -> Result<bool, String> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(format!("state data: {b} is not a boolean")),
        }
    }
    pub fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    pub fn i32(&mut self) -> Result<i32, String> {
        Ok(i32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    pub fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    pub fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_bits(self.u64()?))
    }
    /// A length-prefixed f64 array, whose length must be `expected`.
    pub fn f64s(&mut self, expected: usize) -> Result<Vec<f64>, String> {
        let n = self.u64()?;
        if n != expected as u64 {
            return Err(format!(
                "state data: array of {n} values, expected {expected}"
            ));
        }
        (0..expected).map(|_| self.f64()).collect()
    }
    pub fn bytes(&mut self) -> Result<&'a [u8], String> {
        let n = self.u64()?;
        let n = usize::try_from(n).map_err(|_| "state data: length overflows".to_string())?;
        self.take(n)
    }
    /// Fails unless every byte was read.
    pub fn finish(&self) -> Result<(), String> {
        if self.pos == self.bytes.len() {
            Ok(())
        } else {
            Err(format!(
                "state data: {} unexpected trailing bytes",
                self.bytes.len() - self.pos
            ))
        }
    }
}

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
pub(crate) struct Snapshot {
    /// Hash of the owning model's GUID: a state of one model is refused by another.
    pub guid_hash: u128,
    pub phase: SavedPhase,
    pub time: f64,
    pub start_time: f64,
    pub stop_time: Option<f64>,
    pub last_successful_time: f64,
    pub model: Box<dyn Model>,
}

/// The FMU states a library has handed out and not yet freed, each by its address: the instance
/// that made it and the hash of its model. No state pointer a host passes is dereferenced unless
/// it is registered here as a state of the calling instance's model, so a freed, forged or foreign
/// pointer is refused without being touched. `S` is the layer's snapshot type; `what` names the
/// pointer type in messages (`FMUstate` in FMI 2.0, `FMUState` in 3.0).
pub struct LiveStates<S> {
    map: std::collections::BTreeMap<usize, (usize, u128)>,
    what: &'static str,
    _states: std::marker::PhantomData<S>,
}

impl<S> LiveStates<S> {
    pub const fn new(what: &'static str) -> Self {
        LiveStates {
            map: std::collections::BTreeMap::new(),
            what,
            _states: std::marker::PhantomData,
        }
    }

    /// Registers `snap`, made by instance `owner` of the model hashed `hash`; its address.
    pub fn insert(&mut self, owner: usize, hash: u128, snap: S) -> *mut S {
        let p = Box::into_raw(Box::new(snap));
        self.map.insert(p as usize, (owner, hash));
        p
    }

    /// Why the state at address `s` is not a live state of model `hash` (`model` its
    /// identifier), if it is not. Addresses, not pointers: nothing is dereferenced here.
    pub fn check(&self, s: usize, hash: u128, model: &str) -> Result<(), String> {
        let what = self.what;
        if s == 0 {
            return Err(format!("{what} is NULL"));
        }
        match self.map.get(&s) {
            None => Err(format!(
                "{what} is not a live FMU state of this library (or was freed)"
            )),
            Some(&(_, h)) if h != hash => {
                Err(format!("{what} belongs to another model, not {model}"))
            }
            Some(_) => Ok(()),
        }
    }

    /// Removes the state at address `s` from the registry and hands back its ownership.
    pub fn remove(&mut self, s: usize, hash: u128, model: &str) -> Result<Box<S>, String> {
        self.check(s, hash, model)?;
        self.map.remove(&s);
        // SAFETY: a registered address, made by `insert` from Box::into_raw, removed once.
        Ok(unsafe { Box::from_raw(s as *mut S) })
    }

    /// Unregisters the states `owner` made, and hands back their ownership.
    pub fn drain_owned_by(&mut self, owner: usize) -> Vec<S> {
        let mine: Vec<usize> = (self.map.iter())
            .filter(|(_, (o, _))| *o == owner)
            .map(|(p, _)| *p)
            .collect();
        mine.into_iter()
            .map(|p| {
                self.map.remove(&p);
                // SAFETY: as in `remove`.
                *unsafe { Box::from_raw(p as *mut S) }
            })
            .collect()
    }
}

/// `payload` in the envelope of a serialized FMU state: magic, format version, the model's hash,
/// the payload's length, the payload, and a CRC-32 of all that. Both FMI layers use it.
pub fn seal(model_hash: u128, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER + payload.len() + TRAILER);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&model_hash.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(payload);
    let crc = crc32(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// The payload of an envelope written by [`seal`], after checking, in this order, its size, magic,
/// format version, length, checksum and model hash; `hash_name` names the model hash in the
/// message (a GUID, an instantiationToken).
pub fn open<'a>(bytes: &'a [u8], model_hash: u128, hash_name: &str) -> Result<&'a [u8], String> {
    if bytes.len() < HEADER + TRAILER {
        return Err(format!(
            "{} bytes is too short for a serialized FMU state (at least {})",
            bytes.len(),
            HEADER + TRAILER
        ));
    }
    if &bytes[0..8] != MAGIC {
        return Err("not a serialized FMU state of this FMU (bad magic)".into());
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
    if version != FORMAT_VERSION {
        return Err(format!(
            "serialized FMU state has format version {version}, this FMU reads version {FORMAT_VERSION}"
        ));
    }
    let len = u64::from_le_bytes(bytes[28..36].try_into().unwrap());
    let expected = (bytes.len() - HEADER - TRAILER) as u64;
    if len != expected {
        return Err(format!(
            "serialized FMU state is truncated or padded: header says {len} payload bytes, {expected} present"
        ));
    }
    let body = &bytes[..bytes.len() - TRAILER];
    let stored = u32::from_le_bytes(bytes[bytes.len() - TRAILER..].try_into().unwrap());
    if crc32(body) != stored {
        return Err("serialized FMU state is corrupted (checksum mismatch)".into());
    }
    let hash = u128::from_le_bytes(bytes[12..28].try_into().unwrap());
    if hash != model_hash {
        return Err(format!(
            "serialized FMU state belongs to another model ({hash_name} mismatch)"
        ));
    }
    Ok(&body[HEADER..])
}

impl Snapshot {
    pub fn serialize(&self) -> Vec<u8> {
        let mut payload = Vec::new();
        let mut model_bytes = Vec::new();
        self.model.save_state(&mut model_bytes);
        ByteWriter(&mut payload)
            .u8(self.phase as u8)
            .f64(self.time)
            .f64(self.start_time)
            .bool(self.stop_time.is_some())
            .f64(self.stop_time.unwrap_or(0.0))
            .f64(self.last_successful_time)
            .bytes(&model_bytes);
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
        let time = r.f64()?;
        let start_time = r.f64()?;
        let stop_defined = r.bool()?;
        let stop = r.f64()?;
        let last_successful_time = r.f64()?;
        let model_bytes = r.bytes()?;
        r.finish()?;
        if ![time, start_time, stop, last_successful_time]
            .iter()
            .all(|x| x.is_finite())
        {
            return Err("serialized FMU state: non-finite time".into());
        }
        check_times(
            time,
            start_time,
            stop_defined.then_some(stop),
            last_successful_time,
        )?;
        fresh
            .load_state(model_bytes)
            .map_err(|e| format!("serialized FMU state rejected by the model: {e}"))?;
        check_restored(info, &*fresh, time)?;
        Ok(Snapshot {
            guid_hash,
            phase,
            time,
            start_time,
            stop_time: stop_defined.then_some(stop),
            last_successful_time,
            model: fresh,
        })
    }
}

/// The times a state can hold: startTime <= lastSuccessfulTime <= time, and time <= stopTime
/// when a stop time is defined (a CRC only proves the bytes are those written, not that they
/// were written by this library).
fn check_times(
    time: f64,
    start_time: f64,
    stop_time: Option<f64>,
    last_successful_time: f64,
) -> Result<(), String> {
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
