//! The manifest as the session file's own types: what a reader needs of a session (the robot,
//! the protocol, the virtual patient, the device, seed, faults, start time and software
//! version), in structs that belong to the file, not to the controller — converted from and to
//! the internal configs here and nowhere else.
//!
//! Why: the internal configs change as Tonus grows. Were the file to serialise them directly,
//! a field added to `RobotConfig` would make every older file unreadable unless someone
//! remembered a serde default. Here the file's structs change only on purpose:
//! - a field added to an internal config is a compile error in the `From<…>` below, which is
//!   where the value for older files (that never had it) is chosen;
//! - a field the file gains later is an `Option` or `#[serde(default)]`, so older files read;
//! - fields a newer Tonus wrote that this one does not know are ignored (no
//!   `deny_unknown_fields`), so newer files read too.
//!
//! The names and shapes are those format 2 wrote (its manifest was the session header in RON),
//! so one set of types reads both formats. The pairing key of a robot config is never written
//! (a session file is shared; the key is a secret).

use control_core::session::SessionHeader;
use serde::{Deserialize, Serialize};

/// A struct of the file whose fields are the internal struct's, one to one (numbers and arrays
/// of numbers): the mirror, and the conversions both ways. A field added to the internal struct
/// is a compile error here; give it its value for older files in `defaults { field: value }`.
macro_rules! mirror {
    ($(#[$doc:meta])* $name:ident = $internal:ty { $($field:ident: $ty:ty),* $(,)? }
     $(defaults { $($new:ident: $value:expr),* $(,)? })?) => {
        $(#[$doc])*
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
        pub struct $name {
            $(#[allow(missing_docs)] pub $field: $ty),*
        }
        impl From<&$internal> for $name {
            fn from(c: &$internal) -> Self {
                Self { $($field: c.$field),* }
            }
        }
        impl From<$name> for $internal {
            fn from(m: $name) -> Self {
                Self { $($field: m.$field,)* $($($new: $value),*)? }
            }
        }
    };
}

mod force;
mod kinds;
mod patient;
mod protocol;
mod robot;

pub use force::{Circle, ForceProfile, ForceTraining, Hybrid};
pub use kinds::{ElbowBranch, Fault, FaultKind, Stage, Xy};
pub use patient::{Effort, Focus, HoldArm, JointImpedance, Patient};
pub use protocol::{
    AdaptiveDamping, Command, Directional, Human, Protocol, Reach, ReachDamping, Resistive, StageStiffness, Trajectory,
    VelocityLaw,
};
pub use robot::{
    Arm, Feedback, Links, Muscles, PressureMap, Robot, Safety, Sensors, StiffnessRange, Timing, Workspace,
};

/// The manifest of a session file (format 2 and 3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Format version of the file.
    pub format_version: u32,
    /// Version of the software that wrote it.
    pub software_version: String,
    /// Patient pseudonym (never a name).
    pub patient_pseudonym: String,
    /// Device the session ran on (`simulator`, `udp://…`).
    pub device: String,
    /// Robot config in force.
    pub robot: Robot,
    /// Protocol in force.
    pub protocol: Protocol,
    /// Virtual patient (simulator only).
    #[serde(default)]
    pub patient: Option<Patient>,
    /// Random seed (simulator only).
    pub seed: u64,
    /// Stage at the start.
    pub initial_stage: Stage,
    /// Planned duration, s.
    pub duration_secs: f64,
    /// Control period, s.
    pub dt_secs: f64,
    /// Wall-clock start, seconds since 1970 (none for a simulated session without one).
    #[serde(default)]
    pub started_unix_secs: Option<u64>,
    /// Faults injected into the simulator.
    #[serde(default)]
    pub faults: Vec<Fault>,
}

impl From<&SessionHeader> for Manifest {
    fn from(h: &SessionHeader) -> Self {
        Self {
            format_version: h.format_version,
            software_version: h.software_version.clone(),
            patient_pseudonym: h.patient_pseudonym.clone(),
            device: h.device.clone(),
            robot: Robot::from(&h.robot),
            protocol: Protocol::from(&h.protocol),
            patient: h.patient.as_ref().map(Patient::from),
            seed: h.seed,
            initial_stage: h.initial_stage.into(),
            duration_secs: h.duration_secs,
            dt_secs: h.dt_secs,
            started_unix_secs: h.started_unix_secs,
            faults: h.faults.iter().map(|f| Fault { kind: f.kind.into(), at_secs: f.at_secs }).collect(),
        }
    }
}

impl From<Manifest> for SessionHeader {
    fn from(m: Manifest) -> Self {
        Self {
            format_version: m.format_version,
            software_version: m.software_version,
            patient_pseudonym: m.patient_pseudonym,
            device: m.device,
            robot: m.robot.into(),
            protocol: m.protocol.into(),
            patient: m.patient.map(Into::into),
            seed: m.seed,
            initial_stage: m.initial_stage.into(),
            duration_secs: m.duration_secs,
            dt_secs: m.dt_secs,
            started_unix_secs: m.started_unix_secs,
            faults: m
                .faults
                .into_iter()
                .map(|f| control_core::device::Fault { kind: f.kind.into(), at_secs: f.at_secs })
                .collect(),
        }
    }
}

/// The manifest of `header` as the file's RON.
///
/// # Errors
/// When RON cannot write it (it always can: plain data).
pub fn to_ron(header: &SessionHeader) -> Result<String, ron::Error> {
    ron::ser::to_string_pretty(&Manifest::from(header), ron::ser::PrettyConfig::default())
}

/// The session header of a manifest's RON (format 2 or 3), checked.
///
/// # Errors
/// A description of what does not parse or is out of range.
pub fn from_ron(text: &str) -> Result<SessionHeader, String> {
    let m: Manifest = ron::from_str(text).map_err(|e| e.to_string())?;
    let h = SessionHeader::from(m);
    h.validate().map_err(|e| e.to_string())?;
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::*;
    use control_core::config as cfg;

    fn header() -> SessionHeader {
        let mut h = control_core::session::runner::SessionSetup {
            robot: cfg::RobotConfig::simulator_default(),
            protocol: cfg::Protocol::seed000(),
            patient: cfg::PatientConfig::builtin("impaired").expect("patient"),
            stage: control_core::Stage::Resistive,
            duration_secs: 3.0,
            seed: 11,
            patient_pseudonym: "P-m".into(),
            faults: vec!["valve-stuck@1.5".parse().expect("fault")],
        }
        .header();
        h.started_unix_secs = Some(1_797_000_000);
        h
    }

    #[test]
    fn a_header_round_trips_through_the_files_types() {
        let h = header();
        assert_eq!(from_ron(&to_ron(&h).expect("ron")).expect("back"), h);
    }

    #[test]
    fn a_period_that_is_not_the_robots_is_refused() {
        // Found by the review: dt 1e-12 s passed and made the C3D export plan 10^12 frames a
        // second, aborting on memory.
        let text = to_ron(&header()).expect("ron").replacen("dt_secs: 0.001", "dt_secs: 0.000000000001", 1);
        let e = from_ron(&text).expect_err("dt 1e-12");
        assert!(e.contains("bad timing") && e.contains("1000 Hz"), "{e}");
    }

    #[test]
    fn a_huge_number_in_a_manifest_is_named_in_few_characters() {
        // Issue 23: messages printed 300-digit numbers.
        let text = to_ron(&header()).expect("ron").replacen("duration_secs: 3.0", "duration_secs: 1e300", 1);
        let e = from_ron(&text).expect_err("a duration of 1e300 s");
        assert!(e.contains("duration 1e300 s") && e.len() < 120, "{e}");
    }

    #[test]
    fn the_pairing_key_is_never_written() {
        let mut h = header();
        h.robot.pairing_key = Some(cfg::PairingKey::from_hex(&"ab".repeat(32)).expect("key"));
        let text = to_ron(&h).expect("ron");
        assert!(!text.contains("pairing") && !text.contains("abab"), "{text}");
        assert_eq!(from_ron(&text).expect("back").robot.pairing_key, None);
    }

    /// The manifest as the internal header writes it: what format 2 wrote.
    fn as_format_2_wrote_it(h: &SessionHeader) -> String {
        ron::ser::to_string_pretty(h, ron::ser::PrettyConfig::default()).expect("ron")
    }

    #[test]
    fn the_manifest_of_format_2_reads_with_the_same_types() {
        let h = header();
        assert_eq!(from_ron(&as_format_2_wrote_it(&h)).expect("format 2"), h);
    }

    #[test]
    fn a_field_added_by_a_newer_tonus_or_missing_in_an_older_file_reads() {
        let h = header();
        let text = to_ron(&h).expect("ron");
        // A newer Tonus added a field to the robot config and one to the manifest: this one
        // reads the file, without them.
        let newer = text
            .replacen("rate_hz:", "valve_model: Some((order: 2, delay_secs: 0.004)),\n    rate_hz:", 1)
            .replacen("seed:", "plan_id: 17,\n    seed:", 1);
        assert_ne!(newer, text);
        assert_eq!(from_ron(&newer).expect("a newer file"), h);
        // An older file, written before the stuck-hand limit and the start time and faults were
        // recorded: read with the values Tonus used then.
        let older: String = text
            .lines()
            .filter(|l| !l.contains("stuck_hand_force_n") && !l.contains("started_unix_secs"))
            .collect::<Vec<_>>()
            .join("\n");
        let older = older.replace(
            // `faults: [ … ],` to its comma.
            &text[text.find("faults:").expect("faults")..=text.rfind("],").expect("end") + 1],
            "",
        );
        let back = from_ron(&older).expect("an older file");
        assert!((back.robot.safety.stuck_hand_force_n - 0.5).abs() < f64::EPSILON);
        assert_eq!(back.started_unix_secs, None);
        assert!(back.faults.is_empty());
    }
}
