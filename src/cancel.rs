//! Cancellation of a running parameterization: a flag the caller sets (the server on a
//! timeout, a client's disconnect or shutdown) and the pipeline reads between stages and
//! inside every loop that can run long (correction, the network's layers, BiCGSTAB).
//!
//! A check is one relaxed atomic load (and a clock read on a token with a deadline), so loops
//! check once per iteration; the longest stretch between two checks is one factorization or
//! one least-squares fit.

use crate::error::{Error, Result};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// A cancellation token: clones share the flag. The default token is never cancelled.
#[derive(Debug, Clone, Default)]
pub struct Cancel {
    own: Option<Arc<AtomicBool>>,
    /// A second flag that also cancels this token (a server-wide abort on shutdown).
    parent: Option<Arc<AtomicBool>>,
    /// From this instant on the token reads as cancelled: the time limit of a job that runs
    /// where no timer can fire (the server's inline jobs, `service::state`).
    deadline: Option<Instant>,
}

impl Cancel {
    /// A token that [`Cancel::cancel`] can set.
    pub fn new() -> Cancel {
        Cancel {
            own: Some(Arc::new(AtomicBool::new(false))),
            parent: None,
            deadline: None,
        }
    }

    /// A new token that is also cancelled when `parent` is.
    pub fn child_of(parent: &Cancel) -> Cancel {
        Cancel {
            own: Some(Arc::new(AtomicBool::new(false))),
            parent: parent.own.clone(),
            deadline: None,
        }
    }

    /// This token, also cancelled once `deadline` passes.
    pub fn until(self, deadline: Instant) -> Cancel {
        Cancel {
            deadline: Some(deadline),
            ..self
        }
    }

    /// Sets the flag: every holder of this token stops at its next check.
    pub fn cancel(&self) {
        if let Some(f) = &self.own {
            f.store(true, Ordering::Relaxed);
        }
    }

    pub fn is_cancelled(&self) -> bool {
        let set =
            |f: &Option<Arc<AtomicBool>>| f.as_ref().is_some_and(|f| f.load(Ordering::Relaxed));
        set(&self.own) || set(&self.parent) || self.deadline.is_some_and(|d| Instant::now() >= d)
    }

    /// `Err(Error::Cancelled)` once the token is cancelled.
    pub fn check(&self) -> Result<()> {
        if self.is_cancelled() {
            Err(Error::Cancelled)
        } else {
            Ok(())
        }
    }
}

/// Tokens compare equal when they share their flag (so `Options` stays comparable).
impl PartialEq for Cancel {
    fn eq(&self, other: &Cancel) -> bool {
        let same = |a: &Option<Arc<AtomicBool>>, b: &Option<Arc<AtomicBool>>| match (a, b) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            (None, None) => true,
            _ => false,
        };
        same(&self.own, &other.own)
            && same(&self.parent, &other.parent)
            && self.deadline == other.deadline
    }
}

/// Cancels its token when dropped, unless disarmed: a request future that is dropped (the
/// client went away) stops its work.
pub struct CancelOnDrop(pub Option<Cancel>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        if let Some(c) = self.0.take() {
            c.cancel();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_token_and_its_children_see_cancel() {
        let server = Cancel::new();
        let request = Cancel::child_of(&server);
        let other = Cancel::child_of(&server);
        assert!(request.check().is_ok());
        request.cancel();
        assert_eq!(request.check(), Err(Error::Cancelled));
        assert!(!other.is_cancelled() && !server.is_cancelled());
        server.cancel();
        assert!(other.is_cancelled());
        assert!(!Cancel::default().is_cancelled());
        Cancel::default().cancel();
    }

    #[test]
    fn a_token_with_a_deadline_reads_cancelled_once_it_passes() {
        let now = Instant::now();
        let later = Cancel::new().until(now + std::time::Duration::from_secs(3600));
        assert!(later.check().is_ok());
        let past = Cancel::new().until(now);
        assert_eq!(past.check(), Err(Error::Cancelled));
        // The deadline leaves the flag alone: a clone without it is still running.
        let shared = Cancel::new();
        assert!(shared.clone().until(now).is_cancelled() && !shared.is_cancelled());
    }
}
