//! A device for tests: commands copied to states (after `ros2_control`'s mock hardware).

use crate::device::{Device, DeviceError, DeviceFrame, LifecycleState, Transition};
use crate::model::kinematics::JointAngles;

/// A device for tests: whatever is written shows up as the measured pressures, the joints
/// and force are set by the test.
#[derive(Clone, Debug, PartialEq)]
pub struct MockDevice {
    state: LifecycleState,
    /// Frame returned by the next reads (its `seq` is advanced on each read).
    pub frame: DeviceFrame,
    /// When false, `read` returns no fresh frame.
    pub delivering: bool,
    /// Last pressures written.
    pub written_pa: Option<[f64; 6]>,
    /// Number of writes.
    pub writes: u64,
}

impl MockDevice {
    /// A mock at `joints`, no force.
    #[must_use]
    pub fn new(joints: JointAngles) -> Self {
        Self {
            state: LifecycleState::Unconfigured,
            frame: DeviceFrame { joints, ..DeviceFrame::default() },
            delivering: true,
            written_pa: None,
            writes: 0,
        }
    }
}

impl Device for MockDevice {
    fn name(&self) -> String {
        "mock".into()
    }
    fn state(&self) -> LifecycleState {
        self.state
    }
    fn enter(&mut self, transition: Transition) {
        self.state = transition.to();
    }
    fn read(&mut self, now_secs: f64) -> Result<Option<DeviceFrame>, DeviceError> {
        if !self.delivering {
            return Ok(None);
        }
        self.frame.seq += 1;
        self.frame.t_secs = now_secs;
        Ok(Some(self.frame))
    }
    fn write(&mut self, pressures_pa: &[f64; 6], _now_secs: f64) -> Result<(), DeviceError> {
        if self.state != LifecycleState::Active {
            return Err(DeviceError::NotActive);
        }
        self.written_pa = Some(*pressures_pa);
        self.frame.pressures_pa = *pressures_pa;
        self.writes += 1;
        Ok(())
    }
}
