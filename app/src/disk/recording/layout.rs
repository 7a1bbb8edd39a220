//! The names and numbers of the session file's layout (see the module's documentation): the
//! versions, the topics and metadata records, how often chunks close and the file is synced,
//! and the events' JSON Schema.

use std::time::Duration;

/// The format version written.
pub const FORMAT_VERSION: u32 = control_core::session::FORMAT_VERSION;
/// The format versions read.
pub const READS: [u32; 2] = [2, 3];
/// Ticks per chunk at most.
pub const CHUNK_SAMPLES: usize = 100;
/// A chunk is closed at least this often (wall time), however few samples it holds.
pub const FLUSH_EVERY: Duration = Duration::from_millis(100);
/// The file is synced to disk at least this often.
pub const SYNC_EVERY: Duration = Duration::from_secs(1);

/// Format 3's sample topic.
pub(super) const SAMPLE_TOPIC: &str = "/tonus/sample";
/// Format 2's sample-block topic.
pub(super) const SAMPLE_BLOCKS_TOPIC: &str = "/tonus/samples";
pub(super) const EVENTS_TOPIC: &str = "/tonus/events";
pub(super) const LOG_TOPIC: &str = "/tonus/log";
pub(super) const SCENE_TOPIC: &str = "/tonus/scene";
pub(super) const MANIFEST: &str = "tonus.manifest";
/// The manifest's copy, written right after it (files since 2026-12-15; older ones have none).
pub(super) const MANIFEST_COPY: &str = "tonus.manifest.copy";
pub(super) const SUMMARY: &str = "tonus.summary";

/// The JSON Schema of the events' messages (`serde_json` of `control_core::session::Event`).
/// Written for Foxglove's schema reader, which takes objects, arrays and plain types (and
/// `oneOf` only for numeric enums): `kind` is an object with one key, the kind, except the
/// start, which is the string `"Started"`.
pub(super) const EVENT_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "tonus.Event",
  "description": "Something that happened during a Tonus session besides the samples.",
  "type": "object",
  "required": ["t_secs", "kind"],
  "properties": {
    "t_secs": { "type": "number", "description": "Time since the session started, s" },
    "kind": {
      "type": "object",
      "description": "What happened: an object with one key, the kind (the start is the string \"Started\")",
      "properties": {
        "StageChange": {
          "type": "object", "description": "A stage change, with the new stage's parameters",
          "properties": {
            "from": { "type": "string" }, "to": { "type": "string" },
            "movement_n_per_m": { "type": "number" }, "cross_n_per_m": { "type": "number" },
            "ramp_secs": { "type": "number" } } },
        "ParameterEdit": {
          "type": "object", "description": "A parameter edited (SI units)",
          "properties": { "name": { "type": "string" }, "value": { "type": "number" } } },
        "Trip": {
          "type": "object", "description": "A safety trip",
          "properties": { "cause": { "type": "string" }, "detail": { "type": "string" } } },
        "Note": {
          "type": "object", "description": "A therapist note",
          "properties": { "text": { "type": "string" } } },
        "Assessment": {
          "type": "object", "description": "An impedance assessment at a held posture (matrices by rows; SI units)",
          "properties": {
            "posture_m": { "type": "array", "items": { "type": "number" } },
            "from_secs": { "type": "number" }, "to_secs": { "type": "number" },
            "mass_kg": { "type": "array", "items": { "type": "array", "items": { "type": "number" } } },
            "damping_ns_per_m": { "type": "array", "items": { "type": "array", "items": { "type": "number" } } },
            "stiffness_n_per_m": { "type": "array", "items": { "type": "array", "items": { "type": "number" } } },
            "r_squared": { "type": "number" }, "residual_rms_n": { "type": "number" } } },
        "ApproachStarted": {
          "type": "object", "description": "The robot began bringing the hand to the stage's path (minimum jerk, at most the approach speed; the stage's clock holds)",
          "properties": {
            "stage": { "type": "string" },
            "from_m": { "type": "array", "items": { "type": "number" } },
            "to_m": { "type": "array", "items": { "type": "number" } },
            "duration_secs": { "type": "number" } } },
        "ApproachEnded": {
          "type": "object", "description": "The approach ended (completed: on the path; else cut short)",
          "properties": {
            "stage": { "type": "string" },
            "at_m": { "type": "array", "items": { "type": "number" } },
            "elapsed_secs": { "type": "number" }, "completed": { "type": "boolean" } } },
        "Ended": {
          "type": "object", "description": "The session ended",
          "properties": { "reason": { "type": "string" } } }
      }
    }
  }
}"#;
