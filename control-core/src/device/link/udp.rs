//! [`UdpDevice`], the PC side of the link: the paired handshake, commands out, frames in, the
//! command ranges each frame acknowledges, and the device's own safe state (see the [`super`]
//! module).

use super::protocol::{
    Datagram, DecodeError, LinkKey, MAX_DATAGRAM, Message, Nonces, PROTOCOL_VERSION, RefusalReason, decode, encode,
};
use crate::device::{Device, DeviceError, DeviceFrame, LifecycleState, LinkStats, Transition};
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

/// Commands the PC side remembers to match the device's acknowledgements (256 ms at 1 kHz;
/// an acknowledgement older than that falls back to the last command written).
pub const SENT_COMMANDS: usize = 256;

/// The PC side of the link.
#[derive(Debug)]
pub struct UdpDevice {
    socket: UdpSocket,
    peer: SocketAddr,
    key: LinkKey,
    nonces: Nonces,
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

/// Why a link without a pairing key is refused off the loopback address.
pub const NO_KEY_OFF_LOOPBACK: &str = "a link without a pairing key is allowed only on the loopback address \
     (127.0.0.1, ::1); give the key both sides share (64 hexadecimal digits) with --pairing-key-file or the robot \
     config's pairing_key";

/// The handshake's hello is sent again this often until an answer comes.
const HELLO_EVERY: Duration = Duration::from_millis(50);
/// After the confirmation, the device's first frame must come within this; else the handshake
/// starts again with a new nonce.
const FIRST_FRAME_WITHIN: Duration = Duration::from_millis(300);

/// A console nonce: random, new for every handshake.
fn random_nonce() -> Result<u64, DeviceError> {
    getrandom::u64().map_err(|e| DeviceError::Connect(format!("no random number for the session's nonce: {e}")))
}

/// An IO failure on the socket to `peer`, as the connection's error.
fn link_io(peer: SocketAddr) -> impl Fn(std::io::Error) -> DeviceError + Copy {
    move |e| DeviceError::Connect(format!("udp {peer}: {e}"))
}

/// Where a handshake stands after a datagram.
enum Handshake {
    /// The device acked this hello and was sent the confirmation.
    Confirmed,
    /// The device's first frame of the session came: connected.
    Connected,
    /// Nothing of this handshake.
    Waiting,
}

impl UdpDevice {
    /// Connects to the device at `peer`, authenticated with `key`, and shakes hands (waiting
    /// up to `timeout`): hello, ack, confirm, and connected when the device's first frame of the
    /// session comes. Without a key only a loopback `peer` is allowed.
    ///
    /// # Errors
    /// No key off the loopback address; the socket cannot be opened; no answer comes; the
    /// device refuses (another console holds it, or it needs the key); the versions differ.
    pub fn connect(peer: SocketAddr, key: LinkKey, timeout: Duration) -> Result<Self, DeviceError> {
        if !key.is_paired() && !peer.ip().is_loopback() {
            return Err(DeviceError::Connect(format!("udp://{peer}: {NO_KEY_OFF_LOOPBACK}")));
        }
        Self::open(peer, key)?.handshake(timeout)
    }

    /// The socket to `peer`, not yet spoken to.
    fn open(peer: SocketAddr, key: LinkKey) -> Result<Self, DeviceError> {
        let io = link_io(peer);
        let console_nonce = random_nonce()?;
        let bind: SocketAddr = if peer.is_ipv4() { ([0, 0, 0, 0], 0).into() } else { ([0u16; 8], 0).into() };
        let socket = UdpSocket::bind(bind).map_err(io)?;
        socket.connect(peer).map_err(io)?;
        socket.set_read_timeout(Some(Duration::from_millis(20))).map_err(io)?;
        Ok(Self {
            socket,
            peer,
            key,
            nonces: Nonces { console: console_nonce, device: 0 },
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
        })
    }

