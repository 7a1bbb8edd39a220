//! The device link: a versioned, authenticated binary protocol over UDP to a networked I/O
//! controller, and [`UdpDevice`], the PC side of it, in [`udp`]; the wire format in
//! [`protocol`]; the device side, without a socket, in [`endpoint`] ([`DeviceEndpoint`]), which
//! `tonus emulate` runs behind a socket as a separate process.
//!
//! # Protocol, version 2
//! Every datagram is little-endian:
//!
//! | bytes | field |
//! |---|---|
//! | 4 | magic `TNUS` |
//! | 1 | protocol version (2) |
//! | 1 | kind: 1 hello, 2 hello-ack, 3 command, 4 frame, 5 refused, 6 bye, 7 confirm |
//! | 1 | flags: bit 0 — tagged with the pairing key |
//! | 1 | reserved, 0 |
//! | 4 | sequence number of the sender (starts at 1, +1 per datagram) |
//! | 8 | sender's timestamp, µs since it started |
//! | n | payload (by kind, below) |
//! | 16 | tag: HMAC-SHA-256 with the pairing key over the session's two nonces (`u64` console, `u64` device) and all the bytes before the tag, truncated to 16 bytes; zeros without a key |
//! | 4 | CRC-32 (IEEE) of all the bytes before it |
//!
//! Payloads: hello (console → device) — protocol version (`u16`) and the console's nonce
//! (`u64`, random per session); hello-ack (device → console) — protocol version, the console's
//! nonce echoed and the device's nonce (`u64`, new per handshake); command (console → device)
//! — six valve pressures (`f32`, Pa, order `1+ 1− 2+ 2− 3+ 3−`) and a flags byte (bit 0:
//! active); frame (device → console) — the sequence number of the last command it applied
//! (`u32`), device time (`f64`, s), joint angles θ1, θ2 (`f64`, rad), handle force x, y (`f64`,
//! N), six pressures (`f32`, Pa) and a flags byte (bit 0: in its own safe state); refused
//! (device → console) — a reason byte (1: another console holds the device, 2: the device
//! needs the pairing key) and the console's nonce echoed; bye and confirm (console → device) —
//! empty. The handshake is hello, hello-ack, confirm: the device takes a console as its peer
//! only once it confirms (or sends a first command) under both nonces, so a recorded hello sent
//! again takes nothing; a hello whose console nonce was seen before is dropped as a replay. A
//! handshake waits for its confirmation at most 1 s; a confirmation that comes when another
//! console got the device first is answered with a refusal. The console is connected when the
//! device's first frame of the session comes; none within 300 ms of its confirmation, it starts
//! again with a new nonce. The device numbers its frames on their own (its answers to other
//! consoles leave no gap in them).
//! The handshake's messages are tagged over their own nonces (the hello and the refusal over
//! the console's and zero); every other datagram over both nonces of the session, so a
//! datagram recorded in one session fails the tag in any other.
//!
//! A datagram with a wrong length, magic, version, kind or CRC is dropped and counted as bad;
//! with a pairing key, one without the tag or with a wrong tag is dropped and counted as
//! unauthenticated; one from the peer whose sequence number is not newer than the last is
//! dropped and counted as replayed; a gap in the frame sequence counts as lost frames. A
//! link without a key is allowed only on the loopback address.
//!
//! The device holds one console at a time (see [`endpoint`]): a hello from another is
//! answered with a refusal until the peer says bye, its watchdog fires, or — before its first
//! command — it is silent for [`HANDSHAKE_LEASE_SECS`]. When the device's watchdog puts it in
//! its safe state, its frames say so and the PC's supervisor trips `device_link_lost` naming
//! the device's safe state.
//!
//! The command sequence number in each frame is what lets the PC's safety supervisor model
//! the valves on the commands the device really had: [`UdpDevice`] keeps its last
//! [`SENT_COMMANDS`] commands and gives each frame the range of those applied since the frame
//! before ([`command_range_pa`](crate::device::DeviceFrame::command_range_pa)), so a command
//! that arrives late (a loaded PC or network) is not mistaken for a valve that does not follow.

pub mod endpoint;
pub mod protocol;
pub mod udp;

pub use endpoint::{DeviceEndpoint, EndpointEvent, EndpointStats, HANDSHAKE_LEASE_SECS, Outgoing, Received, TickOut};
pub use protocol::{
    Datagram, DecodeError, LinkKey, MAX_DATAGRAM, Message, Nonces, PROTOCOL_VERSION, RefusalReason, TAG_BYTES, decode,
    encode,
};
pub use udp::{NO_KEY_OFF_LOOPBACK, SENT_COMMANDS, UdpDevice};
