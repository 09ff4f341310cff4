//! The progressive weighting schedule of Section II.B (Eq. 4–5).
//!
//! The fit starts with the rigidity α = α_max and keeps it while the model still deforms:
//! E_deform (Eq. 4) ≥ ε. When E_deform falls below ε the stage has converged, κ increases by one
//! and α = α_max − (α_max − α_min)·κ/κ_max (Eq. 5). The fit stops when the α_min stage
//! (κ = κ_max) has converged, or at the iteration cap (then reported as not converged). A fixed
//! rigidity is the special case α_max = α_min (one stage).
//!
//! E_deform here is the mean displacement over all n vertices, (1/n) Σᵢ |v'ᵢ − vᵢ|. The paper
//! writes 1/m with the sum over all of V; averaging over n keeps E_deform a true mean
//! displacement (in mm, comparable with ε and the voxel size) even when the guard drops many
//! constraints and m becomes small, where 1/m would inflate it and stall the schedule.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The schedule's parameters (plain data).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    /// Starting (largest) rigidity α.
    pub alpha_max: f64,
    /// Final (smallest) rigidity α.
    pub alpha_min: f64,
    /// Number of steps from α_max to α_min (κ_max in Eq. 5; ≥ 1).
    pub kappa_max: u32,
    /// Convergence threshold ε on E_deform, mm.
    pub epsilon: f64,
    /// Iteration cap over all stages.
    pub max_iterations: usize,
}

impl Schedule {
    /// Check the values: α_max ≥ α_min > 0, κ_max ≥ 1, ε > 0, cap ≥ 1.
    pub fn validate(&self) -> Result<()> {
        if !(self.alpha_min > 0.0 && self.alpha_min.is_finite()) {
            return Err(Error::invalid_input(format!(
                "alpha_min must be a positive number, got {}",
                self.alpha_min
            )));
        }
        if !(self.alpha_max >= self.alpha_min && self.alpha_max.is_finite()) {
            return Err(Error::invalid_input(format!(
                "alpha_max ({}) must be a number ≥ alpha_min ({})",
                self.alpha_max, self.alpha_min
            )));
        }
        if self.kappa_max == 0 {
            return Err(Error::invalid_input("kappa_max must be at least 1"));
        }
        if !(self.epsilon > 0.0 && self.epsilon.is_finite()) {
            return Err(Error::invalid_input(format!(
                "epsilon must be a positive number of mm, got {}",
                self.epsilon
            )));
        }
        if self.max_iterations == 0 {
            return Err(Error::invalid_input("max_iterations must be at least 1"));
        }
        Ok(())
    }

    /// Whether α is fixed (α_max = α_min): one stage.
    pub fn is_fixed(&self) -> bool {
        self.alpha_max == self.alpha_min
    }

    /// The last κ: κ_max, or 0 for a fixed α.
    pub fn last_kappa(&self) -> u32 {
        if self.is_fixed() {
            0
        } else {
            self.kappa_max
        }
    }

    /// α at stage κ (Eq. 5).
    pub fn alpha(&self, kappa: u32) -> f64 {
        if self.is_fixed() {
            return self.alpha_max;
        }
        let k = kappa.min(self.kappa_max) as f64;
        self.alpha_max - (self.alpha_max - self.alpha_min) * k / self.kappa_max as f64
    }

    /// The fraction of the way from α_max (0) to α_min (1) at `alpha`.
    pub fn progress(&self, alpha: f64) -> f64 {
        if self.is_fixed() {
            1.0
        } else {
            ((self.alpha_max - alpha) / (self.alpha_max - self.alpha_min)).clamp(0.0, 1.0)
        }
    }
}

/// E_deform of Eq. (4): the mean displacement (1/n) Σᵢ |v'ᵢ − vᵢ|, summed in index order.
pub fn e_deform(before: &[DVec3], after: &[DVec3]) -> f64 {
    if before.is_empty() {
        return 0.0;
    }
    before
        .iter()
        .zip(after)
        .map(|(a, b)| (*a - *b).length())
        .sum::<f64>()
        / before.len() as f64
}

