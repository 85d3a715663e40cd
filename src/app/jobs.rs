//! One slot per kind of job. A slot holds the version of the latest request, the job running
//! for it (if any), the latest result, why the latest request gave none (failed or cancelled:
//! the panels it feeds are then marked stale with that reason), the running job's cancel flag
//! and its progress.
//!
//! The rule is latest-wins:
//! - every request gets a new version; a result is shown only when it is newer than the one
//!   shown, so an old reply arriving late never replaces a newer one;
//! - a request made while a job runs either cancels it and starts at once
//!   ([`Policy::Supersede`], for jobs that look at their cancel flag), or waits and is sent
//!   when the running job ends ([`Policy::Coalesce`], for jobs that cannot stop early); many
//!   requests made meanwhile are sent as one, built from the state of that moment;
//! - a failure or a cancellation concerns the slot it came from, and only when it answers the
//!   latest request: a superseded job's failure is not news.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// What a request made while the slot's job runs does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// Cancel the running job and start the new one at once.
    Supersede,
    /// Wait for the running job; send the latest request when it ends.
    Coalesce,
}

/// What a request gets to run with.
#[derive(Debug, Clone)]
pub struct Ticket {
    pub version: u64,
    pub cancel: Arc<AtomicBool>,
}

/// Progress of a running job: `done` of `total` units of `what` ("iteration", "grid case").
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    pub done: usize,
    pub total: usize,
    pub what: String,
}

/// Why the latest request has no result.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Stale {
    Failed(String),
    Cancelled(String),
    /// It could not be sent (missing inputs: no gains, no design yet).
    Blocked(String),
}

impl Stale {
    pub fn reason(&self) -> String {
        match self {
            Stale::Failed(r) => format!("failed: {r}"),
            Stale::Cancelled(r) => format!("cancelled: {r}"),
            Stale::Blocked(r) => r.clone(),
        }
    }
}

/// What a slot says about itself, for the panels it feeds.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// Nothing requested yet, or the latest request's result is shown.
    Current,
    /// A job runs (or waits) for a newer request than the result shown.
    Computing(Option<Progress>),
    /// The latest request gave no result; the result shown (if any) is older.
    Stale(Stale),
}

pub struct Slot<T> {
    policy: Policy,
    requested: u64,
    running: Option<u64>,
    waiting: bool,
    result: Option<(u64, Arc<T>)>,
    stale: Option<Stale>,
    cancel: Arc<AtomicBool>,
    progress: Option<Progress>,
}

impl<T> Slot<T> {
    pub fn new(policy: Policy) -> Self {
        Slot {
            policy,
            requested: 0,
            running: None,
            waiting: false,
            result: None,
            stale: None,
            cancel: Arc::new(AtomicBool::new(false)),
            progress: None,
        }
    }

    /// A new request. Returns the ticket to send its job with, or None when it waits for the
    /// running job (Coalesce); [`Slot::finish`] then says to send it.
    pub fn request(&mut self) -> Option<Ticket> {
        self.stale = None;
        if self.running.is_some() && self.policy == Policy::Coalesce {
            // Counted when sent: the requests made while waiting are one.
            self.waiting = true;
            return None;
        }
        self.requested += 1;
        // Supersede, or nothing runs: the running job (if any) is told to stop.
        self.cancel.store(true, Ordering::Relaxed);
        self.cancel = Arc::new(AtomicBool::new(false));
        self.running = Some(self.requested);
        self.waiting = false;
        self.progress = None;
        Some(Ticket {
            version: self.requested,
            cancel: self.cancel.clone(),
        })
    }

    /// The request could not be sent: record why (the result shown, if any, is now stale).
    pub fn block(&mut self, reason: impl Into<String>) {
        self.requested += 1;
        self.waiting = false;
        self.stale = Some(Stale::Blocked(reason.into()));
    }

    /// A result of the job of `version` (final or partial). Shown when newer than the result
    /// shown, or an update of it. Returns whether it was taken.
    pub fn offer(&mut self, version: u64, value: T) -> bool {
        let newer = self.result.as_ref().is_none_or(|(v, _)| version >= *v);
        if newer && version <= self.requested {
            self.result = Some((version, Arc::new(value)));
            if version == self.requested {
                self.stale = None;
            }
            true
        } else {
            false
        }
    }

