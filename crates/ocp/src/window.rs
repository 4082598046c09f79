//! Sliding the horizon of a problem in place, for receding-horizon planning:
//! the new intervals come from a [`WindowSource`] (an unbounded reference).
//!
//! Every interval carries the same constraint rows whatever its contact
//! state, so dropping intervals at the front and appending new ones at the
//! back keeps every size the solver's workspace was built for. Nothing here
//! allocates on success: rows, reference states and inputs are rotated
//! (their buffers move, not their contents' storage) and the new entries are
//! written into the buffers that fell off the front.

use nalgebra::Quaternion;
use sbcd_solver::Problem;

use crate::{OcpError, SbcdProblem};
use sbcd_model::layout::point;
use sbcd_model::state::UNIT_TOLERANCE;

/// Where a sliding window's new intervals come from: contacts, reference
/// states and inputs by global interval (or knot) index, without end.
pub trait WindowSource {
    /// Ends of the robot the source describes.
    fn n_ends(&self) -> usize;
    /// Surface of end `end` during global interval `interval` (`None`: in the air).
    fn surface(&self, interval: usize, end: usize) -> Option<usize>;
    /// Writes the contact row of global interval `interval`.
    fn write_contacts(&self, interval: usize, row: &mut [Option<usize>]) {
        for (end, slot) in row.iter_mut().enumerate() {
            *slot = self.surface(interval, end);
        }
    }
    /// Writes the reference state of global knot `knot` (flat point).
    fn write_state(&self, knot: usize, x: &mut [f64]);
    /// Writes the reference input of global interval `interval` (flat).
    fn write_input(&self, interval: usize, u: &mut [f64]);
}

fn error(field: impl Into<String>, value: impl std::fmt::Debug, reason: &str) -> OcpError {
    OcpError {
        field: field.into(),
        value: format!("{value:?}"),
        reason: reason.into(),
    }
}

impl SbcdProblem {
    /// Checks a candidate initial state `x_0` without changing anything:
    /// length `nx`, finite entries, unit quaternions within
    /// [`UNIT_TOLERANCE`]. Allocation-free unless it fails.
    pub fn check_initial_state(&self, x: &[f64]) -> Result<(), OcpError> {
        let layout = self.layout();
        if x.len() != layout.nx() {
            return Err(error(
                "initial_state",
                x.len(),
                &format!("must have {} entries", layout.nx()),
            ));
        }
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(error(format!("initial_state[{i}]"), x[i], "must be finite"));
        }
        let quaternion_offsets = std::iter::once(point::BASE)
            .chain((0..layout.n_ends).map(|l| layout.point_end(l) + point::END_ORIENTATION));
        for at in quaternion_offsets {
            let norm = Quaternion::new(x[at], x[at + 1], x[at + 2], x[at + 3]).norm();
            if (norm - 1.0).abs() > UNIT_TOLERANCE {
                return Err(error(
                    format!("initial_state[{at}..{}]", at + 4),
                    norm,
                    "quaternion norm must be 1",
                ));
            }
        }
        Ok(())
    }

    /// Replaces the fixed initial state `x_0` after
    /// [`SbcdProblem::check_initial_state`]. Allocation-free unless it fails.
    pub fn set_initial_state(&mut self, x: &[f64]) -> Result<(), OcpError> {
        self.check_initial_state(x)?;
        self.definition_mut()
            .initial_state
            .as_mut_slice()
            .copy_from_slice(x);
        Ok(())
    }

    /// Re-anchors the reference time at `t0`: the reference state of knot
    /// `k` gets `t^ref_k = t0 + Σ_{i<k} τ^ref_i`. A receding horizon calls
    /// it with the measured time, so that a delay accumulated in the past
    /// (longer phases after a push) is not chased by the time-tracking term:
    /// the window's cost then only sees its own phase durations.
    pub fn anchor_reference_time(&mut self, t0: f64) {
        let d = self.definition_mut();
        let mut t = t0;
        for k in 0..d.reference_states.len() {
            d.reference_states[k][point::TIME] = t;
            if let Some(u) = d.reference_inputs.get(k) {
                t += u[sbcd_model::layout::input::DURATION];
            }
        }
        self.update_terminal_center();
    }

    /// Drops the first `count` intervals and appends `count` new ones from
    /// `reference`, so that the window afterwards starts at global interval
    /// `first_interval` of `reference` (the caller keeps the count).
    ///
    /// Rewritten from `reference`: the contact rows and reference inputs of
    /// window intervals `N − count … N − 1`, the reference states of knots
    /// `N − count … N` (the old terminal knot too, so a window first built
    /// by a finite reference, which ends a walk at rest, becomes
    /// consistent with the unbounded reference). Weights and the initial
    /// state are untouched. `count = 0` changes nothing.
    ///
    /// Fails, changing nothing, if `count > N`, if `reference` has another
    /// number of ends, or if it names a surface the problem does not have.
    pub fn shift_window(
        &mut self,
        count: usize,
        first_interval: usize,
        reference: &impl WindowSource,
    ) -> Result<(), OcpError> {
        let horizon = self.horizon();
        if count > horizon {
            return Err(error(
                "shift.count",
                count,
                &format!("must not exceed the horizon N = {horizon}"),
            ));
        }
        if count == 0 {
            return Ok(());
        }
        self.check_reference(reference, first_interval + horizon - count, count)?;
        let d = self.definition_mut();
        d.contacts.rows.rotate_left(count);
        d.reference_inputs.rotate_left(count);
        d.reference_states.rotate_left(count);
        for k in horizon - count..horizon {
            let j = first_interval + k;
            reference.write_contacts(j, &mut d.contacts.rows[k]);
            reference.write_input(j, d.reference_inputs[k].as_mut_slice());
        }
        for k in horizon - count..=horizon {
            reference.write_state(first_interval + k, d.reference_states[k].as_mut_slice());
        }
        self.update_terminal_center();
        Ok(())
    }

    /// Rewrites the whole window (contact rows, reference states and
    /// inputs) from `reference`, starting at global interval
    /// `first_interval`. Allocation-free; fails, changing nothing, like
    /// [`SbcdProblem::shift_window`].
    pub fn rewrite_window(
        &mut self,
        first_interval: usize,
        reference: &impl WindowSource,
    ) -> Result<(), OcpError> {
        let horizon = self.horizon();
        self.check_reference(reference, first_interval, horizon)?;
        let d = self.definition_mut();
        for k in 0..horizon {
            let j = first_interval + k;
            reference.write_contacts(j, &mut d.contacts.rows[k]);
            reference.write_input(j, d.reference_inputs[k].as_mut_slice());
        }
        for k in 0..=horizon {
            reference.write_state(first_interval + k, d.reference_states[k].as_mut_slice());
        }
        self.update_terminal_center();
        Ok(())
    }

    /// Checks that `reference` fits this problem over `count` global
    /// intervals from `first`.
    fn check_reference(
        &self,
        reference: &impl WindowSource,
        first: usize,
        count: usize,
    ) -> Result<(), OcpError> {
        let n_ends = self.layout().n_ends;
        if reference.n_ends() != n_ends {
            return Err(error(
                "reference.ends",
                reference.n_ends(),
                &format!("the problem has {n_ends} ends"),
            ));
        }
        let surfaces = self.definition().surfaces.len();
        for j in first..first + count {
            for l in 0..n_ends {
                if let Some(s) = reference.surface(j, l)
                    && s >= surfaces
                {
                    return Err(error(
                        format!("reference.contacts[{j}][{l}]"),
                        s,
                        &format!("unknown surface (there are {surfaces})"),
                    ));
                }
            }
        }
        Ok(())
    }
}