    /// Hello, ack, confirm, and connected when the device's first frame of the session comes,
    /// within `timeout`.
    fn handshake(mut self, timeout: Duration) -> Result<Self, DeviceError> {
        let peer = self.peer;
        let io = link_io(peer);
        let deadline = Instant::now() + timeout;
        // Sent the confirmation at: connected when a frame of the session follows.
        let mut confirmed: Option<Instant> = None;
        let mut last_hello: Option<Instant> = None;
        while Instant::now() < deadline {
            if confirmed.is_none() && last_hello.is_none_or(|t| t.elapsed() >= HELLO_EVERY) {
                self.send(Message::Hello { version: u16::from(PROTOCOL_VERSION), console_nonce: self.nonces.console })
                    .map_err(io)?;
                last_hello = Some(Instant::now());
            }
            if confirmed.is_some_and(|t| t.elapsed() >= FIRST_FRAME_WITHIN) {
                // No frame: the device dropped this handshake (others crowded it out, or the
                // confirmation was lost). Again, as a new session.
                self.nonces = Nonces { console: random_nonce()?, device: 0 };
                (confirmed, last_hello) = (None, None);
                continue;
            }
            let Ok(n) = self.socket.recv(&mut self.recv) else { continue };
            match self.handshake_reply(n, confirmed.is_some())? {
                Handshake::Confirmed => confirmed = Some(Instant::now()),
                Handshake::Connected => {
                    self.socket.set_nonblocking(true).map_err(io)?;
                    return Ok(self);
                }
                Handshake::Waiting => {}
            }
        }
        let hint = if self.key.is_paired() { " (a device with another pairing key does not answer)" } else { "" };
        Err(DeviceError::Connect(format!(
            "no answer from the device at udp://{peer} within {} ms{hint}",
            timeout.as_millis()
        )))
    }

    /// What the `n` bytes received during the handshake say: the device's ack (answered with
    /// the confirmation), its first frame, nothing of this handshake, or why it cannot go on.
    fn handshake_reply(&mut self, n: usize, confirmed: bool) -> Result<Handshake, DeviceError> {
        let peer = self.peer;
        let refused = |why: &str| Err(DeviceError::Connect(format!("the device at udp://{peer} refused: {why}")));
        let console_nonce = self.nonces.console;
        match decode(&self.recv[..n], &self.key, self.nonces) {
            Ok(Datagram { message: Message::HelloAck { console_nonce: echo, device_nonce, .. }, .. })
                if echo == console_nonce && !confirmed =>
            {
                self.nonces.device = device_nonce;
                // The third step: proves this console heard this ack (no replayed hello).
                self.send(Message::Confirm).map_err(link_io(peer))?;
                Ok(Handshake::Confirmed)
            }
            // The device took this console: its frames come.
            Ok(Datagram { message: Message::Frame { .. }, .. }) if confirmed => Ok(Handshake::Connected),
            Ok(Datagram { message: Message::Refused { reason, console_nonce: echo }, .. }) if echo == console_nonce => {
                match reason {
                    RefusalReason::Busy => refused(
                        "another console drives it; it takes a new one when that one leaves or its watchdog fires",
                    ),
                    RefusalReason::KeyRequired => refused(
                        "it needs the pairing key; give it with --pairing-key-file or the robot config's pairing_key",
                    ),
                }
            }
            Ok(_) => Ok(Handshake::Waiting),
            Err(DecodeError::Version(v)) => Err(DeviceError::Connect(format!(
                "the device at udp://{peer} speaks protocol version {v}, this Tonus {PROTOCOL_VERSION}"
            ))),
            Err(DecodeError::Untagged) => {
                self.stats.unauthenticated += 1;
                if let Ok(Datagram { message: Message::HelloAck { console_nonce: echo, .. }, .. }) =
                    decode(&self.recv[..n], &LinkKey::none(), Nonces::default())
                    && echo == console_nonce
                {
                    return Err(DeviceError::Connect(format!(
                        "the device at udp://{peer} answered without a pairing tag: it has no pairing key, and \
                         this console has one"
                    )));
                }
                Ok(Handshake::Waiting)
            }
            Err(e) if e.is_unauthenticated() => {
                self.stats.unauthenticated += 1;
                Ok(Handshake::Waiting)
            }
            Err(_) => {
                self.stats.bad_packets += 1;
                Ok(Handshake::Waiting)
            }
        }
    }

    /// Whether the link is authenticated with a pairing key.
    #[must_use]
    pub const fn is_paired(&self) -> bool {
        self.key.is_paired()
    }

