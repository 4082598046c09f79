//! Knot-parallel work: chunks of consecutive knots shared by the threads of
//! a pool that the whole solve runs in, and a measured choice between the
//! pool and the solving thread alone.
//!
//! Each call of the per-knot function touches only its own knot, so the
//! results are bitwise the same whichever way a phase runs; the choice only
//! moves time.
//!
//! Between two phases a solve runs serially for a millisecond or more (the
//! backward and forward passes), long enough for an idle rayon worker to
//! go to sleep; waking it then delays the start of the next phase by a
//! large part of a linearisation of 96 knots (docs/design.md).
//! So while a solve runs in the pool, one worker stays on [`Standby`]: it
//! polls the pool for the phases' chunks, parks once it has found none for
//! [`SPIN_LIMIT`], is unparked by the next phase, and returns when the
//! solve ends; no thread spins between solves.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::Thread;
use std::time::{Duration, Instant};

use rayon::prelude::*;

use crate::settings::SettingsError;
use crate::status::SolverError;
use crate::workspace::KnotWork;

/// Phases run on the pool and on the calling thread alone in turn until
/// each has this many timings; then the faster runs, and the slower one is
/// timed again once every [`PROBE_PERIOD`] calls, in case the work grew.
const PROBES: u32 = 2;
/// Calls between two timings of the slower way, once both are known.
const PROBE_PERIOD: u32 = 32;
/// Chunks of knots per thread in a pooled phase: finer than one share per
/// thread, so that the chunks a late worker does not take are run by the
/// thread that is already busy, and the two threads end their last chunks
/// close together (docs/design.md has the measurement against 4).
const CHUNKS_PER_THREAD: usize = 16;
/// How long the worker on standby polls without finding a chunk before it
/// parks: longer than the serial passes between two linearisations of a
/// walk of a hundred knots, so that those find it awake.
const SPIN_LIMIT: Duration = Duration::from_millis(4);
/// Fruitless polls between two looks at the clock.
const POLLS_PER_CLOCK_READ: u32 = 64;

/// What keeps one worker of the pool polling for the phases' chunks while
/// a solve runs, and parks and wakes it.
#[derive(Default)]
struct Standby {
    /// Set when the solve has ended: the worker on standby returns.
    solve_over: AtomicBool,
    /// Pooled phases begun, so that a worker about to park sees one that
    /// began meanwhile.
    phases: AtomicU64,
    /// The worker on standby while it is parked (or about to park).
    parked: Mutex<Option<Thread>>,
}

impl Standby {
    /// Polls the pool for jobs and runs them until the solve ends, parking
    /// after [`SPIN_LIMIT`] without one. Runs as the second half of the
    /// `join` the solve is the first half of; the first steal from the
    /// solving thread's queue takes it (a stealer takes the oldest job), so
    /// it never runs nested inside a phase. The solving thread runs it
    /// itself only when no worker took it before the solve ended, and then
    /// it returns at once.
    fn serve(&self) {
        let mut idle_since = Instant::now();
        let mut idle_polls = 0u32;
        while !self.solve_over.load(Ordering::Acquire) {
            if rayon::yield_now() == Some(rayon::Yield::Executed) {
                idle_since = Instant::now();
                idle_polls = 0;
                continue;
            }
            idle_polls = idle_polls.wrapping_add(1);
            if idle_polls.is_multiple_of(POLLS_PER_CLOCK_READ) && idle_since.elapsed() > SPIN_LIMIT
            {
                self.park();
                idle_since = Instant::now();
            }
            // Leave the core to any other thread that is ready to run.
            std::thread::yield_now();
        }
    }

    /// Parks the calling worker until [`Standby::wake`] (or a spurious
    /// wake-up): it leaves its handle, then looks again whether a phase
    /// began or the solve ended, so no wake-up is lost.
    fn park(&self) {
        let phases = self.phases.load(Ordering::Acquire);
        *self.lock_parked() = Some(std::thread::current());
        let news = self.phases.load(Ordering::Acquire) != phases
            || self.solve_over.load(Ordering::Acquire);
        if !news {
            std::thread::park();
        }
        self.lock_parked().take();
    }

