//! How the console starts: the device, the configs, the patient and where sessions go.

use crate::live::DeviceChoice;
use control_core::config::{Plan, Protocol, RobotConfig};
use std::path::PathBuf;

/// How the console starts.
#[derive(Clone, Debug)]
pub struct GuiConfig {
    /// The robot.
    pub device: DeviceChoice,
    /// Its config.
    pub robot: RobotConfig,
    /// The protocol to start from.
    pub protocol: Protocol,
    /// Virtual patient (simulator only): `none`, `healthy`, `impaired`.
    pub patient: String,
    /// Simulator seed.
    pub seed: u64,
    /// Patient pseudonym.
    pub pseudonym: String,
    /// Where sessions are saved.
    pub sessions_dir: PathBuf,
    /// The data folder (`--data`): sessions are saved in its `sessions/` (then `sessions_dir`)
    /// and registered in its index when their files are closed.
    pub data_dir: Option<PathBuf>,
    /// A plan to offer first and choose (`--plan FILE`): its label and the plan.
    pub plan: Option<(String, Plan)>,
}

impl GuiConfig {
    /// The simulator with a healthy virtual patient, the seed-000 protocol, saving to `sessions/`.
    #[must_use]
    pub fn simulator() -> Self {
        Self {
            device: DeviceChoice::Simulator,
            robot: RobotConfig::simulator_default(),
            protocol: Protocol::seed000(),
            patient: "healthy".into(),
            seed: 1,
            pseudonym: "P-000".into(),
            sessions_dir: PathBuf::from("sessions"),
            data_dir: None,
            plan: None,
        }
    }
}
