//! Devices behind a lifecycle (SPEC §5, after the hardware interface of `ros2_control`):
//! `configure → activate → deactivate` ([`LifecycleAction`], checked by [`transition`]; a
//! backend only stores the state of a checked [`Transition`], so no caller can skip a step);
//! `read` and `write` return errors; motion only when active. Backends: [`SimDevice`] (the
//! simulator in process, with fault injection; its virtual patient hears stage changes and
//! pauses through [`VirtualPatientControl`], which is not part of [`Device`]), [`MockDevice`]
//! (commands copied to states, for tests), and the UDP device link in [`link`].

pub mod link;
pub mod mock;
pub mod sim_device;

pub use mock::MockDevice;
pub use sim_device::{
    FORCE_SPIKE_SECS, Fault, FaultKind, PatientCue, STUCK_VALVE_INDEX, SimDevice, VirtualPatientControl,
};

use crate::config::RobotConfig;
use crate::model::kinematics::JointAngles;
use crate::model::math::Vec2;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Where a device is in its lifecycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum LifecycleState {
    /// Created, not configured.
    Unconfigured,
    /// Configured, valves closed: no motion.
    Inactive,
    /// Active: valves follow the commands.
    Active,
}

/// A step of the lifecycle: what a caller asks of a device.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum LifecycleAction {
    /// Load the robot config (limits, watchdog): `Unconfigured`/`Inactive` → `Inactive`.
    Configure,
    /// Open the valves to the commands: `Inactive` → `Active`.
    Activate,
    /// Close the valves to the commands (safe pressures): `Active` → `Inactive`.
    Deactivate,
}

impl LifecycleAction {
    /// The action's name (`configure`).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Configure => "configure",
            Self::Activate => "activate",
            Self::Deactivate => "deactivate",
        }
    }
}

impl fmt::Display for LifecycleAction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A lifecycle transition that was checked against the table of [`transition`]. Only the
/// lifecycle methods of [`Device`] make one and hand it to [`Device::enter`]: no caller can
/// move a device to a state without going through them:
///
/// ```compile_fail,E0451
/// use control_core::device::{LifecycleState, Transition};
/// let skip = Transition { to: LifecycleState::Active }; // private field: refused
/// ```
#[derive(Debug, PartialEq, Eq)]
pub struct Transition {
    to: LifecycleState,
}

impl Transition {
    /// Checks `action` from `state`.
    fn checked(state: LifecycleState, action: LifecycleAction) -> Result<Self, DeviceError> {
        transition(state, action).map(|to| Self { to })
    }

    /// The state the transition leads to.
    #[must_use]
    pub const fn to(&self) -> LifecycleState {
        self.to
    }
}

/// One frame of measurements from a device.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DeviceFrame {
    /// Sequence number; a device never repeats one.
    pub seq: u64,
    /// Device time of the measurement, s.
    pub t_secs: f64,
    /// Encoder joint angles.
    pub joints: JointAngles,
    /// Handle force, N.
    pub force_n: Vec2,
    /// Muscle pressures `[1+, 1−, 2+, 2−, 3+, 3−]`, Pa.
    pub pressures_pa: [f64; 6],
    /// The lowest and highest valve command per muscle, Pa, that the device applied between
    /// its previous frame read and this one — when it says which commands it applied (the UDP
    /// link does, by echoing the command sequence number; a late command is then not mistaken
    /// for a valve fault). `None`: the last command written was applied at once, as the
    /// in-process simulator does.
    pub command_range_pa: Option<[[f64; 6]; 2]>,
    /// The device says it is in its own safe state (its watchdog heard no valid command in
    /// time), in this frame or one since the previous read. Never set by the in-process
    /// simulator.
    pub device_safe_state: bool,
}

/// Frame accounting of a device link.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinkStats {
    /// Datagrams dropped as malformed (bad length, version, checksum).
    pub bad_packets: u64,
    /// Frames missing from the sequence.
    pub lost_frames: u64,
    /// Datagrams dropped for a missing or wrong pairing tag.
    #[serde(default)]
    pub unauthenticated: u64,
    /// Frames dropped for a sequence number not newer than the last (late, repeated or
    /// replayed).
    #[serde(default)]
    pub replayed: u64,
}

