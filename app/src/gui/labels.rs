//! Names the therapist reads, shared by the panels, the parameter controls and the metrics.

use control_core::model::stage::Stage;

/// The stage's name as the therapist reads it.
#[must_use]
pub const fn stage_title(s: Stage) -> &'static str {
    match s {
        Stage::Passive => "Passive",
        Stage::ActiveAssistive => "Active-assistive",
        Stage::Active => "Active",
        Stage::Resistive => "Resistive",
        Stage::ForceTraining => "Force training",
        Stage::Reach => "Reach",
    }
}

/// A stage's name short enough for the metrics table.
#[must_use]
pub const fn short_stage_title(s: Stage) -> &'static str {
    match s {
        Stage::ActiveAssistive => "Act.-assist.",
        Stage::ForceTraining => "Force train.",
        other => stage_title(other),
    }
}

/// Muscle names for the pressure plot legend.
pub const MUSCLE_NAMES: [&str; 6] = ["shoulder+", "shoulder-", "elbow+", "elbow-", "bi-art.+", "bi-art.-"];
