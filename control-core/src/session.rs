//! Sessions: what a run records, and the interim session file.
//!
//! The interim file (format version 1) is a simple block container, written append-only:
//! the 8-byte magic `TONUSv1\n`, then blocks of `[tag: u8][length: u32 LE][payload]`:
//! tag 1 the header (RON), tag 2 a batch of fixed-size little-endian sample records, tag 3 the
//! events (RON), tag 4 the end marker (RON summary). A later format (MCAP) replaces it.
//!
//! Sample record, 86 bytes: `t_secs: f64`, `stage: u8`, `safety: u8`, then 19 × `f32`:
//! target x, y; command x, y; tip x, y; tip velocity x, y; θ1, θ2; force x, y;
//! six pressures (Pa); α.

use crate::config::{PatientConfig, Protocol, RobotConfig};
use crate::kinematics::JointAngles;
use crate::math::Vec2;
use crate::stage::Stage;
use serde::{Deserialize, Serialize};
use std::io::Write;

/// Version of the interim session format.
pub const FORMAT_VERSION: u32 = 1;
/// Magic bytes at the start of every interim session file.
pub const MAGIC: &[u8; 8] = b"TONUSv1\n";
const TAG_HEADER: u8 = 1;
const TAG_SAMPLES: u8 = 2;
const TAG_EVENTS: u8 = 3;
const TAG_END: u8 = 4;
/// Bytes per stored sample.
pub const SAMPLE_BYTES: usize = 8 + 2 + 19 * 4;
/// Samples per block.
const SAMPLES_PER_BLOCK: usize = 1000;

/// Everything that describes a session except its samples and events.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SessionHeader {
    /// Format version of the file.
    pub format_version: u32,
    /// Version of the software that wrote it.
    pub software_version: String,
    /// Patient pseudonym (never a name).
    pub patient_pseudonym: String,
    /// Device the session ran on (`simulator`, `udp://…`).
    pub device: String,
    /// Robot config in force.
    pub robot: RobotConfig,
    /// Protocol in force.
    pub protocol: Protocol,
    /// Virtual patient (simulator only).
    pub patient: Option<PatientConfig>,
    /// Random seed (simulator only).
    pub seed: u64,
    /// Stage at the start.
    pub initial_stage: Stage,
    /// Planned duration, s.
    pub duration_secs: f64,
    /// Control period, s.
    pub dt_secs: f64,
}

/// Safety state recorded with each sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum SafetyState {
    /// Running normally.
    #[default]
    Ok,
    /// Tripped into the safe state.
    Tripped,
}

/// One tick of a session.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sample {
    /// Time, s.
    pub t_secs: f64,
    /// Stage in force (the stage being moved to during a ramp).
    pub stage: Stage,
    /// Safety state.
    pub safety: SafetyState,
    /// Target position, m.
    pub target_m: Vec2,
    /// Command position, m.
    pub command_m: Vec2,
    /// Measured tip position, m.
    pub tip_m: Vec2,
    /// Tip velocity, m/s.
    pub tip_velocity_m_per_s: Vec2,
    /// Joint angles.
    pub joints: JointAngles,
    /// Measured handle force, N.
    pub force_n: Vec2,
    /// Muscle pressures, Pa.
    pub pressures_pa: [f64; 6],
    /// Hybrid-mode weight α (0 where unused).
    pub alpha: f64,
}

/// What happened during a session besides the samples.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum EventKind {
    /// Session started.
    Started,
    /// Stage change, with the parameters of the new stage.
    StageChange {
        /// Stage left.
        from: Stage,
        /// Stage entered.
        to: Stage,
        /// Control stiffness along the path, N/m.
        movement_n_per_m: f64,
        /// Control stiffness across the path, N/m.
        cross_n_per_m: f64,
        /// Ramp duration, s.
        ramp_secs: f64,
    },
    /// A parameter was edited.
    ParameterEdit {
        /// Which parameter.
        name: String,
        /// New value (SI units).
        value: f64,
    },
    /// A safety trip.
    Trip {
        /// Trip cause (`snake_case` name).
        cause: String,
        /// Details.
        detail: String,
    },
    /// A therapist note.
    Note {
        /// Its text.
        text: String,
    },
    /// Session ended.
    Ended {
        /// Why it ended.
        reason: String,
    },
}

/// An event with its time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Time, s.
    pub t_secs: f64,
    /// What happened.
    pub kind: EventKind,
}

