//! One control tick, shared by the headless runner (simulated clock) and the real-time control
//! thread: read the device → safety check → controller → write the device, and the sample of
//! it. Nothing here allocates, locks or logs.

use crate::control::controller::{ControlInput, ControlOutput, Controller};
use crate::device::{Device, DeviceFrame, PatientCue, VirtualPatientControl};
use crate::model::math::Vec2;
use crate::model::stage::Stage;
use crate::runtime::safety::{Motion, SafetySupervisor, Trip};
use crate::runtime::sample::{SafetyState, Sample};

/// What one tick did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickOutcome {
    /// The sample of this tick.
    pub sample: Sample,
    /// A trip that happened in this tick (a latched one is not repeated).
    pub new_trip: Option<Trip>,
    /// Whether a fresh frame came from the device.
    pub fresh: bool,
}

/// The device, the controller and the supervisor, stepped together.
#[derive(Debug)]
pub struct TickCore<D: Device> {
    device: D,
    controller: Controller,
    safety: SafetySupervisor,
    dt_secs: f64,
    last_written_pa: Option<[f64; 6]>,
    last_frame: DeviceFrame,
    /// The device time of the last fresh frame, s: the next one's step is the time between.
    last_frame_secs: Option<f64>,
    /// The tip of the last sample and its time, for the velocity of ticks the controller skips.
    last_sample_tip: Option<(Vec2, f64)>,
    device_errors: u64,
    /// How stage changes and pauses reach a virtual patient behind the device (the
    /// simulator's), if there is one: a hook beside the device, not part of [`Device`].
    patient: Option<fn(&mut D, PatientCue)>,
    /// The virtual patient was last told an approach is under way.
    patient_approaching: bool,
}

impl<D: Device> TickCore<D> {
    /// Steps `device` with `controller` under `safety`, every `dt_secs`. A device with a
    /// virtual patient is told nothing unless [`TickCore::with_virtual_patient`] is called.
    pub fn new(device: D, controller: Controller, safety: SafetySupervisor, dt_secs: f64) -> Self {
        Self {
            device,
            controller,
            safety,
            dt_secs,
            last_written_pa: None,
            last_frame: DeviceFrame::default(),
            last_frame_secs: None,
            last_sample_tip: None,
            device_errors: 0,
            patient: None,
            patient_approaching: false,
        }
    }

    /// The device.
    pub const fn device(&self) -> &D {
        &self.device
    }

    /// The device, mutably (lifecycle calls outside the tick).
    pub const fn device_mut(&mut self) -> &mut D {
        &mut self.device
    }

    /// The controller, mutably (parameter edits between ticks).
    pub const fn controller_mut(&mut self) -> &mut Controller {
        &mut self.controller
    }

    /// The controller.
    pub const fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The controller's output of the last tick (held while there is no fresh frame or the
    /// supervisor is tripped).
    pub const fn output(&self) -> &ControlOutput {
        self.controller.output()
    }

    /// The supervisor.
    pub const fn safety(&self) -> &SafetySupervisor {
        &self.safety
    }

    /// The supervisor, mutably (emergency stop, reset, heartbeats).
    pub const fn safety_mut(&mut self) -> &mut SafetySupervisor {
        &mut self.safety
    }

    /// Device calls that returned an error.
    pub const fn device_errors(&self) -> u64 {
        self.device_errors
    }

    /// Clears a latched trip (the explicit reset) and restarts the control bumplessly from
    /// where the arm is now (see [`Controller::restart_from`]): while tripped the controller
    /// did not run, and the arm went where the compliant safe state and the patient let it.
    /// Nothing happens when nothing is tripped.
    pub fn reset(&mut self, now_secs: f64) {
        if self.safety.tripped().is_none() {
            return;
        }
        self.safety.reset(now_secs);
        let tip = self.controller.arm().pose(self.last_frame.joints).tip_m;
        self.controller.restart_from(tip, self.last_frame.force_n);
    }

    /// Pauses or resumes the exercise: the controller holds its command and the target stops
    /// (also the simulator's, for its virtual patient). The supervisor keeps watching.
    pub fn set_paused(&mut self, paused: bool) {
        self.controller.set_paused(paused);
        self.tell_patient(PatientCue::Paused(paused));
    }

    /// Sets force training's path, desired force and law when the controller accepts them
    /// (see [`Controller::set_force_training`]), and shows them to a virtual patient.
    ///
    /// # Errors
    /// The controller's refusal: a desired force over the cap, a value out of its range.
    pub fn set_force_training(&mut self, ft: crate::config::ForceTraining) -> Result<(), crate::config::LawError> {
        self.controller.set_force_training(ft)?;
        self.tell_patient(PatientCue::ForceTraining(ft));
        Ok(())
    }

    /// Changes stage (bumpless).
    pub fn set_stage(&mut self, stage: Stage) {
        self.controller.set_stage(stage);
        self.tell_patient(PatientCue::Stage(stage));
    }