    /// Progress of the job of `version`, kept while it is the running one.
    pub fn set_progress(&mut self, version: u64, progress: Progress) {
        // A job told to stop still reports until it looks at its flag: its progress is over.
        if self.running == Some(version) && !self.cancel.load(Ordering::Relaxed) {
            self.progress = Some(progress);
        }
    }

    /// The job of `version` failed.
    pub fn fail(&mut self, version: u64, reason: impl Into<String>) {
        if version == self.requested {
            self.stale = Some(Stale::Failed(reason.into()));
        }
    }

    /// The job of `version` stopped on its cancel flag.
    pub fn cancelled(&mut self, version: u64, reason: impl Into<String>) {
        if version == self.requested {
            self.stale = Some(Stale::Cancelled(reason.into()));
        }
    }

    /// The job of `version` has sent its last reply. Returns true when a waiting request must
    /// now be sent (call [`Slot::request`] again with the state of now).
    pub fn finish(&mut self, version: u64) -> bool {
        if self.running == Some(version) {
            self.running = None;
            self.progress = None;
            return std::mem::take(&mut self.waiting);
        }
        false
    }

    /// Stop the running job (the user's cancel); its reply marks the slot stale with `reason`.
    /// Its progress goes at once, not when the job next looks at its flag.
    pub fn cancel(&mut self) {
        self.cancel.store(true, Ordering::Relaxed);
        self.waiting = false;
        self.progress = None;
    }

    /// Forget the result and any reason (a new configuration: nothing shown applies).
    pub fn clear(&mut self) {
        self.cancel();
        self.result = None;
        self.stale = None;
    }

    pub fn result(&self) -> Option<&Arc<T>> {
        self.result.as_ref().map(|(_, r)| r)
    }

    /// Version of the result shown (0: none).
    pub fn result_version(&self) -> u64 {
        self.result.as_ref().map_or(0, |(v, _)| *v)
    }

    /// Version of the latest request.
    pub fn version(&self) -> u64 {
        self.requested
    }

    /// A job runs or a request waits.
    pub fn busy(&self) -> bool {
        self.running.is_some() || self.waiting
    }

    pub fn progress(&self) -> Option<&Progress> {
        self.progress.as_ref()
    }

    pub fn stale(&self) -> Option<&Stale> {
        self.stale.as_ref()
    }

    pub fn status(&self) -> Status {
        if let Some(s) = &self.stale {
            Status::Stale(s.clone())
        } else if self.busy() {
            Status::Computing(self.progress.clone())
        } else {
            Status::Current
        }
    }
}

/// The part of a slot that does not depend on its result type: what the app does with any
/// reply's version.
pub trait SlotControl {
    fn version(&self) -> u64;
    fn fail(&mut self, version: u64, reason: String);
    fn cancelled(&mut self, version: u64, reason: String);
    fn progress(&mut self, version: u64, progress: Progress);
    fn finish(&mut self, version: u64) -> bool;
}

