//! The device link: a versioned binary protocol over UDP to a networked I/O controller, and
//! [`UdpDevice`], the PC side of it. `tonus emulate` runs the simulator behind the same
//! protocol as a separate process.
//!
//! # Protocol, version 1
//! Every datagram is little-endian:
//!
//! | bytes | field |
//! |---|---|
//! | 4 | magic `TNUS` |
//! | 1 | protocol version (1) |
//! | 1 | kind: 1 hello, 2 hello-ack, 3 command, 4 frame |
//! | 2 | reserved, 0 |
//! | 4 | sequence number of the sender (starts at 1, +1 per datagram) |
//! | 8 | sender's timestamp, µs since it started |
//! | n | payload (by kind, below) |
//! | 4 | CRC-32 (IEEE) of all the bytes before it |
//!
//! Payloads: hello and hello-ack — the sender's protocol version (`u16`); command (PC →
//! device) — six valve pressures (`f32`, Pa, order `1+ 1− 2+ 2− 3+ 3−`) and a flags byte
//! (bit 0: active); frame (device → PC) — the sequence number of the last command it applied
//! (`u32`), device time (`f64`, s), joint angles θ1, θ2 (`f64`, rad), handle force x, y
//! (`f64`, N), six pressures (`f32`, Pa) and a flags byte (bit 0: in its own safe state).
//! A datagram with a wrong length, magic, version, kind or CRC is dropped and counted; a gap
//! in the frame sequence counts as lost frames.
//!
//! The command sequence number in each frame is what lets the PC's safety supervisor model
//! the valves on the commands the device really had: [`UdpDevice`] keeps its last
//! [`SENT_COMMANDS`] commands and gives each frame the range of those applied since the frame
//! before ([`DeviceFrame::command_range_pa`]), so a command that arrives late (a loaded PC or
//! network) is not mistaken for a valve that does not follow.

use crate::device::{Device, DeviceError, DeviceFrame, LifecycleState, LinkStats};
use crate::model::kinematics::JointAngles;
use crate::model::math::Vec2;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

/// Protocol version spoken here.
pub const PROTOCOL_VERSION: u8 = 1;
const MAGIC: &[u8; 4] = b"TNUS";
const HEADER_BYTES: usize = 20;
const CRC_BYTES: usize = 4;
/// Largest datagram of the protocol.
pub const MAX_DATAGRAM: usize = HEADER_BYTES + 69 + CRC_BYTES;
/// Commands the PC side remembers to match the device's acknowledgements (256 ms at 1 kHz;
/// an acknowledgement older than that falls back to the last command written).
pub const SENT_COMMANDS: usize = 256;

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

/// The PC side of the link.
#[derive(Debug)]
pub struct UdpDevice {
    socket: UdpSocket,
    peer: SocketAddr,
    state: LifecycleState,
    seq: u32,
    started: Instant,
    last_frame_seq: Option<u32>,
    frames: u64,
    stats: LinkStats,
    /// The commands sent lately, at `seq % SENT_COMMANDS`, with their sequence numbers.
    sent: [(u32, [f32; 6]); SENT_COMMANDS],
    /// The command sequence number the last frame read acknowledged.
    last_ack: Option<u32>,
    buf: [u8; MAX_DATAGRAM],
    recv: [u8; 512],
}

