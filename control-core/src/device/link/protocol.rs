//! The wire format of the link, version 2 (the table in the [`super`] module): every kind of
//! datagram encoded into and decoded from its bytes, authenticated with the pairing key, and a
//! malformed or unauthenticated one named.

use crate::config::{KeyError, PairingKey};
use crate::model::kinematics::JointAngles;
use crate::model::math::Vec2;
use hmac::{KeyInit, Mac};

/// Protocol version spoken here (2: pairing tags, session nonces, refusal and bye).
pub const PROTOCOL_VERSION: u8 = 2;
const MAGIC: &[u8; 4] = b"TNUS";
const HEADER_BYTES: usize = 20;
/// Bytes of the authentication tag: HMAC-SHA-256 truncated to its first 16 bytes.
pub const TAG_BYTES: usize = 16;
const CRC_BYTES: usize = 4;
const TRAILER_BYTES: usize = TAG_BYTES + CRC_BYTES;
/// Largest datagram of the protocol.
pub const MAX_DATAGRAM: usize = HEADER_BYTES + 69 + TRAILER_BYTES;
/// Flags bit 0: the datagram carries a tag made with the pairing key.
const FLAG_TAGGED: u8 = 1;

type HmacSha256 = hmac::Hmac<sha2::Sha256>;

/// Why a device refused a hello.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RefusalReason {
    /// Another console holds the device.
    Busy,
    /// The device has a pairing key and the hello carried no tag.
    KeyRequired,
}

/// What a datagram carries.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Message {
    /// Opening of the handshake (console → device).
    Hello {
        /// Protocol version.
        version: u16,
        /// The console's nonce for this session.
        console_nonce: u64,
    },
    /// Answer to a hello: the session is open (device → console).
    HelloAck {
        /// Protocol version.
        version: u16,
        /// The console's nonce, echoed.
        console_nonce: u64,
        /// The device's nonce for this session.
        device_nonce: u64,
    },
    /// Valve commands (console → device).
    Command {
        /// Pressures, Pa.
        pressures_pa: [f32; 6],
        /// Valves follow the commands.
        active: bool,
    },
    /// Measurements (device → console).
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
    /// Answer to a hello the device does not take (device → console).
    Refused {
        /// Why.
        reason: RefusalReason,
        /// The console's nonce, echoed.
        console_nonce: u64,
    },
    /// The console leaves: the device goes to its safe state and is free (console → device).
    Bye,
    /// The console confirms the session right after the hello-ack (console → device): tagged
    /// under both nonces, it proves the hello was no replay. Until it (or a first command)
    /// comes, the device holds nothing for that console.
    Confirm,
}

impl Message {
    const fn kind(&self) -> u8 {
        match self {
            Self::Hello { .. } => 1,
            Self::HelloAck { .. } => 2,
            Self::Command { .. } => 3,
            Self::Frame { .. } => 4,
            Self::Refused { .. } => 5,
            Self::Bye => 6,
            Self::Confirm => 7,
        }
    }

    /// The nonces the tag of this message is bound to: the handshake's own messages carry
    /// theirs; the others belong to the session `session`.
    const fn nonces(&self, session: Nonces) -> Nonces {
        match *self {
            Self::Hello { console_nonce, .. } | Self::Refused { console_nonce, .. } => {
                Nonces { console: console_nonce, device: 0 }
            }
            Self::HelloAck { console_nonce, device_nonce, .. } => {
                Nonces { console: console_nonce, device: device_nonce }
            }
            _ => session,
        }
    }
}

/// The two nonces of a session: every tag after the handshake covers them, so a datagram
/// recorded in one session is refused in any other.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Nonces {
    /// The console's, from its hello.
    pub console: u64,
    /// The device's, from its hello-ack.
    pub device: u64,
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

/// The pairing key shared by a console and its device, or none (loopback only).
#[derive(Clone)]
pub struct LinkKey {
    mac: Option<HmacSha256>,
}

impl std::fmt::Debug for LinkKey {
    /// Never the key itself.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.mac.is_some() { "LinkKey(paired)" } else { "LinkKey(none)" })
    }
}

impl LinkKey {
    /// No key: datagrams go untagged and tags are not checked.
    #[must_use]
    pub const fn none() -> Self {
        Self { mac: None }
    }

    /// The key of `key`.
    #[must_use]
    pub fn new(key: &PairingKey) -> Self {
        // HMAC pads a key shorter than the hash's block (64 bytes) with zeros: the same here.
        let mut block = [0_u8; 64];
        block[..key.bytes().len()].copy_from_slice(key.bytes());
        Self { mac: Some(HmacSha256::new(&block.into())) }
    }