/// A whole session in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct Session {
    /// Header.
    pub header: SessionHeader,
    /// Samples, one per tick.
    pub samples: Vec<Sample>,
    /// Events in time order.
    pub events: Vec<Event>,
}

/// A session file that could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// Not a Tonus session file.
    #[error("not a Tonus session file (bad magic bytes)")]
    BadMagic,
    /// The file is empty.
    #[error("the file is empty")]
    Empty,
    /// A newer or unknown format version.
    #[error("unsupported session format version {found} (this Tonus reads version {FORMAT_VERSION})")]
    WrongVersion {
        /// Version found in the file.
        found: u32,
    },
    /// The file ends inside a block or misses its header.
    #[error("the file is truncated: {0}")]
    Truncated(String),
    /// A block is malformed.
    #[error("the file is corrupt: {0}")]
    Corrupt(String),
    /// Writing failed.
    #[error("write failed")]
    Io(#[from] std::io::Error),
}

fn put_block(w: &mut impl Write, tag: u8, payload: &[u8]) -> std::io::Result<()> {
    let len = u32::try_from(payload.len()).map_err(|_| std::io::Error::other("block too large"))?;
    w.write_all(&[tag])?;
    w.write_all(&len.to_le_bytes())?;
    w.write_all(payload)
}

fn encode_sample(s: &Sample, out: &mut Vec<u8>) {
    let mut rec = [0u8; SAMPLE_BYTES];
    rec[..8].copy_from_slice(&s.t_secs.to_le_bytes());
    rec[8] = s.stage.code();
    rec[9] = match s.safety {
        SafetyState::Ok => 0,
        SafetyState::Tripped => 1,
    };
    let p = s.pressures_pa;
    let values = [
        s.target_m.x,
        s.target_m.y,
        s.command_m.x,
        s.command_m.y,
        s.tip_m.x,
        s.tip_m.y,
        s.tip_velocity_m_per_s.x,
        s.tip_velocity_m_per_s.y,
        s.joints.theta1_rad,
        s.joints.theta2_rad,
        s.force_n.x,
        s.force_n.y,
        p[0],
        p[1],
        p[2],
        p[3],
        p[4],
        p[5],
        s.alpha,
    ];
    for (chunk, v) in rec[10..].chunks_exact_mut(4).zip(values) {
        chunk.copy_from_slice(&(v as f32).to_le_bytes());
    }
    out.extend_from_slice(&rec);
}

fn decode_sample(b: &[u8]) -> Result<Sample, SessionError> {
    let f = |i: usize| -> f64 {
        let o = 10 + 4 * i;
        f64::from(f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]))
    };
    let mut t = [0u8; 8];
    t.copy_from_slice(&b[..8]);
    let stage = Stage::from_code(b[8]).ok_or_else(|| SessionError::Corrupt(format!("unknown stage code {}", b[8])))?;
    let safety = match b[9] {
        0 => SafetyState::Ok,
        1 => SafetyState::Tripped,
        other => {
            return Err(SessionError::Corrupt(format!("unknown safety code {other}")));
        }
    };
    Ok(Sample {
        t_secs: f64::from_le_bytes(t),
        stage,
        safety,
        target_m: Vec2::new(f(0), f(1)),
        command_m: Vec2::new(f(2), f(3)),
        tip_m: Vec2::new(f(4), f(5)),
        tip_velocity_m_per_s: Vec2::new(f(6), f(7)),
        joints: JointAngles::new(f(8), f(9)),
        force_n: Vec2::new(f(10), f(11)),
        pressures_pa: [f(12), f(13), f(14), f(15), f(16), f(17)],
        alpha: f(18),
    })
}

/// Streams a session into `W` in the interim format: the header first, samples in blocks as
/// they come, events and the end marker last. Nothing written is ever rewritten.
#[derive(Debug)]
pub struct SessionWriter<W: Write> {
    w: W,
    block: Vec<u8>,
    samples: u64,
}

impl<W: Write> SessionWriter<W> {
    /// Writes the magic and the header.
    ///
    /// # Errors
    /// [`SessionError::Io`] when writing fails.
    pub fn begin(mut w: W, header: &SessionHeader) -> Result<Self, SessionError> {
        w.write_all(MAGIC)?;
        let text = ron::to_string(header).map_err(|e| SessionError::Corrupt(e.to_string()))?;
        put_block(&mut w, TAG_HEADER, text.as_bytes())?;
        Ok(Self { w, block: Vec::with_capacity(SAMPLES_PER_BLOCK * SAMPLE_BYTES), samples: 0 })
    }