/// What the schedule decides after an iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// Keep α (the stage has not converged).
    Continue,
    /// The stage converged: go on at the new α (κ increased).
    NextStage {
        /// The new κ.
        kappa: u32,
        /// The new α (Eq. 5).
        alpha: f64,
    },
    /// The last stage converged.
    Converged,
    /// The iteration cap was reached first.
    IterationCap,
}

/// The running state of a schedule.
#[derive(Debug, Clone)]
pub struct ScheduleState {
    schedule: Schedule,
    kappa: u32,
    iterations: usize,
}

impl ScheduleState {
    /// Start at κ = 0, α = α_max.
    pub fn new(schedule: Schedule) -> ScheduleState {
        ScheduleState {
            schedule,
            kappa: 0,
            iterations: 0,
        }
    }

    /// Current κ.
    pub fn kappa(&self) -> u32 {
        self.kappa
    }

    /// Current α.
    pub fn alpha(&self) -> f64 {
        self.schedule.alpha(self.kappa)
    }

    /// Iterations recorded so far.
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// Record one iteration's E_deform and decide what comes next.
    pub fn record(&mut self, e_deform: f64) -> Step {
        self.iterations += 1;
        if e_deform < self.schedule.epsilon {
            if self.kappa >= self.schedule.last_kappa() {
                return Step::Converged;
            }
            self.kappa += 1;
            if self.iterations >= self.schedule.max_iterations {
                return Step::IterationCap;
            }
            return Step::NextStage {
                kappa: self.kappa,
                alpha: self.alpha(),
            };
        }
        if self.iterations >= self.schedule.max_iterations {
            return Step::IterationCap;
        }
        Step::Continue
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sched() -> Schedule {
        Schedule {
            alpha_max: 20.0,
            alpha_min: 1.0,
            kappa_max: 4,
            epsilon: 0.01,
            max_iterations: 100,
        }
    }

    #[test]
    fn alpha_follows_eq5() {
        let s = sched();
        assert_eq!(s.alpha(0), 20.0);
        assert_eq!(s.alpha(4), 1.0);
        assert!((s.alpha(1) - (20.0 - 19.0 / 4.0)).abs() < 1e-12);
        assert!((s.alpha(2) - 10.5).abs() < 1e-12);
    }

    #[test]
    fn stages_advance_only_under_epsilon_and_end_at_alpha_min() {
        let mut st = ScheduleState::new(sched());
        assert_eq!(st.record(0.5), Step::Continue);
        assert_eq!(st.alpha(), 20.0);
        let mut alphas = vec![];
        for k in 1..=4 {
            match st.record(0.001) {
                Step::NextStage { kappa, alpha } => {
                    assert_eq!(kappa, k);
                    alphas.push(alpha);
                }
                other => panic!("{other:?}"),
            }
        }
        assert_eq!(*alphas.last().unwrap(), 1.0);
        assert_eq!(st.record(0.02), Step::Continue);
        assert_eq!(st.record(0.001), Step::Converged);
    }

    #[test]
    fn fixed_alpha_is_one_stage_and_cap_stops() {
        let mut s = sched();
        s.alpha_min = 20.0;
        s.max_iterations = 3;
        let mut st = ScheduleState::new(s);
        assert_eq!(st.record(1.0), Step::Continue);
        assert_eq!(st.record(1.0), Step::Continue);
        assert_eq!(st.record(1.0), Step::IterationCap);
        let mut st = ScheduleState::new(s);
        assert_eq!(st.record(0.0), Step::Converged);
        assert_eq!(st.alpha(), 20.0);
    }

    #[test]
    fn e_deform_is_mean_displacement_and_validation_rejects_nonsense() {
        let a = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z];
        let b = [DVec3::X * 2.0, DVec3::X, DVec3::Y, DVec3::Z * 3.0];
        assert!((e_deform(&a, &b) - 1.0).abs() < 1e-15);
        let mut s = sched();
        assert!(s.validate().is_ok());
        s.alpha_max = 0.5;
        assert!(s.validate().is_err());
        let mut s = sched();
        s.epsilon = 0.0;
        assert!(s.validate().is_err());
    }
}
