//! The session's actions on a replay: open a saved session, close it, play or pause, change
//! the speed, seek, and the per-frame advance that feeds the views with the recorded samples.

use super::{Mode, Session, TRACE_CAPACITY};
use crate::gui::action::ReplayAction;
use crate::gui::notice::{Outcome, refuse};
use crate::gui::replay::Replay;

impl Session {
    /// A replay's action.
    ///
    /// # Errors
    /// Opening while a live session runs, or a file that cannot be read.
    pub fn replay_action(&mut self, a: ReplayAction) -> Outcome {
        match a {
            ReplayAction::Open(path) => return self.open_replay(&path),
            ReplayAction::Close => self.close_replay(),
            ReplayAction::TogglePlay => {
                if let Mode::Replay(r) = &mut self.mode {
                    r.playing = !r.playing;
                }
            }
            ReplayAction::Speed(speed) => {
                if let Mode::Replay(r) = &mut self.mode {
                    r.speed = speed.clamp(0.25, 8.0);
                }
            }
            ReplayAction::Seek(t_secs) => self.seek(t_secs),
        }
        Ok(())
    }

    /// Opens a saved session for replay (refused while a live session runs).
    fn open_replay(&mut self, path: &std::path::Path) -> Outcome {
        if self.is_running() {
            return refuse("Stop the live session before opening a recording.");
        }
        match crate::disk::files::load_session(path) {
            Ok(session) => {
                let dir = session.header.protocol.trajectory.movement_dir();
                self.clear_views(dir, session.header.dt_secs);
                self.last = None;
                self.protocol = session.header.protocol.clone();
                self.inform(format!("Replaying {}", path.display()));
                self.mode = Mode::Replay(Box::new(Replay::new(path.to_owned(), session)));
                Ok(())
            }
            Err(e) => refuse(format!("Cannot open: {e:#}")),
        }
    }

    /// Closes the replay; the console is ready for a live session again.
    pub(super) fn close_replay(&mut self) {
        if self.replay().is_some() {
            self.mode = Mode::Idle;
        }
        self.last = None;
        self.protocol = self.cfg.protocol.clone();
        self.clear_views(self.protocol.trajectory.movement_dir(), 1.0 / self.cfg.robot.rate_hz);
    }

    /// Takes the replay out (the console is idle until it is put back).
    fn take_replay(&mut self) -> Option<Box<Replay>> {
        match std::mem::replace(&mut self.mode, Mode::Idle) {
            Mode::Replay(r) => Some(r),
            other => {
                self.mode = other;
                None
            }
        }
    }

    /// Moves the replay to `t_secs`; the views show the data up to there.
    fn seek(&mut self, t_secs: f64) {
        let Some(mut r) = self.take_replay() else { return };
        let (t0, t1) = r.span_secs();
        let t = t_secs.clamp(t0, t1);
        if t < r.t_secs {
            let dir = r.session.header.protocol.trajectory.movement_dir();
            self.clear_views(dir, r.session.header.dt_secs);
            let upto = r.index_after(t);
            let from = r.index_after(t - TRACE_CAPACITY as f64 * r.session.header.dt_secs);
            for s in &r.session.samples[..from] {
                self.metrics.push(s);
            }
            for (i, s) in r.session.samples[from..upto].iter().enumerate() {
                self.push_recorded(s, i);
            }
            r.next = upto;
        }
        r.t_secs = t;
        self.mode = Mode::Replay(r);
        self.replay_logic(0.0);
    }

    /// Advances the replay by `dt_secs` of wall time and feeds the views.
    pub fn replay_logic(&mut self, dt_secs: f64) {
        let Some(mut r) = self.take_replay() else { return };
        let (_, end) = r.span_secs();
        if r.playing {
            r.t_secs = (r.t_secs + dt_secs * r.speed).min(end);
            if r.t_secs >= end {
                r.playing = false;
            }
        }
        let upto = r.index_after(r.t_secs);
        for i in r.next..upto {
            let s = r.session.samples[i];
            self.push_recorded(&s, i);
        }
        r.next = r.next.max(upto);
        if upto > 0 {
            let s = r.session.samples[upto - 1];
            let k = r.control_stiffness(upto - 1);
            self.set_last_recorded(&s, k, r.session.header.protocol.mech_stiffness_n_per_m);
        }
        self.mode = Mode::Replay(r);
    }
}
