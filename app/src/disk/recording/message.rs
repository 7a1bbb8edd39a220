//! The sample message of format 3: the `prost` types that `build.rs` compiles from
//! `app/proto/tonus/sample.proto` (in pure Rust, no `protoc`), the descriptor set every file
//! carries as the schema of `/tonus/sample`, and the one conversion from and to [`Sample`].

use control_core::Stage;
use control_core::session::{SafetyState, Sample};
use prost::Message as _;

#[allow(clippy::all, clippy::pedantic, missing_docs, unreachable_pub)]
mod generated {
    include!(concat!(env!("OUT_DIR"), "/tonus.rs"));
}

pub use generated::Sample as SampleMessage;

/// The schema's name: the message's full protobuf name.
pub const SCHEMA_NAME: &str = "tonus.Sample";

/// The `FileDescriptorSet` of `sample.proto` (with its comments, which Foxglove shows).
pub const DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/tonus_sample.fds"));

/// The message of a sample.
#[must_use]
pub fn message(s: &Sample) -> SampleMessage {
    let stage = match s.stage {
        Stage::Passive => generated::Stage::Passive,
        Stage::ActiveAssistive => generated::Stage::ActiveAssistive,
        Stage::Active => generated::Stage::Active,
        Stage::Resistive => generated::Stage::Resistive,
        Stage::ForceTraining => generated::Stage::ForceTraining,
        Stage::Reach => generated::Stage::Reach,
    };
    let safety = match s.safety {
        SafetyState::Ok => generated::SafetyState::Ok,
        SafetyState::Tripped => generated::SafetyState::Tripped,
    };
    let f = |v: f64| v as f32;
    let p = s.pressures_pa;
    SampleMessage {
        stage: stage.into(),
        safety: safety.into(),
        target_x_m: f(s.target_m.x),
        target_y_m: f(s.target_m.y),
        command_x_m: f(s.command_m.x),
        command_y_m: f(s.command_m.y),
        tip_x_m: f(s.tip_m.x),
        tip_y_m: f(s.tip_m.y),
        tip_vx_m_per_s: f(s.tip_velocity_m_per_s.x),
        tip_vy_m_per_s: f(s.tip_velocity_m_per_s.y),
        theta1_rad: f(s.joints.theta1_rad),
        theta2_rad: f(s.joints.theta2_rad),
        force_x_n: f(s.force_n.x),
        force_y_n: f(s.force_n.y),
        p1_flexor_pa: f(p[0]),
        p1_extensor_pa: f(p[1]),
        p2_flexor_pa: f(p[2]),
        p2_extensor_pa: f(p[3]),
        p3_flexor_pa: f(p[4]),
        p3_extensor_pa: f(p[5]),
        alpha_x: f(s.alpha.x),
        alpha_y: f(s.alpha.y),
        force_reference_x_n: f(s.force_reference_n.x),
        force_reference_y_n: f(s.force_reference_n.y),
        desired_force_x_n: f(s.desired_force_n.x),
        desired_force_y_n: f(s.desired_force_n.y),
    }
}

/// A session time, s, as the messages' `log_time`: ns, to the nearest (a negative time: 0).
#[must_use]
pub fn nanos(t_secs: f64) -> u64 {
    (t_secs.max(0.0) * 1e9).round() as u64
}

/// A message's `log_time` as the sample's time, s.
#[must_use]
pub fn secs(log_time_ns: u64) -> f64 {
    log_time_ns as f64 / 1e9
}

/// Encodes `s` into `out` (cleared first); its time goes in the message's `log_time`
/// ([`nanos`]).
pub fn encode(s: &Sample, out: &mut Vec<u8>) {
    out.clear();
    // A Vec grows as needed: encoding into it cannot fail.
    let _ = message(s).encode(out);
}

