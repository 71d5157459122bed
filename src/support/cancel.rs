//! Stopping long work early: one cheap, cloneable flag that the work polls between chunks
//! (rows of pixels, bands of triangles, strips of a file), so that a cancelled job stops
//! within one chunk's time and the newest request wins.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A flag set once by whoever asked for the work and seen by every clone.
#[derive(Clone, Debug)]
pub struct Cancel(Option<Arc<AtomicBool>>);

/// The work stopped because its [`Cancel`] was set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("cancelled")]
pub struct Cancelled;

impl Cancel {
    /// A flag not yet set.
    pub fn new() -> Cancel {
        Cancel(Some(Arc::new(AtomicBool::new(false))))
    }

    /// Work that nobody will cancel (the command line, tests).
    pub const fn never() -> Cancel {
        Cancel(None)
    }

    /// Asks every holder of this flag to stop.
    pub fn cancel(&self) {
        if let Some(flag) = &self.0 {
            flag.store(true, Ordering::Relaxed);
        }
    }

    pub fn is_cancelled(&self) -> bool {
        self.0.as_ref().is_some_and(|f| f.load(Ordering::Relaxed))
    }

    /// `Err(Cancelled)` once the flag is set: `cancel.check()?` between chunks of work.
    pub fn check(&self) -> Result<(), Cancelled> {
        if self.is_cancelled() {
            Err(Cancelled)
        } else {
            Ok(())
        }
    }
}

impl Default for Cancel {
    fn default() -> Self {
        Cancel::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_clone_sees_the_flag_and_never_is_never_set() {
        let a = Cancel::new();
        let b = a.clone();
        assert!(b.check().is_ok());
        a.cancel();
        assert_eq!(b.check(), Err(Cancelled));
        let never = Cancel::never();
        never.cancel();
        assert!(!never.is_cancelled());
    }
}