impl UdpDevice {
    /// Connects to the device at `peer` and shakes hands (waiting up to `timeout`).
    ///
    /// # Errors
    /// When the socket cannot be opened, no answer comes, or the versions differ.
    pub fn connect(peer: SocketAddr, timeout: Duration) -> Result<Self, DeviceError> {
        let io = |e: std::io::Error| DeviceError::Failure(format!("udp {peer}: {e}"));
        let bind: SocketAddr = if peer.is_ipv4() { ([0, 0, 0, 0], 0).into() } else { ([0u16; 8], 0).into() };
        let socket = UdpSocket::bind(bind).map_err(io)?;
        socket.connect(peer).map_err(io)?;
        let mut d = Self {
            socket,
            peer,
            state: LifecycleState::Unconfigured,
            seq: 0,
            started: Instant::now(),
            last_frame_seq: None,
            frames: 0,
            stats: LinkStats::default(),
            sent: [(0, [0.0; 6]); SENT_COMMANDS],
            last_ack: None,
            buf: [0; MAX_DATAGRAM],
            recv: [0; 512],
        };
        d.socket.set_read_timeout(Some(Duration::from_millis(50))).map_err(io)?;
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            d.send(Message::Hello { version: u16::from(PROTOCOL_VERSION) }).map_err(io)?;
            if let Ok(n) = d.socket.recv(&mut d.recv) {
                match decode(&d.recv[..n]) {
                    Ok(Datagram { message: Message::HelloAck { version }, .. })
                        if version == u16::from(PROTOCOL_VERSION) =>
                    {
                        d.socket.set_nonblocking(true).map_err(io)?;
                        return Ok(d);
                    }
                    Ok(Datagram { message: Message::HelloAck { version }, .. }) => {
                        return Err(DeviceError::Failure(format!(
                            "device at {peer} speaks protocol version {version}, this Tonus {PROTOCOL_VERSION}"
                        )));
                    }
                    Ok(_) => {}
                    Err(_) => d.stats.bad_packets += 1,
                }
            }
        }
        Err(DeviceError::Failure(format!("no answer from the device at {peer} within {} ms", timeout.as_millis())))
    }

    fn send(&mut self, message: Message) -> std::io::Result<()> {
        self.seq = self.seq.wrapping_add(1);
        let d = Datagram { seq: self.seq, timestamp_us: self.started.elapsed().as_micros() as u64, message };
        let n = encode(&d, &mut self.buf);
        self.socket.send(&self.buf[..n]).map(|_| ())
    }

    /// The lowest and highest command among those with sequence numbers `from..=to` that this
    /// side sent (hellos and the deactivating command are not commands the valves follow).
    fn applied_range(&self, from: u32, to: u32) -> Option<[[f64; 6]; 2]> {
        let span = to.wrapping_sub(from) as usize;
        if span >= SENT_COMMANDS {
            return None;
        }
        let mut range = [[f64::INFINITY; 6], [f64::NEG_INFINITY; 6]];
        let mut any = false;
        for k in 0..=span {
            let seq = from.wrapping_add(k as u32);
            let (sent_seq, p) = self.sent[seq as usize % SENT_COMMANDS];
            if sent_seq == seq && seq != 0 {
                any = true;
                for i in 0..6 {
                    range[0][i] = range[0][i].min(f64::from(p[i]));
                    range[1][i] = range[1][i].max(f64::from(p[i]));
                }
            }
        }
        any.then_some(range)
    }
}

impl Device for UdpDevice {
    fn name(&self) -> String {
        format!("udp://{}", self.peer)
    }
    fn state(&self) -> LifecycleState {
        self.state
    }
    fn state_mut(&mut self) -> &mut LifecycleState {
        &mut self.state
    }
    fn on_deactivate(&mut self) -> Result<(), DeviceError> {
        self.send(Message::Command { pressures_pa: [0.0; 6], active: false })
            .map_err(|e| DeviceError::Failure(e.to_string()))
    }
    fn read(&mut self, _now_secs: f64) -> Result<Option<DeviceFrame>, DeviceError> {
        let mut newest: Option<(u32, DeviceFrame)> = None;
        let mut ack = None;
        loop {
            match self.socket.recv(&mut self.recv) {
                Ok(n) => match decode(&self.recv[..n]) {
                    Ok(Datagram {
                        seq,
                        message: Message::Frame { command_seq, t_secs, joints, force_n, pressures_pa, .. },
                        ..
                    }) => {
                        if let Some(last) = self.last_frame_seq {
                            if seq <= last {
                                continue; // late or repeated: not fresh
                            }
                            self.stats.lost_frames += u64::from(seq - last - 1);
                        }
                        self.last_frame_seq = Some(seq);
                        self.frames += 1;
                        let frame = DeviceFrame {
                            seq: self.frames,
                            t_secs,
                            joints,
                            force_n,
                            pressures_pa: pressures_pa.map(f64::from),
                            command_range_pa: None,
                        };
                        newest = Some((seq, frame));
                        ack = Some(command_seq);
                    }
                    Ok(_) => {}
                    Err(_) => self.stats.bad_packets += 1,
                },
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                // ICMP "port unreachable" and the like: no frame this tick.
                Err(_) => break,
            }
        }
        Ok(newest.map(|(_, mut f)| {
            if let Some(ack) = ack {
                // Since the frame before, the valves had the command acknowledged then, the
                // ones after it, up to this acknowledgement.
                f.command_range_pa = self.applied_range(self.last_ack.unwrap_or(ack), ack);
                self.last_ack = Some(ack);
            }
            f
        }))
    }
    fn write(&mut self, pressures_pa: &[f64; 6], _now_secs: f64) -> Result<(), DeviceError> {
        if self.state != LifecycleState::Active {
            return Err(DeviceError::NotActive);
        }
        let p = pressures_pa.map(|v| v as f32);
        // A send that fails (peer gone) shows up as silence on the read side.
        let _ = self.send(Message::Command { pressures_pa: p, active: true });
        self.sent[self.seq as usize % SENT_COMMANDS] = (self.seq, p);
        Ok(())
    }
    fn link_stats(&self) -> LinkStats {
        self.stats
    }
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

