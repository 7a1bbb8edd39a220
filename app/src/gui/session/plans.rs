//! The plans a session offers (the console's `--plan`, the shipped plan and the data folder's
//! `plans/*.ron`), the one chosen and the one running; `plan` runs it.

use crate::gui::config::GuiConfig;
use control_core::config::Plan;
use control_core::runtime::Telemetry;
use control_core::session::plan::{PlanClock, PlanDriver};

/// The plan that ships with Tonus (always offered).
const SHIPPED_PLAN: &str = include_str!("../../../../assets/plans/assist_as_needed.ron");

/// Time after a plan's own length that a console session may run on (extensions, pauses, a
/// take-over by hand), s.
pub(super) const OVERRUN_ALLOWANCE_SECS: f64 = 2.0 * 3_600.0;

/// A plan the chooser offers.
#[derive(Clone, Debug)]
pub struct PlanChoice {
    /// Where it comes from: `shipped: NAME` or the file's name.
    pub label: String,
    /// The plan, or why it cannot be used.
    pub plan: Result<Plan, String>,
}

/// The plans to offer: `given` (the console's `--plan`) first, then the shipped one, then the
/// data folder's for every patient and `pseudonym`'s own.
pub(super) fn plan_choices(
    data_dir: Option<&std::path::Path>,
    given: Option<(String, Plan)>,
    pseudonym: Option<&str>,
) -> Vec<PlanChoice> {
    let shipped = Plan::from_ron(SHIPPED_PLAN).map_err(|e| e.to_string());
    let mut v: Vec<PlanChoice> = given.into_iter().map(|(label, plan)| PlanChoice { label, plan: Ok(plan) }).collect();
    v.push(PlanChoice {
        label: format!("shipped: {}", shipped.as_ref().map_or("assist as needed", |p| p.name.as_str())),
        plan: shipped,
    });
    if let Some(folder) = data_dir.and_then(|dir| crate::disk::registry::DataFolder::open(dir).ok()) {
        v.extend(folder.plans(pseudonym).into_iter().map(|(label, plan)| PlanChoice { label, plan }));
    }
    v
}

/// The session's plans: those offered, the one chosen, the one running.
pub(super) struct Plans {
    /// The plans offered (`--plan`'s, the shipped one, then the data folder's and the chosen
    /// patient's own).
    pub(super) offered: Vec<PlanChoice>,
    /// The plan chosen for the next session (`None`: stages by hand).
    pub(super) choice: Option<usize>,
    /// The plan of the session running (or of the last one).
    pub(super) run: Option<PlanRun>,
    /// Telemetry of this frame for the plan (kept to reuse its room).
    pub(super) buf: Vec<Telemetry>,
}

impl Plans {
    pub(super) fn new(cfg: &GuiConfig) -> Self {
        Self {
            offered: plan_choices(
                cfg.data_dir.as_deref(),
                cfg.plan.clone(),
                Some(cfg.pseudonym.as_str()).filter(|p| !p.is_empty()),
            ),
            choice: cfg.plan.as_ref().map(|_| 0),
            run: None,
            buf: Vec::new(),
        }
    }

    /// A plan runs in this session.
    pub(super) const fn running(&self) -> bool {
        self.run.is_some()
    }

    /// This frame's telemetry for the plan.
    pub(super) const fn buffer(&mut self) -> &mut Vec<Telemetry> {
        &mut self.buf
    }

    /// The session's plan run, or none (an assessment runs no plan).
    pub(super) fn set_run(&mut self, driver: Option<PlanDriver>) {
        self.run = driver.map(PlanRun::new);
    }
}

/// A plan running on the live session.
pub(super) struct PlanRun {
    pub(super) driver: PlanDriver,
    pub(super) clock: PlanClock,
    /// The plan time of the newest sample, s.
    pub(super) plan_secs: f64,
    /// The session time of the newest sample, s.
    pub(super) session_secs: f64,
}

impl PlanRun {
    fn new(driver: PlanDriver) -> Self {
        Self { driver, clock: PlanClock::default(), plan_secs: 0.0, session_secs: 0.0 }
    }
}

/// `m:ss` (or `h:mm:ss`) of a time, s.
#[must_use]
pub fn clock_text(secs: f64) -> String {
    let s = if secs.is_finite() { secs.max(0.0).ceil() as u64 } else { 0 };
    if s >= 3600 {
        format!("{}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
    } else {
        format!("{}:{:02}", s / 60, s % 60)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_read_as_a_clock() {
        assert_eq!(clock_text(130.0), "2:10");
        assert_eq!(clock_text(129.2), "2:10", "a started second counts");
        assert_eq!(clock_text(0.0), "0:00");
        assert_eq!(clock_text(-3.0), "0:00");
        assert_eq!(clock_text(3_725.0), "1:02:05");
        assert_eq!(clock_text(f64::NAN), "0:00");
    }

    #[test]
    fn the_shipped_plan_is_offered_first() {
        let v = plan_choices(None, None, None);
        assert_eq!(v.len(), 1);
        assert!(v[0].plan.is_ok() && v[0].label.starts_with("shipped: "), "{:?}", v[0]);
    }
}
