//! FMU states, once for both standards: the serialized envelope, the registry of live states,
//! and the logic of the six FMU-state functions (get, set, free, size, serialize, deserialize),
//! generic over the layer's instance ([`Stateful`]). The layers keep thin exports that call
//! these inside their call frame.
//!
//! Serialized layout, all integers little-endian:
//!
//! | bytes | content |
//! |---|---|
//! | 8  | magic `EKAFMUST` |
//! | 4  | format version ([`FORMAT_VERSION`]) |
//! | 16 | the model's hash (FNV-1a 128 of its GUID in FMI 2.0, of its instantiationToken in 3.0) |
//! | 8  | payload length n |
//! | n  | payload: layer state (phase, times) then the model's own bytes |
//! | 4  | CRC-32 (IEEE) of everything before it |
//!
//! Deserialization checks, in order: size, magic, version, length, checksum, model, payload; each
//! failure has its own message, and nothing is built from bytes that fail any check. A state of
//! one standard's FMU is refused by the other's: the hashes differ.

use std::ffi::c_void;
use std::sync::MutexGuard;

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

/// Appends little-endian values; for a model's `save_state`.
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

/// Reads what [`ByteWriter`] wrote, every read bounds-checked; for a model's `load_state`.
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

// ------------------------------------------------------------------------------------------------
// The FMU-state functions, generic over the standard.

/// What a layer's instance provides for its FMU states: the snapshot type and its (de)serialized
/// form, the registry, the names its messages use. Each standard implements it once, for its
/// `Instance`.
pub trait Stateful: Sized {
    /// A full copy of an instance's evolving data: what an `fmi2FMUstate` / `fmi3FMUState`
    /// points to.
    type Snapshot: Send + 'static;
    /// The state pointer's name in messages: `FMUstate` (FMI 2.0) or `FMUState` (3.0).
    const STATE: &'static str;
    /// The function that tells a serialized state's size, named when a size does not match.
    const SIZE_FUNCTION: &'static str;
    /// The layer's registry of live states (one per library).
    fn live() -> MutexGuard<'static, LiveStates<Self::Snapshot>>;
    /// The hash of this instance's model (of its GUID, of its instantiationToken).
    fn model_hash(&self) -> u128;
    /// This instance's modelIdentifier, for messages.
    fn model_id(&self) -> &str;
    /// The instance's state now; only called where the layer's mask allows a state to be taken.
    fn take(&self) -> Self::Snapshot;
    /// The instance put back into `snapshot`.
    fn restore(&mut self, snapshot: &Self::Snapshot);
    /// `snapshot` in the envelope ([`seal`]).
    fn serialize(snapshot: &Self::Snapshot) -> Vec<u8>;
    /// A snapshot of this instance's model from serialized bytes, every check passed.
    fn deserialize(&self, bytes: &[u8]) -> Result<Self::Snapshot, String>;
}

/// The registry key of an instance: its address.
fn owner<I: Stateful>(inst: &I) -> usize {
    inst as *const I as usize
}

/// The live state `s` of `inst`'s model. Per the standard, one instance is used by one thread at
/// a time, and a state only through its instance, so the reference does not outlive the call's
/// use.
unsafe fn lookup<'a, I: Stateful>(inst: &I, s: *mut c_void) -> Result<&'a mut I::Snapshot, String> {
    I::live().check(s as usize, inst.model_hash(), inst.model_id())?;
    // SAFETY: a live registered state of this model, used only through its instance.
    Ok(unsafe { &mut *(s as *mut I::Snapshot) })
}

/// Stores `snap` in `*state`: a new registered state if `*state` is NULL, else over the previous
/// state of this model that `*state` is (the standard: a non-NULL `*FMUstate` is reused).
unsafe fn store<I: Stateful>(
    inst: &I,
    state: *mut *mut c_void,
    snap: I::Snapshot,
) -> Result<(), String> {
    // SAFETY: non-NULL (checked by the callers), per the contract a writable pointer.
    unsafe {
        if (*state).is_null() {
            let p = I::live().insert(owner(inst), inst.model_hash(), snap);
            *state = p as *mut c_void;
        } else {
            *lookup(inst, *state)? = snap;
        }
    }
    Ok(())
}

