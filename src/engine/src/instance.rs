//! What an instance of either FMI layer holds and checks the same way: the index of its model's
//! variables by value reference ([`VrIndex`]), its log categories' switches ([`Logging`]), and
//! its times with the checks of the experiment and of a step ([`Times`]).

use crate::fmi::{CAT_ERROR, CAT_FATAL, LogCategory, time_tol};
use crate::state::{ByteReader, ByteWriter};
use std::ffi::c_char;

/// A model table's variables by value reference, in O(1): built once per table and kept for the
/// process (as the table is).
#[derive(Debug)]
pub enum VrIndex {
    /// `slots[vr]` is 1 + the variable's position in the table, 0 where no variable has `vr`:
    /// for value references below a few times the number of variables (every shipped model).
    Dense(Box<[u32]>),
    /// (vr, position), sorted by vr, for sparser value references: a binary search.
    Sorted(Box<[(u32, u32)]>),
}

impl VrIndex {
    /// The index of a table whose variable at position i has value reference `vrs[i]`; a value
    /// reference of several variables finds the first.
    pub fn build(vrs: &[u32]) -> VrIndex {
        let max = vrs.iter().copied().max().unwrap_or(0) as usize;
        if max <= 4 * vrs.len() + 1024 {
            let mut slots = vec![0u32; max + 1];
            for (i, &vr) in vrs.iter().enumerate() {
                let slot = &mut slots[vr as usize];
                if *slot == 0 {
                    *slot = i as u32 + 1;
                }
            }
            VrIndex::Dense(slots.into_boxed_slice())
        } else {
            let mut pairs: Vec<(u32, u32)> = (vrs.iter().enumerate())
                .map(|(i, &vr)| (vr, i as u32))
                .collect();
            pairs.sort(); // by vr, then position: the first of a vr comes first
            pairs.dedup_by_key(|p| p.0);
            VrIndex::Sorted(pairs.into_boxed_slice())
        }
    }

    /// The position in the table of the (first) variable with value reference `vr`.
    #[inline(always)]
    pub fn get(&self, vr: u32) -> Option<usize> {
        match self {
            VrIndex::Dense(slots) => match slots.get(vr as usize) {
                Some(&k) if k != 0 => Some(k as usize - 1),
                _ => None,
            },
            VrIndex::Sorted(pairs) => {
                (pairs.binary_search_by_key(&vr, |p| p.0).ok()).map(|k| pairs[k].1 as usize)
            }
        }
    }
}

/// What a get or set checks of one variable, precomputed for the fast path of every call: its
/// type (the layer's `B`), the states it may be set in (their bits), the finite values it takes
/// (its range, an open end at ±`f64::MAX`; an i32 is exact as an f64) and how many of the
/// model's scalars it holds from which one on (one, but for an FMI 3.0 array, whose elements
/// share their range and settability).
#[derive(Clone, Copy, Debug)]
pub struct Checks<B> {
    /// None for a value reference of no variable (in [`Lookup`]'s table by value reference).
    pub base: Option<B>,
    pub settable: u32,
    lo: f64,
    hi: f64,
    /// The model's value reference of its first scalar (FMI 2.0: the variable's own).
    pub first: u32,
    pub len: u32,
}

impl<B> Checks<B> {
    /// The checks of a variable of type `base` holding the model's scalars `scalars` (first,
    /// len), settable in the states of the bits `settable`, whose values lie in [min, max]
    /// (None: open).
    pub fn new(
        base: B,
        settable: u32,
        (min, max): (Option<f64>, Option<f64>),
        (first, len): (u32, u32),
    ) -> Self {
        Checks {
            base: Some(base),
            settable,
            lo: min.map_or(-f64::MAX, |m| m.max(-f64::MAX)),
            hi: max.map_or(f64::MAX, |m| m.min(f64::MAX)),
            first,
            len,
        }
    }

    /// Whether `x` is finite and within the variable's range: its bounds are finite, so the
    /// two comparisons refuse NaN and ±∞ as well.
    #[inline(always)]
    pub fn within(&self, x: f64) -> bool {
        x >= self.lo && x <= self.hi
    }
}

/// A table's variables by value reference ([`VrIndex`]) and their [`Checks`]: by value
/// reference where the index is dense (`by_vr[vr]`, one load), else in table order behind the
/// index. Built once per table and kept for the process (as the table is). Its fast paths only
/// say yes or no: a layer that hears no makes its full checks, in order, to word the refusal.
#[derive(Debug)]
pub struct Lookup<B> {
    pub index: VrIndex,
    by_vr: Box<[Checks<B>]>,
    checks: Box<[Checks<B>]>,
}

