//! What the device endpoint tells its owner: the events its operator hears of, its counters,
//! and the datagrams to send with what was received or ticked.

use crate::device::link::protocol::RefusalReason;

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
    /// A hello the device did not take, answered with a refusal.
    HelloRefused {
        /// Who said hello.
        addr: A,
        /// Why it was refused.
        reason: RefusalReason,
        /// When, s since the device started.
        at_secs: f64,
    },
    /// The peer said bye: the device went to its safe state and is free.
    PeerLeft {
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
    /// Datagrams dropped for a missing or wrong pairing tag.
    pub unauthenticated: u64,
    /// Datagrams from the peer dropped for a sequence number not newer than the last.
    pub replayed: u64,
    /// Hellos refused because another console held the device (or without a needed tag).
    pub refused_hellos: u64,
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
    /// An answer to send at once (the hello-ack or a refusal).
    pub reply: Option<Outgoing<'a, A>>,
    /// What happened, to report.
    pub event: Option<EndpointEvent<A>>,
    /// What happened after it, to report (a handshake confirmed by a first command: the peer,
    /// then the valves active).
    pub then: Option<EndpointEvent<A>>,
}

/// What a tick of the device asks of the owner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickOut<'a, A> {
    /// What happened, to report (the watchdog).
    pub event: Option<EndpointEvent<A>>,
    /// The frame for the peer, when there is one.
    pub frame: Option<Outgoing<'a, A>>,
}