    fn send(&mut self, message: Message) -> std::io::Result<()> {
        self.seq = self.seq.wrapping_add(1);
        let d = Datagram { seq: self.seq, timestamp_us: self.started.elapsed().as_micros() as u64, message };
        let n = encode(&d, &self.key, self.nonces, &mut self.buf);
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
    fn enter(&mut self, transition: Transition) {
        self.state = transition.to();
    }
    fn on_deactivate(&mut self) -> Result<(), DeviceError> {
        self.send(Message::Command { pressures_pa: [0.0; 6], active: false })
            .map_err(|e| DeviceError::Failure(e.to_string()))
    }
    fn read(&mut self, _now_secs: f64) -> Result<Option<DeviceFrame>, DeviceError> {
        let mut newest: Option<(u32, DeviceFrame)> = None;
        let mut ack = None;
        // The device's safe state in any frame of this read counts: it went there.
        let mut safe_state_seen = false;
        loop {
            match self.socket.recv(&mut self.recv) {
                Ok(n) => match decode(&self.recv[..n], &self.key, self.nonces) {
                    Ok(Datagram {
                        seq,
                        message: Message::Frame { command_seq, t_secs, joints, force_n, pressures_pa, safe_state },
                        ..
                    }) => {
                        if let Some(last) = self.last_frame_seq {
                            if seq <= last {
                                self.stats.replayed += 1; // late, repeated or replayed: not fresh
                                continue;
                            }
                            self.stats.lost_frames += u64::from(seq - last - 1);
                        }
                        self.last_frame_seq = Some(seq);
                        self.frames += 1;
                        safe_state_seen |= safe_state;
                        let frame = DeviceFrame {
                            seq: self.frames,
                            t_secs,
                            joints,
                            force_n,
                            pressures_pa: pressures_pa.map(f64::from),
                            command_range_pa: None,
                            device_safe_state: false,
                        };
                        newest = Some((seq, frame));
                        ack = Some(command_seq);
                    }
                    Ok(_) => {}
                    Err(e) if e.is_unauthenticated() => self.stats.unauthenticated += 1,
                    Err(_) => self.stats.bad_packets += 1,
                },
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                // ICMP "port unreachable" and the like: no frame this tick.
                Err(_) => break,
            }
        }
        Ok(newest.map(|(_, mut f)| {
            f.device_safe_state = safe_state_seen;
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

impl Drop for UdpDevice {
    /// The console leaves: the device goes to its safe state and may take another console.
    fn drop(&mut self) {
        let _ = self.send(Message::Bye);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::kinematics::JointAngles;
    use crate::model::math::Vec2;

    const DEVICE_NONCE: u64 = 0x1234_5678;

    /// A frame of the arm at rest, acknowledging command `command_seq`, at device time `t_secs`.
    fn test_frame(command_seq: u32, t_secs: f64, safe_state: bool) -> Message {
        Message::Frame {
            command_seq,
            t_secs,
            joints: JointAngles::new(0.1, 1.5),
            force_n: Vec2::zeros(),
            pressures_pa: [1e5; 6],
            safe_state,
        }
    }

    /// A device on a local socket that answers the handshake; the test sends its frames, with
    /// the session's nonces.
    fn fake_device() -> (UdpSocket, UdpDevice, Nonces) {
        let dev = UdpSocket::bind("127.0.0.1:0").expect("bind");
        dev.set_read_timeout(Some(Duration::from_secs(5))).expect("timeout");
        let addr = dev.local_addr().expect("addr");
        let answer = dev.try_clone().expect("clone");
        let handshake = std::thread::Builder::new().name("fake-device".into()).spawn(move || {
            let mut b = [0; 512];
            let (n, from) = answer.recv_from(&mut b).expect("hello");
            let hello = decode(&b[..n], &LinkKey::none(), Nonces::default()).map(|d| d.message);
            let Ok(Message::Hello { console_nonce, .. }) = hello else { panic!("not a hello: {hello:?}") };
            let mut out = [0; MAX_DATAGRAM];
            let message = Message::HelloAck { version: 2, console_nonce, device_nonce: DEVICE_NONCE };
            let len =
                encode(&Datagram { seq: 1, timestamp_us: 0, message }, &LinkKey::none(), Nonces::default(), &mut out);
            answer.send_to(&out[..len], from).expect("ack");
            // The confirmation (after any hello sent again meanwhile), answered with a first
            // frame: then the console is connected.
            loop {
                let (n, _) = answer.recv_from(&mut b).expect("confirm");
                match decode(&b[..n], &LinkKey::none(), Nonces::default()).map(|d| d.message) {
                    Ok(Message::Confirm) => break,
                    Ok(Message::Hello { .. }) => {}
                    other => panic!("not a confirmation: {other:?}"),
                }
            }
            let session = Nonces { console: console_nonce, device: DEVICE_NONCE };
            let welcome = test_frame(0, 0.0, true);
            let d = Datagram { seq: 0, timestamp_us: 0, message: welcome };
            let len = encode(&d, &LinkKey::none(), session, &mut out);
            answer.send_to(&out[..len], from).expect("frame");
            console_nonce
        });
        let handshake = handshake.expect("thread");
        let pc = UdpDevice::connect(addr, LinkKey::none(), Duration::from_secs(5)).expect("connect");
        let console = handshake.join().expect("handshake");
        (dev, pc, Nonces { console, device: DEVICE_NONCE })
    }

    /// Answers the command the fake device got with a frame acknowledging `ack_seq`.
    fn acknowledge(dev: &UdpSocket, nonces: Nonces, frame_seq: u32, ack_seq: u32, safe_state: bool) {
        let mut out = [0; MAX_DATAGRAM];
        let frame = test_frame(ack_seq, f64::from(frame_seq) * 0.001, safe_state);
        let len =
            encode(&Datagram { seq: frame_seq, timestamp_us: 0, message: frame }, &LinkKey::none(), nonces, &mut out);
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
        let (dev, mut pc, nonces) = fake_device();
        pc.configure(&crate::config::RobotConfig::simulator_default()).expect("configure");
        pc.activate().expect("activate");
        // The PC's own sequence numbers: 1 was the hello, 2 the confirmation, so the commands
        // are 3, 4, 5.
        for p in [100_000.0, 300_000.0, 200_000.0] {
            pc.write(&[p; 6], 0.0).expect("write");
        }
        // The device has applied only the first: the range is that one command.
        acknowledge(&dev, nonces, 1, 3, false);
        let f = read_one(&mut pc);
        assert_eq!(f.command_range_pa, Some([[100_000.0; 6]; 2]));
        assert!(!f.device_safe_state);
        // Then the third: in between it had the second as well.
        acknowledge(&dev, nonces, 2, 5, false);
        assert_eq!(read_one(&mut pc).command_range_pa, Some([[100_000.0; 6], [300_000.0; 6]]));
        // An acknowledgement going backwards (a confused device) matches no range: none, and
        // the supervisor falls back to the last command written.
        acknowledge(&dev, nonces, 3, 1, false);
        assert_eq!(read_one(&mut pc).command_range_pa, None);
        // The device's own safe state comes through.
        acknowledge(&dev, nonces, 4, 5, true);
        assert!(read_one(&mut pc).device_safe_state);
        // A replayed frame is dropped and counted.
        acknowledge(&dev, nonces, 4, 5, false);
        acknowledge(&dev, nonces, 5, 5, false);
        assert!((read_one(&mut pc).t_secs - 0.005).abs() < 1e-12);
        assert_eq!((pc.link_stats().replayed, pc.link_stats().unauthenticated), (1, 0));
    }

    #[test]
    fn a_handshake_the_device_dropped_is_made_again_as_a_new_session() {
        let dev = UdpSocket::bind("127.0.0.1:0").expect("bind");
        dev.set_read_timeout(Some(Duration::from_secs(5))).expect("timeout");
        let addr = dev.local_addr().expect("addr");
        let device = std::thread::Builder::new().name("forgetful-device".into()).spawn(move || {
            let mut b = [0; 512];
            let mut out = [0; MAX_DATAGRAM];
            let mut nonces = Vec::new();
            // Acks every new hello; frames only the second session's confirmation.
            loop {
                let (n, from) = dev.recv_from(&mut b).expect("datagram");
                match decode(&b[..n], &LinkKey::none(), Nonces::default()).map(|d| d.message) {
                    Ok(Message::Hello { console_nonce, .. }) if !nonces.contains(&console_nonce) => {
                        nonces.push(console_nonce);
                        let ack = Message::HelloAck { version: 2, console_nonce, device_nonce: 5 };
                        let d = Datagram { seq: 1, timestamp_us: 0, message: ack };
                        let len = encode(&d, &LinkKey::none(), Nonces::default(), &mut out);
                        dev.send_to(&out[..len], from).expect("ack");
                    }
                    Ok(Message::Confirm) if nonces.len() == 2 => {
                        let frame = test_frame(0, 0.0, true);
                        let session = Nonces { console: nonces[1], device: 5 };
                        let len = encode(
                            &Datagram { seq: 1, timestamp_us: 0, message: frame },
                            &LinkKey::none(),
                            session,
                            &mut out,
                        );
                        dev.send_to(&out[..len], from).expect("frame");
                        return nonces;
                    }
                    _ => {}
                }
            }
        });
        let device = device.expect("thread");
        let pc = UdpDevice::connect(addr, LinkKey::none(), Duration::from_secs(5)).expect("connected the second time");
        let nonces = device.join().expect("device");
        assert_ne!(nonces[0], nonces[1], "a new nonce for the new handshake");
        assert_eq!(pc.nonces, Nonces { console: nonces[1], device: 5 });
    }

    #[test]
    fn without_a_key_only_the_loopback_address_is_allowed() {
        let far: SocketAddr = "192.0.2.7:9870".parse().expect("addr");
        let e = UdpDevice::connect(far, LinkKey::none(), Duration::from_millis(1)).expect_err("refused");
        assert!(e.to_string().contains("allowed only on the loopback address"), "{e}");
    }
}
