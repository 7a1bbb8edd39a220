//! `tonus emulate`: the simulator behind the UDP device-link protocol, as its own process,
//! with its own watchdog: no valid command for `--watchdog-ms` → its safe state, by itself.
//! One JSON line per event on stdout; on SIGTERM/SIGINT a last `stats` line and exit 0.

use super::output::EmulateEvent;
use super::positive;
use crate::disk::files;
use anyhow::{Context, Result};
use clap::Args;
use control_core::device::link::{Datagram, MAX_DATAGRAM, Message, PROTOCOL_VERSION, decode, encode};
use control_core::sim::Simulator;
use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// Arguments of `tonus emulate`.
#[derive(Debug, Args)]
pub struct EmulateArgs {
    /// Address to listen on, e.g. `127.0.0.1:9870` (port 0: any free port, printed).
    #[arg(long)]
    pub listen: String,
    /// Who holds the handle: a virtual patient (none, healthy, impaired, or a patient RON file),
    /// or `probe`, the identification probe that `tonus identify` needs.
    #[arg(long, default_value = "healthy")]
    pub patient: String,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// No valid command for this long → safe state, ms.
    #[arg(long, default_value_t = 10.0, value_parser = positive)]
    pub watchdog_ms: f64,
    /// Robot config (RON). Default: the shipped simulator.
    #[arg(long)]
    pub robot: Option<PathBuf>,
}

fn event(e: &EmulateEvent) {
    let Ok(v) = super::output::to_json(e) else { return };
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{v}");
    let _ = out.flush();
}

/// Runs `tonus emulate`.
///
/// # Errors
/// A bad address, config or patient.
#[allow(clippy::too_many_lines)] // one event loop, read top to bottom
pub fn run(a: &EmulateArgs) -> Result<ExitCode> {
    let stop = super::interrupt_flag()?;
    let robot = files::robot_config(a.robot.as_deref())?;
    let protocol = files::protocol(None)?;
    let probe = a.patient == "probe";
    let patient = files::patient(if probe { "none" } else { &a.patient })?;
    let socket = UdpSocket::bind(&a.listen).with_context(|| format!("--listen {}: cannot bind", a.listen))?;
    socket.set_nonblocking(true).context("non-blocking socket")?;
    let local = socket.local_addr().context("local address")?;
    let mut sim = Simulator::new(&robot, patient, protocol.trajectory, a.seed).context("cannot start the simulator")?;
    if probe {
        sim.attach_probe(control_core::sim::probe::ProbeConfig::around(robot.rest_tip_m));
    }
    let safe = [robot.safety.safe_pressure_pa; 6];
    sim.precharge(safe);
    sim.write(safe);
    event(&EmulateEvent::Listening { addr: local.to_string(), protocol_version: PROTOCOL_VERSION });

    let watchdog = a.watchdog_ms / 1000.0;
    let started = Instant::now();
    let dt = sim.dt_secs();
    let mut peer: Option<SocketAddr> = None;
    let mut in_safe_state = true;
    let mut last_command: Option<f64> = None;
    let (mut bad_packets, mut commands, mut frames_sent, mut watchdog_trips, mut seq) =
        (0_u64, 0_u64, 0_u64, 0_u64, 0_u32);
    let mut last_command_seq = 0_u32;
    let mut buf = [0_u8; MAX_DATAGRAM];
    let mut recv = [0_u8; 2048];
    let mut tick: u64 = 0;
    while !stop.load(Ordering::Relaxed) {
        let now = started.elapsed().as_secs_f64();
        while let Ok((n, from)) = socket.recv_from(&mut recv) {
            match decode(&recv[..n]) {
                Ok(d) => match d.message {
                    Message::Hello { .. } => {
                        seq = seq.wrapping_add(1);
                        let ack = Datagram {
                            seq,
                            timestamp_us: (now * 1e6) as u64,
                            message: Message::HelloAck { version: u16::from(PROTOCOL_VERSION) },
                        };
                        let len = encode(&ack, &mut buf);
                        let _ = socket.send_to(&buf[..len], from);
                        if peer != Some(from) {
                            peer = Some(from);
                            event(&EmulateEvent::Peer { addr: from.to_string(), at_secs: now });
                        }
                    }
                    Message::Command { pressures_pa, active } if Some(from) == peer => {
                        commands += 1;
                        last_command_seq = d.seq;
                        if active && pressures_pa.iter().all(|p| p.is_finite()) {
                            sim.write(pressures_pa.map(f64::from));
                            last_command = Some(now);
                            if in_safe_state {
                                in_safe_state = false;
                                event(&EmulateEvent::Active { at_secs: now });
                            }
                        }
                    }
                    _ => {}
                },
                Err(_) => bad_packets += 1,
            }
        }
        // The watchdog: the device must not rely on the PC.
        if !in_safe_state && last_command.is_none_or(|t| now - t > watchdog) {
            sim.write(safe);
            in_safe_state = true;
            watchdog_trips += 1;
            event(&EmulateEvent::WatchdogSafeState { at_secs: now, silent_ms: last_command.map(|t| (now - t) * 1e3) });
        }
        // Physics keeps up with the wall clock (after a stall, the world has moved on).
        while sim.t_secs() < now {
            sim.step();
        }
        if let Some(p) = peer {
            let f = sim.read();
            seq = seq.wrapping_add(1);
            let frame = Datagram {
                seq,
                timestamp_us: (now * 1e6) as u64,
                message: Message::Frame {
                    command_seq: last_command_seq,
                    t_secs: f.t_secs,
                    joints: f.joints,
                    force_n: f.force_n,
                    pressures_pa: f.pressures_pa.map(|v| v as f32),
                    safe_state: in_safe_state,
                },
            };
            let len = encode(&frame, &mut buf);
            if socket.send_to(&buf[..len], p).is_ok() {
                frames_sent += 1;
            }
        }
        tick += 1;
        let due = Duration::from_secs_f64(tick as f64 * dt);
        if let Some(wait) = due.checked_sub(started.elapsed()) {
            std::thread::sleep(wait);
        }
    }
    event(&EmulateEvent::Stats {
        bad_packets,
        commands,
        frames_sent,
        watchdog_trips,
        at_secs: started.elapsed().as_secs_f64(),
    });
    Ok(ExitCode::SUCCESS)
}
