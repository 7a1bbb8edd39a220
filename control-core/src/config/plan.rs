//! Therapy plans (issue 14): an ordered list of blocks — stage, duration, the stage's stiffness
//! along and across the path, the force dead band (the assistance of the force-driven stages),
//! and an optional assist-as-needed progression rule — as a RON document:
//!
//! ```ron
//! (
//!     name: "tracking, assisted then active",
//!     blocks: [
//!         (stage: Passive, duration_secs: 30),
//!         (
//!             stage: ActiveAssistive,
//!             duration_secs: 150,
//!             dead_band_n: Some(3),
//!             progression: Some((
//!                 target_error_m: 0.002,
//!                 consecutive: 2,
//!                 step_factor: 0.8,
//!                 min_dead_band_n: 0.2,
//!                 max_dead_band_n: 10,
//!             )),
//!         ),
//!         (stage: Active, duration_secs: 60),
//!     ],
//! )
//! ```

use super::{ConfigError, check, within};
use crate::model::stage::Stage;
use serde::{Deserialize, Serialize};

/// A therapy plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// Its name (sessions record it, so the next session of the plan can start where the last
    /// one ended).
    pub name: String,
    /// The blocks, in order.
    pub blocks: Vec<Block>,
}

/// One block of a plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Block {
    /// The stage.
    pub stage: Stage,
    /// How long, s.
    pub duration_secs: f64,
    /// The stage's control stiffness along the path for the block, N/m (default: the
    /// protocol's).
    #[serde(default)]
    pub movement_stiffness_n_per_m: Option<f64>,
    /// The stage's control stiffness across the path, N/m (default: the protocol's).
    #[serde(default)]
    pub cross_stiffness_n_per_m: Option<f64>,
    /// The force dead band of command creation for the block, N: below it the patient's force
    /// moves nothing (default: the protocol's). With a progression rule: where it starts.
    #[serde(default)]
    pub dead_band_n: Option<f64>,
    /// Assist-as-needed progression of the dead band.
    #[serde(default)]
    pub progression: Option<Progression>,
}

/// An assist-as-needed rule in the spirit of performance-based progressive therapy (Krebs et
/// al. 2003), on the force dead band — the force the patient must put into the handle before
/// the robot moves with them along the path (active-assistive and active create the command
/// from that force, seed 000 eq. 11–13): a lower dead band is more help. A movement *meets the
/// target* when its mean |error along the movement| is at most `target_error_m`; after
/// `consecutive` movements in a row that meet it, the dead band is divided by `step_factor`
/// (raised: less help); after `consecutive` in a row that miss it, multiplied by it (lowered:
/// more help); always within `[min_dead_band_n, max_dead_band_n]`. A step starts the count
/// again. `locked` keeps the dead band where it is (the therapist's hold) while the movements
/// are still judged and recorded.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Progression {
    /// The performance target: mean |error along the movement| per movement, m.
    pub target_error_m: f64,
    /// Movements in a row that make a step.
    pub consecutive: u32,
    /// The factor of a step to more help (`0 < f < 1`, the dead band multiplied by it); a
    /// step to less help divides by it.
    pub step_factor: f64,
    /// Least dead band (most help), N.
    pub min_dead_band_n: f64,
    /// Most dead band (least help), N.
    pub max_dead_band_n: f64,
    /// No steps (the movements are still judged).
    #[serde(default)]
    pub locked: bool,
}

impl Plan {
    /// Parses and validates a plan.
    ///
    /// # Errors
    /// Bad RON, or a value out of its range (the message names the block).
    pub fn from_ron(text: &str) -> Result<Self, ConfigError> {
        let p: Self = super::parse("plan", text)?;
        p.validate()?;
        Ok(p)
    }

    /// The plan's whole length, s.
    #[must_use]
    pub fn duration_secs(&self) -> f64 {
        self.blocks.iter().map(|b| b.duration_secs).sum()
    }

    /// When block `i` starts, s.
    #[must_use]
    pub fn block_start_secs(&self, i: usize) -> f64 {
        self.blocks.iter().take(i).map(|b| b.duration_secs).sum()
    }