    /// The key of `key`, or none.
    #[must_use]
    pub fn from_config(key: Option<&PairingKey>) -> Self {
        key.map_or_else(Self::none, Self::new)
    }

    /// A key written as 64 hexadecimal digits (surrounding white space ignored).
    ///
    /// # Errors
    /// [`KeyError`] for anything else.
    pub fn from_hex(text: &str) -> Result<Self, KeyError> {
        PairingKey::from_hex(text).map(|k| Self::new(&k))
    }

    /// Whether there is a key.
    #[must_use]
    pub const fn is_paired(&self) -> bool {
        self.mac.is_some()
    }

    /// The tag of `bytes` under `nonces`, when there is a key.
    fn tag(&self, nonces: Nonces, bytes: &[u8]) -> Option<[u8; TAG_BYTES]> {
        let mut mac = self.mac.clone()?;
        mac.update(&nonces.console.to_le_bytes());
        mac.update(&nonces.device.to_le_bytes());
        mac.update(bytes);
        let full = mac.finalize().into_bytes();
        let mut tag = [0; TAG_BYTES];
        tag.copy_from_slice(&full[..TAG_BYTES]);
        Some(tag)
    }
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
    /// No tag, and the receiver has a pairing key.
    #[error("no pairing tag")]
    Untagged,
    /// A tag that the pairing key did not make (a wrong key, or another session's datagram).
    #[error("wrong pairing tag")]
    BadTag,
}

impl DecodeError {
    /// Whether the datagram was whole but not authenticated.
    #[must_use]
    pub const fn is_unauthenticated(self) -> bool {
        matches!(self, Self::Untagged | Self::BadTag)
    }
}

/// Encodes `d` into `buf`, tagged with `key` (when there is one) under the session's
/// `nonces` (the handshake's messages use their own); returns the length used.
pub fn encode(d: &Datagram, key: &LinkKey, nonces: Nonces, buf: &mut [u8; MAX_DATAGRAM]) -> usize {
    let mut n = 0;
    let mut put = |bytes: &[u8]| {
        buf[n..n + bytes.len()].copy_from_slice(bytes);
        n += bytes.len();
    };
    let flags = if key.is_paired() { FLAG_TAGGED } else { 0 };
    put(MAGIC);
    put(&[PROTOCOL_VERSION, d.message.kind(), flags, 0]);
    put(&d.seq.to_le_bytes());
    put(&d.timestamp_us.to_le_bytes());
    match d.message {
        Message::Hello { version, console_nonce } => {
            put(&version.to_le_bytes());
            put(&console_nonce.to_le_bytes());
        }
        Message::HelloAck { version, console_nonce, device_nonce } => {
            put(&version.to_le_bytes());
            put(&console_nonce.to_le_bytes());
            put(&device_nonce.to_le_bytes());
        }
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
        Message::Refused { reason, console_nonce } => {
            put(&[match reason {
                RefusalReason::Busy => 1,
                RefusalReason::KeyRequired => 2,
            }]);
            put(&console_nonce.to_le_bytes());
        }
        Message::Bye | Message::Confirm => {}
    }
    let tag = key.tag(d.message.nonces(nonces), &buf[..n]).unwrap_or([0; TAG_BYTES]);
    buf[n..n + TAG_BYTES].copy_from_slice(&tag);
    n += TAG_BYTES;
    let crc = crc32fast::hash(&buf[..n]);
    buf[n..n + CRC_BYTES].copy_from_slice(&crc.to_le_bytes());
    n + CRC_BYTES
}

fn payload_len(kind: u8) -> Option<usize> {
    match kind {
        1 => Some(10),
        2 => Some(18),
        3 => Some(25),
        4 => Some(69),
        5 => Some(9),
        6 | 7 => Some(0),
        _ => None,
    }
}

/// Decodes one datagram and checks its tag with `key` (the session's `nonces` for all but
/// the handshake's messages); without a key, tags are not checked.
///
/// # Errors
/// [`DecodeError`] for anything malformed or not authenticated.
pub fn decode(b: &[u8], key: &LinkKey, nonces: Nonces) -> Result<Datagram, DecodeError> {
    let (kind, body) = checked_frame(b)?;
    let message = payload(kind, b);
    if key.is_paired() {
        check_tag(b, body, key, message.nonces(nonces))?;
    }
    Ok(Datagram { seq: u32_at(b, 8), timestamp_us: u64_at(b, 12), message })
}

