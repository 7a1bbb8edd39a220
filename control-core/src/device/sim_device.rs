//! The simulator as a device, with fault injection (SPEC §5, issue 3).

use crate::config::RobotConfig;
use crate::device::{Device, DeviceError, DeviceFrame, LifecycleState, Transition};
use crate::model::kinematics::JointAngles;
use crate::model::math::Vec2;
use crate::model::stage::Stage;
use crate::sim::Simulator;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Faults that can be injected into the simulator (SPEC §5, issue 3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum FaultKind {
    /// The handle force reads twice the force limit for 50 ms → `force_limit`.
    ForceSpike,
    /// The force sensor reads NaN from then on → `sensor_invalid`.
    SensorNan,
    /// The encoders freeze while the arm moves → `sensor_invalid`.
    EncoderStuck,
    /// The shoulder flexor valve jams fully open; the muscle fills toward the supply pressure
    /// and leaves its commanded pressure → `pressure_limit`.
    ValveStuck,
    /// The device stops delivering frames → `device_link_lost`.
    LinkDrop,
}

impl FaultKind {
    /// All kinds.
    pub const ALL: [Self; 5] =
        [Self::ForceSpike, Self::SensorNan, Self::EncoderStuck, Self::ValveStuck, Self::LinkDrop];

    /// Command-line name (`force-spike`).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::ForceSpike => "force-spike",
            Self::SensorNan => "sensor-nan",
            Self::EncoderStuck => "encoder-stuck",
            Self::ValveStuck => "valve-stuck",
            Self::LinkDrop => "link-drop",
        }
    }
}

impl fmt::Display for FaultKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for FaultKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| {
            format!(
                "unknown fault '{s}' (expected one of: force-spike, sensor-nan, encoder-stuck, valve-stuck, link-drop)"
            )
        })
    }
}

/// A fault at a time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    /// What.
    pub kind: FaultKind,
    /// When, s of device time.
    pub at_secs: f64,
}

impl FromStr for Fault {
    type Err = String;
    /// Parses `KIND@SECS`, e.g. `force-spike@2.5`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (kind, at) = s.split_once('@').ok_or_else(|| format!("expected KIND@SECONDS, got '{s}'"))?;
        let range = crate::config::ranges::range(crate::config::ranges::Source::CommandLine, "--fault")
            .ok_or_else(|| "the fault time has no documented range".to_owned())?;
        let at_secs = range.parse(at).map_err(|e| format!("fault time {e}"))?;
        Ok(Self { kind: kind.parse()?, at_secs })
    }
}

/// Length of an injected force spike, s.
pub const FORCE_SPIKE_SECS: f64 = 0.05;
/// Valve that `valve-stuck` jams (shoulder flexor).
pub const STUCK_VALVE_INDEX: usize = 0;

/// The simulator as a device, stepped to the time of each `write`, with fault injection.
#[derive(Debug)]
pub struct SimDevice {
    sim: Simulator,
    state: LifecycleState,
    faults: Vec<Fault>,
    force_limit_n: f64,
    safe_pressure_pa: f64,
    seq: u64,
    frozen_joints: Option<JointAngles>,
    valve_jammed: bool,
}

/// Longest physics catch-up after a stall of the caller, s: the world keeps moving while the
/// loop is late, up to this much.
const MAX_CATCH_UP_SECS: f64 = 1.0;

impl SimDevice {
    /// Wraps a simulator; `faults` fire at their device times.
    #[must_use]
    pub fn new(sim: Simulator, robot: &RobotConfig, faults: Vec<Fault>) -> Self {
        Self {
            sim,
            state: LifecycleState::Unconfigured,
            faults,
            force_limit_n: robot.safety.force_limit_n,
            safe_pressure_pa: robot.safety.safe_pressure_pa,
            seq: 0,
            frozen_joints: None,
            valve_jammed: false,
        }
    }

    /// The wrapped simulator.
    #[must_use]
    pub const fn simulator(&self) -> &Simulator {
        &self.sim
    }

    /// The wrapped simulator, mutably (instructing the virtual patient).
    pub const fn simulator_mut(&mut self) -> &mut Simulator {
        &mut self.sim
    }

    fn active_fault(&self, kind: FaultKind, t: f64) -> Option<&Fault> {
        self.faults.iter().find(|f| f.kind == kind && t >= f.at_secs)
    }
}