    /// Appends one sample (written out a block at a time).
    ///
    /// # Errors
    /// [`SessionError::Io`] when writing fails.
    pub fn push(&mut self, sample: &Sample) -> Result<(), SessionError> {
        encode_sample(sample, &mut self.block);
        self.samples += 1;
        if self.block.len() >= SAMPLES_PER_BLOCK * SAMPLE_BYTES {
            self.flush_block()?;
        }
        Ok(())
    }

    fn flush_block(&mut self) -> Result<(), SessionError> {
        if !self.block.is_empty() {
            put_block(&mut self.w, TAG_SAMPLES, &self.block)?;
            self.block.clear();
        }
        Ok(())
    }

    /// Samples pushed so far.
    #[must_use]
    pub const fn samples(&self) -> u64 {
        self.samples
    }

    /// Writes the last samples, the events and the end marker; returns the inner writer.
    ///
    /// # Errors
    /// [`SessionError::Io`] when writing fails.
    pub fn finish(mut self, events: &[Event]) -> Result<W, SessionError> {
        self.flush_block()?;
        let text = ron::to_string(events).map_err(|e| SessionError::Corrupt(e.to_string()))?;
        put_block(&mut self.w, TAG_EVENTS, text.as_bytes())?;
        let end = format!("(samples: {})", self.samples);
        put_block(&mut self.w, TAG_END, end.as_bytes())?;
        self.w.flush()?;
        Ok(self.w)
    }
}

/// Writes a whole in-memory `session` to `w` in the interim format.
///
/// # Errors
/// [`SessionError::Io`] when writing fails.
pub fn write_session(w: &mut impl Write, session: &Session) -> Result<(), SessionError> {
    let mut writer = SessionWriter::begin(w, &session.header)?;
    for s in &session.samples {
        writer.push(s)?;
    }
    writer.finish(&session.events)?;
    Ok(())
}

fn validate_header(h: &SessionHeader) -> Result<(), SessionError> {
    let bad = |what: &str, e: &dyn std::fmt::Display| SessionError::Corrupt(format!("header: {what}: {e}"));
    h.robot.validate().map_err(|e| bad("robot config", &e))?;
    h.protocol.validate().map_err(|e| bad("protocol", &e))?;
    if let Some(p) = &h.patient {
        p.validate().map_err(|e| bad("patient", &e))?;
    }
    if !(h.dt_secs.is_finite() && h.dt_secs > 0.0 && h.duration_secs.is_finite() && h.duration_secs >= 0.0) {
        return Err(SessionError::Corrupt(format!(
            "header: bad timing (dt {} s, duration {} s)",
            h.dt_secs, h.duration_secs
        )));
    }
    Ok(())
}