    /// Unparks the worker on standby if it is parked.
    fn wake(&self) {
        if let Some(worker) = self.lock_parked().take() {
            worker.unpark();
        }
    }

    /// Called at the start of a pooled phase.
    fn phase_begins(&self) {
        self.phases.fetch_add(1, Ordering::Release);
        self.wake();
    }

    fn lock_parked(&self) -> std::sync::MutexGuard<'_, Option<Thread>> {
        self.parked.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Ends the standby when dropped: when the solve returns, and when it
/// unwinds (`join` waits for the standby before passing a panic on).
struct SolveOver<'a>(&'a Standby);

impl Drop for SolveOver<'_> {
    fn drop(&mut self) {
        self.0.solve_over.store(true, Ordering::Release);
        self.0.wake();
    }
}

/// The pool a solve runs in, with its worker on standby.
pub(crate) struct SolvePool {
    pool: Arc<rayon::ThreadPool>,
    standby: Arc<Standby>,
}

impl SolvePool {
    /// Runs `solve` on a worker of the pool while another stands by for
    /// the phases' chunks. Returns its result and the wall-clock cost of
    /// entering and leaving: from the request to the solve's start, plus
    /// from its end to the return (the worker on standby's included).
    pub fn run<R: Send>(&self, solve: impl FnOnce() -> R + Send) -> (R, f64) {
        let asked = Instant::now();
        let (result, entered_s, left) = self.pool.install(|| {
            let entered_s = asked.elapsed().as_secs_f64();
            self.standby.solve_over.store(false, Ordering::Release);
            let ((result, left), ()) = rayon::join(
                || {
                    let _over = SolveOver(&self.standby);
                    let result = solve();
                    (result, Instant::now())
                },
                || self.standby.serve(),
            );
            (result, entered_s, left)
        });
        (result, entered_s + left.elapsed().as_secs_f64())
    }
}

/// A knot-parallel phase of an iteration; each keeps its own timings.
#[derive(Clone, Copy)]
pub(crate) enum Phase {
    /// Transitions, costs and constraints of the current iterate.
    Evaluate = 0,
    /// Derivatives of every knot.
    Linearize = 1,
}

/// Timings of one phase, on the pool and alone.
#[derive(Clone, Copy)]
struct Timings {
    /// Smallest time seen per call.
    fastest_pooled_s: f64,
    fastest_alone_s: f64,
    pooled_probes: u32,
    alone_probes: u32,
    calls: u32,
    /// Run the next call on the pool whatever the timings say (set for a
    /// periodic re-probe of a phase that runs alone).
    force_probe: bool,
    /// Calls in the solve under way, and in the one before.
    calls_this_solve: u32,
    calls_last_solve: u32,
}

impl Timings {
    const NONE: Self = Self {
        fastest_pooled_s: f64::INFINITY,
        fastest_alone_s: f64::INFINITY,
        pooled_probes: 0,
        alone_probes: 0,
        calls: 0,
        force_probe: false,
        calls_this_solve: 0,
        calls_last_solve: 0,
    };

    /// Whether both ways still need timing.
    fn probing(&self) -> bool {
        self.pooled_probes < PROBES || self.alone_probes < PROBES
    }

    /// What the pool saved this phase over the last solve, at the fastest
    /// timings of each way (0 where it is the slower).
    fn saving_per_solve(&self) -> f64 {
        let per_call = self.fastest_alone_s - self.fastest_pooled_s;
        if per_call.is_finite() && per_call > 0.0 {
            per_call * f64::from(self.calls_last_solve)
        } else {
            0.0
        }
    }

