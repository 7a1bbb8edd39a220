//! The device side of the link, without a socket: [`DeviceEndpoint`] is what a networked I/O
//! controller runs behind the protocol of the [`super`] module — the pairing, the handshake,
//! the watchdog and the frames — around the simulator. Its owner (`tonus emulate`) feeds it the
//! datagrams it receives and the time, sends what it returns, and paces it.
//!
//! The handshake has three steps: the console's hello (with its nonce), the device's hello-ack
//! (with its own, new for each handshake), and the console's confirmation, tagged under both
//! nonces — only a console holding the key and hearing this ack can make it, so a recorded
//! hello sent again makes nothing (and a hello whose nonce was seen before is dropped and counted
//! as a replay). A confirmed console is the peer (a first command confirms too, should the
//! confirmation be lost); handshakes waiting for confirmation hold nothing.
//!
//! The device obeys one console, its peer, and changes masters only when the peer is gone:
//! a hello from anyone else is refused while the peer holds the device. The peer holds it
//! until it says bye, until the watchdog fires (no valid command for the watchdog time once
//! it commanded), or — before its first command — after [`HANDSHAKE_LEASE_SECS`] of silence.
//! With a pairing key, every datagram must carry the key's tag over the session's nonces;
//! from the peer, a sequence number not newer than the last is a replay. Both are dropped and
//! counted. The peer's commands reach the valves when they are active and finite; the watchdog
//! puts the valves to the safe pressure when no such command came for the watchdog time — the
//! device must not rely on the PC — and the frames say so.

use super::protocol::{
    Datagram, DecodeError, LinkKey, MAX_DATAGRAM, Message, Nonces, PROTOCOL_VERSION, RefusalReason, decode, encode,
};
use crate::sim::Simulator;

mod events;

pub use events::{EndpointEvent, EndpointStats, Outgoing, Received, TickOut};

/// Before its first command, a peer that is silent this long no longer holds the device, s.
pub const HANDSHAKE_LEASE_SECS: f64 = 1.0;

/// Whether a datagram the device sends carries its key's tag.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Tag {
    /// Tagged with the key (when the device has one).
    Keyed,
    /// Not tagged: a refusal to a console without the key.
    Untagged,
}

/// Handshakes answered but not yet confirmed, kept at once (a new one replaces the oldest; one
/// older than [`HANDSHAKE_LEASE_SECS`] is gone).
const PENDING: usize = 16;
/// Console nonces remembered, to drop a recorded hello sent again.
const SEEN_NONCES: usize = 64;

/// A handshake answered, waiting for its confirmation.
#[derive(Clone, Copy, Debug)]
struct Pending<A> {
    addr: A,
    nonces: Nonces,
    last_seq: u32,
    at_secs: f64,
}

/// The peer and its session.
#[derive(Clone, Copy, Debug)]
struct Peer<A> {
    addr: A,
    nonces: Nonces,
    /// Its last sequence number taken.
    last_seq: u32,
    /// When it was last heard from (an authenticated, fresh datagram), s.
    heard_secs: f64,
    /// It has made the device active (the watchdog now decides whether it holds the device).
    commanded: bool,
    /// The watchdog fired since: another console may say hello.
    released: bool,
}

/// The device side of the link around a simulator; `A` is the peer's address (a
/// `SocketAddr` for `tonus emulate`, anything comparable in tests).
#[derive(Debug)]
pub struct DeviceEndpoint<A> {
    sim: Simulator,
    safe_pa: [f64; 6],
    watchdog_secs: f64,
    key: LinkKey,
    nonce_seed: u64,
    handshakes: u64,
    /// Console nonces of the last handshakes.
    seen_console_nonces: [Option<u64>; SEEN_NONCES],
    pending: [Option<Pending<A>>; PENDING],
    peer: Option<Peer<A>>,
    in_safe_state: bool,
    /// Time of the last valid command, s.
    last_command_secs: Option<f64>,
    /// Sequence number of the last command from the peer: the frames acknowledge it.
    last_command_seq: u32,
    /// This side's sequence number of the answers it sends (acks, refusals).
    seq: u32,
    /// The frames' own sequence number.
    frame_seq: u32,
    stats: EndpointStats,
    out: [u8; MAX_DATAGRAM],
}