    /// Shows a virtual patient the point an approach is at, each tick of it, and its end.
    fn tell_patient_approach(&mut self) {
        let out = self.controller.output();
        // The approach's own path: not the command, which also carries the fading hold of
        // where the command was (see `Controller`'s approach).
        let at = out.approach.map(|a| {
            let (position_m, velocity_m_per_s) = a.state();
            crate::model::trajectory::TargetState { position_m, velocity_m_per_s }
        });
        if at.is_some() || self.patient_approaching {
            self.patient_approaching = at.is_some();
            self.tell_patient(PatientCue::Approach(at));
        }
    }

    fn tell_patient(&mut self, cue: PatientCue) {
        if let Some(tell) = self.patient {
            tell(&mut self.device, cue);
        }
    }

    /// One tick at loop time `now_secs`, `lateness_secs` after its deadline.
    pub fn tick(&mut self, now_secs: f64, lateness_secs: f64) -> TickOutcome {
        let was_tripped = self.safety.tripped().is_some();
        let frame = self.device.read(now_secs).unwrap_or_else(|_| {
            self.device_errors += 1;
            None
        });
        let out = self.controller.output();
        let motion = Motion { command_m: out.command.position_m, target_m: out.target.position_m };
        let pose = frame.map(|f| self.controller.arm().pose(f.joints));
        let checked = frame.as_ref().zip(pose.map(|p| p.tip_m));
        let check = self
            .safety
            .check_timing(now_secs, lateness_secs)
            .and_then(|()| self.safety.check_frame(now_secs, checked, self.last_written_pa.as_ref(), motion));
        let step_secs = frame.map_or(self.dt_secs, |f| self.frame_step_secs(f.t_secs));
        if let Some(f) = frame {
            self.last_frame = f;
        }
        let running = check.is_ok();
        let pressures = match (check, frame, pose) {
            (Ok(()), Some(f), Some(pose)) => {
                let input = ControlInput { t_secs: f.t_secs, joints: f.joints, force_n: f.force_n };
                self.controller.step_with_pose(&input, &pose, step_secs);
                self.tell_patient_approach();
                self.controller.output().pressure.pressures_pa
            }
            // No fresh frame yet within the link timeout: hold the last command.
            (Ok(()), _, _) => self.last_written_pa.unwrap_or_else(|| self.safety.safe_pressures_pa()),
            (Err(_), _, _) => self.safety.safe_pressures_pa(),
        };
        if self.device.write(&pressures, now_secs).is_err() {
            self.device_errors += 1;
        }
        self.last_written_pa = Some(pressures);
        let tripped = self.safety.tripped();
        let sample = self.sample(now_secs, running, pose.map(|p| p.tip_m));
        TickOutcome { sample, new_trip: if was_tripped { None } else { tripped }, fresh: frame.is_some() }
    }

    /// The time a fresh frame stamped `t_secs` (device time) covers since the fresh frame
    /// before it, s: the step the controller integrates, filters and differentiates over.
    ///
    /// On a steady link that is the period. After a stall — of this loop (the pacer skipped
    /// periods), of the device, or of the link (ticks without a fresh frame) — the frame is
    /// further on: the world moved for that long under the last command, and the controller
    /// must take the whole time, or its admittances fall behind their paths (over the link
    /// 11-36 % of the ticks had no fresh frame: force training's admittance ran that much slow
    /// and its hand hung about 30 mm behind the circle) and it reads the stall's displacement
    /// over one period as the hand's velocity (50 times too fast: a damping force step). The
    /// period when the time is within a thousandth of it (the simulator's
    /// frames, their rounding), when it is not a positive finite time (the first frame, a
    /// device clock that went back), and at most the link timeout: a longer gap is a silence
    /// the supervisor answers, or a device clock that jumped.
    fn frame_step_secs(&mut self, t_secs: f64) -> f64 {
        let gap = self.last_frame_secs.map_or(f64::NAN, |last| t_secs - last);
        self.last_frame_secs = Some(t_secs);
        if gap.is_finite() && gap > 0.0 && (gap - self.dt_secs).abs() > 1e-3 * self.dt_secs {
            gap.min(self.safety.link_timeout_secs().max(self.dt_secs))
        } else {
            self.dt_secs
        }
    }