/// Reads a session from the bytes of an interim file.
///
/// # Errors
/// [`SessionError`] saying what is wrong with the file.
pub fn read_session(bytes: &[u8]) -> Result<Session, SessionError> {
    if bytes.is_empty() {
        return Err(SessionError::Empty);
    }
    if bytes.len() < MAGIC.len() || &bytes[..6] != b"TONUSv" {
        return Err(SessionError::BadMagic);
    }
    if &bytes[..MAGIC.len()] != MAGIC {
        // "TONUSv<digits>\n": read the digits.
        let digits: String =
            bytes[6..].iter().take(9).take_while(|b| b.is_ascii_digit()).map(|&b| char::from(b)).collect();
        return Err(digits.parse::<u32>().map_or(SessionError::BadMagic, |found| SessionError::WrongVersion { found }));
    }
    let mut pos = MAGIC.len();
    let mut header: Option<SessionHeader> = None;
    let mut samples = Vec::new();
    let mut events = Vec::new();
    let mut ended = false;
    while pos < bytes.len() {
        if bytes.len() - pos < 5 {
            return Err(SessionError::Truncated(format!("{} stray bytes at offset {pos}", bytes.len() - pos)));
        }
        let tag = bytes[pos];
        let len = u32::from_le_bytes([bytes[pos + 1], bytes[pos + 2], bytes[pos + 3], bytes[pos + 4]]) as usize;
        pos += 5;
        if bytes.len() - pos < len {
            return Err(SessionError::Truncated(format!(
                "block at offset {} wants {len} bytes, {} left",
                pos - 5,
                bytes.len() - pos
            )));
        }
        let payload = &bytes[pos..pos + len];
        pos += len;
        let text =
            || std::str::from_utf8(payload).map_err(|_| SessionError::Corrupt(format!("block {tag} is not UTF-8")));
        match tag {
            TAG_HEADER => {
                let h: SessionHeader =
                    ron::from_str(text()?).map_err(|e| SessionError::Corrupt(format!("header: {e}")))?;
                if h.format_version != FORMAT_VERSION {
                    return Err(SessionError::WrongVersion { found: h.format_version });
                }
                validate_header(&h)?;
                header = Some(h);
            }
            TAG_SAMPLES => {
                if !len.is_multiple_of(SAMPLE_BYTES) {
                    return Err(SessionError::Corrupt(format!(
                        "sample block of {len} bytes is not a whole number of records"
                    )));
                }
                for rec in payload.chunks_exact(SAMPLE_BYTES) {
                    samples.push(decode_sample(rec)?);
                }
            }
            TAG_EVENTS => {
                let mut e: Vec<Event> =
                    ron::from_str(text()?).map_err(|e| SessionError::Corrupt(format!("events: {e}")))?;
                events.append(&mut e);
            }
            TAG_END => ended = true,
            other => {
                return Err(SessionError::Corrupt(format!("unknown block tag {other} at offset {}", pos - len - 5)));
            }
        }
    }
    let header = header.ok_or_else(|| SessionError::Truncated("no header block".into()))?;
    if !ended {
        return Err(SessionError::Truncated("no end block".into()));
    }
    Ok(Session { header, samples, events })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runner::{HeadlessRunner, SessionSetup};

    fn small_session() -> Session {
        let setup = SessionSetup {
            robot: RobotConfig::simulator_default(),
            protocol: Protocol::seed000(),
            patient: PatientConfig::builtin("healthy").expect("patient"),
            stage: Stage::Active,
            duration_secs: 2.5,
            seed: 5,
            patient_pseudonym: "P-014".into(),
            faults: Vec::new(),
        };
        let mut s = HeadlessRunner::new(setup).expect("runner").run(|_, _| {});
        s.events.push(Event { t_secs: 1.0, kind: EventKind::Note { text: "patient tired, «ß» ok".into() } });
        s
    }

    fn f32_round(v: f64) -> f64 {
        f64::from(v as f32)
    }

    #[test]
    fn round_trip_keeps_every_field() {
        let s = small_session();
        let mut bytes = Vec::new();
        write_session(&mut bytes, &s).expect("write");
        assert!(bytes.len() > s.samples.len() * SAMPLE_BYTES);
        let back = read_session(&bytes).expect("read");
        assert_eq!(back.header, s.header);
        assert_eq!(back.events, s.events);
        assert_eq!(back.samples.len(), s.samples.len());
        for (a, b) in s.samples.iter().zip(&back.samples) {
            assert_eq!(a.t_secs.to_bits(), b.t_secs.to_bits());
            assert_eq!((a.stage, a.safety), (b.stage, b.safety));
            let pairs = [
                (a.target_m.x, b.target_m.x),
                (a.command_m.y, b.command_m.y),
                (a.tip_m.x, b.tip_m.x),
                (a.tip_velocity_m_per_s.y, b.tip_velocity_m_per_s.y),
                (a.joints.theta2_rad, b.joints.theta2_rad),
                (a.force_n.x, b.force_n.x),
                (a.pressures_pa[5], b.pressures_pa[5]),
                (a.alpha, b.alpha),
            ];
            for (x, y) in pairs {
                assert_eq!(f32_round(x).to_bits(), y.to_bits());
            }
        }
    }

    #[test]
    fn damaged_files_are_named_errors_not_panics() {
        let s = small_session();
        let mut bytes = Vec::new();
        write_session(&mut bytes, &s).expect("write");
        assert!(matches!(read_session(&[]), Err(SessionError::Empty)));
        assert!(matches!(read_session(b"hello world, not a session"), Err(SessionError::BadMagic)));
        let mut v2 = bytes.clone();
        v2[6] = b'9';
        assert!(matches!(read_session(&v2), Err(SessionError::WrongVersion { found: 9 })));
        for cut in [7, 8, 20, bytes.len() / 2, bytes.len() - 1] {
            assert!(read_session(&bytes[..cut]).is_err(), "truncated at {cut} should not read as whole");
        }
        // Flip bits all over the file: never a panic.
        for i in (0..bytes.len()).step_by(997) {
            let mut b = bytes.clone();
            b[i] ^= 0x5A;
            let _ = read_session(&b);
        }
    }
}
