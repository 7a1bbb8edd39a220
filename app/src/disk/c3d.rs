//! A minimal C3D writer (<https://www.c3d.org>) for biomechanics tools: the hand (tip), the
//! target and the command as 3D points (mm, z = 0), the handle forces, the six muscle
//! pressures and force training's α, `F_d′` and `F_d` per axis as analog channels, one analog
//! sample per frame, at the session's rate.
//!
//! Layout: block 1 the header; blocks 2.. the parameter section (groups POINT, ANALOG, TRIAL);
//! then the data, floating point (POINT:SCALE < 0), Intel byte order (processor type 84).
//! Sessions longer than 65 535 frames also get `TRIAL:ACTUAL_END_FIELD` (two 16-bit words).

use control_core::session::Session;
use std::io::Write;

const BLOCK: usize = 512;

/// A count as a 16-bit parameter (saturating; C3D counts here are small).
fn int16(n: usize) -> i16 {
    i16::try_from(n).unwrap_or(i16::MAX)
}

/// The low 16 bits of `n` as the signed word C3D stores (read back as unsigned).
fn word(n: usize) -> i16 {
    ((n & 0xFFFF) as u16).cast_signed()
}

/// One parameter value.
enum Value {
    Int(Vec<i16>),
    Float(Vec<f32>),
    Text(Vec<String>, usize),
}

struct Param {
    group: i8,
    name: &'static str,
    value: Value,
}

fn push_param(out: &mut Vec<u8>, p: &Param) {
    let name = p.name.as_bytes();
    out.push(name.len() as u8);
    out.push(p.group as u8);
    out.extend_from_slice(name);
    let mut body = Vec::new();
    match &p.value {
        Value::Int(v) => {
            body.push(2_u8);
            push_dims(&mut body, v.len(), None);
            for x in v {
                body.extend_from_slice(&x.to_le_bytes());
            }
        }
        Value::Float(v) => {
            body.push(4_u8);
            push_dims(&mut body, v.len(), None);
            for x in v {
                body.extend_from_slice(&x.to_le_bytes());
            }
        }
        Value::Text(v, width) => {
            body.push(0xFF); // −1: characters
            push_dims(&mut body, v.len(), Some(*width));
            for s in v {
                let mut b = s.as_bytes().to_vec();
                b.resize(*width, b' ');
                body.extend_from_slice(&b);
            }
        }
    }
    body.push(0); // no description
    // Offset to the next item, counted from the start of this offset field.
    let offset = int16(2 + body.len());
    out.extend_from_slice(&offset.to_le_bytes());
    out.extend_from_slice(&body);
}

fn push_dims(body: &mut Vec<u8>, n: usize, width: Option<usize>) {
    match (width, n) {
        (None, 1) => body.push(0), // a scalar
        (None, n) => {
            body.push(1);
            body.push(n as u8);
        }
        (Some(w), n) => {
            body.push(2);
            body.push(w as u8);
            body.push(n as u8);
        }
    }
}

fn push_group(out: &mut Vec<u8>, id: i8, name: &str) {
    out.push(name.len() as u8);
    out.push((-id) as u8);
    out.extend_from_slice(name.as_bytes());
    out.extend_from_slice(&3_i16.to_le_bytes()); // offset: itself (2) + description length (1)
    out.push(0);
}

/// The 3D points, in this order per frame.
const POINTS: [&str; 3] = ["hand", "target", "command"];
/// The analog channels, one sample per frame each.
const ANALOG: [&str; 14] = [
    "force_x",
    "force_y",
    "p1_flexor",
    "p1_extensor",
    "p2_flexor",
    "p2_extensor",
    "p3_flexor",
    "p3_extensor",
    // Force training (seed 001): α per axis, the modified reference F_d′, the desired F_d.
    "alpha_x",
    "alpha_y",
    "force_ref_x",
    "force_ref_y",
    "force_des_x",
    "force_des_y",
];
/// The analog channels' units.
const UNITS: [&str; 14] = ["N", "N", "Pa", "Pa", "Pa", "Pa", "Pa", "Pa", "1", "1", "N", "N", "N", "N"];

/// Writes `session` as C3D.
///
/// # Errors
/// When writing fails.
pub fn write(w: &mut impl Write, session: &Session) -> std::io::Result<()> {
    let rate = (1.0 / session.header.dt_secs) as f32;
    let frames = frames(session);
    let (params, data_start) = parameter_section(rate, frames.len());
    w.write_all(&header_block(rate, frames.len(), data_start))?;
    w.write_all(&params)?;
    w.write_all(&data_section(&frames))
}

/// The session's frames at its fixed rate, one per tick from the first sample to the last: a
/// tick lost to damage in the file (a gap) is a frame without a sample, written as invalid (the
/// points' residual −1), so that every frame after it keeps its time.
#[must_use]
pub fn frames(session: &Session) -> Vec<Option<&control_core::session::Sample>> {
    let dt = session.header.dt_secs;
    let mut out = Vec::with_capacity(session.samples.len());
    // No frame past the session's planned end (a sample time from a foreign file could ask for
    // billions of empty frames).
    let last_tick = (session.header.duration_secs / dt).ceil() as usize;
    for s in &session.samples {
        let tick = (s.t_secs / dt).round().max(0.0) as usize;
        if tick > last_tick {
            break;
        }
        while out.len() < tick {
            out.push(None);
        }
        if out.len() == tick {
            out.push(Some(s));
        }
    }
    out
}