    /// The sample of a tick at `now_secs`, in which the controller ran or not; `measured_tip_m`
    /// is the tip of a fresh frame's joints.
    fn sample(&mut self, now_secs: f64, running: bool, measured_tip_m: Option<Vec2>) -> Sample {
        let out = self.controller.output();
        let f = self.last_frame;
        // The controller's tip and velocity are this tick's when it ran (held over a tick
        // without a fresh frame); while tripped it does not run, and the arm still moves: then
        // the sample takes the tip from the measured joints and the velocity as the raw
        // difference of those tips.
        let (tip_m, tip_velocity_m_per_s) = if running {
            (out.tip_m, out.tip_velocity_m_per_s)
        } else {
            let tip = measured_tip_m.unwrap_or_else(|| self.controller.arm().pose(f.joints).tip_m);
            let v = self.last_sample_tip.map_or(Vec2::zeros(), |(last, t)| {
                if now_secs > t { (tip - last) * (1.0 / (now_secs - t)) } else { Vec2::zeros() }
            });
            (tip, v)
        };
        self.last_sample_tip = Some((tip_m, now_secs));
        Sample {
            t_secs: now_secs,
            stage: out.stage,
            safety: if self.safety.tripped().is_some() { SafetyState::Tripped } else { SafetyState::Ok },
            target_m: out.target.position_m,
            command_m: out.command.position_m,
            tip_m,
            tip_velocity_m_per_s,
            joints: f.joints,
            force_n: f.force_n,
            pressures_pa: f.pressures_pa,
            alpha: out.hybrid.alpha,
            force_reference_n: out.hybrid.force_reference_n,
            desired_force_n: out.hybrid.desired_force_n,
        }
    }
}

impl<D: Device + VirtualPatientControl> TickCore<D> {
    /// The core that also tells the device's virtual patient (the simulator's) the stage
    /// changes and pauses, as a therapist tells a real patient.
    #[must_use]
    pub fn with_virtual_patient(mut self) -> Self {
        let tell: fn(&mut D, PatientCue) = D::tell_patient;
        self.patient = Some(tell);
        self
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{PatientConfig, Protocol, RobotConfig};
    use crate::device::{Fault, FaultKind};
    use crate::model::stage::Stage;
    use crate::session::runner::SessionSetup;

    /// A force-training core on the simulator, ticked every 1 ms for 2 s; then the loop stalls
    /// `stall_secs` (the simulator catches up at the next write, as the world moves on) and
    /// ticks on. What the controller took for the tip velocity on the tick of the frame after
    /// the stall, and the tip's true mean velocity over the stall, m/s.
    fn velocity_after_a_stall(stall_secs: f64) -> (f64, f64) {
        let setup = SessionSetup {
            robot: RobotConfig::simulator_default(),
            // On the circle from the start (no approach): the hand moves with it at 2 s.
            protocol: Protocol { no_approach: true, ..Protocol::seed000() },
            patient: PatientConfig::builtin("healthy").expect("patient"),
            stage: Stage::ForceTraining,
            duration_secs: 10.0,
            seed: 3,
            patient_pseudonym: "P-tick".into(),
            faults: Vec::new(),
        };
        let mut core = setup.sim_core().expect("core");
        let mut now = 0.0;
        for k in 0..2000_u32 {
            now = f64::from(k) * 0.001;
            core.tick(now, 0.0);
        }
        // The frame read in the stalled tick is the one the last write stepped to (1 ms on);
        // its write steps the world through the stall, and the next tick reads that: its frame
        // is `stall_secs` after the one before.
        let stalled = now + 0.001 + stall_secs;
        let before = core.tick(stalled, stall_secs).sample.tip_m;
        let after = core.tick(stalled + 0.001, 0.0).sample;
        let true_mean = (after.tip_m - before).norm() / stall_secs;
        (after.tip_velocity_m_per_s.norm(), true_mean)
    }

    #[test]
    fn the_frame_after_a_stall_is_one_step_over_the_whole_stall() {
        // Steady: one period per frame, the velocity the controller takes is the tip's.
        let (steady, truth) = velocity_after_a_stall(0.001);
        assert!((steady - truth).abs() < 0.1 * truth, "{steady} vs {truth} m/s");
        // After 50 ms the frame has moved 50 ms on: over one 1 ms step (as before) the
        // controller took 9 times the tip's true mean velocity, 2.20 m/s against 0.24, and
        // its damping pushed against that; over the stall's own length the 30 Hz filter
        // passes the true one through (α = 1 − e^(−2π·30·0.05) = 0.9999).
        let (v, truth) = velocity_after_a_stall(0.05);
        assert!(truth > 0.05, "the hand moves on the circle: {truth} m/s");
        assert!((v - truth).abs() < 0.05 * truth, "{v} m/s taken, {truth} m/s true");
    }

    #[test]
    fn a_tick_before_the_first_frame_records_the_session_stage() {
        // No frame at all (the link drops from the start): the controller has not run, and
        // the sample still names the stage (it read passive, the default: a segment list
        // without force training first).
        let setup = SessionSetup {
            robot: RobotConfig::simulator_default(),
            protocol: Protocol::seed000(),
            patient: PatientConfig::builtin("healthy").expect("patient"),
            stage: Stage::ForceTraining,
            duration_secs: 1.0,
            seed: 1,
            patient_pseudonym: "P-tick".into(),
            faults: vec![Fault { kind: FaultKind::LinkDrop, at_secs: 0.0 }],
        };
        let mut core = setup.sim_core().expect("core");
        let out = core.tick(0.0, 0.0);
        assert!(!out.fresh);
        assert_eq!(out.sample.stage, Stage::ForceTraining);
    }
}
