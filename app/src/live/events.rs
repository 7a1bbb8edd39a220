//! The session's event log, built from what the control thread reports (`LoopEvent`s): stage
//! changes with the stiffness in force, parameter edits, pauses, trips and resets. Shared by
//! `tonus run` and the GUI; the text is made here, outside the control tick.

use control_core::model::stage::{Stage, StageStiffnessTable};
use control_core::runtime::{LoopEvent, Param};
use control_core::session::{Event, EventKind};

/// The events of one session, in order.
#[derive(Clone, Debug)]
pub struct EventLog {
    events: Vec<Event>,
    /// Events already handed to the recorder.
    taken: usize,
    stage: Stage,
    stiffness: StageStiffnessTable,
    ramp_secs: f64,
}

impl EventLog {
    /// A log that starts with `Started` in `stage`, with the protocol's stage stiffness.
    #[must_use]
    pub fn new(stage: Stage, stiffness: StageStiffnessTable, ramp_secs: f64) -> Self {
        Self { events: vec![Event { t_secs: 0.0, kind: EventKind::Started }], taken: 0, stage, stiffness, ramp_secs }
    }

    /// Adds what the loop reported.
    pub fn push(&mut self, e: &LoopEvent) {
        let event = match *e {
            LoopEvent::StageChanged { at_secs, stage } => {
                let s = self.stiffness.get(stage);
                let kind = EventKind::StageChange {
                    from: self.stage,
                    to: stage,
                    movement_n_per_m: s.movement_n_per_m,
                    cross_n_per_m: s.cross_n_per_m,
                    ramp_secs: self.ramp_secs,
                };
                self.stage = stage;
                Event { t_secs: at_secs, kind }
            }
            LoopEvent::Tripped(t) => Event {
                t_secs: t.at_secs,
                kind: EventKind::Trip { cause: t.cause().name().into(), detail: t.detail() },
            },
            LoopEvent::Reset { at_secs } => note(at_secs, "trip reset"),
            LoopEvent::Paused { at_secs } => note(at_secs, "paused"),
            LoopEvent::Resumed { at_secs } => note(at_secs, "resumed"),
            LoopEvent::Approach(change) => Event::of_approach(change),
            LoopEvent::ParameterChanged { at_secs, param, value } => {
                match param {
                    Param::MovementStiffness(s) => self.stiffness.get_mut(s).movement_n_per_m = value,
                    Param::CrossStiffness(s) => self.stiffness.get_mut(s).cross_n_per_m = value,
                    Param::MechStiffness
                    | Param::VMax
                    | Param::DeadBand
                    | Param::ForceLaw(_)
                    | Param::AdaptiveDamping(_) => {}
                }
                Event { t_secs: at_secs, kind: EventKind::ParameterEdit { name: param.name(), value } }
            }
        };
        self.events.push(event);
    }

    /// Adds a therapist note.
    pub fn note(&mut self, at_secs: f64, text: &str) {
        self.events.push(note(at_secs, text));
    }

    /// The events so far.
    #[must_use]
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// The events not handed out yet (to be recorded now), oldest first.
    pub fn take_new(&mut self) -> Vec<Event> {
        let new = self.events[self.taken..].to_vec();
        self.taken = self.events.len();
        new
    }

    /// Adds `Ended` at `at_secs`.
    pub fn end(&mut self, at_secs: f64, reason: &str) {
        self.events.push(Event { t_secs: at_secs, kind: EventKind::Ended { reason: reason.into() } });
    }
}

fn note(at_secs: f64, text: &str) -> Event {
    Event { t_secs: at_secs, kind: EventKind::Note { text: text.into() } }
}

#[cfg(test)]
mod tests {
    use super::*;
    use control_core::config::Protocol;

    #[test]
    fn stage_changes_carry_the_edited_stiffness() {
        let p = Protocol::seed000();
        let mut log = EventLog::new(Stage::Passive, p.stage_stiffness, 1.0);
        log.push(&LoopEvent::ParameterChanged {
            at_secs: 1.0,
            param: Param::MovementStiffness(Stage::Active),
            value: 123.0,
        });
        log.push(&LoopEvent::StageChanged { at_secs: 2.0, stage: Stage::Active });
        log.end(3.0, "stopped");
        let events = log.take_new();
        assert_eq!(events.len(), 4);
        assert!(matches!(&events[1].kind, EventKind::ParameterEdit { name, value }
            if name == "active.movement_n_per_m" && (*value - 123.0).abs() < 1e-12));
        assert!(matches!(events[2].kind, EventKind::StageChange { from: Stage::Passive, to: Stage::Active,
            movement_n_per_m, .. } if (movement_n_per_m - 123.0).abs() < 1e-12));
        assert!(matches!(&events[3].kind, EventKind::Ended { reason } if reason == "stopped"));
    }
}