/// fmi2GetFMUstate / fmi3GetFMUState: the instance's state into `*state`.
///
/// # Safety
/// `state` is NULL or writable; `*state` NULL or any pointer (only a registered one is used).
pub unsafe fn get<I: Stateful>(inst: &I, state: *mut *mut c_void) -> Result<(), String> {
    if state.is_null() {
        return Err(format!("{} (the pointer to the result) is NULL", I::STATE));
    }
    unsafe { store(inst, state, inst.take()) }
}

/// fmi2SetFMUstate / fmi3SetFMUState: the instance restored from the live state `state`.
///
/// # Safety
/// `state` is any pointer: only a registered one is dereferenced.
pub unsafe fn set<I: Stateful>(inst: &mut I, state: *mut c_void) -> Result<(), String> {
    let snap = unsafe { lookup(inst, state)? };
    inst.restore(snap);
    Ok(())
}

/// fmi2FreeFMUstate / fmi3FreeFMUState: frees `*state` and sets it NULL; nothing to do for NULL.
///
/// # Safety
/// `state` is NULL or a writable pointer.
pub unsafe fn free<I: Stateful>(inst: &I, state: *mut *mut c_void) -> Result<(), String> {
    unsafe {
        if state.is_null() || (*state).is_null() {
            return Ok(()); // nothing to free
        }
        drop(I::live().remove(*state as usize, inst.model_hash(), inst.model_id())?);
        *state = std::ptr::null_mut();
    }
    Ok(())
}

/// fmi2SerializedFMUstateSize / fmi3SerializedFMUStateSize.
///
/// # Safety
/// `size` is NULL or writable.
pub unsafe fn size<I: Stateful>(
    inst: &I,
    state: *mut c_void,
    size: *mut usize,
) -> Result<(), String> {
    if size.is_null() {
        return Err("size is NULL".into());
    }
    let n = I::serialize(unsafe { lookup(inst, state)? }).len();
    unsafe { *size = n };
    Ok(())
}

/// fmi2SerializeFMUstate / fmi3SerializeFMUState: the state's bytes into `bytes`, whose `size`
/// must be the serialized size.
///
/// # Safety
/// `bytes` is NULL or points to `size` writable bytes.
pub unsafe fn serialize<I: Stateful>(
    inst: &I,
    state: *mut c_void,
    bytes: *mut u8,
    size: usize,
) -> Result<(), String> {
    let data = I::serialize(unsafe { lookup(inst, state)? });
    if bytes.is_null() {
        return Err("serializedState is NULL".into());
    }
    if size != data.len() {
        return Err(format!(
            "size = {size} but this FMU state serializes to {} bytes (see {})",
            data.len(),
            I::SIZE_FUNCTION
        ));
    }
    // SAFETY: `size` writable bytes, the caller's promise.
    unsafe { std::ptr::copy_nonoverlapping(data.as_ptr(), bytes, data.len()) };
    Ok(())
}

/// fmi2DeSerializeFMUstate / fmi3DeserializeFMUState: a state of this instance's model from
/// `size` bytes into `*state`.
///
/// # Safety
/// `bytes` is NULL or points to `size` readable bytes; `state` is NULL or writable.
pub unsafe fn deserialize<I: Stateful>(
    inst: &I,
    bytes: *const u8,
    size: usize,
    state: *mut *mut c_void,
) -> Result<(), String> {
    if state.is_null() {
        return Err(format!("{} (the pointer to the result) is NULL", I::STATE));
    }
    if bytes.is_null() {
        return Err("serializedState is NULL".into());
    }
    // SAFETY: `size` readable bytes, the caller's promise.
    let data = unsafe { std::slice::from_raw_parts(bytes, size) };
    let snap = inst.deserialize(data)?;
    unsafe { store(inst, state, snap) }
}

/// The states instance `owner` (its address) made and the master did not free, unregistered and
/// handed back, for fmi2FreeInstance / fmi3FreeInstance to drop.
pub fn drain<I: Stateful>(owner: usize) -> Vec<I::Snapshot> {
    I::live().drain_owned_by(owner)
}

