//! The device side of the link, without a socket: [`DeviceEndpoint`] is what a networked I/O
//! controller runs behind the protocol of the [`super`] module — the handshake, the watchdog and
//! the frames — around the simulator. Its owner (`tonus emulate`) feeds it the datagrams it
//! receives and the time, sends what it returns, and paces it.
//!
//! The device obeys one peer: the last one that said hello. Its commands reach the valves when
//! they are active and finite; its own watchdog puts the valves to the safe pressure when no
//! such command came for the watchdog time — the device must not rely on the PC.

use super::protocol::{Datagram, MAX_DATAGRAM, Message, PROTOCOL_VERSION, decode, encode};
use crate::sim::Simulator;

/// Something the device did that its operator hears of.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EndpointEvent<A> {
    /// A new peer shook hands: from now on its commands are obeyed and it gets the frames.
    Peer {
        /// The peer's address.
        addr: A,
        /// When, s since the device started.
        at_secs: f64,
    },
    /// The first valid active command since the safe state: the valves follow the PC.
    Active {
        /// When, s since the device started.
        at_secs: f64,
    },
    /// No valid command for longer than the watchdog time: the device went to its safe state.
    WatchdogSafeState {
        /// When, s since the device started.
        at_secs: f64,
        /// How long since the last valid command, ms (none when there never was one).
        silent_ms: Option<f64>,
    },
}

/// The device's accounting.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EndpointStats {
    /// Datagrams dropped as malformed.
    pub bad_packets: u64,
    /// Commands received from the peer (valid or not for the valves).
    pub commands: u64,
    /// Times the watchdog put the device to its safe state.
    pub watchdog_trips: u64,
}

/// A datagram for the owner to send.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Outgoing<'a, A> {
    /// Where to.
    pub to: A,
    /// The encoded datagram.
    pub bytes: &'a [u8],
}

/// What a received datagram asks of the owner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Received<'a, A> {
    /// An answer to send at once (the hello-ack).
    pub reply: Option<Outgoing<'a, A>>,
    /// What happened, to report.
    pub event: Option<EndpointEvent<A>>,
}

/// What a tick of the device asks of the owner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickOut<'a, A> {
    /// What happened, to report (the watchdog).
    pub event: Option<EndpointEvent<A>>,
    /// The frame for the peer, when there is one.
    pub frame: Option<Outgoing<'a, A>>,
}

/// The device side of the link around a simulator; `A` is the peer's address (a
/// `SocketAddr` for `tonus emulate`, anything comparable in tests).
#[derive(Debug)]
pub struct DeviceEndpoint<A> {
    sim: Simulator,
    safe_pa: [f64; 6],
    watchdog_secs: f64,
    peer: Option<A>,
    in_safe_state: bool,
    /// Time of the last valid command, s.
    last_command_secs: Option<f64>,
    /// Sequence number of the last command from the peer: the frames acknowledge it.
    last_command_seq: u32,
    /// This side's sequence number, one per datagram sent.
    seq: u32,
    stats: EndpointStats,
    out: [u8; MAX_DATAGRAM],
}

impl<A: Copy + PartialEq> DeviceEndpoint<A> {
    /// The device around `sim`, in its safe state: the muscles filled to `safe_pressure_pa`
    /// and the valves commanded to it; without a valid command for `watchdog_secs` it goes back
    /// there by itself.
    #[must_use]
    pub fn new(mut sim: Simulator, safe_pressure_pa: f64, watchdog_secs: f64) -> Self {
        let safe_pa = [safe_pressure_pa; 6];
        sim.precharge(safe_pa);
        sim.write(safe_pa);
        Self {
            sim,
            safe_pa,
            watchdog_secs,
            peer: None,
            in_safe_state: true,
            last_command_secs: None,
            last_command_seq: 0,
            seq: 0,
            stats: EndpointStats::default(),
            out: [0; MAX_DATAGRAM],
        }
    }

