//! Exclusive use of burn's seeded random-number generator.
//!
//! burn 0.22's CPU backend keeps ONE generator per process (`Device::seed` replaces it, every
//! random draw — weight initialisation, dropout, red-mae masking — advances it). Two threads that
//! each seed it and expect their own sequence back therefore interleave and get numbers that
//! depend on scheduling. Code that needs a seeded section to be reproducible while other threads
//! of the same process may draw (the test harness runs tests in parallel threads; an embedding
//! application may train two models at once) holds [`exclusive`] for the whole section.

use std::sync::{Mutex, MutexGuard};

static SEEDED_SECTION: Mutex<()> = Mutex::new(());

/// Holds the process-wide seeded-RNG section until the guard is dropped.
///
/// Not re-entrant: taking it twice on one thread deadlocks. A panic while holding it (a failed
/// test) does not poison later sections: the lock guards no data, only the order of draws.
pub fn exclusive() -> MutexGuard<'static, ()> {
    SEEDED_SECTION
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}