    /// Whether the next call should use the pool.
    fn use_pool(&self) -> bool {
        if self.force_probe {
            return true;
        }
        if self.probing() {
            // Alternate while probing, the pool first.
            return self.pooled_probes <= self.alone_probes;
        }
        let pool_faster = self.fastest_pooled_s <= self.fastest_alone_s;
        let probe = self.calls.is_multiple_of(PROBE_PERIOD);
        pool_faster != probe
    }

    fn record(&mut self, pooled: bool, seconds: f64) {
        self.calls = self.calls.wrapping_add(1);
        if pooled {
            self.force_probe = false;
            self.pooled_probes = self.pooled_probes.saturating_add(1);
            self.fastest_pooled_s = self.fastest_pooled_s.min(seconds);
        } else {
            self.alone_probes = self.alone_probes.saturating_add(1);
            self.fastest_alone_s = self.fastest_alone_s.min(seconds);
        }
    }
}

/// The threads of the knot-parallel phases and, per phase, the running
/// choice between them and the calling thread alone.
pub(crate) struct KnotParallelism {
    /// `threads` workers; a solve runs on one of them (see
    /// [`KnotParallelism::install_pool`]), which takes part in every phase.
    pool: Option<Arc<rayon::ThreadPool>>,
    standby: Arc<Standby>,
    timings: [Timings; 2],
    /// Solves started with a pool, for the periodic re-probe.
    solves: u32,
    /// Fastest wall-clock cost seen of entering and leaving the pool for a
    /// solve (the worker's wake-up and then the caller's), seconds.
    entry_cost_s: f64,
}

impl KnotParallelism {
    /// A pool of `threads` workers (none for `threads ≤ 1`).
    pub fn new(threads: usize) -> Result<Self, SolverError> {
        let pool = if threads <= 1 {
            None
        } else {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .map_err(|_| {
                    SolverError::InvalidSettings(SettingsError {
                        field: "threads",
                        value: threads as f64,
                        requirement: "a number of threads the system can start",
                    })
                })?;
            // Start every worker now: a worker allocates its queues when it
            // starts and its epoch record when it first looks for work,
            // which must not fall in a solve.
            pool.broadcast(|_| ());
            Some(Arc::new(pool))
        };
        Ok(Self {
            pool,
            standby: Arc::default(),
            timings: [Timings::NONE; 2],
            solves: 0,
            entry_cost_s: f64::INFINITY,
        })
    }

    /// The pool the next solve runs in, if any: `pool.run(solve)`, with the
    /// cost of entering it reported by [`KnotParallelism::record_entry`].
    ///
    /// Inside the pool the phases split their knots with `join`, whose jobs
    /// live on the stack: no allocation per phase, where a scope's spawned
    /// jobs are boxed. A worker that wakes late only takes the chunks that
    /// are left, so a phase is never much slower than the solving thread
    /// alone. Entering the pool costs two wake-ups (a worker's, then the
    /// caller's; the worker on standby wakes meanwhile) and queues one job
    /// in rayon's injector, which allocates a block every 63 jobs, none per
    /// iteration. So a solve enters the pool while its phases are being
    /// timed, and after that only when what the pool saved them over the
    /// last solve exceeds the cost of entering; otherwise it runs on the
    /// caller's thread. One solve in [`PROBE_PERIOD`] still enters and
    /// times each phase on the pool once, in case the work grew.
    pub fn install_pool(&mut self) -> Option<SolvePool> {
        let pool = self.pool.as_ref()?;
        let solve_pool = || SolvePool {
            pool: Arc::clone(pool),
            standby: Arc::clone(&self.standby),
        };
        self.solves = self.solves.wrapping_add(1);
        for t in &mut self.timings {
            t.calls_last_solve = std::mem::take(&mut t.calls_this_solve);
        }
        let probing = self.timings.iter().any(Timings::probing);
        let saving: f64 = self.timings.iter().map(Timings::saving_per_solve).sum();
        if probing || saving > self.entry_cost_s {
            return Some(solve_pool());
        }
        if self.solves.is_multiple_of(PROBE_PERIOD) {
            for t in &mut self.timings {
                t.force_probe = true;
            }
            return Some(solve_pool());
        }
        None
    }