/// Decodes a sample message logged at `log_time_ns`.
///
/// # Errors
/// A description of what is malformed (not protobuf, an unknown stage or safety state).
pub fn decode(bytes: &[u8], log_time_ns: u64) -> Result<Sample, String> {
    let m = SampleMessage::decode(bytes).map_err(|e| format!("not a sample message: {e}"))?;
    let stage = match generated::Stage::try_from(m.stage) {
        Ok(generated::Stage::Passive) => Stage::Passive,
        Ok(generated::Stage::ActiveAssistive) => Stage::ActiveAssistive,
        Ok(generated::Stage::Active) => Stage::Active,
        Ok(generated::Stage::Resistive) => Stage::Resistive,
        Ok(generated::Stage::ForceTraining) => Stage::ForceTraining,
        Ok(generated::Stage::Reach) => Stage::Reach,
        Ok(generated::Stage::Unspecified) | Err(_) => return Err(format!("unknown stage {}", m.stage)),
    };
    let safety = match generated::SafetyState::try_from(m.safety) {
        Ok(generated::SafetyState::Ok) => SafetyState::Ok,
        Ok(generated::SafetyState::Tripped) => SafetyState::Tripped,
        Ok(generated::SafetyState::Unspecified) | Err(_) => {
            return Err(format!("unknown safety state {}", m.safety));
        }
    };
    let v = [
        m.target_x_m,
        m.target_y_m,
        m.command_x_m,
        m.command_y_m,
        m.tip_x_m,
        m.tip_y_m,
        m.tip_vx_m_per_s,
        m.tip_vy_m_per_s,
        m.theta1_rad,
        m.theta2_rad,
        m.force_x_n,
        m.force_y_n,
        m.p1_flexor_pa,
        m.p1_extensor_pa,
        m.p2_flexor_pa,
        m.p2_extensor_pa,
        m.p3_flexor_pa,
        m.p3_extensor_pa,
        m.alpha_x,
        m.alpha_y,
        m.force_reference_x_n,
        m.force_reference_y_n,
        m.desired_force_x_n,
        m.desired_force_y_n,
    ];
    Ok(Sample::from_values(secs(log_time_ns), stage, safety, v.map(f64::from)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::disk::recording::tests::sample;

    #[test]
    fn a_sample_round_trips_time_to_the_ns_and_the_rest_as_f32() {
        let mut buf = Vec::new();
        for i in [0, 7, 11, 29, 977] {
            let s = sample(i);
            encode(&s, &mut buf);
            let back = decode(&buf, nanos(s.t_secs)).expect("decode");
            assert!((back.t_secs - s.t_secs).abs() < 1e-12, "{} {}", back.t_secs, s.t_secs);
            assert_eq!((back.stage, back.safety), (s.stage, s.safety));
            assert_eq!(back.values().map(|v| (v as f32).to_bits()), s.values().map(|v| (v as f32).to_bits()));
        }
    }

    #[test]
    fn the_field_names_are_the_csv_columns() {
        // The same names in the schema as in `tonus export --csv`: a reader maps one to the other.
        let fds = <prost_types::FileDescriptorSet as prost::Message>::decode(DESCRIPTOR_SET).expect("fds");
        let file = fds.file.iter().find(|f| f.name.as_deref() == Some("tonus/sample.proto")).expect("the file");
        assert_eq!(file.package.as_deref(), Some("tonus"));
        let msg = file.message_type.iter().find(|m| m.name.as_deref() == Some("Sample")).expect("Sample");
        let names: Vec<&str> = msg.field.iter().filter_map(|f| f.name.as_deref()).collect();
        let mut expected = vec!["stage", "safety"];
        expected.extend(Sample::VALUE_NAMES);
        assert_eq!(names, expected);
        // The CSV's first column, the time, is the message's log_time.
        assert_eq!(crate::cli::export::csv_header(), format!("t_s,{}", expected.join(",")));
    }

    #[test]
    fn unknown_codes_and_garbage_are_errors() {
        let mut m = message(&sample(3));
        m.stage = 9;
        assert!(decode(&m.encode_to_vec(), 0).expect_err("stage 9").contains("unknown stage 9"));
        let mut m = message(&sample(3));
        m.safety = 0;
        assert!(decode(&m.encode_to_vec(), 0).expect_err("safety 0").contains("safety"));
        assert!(decode(&[0xff, 0xff, 0xff], 0).is_err());
    }
}