/// What went wrong with a device.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DeviceError {
    /// A lifecycle transition that is not allowed from the present state.
    #[error("cannot {action} a device that is {state:?}")]
    Lifecycle {
        /// What was asked.
        action: LifecycleAction,
        /// Where the device was.
        state: LifecycleState,
    },
    /// Motion commands need an active device.
    #[error("the device is not active")]
    NotActive,
    /// The device or link failed.
    #[error("device failure: {0}")]
    Failure(String),
    /// The link to the device could not be opened: no answer, a refusal, another protocol.
    #[error("{0}")]
    Connect(String),
}

/// A robot, real or simulated.
pub trait Device {
    /// Name for the GUI and the session (`simulator`, `udp://…`, `mock`).
    fn name(&self) -> String;
    /// Present lifecycle state.
    fn state(&self) -> LifecycleState;
    /// Takes the state of a checked transition (the backend stores `transition.to()`). Only
    /// the lifecycle methods below call it: nothing else can make a [`Transition`].
    fn enter(&mut self, transition: Transition);
    /// Loads the robot config into the device (limits, watchdog) — no motion.
    ///
    /// # Errors
    /// When the device refuses the config or is not `Unconfigured`/`Inactive`.
    fn configure(&mut self, _robot: &RobotConfig) -> Result<(), DeviceError> {
        self.enter(Transition::checked(self.state(), LifecycleAction::Configure)?);
        Ok(())
    }
    /// Opens the valves to the commands.
    ///
    /// # Errors
    /// When not configured.
    fn activate(&mut self) -> Result<(), DeviceError> {
        self.enter(Transition::checked(self.state(), LifecycleAction::Activate)?);
        Ok(())
    }
    /// Closes the valves to the commands (safe pressures), then runs [`Device::on_deactivate`].
    ///
    /// # Errors
    /// When not active, or what `on_deactivate` returns.
    fn deactivate(&mut self) -> Result<(), DeviceError> {
        self.enter(Transition::checked(self.state(), LifecycleAction::Deactivate)?);
        self.on_deactivate()
    }
    /// What the backend does when it is deactivated (nothing by default).
    ///
    /// # Errors
    /// A device or link failure.
    fn on_deactivate(&mut self) -> Result<(), DeviceError> {
        Ok(())
    }
    /// The freshest frame, or `None` when no new frame arrived since the last read.
    ///
    /// # Errors
    /// On a device or link failure.
    fn read(&mut self, now_secs: f64) -> Result<Option<DeviceFrame>, DeviceError>;
    /// Sends valve commands, Pa.
    ///
    /// # Errors
    /// [`DeviceError::NotActive`] unless active; link failures.
    fn write(&mut self, pressures_pa: &[f64; 6], now_secs: f64) -> Result<(), DeviceError>;
    /// Link accounting (zero for in-process devices).
    fn link_stats(&self) -> LinkStats {
        LinkStats::default()
    }
}

/// Checks a lifecycle transition shared by every backend.
///
/// # Errors
/// [`DeviceError::Lifecycle`] when `action` is not allowed from `state`.
pub const fn transition(state: LifecycleState, action: LifecycleAction) -> Result<LifecycleState, DeviceError> {
    match (action, state) {
        (LifecycleAction::Configure, LifecycleState::Unconfigured | LifecycleState::Inactive)
        | (LifecycleAction::Deactivate, LifecycleState::Active) => Ok(LifecycleState::Inactive),
        (LifecycleAction::Activate, LifecycleState::Inactive) => Ok(LifecycleState::Active),
        _ => Err(DeviceError::Lifecycle { action, state }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::float_cmp)]
    fn lifecycle_allows_only_the_documented_transitions() {
        let robot = RobotConfig::simulator_default();
        let mut d = MockDevice::new(JointAngles::new(0.0, 1.5));
        assert_eq!(d.write(&[0.0; 6], 0.0), Err(DeviceError::NotActive));
        assert!(d.activate().is_err(), "activate before configure");
        assert_eq!(
            d.activate().expect_err("unconfigured").to_string(),
            "cannot activate a device that is Unconfigured"
        );
        d.configure(&robot).expect("configure");
        assert_eq!(d.write(&[1.0; 6], 0.0), Err(DeviceError::NotActive), "no motion while inactive");
        d.activate().expect("activate");
        d.write(&[1.0; 6], 0.0).expect("write");
        assert_eq!(d.read(0.001).expect("read").expect("frame").pressures_pa, [1.0; 6]);
        d.deactivate().expect("deactivate");
        assert!(d.deactivate().is_err());
        assert_eq!(d.state(), LifecycleState::Inactive);
    }
}
