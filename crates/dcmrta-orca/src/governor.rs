//! Which way to run the next step, a thread pool ([`Simulator::step_in`]) or the calling
//! thread ([`Simulator::step`]), from how long recent steps took each way.
//!
//! On an idle machine the pool is faster; when other programs keep the cores busy, a pool
//! thread that the operating system deschedules in the middle of a step holds the whole step
//! up, and the pool becomes slower than one thread. The two ways give bit-identical results,
//! so the choice changes only the speed. The governor runs its current way and, in the last
//! [`PROBES`] steps of every window, the other one; at the end of the window it switches when
//! the other way's steps were clearly faster (by [`MARGIN`]) than the current way's steps just
//! before them. Only neighbouring steps are compared, because the work of a step drifts over
//! a run (a crowd that spreads out has fewer neighbours): against the mean of a whole window,
//! the last few steps of a run that gets lighter would always look faster. The first probe
//! step is not counted: it pays for the change of way (pool threads that fell asleep, caches
//! that the other way left cold). A window is [`WINDOW`] steps after a switch and doubles each
//! time the current way is confirmed, up to [`MAX_WINDOW`], so a steady run spends few steps
//! on the slower way.
//!
//! The governor does not read the clock (this crate never does): the caller times each step
//! and reports it with [`Governor::record`].
//!
//! [`Simulator::step_in`]: crate::Simulator::step_in
//! [`Simulator::step`]: crate::Simulator::step

/// Steps per decision after a switch (and at the start).
pub const WINDOW: u32 = 128;
/// The longest window.
pub const MAX_WINDOW: u32 = 1024;
/// Steps of every window run the other way; all but the first are compared with as many steps
/// of the current way just before them.
pub const PROBES: u32 = 8;
/// The other way must take less than this fraction of the current way's time.
pub const MARGIN: f64 = 0.9;

/// A way of running a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Way {
    /// [`Simulator::step_in`](crate::Simulator::step_in) on the pool.
    Pool,
    /// [`Simulator::step`](crate::Simulator::step) on the calling thread.
    Caller,
}

impl Way {
    fn other(self) -> Way {
        match self {
            Way::Pool => Way::Caller,
            Way::Caller => Way::Pool,
        }
    }
}

/// The choice between the pool and the calling thread; see the module docs.
#[derive(Clone, Debug)]
pub struct Governor {
    current: Way,
    /// Steps of the current window.
    window: u32,
    /// Step of the window, `0..window`.
    at: u32,
    /// Seconds of the compared steps of the window: the current way's, then the other's.
    sums: [f64; 2],
    /// Steps run each way over the whole run: the pool's, then the calling thread's.
    counts: [u64; 2],
    switches: u64,
}

impl Default for Governor {
    fn default() -> Self {
        Governor::new()
    }
}

impl Governor {
    /// A governor that starts on the pool.
    pub fn new() -> Self {
        Governor::starting_on(Way::Pool)
    }

    /// A governor that starts on `way`: the pool where it is expected to win (a crowd whose
    /// steps are all ORCA), the calling thread where the pool's share of a step is small.
    pub fn starting_on(way: Way) -> Self {
        Governor {
            current: way,
            window: WINDOW,
            at: 0,
            sums: [0.0; 2],
            counts: [0; 2],
            switches: 0,
        }
    }

    /// The way to run the next step.
    pub fn next(&self) -> Way {
        if self.at >= self.window - PROBES { self.current.other() } else { self.current }
    }

    /// Records that the step [`next`](Self::next) chose took `seconds`.
    pub fn record(&mut self, seconds: f64) {
        let way = self.next();
        self.counts[usize::from(way == Way::Caller)] += 1;
        // The window ends with `PROBES - 1` compared steps of the current way, one warm-up step
        // of the other way, then `PROBES - 1` compared steps of the other way.
        let probes_from = self.window - PROBES;
        if (probes_from + 1 - PROBES..probes_from).contains(&self.at) {
            self.sums[0] += seconds;
        } else if self.at > probes_from {
            self.sums[1] += seconds;
        }
        self.at += 1;
        if self.at == self.window {
            if self.sums[1] < MARGIN * self.sums[0] {
                self.current = self.current.other();
                self.switches += 1;
                self.window = WINDOW;
            } else {
                self.window = (2 * self.window).min(MAX_WINDOW);
            }
            self.at = 0;
            self.sums = [0.0; 2];
        }
    }

