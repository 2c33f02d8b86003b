//! Campaign progress for the terminal: bench time done of planned, and the wall time still
//! to go at the pace so far. Pure: the shell feeds it finished runs and the wall clock.

use crate::plan::profile::RunPlan;

/// A run's nominal bench time (no timeouts, no holds).
pub fn planned_s(r: &crate::plan::profile::RunSpec) -> f64 {
    r.timing.nominal_cycles() as f64 * r.timing.ts
}

/// The wall time still to go when `done_s` of `total_s` bench seconds took `wall_s` (none
/// before any bench time passed).
pub fn eta_s(done_s: f64, total_s: f64, wall_s: f64) -> Option<f64> {
    (done_s > 0.0 && wall_s > 0.0).then(|| (total_s - done_s).max(0.0) * wall_s / done_s)
}

/// The planned bench time of each run and how much of it is done.
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignClock {
    planned_s: Vec<f64>,
    done_s: f64,
}

impl CampaignClock {
    /// Every run's nominal bench time (no timeouts, no holds).
    pub fn new(plan: &RunPlan) -> Self {
        Self::from_planned(plan.runs.iter().map(planned_s).collect())
    }

    pub fn from_planned(planned_s: Vec<f64>) -> Self {
        Self {
            planned_s,
            done_s: 0.0,
        }
    }

    /// The run at position `i` of the plan has finished.
    pub fn finished(&mut self, i: usize) {
        self.done_s += self.planned_s.get(i).copied().unwrap_or(0.0);
    }

    pub fn done_s(&self) -> f64 {
        self.done_s
    }

    pub fn total_s(&self) -> f64 {
        self.planned_s.iter().sum()
    }

    /// Wall seconds still to go after `wall_s` so far (none before any bench time passed).
    pub fn eta_s(&self, wall_s: f64) -> Option<f64> {
        eta_s(self.done_s, self.total_s(), wall_s)
    }

    /// "bench 12/60 s, wall 0:05, ETA 0:20".
    pub fn describe(&self, wall_s: f64) -> String {
        let clock = |s: f64| {
            let s = s.round() as u64;
            format!("{}:{:02}", s / 60, s % 60)
        };
        format!(
            "bench {:.0}/{:.0} s, wall {}, ETA {}",
            self.done_s,
            self.total_s(),
            clock(wall_s),
            self.eta_s(wall_s).map_or("-".into(), clock)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eta_is_the_rest_at_the_pace_so_far() {
        let mut c = CampaignClock::from_planned(vec![10.0, 10.0, 20.0]);
        assert_eq!(c.eta_s(5.0), None);
        c.finished(0);
        // 10 of 40 bench seconds in 5 wall seconds: 30 more take 15
        assert_eq!(c.eta_s(5.0), Some(15.0));
        assert_eq!(c.describe(5.0), "bench 10/40 s, wall 0:05, ETA 0:15");
        c.finished(1);
        c.finished(2);
        assert_eq!(c.eta_s(20.0), Some(0.0));
        c.finished(7); // past the plan: nothing
        assert_eq!(c.done_s(), 40.0);
    }
}