    /// Checks every value against its documented range and the rules against their bounds.
    ///
    /// # Errors
    /// The first value out of range, its block named.
    pub fn validate(&self) -> Result<(), ConfigError> {
        const W: &str = "plan";
        check(W, "name", !self.name.trim().is_empty() && !self.name.chars().any(char::is_control), || {
            "must be a name without control characters".into()
        })?;
        check(W, "blocks", !self.blocks.is_empty() && self.blocks.len() <= 100, || {
            format!("must hold 1 to 100 blocks, got {}", self.blocks.len())
        })?;
        for (i, b) in self.blocks.iter().enumerate() {
            let in_block = |e: ConfigError| match e {
                ConfigError::Invalid { what, field, reason } => ConfigError::Invalid {
                    what,
                    field,
                    reason: format!("{reason} (block {} of {})", i + 1, self.blocks.len()),
                },
                other @ ConfigError::Parse { .. } => other,
            };
            within(W, "blocks.duration_secs", b.duration_secs).map_err(in_block)?;
            if let Some(k) = b.movement_stiffness_n_per_m {
                within(W, "blocks.movement_stiffness_n_per_m", k).map_err(in_block)?;
            }
            if let Some(k) = b.cross_stiffness_n_per_m {
                within(W, "blocks.cross_stiffness_n_per_m", k).map_err(in_block)?;
            }
            if let Some(d) = b.dead_band_n {
                within(W, "blocks.dead_band_n", d).map_err(in_block)?;
            }
            let Some(r) = b.progression else { continue };
            within(W, "progression.target_error_m", r.target_error_m).map_err(in_block)?;
            within(W, "progression.consecutive", f64::from(r.consecutive)).map_err(in_block)?;
            within(W, "progression.step_factor", r.step_factor).map_err(in_block)?;
            within(W, "progression.min_dead_band_n", r.min_dead_band_n).map_err(in_block)?;
            within(W, "progression.max_dead_band_n", r.max_dead_band_n).map_err(in_block)?;
            check(W, "progression.min_dead_band_n", r.min_dead_band_n <= r.max_dead_band_n, || {
                format!(
                    "must be at most max_dead_band_n ({}), got {} (block {})",
                    r.max_dead_band_n,
                    r.min_dead_band_n,
                    i + 1
                )
            })?;
            if let Some(d) = b.dead_band_n {
                check(W, "blocks.dead_band_n", (r.min_dead_band_n..=r.max_dead_band_n).contains(&d), || {
                    format!(
                        "must lie within the progression's bounds {}–{} N, got {d} N (block {})",
                        r.min_dead_band_n,
                        r.max_dead_band_n,
                        i + 1
                    )
                })?;
            }
            // The dead band acts where the patient's force drives the command.
            let force_driven = matches!(b.stage, Stage::ActiveAssistive | Stage::Active);
            check(W, "blocks.stage", force_driven, || {
                format!(
                    "{}: the dead band assists only where the patient's force drives the robot (active-assistive, active) (block {})",
                    b.stage.name(),
                    i + 1
                )
            })?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PLAN: &str = r#"(
        name: "tracking, assisted then active",
        blocks: [
            (stage: Passive, duration_secs: 30),
            (
                stage: ActiveAssistive,
                duration_secs: 120,
                dead_band_n: Some(3),
                progression: Some((target_error_m: 0.002, consecutive: 2, step_factor: 0.8, min_dead_band_n: 0.2, max_dead_band_n: 10)),
            ),
            (stage: Active, duration_secs: 60),
        ],
    )"#;

    #[test]
    fn the_shipped_plan_is_valid() {
        let p = Plan::from_ron(include_str!("../../../assets/plans/assist_as_needed.ron")).expect("shipped plan");
        assert!(p.blocks.iter().any(|b| b.progression.is_some()));
    }

    #[test]
    fn a_plan_reads_and_knows_its_times() {
        let p = Plan::from_ron(PLAN).expect("plan");
        assert_eq!(p.blocks.len(), 3);
        assert!((p.duration_secs() - 210.0).abs() < 1e-12);
        assert!((p.block_start_secs(2) - 150.0).abs() < 1e-12);
        assert_eq!(p.blocks[1].progression.map(|r| r.consecutive), Some(2));
    }

    #[test]
    fn bad_plans_are_refused_by_name_and_block() {
        let cases = [
            ("duration_secs: 30", "duration_secs: -1", "`blocks.duration_secs` must be"),
            ("step_factor: 0.8", "step_factor: 1.5", "`progression.step_factor` must be"),
            (
                "min_dead_band_n: 0.2",
                "min_dead_band_n: 20",
                "`progression.min_dead_band_n` must be at most max_dead_band_n",
            ),
            ("dead_band_n: Some(3)", "dead_band_n: Some(12)", "must lie within the progression's bounds"),
            ("stage: ActiveAssistive", "stage: Passive", "the dead band assists only where"),
            ("consecutive: 2", "consecutive: 0", "`progression.consecutive` must be"),
            ("name: \"tracking, assisted then active\"", "name: \" \"", "`name` must be a name"),
        ];
        for (from, to, says) in cases {
            let text = PLAN.replacen(from, to, 1);
            assert_ne!(text, PLAN, "{from}");
            let e = Plan::from_ron(&text).expect_err(to).to_string();
            assert!(e.contains(says), "{to}: {e}");
        }
        let e = Plan::from_ron(&PLAN.replacen("duration_secs: 30", "duration_secs: 0", 1)).expect_err("0").to_string();
        assert!(e.contains("(block 1 of 3)"), "{e}");
        let e = Plan::from_ron(r#"(name: "x", blocks: [])"#).expect_err("empty").to_string();
        assert!(e.contains("1 to 100 blocks"), "{e}");
        assert!(Plan::from_ron("(name: \"x\", blocks: [(stage: Passive, duration_secs: 1, extra: 1)])").is_err());
    }
}