    /// A device on a local socket that answers the handshake; the test sends its frames.
    fn fake_device() -> (UdpSocket, UdpDevice) {
        let dev = UdpSocket::bind("127.0.0.1:0").expect("bind");
        dev.set_read_timeout(Some(Duration::from_secs(5))).expect("timeout");
        let addr = dev.local_addr().expect("addr");
        let answer = dev.try_clone().expect("clone");
        let handshake = std::thread::Builder::new().name("fake-device".into()).spawn(move || {
            let mut b = [0; 512];
            let (n, from) = answer.recv_from(&mut b).expect("hello");
            assert!(matches!(decode(&b[..n]).map(|d| d.message), Ok(Message::Hello { .. })));
            let mut out = [0; MAX_DATAGRAM];
            let ack = Datagram { seq: 1, timestamp_us: 0, message: Message::HelloAck { version: 1 } };
            let len = encode(&ack, &mut out);
            answer.send_to(&out[..len], from).expect("ack");
        });
        let handshake = handshake.expect("thread");
        let pc = UdpDevice::connect(addr, Duration::from_secs(5)).expect("connect");
        handshake.join().expect("handshake");
        (dev, pc)
    }

    /// Reads the command the fake device got, and answers with a frame acknowledging it.
    fn acknowledge(dev: &UdpSocket, frame_seq: u32, ack_seq: u32) {
        let mut out = [0; MAX_DATAGRAM];
        let frame = Message::Frame {
            command_seq: ack_seq,
            t_secs: f64::from(frame_seq) * 0.001,
            joints: JointAngles::new(0.1, 1.5),
            force_n: Vec2::zeros(),
            pressures_pa: [1e5; 6],
            safe_state: false,
        };
        let len = encode(&Datagram { seq: frame_seq, timestamp_us: 0, message: frame }, &mut out);
        let peer = dev.peek_from(&mut [0; 512]).expect("a command came").1;
        dev.send_to(&out[..len], peer).expect("frame");
    }

    fn read_one(pc: &mut UdpDevice) -> DeviceFrame {
        let give_up = Instant::now() + Duration::from_secs(5);
        loop {
            if let Some(f) = pc.read(0.0).expect("read") {
                return f;
            }
            assert!(Instant::now() < give_up, "no frame");
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    #[test]
    fn each_frame_carries_the_range_of_commands_the_device_applied_since_the_last() {
        let (dev, mut pc) = fake_device();
        pc.configure(&crate::config::RobotConfig::simulator_default()).expect("configure");
        pc.activate().expect("activate");
        // The PC's own sequence numbers: 1 was the hello, so the commands are 2, 3, 4.
        for p in [100_000.0, 300_000.0, 200_000.0] {
            pc.write(&[p; 6], 0.0).expect("write");
        }
        // The device has applied only the first: the range is that one command.
        acknowledge(&dev, 1, 2);
        assert_eq!(read_one(&mut pc).command_range_pa, Some([[100_000.0; 6]; 2]));
        // Then the third: in between it had the second as well.
        acknowledge(&dev, 2, 4);
        assert_eq!(read_one(&mut pc).command_range_pa, Some([[100_000.0; 6], [300_000.0; 6]]));
        // An acknowledgement going backwards (a confused device) matches no range: none, and
        // the supervisor falls back to the last command written.
        acknowledge(&dev, 3, 1);
        assert_eq!(read_one(&mut pc).command_range_pa, None);
    }
}
