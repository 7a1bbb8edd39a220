//! Replay of a saved session in the console: the same views as live (workspace, ellipses,
//! plots, metrics) driven by the recorded samples, with a timeline (stage-change and trip
//! markers, notes), play/pause, speed 0.25×–8× and scrubbing.

use control_core::Mat2;
use control_core::model::stage::stage_stiffness_matrix;
use control_core::session::{EventKind, Session};
use std::path::PathBuf;

/// Playback speeds offered.
pub const SPEEDS: [f64; 6] = [0.25, 0.5, 1.0, 2.0, 4.0, 8.0];

/// A marker on the timeline.
#[derive(Clone, Debug, PartialEq)]
pub struct Marker {
    /// Time, s.
    pub t_secs: f64,
    /// What happened.
    pub text: String,
    /// A safety trip (drawn red) rather than a stage change or a note.
    pub trip: bool,
}

/// A session being replayed.
pub struct Replay {
    /// The file.
    pub file: PathBuf,
    /// The recording.
    pub session: Session,
    /// Playback position, s (sample time).
    pub t_secs: f64,
    /// Playing (else paused).
    pub playing: bool,
    /// Speed factor.
    pub speed: f64,
    /// Index of the next sample to show.
    pub next: usize,
    /// Stage changes, trips and notes.
    pub markers: Vec<Marker>,
    /// The clinical metrics of the recording's whole movements (scored once, at open).
    pub movements: Vec<control_core::session::movement::MovementMetrics>,
}

impl Replay {
    /// A replay of `session` from `file`, paused at the start... and playing.
    #[must_use]
    pub fn new(file: PathBuf, session: Session) -> Self {
        let markers = session
            .events
            .iter()
            .filter_map(|e| {
                let (text, trip) = match &e.kind {
                    EventKind::StageChange { to, .. } => (format!("stage: {to}"), false),
                    EventKind::Trip { cause, detail } => (format!("trip {cause}: {detail}"), true),
                    EventKind::Note { text } => (format!("note: {}", crate::text::printable(text)), false),
                    EventKind::ParameterEdit { name, value } => (format!("{name} = {value}"), false),
                    EventKind::Assessment { stiffness_n_per_m: k, .. } => (
                        format!(
                            "assessment: K [[{:.0}, {:.0}], [{:.0}, {:.0}]] N/m",
                            k[0][0], k[0][1], k[1][0], k[1][1]
                        ),
                        false,
                    ),
                    EventKind::ApproachStarted { stage, duration_secs, .. } => {
                        (format!("approach to the {stage} path ({duration_secs:.1} s)"), false)
                    }
                    EventKind::Started | EventKind::Ended { .. } | EventKind::ApproachEnded { .. } => return None,
                };
                Some(Marker { t_secs: e.t_secs, text, trip })
            })
            .collect();
        let t0 = session.samples.first().map_or(0.0, |s| s.t_secs);
        let movements = control_core::session::movement::movement_metrics(
            &session.samples,
            session.header.protocol.trajectory.movement_dir(),
            session.header.dt_secs,
        );
        Self { file, session, t_secs: t0, playing: true, speed: 1.0, next: 0, markers, movements }
    }

    /// Time of the first and last sample, s.
    #[must_use]
    pub fn span_secs(&self) -> (f64, f64) {
        let s = &self.session.samples;
        (s.first().map_or(0.0, |x| x.t_secs), s.last().map_or(0.0, |x| x.t_secs))
    }

    /// Index of the first sample later than `t_secs`.
    #[must_use]
    pub fn index_after(&self, t_secs: f64) -> usize {
        self.session.samples.partition_point(|s| s.t_secs <= t_secs)
    }

    /// The control stiffness in force at sample `i` (the stage's, from the protocol).
    #[must_use]
    pub fn control_stiffness(&self, i: usize) -> Mat2 {
        let p = &self.session.header.protocol;
        let stage = self.session.samples.get(i).map_or(self.session.header.initial_stage, |s| s.stage);
        stage_stiffness_matrix(p.stage_stiffness.get(stage), p.trajectory.direction_rad)
    }

    /// The events with text up to the playback position (notes, trips, changes), newest last.
    #[must_use]
    pub fn markers_so_far(&self) -> Vec<&Marker> {
        self.markers.iter().filter(|m| m.t_secs <= self.t_secs).collect()
    }
}
