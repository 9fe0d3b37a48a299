//! Connections spread evenly over the event loops that accept from one listening socket.
//!
//! Every loop waits on the same socket, and the first to wake takes every connection queued:
//! under `bench server`'s loads a burst of 64 connections went 62 to 2, or 1 to 63, to one of
//! two loops, which then served the whole load while the other idled. As the next load fell on
//! the other loop, each thread's malloc arena grew to hold a whole load, and the resident size
//! crept up load after load (17.6% over four minutes of loads; 2.9% with the connections
//! spread).
//!
//! Here a loop takes a connection only while it holds at most [`SLACK`] more than the loop
//! holding fewest; the others take theirs meanwhile. A loop that is over its share waits for a
//! turn: woken when the fewest held rises (the least loaded loop took one) or a connection
//! closes, and checking again every [`RECHECK`] in any case, so a turn missed between the check
//! and the wait costs that much.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use tokio::sync::Notify;

/// How many connections more than the least-loaded loop a loop may hold and still accept.
const SLACK: usize = 1;

/// The longest a loop over its share waits before it looks again.
const RECHECK: Duration = Duration::from_millis(5);

/// The open connections of each loop accepting from one socket.
#[derive(Debug)]
pub(crate) struct Spread {
    open: Box<[AtomicUsize]>,
    turn: Notify,
}

/// One open connection of a loop, counted for as long as this lives.
#[derive(Debug)]
pub(crate) struct Held {
    spread: Arc<Spread>,
    ring: usize,
}

impl Spread {
    /// Counts for `loops` event loops, numbered from 0.
    pub(crate) fn new(loops: usize) -> Arc<Self> {
        Arc::new(Self { open: (0..loops.max(1)).map(|_| AtomicUsize::new(0)).collect(), turn: Notify::new() })
    }

    /// The fewest connections any loop holds.
    fn least(&self) -> usize {
        self.open.iter().map(|c| c.load(Ordering::Relaxed)).min().unwrap_or(0)
    }

    /// Whether loop `ring` is within its share.
    fn may_accept(&self, ring: usize) -> bool {
        self.open.get(ring).is_none_or(|c| c.load(Ordering::Relaxed) <= self.least() + SLACK)
    }

    /// Returns once loop `ring` may accept a connection.
    pub(crate) async fn turn(&self, ring: usize) {
        loop {
            let notified = self.turn.notified();
            let mut notified = std::pin::pin!(notified);
            // Registered before the check, so that a turn given after it is not missed.
            notified.as_mut().enable();
            if self.may_accept(ring) {
                return;
            }
            let _ = tokio::time::timeout(RECHECK, notified).await;
        }
    }

    /// Counts a connection loop `ring` accepted, until the [`Held`] is dropped.
    pub(crate) fn hold(self: &Arc<Self>, ring: usize) -> Held {
        let least = self.least();
        if let Some(c) = self.open.get(ring) {
            c.fetch_add(1, Ordering::Relaxed);
        }
        if self.least() > least {
            // The least loaded loop took one: the loops waiting over the old least may be within
            // their share now.
            self.turn.notify_waiters();
        }
        Held { spread: self.clone(), ring }
    }
}

impl Drop for Held {
    fn drop(&mut self) {
        if let Some(c) = self.spread.open.get(self.ring) {
            c.fetch_sub(1, Ordering::Relaxed);
        }
        self.spread.turn.notify_waiters();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_loop_accepts_while_within_one_of_the_least() {
        let spread = Spread::new(2);
        let a = spread.hold(0);
        assert!(spread.may_accept(0) && spread.may_accept(1));
        let b = spread.hold(0);
        assert!(!spread.may_accept(0), "two against none");
        assert!(spread.may_accept(1));
        let c = spread.hold(1);
        assert!(spread.may_accept(0), "two against one");
        drop((a, b, c));
        assert!(spread.may_accept(0) && spread.may_accept(1));
    }

    /// A waker that records being woken.
    struct Woken(std::sync::atomic::AtomicBool);

    impl std::task::Wake for Woken {
        fn wake(self: Arc<Self>) {
            self.0.store(true, Ordering::Relaxed);
        }
    }

    #[tokio::test(flavor = "current_thread")]
    async fn a_waiting_loop_is_woken_when_the_least_loaded_takes_one() {
        let spread = Spread::new(2);
        let _over = [spread.hold(1), spread.hold(1)];
        let woken = Arc::new(Woken(std::sync::atomic::AtomicBool::new(false)));
        let waker = std::task::Waker::from(woken.clone());
        let mut cx = std::task::Context::from_waker(&waker);
        let mut turn = std::pin::pin!(spread.turn(1));
        assert!(turn.as_mut().poll(&mut cx).is_pending(), "two against none");
        let _under = spread.hold(0);
        assert!(woken.0.load(Ordering::Relaxed), "not woken when the least loaded loop took one");
        assert!(turn.as_mut().poll(&mut cx).is_ready(), "two against one");
    }

    #[tokio::test(flavor = "current_thread")]
    async fn a_loop_over_its_share_waits_for_a_close() {
        let spread = Spread::new(2);
        let held = [spread.hold(0), spread.hold(0)];
        let waiting = tokio::spawn({
            let spread = spread.clone();
            async move { spread.turn(0).await }
        });
        tokio::time::sleep(RECHECK * 4).await;
        assert!(!waiting.is_finished(), "took a turn while two over the other loop");
        drop(held);
        tokio::time::timeout(Duration::from_secs(5), waiting).await.expect("a turn once the connections closed").expect("the task");
    }
}
