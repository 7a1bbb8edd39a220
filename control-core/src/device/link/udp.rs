//! [`UdpDevice`], the PC side of the link: the handshake, commands out, frames in, and the
//! command ranges each frame acknowledges (see the [`super`] module).

use super::protocol::{Datagram, MAX_DATAGRAM, Message, PROTOCOL_VERSION, decode, encode};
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
    use crate::model::kinematics::JointAngles;
    use crate::model::math::Vec2;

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