    /// Records what entering and leaving the pool took for one solve:
    /// from the caller's request to the solve's start on a worker, plus
    /// from its end to the caller's return.
    pub fn record_entry(&mut self, seconds: f64) {
        self.entry_cost_s = self.entry_cost_s.min(seconds);
    }

    /// Runs `f(knot, work)` for every knot, on the pool or alone as measured
    /// so far for `phase`, and times the call.
    pub fn for_each_knot<D: Send, F>(&mut self, phase: Phase, knots: &mut [KnotWork<D>], f: F)
    where
        F: Fn(usize, &mut KnotWork<D>) + Sync + Send,
    {
        self.for_each_chunk(phase, knots, |_, first, chunk| {
            for (i, kw) in chunk.iter_mut().enumerate() {
                f(first + i, kw);
            }
        });
    }

    /// [`KnotParallelism::for_each_knot`] with one scratch per thread
    /// (`scratch.len() ≥ threads`): a chunk of knots takes the scratch of
    /// the thread that runs it. `f` must not let the scratch's contents
    /// reach its results (every knot overwrites what it reads), so results
    /// do not depend on which thread ran a knot.
    pub fn for_each_knot_with<D: Send, S: Send, F>(
        &mut self,
        phase: Phase,
        knots: &mut [KnotWork<D>],
        scratch: &[Mutex<S>],
        f: F,
    ) where
        F: Fn(usize, &mut KnotWork<D>, &mut S) + Sync + Send,
    {
        self.for_each_chunk(phase, knots, |slot, first, chunk| {
            // Only this thread takes this lock: it never waits.
            let mut s = scratch[slot].lock().unwrap_or_else(PoisonError::into_inner);
            for (i, kw) in chunk.iter_mut().enumerate() {
                f(first + i, kw, &mut s);
            }
        });
    }