/// fmi2FreeInstance / fmi3FreeInstance: frees the instance behind `c` and the FMU states it made
/// that the master did not free; NULL or a foreign handle is ignored. Its magic is cleared first
/// (the `#[repr(C)]` instance's first field, as [`crate::find`] reads it), so a later call with
/// the freed handle is refused if its memory has not been reused. A model whose `Drop` panics is
/// caught by the export's frame, and what is not dropped then leaks
/// ([`crate::boundary::drop_in_turn`]: a second panic while unwinding would abort the host).
///
/// # Safety
/// `c` as [`crate::find`] requires; a live handle is freed once (the standards' contract).
pub unsafe fn free_instance<I: crate::Framed + Stateful>(c: *mut std::ffi::c_void) {
    crate::guard(|| {
        // SAFETY: the caller's promise.
        if unsafe { crate::find::<I>(c) }.is_none() {
            return;
        }
        // SAFETY: c is a live `I`, whose first field is its magic number.
        unsafe { (c as *mut u64).write_unaligned(0) };
        let states = drain::<I>(c as usize);
        // SAFETY: c came from Box::into_raw in the layer's instantiate and is freed once.
        let boxed = unsafe { Box::from_raw(c as *mut I) };
        crate::boundary::drop_in_turn(states, boxed);
    })
}

/// Defines a layer's six FMU-state functions over its instance `$instance` (the get / set / free
/// / size / serialize / deserialize of this module, each in the layer's call frame with its
/// function's name and mask): `get_fmu_state`, `set_fmu_state` (which recovers the instance: a
/// panic in it leaves the instance fatal), `free_fmu_state`, `serialized_fmu_state_size`,
/// `serialize_fmu_state` and `$deserialize` (FMI 2.0 spells it `de_serialize_fmu_state`).
#[macro_export]
macro_rules! state_functions {
    ($instance:ty, $state:ty, $byte:ty, $deserialize:ident, [
        $get:literal: $get_mask:expr, $set:literal: $set_mask:expr, $free:literal: $free_mask:expr,
        $size:literal, $serialize:literal, $de:literal: $ser_mask:expr $(,)?
    ]) => {
        type Status = <$instance as $crate::Framed>::Status;
        const OK: Status = <$instance as $crate::Framed>::OK;

        pub unsafe fn get_fmu_state(c: *mut ::std::ffi::c_void, state: *mut $state) -> Status {
            unsafe {
                call(c, $get, $get_mask, |i| {
                    $crate::state::get(i, state).map(|()| OK)
                })
            }
        }

        pub unsafe fn set_fmu_state(c: *mut ::std::ffi::c_void, state: $state) -> Status {
            let set = |i: &mut $instance| $crate::state::set(i, state).map(|()| OK);
            unsafe { $crate::call_frame::<$instance>(c, $set, $set_mask, true, set) }
        }

        pub unsafe fn free_fmu_state(c: *mut ::std::ffi::c_void, state: *mut $state) -> Status {
            unsafe {
                call(c, $free, $free_mask, |i| {
                    $crate::state::free(i, state).map(|()| OK)
                })
            }
        }

        pub unsafe fn serialized_fmu_state_size(
            c: *mut ::std::ffi::c_void,
            state: $state,
            size: *mut usize,
        ) -> Status {
            let f = |i: &mut $instance| $crate::state::size(i, state, size).map(|()| OK);
            unsafe { call(c, $size, $ser_mask, f) }
        }

        pub unsafe fn serialize_fmu_state(
            c: *mut ::std::ffi::c_void,
            state: $state,
            bytes: *mut $byte,
            size: usize,
        ) -> Status {
            let f = |i: &mut $instance| {
                $crate::state::serialize(i, state, bytes as *mut u8, size).map(|()| OK)
            };
            unsafe { call(c, $serialize, $ser_mask, f) }
        }

        pub unsafe fn $deserialize(
            c: *mut ::std::ffi::c_void,
            bytes: *const $byte,
            size: usize,
            state: *mut $state,
        ) -> Status {
            let f = |i: &mut $instance| {
                $crate::state::deserialize(i, bytes as *const u8, size, state).map(|()| OK)
            };
            unsafe { call(c, $de, $ser_mask, f) }
        }
    };
}