impl<T> SlotControl for Slot<T> {
    fn version(&self) -> u64 {
        Slot::version(self)
    }
    fn fail(&mut self, version: u64, reason: String) {
        Slot::fail(self, version, reason)
    }
    fn cancelled(&mut self, version: u64, reason: String) {
        Slot::cancelled(self, version, reason)
    }
    fn progress(&mut self, version: u64, progress: Progress) {
        Slot::set_progress(self, version, progress)
    }
    fn finish(&mut self, version: u64) -> bool {
        Slot::finish(self, version)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_late_reply_never_replaces_a_newer_result() {
        let mut s: Slot<&str> = Slot::new(Policy::Supersede);
        let a = s.request().expect("first runs");
        let b = s.request().expect("supersede starts at once");
        assert!(
            a.cancel.load(Ordering::Relaxed),
            "the old job is told to stop"
        );
        assert!(!b.cancel.load(Ordering::Relaxed));
        assert!(s.offer(b.version, "new"));
        s.finish(b.version);
        assert!(!s.offer(a.version, "old"), "older than the one shown");
        assert_eq!(s.result().map(|r| **r), Some("new"));
        assert_eq!(s.status(), Status::Current);
    }

    #[test]
    fn an_older_result_is_shown_while_the_latest_computes() {
        let mut s: Slot<u32> = Slot::new(Policy::Supersede);
        let a = s.request().expect("runs");
        let b = s.request().expect("runs");
        assert!(s.offer(a.version, 1), "newer than nothing");
        s.finish(a.version);
        assert!(matches!(s.status(), Status::Computing(_)), "b runs");
        assert!(s.offer(b.version, 2));
        assert!(
            matches!(s.status(), Status::Computing(_)),
            "b has not ended"
        );
        s.finish(b.version);
        assert_eq!(s.status(), Status::Current);
    }

    #[test]
    fn coalesced_requests_wait_and_are_sent_once() {
        let mut s: Slot<u32> = Slot::new(Policy::Coalesce);
        let a = s.request().expect("runs");
        assert!(s.request().is_none(), "waits for the running job");
        assert!(s.request().is_none());
        assert!(s.busy());
        assert!(s.offer(a.version, 1));
        assert!(s.finish(a.version), "the waiting request is due");
        let b = s.request().expect("sent now");
        assert_eq!(b.version, a.version + 1, "the waiting requests were merged");
        assert!(s.offer(b.version, 2));
        assert!(!s.finish(b.version));
        assert!(!s.busy());
        assert_eq!(s.status(), Status::Current);
    }

    #[test]
    fn a_failure_marks_only_its_slot_and_only_when_latest() {
        let mut s: Slot<u32> = Slot::new(Policy::Supersede);
        let mut other: Slot<u32> = Slot::new(Policy::Supersede);
        let o = other.request().expect("runs");
        let a = s.request().expect("runs");
        assert!(s.offer(a.version, 1));
        s.finish(a.version);
        let b = s.request().expect("runs");
        let c = s.request().expect("runs");
        s.fail(b.version, "superseded anyway");
        s.finish(b.version);
        assert!(matches!(s.status(), Status::Computing(_)), "c still runs");
        s.fail(c.version, "singular matrix");
        s.finish(c.version);
        assert_eq!(
            s.status(),
            Status::Stale(Stale::Failed("singular matrix".into()))
        );
        assert_eq!(
            s.result().map(|r| **r),
            Some(1),
            "the old result stays, marked"
        );
        assert!(
            !s.busy(),
            "a failure ends the job: no button stays on computing"
        );
        assert!(other.busy(), "the other slot is untouched");
        assert!(other.offer(o.version, 5));
        // A new request clears the mark until it answers.
        let d = s.request().expect("runs");
        assert!(matches!(s.status(), Status::Computing(_)));
        s.cancel();
        assert!(d.cancel.load(Ordering::Relaxed));
        s.cancelled(d.version, "by the user");
        s.finish(d.version);
        assert_eq!(
            s.status(),
            Status::Stale(Stale::Cancelled("by the user".into()))
        );
    }

    #[test]
    fn a_cancel_clears_the_progress_at_once() {
        let mut s: Slot<()> = Slot::new(Policy::Supersede);
        let a = s.request().expect("runs");
        let p = Progress {
            done: 64,
            total: 65,
            what: "step".into(),
        };
        s.set_progress(a.version, p.clone());
        assert_eq!(s.progress(), Some(&p));
        s.cancel();
        assert_eq!(s.progress(), None);
        // The job reports once more before it sees its flag: ignored.
        s.set_progress(a.version, p);
        assert_eq!(s.progress(), None);
    }

    #[test]
    fn progress_belongs_to_the_running_job() {
        let mut s: Slot<()> = Slot::new(Policy::Supersede);
        let a = s.request().expect("runs");
        let p = Progress {
            done: 3,
            total: 50,
            what: "iteration".into(),
        };
        s.set_progress(a.version, p.clone());
        assert_eq!(s.progress(), Some(&p));
        let b = s.request().expect("runs");
        s.set_progress(a.version, p.clone());
        assert_eq!(
            s.progress(),
            None,
            "the superseded job's progress is dropped"
        );
        s.set_progress(b.version, p.clone());
        assert_eq!(s.status(), Status::Computing(Some(p)));
    }
}
