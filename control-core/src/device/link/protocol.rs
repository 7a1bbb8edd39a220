//! The wire format of the link, version 1 (the table in the [`super`] module): every kind of
//! datagram encoded into and decoded from its bytes, and a malformed one named.

use crate::model::kinematics::JointAngles;
use crate::model::math::Vec2;

/// Protocol version spoken here.
pub const PROTOCOL_VERSION: u8 = 1;
const MAGIC: &[u8; 4] = b"TNUS";
const HEADER_BYTES: usize = 20;
const CRC_BYTES: usize = 4;
/// Largest datagram of the protocol.
pub const MAX_DATAGRAM: usize = HEADER_BYTES + 69 + CRC_BYTES;

/// What a datagram carries.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Message {
    /// Opening of the handshake, with the sender's version.
    Hello {
        /// Protocol version.
        version: u16,
    },
    /// Answer to a hello.
    HelloAck {
        /// Protocol version.
        version: u16,
    },
    /// Valve commands.
    Command {
        /// Pressures, Pa.
        pressures_pa: [f32; 6],
        /// Valves follow the commands.
        active: bool,
    },
    /// Measurements.
    Frame {
        /// Sequence number of the last command applied.
        command_seq: u32,
        /// Device time, s.
        t_secs: f64,
        /// Joint angles.
        joints: JointAngles,
        /// Handle force, N.
        force_n: Vec2,
        /// Pressures, Pa.
        pressures_pa: [f32; 6],
        /// The device is in its own safe state.
        safe_state: bool,
    },
}

/// A decoded datagram.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Datagram {
    /// Sender's sequence number.
    pub seq: u32,
    /// Sender's timestamp, µs.
    pub timestamp_us: u64,
    /// Content.
    pub message: Message,
}

/// Why a datagram was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Too short, too long, or not the length of its kind.
    #[error("bad length")]
    Length,
    /// Not `TNUS`.
    #[error("bad magic")]
    Magic,
    /// Another protocol version.
    #[error("protocol version {0}, expected {PROTOCOL_VERSION}")]
    Version(u8),
    /// Unknown kind.
    #[error("unknown kind {0}")]
    Kind(u8),
    /// Checksum mismatch.
    #[error("CRC mismatch")]
    Crc,
}

/// Encodes `d` into `buf`; returns the length used.
pub fn encode(d: &Datagram, buf: &mut [u8; MAX_DATAGRAM]) -> usize {
    let mut n = 0;
    let mut put = |bytes: &[u8]| {
        buf[n..n + bytes.len()].copy_from_slice(bytes);
        n += bytes.len();
    };
    let kind = match d.message {
        Message::Hello { .. } => 1_u8,
        Message::HelloAck { .. } => 2,
        Message::Command { .. } => 3,
        Message::Frame { .. } => 4,
    };
    put(MAGIC);
    put(&[PROTOCOL_VERSION, kind, 0, 0]);
    put(&d.seq.to_le_bytes());
    put(&d.timestamp_us.to_le_bytes());
    match d.message {
        Message::Hello { version } | Message::HelloAck { version } => put(&version.to_le_bytes()),
        Message::Command { pressures_pa, active } => {
            for p in pressures_pa {
                put(&p.to_le_bytes());
            }
            put(&[u8::from(active)]);
        }
        Message::Frame { command_seq, t_secs, joints, force_n, pressures_pa, safe_state } => {
            put(&command_seq.to_le_bytes());
            for v in [t_secs, joints.theta1_rad, joints.theta2_rad, force_n.x, force_n.y] {
                put(&v.to_le_bytes());
            }
            for p in pressures_pa {
                put(&p.to_le_bytes());
            }
            put(&[u8::from(safe_state)]);
        }
    }
    let crc = crc32fast::hash(&buf[..n]);
    buf[n..n + 4].copy_from_slice(&crc.to_le_bytes());
    n + 4
}

fn payload_len(kind: u8) -> Option<usize> {
    match kind {
        1 | 2 => Some(2),
        3 => Some(25),
        4 => Some(69),
        _ => None,
    }
}

/// Decodes one datagram.
///
/// # Errors
/// [`DecodeError`] for anything malformed.
pub fn decode(b: &[u8]) -> Result<Datagram, DecodeError> {
    if b.len() < HEADER_BYTES + CRC_BYTES || b.len() > MAX_DATAGRAM {
        return Err(DecodeError::Length);
    }
    if &b[..4] != MAGIC {
        return Err(DecodeError::Magic);
    }
    if b[4] != PROTOCOL_VERSION {
        return Err(DecodeError::Version(b[4]));
    }
    let kind = b[5];
    let len = payload_len(kind).ok_or(DecodeError::Kind(kind))?;
    if b.len() != HEADER_BYTES + len + CRC_BYTES {
        return Err(DecodeError::Length);
    }
    let body = b.len() - CRC_BYTES;
    let crc = u32::from_le_bytes([b[body], b[body + 1], b[body + 2], b[body + 3]]);
    if crc32fast::hash(&b[..body]) != crc {
        return Err(DecodeError::Crc);
    }
    let u32_at = |o: usize| u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    let f32_at = |o: usize| f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    let u64_at = |o: usize| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&b[o..o + 8]);
        u64::from_le_bytes(a)
    };
    let f64_at = |o: usize| f64::from_bits(u64_at(o));
    let p = HEADER_BYTES;
    let message = match kind {
        1 => Message::Hello { version: u16::from_le_bytes([b[p], b[p + 1]]) },
        2 => Message::HelloAck { version: u16::from_le_bytes([b[p], b[p + 1]]) },
        3 => {
            Message::Command { pressures_pa: [0, 1, 2, 3, 4, 5].map(|i| f32_at(p + 4 * i)), active: b[p + 24] & 1 == 1 }
        }
        _ => Message::Frame {
            command_seq: u32_at(p),
            t_secs: f64_at(p + 4),
            joints: JointAngles::new(f64_at(p + 12), f64_at(p + 20)),
            force_n: Vec2::new(f64_at(p + 28), f64_at(p + 36)),
            pressures_pa: [0, 1, 2, 3, 4, 5].map(|i| f32_at(p + 44 + 4 * i)),
            safe_state: b[p + 68] & 1 == 1,
        },
    };
    Ok(Datagram { seq: u32_at(8), timestamp_us: u64_at(12), message })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_round_trips_and_damage_is_refused() {
        let frames = [
            Message::Hello { version: 1 },
            Message::HelloAck { version: 1 },
            Message::Command { pressures_pa: [1.0, 2.0, 3.0, 4.0, 5.0, 6.5], active: true },
            Message::Frame {
                command_seq: 7,
                t_secs: 1.25,
                joints: JointAngles::new(-0.2, 1.6),
                force_n: Vec2::new(0.5, -3.0),
                pressures_pa: [1e5; 6],
                safe_state: false,
            },
        ];
        let mut buf = [0; MAX_DATAGRAM];
        for m in frames {
            let d = Datagram { seq: 42, timestamp_us: 123_456, message: m };
            let n = encode(&d, &mut buf);
            assert_eq!(decode(&buf[..n]), Ok(d));
            for i in 0..n {
                let mut bad = buf;
                bad[i] ^= 0x10;
                assert!(decode(&bad[..n]).is_err(), "a flipped bit at {i} passed");
            }
            assert_eq!(decode(&buf[..n - 1]), Err(DecodeError::Length));
        }
        assert_eq!(decode(b"garbage garbage garbage garbage!"), Err(DecodeError::Magic));
        assert_eq!(decode(b"short"), Err(DecodeError::Length));
    }
}