impl<B: Copy + PartialEq> Lookup<B> {
    /// The look-up of a table whose variable at position i has value reference `vrs[i]` and
    /// the checks `checks[i]`.
    pub fn new(vrs: &[u32], checks: Box<[Checks<B>]>) -> Lookup<B> {
        let index = VrIndex::build(vrs);
        let none = Checks {
            base: None,
            settable: 0,
            lo: 0.0,
            hi: 0.0,
            first: 0,
            len: 0,
        };
        let by_vr = match &index {
            VrIndex::Dense(slots) => (0..slots.len() as u32)
                .map(|vr| index.get(vr).map_or(none, |i| checks[i]))
                .collect(),
            VrIndex::Sorted(_) => Box::default(),
        };
        Lookup {
            index,
            by_vr,
            checks,
        }
    }

    /// The checks of the (first) variable of value reference `vr`, if it has type `want`.
    #[inline(always)]
    pub fn get(&self, vr: u32, want: B) -> Option<&Checks<B>> {
        let c = match self.by_vr.get(vr as usize) {
            Some(c) => c,
            None => self.checks.get(self.index.get(vr)?)?,
        };
        (c.base == Some(want)).then_some(c)
    }

    /// The fast path of a get: whether every variable of `vrs` is of type `want` and together
    /// they hold `n` values. `ARRAYS`: whether a variable may hold several values (FMI 3.0),
    /// else each holds one (FMI 2.0): known at compile time, so that FMI 2.0's calls, one value
    /// a value reference, cost no more than before FMI 3.0 shared them.
    #[inline(always)]
    pub fn can_get<const ARRAYS: bool>(&self, vrs: &[u32], want: B, n: usize) -> bool {
        let len = |c: &Checks<B>| if ARRAYS { c.len as usize } else { 1 };
        (vrs.iter()).try_fold(0, |k, &r| Some(k + len(self.get(r, want)?))) == Some(n)
    }

    /// The fast path of a set in the state of bit `phase`: whether every variable of `vrs` is
    /// of type `want` and settable then, together they hold the `n` values at `values`, and each
    /// value passes `pass` (its variable's check). `ARRAYS` as for [`Lookup::can_get`].
    ///
    /// # Safety
    /// `values` points to `n` values (it is not read when `n` = 0).
    #[inline(always)]
    pub unsafe fn can_set<const ARRAYS: bool, T: Copy>(
        &self,
        vrs: &[u32],
        want: B,
        phase: u32,
        values: *const T,
        n: usize,
        pass: impl Fn(&Checks<B>, T) -> bool,
    ) -> bool {
        if !ARRAYS {
            // One value a value reference: n is checked once, not at every element.
            return n == vrs.len()
                && vrs.iter().enumerate().all(|(j, &r)| {
                    // SAFETY: j < n values, the caller's promise.
                    self.get(r, want).is_some_and(|c| {
                        c.settable & phase != 0 && pass(c, unsafe { *values.add(j) })
                    })
                });
        }
        let mut k = 0;
        for &r in vrs {
            let Some(c) = self.get(r, want) else {
                return false;
            };
            let len = c.len as usize;
            if c.settable & phase == 0 || len > n - k {
                return false;
            }
            // SAFETY: k + len <= n values, the caller's promise.
            if !(k..k + len).all(|j| pass(c, unsafe { *values.add(j) })) {
                return false;
            }
            k += len;
        }
        k == n
    }
}

/// Which of the log categories (`LOG_CATEGORIES`, in the order of [`crate::log_categories!`])
/// are on: errors and fatal errors always at instantiation, the others as `loggingOn` says;
/// fmi2SetDebugLogging / fmi3SetDebugLogging change them.
#[derive(Clone, Copy, Debug)]
pub struct Logging([bool; 5]);

impl Logging {
    pub fn new(on: bool) -> Logging {
        let mut enabled = [on; 5];
        enabled[CAT_ERROR] = true;
        enabled[CAT_FATAL] = true;
        Logging(enabled)
    }

    /// Whether category `cat` is on.
    #[inline(always)]
    pub fn on(&self, cat: usize) -> bool {
        self.0[cat]
    }

    /// fmi2SetDebugLogging / fmi3SetDebugLogging ([`crate::fmi::set_debug_logging`]).
    ///
    /// # Safety
    /// `categories` is NULL or points to `n` pointers, each NULL or NUL-terminated.
    pub unsafe fn set(
        &mut self,
        all: &[LogCategory; 5],
        on: bool,
        n: usize,
        categories: *const *const c_char,
    ) -> Result<(), String> {
        unsafe { crate::fmi::set_debug_logging(&mut self.0, all, on, n, categories) }
    }
}