    /// Takes a datagram received from `from` at `now_secs` (s since the device started).
    pub fn receive(&mut self, bytes: &[u8], from: A, now_secs: f64) -> Received<'_, A> {
        let mut event = None;
        let Ok(d) = decode(bytes) else {
            self.stats.bad_packets += 1;
            return Received { reply: None, event };
        };
        match d.message {
            Message::Hello { .. } => {
                if self.peer != Some(from) {
                    self.peer = Some(from);
                    event = Some(EndpointEvent::Peer { addr: from, at_secs: now_secs });
                }
                let n = self.encode(Message::HelloAck { version: u16::from(PROTOCOL_VERSION) }, now_secs);
                return Received { reply: Some(Outgoing { to: from, bytes: &self.out[..n] }), event };
            }
            Message::Command { pressures_pa, active } if Some(from) == self.peer => {
                self.stats.commands += 1;
                self.last_command_seq = d.seq;
                if active && pressures_pa.iter().all(|p| p.is_finite()) {
                    self.sim.write(pressures_pa.map(f64::from));
                    self.last_command_secs = Some(now_secs);
                    if self.in_safe_state {
                        self.in_safe_state = false;
                        event = Some(EndpointEvent::Active { at_secs: now_secs });
                    }
                }
            }
            _ => {}
        }
        Received { reply: None, event }
    }

    /// One tick at `now_secs`: the watchdog, the physics caught up with the time (after a
    /// stall the world has moved on), and the frame for the peer.
    pub fn tick(&mut self, now_secs: f64) -> TickOut<'_, A> {
        let event = self.watchdog(now_secs);
        while self.sim.t_secs() < now_secs {
            self.sim.step();
        }
        let Some(to) = self.peer else {
            return TickOut { event, frame: None };
        };
        let f = self.sim.read();
        let frame = Message::Frame {
            command_seq: self.last_command_seq,
            t_secs: f.t_secs,
            joints: f.joints,
            force_n: f.force_n,
            pressures_pa: f.pressures_pa.map(|v| v as f32),
            safe_state: self.in_safe_state,
        };
        let n = self.encode(frame, now_secs);
        TickOut { event, frame: Some(Outgoing { to, bytes: &self.out[..n] }) }
    }

    /// The device's accounting so far.
    #[must_use]
    pub const fn stats(&self) -> EndpointStats {
        self.stats
    }

    /// Whether the device is in its safe state.
    #[must_use]
    pub const fn in_safe_state(&self) -> bool {
        self.in_safe_state
    }

    /// The simulator behind the device.
    #[must_use]
    pub const fn simulator(&self) -> &Simulator {
        &self.sim
    }

    /// The simulator's period, s.
    #[must_use]
    pub const fn dt_secs(&self) -> f64 {
        self.sim.dt_secs()
    }

    fn watchdog(&mut self, now_secs: f64) -> Option<EndpointEvent<A>> {
        let silent = self.last_command_secs.is_none_or(|t| now_secs - t > self.watchdog_secs);
        if self.in_safe_state || !silent {
            return None;
        }
        self.sim.write(self.safe_pa);
        self.in_safe_state = true;
        self.stats.watchdog_trips += 1;
        let silent_ms = self.last_command_secs.map(|t| (now_secs - t) * 1e3);
        Some(EndpointEvent::WatchdogSafeState { at_secs: now_secs, silent_ms })
    }

    /// Encodes `message` as this side's next datagram into the send buffer; returns its length.
    fn encode(&mut self, message: Message, now_secs: f64) -> usize {
        self.seq = self.seq.wrapping_add(1);
        let d = Datagram { seq: self.seq, timestamp_us: (now_secs * 1e6) as u64, message };
        encode(&d, &mut self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{PatientConfig, Protocol, RobotConfig};

    const PC: u8 = 1;
    const STRANGER: u8 = 2;
    const WATCHDOG_SECS: f64 = 0.010;

    fn endpoint() -> (RobotConfig, DeviceEndpoint<u8>) {
        let robot = RobotConfig::simulator_default();
        let patient = PatientConfig::builtin("none").expect("none");
        let sim = Simulator::new(&robot, patient, Protocol::seed000().trajectory, 1).expect("sim");
        let safe = robot.safety.safe_pressure_pa;
        (robot, DeviceEndpoint::new(sim, safe, WATCHDOG_SECS))
    }

    fn datagram(seq: u32, message: Message) -> Vec<u8> {
        let mut buf = [0; MAX_DATAGRAM];
        let n = encode(&Datagram { seq, timestamp_us: 0, message }, &mut buf);
        buf[..n].to_vec()
    }

    fn hello() -> Vec<u8> {
        datagram(1, Message::Hello { version: 1 })
    }

    fn command(seq: u32, pressures_pa: f32, active: bool) -> Vec<u8> {
        datagram(seq, Message::Command { pressures_pa: [pressures_pa; 6], active })
    }

    /// The frame of a tick at `now_secs`, decoded.
    fn frame_at(dev: &mut DeviceEndpoint<u8>, now_secs: f64) -> (Option<EndpointEvent<u8>>, Datagram) {
        let out = dev.tick(now_secs);
        let frame = out.frame.expect("a frame for the peer");
        assert_eq!(frame.to, PC);
        (out.event, decode(frame.bytes).expect("a valid frame"))
    }

    #[test]
    fn a_hello_is_answered_with_the_version_and_makes_its_sender_the_peer() {
        let (_, mut dev) = endpoint();
        assert_eq!(dev.tick(0.0).frame, None, "no frames before a handshake");
        let r = dev.receive(&hello(), PC, 0.25);
        assert_eq!(r.event, Some(EndpointEvent::Peer { addr: PC, at_secs: 0.25 }));
        let reply = r.reply.expect("a hello-ack");
        assert_eq!(reply.to, PC);
        let ack = Datagram { seq: 1, timestamp_us: 250_000, message: Message::HelloAck { version: 1 } };
        assert_eq!(decode(reply.bytes), Ok(ack));
        // The same peer again: answered, no new peer; the sequence goes on.
        let again = dev.receive(&hello(), PC, 0.5);
        assert_eq!(again.event, None);
        assert_eq!(decode(again.reply.expect("ack").bytes).map(|d| d.seq), Ok(2));
        // Frames go to the peer, numbered after the acks, from the device in its safe state.
        let (_, f) = frame_at(&mut dev, 0.5);
        assert_eq!(f.seq, 3);
        assert!(matches!(f.message, Message::Frame { command_seq: 0, safe_state: true, .. }), "{f:?}");
    }

    #[test]
    fn only_the_peer_s_valid_active_commands_reach_the_valves_and_frames_acknowledge_them() {
        let (_, mut dev) = endpoint();
        // Before any handshake, and from a stranger after it, commands are ignored.
        assert_eq!(dev.receive(&command(5, 200_000.0, true), PC, 0.0).event, None);
        dev.receive(&hello(), PC, 0.0);
        assert_eq!(dev.receive(&command(6, 200_000.0, true), STRANGER, 0.001).event, None);
        assert_eq!(dev.stats().commands, 0);
        // Inactive or not finite: counted and acknowledged, not applied.
        assert_eq!(dev.receive(&command(7, 200_000.0, false), PC, 0.001).event, None);
        assert_eq!(dev.receive(&command(8, f32::NAN, true), PC, 0.001).event, None);
        let (_, f) = frame_at(&mut dev, 0.001);
        assert!(matches!(f.message, Message::Frame { command_seq: 8, safe_state: true, .. }), "{f:?}");
        // A valid one: active from now on, once.
        let r = dev.receive(&command(9, 200_000.0, true), PC, 0.002);
        assert_eq!(r.reply, None);
        assert_eq!(r.event, Some(EndpointEvent::Active { at_secs: 0.002 }));
        assert_eq!(dev.receive(&command(10, 200_000.0, true), PC, 0.003).event, None);
        let (_, f) = frame_at(&mut dev, 0.003);
        assert!(matches!(f.message, Message::Frame { command_seq: 10, safe_state: false, .. }), "{f:?}");
        assert_eq!(dev.stats().commands, 4);
        assert!(!dev.in_safe_state());
    }

    #[test]
    fn silence_longer_than_the_watchdog_sends_the_device_to_its_safe_pressure() {
        let (robot, mut dev) = endpoint();
        dev.receive(&hello(), PC, 0.0);
        dev.receive(&command(2, 300_000.0, true), PC, 0.1);
        // Within the watchdog time: still active.
        let (event, _) = frame_at(&mut dev, 0.1 + 0.9 * WATCHDOG_SECS);
        assert_eq!(event, None);
        // Past it: the safe state, by itself, reported once with the silence.
        let (event, f) = frame_at(&mut dev, 0.1 + 1.5 * WATCHDOG_SECS);
        let Some(EndpointEvent::WatchdogSafeState { at_secs, silent_ms: Some(ms) }) = event else {
            panic!("no watchdog event: {event:?}");
        };
        assert!((at_secs - 0.115).abs() < 1e-12 && (ms - 15.0).abs() < 1e-9, "{at_secs} {ms}");
        assert!(matches!(f.message, Message::Frame { safe_state: true, .. }), "{f:?}");
        assert_eq!(frame_at(&mut dev, 0.2).0, None, "one trip, not one a tick");
        assert_eq!(dev.stats().watchdog_trips, 1);
        // The valves were sent to the safe pressure: a second later the muscles are there.
        let (_, f) = frame_at(&mut dev, 1.2);
        let Message::Frame { pressures_pa, t_secs, .. } = f.message else { panic!("{f:?}") };
        assert!(t_secs >= 1.2, "the physics kept up with the time: {t_secs}");
        let safe = robot.safety.safe_pressure_pa;
        assert!(pressures_pa.iter().all(|&p| (f64::from(p) - safe).abs() < 0.01 * safe), "{pressures_pa:?} vs {safe}");
        // A valid command makes it active again.
        let r = dev.receive(&command(3, 300_000.0, true), PC, 1.2);
        assert_eq!(r.event, Some(EndpointEvent::Active { at_secs: 1.2 }));
    }

    #[test]
    fn a_damaged_datagram_is_dropped_and_counted() {
        let (_, mut dev) = endpoint();
        let mut bad = hello();
        bad[9] ^= 1;
        let r = dev.receive(&bad, PC, 0.0);
        assert_eq!((r.reply, r.event), (None, None));
        assert_eq!(dev.receive(b"garbage", PC, 0.0).reply, None);
        assert_eq!(dev.stats().bad_packets, 2);
        assert_eq!(dev.tick(0.0).frame, None, "a damaged hello makes no peer");
    }
}
