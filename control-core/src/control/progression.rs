//! The assist-as-needed progression of a plan's block (`config::Progression`): fed one
//! movement's error at a time, it says when the force dead band steps, and why. A higher dead
//! band is less help: the patient must push harder before the robot moves with them.

use crate::config::Progression;

/// A step of the assistance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    /// The dead band before, N.
    pub from_n: f64,
    /// After, N.
    pub to_n: f64,
    /// Less help (the patient met the target: the dead band rose), or more.
    pub less_help: bool,
    /// The movements in a row that made it.
    pub movements: u32,
    /// The last of their errors, m.
    pub last_error_m: f64,
}

impl Step {
    /// The step in words, with its numbers.
    #[must_use]
    pub fn reason(&self, rule: &Progression) -> String {
        let (what, cmp) = if self.less_help { ("less help", "met") } else { ("more help", "missed") };
        format!(
            "{what}: {} movements in a row {cmp} the target of {:.1} mm (the last {:.2} mm); dead band {:.2} → {:.2} N",
            self.movements,
            rule.target_error_m * 1e3,
            self.last_error_m * 1e3,
            self.from_n,
            self.to_n
        )
    }
}

/// The running state of one block's rule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProgressionState {
    /// The rule.
    pub rule: Progression,
    /// The dead band now, N.
    pub dead_band_n: f64,
    /// Movements in a row that met the target (0 after a miss or a step).
    pub met: u32,
    /// Movements in a row that missed it.
    pub missed: u32,
}

impl ProgressionState {
    /// The rule starting at `dead_band_n` (kept within its bounds).
    #[must_use]
    pub fn new(rule: Progression, dead_band_n: f64) -> Self {
        Self { rule, dead_band_n: dead_band_n.clamp(rule.min_dead_band_n, rule.max_dead_band_n), met: 0, missed: 0 }
    }

    /// One movement's mean |error along the movement|; the step it makes, if any. A step that
    /// the bounds leave where it was is no step (the count starts again all the same).
    pub fn movement(&mut self, error_m: f64) -> Option<Step> {
        let r = self.rule;
        if error_m.is_nan() {
            return None;
        }
        if error_m <= r.target_error_m {
            self.met += 1;
            self.missed = 0;
        } else {
            self.missed += 1;
            self.met = 0;
        }
        let less_help = self.met >= r.consecutive;
        if !less_help && self.missed < r.consecutive {
            return None;
        }
        let movements = self.met.max(self.missed);
        (self.met, self.missed) = (0, 0);
        if r.locked {
            return None;
        }
        let to = if less_help { self.dead_band_n / r.step_factor } else { self.dead_band_n * r.step_factor };
        let to = to.clamp(r.min_dead_band_n, r.max_dead_band_n);
        if (to - self.dead_band_n).abs() < 1e-12 {
            return None;
        }
        let step = Step { from_n: self.dead_band_n, to_n: to, less_help, movements, last_error_m: error_m };
        self.dead_band_n = to;
        Some(step)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rule() -> Progression {
        Progression {
            target_error_m: 0.002,
            consecutive: 2,
            step_factor: 0.8,
            min_dead_band_n: 0.5,
            max_dead_band_n: 5.0,
            locked: false,
        }
    }

    #[test]
    fn two_met_give_less_help_two_missed_more_within_bounds() {
        let mut s = ProgressionState::new(rule(), 3.0);
        assert_eq!(s.movement(0.001), None);
        let step = s.movement(0.0015).expect("less help");
        // 3 / 0.8 = 3.75 N.
        assert!(step.less_help && (step.to_n - 3.75).abs() < 1e-12, "{step:?}");
        assert_eq!(step.movements, 2);
        let why = step.reason(&rule());
        assert!(
            why.starts_with(
                "less help: 2 movements in a row met the target of 2.0 mm (the last 1.50 mm); dead band 3.00 → 3.75 N"
            ),
            "{why}"
        );
        // A miss between hits starts the count again.
        assert_eq!(s.movement(0.001), None);
        assert_eq!(s.movement(0.003), None);
        assert_eq!(s.movement(0.001), None);
        // Two misses in a row: 3.75 × 0.8 = 3 N.
        assert_eq!(s.movement(0.003), None);
        let more = s.movement(0.004).expect("more help");
        assert!(!more.less_help && (more.to_n - 3.0).abs() < 1e-12, "{more:?}");
        // Near the top: 4.5 / 0.8 = 5.625, held at the bound 5; then no further step.
        let mut s = ProgressionState::new(rule(), 4.5);
        s.movement(0.001);
        assert!((s.movement(0.001).expect("step").to_n - 5.0).abs() < 1e-12);
        s.movement(0.001);
        assert_eq!(s.movement(0.001), None);
        assert!((s.dead_band_n - 5.0).abs() < 1e-12);
    }

    #[test]
    fn a_locked_rule_judges_but_does_not_step() {
        let mut s = ProgressionState::new(Progression { locked: true, ..rule() }, 3.0);
        for _ in 0..5 {
            assert_eq!(s.movement(0.0005), None);
        }
        assert!((s.dead_band_n - 3.0).abs() < 1e-12);
        // A start outside the bounds is brought inside.
        assert!((ProgressionState::new(rule(), 9.0).dead_band_n - 5.0).abs() < 1e-12);
        assert_eq!(ProgressionState::new(rule(), 3.0).movement(f64::NAN), None);
    }
}
