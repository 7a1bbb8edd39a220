//! What the therapist asks for, as values: the views return [`Action`]s, and the console's one
//! handler (`TherapistApp::apply`) applies them to the session (like rerun's `SystemCommand`s
//! sent to one handler).

use super::notice::Refusal;
use control_core::Vec2;
use control_core::config::{AdaptiveDamping, CommandParams, ForceTraining, Reach};
use control_core::model::stage::{DirectionalStiffness, Stage};
use control_core::model::trajectory::Trajectory;
use std::path::PathBuf;

/// One thing the therapist asked for.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// Start a session.
    Start,
    /// Pause or resume the running session.
    TogglePause,
    /// Stop the running session and save it.
    Stop,
    /// Select a stage (at once in a running session, else for the next one).
    SelectStage(Stage),
    /// The emergency stop.
    EmergencyStop,
    /// The confirmed reset of a trip or emergency stop.
    ConfirmReset,
    /// A note for the running session's record.
    AddNote(String),
    /// Open or close the patient window.
    ShowPatientWindow(bool),
    /// Run an impedance assessment.
    Assess(AssessRequest),
    /// A replay's action.
    Replay(ReplayAction),
    /// A plan's action.
    Plan(PlanAction),
    /// A data folder's action.
    Patient(PatientAction),
    /// An edited setting.
    Edit(Edit),
    /// A view's own check refused what was typed: shown as an error notice.
    Refused(Refusal),
}

/// The impedance assessment asked for: where, and how many rounds of the eight pulses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AssessRequest {
    /// The posture to hold, m.
    pub posture_m: Vec2,
    /// Rounds of the eight pulses.
    pub rounds: u32,
}

/// What the therapist does with a replay.
#[derive(Clone, Debug, PartialEq)]
pub enum ReplayAction {
    /// Open a saved session.
    Open(PathBuf),
    /// Close the replay.
    Close,
    /// Play or pause.
    TogglePlay,
    /// Set the speed factor.
    Speed(f64),
    /// Move to a time, s.
    Seek(f64),
}

/// What the therapist does with a plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlanAction {
    /// Choose a plan for the next session (`None`: stages by hand).
    Choose(Option<usize>),
    /// Skip the block under way.
    Skip,
    /// Extend the block under way, s.
    Extend(f64),
    /// Take the session over by hand.
    TakeOver,
}

/// What the therapist does in the data folder.
#[derive(Clone, Debug, PartialEq)]
pub enum PatientAction {
    /// Read the patients again and show the picker.
    Change,
    /// Choose a patient by pseudonym.
    Choose(String),
    /// Add a patient (and choose them).
    Add(NewPatient),
    /// Open or close the progress view.
    ShowProgress(bool),
}

/// A patient as typed into the picker.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct NewPatient {
    /// The pseudonym (trimmed when added).
    pub pseudonym: String,
    /// The affected side, when known.
    pub side: Option<crate::disk::registry::AffectedSide>,
    /// Free notes.
    pub notes: String,
}

/// When an edited setting takes effect.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Applies {
    /// At once in the running session too (and recorded).
    Live,
    /// From the next session.
    NextSession,
}

/// An edited setting.
#[derive(Clone, Debug, PartialEq)]
pub enum Edit {
    /// A stage's stiffness (live).
    StageStiffness(Stage, DirectionalStiffness),
    /// The mechanical stiffness, N/m (live; refused when the muscles cannot realise it).
    MechStiffness(f64),
    /// `v_max` and the dead band (live).
    Command(CommandParams),
    /// Adaptive damping (live; refused when infeasible).
    AdaptiveDamping(AdaptiveDamping),
    /// Force training (refused above its cap).
    ForceTraining(ForceTraining, Applies),
    /// The reach stage (next session; refused when infeasible).
    Reach(Reach),
    /// The path (next session).
    Trajectory(Trajectory),
    /// The session duration, s (next session).
    DurationSecs(f64),
    /// The virtual patient (next session).
    VirtualPatient(String),
}