/// The datagram's kind and where its CRC starts, once its length, magic, version, kind and
/// CRC are right.
#[inline]
fn checked_frame(b: &[u8]) -> Result<(u8, usize), DecodeError> {
    if b.len() < HEADER_BYTES + TRAILER_BYTES || b.len() > MAX_DATAGRAM {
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
    if b.len() != HEADER_BYTES + len + TRAILER_BYTES {
        return Err(DecodeError::Length);
    }
    let body = b.len() - CRC_BYTES;
    if crc32fast::hash(&b[..body]) != u32_at(b, body) {
        return Err(DecodeError::Crc);
    }
    Ok((kind, body))
}

#[inline]
fn u32_at(b: &[u8], o: usize) -> u32 {
    u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}

#[inline]
fn f32_at(b: &[u8], o: usize) -> f32 {
    f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}

#[inline]
fn u64_at(b: &[u8], o: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[o..o + 8]);
    u64::from_le_bytes(a)
}

#[inline]
fn f64_at(b: &[u8], o: usize) -> f64 {
    f64::from_bits(u64_at(b, o))
}

/// The message of a datagram whose frame [`checked_frame`] passed (its length fits `kind`).
#[inline]
fn payload(kind: u8, b: &[u8]) -> Message {
    let p = HEADER_BYTES;
    match kind {
        1 => Message::Hello { version: u16::from_le_bytes([b[p], b[p + 1]]), console_nonce: u64_at(b, p + 2) },
        2 => Message::HelloAck {
            version: u16::from_le_bytes([b[p], b[p + 1]]),
            console_nonce: u64_at(b, p + 2),
            device_nonce: u64_at(b, p + 10),
        },
        3 => Message::Command {
            pressures_pa: [0, 1, 2, 3, 4, 5].map(|i| f32_at(b, p + 4 * i)),
            active: b[p + 24] & 1 == 1,
        },
        4 => Message::Frame {
            command_seq: u32_at(b, p),
            t_secs: f64_at(b, p + 4),
            joints: JointAngles::new(f64_at(b, p + 12), f64_at(b, p + 20)),
            force_n: Vec2::new(f64_at(b, p + 28), f64_at(b, p + 36)),
            pressures_pa: [0, 1, 2, 3, 4, 5].map(|i| f32_at(b, p + 44 + 4 * i)),
            safe_state: b[p + 68] & 1 == 1,
        },
        5 => Message::Refused {
            reason: if b[p] == 2 { RefusalReason::KeyRequired } else { RefusalReason::Busy },
            console_nonce: u64_at(b, p + 1),
        },
        6 => Message::Bye,
        _ => Message::Confirm,
    }
}