/// The parameters (groups POINT, ANALOG, TRIAL) of a file of `frames` frames at `rate` Hz.
fn parameters(rate: f32, frames: usize) -> [Param; 16] {
    let frames16 = frames.min(65_535) as u16;
    let texts = |v: &[&str]| v.iter().map(|s| (*s).to_owned()).collect();
    [
        Param { group: 1, name: "USED", value: Value::Int(vec![int16(POINTS.len())]) },
        Param { group: 1, name: "SCALE", value: Value::Float(vec![-1.0]) },
        Param { group: 1, name: "RATE", value: Value::Float(vec![rate]) },
        Param { group: 1, name: "DATA_START", value: Value::Int(vec![0]) }, // patched below
        Param { group: 1, name: "FRAMES", value: Value::Int(vec![frames16.cast_signed()]) },
        Param { group: 1, name: "UNITS", value: Value::Text(vec!["mm".into()], 4) },
        Param { group: 1, name: "LABELS", value: Value::Text(texts(&POINTS), 8) },
        Param { group: 2, name: "USED", value: Value::Int(vec![int16(ANALOG.len())]) },
        Param { group: 2, name: "RATE", value: Value::Float(vec![rate]) },
        Param { group: 2, name: "GEN_SCALE", value: Value::Float(vec![1.0]) },
        Param { group: 2, name: "SCALE", value: Value::Float(vec![1.0; ANALOG.len()]) },
        Param { group: 2, name: "OFFSET", value: Value::Int(vec![0; ANALOG.len()]) },
        Param { group: 2, name: "LABELS", value: Value::Text(texts(&ANALOG), 12) },
        Param { group: 2, name: "UNITS", value: Value::Text(texts(&UNITS), 4) },
        Param { group: 3, name: "ACTUAL_START_FIELD", value: Value::Int(vec![1, 0]) },
        Param { group: 3, name: "ACTUAL_END_FIELD", value: Value::Int(vec![word(frames), word(frames >> 16)]) },
    ]
}

/// The parameter section, whole 512-byte blocks, and the block the data starts at (which it
/// holds in `POINT:DATA_START`).
fn parameter_section(rate: f32, frames: usize) -> (Vec<u8>, u16) {
    let mut params = vec![0_u8, 0, 0, 84]; // reserved, reserved, block count (patched), Intel
    push_group(&mut params, 1, "POINT");
    push_group(&mut params, 2, "ANALOG");
    push_group(&mut params, 3, "TRIAL");
    let mut data_start_at = 0;
    for p in &parameters(rate, frames) {
        if p.name == "DATA_START" && p.group == 1 {
            // name length, group, name, offset (2), type, dims(0) → the value.
            data_start_at = params.len() + 2 + p.name.len() + 2 + 1 + 1;
        }
        push_param(&mut params, p);
    }
    params.push(0); // end of parameters: a zero-length name…
    params.push(0);
    let param_blocks = params.len().div_ceil(BLOCK);
    params.resize(param_blocks * BLOCK, 0);
    params[2] = param_blocks as u8;
    let data_start = (2 + param_blocks) as u16;
    params[data_start_at..data_start_at + 2].copy_from_slice(&data_start.to_le_bytes());
    (params, data_start)
}

/// The header block (block 1).
fn header_block(rate: f32, frames: usize, data_start: u16) -> Vec<u8> {
    let mut header = vec![0_u8; BLOCK];
    header[0] = 2; // parameters start in block 2
    header[1] = 0x50;
    let words: [(usize, u16); 6] = [
        (2, POINTS.len() as u16),
        (4, ANALOG.len() as u16), // analog values per frame: channels × 1 sample
        (6, 1),
        (8, frames.min(65_535) as u16),
        (10, 0),
        (16, data_start),
    ];
    for (at, v) in words {
        header[at..at + 2].copy_from_slice(&v.to_le_bytes());
    }
    header[12..16].copy_from_slice(&(-1.0_f32).to_le_bytes());
    header[18..20].copy_from_slice(&1_u16.to_le_bytes()); // analog samples per frame
    header[20..24].copy_from_slice(&rate.to_le_bytes());
    header
}

/// The data, whole blocks: per frame, each point X, Y, Z, residual; then the analog channels.
fn data_section(frames: &[Option<&control_core::session::Sample>]) -> Vec<u8> {
    let mut data = Vec::with_capacity(frames.len() * (POINTS.len() * 16 + ANALOG.len() * 4));
    for frame in frames {
        let Some(s) = frame else {
            // No sample for this tick: every point invalid, the analog channels zero.
            for _ in 0..POINTS.len() {
                for v in [0.0_f32, 0.0, 0.0, -1.0] {
                    data.extend_from_slice(&v.to_le_bytes());
                }
            }
            data.resize(data.len() + ANALOG.len() * 4, 0);
            continue;
        };
        for p in [s.tip_m, s.target_m, s.command_m] {
            for v in [p.x * 1000.0, p.y * 1000.0, 0.0, 0.0] {
                data.extend_from_slice(&(v as f32).to_le_bytes());
            }
        }
        let forces = [s.force_n.x, s.force_n.y];
        let hybrid = [
            s.alpha.x,
            s.alpha.y,
            s.force_reference_n.x,
            s.force_reference_n.y,
            s.desired_force_n.x,
            s.desired_force_n.y,
        ];
        for v in forces.iter().chain(s.pressures_pa.iter()).chain(hybrid.iter()) {
            data.extend_from_slice(&(*v as f32).to_le_bytes());
        }
    }
    let padded = data.len().div_ceil(BLOCK) * BLOCK;
    data.resize(padded, 0);
    data
}
