//! Knot-parallel work: one contiguous share of knots per thread, and a
//! measured choice between the pool and the calling thread alone.
//!
//! Each call of the per-knot function touches only its own knot, so the
//! results are bitwise the same whichever way a phase runs; the choice only
//! moves time.

use std::time::Instant;

use crate::settings::SettingsError;
use crate::status::SolverError;
use crate::workspace::KnotWork;

/// Phases run on the pool and on the calling thread alone in turn until
/// each has this many timings; then the faster runs, and the slower one is
/// timed again once every [`PROBE_PERIOD`] calls, in case the work grew.
const PROBES: u32 = 2;
/// Calls between two timings of the slower way, once both are known.
const PROBE_PERIOD: u32 = 32;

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
}

impl Timings {
    const NONE: Self = Self {
        fastest_pooled_s: f64::INFINITY,
        fastest_alone_s: f64::INFINITY,
        pooled_probes: 0,
        alone_probes: 0,
        calls: 0,
    };

    /// Whether the next call should use the pool.
    fn use_pool(&self) -> bool {
        if self.pooled_probes < PROBES || self.alone_probes < PROBES {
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
    /// `threads − 1` workers; the calling thread takes the first share.
    pool: Option<rayon::ThreadPool>,
    timings: [Timings; 2],
}

impl KnotParallelism {
    /// A pool of `threads − 1` workers (none for `threads ≤ 1`).
    pub fn new(threads: usize) -> Result<Self, SolverError> {
        let pool = if threads <= 1 {
            None
        } else {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads - 1)
                .build()
                .map_err(|_| {
                    SolverError::InvalidSettings(SettingsError {
                        field: "threads",
                        value: threads as f64,
                        requirement: "a number of threads the system can start",
                    })
                })?;
            Some(pool)
        };
        Ok(Self {
            pool,
            timings: [Timings::NONE; 2],
        })
    }

    /// Runs `f(knot, work)` for every knot (see [`run_shares`]), on the pool
    /// or alone as measured so far for `phase`, and times the call.
    pub fn for_each_knot<D: Send, F>(&mut self, phase: Phase, knots: &mut [KnotWork<D>], f: F)
    where
        F: Fn(usize, &mut KnotWork<D>) + Sync + Send,
    {
        // One zero-sized scratch per thread: a `Vec<()>` never allocates.
        let mut units = vec![(); self.threads()];
        self.for_each_knot_with(phase, knots, &mut units, |k, kw, _| f(k, kw));
    }

    /// Threads a phase may use: the calling thread plus the pool's.
    pub fn threads(&self) -> usize {
        1 + self.pool.as_ref().map_or(0, |p| p.current_num_threads())
    }

    /// [`KnotParallelism::for_each_knot`] with one scratch per thread
    /// (`scratch.len() ≥ threads()`): the share of knots run by one thread
    /// gets one scratch, always the same for the same share.
    pub fn for_each_knot_with<D: Send, S: Send, F>(
        &mut self,
        phase: Phase,
        knots: &mut [KnotWork<D>],
        scratch: &mut [S],
        f: F,
    ) where
        F: Fn(usize, &mut KnotWork<D>, &mut S) + Sync + Send,
    {
        let Some(pool) = self.pool.as_ref() else {
            run_shares(None, knots, scratch, f);
            return;
        };
        let timings = &mut self.timings[phase as usize];
        let pooled = timings.use_pool();
        let start = Instant::now();
        run_shares(pooled.then_some(pool), knots, scratch, f);
        timings.record(pooled, start.elapsed().as_secs_f64());
    }
}

/// Runs `f(knot, work, scratch)` for every knot, on `pool` when given.
///
/// With a pool, the knots are cut into one contiguous share per thread:
/// the pool's workers take all shares but the first, which the calling
/// thread runs itself, each share with its own scratch. So no more threads
/// are runnable than there are shares: with `install` the caller would
/// sleep while the pool worked and then wait to be woken on a core its
/// idle, still spinning workers hold (measured: on two cores the
/// linearisation then took 0.65–3.2 ms where one thread took 1.2 ms).
fn run_shares<D: Send, S: Send, F>(
    pool: Option<&rayon::ThreadPool>,
    knots: &mut [KnotWork<D>],
    scratch: &mut [S],
    f: F,
) where
    F: Fn(usize, &mut KnotWork<D>, &mut S) + Sync + Send,
{
    let run = |first: usize, share: &mut [KnotWork<D>], s: &mut S| {
        for (i, kw) in share.iter_mut().enumerate() {
            f(first + i, kw, s);
        }
    };
    match pool {
        None => run(0, knots, &mut scratch[0]),
        Some(pool) => {
            let share = knots.len().div_ceil(pool.current_num_threads() + 1).max(1);
            assert!(
                scratch.len() >= knots.len().div_ceil(share),
                "a scratch per share"
            );
            let run = &run;
            pool.in_place_scope(|scope| {
                let mut shares = knots.chunks_mut(share).zip(scratch.iter_mut()).enumerate();
                let own = shares.next();
                for (c, (part, s)) in shares {
                    scope.spawn(move |_| run(c * share, part, s));
                }
                if let Some((_, (part, s))) = own {
                    run(0, part, s);
                }
            });
        }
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
}