/// Checks the pairing tag before the CRC at `body` against `key` and the message's nonces.
#[inline]
fn check_tag(b: &[u8], body: usize, key: &LinkKey, nonces: Nonces) -> Result<(), DecodeError> {
    if b[6] & FLAG_TAGGED == 0 {
        return Err(DecodeError::Untagged);
    }
    let at = body - TAG_BYTES;
    let expected = key.tag(nonces, &b[..at]).unwrap_or([0; TAG_BYTES]);
    // Compared in constant time: the time taken says nothing of where a forged tag fails.
    let differs = expected.iter().zip(&b[at..body]).fold(0_u8, |acc, (x, y)| acc | (x ^ y));
    if differs == 0 { Ok(()) } else { Err(DecodeError::BadTag) }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KEY_HEX: &str = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f";

    fn all_kinds() -> [Message; 8] {
        [
            Message::Hello { version: 2, console_nonce: 0xfeed },
            Message::HelloAck { version: 2, console_nonce: 0xfeed, device_nonce: 0xbeef },
            Message::Command { pressures_pa: [1.0, 2.0, 3.0, 4.0, 5.0, 6.5], active: true },
            Message::Frame {
                command_seq: 7,
                t_secs: 1.25,
                joints: JointAngles::new(-0.2, 1.6),
                force_n: Vec2::new(0.5, -3.0),
                pressures_pa: [1e5; 6],
                safe_state: false,
            },
            Message::Refused { reason: RefusalReason::Busy, console_nonce: 3 },
            Message::Refused { reason: RefusalReason::KeyRequired, console_nonce: 4 },
            Message::Bye,
            Message::Confirm,
        ]
    }

    #[test]
    fn every_kind_round_trips_and_damage_is_refused() {
        let session = Nonces { console: 0xfeed, device: 0xbeef };
        let mut buf = [0; MAX_DATAGRAM];
        for key in [LinkKey::none(), LinkKey::from_hex(KEY_HEX).expect("key")] {
            for m in all_kinds() {
                let d = Datagram { seq: 42, timestamp_us: 123_456, message: m };
                let n = encode(&d, &key, session, &mut buf);
                assert_eq!(decode(&buf[..n], &key, session), Ok(d));
                for i in 0..n {
                    let mut bad = buf;
                    bad[i] ^= 0x10;
                    let unkeyed_tag_byte = !key.is_paired() && (n - TRAILER_BYTES..n - CRC_BYTES).contains(&i);
                    // Without a key, the tag bytes are not checked; the CRC still covers them.
                    assert!(
                        decode(&bad[..n], &key, session).is_err() || unkeyed_tag_byte,
                        "a flipped bit at {i} passed"
                    );
                }
                assert_eq!(decode(&buf[..n - 1], &key, session), Err(DecodeError::Length));
            }
        }
        assert_eq!(
            decode(b"garbage garbage garbage garbage garbage garbage!", &LinkKey::none(), session),
            Err(DecodeError::Magic)
        );
        assert_eq!(decode(b"short", &LinkKey::none(), session), Err(DecodeError::Length));
    }

    #[test]
    fn a_keyed_receiver_refuses_no_tag_a_wrong_key_and_another_session() {
        let key = LinkKey::from_hex(KEY_HEX).expect("key");
        let other = LinkKey::from_hex(&KEY_HEX.replace("1f", "20")).expect("key");
        let session = Nonces { console: 1, device: 2 };
        let command =
            Datagram { seq: 5, timestamp_us: 0, message: Message::Command { pressures_pa: [2e5; 6], active: true } };
        let mut buf = [0; MAX_DATAGRAM];
        let n = encode(&command, &LinkKey::none(), session, &mut buf);
        assert_eq!(decode(&buf[..n], &key, session), Err(DecodeError::Untagged));
        let n = encode(&command, &other, session, &mut buf);
        assert_eq!(decode(&buf[..n], &key, session), Err(DecodeError::BadTag));
        let n = encode(&command, &key, session, &mut buf);
        assert_eq!(decode(&buf[..n], &key, session), Ok(command));
        // The same bytes in the next session (new nonces): refused.
        assert_eq!(decode(&buf[..n], &key, Nonces { console: 1, device: 3 }), Err(DecodeError::BadTag));
        // A hello's tag covers its own nonce, whatever the session.
        let hello = Datagram { seq: 1, timestamp_us: 0, message: Message::Hello { version: 2, console_nonce: 9 } };
        let n = encode(&hello, &key, Nonces::default(), &mut buf);
        assert_eq!(decode(&buf[..n], &key, session), Ok(hello));
        assert!(DecodeError::BadTag.is_unauthenticated() && !DecodeError::Crc.is_unauthenticated());
    }

    #[test]
    fn a_zero_padded_block_key_is_the_same_hmac_as_the_key_itself() {
        let hex = KEY_HEX;
        let key = PairingKey::from_hex(hex).expect("key");
        let mut direct = HmacSha256::new_from_slice(key.bytes()).expect("key");
        direct.update(&[0; 16]);
        direct.update(b"tonus");
        let tag = LinkKey::new(&key).tag(Nonces::default(), b"tonus").expect("tag");
        assert_eq!(tag[..], direct.finalize().into_bytes()[..TAG_BYTES]);
    }

    #[test]
    fn the_tag_is_hmac_sha256_of_the_nonces_and_bytes_truncated() {
        // RFC 4231 test case 2 (key "Jefe"): HMAC-SHA-256 of "what do ya want for nothing?"
        // begins 5bdcc146bf60754e6a042426089575c7. Nonces add 16 bytes in front, so check the
        // primitive directly with a key of that text.
        let mut mac = HmacSha256::new_from_slice(b"Jefe").expect("key");
        mac.update(b"what do ya want for nothing?");
        let full = mac.finalize().into_bytes();
        assert_eq!(full[..4], [0x5b, 0xdc, 0xc1, 0x46]);
        assert!(LinkKey::from_hex("12ab").is_err());
        assert_eq!(format!("{:?}", LinkKey::from_hex(KEY_HEX).expect("key")), "LinkKey(paired)");
    }
}
