//! Wall time per phase of an operation, for its report.
//!
//! [`PhaseSeconds`] lists `(phase, seconds)` in the order the phases first ran; a phase that runs
//! several times (a round of a loop) accumulates. Timings are measurements, not results: two
//! `PhaseSeconds` always compare equal, so reports of the same run on 1 and 2 threads (or on a
//! busy and an idle machine) stay equal, as the determinism tests require.
//!
//! # Examples
//! ```
//! use cellmesh_core::algo::timing::{PhaseSeconds, Stopwatch};
//! let mut seconds = PhaseSeconds::default();
//! let mut watch = Stopwatch::start();
//! let _ = (0..1000).sum::<u64>();
//! watch.lap(&mut seconds, "sum");
//! assert_eq!(seconds.phases()[0].0, "sum");
//! assert!(seconds.total() >= 0.0);
//! ```

use std::time::Instant;

/// Seconds per named phase, in first-run order (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct PhaseSeconds(Vec<(&'static str, f64)>);

impl PhaseSeconds {
    /// Add `seconds` to `phase` (appended when new).
    pub fn add(&mut self, phase: &'static str, seconds: f64) {
        match self.0.iter_mut().find(|(p, _)| *p == phase) {
            Some((_, s)) => *s += seconds,
            None => self.0.push((phase, seconds)),
        }
    }

    /// Add every phase of `other`, as [`Self::add`].
    pub fn merge(&mut self, other: &PhaseSeconds) {
        for &(p, s) in &other.0 {
            self.add(p, s);
        }
    }

    /// The phases and their seconds, in first-run order.
    pub fn phases(&self) -> &[(&'static str, f64)] {
        &self.0
    }

    /// Seconds of `phase` (0 when it never ran).
    pub fn get(&self, phase: &str) -> f64 {
        self.0
            .iter()
            .find(|(p, _)| *p == phase)
            .map_or(0.0, |x| x.1)
    }

    /// Sum over the phases.
    pub fn total(&self) -> f64 {
        self.0.iter().map(|x| x.1).sum()
    }
}

/// Timings never make two reports differ (see the module docs).
impl PartialEq for PhaseSeconds {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// Serialized as a map `{phase: seconds}` in first-run order.
impl serde::Serialize for PhaseSeconds {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (p, x) in &self.0 {
            m.serialize_entry(p, x)?;
        }
        m.end()
    }
}

/// Measures consecutive phases: each [`Stopwatch::lap`] charges the time since the previous lap
/// (or the start) to a phase.
#[derive(Debug, Clone, Copy)]
pub struct Stopwatch(Instant);

impl Stopwatch {
    /// A stopwatch started now.
    pub fn start() -> Self {
        Stopwatch(Instant::now())
    }

    /// Charge the time since the last lap to `phase` and restart.
    pub fn lap(&mut self, seconds: &mut PhaseSeconds, phase: &'static str) {
        let now = Instant::now();
        seconds.add(phase, now.duration_since(self.0).as_secs_f64());
        self.0 = now;
    }

    /// Restart without charging anything.
    pub fn reset(&mut self) {
        self.0 = Instant::now();
    }
}
