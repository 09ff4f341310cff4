//! The progressive weighting of the fit loop (Eq. 5, [`crate::schedule`]): iterations at one
//! rigidity α form a stage, which ends when E_deform (Eq. 4) falls below ε; α then steps down to
//! the next stage, until the α_min stage ends (converged) or the iteration cap is reached. A stage
//! ended by the fold check (a rejected or mostly held step whose solver step was not small) is
//! counted apart: it stopped, it did not converge ([`StopReason::StepsRejected`]).

use super::step::FitStep;
use super::{FitObserver, IterationRecord, StopReason, FORCED_HOLD_FRACTION};
use crate::error::Result;
use crate::schedule::{Schedule, ScheduleState, Step};

/// How the schedule ran.
pub(super) struct StagesRun {
    /// Every iteration's record, in order.
    pub trace: Vec<IterationRecord>,
    /// Iterations run.
    pub iterations: usize,
    /// Whether the iteration cap ended the loop.
    pub capped: bool,
    /// Stages whose end the fold check forced.
    pub ended_by_rejection: usize,
}

impl StagesRun {
    /// Why the loop stopped.
    pub(super) fn stop_reason(&self) -> StopReason {
        if self.capped {
            StopReason::MaxIterations
        } else if self.ended_by_rejection > 0 {
            StopReason::StepsRejected
        } else {
            StopReason::Converged
        }
    }
}

/// Whether the iteration of `record` (of a mesh with `n` vertices) would end its stage only
/// because the fold check stopped it: the solver's own step was not small (E_deform ≥ `epsilon`)
/// but the check rejected it or held a large part of the mesh ([`FORCED_HOLD_FRACTION`]; a few
/// held vertices are a local repair, the rest of the mesh converged).
fn forced_by_fold_check(record: &IterationRecord, n: usize, epsilon: f64) -> bool {
    (record.step_rejected || record.held_by_fold_check as f64 >= FORCED_HOLD_FRACTION * n as f64)
        && record.e_deform_solved >= epsilon
}

/// Run `step` through the stages of `schedule`, reporting every iteration to `observer`.
pub(super) fn run(
    step: &mut FitStep<'_>,
    schedule: Schedule,
    observer: &mut dyn FitObserver,
) -> Result<StagesRun> {
    let mut state = ScheduleState::new(schedule);
    let mut run = StagesRun {
        trace: Vec::new(),
        iterations: 0,
        capped: false,
        ended_by_rejection: 0,
    };
    loop {
        let record = step.run(state.alpha(), state.kappa(), state.iterations() + 1)?;
        let forced = forced_by_fold_check(&record, step.n_vertices(), schedule.epsilon);
        let e = record.e_deform;
        observer.iteration(&record);
        run.trace.push(record);
        match state.record(e) {
            Step::Continue => {}
            Step::NextStage { .. } => {
                // A rejected (or mostly held) step leaves E_deform < ε: the stage stopped, it
                // did not converge.
                run.ended_by_rejection += forced as usize;
                step.next_stage();
            }
            Step::Converged => {
                run.ended_by_rejection += forced as usize;
                break;
            }
            Step::IterationCap => {
                run.capped = true;
                break;
            }
        }
    }
    run.iterations = state.iterations();
    Ok(run)
}