/// What the therapist tells the patient during a session: the stage changed, or the exercise
/// was paused or resumed. A real patient hears it from the therapist and a real robot has no
/// part in it, so it is not part of [`Device`]; the simulator's virtual patient hears it
/// through [`VirtualPatientControl`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PatientCue {
    /// The therapist changed the stage.
    Stage(Stage),
    /// The exercise was paused (`true`: the target stops) or resumed (`false`).
    Paused(bool),
    /// The force-training path or desired force changed (what the patient's screen shows).
    ForceTraining(crate::config::ForceTraining),
    /// The robot brings the hand to the stage's path (`Some`: the point it is on now, which
    /// the patient is asked to let the robot guide them to and so follows), or has done so
    /// (`None`): the stage's own course starts now.
    Approach(Option<crate::model::trajectory::TargetState>),
}

/// A device with a virtual patient behind it, who is told what a therapist would tell a real
/// one.
pub trait VirtualPatientControl {
    /// Tells the virtual patient `cue`.
    fn tell_patient(&mut self, cue: PatientCue);
}

impl VirtualPatientControl for SimDevice {
    fn tell_patient(&mut self, cue: PatientCue) {
        match cue {
            PatientCue::Stage(stage) => self.sim.instruct_patient(stage),
            PatientCue::Paused(paused) => self.sim.set_target_paused(paused),
            PatientCue::ForceTraining(ft) => self.sim.set_force_training(ft),
            PatientCue::Approach(at) => self.sim.set_approach(at),
        }
    }
}

impl Device for SimDevice {
    fn name(&self) -> String {
        "simulator".into()
    }

    fn state(&self) -> LifecycleState {
        self.state
    }

    fn enter(&mut self, transition: Transition) {
        self.state = transition.to();
    }

    fn on_deactivate(&mut self) -> Result<(), DeviceError> {
        self.sim.write([self.safe_pressure_pa; 6]);
        Ok(())
    }

    fn read(&mut self, _now_secs: f64) -> Result<Option<DeviceFrame>, DeviceError> {
        let f = self.sim.read();
        let t = f.t_secs;
        if self.active_fault(FaultKind::LinkDrop, t).is_some() {
            return Ok(None);
        }
        self.seq += 1;
        let mut frame = DeviceFrame {
            seq: self.seq,
            t_secs: t,
            joints: f.joints,
            force_n: f.force_n,
            pressures_pa: f.pressures_pa,
            command_range_pa: None,
            device_safe_state: false,
        };
        if let Some(spike) = self.active_fault(FaultKind::ForceSpike, t)
            && t < spike.at_secs + FORCE_SPIKE_SECS
        {
            frame.force_n = Vec2::new(2.0 * self.force_limit_n, 0.0);
        }
        if self.active_fault(FaultKind::SensorNan, t).is_some() {
            frame.force_n = Vec2::new(f64::NAN, f64::NAN);
        }
        if self.active_fault(FaultKind::EncoderStuck, t).is_some() {
            frame.joints = *self.frozen_joints.get_or_insert(frame.joints);
        }
        Ok(Some(frame))
    }

    fn write(&mut self, pressures_pa: &[f64; 6], now_secs: f64) -> Result<(), DeviceError> {
        if self.state != LifecycleState::Active {
            return Err(DeviceError::NotActive);
        }
        self.sim.write(*pressures_pa);
        if !self.valve_jammed && self.active_fault(FaultKind::ValveStuck, self.sim.t_secs()).is_some() {
            self.sim.jam_valve_open(STUCK_VALVE_INDEX);
            self.valve_jammed = true;
        }
        // One period per write; after a stall of the caller, catch the world up to `now`.
        let dt = self.sim.dt_secs();
        let target = now_secs.min(self.sim.t_secs() + MAX_CATCH_UP_SECS);
        self.sim.step();
        while self.sim.t_secs() + 0.5 * dt < target {
            self.sim.step();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_parse_with_their_names() {
        let f: Fault = "encoder-stuck@2.5".parse().expect("parse");
        assert_eq!(f, Fault { kind: FaultKind::EncoderStuck, at_secs: 2.5 });
        assert!("melt@1".parse::<Fault>().expect_err("unknown").contains("melt"));
        assert!("force-spike".parse::<Fault>().is_err());
        assert!("force-spike@-1".parse::<Fault>().is_err());
    }
}