/// An instance's time, the start time and the stop time of its experiment (fmi2SetupExperiment,
/// fmi3EnterInitializationMode), with the checks both standards make of them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Times {
    pub time: f64,
    pub start_time: f64,
    pub stop_time: Option<f64>,
}

impl Times {
    /// The times of an experiment from `start_time` (finite), to `stop_time` if defined (finite
    /// and not before the start).
    pub fn experiment(
        start_time: f64,
        stop_defined: bool,
        stop_time: f64,
    ) -> Result<Times, String> {
        if !start_time.is_finite() {
            return Err(format!("startTime = {start_time} is not finite"));
        }
        let stop = if stop_defined {
            if !stop_time.is_finite() || stop_time < start_time {
                return Err(format!(
                    "stopTime = {stop_time} must be finite and >= startTime = {start_time}"
                ));
            }
            Some(stop_time)
        } else {
            None
        };
        Ok(Times {
            time: start_time,
            start_time,
            stop_time: stop,
        })
    }

    /// The end of a step from `t` of size `h`, checked: both finite, h > 0, t the current time
    /// and the end not past the stop time that `set_by` (the function that sets it) set.
    #[inline]
    pub fn step_end(&self, t: f64, h: f64, set_by: &str) -> Result<f64, String> {
        // Each a range test, two comparisons that NaN fails as well.
        if !(-f64::MAX..=f64::MAX).contains(&t) {
            return Err(format!("currentCommunicationPoint = {t} is not finite"));
        }
        if !(h > 0.0 && h <= f64::MAX) {
            return Err(format!(
                "communicationStepSize = {h} must be finite and > 0"
            ));
        }
        if (t - self.time).abs() > time_tol(self.time) {
            return Err(format!(
                "currentCommunicationPoint = {t:?} is not the current time of the FMU, \
                 {:?} (the end of the last step)",
                self.time
            ));
        }
        let end = t + h;
        if let Some(stop) = self.stop_time
            && end > stop + time_tol(stop)
        {
            return Err(format!(
                "the step [{t:?}, {end:?}] goes past the stop time {stop:?} of {set_by}"
            ));
        }
        Ok(end)
    }

    /// The times in an FMU state's payload: time, start time, whether a stop time is defined,
    /// the stop time (0 when not).
    pub fn write(&self, w: &mut ByteWriter<'_>) {
        w.f64(self.time)
            .f64(self.start_time)
            .bool(self.stop_time.is_some())
            .f64(self.stop_time.unwrap_or(0.0));
    }

    /// What [`Times::write`] wrote, and whether its three times were finite (checked by the
    /// caller once the whole payload is read).
    pub fn read(r: &mut ByteReader<'_>) -> Result<(Times, bool), String> {
        let (time, start_time) = (r.f64()?, r.f64()?);
        let stop_defined = r.bool()?;
        let stop = r.f64()?;
        let finite = [time, start_time, stop].iter().all(|x| x.is_finite());
        let stop_time = stop_defined.then_some(stop);
        Ok((
            Times {
                time,
                start_time,
                stop_time,
            },
            finite,
        ))
    }
}

/// The check of an instantiation's instanceName: given, UTF-8 (`name`, None if not) and not
/// empty.
pub fn check_instance_name(name: Option<&str>, raw: *const c_char) -> Result<(), String> {
    match name {
        Some(n) if !n.is_empty() => Ok(()),
        Some(_) => Err("instanceName is empty".into()),
        None if raw.is_null() => Err("instanceName is NULL".into()),
        None => Err("instanceName is not valid UTF-8".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_index_finds_the_first_variable_of_a_value_reference() {
        for vrs in [vec![3, 1, 3, 0], vec![3, 1_000_000, 3, 0]] {
            let ix = VrIndex::build(&vrs);
            assert_eq!(ix.get(3), Some(0));
            assert_eq!(ix.get(1), if vrs[1] == 1 { Some(1) } else { None });
            assert_eq!(ix.get(0), Some(3));
            assert_eq!(ix.get(2), None);
            assert_eq!(ix.get(u32::MAX), None);
        }
    }

    #[test]
    fn a_step_is_checked_against_the_times() {
        let t = Times::experiment(0.0, true, 1.0).unwrap();
        assert_eq!(t.step_end(0.0, 0.5, "f").unwrap(), 0.5);
        assert!(
            t.step_end(0.0, 0.0, "f")
                .unwrap_err()
                .contains("must be finite and > 0")
        );
        assert!(t.step_end(0.0, 2.0, "f").unwrap_err().ends_with("of f"));
        assert!(Times::experiment(1.0, true, 0.5).is_err());
    }
}
