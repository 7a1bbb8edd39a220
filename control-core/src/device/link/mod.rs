//! The device link: a versioned binary protocol over UDP to a networked I/O controller, and
//! [`UdpDevice`], the PC side of it, in [`udp`]; the wire format in [`protocol`]; the device side,
//! without a socket, in [`endpoint`] ([`DeviceEndpoint`]), which `tonus emulate` runs behind a
//! socket as a separate process.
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
//! before ([`command_range_pa`](crate::device::DeviceFrame::command_range_pa)), so a command
//! that arrives late (a loaded PC or network) is not mistaken for a valve that does not follow.

pub mod endpoint;
pub mod protocol;
pub mod udp;

pub use endpoint::{DeviceEndpoint, EndpointEvent, EndpointStats, Outgoing, Received, TickOut};
pub use protocol::{Datagram, DecodeError, MAX_DATAGRAM, Message, PROTOCOL_VERSION, decode, encode};
pub use udp::{SENT_COMMANDS, UdpDevice};
