//! The progressive weighting of the fit loop (Eq. 5, [`crate::schedule`]): iterations at one
//! rigidity α form a stage, which ends when E_deform (Eq. 4) falls below ε; α then steps down to
//! the next stage, until the α_min stage ends (converged) or the iteration cap is reached. A stage
//! ended by the fold check (a rejected or mostly held step whose solver step was not small) is
//! counted apart: it stopped, it did not converge ([`StopReason::StepsRejected`]).

use super::fold_check::FORCED_HOLD_FRACTION;
use super::report::{IterationRecord, StopReason};
use super::step::FitStep;
use crate::error::Result;
use crate::schedule::{Schedule, ScheduleState, Step};

/// Receives the fit's progress (e.g. for a progress bar).
pub trait FitObserver {
    /// Called after every iteration with its record.
    fn iteration(&mut self, record: &IterationRecord);
}

/// An observer that ignores everything.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoObserver;

impl FitObserver for NoObserver {
    fn iteration(&mut self, _record: &IterationRecord) {}
}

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

#[cfg(test)]
mod tests {
    use super::*;

    fn record(rejected: bool, held: usize, e_solved: f64) -> IterationRecord {
        IterationRecord {
            iteration: 1,
            alpha: 1.0,
            kappa: 0,
            e_deform: 0.0,
            m: 0,
            dropped_by_guard: 0,
            t_boundary: 1.0,
            factorized: false,
            pcg_iterations: 0,
            seconds: 0.0,
            search_seconds: 0.0,
            guard_seconds: 0.0,
            solve_seconds: 0.0,
            dropped_by_fold_check: 0,
            step_rejected: rejected,
            held_by_fold_check: held,
            fold_seconds: 0.0,
            e_deform_solved: e_solved,
        }
    }

    #[test]
    fn a_stage_end_is_forced_only_by_a_large_rejected_or_mostly_held_step() {
        let (n, eps) = (1000, 0.01);
        // The solver asked for a real step and the fold check refused all of it.
        assert!(forced_by_fold_check(&record(true, 0, 0.5), n, eps));
        // 5 % of the vertices held: forced; one vertex fewer: a local repair.
        assert!(forced_by_fold_check(&record(false, 50, 0.5), n, eps));
        assert!(!forced_by_fold_check(&record(false, 49, 0.5), n, eps));
        // The solver's own step was already below ε: the stage converged.
        assert!(!forced_by_fold_check(&record(true, 0, 0.005), n, eps));
        assert!(!forced_by_fold_check(&record(false, 0, 0.5), n, eps));
    }

    #[test]
    fn the_stop_reason_puts_the_cap_first() {
        let run = |capped, ended_by_rejection| StagesRun {
            trace: Vec::new(),
            iterations: 3,
            capped,
            ended_by_rejection,
        };
        assert_eq!(run(true, 2).stop_reason(), StopReason::MaxIterations);
        assert_eq!(run(false, 1).stop_reason(), StopReason::StepsRejected);
        assert_eq!(run(false, 0).stop_reason(), StopReason::Converged);
    }
}
