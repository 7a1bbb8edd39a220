//! One control tick, shared by the headless runner (simulated clock) and the real-time control
//! thread: read the device → safety check → controller → write the device, and the sample of
//! it. Nothing here allocates, locks or logs.

use crate::control::controller::{ControlInput, ControlOutput, Controller};
use crate::control::stage::Stage;
use crate::device::{Device, DeviceFrame, PatientCue, VirtualPatientControl};
use crate::model::math::Vec2;
use crate::runtime::safety::{Motion, SafetySupervisor, Trip};
use crate::session::{SafetyState, Sample};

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
    pub fn set_force_training(&mut self, ft: crate::config::ForceTraining) -> Result<(), String> {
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
        if let Some(f) = frame {
            self.last_frame = f;
        }
        let running = check.is_ok();
        let pressures = match (check, frame, pose) {
            (Ok(()), Some(f), Some(pose)) => {
                let input = ControlInput { t_secs: f.t_secs, joints: f.joints, force_n: f.force_n };
                self.controller.step_with_pose(&input, &pose, self.dt_secs);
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