    /// Runs `f(slot, first, chunk)` over consecutive chunks of `knots`, on
    /// the pool (when the caller is one of its workers and the pool has
    /// been the faster for `phase`) or alone, and times the call (only
    /// inside the pool, where both ways are open). `slot` is
    /// the running thread's index in the pool, 0 alone: no two chunks that
    /// run at the same time share one (an index of whatever pool the
    /// caller itself runs in would not do: it can exceed the solver's
    /// thread count).
    fn for_each_chunk<D: Send, F>(&mut self, phase: Phase, knots: &mut [KnotWork<D>], f: F)
    where
        F: Fn(usize, usize, &mut [KnotWork<D>]) + Sync + Send,
    {
        let timings = &mut self.timings[phase as usize];
        timings.calls_this_solve = timings.calls_this_solve.saturating_add(1);
        let Some(pool) = self
            .pool
            .as_deref()
            .filter(|p| p.current_thread_index().is_some())
        else {
            f(0, 0, knots);
            return;
        };
        let timings = &mut self.timings[phase as usize];
        let pooled = timings.use_pool();
        let start = Instant::now();
        if pooled {
            self.standby.phase_begins();
            let chunk = knots
                .len()
                .div_ceil(pool.current_num_threads() * CHUNKS_PER_THREAD)
                .max(1);
            knots
                .par_chunks_mut(chunk)
                .enumerate()
                .for_each(|(c, part)| {
                    let slot = pool
                        .current_thread_index()
                        .expect("the pool's own workers run its chunks");
                    f(slot, c * chunk, part);
                });
        } else {
            f(0, 0, knots);
        }
        timings.record(pooled, start.elapsed().as_secs_f64());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn probes_both_ways_then_runs_the_faster_and_reprobes_the_slower() {
        let mut t = Timings::NONE;
        // Probing alternates, the pool first.
        let mut seen = Vec::new();
        while t.pooled_probes < PROBES || t.alone_probes < PROBES {
            let pooled = t.use_pool();
            seen.push(pooled);
            t.record(pooled, if pooled { 2e-3 } else { 1e-3 });
        }
        assert_eq!(seen, [true, false, true, false]);
        // Alone was faster: it runs, except for one pooled probe per period.
        let pooled_calls = (0..PROBE_PERIOD * 3)
            .filter(|_| {
                let pooled = t.use_pool();
                t.record(pooled, if pooled { 2e-3 } else { 1e-3 });
                pooled
            })
            .count();
        assert_eq!(pooled_calls, 3);
        // The pool becomes faster: the choice follows.
        let mut t2 = t;
        t2.fastest_pooled_s = 0.5e-3;
        t2.calls = 1;
        assert!(t2.use_pool());
    }

    #[test]
    fn solves_enter_the_pool_only_while_it_pays() {
        let mut p = KnotParallelism::new(2).unwrap();
        // Untimed phases: the solve enters the pool.
        assert!(p.install_pool().is_some());
        p.record_entry(1e-3);
        // Both phases timed faster alone: solves stay on the caller's
        // thread, except one in PROBE_PERIOD, which times each phase on
        // the pool once.
        for t in &mut p.timings {
            while t.probing() {
                let pooled = t.use_pool();
                t.record(pooled, if pooled { 2e-3 } else { 1e-3 });
            }
        }
        let mut entered = 0;
        for _ in 0..2 * PROBE_PERIOD {
            if p.install_pool().is_some() {
                entered += 1;
                for t in &mut p.timings {
                    assert!(t.force_probe && t.use_pool());
                    t.record(true, 2e-3);
                    assert!(!t.use_pool());
                }
            }
        }
        assert_eq!(entered, 2);
        // The pool saves 0.5 ms a call: worth entering (1 ms) for a solve
        // of three calls, not for one.
        p.timings[1].fastest_pooled_s = 0.5e-3;
        p.timings[1].calls_this_solve = 3;
        assert!(p.install_pool().is_some());
        p.timings[1].calls_this_solve = 1;
        let periodic = (p.solves + 1).is_multiple_of(PROBE_PERIOD);
        assert_eq!(p.install_pool().is_some(), periodic);
        // No pool with one thread.
        assert!(KnotParallelism::new(1).unwrap().install_pool().is_none());
    }

    #[test]
    fn the_worker_on_standby_parks_when_idle_and_a_phase_wakes_it() {
        let mut p = KnotParallelism::new(2).unwrap();
        let pool = p.install_pool().expect("untimed phases enter the pool");
        let standby = &pool.standby;
        let patience = Duration::from_secs(20);
        let ((), _) = pool.run(|| {
            let since = Instant::now();
            while standby.lock_parked().is_none() {
                assert!(since.elapsed() < patience, "the worker never parked");
                std::thread::sleep(SPIN_LIMIT / 4);
            }
            // Parked, the worker is no sleeper rayon knows of: only the
            // phase's wake-up lets it take the half of this `join` that
            // the solving thread waits for.
            standby.phase_begins();
            let taken = AtomicBool::new(false);
            rayon::join(
                || {
                    let since = Instant::now();
                    while !taken.load(Ordering::Acquire) {
                        assert!(since.elapsed() < patience, "no worker took the job");
                        std::hint::spin_loop();
                    }
                },
                || taken.store(true, Ordering::Release),
            );
        });
        // The solve ended: the worker returned and stays parked no more.
        assert!(standby.solve_over.load(Ordering::Acquire));
        assert!(standby.lock_parked().is_none());
    }

    #[test]
    fn a_panicking_solve_ends_the_standby_and_the_pool_serves_the_next() {
        let mut p = KnotParallelism::new(2).unwrap();
        let pool = p.install_pool().expect("untimed phases enter the pool");
        let failed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            pool.run(|| -> u32 { panic!("the solve failed") })
        }));
        assert!(failed.is_err());
        let (answer, _) = pool.run(|| 7);
        assert_eq!(answer, 7);
    }
}
