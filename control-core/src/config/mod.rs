//! Robot, patient and protocol configuration: RON documents, parsed and validated.
//!
//! control-core does no file IO: callers read the text and hand it to `from_ron`. The shipped
//! defaults from `assets/` are compiled in (`RobotConfig::simulator_default` and friends) so the
//! library and the binary work from any directory.

mod command;
mod laws;
mod pairing;
mod patient;
mod plan;
mod protocol;
pub mod ranges;
mod robot;

pub use command::{CommandParams, VelocityLaw};
pub use laws::{AdaptiveDamping, DampingLaw, HumanImpedance, HybridParams, LawError, Reach, ReachPhase};
pub use pairing::{KeyError, PAIRING_KEY_BYTES, PairingKey};
pub use patient::*;
pub use plan::{Block, Plan, Progression};
pub use protocol::*;
pub use robot::*;

/// A configuration that could not be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The text is not valid RON for this document type.
    #[error("cannot parse {what}: {message}")]
    Parse {
        /// Which document (robot config, patient, protocol).
        what: &'static str,
        /// The parser's message, with line and column.
        message: String,
    },
    /// A value is out of its allowed range.
    #[error("invalid {what}: `{field}` {reason}")]
    Invalid {
        /// Which document.
        what: &'static str,
        /// The offending field.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
}

/// The shipped simulator robot config (`assets/robot/simulator.ron`).
pub const SIMULATOR_ROBOT_RON: &str = include_str!("../../../assets/robot/simulator.ron");
/// The shipped seed-000 tracking protocol (`assets/protocols/seed000_tracking.ron`).
pub const SEED000_PROTOCOL_RON: &str = include_str!("../../../assets/protocols/seed000_tracking.ron");
/// The shipped virtual patient `none` (`assets/patients/none.ron`).
pub const PATIENT_NONE_RON: &str = include_str!("../../../assets/patients/none.ron");
/// The shipped virtual patient `healthy` (`assets/patients/healthy.ron`).
pub const PATIENT_HEALTHY_RON: &str = include_str!("../../../assets/patients/healthy.ron");
/// The shipped virtual patient `impaired` (`assets/patients/impaired.ron`).
pub const PATIENT_IMPAIRED_RON: &str = include_str!("../../../assets/patients/impaired.ron");

fn check(
    what: &'static str,
    field: &'static str,
    ok: bool,
    reason: impl FnOnce() -> String,
) -> Result<(), ConfigError> {
    if ok { Ok(()) } else { Err(ConfigError::Invalid { what, field, reason: reason() }) }
}

/// Checks `v` against the documented range of `field` in the document `what` (see
/// [`ranges`]).
fn within(what: &'static str, field: &'static str, v: f64) -> Result<(), ConfigError> {
    // The document's name is its source's (`Source::name`): one spelling of each.
    let sources = [ranges::Source::Robot, ranges::Source::Patient, ranges::Source::Protocol, ranges::Source::Plan];
    let Some(range) = sources.into_iter().find(|s| s.name() == what).and_then(|s| ranges::range(s, field)) else {
        return Err(ConfigError::Invalid { what, field, reason: "has no documented range (a bug in Tonus)".into() });
    };
    check(what, field, range.contains(v), || range.refusal(v))
}

fn parse<T: serde::de::DeserializeOwned>(what: &'static str, text: &str) -> Result<T, ConfigError> {
    ron::from_str(text).map_err(|e| ConfigError::Parse { what, message: e.to_string() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_configs_are_valid() {
        RobotConfig::from_ron(SIMULATOR_ROBOT_RON).expect("robot");
        Protocol::from_ron(SEED000_PROTOCOL_RON).expect("protocol");
        for name in ["none", "healthy", "impaired"] {
            PatientConfig::builtin(name).expect(name);
        }
    }

    #[test]
    fn bad_values_are_named() {
        let text = SIMULATOR_ROBOT_RON.replace("l1_m: 0.30", "l1_m: -0.30");
        let err = RobotConfig::from_ron(&text).expect_err("negative length");
        assert!(err.to_string().contains("arm.l1_m"), "{err}");
        let err = RobotConfig::from_ron("RobotConfig(").expect_err("garbage");
        assert!(matches!(err, ConfigError::Parse { .. }));
        let err = PatientConfig::builtin("zombie").expect_err("unknown");
        assert!(err.to_string().contains("zombie"));
    }
}