    /// Steps run on the pool so far.
    pub fn pool_steps(&self) -> u64 {
        self.counts[0]
    }

    /// Steps run on the calling thread so far.
    pub fn caller_steps(&self) -> u64 {
        self.counts[1]
    }

    /// Times the governor changed its way.
    pub fn switches(&self) -> u64 {
        self.switches
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Feeds `windows` whole windows in which a pool step takes `pool` seconds and a caller
    /// step `caller` seconds.
    fn run(g: &mut Governor, windows: u32, pool: f64, caller: f64) {
        for _ in 0..windows {
            for _ in 0..g.window {
                let t = if g.next() == Way::Pool { pool } else { caller };
                g.record(t);
            }
        }
    }

    #[test]
    fn stays_on_the_pool_while_it_is_faster_and_probes_the_caller_less_and_less() {
        let mut g = Governor::new();
        run(&mut g, 6, 1.0, 1.7);
        assert_eq!(g.next(), Way::Pool);
        assert_eq!(g.switches(), 0);
        assert_eq!(g.caller_steps(), u64::from(6 * PROBES));
        let steps = 128 + 256 + 512 + 3 * 1024;
        assert_eq!(g.pool_steps() + g.caller_steps(), steps);
    }

    #[test]
    fn leaves_a_slower_pool_after_one_window_and_comes_back_when_it_recovers() {
        let mut g = Governor::new();
        run(&mut g, 1, 1.3, 1.0);
        assert_eq!((g.next(), g.switches()), (Way::Caller, 1));
        run(&mut g, 5, 1.3, 1.0);
        assert_eq!((g.next(), g.switches()), (Way::Caller, 1), "stays while the pool is slower");
        run(&mut g, 1, 0.6, 1.0);
        assert_eq!((g.next(), g.switches()), (Way::Pool, 2));
        assert_eq!(g.window, WINDOW, "a switch starts short windows again");
    }

    #[test]
    fn one_that_starts_on_the_caller_moves_to_a_pool_that_is_clearly_faster() {
        let mut g = Governor::starting_on(Way::Caller);
        run(&mut g, 2, 0.95, 1.0);
        assert_eq!((g.next(), g.switches()), (Way::Caller, 0), "5% is within the margin");
        assert_eq!(g.pool_steps(), u64::from(2 * PROBES));
        run(&mut g, 1, 0.7, 1.0);
        assert_eq!((g.next(), g.switches()), (Way::Pool, 1));
    }

    #[test]
    fn a_run_that_gets_lighter_does_not_make_the_slower_way_look_faster() {
        // Every step 0.1% lighter than the one before; the calling thread always 15% slower
        // than the pool. Against a whole window's mean the last steps of a 512-step window
        // would look 12% faster and switch.
        let mut g = Governor::new();
        for step in 0..3000 {
            let pool = 0.999f64.powi(step);
            g.record(if g.next() == Way::Pool { pool } else { 1.15 * pool });
        }
        assert_eq!((g.next(), g.switches()), (Way::Pool, 0));
    }

    #[test]
    fn the_first_step_after_a_change_of_way_is_not_held_against_it() {
        // On the calling thread after a slow start; then the pool is faster again, but the
        // first pool step of every probe pays for waking its threads.
        let mut g = Governor::new();
        run(&mut g, 1, 1.3, 1.0);
        assert_eq!(g.next(), Way::Caller);
        for _ in 0..g.window {
            let t = match g.next() {
                Way::Caller => 1.0,
                Way::Pool if g.at == g.window - PROBES => 3.0,
                Way::Pool => 0.6,
            };
            g.record(t);
        }
        assert_eq!((g.next(), g.switches()), (Way::Pool, 2));
    }

    #[test]
    fn a_difference_inside_the_margin_does_not_switch() {
        let mut g = Governor::new();
        run(&mut g, 20, 1.0, 0.95);
        assert_eq!((g.next(), g.switches()), (Way::Pool, 0));
    }
}