/// `SplitMix64`: the device's nonce of each handshake from the owner's seed.
const fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl<A: Copy + PartialEq> DeviceEndpoint<A> {
    /// The device around `sim`, in its safe state: the muscles filled to `safe_pressure_pa`
    /// and the valves commanded to it; without a valid command for `watchdog_secs` it goes back
    /// there by itself. `key` authenticates the link; `nonce_seed` (random, from the owner)
    /// makes each handshake's nonce.
    #[must_use]
    pub fn new(mut sim: Simulator, safe_pressure_pa: f64, watchdog_secs: f64, key: LinkKey, nonce_seed: u64) -> Self {
        let safe_pa = [safe_pressure_pa; 6];
        sim.precharge(safe_pa);
        sim.write(safe_pa);
        Self {
            sim,
            safe_pa,
            watchdog_secs,
            key,
            nonce_seed,
            handshakes: 0,
            seen_console_nonces: [None; SEEN_NONCES],
            pending: [None; PENDING],
            peer: None,
            in_safe_state: true,
            last_command_secs: None,
            last_command_seq: 0,
            seq: 0,
            frame_seq: 0,
            stats: EndpointStats::default(),
            out: [0; MAX_DATAGRAM],
        }
    }

    /// Whether the peer holds the device at `now_secs` (see the module's text).
    fn held(&self, now_secs: f64) -> bool {
        self.peer.is_some_and(
            |p| {
                if p.commanded { !p.released } else { now_secs - p.heard_secs <= HANDSHAKE_LEASE_SECS }
            },
        )
    }

    /// The nonces of `from`'s session: the peer's, a pending handshake's, or none.
    fn nonces_of(&self, from: A, now_secs: f64) -> Nonces {
        match self.peer.filter(|p| p.addr == from) {
            Some(p) => p.nonces,
            None => self.pending_of(from, now_secs).and_then(|i| self.pending[i]).map(|h| h.nonces).unwrap_or_default(),
        }
    }

    /// The place of `from`'s pending handshake, if it has one not older than
    /// [`HANDSHAKE_LEASE_SECS`].
    fn pending_of(&self, from: A, now_secs: f64) -> Option<usize> {
        self.pending
            .iter()
            .position(|h| h.is_some_and(|h| h.addr == from && now_secs - h.at_secs <= HANDSHAKE_LEASE_SECS))
    }

    /// Takes a datagram received from `from` at `now_secs` (s since the device started).
    pub fn receive(&mut self, bytes: &[u8], from: A, now_secs: f64) -> Received<'_, A> {
        let none = Received { reply: None, event: None, then: None };
        let d = match decode(bytes, &self.key, self.nonces_of(from, now_secs)) {
            Ok(d) => d,
            Err(DecodeError::Untagged) => {
                self.stats.unauthenticated += 1;
                // An untagged hello gets told that this device needs the key.
                if let Ok(Datagram { message: Message::Hello { console_nonce, .. }, .. }) =
                    decode(bytes, &LinkKey::none(), Nonces::default())
                {
                    return self.refuse(from, RefusalReason::KeyRequired, console_nonce, now_secs);
                }
                return none;
            }
            Err(e) if e.is_unauthenticated() => {
                self.stats.unauthenticated += 1;
                return none;
            }
            Err(_) => {
                self.stats.bad_packets += 1;
                return none;
            }
        };
        if let Message::Hello { console_nonce, .. } = d.message {
            return self.hello(from, d.seq, console_nonce, now_secs);
        }
        let mut event = None;
        if self.peer.is_none_or(|p| p.addr != from) {
            // Not the peer: the confirmation of a pending handshake makes it the peer.
            let Some(i) = self.pending_of(from, now_secs) else { return none };
            let Some(h) = self.pending[i] else { return none };
            if d.seq <= h.last_seq {
                self.stats.replayed += 1;
                return none;
            }
            self.pending[i] = None;
            if matches!(d.message, Message::Bye) {
                return none; // it leaves before it came
            }
            if self.held(now_secs) {
                // Another console confirmed first: this one is told, under its own nonce.
                return self.refuse(from, RefusalReason::Busy, h.nonces.console, now_secs);
            }
            let peer = Peer {
                addr: from,
                nonces: h.nonces,
                last_seq: h.last_seq,
                heard_secs: now_secs,
                commanded: false,
                released: false,
            };
            self.peer = Some(peer);
            self.last_command_seq = 0;
            event = Some(EndpointEvent::Peer { addr: from, at_secs: now_secs });
        }
        if !self.fresh(d.seq, now_secs) {
            return none;
        }
        let obeyed = self.obey(d.seq, d.message, from, now_secs);
        if event.is_none() {
            return Received { reply: None, event: obeyed, then: None };
        }
        Received { reply: None, event, then: obeyed }
    }

    /// A hello from `from`: answered with a hello-ack when the device may take that console
    /// (the handshake then waits for its confirmation), with a refusal when another holds the
    /// device; a hello seen before (a replay) is dropped and counted.
    fn hello(&mut self, from: A, seq: u32, console_nonce: u64, now_secs: f64) -> Received<'_, A> {
        let none = Received { reply: None, event: None, then: None };
        // The peer itself asking again (a retransmission that crossed the ack): acked again.
        if self.peer.is_some_and(|p| p.addr == from && p.nonces.console == console_nonce) {
            if !self.fresh(seq, now_secs) {
                return none;
            }
            let nonces = self.nonces_of(from, now_secs);
            return self.ack(from, nonces, now_secs);
        }
        // A handshake answered and not yet confirmed: its retransmission is acked again.
        let waiting = self.pending_of(from, now_secs);
        if let Some(h) = waiting.and_then(|i| self.pending[i].as_mut()).filter(|h| h.nonces.console == console_nonce) {
            if seq <= h.last_seq {
                self.stats.replayed += 1;
                return none;
            }
            h.last_seq = seq;
            let nonces = h.nonces;
            return self.ack(from, nonces, now_secs);
        }
        // A console's nonce is new for every connection: one seen before is a recorded hello.
        if self.seen_console_nonces.contains(&Some(console_nonce)) {
            self.stats.replayed += 1;
            return none;
        }
        if self.held(now_secs) {
            return self.refuse(from, RefusalReason::Busy, console_nonce, now_secs);
        }
        self.seen_console_nonces[self.handshakes as usize % SEEN_NONCES] = Some(console_nonce);
        self.handshakes += 1;
        let nonces = Nonces { console: console_nonce, device: splitmix64(self.nonce_seed ^ self.handshakes) };
        let h = Pending { addr: from, nonces, last_seq: seq, at_secs: now_secs };
        // One handshake per console: a new one from the same address (a console starting over
        // with a new nonce) replaces its last; else into a free place, else over the oldest (a
        // free place counts as the oldest of all).
        let age = |i: &usize| self.pending[*i].map_or(f64::NEG_INFINITY, |h| h.at_secs);
        let oldest = || (0..PENDING).min_by(|a, b| age(a).total_cmp(&age(b))).unwrap_or(0);
        let slot = self.pending.iter().position(|h| h.is_some_and(|h| h.addr == from)).unwrap_or_else(oldest);
        self.pending[slot] = Some(h);
        self.ack(from, nonces, now_secs)
    }

    fn ack(&mut self, to: A, nonces: Nonces, now_secs: f64) -> Received<'_, A> {
        let ack = Message::HelloAck {
            version: u16::from(PROTOCOL_VERSION),
            console_nonce: nonces.console,
            device_nonce: nonces.device,
        };
        self.seq = self.seq.wrapping_add(1);
        let n = self.encode(self.seq, ack, nonces, Tag::Keyed, now_secs);
        Received { reply: Some(Outgoing { to, bytes: &self.out[..n] }), event: None, then: None }
    }

    /// Does what the peer's datagram `message` (sequence number `seq`) asks.
    fn obey(&mut self, seq: u32, message: Message, from: A, now_secs: f64) -> Option<EndpointEvent<A>> {
        match message {
            Message::Command { pressures_pa, active } => {
                self.stats.commands += 1;
                self.last_command_seq = seq;
                if active && pressures_pa.iter().all(|p| p.is_finite()) {
                    self.sim.write(pressures_pa.map(f64::from));
                    self.last_command_secs = Some(now_secs);
                    if let Some(p) = &mut self.peer {
                        p.commanded = true;
                        p.released = false;
                    }
                    if self.in_safe_state {
                        self.in_safe_state = false;
                        return Some(EndpointEvent::Active { at_secs: now_secs });
                    }
                }
                None
            }
            Message::Bye => {
                self.go_safe();
                self.peer = None;
                Some(EndpointEvent::PeerLeft { addr: from, at_secs: now_secs })
            }
            _ => None,
        }
    }

    /// Takes the peer's sequence number `seq` when it is newer than its last (and hears the
    /// peer); counts a replay when not.
    fn fresh(&mut self, seq: u32, now_secs: f64) -> bool {
        let Some(p) = &mut self.peer else { return false };
        if seq <= p.last_seq {
            self.stats.replayed += 1;
            return false;
        }
        p.last_seq = seq;
        p.heard_secs = now_secs;
        true
    }

    fn refuse(&mut self, to: A, reason: RefusalReason, console_nonce: u64, now_secs: f64) -> Received<'_, A> {
        self.stats.refused_hellos += 1;
        let message = Message::Refused { reason, console_nonce };
        // Told without a tag when the hello had none: that console has no key to check it.
        // A console without the key gets its refusal untagged.
        let tag = if reason == RefusalReason::KeyRequired { Tag::Untagged } else { Tag::Keyed };
        self.seq = self.seq.wrapping_add(1);
        let n = self.encode(self.seq, message, Nonces::default(), tag, now_secs);
        Received {
            reply: Some(Outgoing { to, bytes: &self.out[..n] }),
            event: Some(EndpointEvent::HelloRefused { addr: to, reason, at_secs: now_secs }),
            then: None,
        }
    }

    /// One tick at `now_secs`: the watchdog, the physics caught up with the time (after a
    /// stall the world has moved on), and the frame for the peer.
    pub fn tick(&mut self, now_secs: f64) -> TickOut<'_, A> {
        let event = self.watchdog(now_secs);
        while self.sim.t_secs() < now_secs {
            self.sim.step();
        }
        let Some(peer) = self.peer else {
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
        // Frames are numbered on their own: what the device answers others leaves no gap in them.
        self.frame_seq = self.frame_seq.wrapping_add(1);
        let n = self.encode(self.frame_seq, frame, peer.nonces, Tag::Keyed, now_secs);
        TickOut { event, frame: Some(Outgoing { to: peer.addr, bytes: &self.out[..n] }) }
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

    /// Whether the link is authenticated with a pairing key.
    #[must_use]
    pub const fn is_paired(&self) -> bool {
        self.key.is_paired()
    }

    /// The simulator behind the device.
    #[must_use]
    pub const fn simulator(&self) -> &Simulator {
        &self.sim
    }

    /// The simulator behind the device, to instruct its virtual patient.
    pub const fn simulator_mut(&mut self) -> &mut Simulator {
        &mut self.sim
    }

    /// The simulator's period, s.
    #[must_use]
    pub const fn dt_secs(&self) -> f64 {
        self.sim.dt_secs()
    }

    fn go_safe(&mut self) {
        self.sim.write(self.safe_pa);
        self.in_safe_state = true;
    }

    fn watchdog(&mut self, now_secs: f64) -> Option<EndpointEvent<A>> {
        let silent = self.last_command_secs.is_none_or(|t| now_secs - t > self.watchdog_secs);
        if self.in_safe_state || !silent {
            return None;
        }
        self.go_safe();
        if let Some(p) = &mut self.peer {
            p.released = true;
        }
        self.stats.watchdog_trips += 1;
        let silent_ms = self.last_command_secs.map(|t| (now_secs - t) * 1e3);
        Some(EndpointEvent::WatchdogSafeState { at_secs: now_secs, silent_ms })
    }

    /// Encodes `message` with sequence number `seq` into the send buffer, under `nonces`, with
    /// the key's tag as `tag` says; returns its length.
    fn encode(&mut self, seq: u32, message: Message, nonces: Nonces, tag: Tag, now_secs: f64) -> usize {
        let d = Datagram { seq, timestamp_us: (now_secs * 1e6) as u64, message };
        let none = LinkKey::none();
        encode(&d, if tag == Tag::Keyed { &self.key } else { &none }, nonces, &mut self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{PatientConfig, Protocol, RobotConfig};

    const PC: u8 = 1;
    const STRANGER: u8 = 2;
    const WATCHDOG_SECS: f64 = 0.010;
    const KEY_HEX: &str = "8f1e2d3c4b5a69788796a5b4c3d2e1f00112233445566778899aabbccddeeff0";

    fn endpoint_with(key: LinkKey) -> (RobotConfig, DeviceEndpoint<u8>) {
        let robot = RobotConfig::simulator_default();
        let patient = PatientConfig::builtin("none").expect("none");
        let sim = Simulator::new(&robot, patient, Protocol::seed000().trajectory, 1).expect("sim");
        let safe = robot.safety.safe_pressure_pa;
        (robot, DeviceEndpoint::new(sim, safe, WATCHDOG_SECS, key, 7))
    }

    fn endpoint() -> (RobotConfig, DeviceEndpoint<u8>) {
        endpoint_with(LinkKey::none())
    }

    /// The console side of a test: its key, nonce, sequence numbers and session.
    struct Console {
        key: LinkKey,
        nonce: u64,
        seq: u32,
        session: Nonces,
    }

    impl Console {
        fn new(key: LinkKey, nonce: u64) -> Self {
            Self { key, nonce, seq: 0, session: Nonces::default() }
        }

        fn datagram(&mut self, message: Message) -> Vec<u8> {
            self.seq += 1;
            let mut buf = [0; MAX_DATAGRAM];
            let n = encode(&Datagram { seq: self.seq, timestamp_us: 0, message }, &self.key, self.session, &mut buf);
            buf[..n].to_vec()
        }

        fn hello(&mut self) -> Vec<u8> {
            self.datagram(Message::Hello { version: 2, console_nonce: self.nonce })
        }

        fn command(&mut self, pressures_pa: f32, active: bool) -> Vec<u8> {
            self.datagram(Message::Command { pressures_pa: [pressures_pa; 6], active })
        }

        /// Says hello to `dev` as `addr` at `now`; takes the session from the ack.
        fn connect(&mut self, dev: &mut DeviceEndpoint<u8>, addr: u8, now: f64) -> Option<EndpointEvent<u8>> {
            let hello = self.hello();
            let r = dev.receive(&hello, addr, now);
            let reply = decode(r.reply.expect("an answer").bytes, &self.key, Nonces::default()).expect("valid");
            let Message::HelloAck { console_nonce, device_nonce, .. } = reply.message else {
                panic!("not an ack: {reply:?}")
            };
            assert_eq!(console_nonce, self.nonce, "the ack echoes the console's nonce");
            assert_eq!(r.event, None, "a hello alone makes no peer");
            self.session = Nonces { console: console_nonce, device: device_nonce };
            let confirm = self.datagram(Message::Confirm);
            dev.receive(&confirm, addr, now).event
        }

        /// The frame of a tick at `now_secs`, decoded with this console's session.
        fn frame_at(&self, dev: &mut DeviceEndpoint<u8>, now_secs: f64) -> (Option<EndpointEvent<u8>>, Datagram) {
            let out = dev.tick(now_secs);
            let frame = out.frame.expect("a frame for the peer");
            assert_eq!(frame.to, PC);
            (out.event, decode(frame.bytes, &self.key, self.session).expect("a valid frame"))
        }
    }

    fn pc() -> Console {
        Console::new(LinkKey::none(), 11)
    }

    #[test]
    fn a_hello_is_answered_with_the_session_s_nonces_and_makes_its_sender_the_peer() {
        let (_, mut dev) = endpoint();
        assert_eq!(dev.tick(0.0).frame, None, "no frames before a handshake");
        let mut pc = pc();
        assert_eq!(pc.connect(&mut dev, PC, 0.25), Some(EndpointEvent::Peer { addr: PC, at_secs: 0.25 }));
        assert_ne!(pc.session.device, 0, "the device's nonce");
        // The same console again (an ack lost): answered, no new peer, the same session.
        let session = pc.session;
        assert_eq!(pc.connect(&mut dev, PC, 0.5), None);
        assert_eq!(pc.session, session);
        // Frames go to the peer, numbered on their own, from the device in its safe state.
        let (_, f) = pc.frame_at(&mut dev, 0.5);
        assert_eq!(f.seq, 1);
        assert!(matches!(f.message, Message::Frame { command_seq: 0, safe_state: true, .. }), "{f:?}");
    }

    #[test]
    fn only_the_peer_s_valid_active_commands_reach_the_valves_and_frames_acknowledge_them() {
        let (_, mut dev) = endpoint();
        let mut pc = pc();
        // Before any handshake, and from a stranger after it, commands are ignored.
        assert_eq!(dev.receive(&pc.command(200_000.0, true), PC, 0.0).event, None);
        pc.connect(&mut dev, PC, 0.0);
        let mut stranger = Console::new(LinkKey::none(), 99);
        stranger.seq = 100;
        assert_eq!(dev.receive(&stranger.command(200_000.0, true), STRANGER, 0.001).event, None);
        assert_eq!(dev.stats().commands, 0);
        // Inactive or not finite: counted and acknowledged, not applied.
        assert_eq!(dev.receive(&pc.command(200_000.0, false), PC, 0.001).event, None);
        let nan = pc.command(f32::NAN, true);
        assert_eq!(dev.receive(&nan, PC, 0.001).event, None);
        let (_, f) = pc.frame_at(&mut dev, 0.001);
        assert!(matches!(f.message, Message::Frame { command_seq: 5, safe_state: true, .. }), "{f:?}");
        // A valid one: active from now on, once.
        let r = dev.receive(&pc.command(200_000.0, true), PC, 0.002);
        assert_eq!(r.reply, None);
        assert_eq!(r.event, Some(EndpointEvent::Active { at_secs: 0.002 }));
        assert_eq!(dev.receive(&pc.command(200_000.0, true), PC, 0.003).event, None);
        let (_, f) = pc.frame_at(&mut dev, 0.003);
        assert!(matches!(f.message, Message::Frame { command_seq: 7, safe_state: false, .. }), "{f:?}");
        assert_eq!(dev.stats().commands, 4);
        assert!(!dev.in_safe_state());
    }

    #[test]
    fn silence_longer_than_the_watchdog_sends_the_device_to_its_safe_pressure_and_frees_it() {
        let (robot, mut dev) = endpoint();
        let mut pc = pc();
        pc.connect(&mut dev, PC, 0.0);
        dev.receive(&pc.command(300_000.0, true), PC, 0.1);
        // Within the watchdog time: still active, and still held.
        let (event, _) = pc.frame_at(&mut dev, 0.1 + 0.9 * WATCHDOG_SECS);
        assert_eq!(event, None);
        // Past it: the safe state, by itself, reported once with the silence.
        let (event, f) = pc.frame_at(&mut dev, 0.1 + 1.5 * WATCHDOG_SECS);
        let Some(EndpointEvent::WatchdogSafeState { at_secs, silent_ms: Some(ms) }) = event else {
            panic!("no watchdog event: {event:?}");
        };
        assert!((at_secs - 0.115).abs() < 1e-12 && (ms - 15.0).abs() < 1e-9, "{at_secs} {ms}");
        assert!(matches!(f.message, Message::Frame { safe_state: true, .. }), "{f:?}");
        assert_eq!(pc.frame_at(&mut dev, 0.2).0, None, "one trip, not one a tick");
        assert_eq!(dev.stats().watchdog_trips, 1);
        // The valves were sent to the safe pressure: a second later the muscles are there.
        let (_, f) = pc.frame_at(&mut dev, 1.2);
        let Message::Frame { pressures_pa, t_secs, .. } = f.message else { panic!("{f:?}") };
        assert!(t_secs >= 1.2, "the physics kept up with the time: {t_secs}");
        let safe = robot.safety.safe_pressure_pa;
        assert!(pressures_pa.iter().all(|&p| (f64::from(p) - safe).abs() < 0.01 * safe), "{pressures_pa:?} vs {safe}");
        // A valid command makes it active again.
        let r = dev.receive(&pc.command(300_000.0, true), PC, 1.2);
        assert_eq!(r.event, Some(EndpointEvent::Active { at_secs: 1.2 }));
        // After the watchdog fires, another console may take the device.
        let (event, _) = pc.frame_at(&mut dev, 1.3);
        assert!(matches!(event, Some(EndpointEvent::WatchdogSafeState { .. })), "{event:?}");
        let mut other = Console::new(LinkKey::none(), 12);
        assert_eq!(other.connect(&mut dev, STRANGER, 1.3), Some(EndpointEvent::Peer { addr: STRANGER, at_secs: 1.3 }));
    }

    #[test]
    fn a_second_console_is_refused_while_the_peer_holds_the_device() {
        let (_, mut dev) = endpoint();
        let mut pc = pc();
        pc.connect(&mut dev, PC, 0.0);
        dev.receive(&pc.command(300_000.0, true), PC, 0.001);
        let mut other = Console::new(LinkKey::none(), 12);
        let r = dev.receive(&other.hello(), STRANGER, 0.002);
        assert_eq!(
            r.event,
            Some(EndpointEvent::HelloRefused { addr: STRANGER, reason: RefusalReason::Busy, at_secs: 0.002 })
        );
        let reply = r.reply.expect("a clear answer");
        assert_eq!(reply.to, STRANGER);
        let refusal = decode(reply.bytes, &LinkKey::none(), Nonces::default()).expect("valid").message;
        assert_eq!(refusal, Message::Refused { reason: RefusalReason::Busy, console_nonce: 12 });
        // The same address with a new session is a second console too.
        let mut restarted = Console::new(LinkKey::none(), 13);
        restarted.seq = 50;
        let r = dev.receive(&restarted.hello(), PC, 0.0025);
        assert!(matches!(r.event, Some(EndpointEvent::HelloRefused { reason: RefusalReason::Busy, .. })), "{r:?}");
        // The peer's session goes on undisturbed: its commands obeyed, its frames to it.
        dev.receive(&pc.command(250_000.0, true), PC, 0.003);
        let (_, f) = pc.frame_at(&mut dev, 0.003);
        assert!(matches!(f.message, Message::Frame { safe_state: false, .. }), "{f:?}");
        assert_eq!(dev.stats().refused_hellos, 2);
        // It leaves: safe state, no more frames, and the other may come.
        let bye = pc.datagram(Message::Bye);
        assert_eq!(dev.receive(&bye, PC, 0.004).event, Some(EndpointEvent::PeerLeft { addr: PC, at_secs: 0.004 }));
        assert!(dev.in_safe_state());
        assert_eq!(dev.tick(0.005).frame, None);
        assert_eq!(
            other.connect(&mut dev, STRANGER, 0.006),
            Some(EndpointEvent::Peer { addr: STRANGER, at_secs: 0.006 })
        );
    }

    #[test]
    fn a_console_that_never_commands_holds_the_device_for_the_lease_only() {
        let (_, mut dev) = endpoint();
        pc().connect(&mut dev, PC, 0.0);
        let mut other = Console::new(LinkKey::none(), 12);
        let early = dev.receive(&other.hello(), STRANGER, 0.9 * HANDSHAKE_LEASE_SECS);
        assert!(matches!(early.event, Some(EndpointEvent::HelloRefused { .. })), "{early:?}");
        assert_eq!(
            other.connect(&mut dev, STRANGER, 1.1 * HANDSHAKE_LEASE_SECS),
            Some(EndpointEvent::Peer { addr: STRANGER, at_secs: 1.1 * HANDSHAKE_LEASE_SECS })
        );
    }

    #[test]
    fn with_a_key_untagged_wrongly_tagged_and_replayed_datagrams_are_dropped_and_counted() {
        let key = LinkKey::from_hex(KEY_HEX).expect("key");
        let (_, mut dev) = endpoint_with(key.clone());
        assert!(dev.is_paired());
        // No key: told so, without a tag; counted.
        let mut keyless = Console::new(LinkKey::none(), 5);
        let r = dev.receive(&keyless.hello(), STRANGER, 0.0);
        let refusal = decode(r.reply.expect("an answer").bytes, &LinkKey::none(), Nonces::default()).expect("valid");
        assert_eq!(refusal.message, Message::Refused { reason: RefusalReason::KeyRequired, console_nonce: 5 });
        // A wrong key: no answer at all.
        let wrong = LinkKey::from_hex(&KEY_HEX.replace('8', "9")).expect("key");
        let mut impostor = Console::new(wrong, 6);
        assert_eq!(dev.receive(&impostor.hello(), STRANGER, 0.0), Received { reply: None, event: None, then: None });
        assert_eq!(dev.tick(0.0).frame, None, "no peer from either");
        // The paired console: its session works.
        let mut pc = Console::new(key.clone(), 7);
        pc.connect(&mut dev, PC, 0.001);
        let first = pc.command(300_000.0, true);
        assert!(matches!(dev.receive(&first, PC, 0.002).event, Some(EndpointEvent::Active { .. })));
        // Replayed: the same datagram again, and an older one; dropped, counted.
        assert_eq!(dev.receive(&first, PC, 0.003).event, None);
        let mut replay = Console::new(key.clone(), 7);
        replay.session = pc.session;
        replay.seq = pc.seq - 2;
        assert_eq!(dev.receive(&replay.command(100_000.0, true), PC, 0.003).event, None);
        // A command from another session (an old session's nonces) fails its tag.
        let mut old = Console::new(key, 7);
        old.session = Nonces { console: 7, device: pc.session.device ^ 1 };
        old.seq = 1000;
        dev.receive(&old.command(100_000.0, true), PC, 0.004);
        // Unkeyed, and wrongly keyed, commands from the peer's own address.
        keyless.seq = 2000;
        dev.receive(&keyless.command(100_000.0, true), PC, 0.004);
        let s = dev.stats();
        assert_eq!((s.unauthenticated, s.replayed, s.refused_hellos, s.commands), (4, 2, 1, 1), "{s:?}");
        assert_eq!(dev.stats().bad_packets, 0);
        // None of it reached the valves: the frame still acknowledges the first command.
        let (_, f) = pc.frame_at(&mut dev, 0.005);
        assert!(matches!(f.message, Message::Frame { command_seq: 3, safe_state: false, .. }), "{f:?}");
    }

    #[test]
    fn a_recorded_hello_sent_again_takes_nothing() {
        let key = LinkKey::from_hex(KEY_HEX).expect("key");
        let (_, mut dev) = endpoint_with(key.clone());
        let mut pc = Console::new(key.clone(), 7);
        let hello = pc.hello();
        // The console's real handshake, confirmed; a session; then it leaves.
        let r = dev.receive(&hello, PC, 0.0);
        let ack = decode(r.reply.expect("ack").bytes, &key, Nonces::default()).expect("valid");
        let Message::HelloAck { device_nonce, .. } = ack.message else { panic!("{ack:?}") };
        pc.session = Nonces { console: 7, device: device_nonce };
        assert!(matches!(dev.receive(&pc.datagram(Message::Confirm), PC, 0.0).event, Some(EndpointEvent::Peer { .. })));
        assert_eq!(
            dev.receive(&pc.datagram(Message::Bye), PC, 0.5).event,
            Some(EndpointEvent::PeerLeft { addr: PC, at_secs: 0.5 })
        );
        // The recorded hello, sent again from other ports: dropped, counted, no answer.
        for port in [STRANGER, 3, 4] {
            assert_eq!(dev.receive(&hello, port, 1.0), Received { reply: None, event: None, then: None });
        }
        assert_eq!(dev.stats().replayed, 3);
        // A hello that is never confirmed holds nothing: a real console gets the device.
        let mut lurker = Console::new(key.clone(), 8);
        let r = dev.receive(&lurker.hello(), 5, 1.1);
        assert!(r.reply.is_some() && r.event.is_none(), "answered, no peer: {r:?}");
        assert_eq!(dev.tick(1.1).frame, None, "no frames to a handshake not confirmed");
        let mut next = Console::new(key, 9);
        assert_eq!(next.connect(&mut dev, PC, 1.2), Some(EndpointEvent::Peer { addr: PC, at_secs: 1.2 }));
        // A first command confirms as well, should the confirmation be lost.
        let (_, mut dev) = endpoint();
        let mut pc = Console::new(LinkKey::none(), 10);
        let r = dev.receive(&pc.hello(), PC, 0.0);
        assert!(r.reply.is_some());
        let r = dev.receive(&pc.command(300_000.0, true), PC, 0.001);
        assert_eq!(
            (r.event, r.then),
            (Some(EndpointEvent::Peer { addr: PC, at_secs: 0.001 }), Some(EndpointEvent::Active { at_secs: 0.001 }))
        );
    }

    #[test]
    fn of_two_handshakes_the_first_to_confirm_wins_and_the_other_is_told() {
        let (_, mut dev) = endpoint();
        let (mut a, mut b) = (Console::new(LinkKey::none(), 21), Console::new(LinkKey::none(), 22));
        // Both said hello and got their acks; A confirms first.
        for (c, addr) in [(&mut a, PC), (&mut b, STRANGER)] {
            let r = dev.receive(&c.hello(), addr, 0.0);
            let ack = decode(r.reply.expect("ack").bytes, &LinkKey::none(), Nonces::default()).expect("ack");
            let Message::HelloAck { device_nonce, .. } = ack.message else { panic!("{ack:?}") };
            c.session = Nonces { console: c.nonce, device: device_nonce };
        }
        let r = dev.receive(&a.datagram(Message::Confirm), PC, 0.001);
        assert_eq!(r.event, Some(EndpointEvent::Peer { addr: PC, at_secs: 0.001 }));
        let r = dev.receive(&b.datagram(Message::Confirm), STRANGER, 0.002);
        let refusal = decode(r.reply.expect("told").bytes, &LinkKey::none(), Nonces::default()).expect("valid");
        assert_eq!(refusal.message, Message::Refused { reason: RefusalReason::Busy, console_nonce: 22 });
        // Answers to others leave no gap in the peer's frames.
        let (_, f1) = a.frame_at(&mut dev, 0.003);
        dev.receive(&Console::new(LinkKey::none(), 23).hello(), 9, 0.003);
        let (_, f2) = a.frame_at(&mut dev, 0.004);
        assert_eq!(f2.seq, f1.seq + 1);
    }

    #[test]
    fn a_console_starting_over_from_its_address_replaces_its_handshake() {
        let key = LinkKey::from_hex(KEY_HEX).expect("key");
        let (_, mut dev) = endpoint_with(key.clone());
        // Its first handshake is answered and never confirmed (the ack was lost, say) ...
        let mut first = Console::new(key.clone(), 41);
        assert!(dev.receive(&first.hello(), PC, 0.0).reply.is_some());
        // ... so it starts over from the same socket with a new nonce: that session is the one.
        let mut again = Console::new(key, 42);
        again.seq = first.seq;
        assert_eq!(again.connect(&mut dev, PC, 0.3), Some(EndpointEvent::Peer { addr: PC, at_secs: 0.3 }));
        assert_eq!(dev.stats().unauthenticated, 0, "its confirmation checked under its own session");
    }

    #[test]
    fn a_handshake_expires_and_a_bye_does_not_confirm_it() {
        let (_, mut dev) = endpoint();
        let mut late = Console::new(LinkKey::none(), 31);
        dev.receive(&late.hello(), PC, 0.0);
        // Its confirmation after the lease: nothing (the handshake is gone).
        let r = dev.receive(&late.datagram(Message::Confirm), PC, 1.5 * HANDSHAKE_LEASE_SECS);
        assert_eq!((r.event, r.reply), (None, None));
        let mut leaving = Console::new(LinkKey::none(), 32);
        dev.receive(&leaving.hello(), STRANGER, 2.0);
        let r = dev.receive(&leaving.datagram(Message::Bye), STRANGER, 2.001);
        assert_eq!((r.event, r.then), (None, None), "no peer, no peer_left");
        assert_eq!(dev.tick(2.002).frame, None);
    }

    #[test]
    fn a_damaged_datagram_is_dropped_and_counted() {
        let (_, mut dev) = endpoint();
        let mut bad = pc().hello();
        bad[9] ^= 1;
        let r = dev.receive(&bad, PC, 0.0);
        assert_eq!((r.reply, r.event), (None, None));
        assert_eq!(dev.receive(b"garbage", PC, 0.0).reply, None);
        assert_eq!(dev.stats().bad_packets, 2);
        assert_eq!(dev.tick(0.0).frame, None, "a damaged hello makes no peer");
    }
}
