//! The `/diagnostics` level over a recent window: WARN while the last few
//! seconds saw too many tick overruns or any lost data, OK again once they
//! pass. The cumulative counters are reported unchanged beside it.
//!
//! The I/O thread keeps a snapshot of the cumulative counters per
//! diagnostics message (1 Hz) in a fixed ring; the window is the difference
//! between the newest and the one [`WINDOW`] earlier. The physics thread
//! only increments its atomic counters, as before.

use std::time::{Duration, Instant};

/// How far back the level looks.
pub const WINDOW: Duration = Duration::from_secs(5);
/// WARN when more than this fraction of the ticks in the window overran
/// (finished more than a tick period late): 50 of 5000 at 1 kHz. An
/// isolated scheduling hiccup costs a few overruns and stays OK; a machine
/// that cannot keep real time warns.
pub const OVERRUN_LIMIT_FRACTION: f64 = 0.01;
/// WARN when more than this many items were dropped in the window: any
/// dropped sample is a hole in the published or recorded data.
pub const DROP_LIMIT: u64 = 0;

/// Cumulative counts at one instant.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Totals {
    pub ticks: u64,
    pub overruns: u64,
    /// Samples not published, vibration samples not batched and items the
    /// recorder could not take, summed.
    pub dropped: u64,
}

/// What happened in the window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Recent {
    /// Length actually covered (shorter right after the start).
    pub span_secs: f64,
    pub ticks: u64,
    pub overruns: u64,
    pub dropped: u64,
}

impl Recent {
    /// Overruns above this count warn.
    pub fn overrun_limit(&self) -> u64 {
        (OVERRUN_LIMIT_FRACTION * self.ticks as f64).floor() as u64
    }

    /// Why the level is WARN, or `None` when the window is within limits.
    pub fn degraded(&self) -> Option<String> {
        let mut why = Vec::new();
        if self.overruns > self.overrun_limit() {
            why.push(format!(
                "{} of {} ticks overran in the last {:.0} s (limit {})",
                self.overruns,
                self.ticks,
                self.span_secs,
                self.overrun_limit()
            ));
        }
        if self.dropped > DROP_LIMIT {
            why.push(format!(
                "data dropped in the last {:.0} s: {} (limit {DROP_LIMIT})",
                self.span_secs, self.dropped
            ));
        }
        (!why.is_empty()).then(|| why.join("; "))
    }
}

/// Snapshots of the cumulative totals, oldest first, in a fixed ring (no
/// allocation after construction).
#[derive(Debug)]
pub struct RecentWindow {
    ring: [(Instant, Totals); Self::CAPACITY],
    /// Index of the oldest snapshot and number held.
    head: usize,
    len: usize,
}

impl RecentWindow {
    /// Room for the window at one snapshot a second, with margin for
    /// snapshots taken closer together (e.g. the final one).
    const CAPACITY: usize = 16;

    /// Starts with the totals at `now` (normally all zero).
    pub fn new(now: Instant, totals: Totals) -> Self {
        RecentWindow {
            ring: [(now, totals); Self::CAPACITY],
            head: 0,
            len: 1,
        }
    }

    fn at(&self, i: usize) -> (Instant, Totals) {
        self.ring[(self.head + i) % Self::CAPACITY]
    }

    /// Adds the totals at `now` and returns the window ending there.
    pub fn update(&mut self, now: Instant, totals: Totals) -> Recent {
        if self.len == Self::CAPACITY {
            self.head = (self.head + 1) % Self::CAPACITY;
            self.len -= 1;
        }
        self.ring[(self.head + self.len) % Self::CAPACITY] = (now, totals);
        self.len += 1;
        // Keep as base the newest snapshot at least WINDOW old.
        while self.len > 2 && now.saturating_duration_since(self.at(1).0) >= WINDOW {
            self.head = (self.head + 1) % Self::CAPACITY;
            self.len -= 1;
        }
        let (t0, base) = self.at(0);
        Recent {
            span_secs: now.saturating_duration_since(t0).as_secs_f64(),
            ticks: totals.ticks.saturating_sub(base.ticks),
            overruns: totals.overruns.saturating_sub(base.overruns),
            dropped: totals.dropped.saturating_sub(base.dropped),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn totals(ticks: u64, overruns: u64, dropped: u64) -> Totals {
        Totals {
            ticks,
            overruns,
            dropped,
        }
    }

    #[test]
    fn a_burst_of_overruns_warns_for_the_window_then_clears() {
        let t0 = Instant::now();
        let s = |k: u64| t0 + Duration::from_millis(1001 * k);
        let mut w = RecentWindow::new(t0, Totals::default());
        // 1 kHz, a few isolated overruns a second: OK.
        let mut overruns = 0;
        for k in 1..=6 {
            overruns += 3;
            let r = w.update(s(k), totals(1000 * k, overruns, 0));
            assert_eq!(r.degraded(), None, "second {k}: {r:?}");
        }
        // A 200 ms stall: 200 overruns at once.
        overruns += 200;
        let r = w.update(s(7), totals(7000, overruns, 0));
        assert_eq!(r.overruns, 212, "{r:?}");
        assert_eq!(r.ticks, 5000);
        assert_eq!(r.overrun_limit(), 50);
        assert!((r.span_secs - 5.005).abs() < 1e-9, "{r:?}");
        assert!(r.degraded().unwrap().contains("212 of 5000 ticks overran"));
        // Still inside the window for the next four seconds, then clear.
        for k in 8..=11 {
            let r = w.update(s(k), totals(1000 * k, overruns, 0));
            assert!(r.degraded().is_some(), "second {k}: {r:?}");
        }
        let r = w.update(s(12), totals(12_000, overruns, 0));
        assert_eq!(r.overruns, 0);
        assert_eq!(r.degraded(), None, "{r:?}");
    }

    #[test]
    fn any_drop_warns_until_it_leaves_the_window() {
        let t0 = Instant::now();
        let s = |k: u64| t0 + Duration::from_secs(k);
        let mut w = RecentWindow::new(t0, Totals::default());
        assert_eq!(w.update(s(1), totals(1000, 0, 0)).degraded(), None);
        let r = w.update(s(2), totals(2000, 0, 1));
        assert_eq!(
            r.degraded().as_deref(),
            Some("data dropped in the last 2 s: 1 (limit 0)")
        );
        for k in 3..=6 {
            assert!(w.update(s(k), totals(1000 * k, 0, 1)).degraded().is_some(), "{k}");
        }
        assert_eq!(w.update(s(7), totals(7000, 0, 1)).degraded(), None);
    }

    #[test]
    fn paused_with_no_ticks_is_ok_and_a_slow_machine_warns() {
        let t0 = Instant::now();
        let mut w = RecentWindow::new(t0, Totals::default());
        let r = w.update(t0 + Duration::from_secs(1), Totals::default());
        assert_eq!((r.overrun_limit(), r.degraded()), (0, None));
        // Every tick late (asked for more than the machine can do).
        let r = w.update(t0 + Duration::from_secs(2), totals(900, 900, 0));
        assert!(r.degraded().is_some());
    }

    #[test]
    fn many_snapshots_close_together_stay_within_the_ring() {
        let t0 = Instant::now();
        let mut w = RecentWindow::new(t0, Totals::default());
        for k in 1..=100u64 {
            let r = w.update(t0 + Duration::from_millis(10 * k), totals(10 * k, 0, 0));
            // The ring is full before WINDOW passes: the base moves up, the span shrinks, no panic.
            assert!(r.span_secs <= 1.0, "{r:?}");
        }
    }
}
