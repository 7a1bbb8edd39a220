//! `tonus emulate`: the simulator behind the UDP device-link protocol, as its own process,
//! with its own watchdog: no valid command for `--watchdog-ms` → its safe state, by itself.
//! One JSON line per event on stdout; on SIGTERM/SIGINT a last `stats` line and exit 0.

use super::output::EmulateEvent;
use crate::disk::files;
use anyhow::{Context, Result, bail};
use clap::Args;
use control_core::device::link::{DeviceEndpoint, EndpointEvent, LinkKey, PROTOCOL_VERSION, RefusalReason};
use control_core::model::stage::Stage;
use control_core::runtime::{MonotonicClock, Pacer};
use control_core::sim::Simulator;
use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;

/// Arguments of `tonus emulate`.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct EmulateArgs {
    /// Address to listen on, e.g. `127.0.0.1:9870` (port 0: any free port, printed).
    #[arg(long)]
    pub listen: String,
    /// Who holds the handle: a virtual patient (none, healthy, impaired, or a patient RON file),
    /// or `probe`, the identification probe that `tonus identify` needs.
    #[arg(long, default_value = "healthy")]
    pub patient: String,
    /// The stage the virtual patient behaves in: passive, active-assistive, active, resistive,
    /// force-training. The link carries frames and commands, not what the therapist tells the
    /// patient (a real patient hears it, or reads the patient window), so the emulator's
    /// patient is told here: it takes part (in this stage) while a console drives the device,
    /// and rests (passive) before, after and in the device's safe state — a patient does not
    /// push a vented robot with the session's force.
    #[arg(long, default_value = "passive", value_parser = super::simulate::parse_stage)]
    pub stage: Stage,
    /// Random seed.
    #[arg(long, default_value_t = 1, value_parser = super::args::bounded_count::<u64>("--seed"))]
    pub seed: u64,
    /// No valid command for this long → safe state, ms.
    #[arg(long, default_value_t = 10.0, value_parser = super::args::bounded("--watchdog-ms"))]
    pub watchdog_ms: f64,
    /// Robot config (RON). Default: the shipped simulator.
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// File holding the device link's pairing key (64 hexadecimal digits), shared with the
    /// console; it replaces the robot config's `pairing_key`.
    #[arg(long)]
    pub pairing_key_file: Option<PathBuf>,
    /// The virtual patient holds this posture (m) with its own arm impedance and does not react
    /// (for `tonus assess --device udp://…`); its true endpoint impedance there is printed in
    /// the `listening` event.
    #[arg(long, value_parser = super::args::bounded_list::<2>("--posture"), allow_hyphen_values = true)]
    pub hold: Option<[f64; 2]>,
}

fn event(e: &EmulateEvent) {
    let Ok(v) = super::output::to_json(e) else { return };
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{v}");
    let _ = out.flush();
}

/// Prints what the device did as its JSON line.
fn report(e: EndpointEvent<SocketAddr>) {
    match e {
        EndpointEvent::Peer { addr, at_secs } => {
            event(&EmulateEvent::Peer { addr: addr.to_string(), at_secs });
        }
        EndpointEvent::HelloRefused { addr, reason, at_secs } => {
            let reason = match reason {
                RefusalReason::Busy => "busy",
                RefusalReason::KeyRequired => "key_required",
            };
            event(&EmulateEvent::HelloRefused { addr: addr.to_string(), reason, at_secs });
        }
        EndpointEvent::PeerLeft { addr, at_secs } => event(&EmulateEvent::PeerLeft { addr: addr.to_string(), at_secs }),
        EndpointEvent::Active { at_secs } => event(&EmulateEvent::Active { at_secs }),
        EndpointEvent::WatchdogSafeState { at_secs, silent_ms } => {
            event(&EmulateEvent::WatchdogSafeState { at_secs, silent_ms });
        }
    }
}

/// The virtual patient takes part in `stage` while the device is driven, and rests otherwise.
fn instruct(sim: &mut Simulator, e: &EndpointEvent<SocketAddr>, stage: Stage) {
    match e {
        EndpointEvent::Active { .. } => sim.instruct_patient(stage),
        EndpointEvent::PeerLeft { .. } | EndpointEvent::WatchdogSafeState { .. } => {
            sim.instruct_patient(Stage::Passive);
        }
        EndpointEvent::Peer { .. } | EndpointEvent::HelloRefused { .. } => {}
    }
}

/// Runs `tonus emulate`: the device side of the link ([`DeviceEndpoint`]) behind a socket,
/// paced by the control loop's [`Pacer`] at the simulator's rate.
///
/// # Errors
/// A bad address, config or patient.
pub fn run(a: &EmulateArgs) -> Result<ExitCode> {
    let stop = super::exit::interrupt_flag();
    let robot = files::robot_config_with_key(a.robot.as_deref(), a.pairing_key_file.as_deref())?;
    let key = LinkKey::from_config(robot.pairing_key.as_ref());
    let protocol = files::protocol(None)?;
    let probe = a.patient == "probe";
    let patient = files::patient(if probe { "none" } else { &a.patient })?;
    let (socket, local) = bind(a, &key)?;
    let nonce_seed = getrandom_seed()?;
    let mut sim = Simulator::new(&robot, patient, protocol.trajectory, a.seed).context("cannot start the simulator")?;
    sim.set_force_training(protocol.force_training);
    sim.set_reach(protocol.reach);
    sim.set_force_ramp_secs(protocol.stage_ramp_secs);
    if probe {
        sim.attach_probe(control_core::sim::probe::ProbeConfig::around(robot.rest_tip_m));
    }
    if let Some([x, y]) = a.hold {
        sim.hold_patient(Some(control_core::Vec2::new(x, y))).map_err(|e| anyhow::anyhow!("--hold {x},{y}: {e}"))?;
    }
    let paired = key.is_paired();
    let hold_stiffness_n_per_m =
        sim.patient().hold_impedance().map(|h| control_core::procedures::assess::rows(h.stiffness_n_per_m));
    let mut device = DeviceEndpoint::new(sim, robot.safety.safe_pressure_pa, a.watchdog_ms / 1000.0, key, nonce_seed);
    event(&EmulateEvent::Listening {
        addr: local.to_string(),
        protocol_version: PROTOCOL_VERSION,
        paired,
        hold_stiffness_n_per_m,
    });

    let (frames_sent, at_secs) = serve(&mut device, &socket, stop, a.stage);
    let stats = device.stats();
    event(&EmulateEvent::Stats {
        bad_packets: stats.bad_packets,
        unauthenticated: stats.unauthenticated,
        replayed: stats.replayed,
        refused_hellos: stats.refused_hellos,
        commands: stats.commands,
        frames_sent,
        watchdog_trips: stats.watchdog_trips,
        at_secs,
    });
    Ok(ExitCode::SUCCESS)
}

/// The emulator's socket at `--listen`, non-blocking, and its address; without a pairing `key`
/// only on the loopback address (and said).
///
/// # Errors
/// An address that cannot be bound, or one off the loopback without a key.
fn bind(a: &EmulateArgs, key: &LinkKey) -> Result<(UdpSocket, SocketAddr)> {
    let socket = UdpSocket::bind(&a.listen).with_context(|| format!("--listen {}: cannot bind", a.listen))?;
    socket.set_nonblocking(true).context("non-blocking socket")?;
    let local = socket.local_addr().context("local address")?;
    if !key.is_paired() {
        if !local.ip().is_loopback() {
            bail!("--listen {}: {}", a.listen, control_core::device::link::NO_KEY_OFF_LOOPBACK);
        }
        crate::errln!(
            "warning: no pairing key: any process on this machine can talk to the device at {local} (allowed on the \
             loopback address only)"
        );
    }
    Ok((socket, local))
}

/// Serves the link until `stop`: every packet received answered, and a tick (a frame to the
/// peer) per period, paced by sleeping; `stage` is what a new session starts in. The frames
/// sent, and the emulator's time at the end, s.
fn serve(
    device: &mut DeviceEndpoint<SocketAddr>,
    socket: &UdpSocket,
    stop: &std::sync::atomic::AtomicBool,
    stage: Stage,
) -> (u64, f64) {
    // Sleep only, no spinning: the emulator shares the machine with the PC side's loop.
    let mut pacer = Pacer::new(MonotonicClock::new(), device.dt_secs(), 0.0, f64::INFINITY);
    let mut frames_sent = 0_u64;
    let mut recv = [0_u8; 2048];
    while !stop.load(Ordering::Relaxed) {
        let (now, _) = pacer.wait();
        while let Ok((n, from)) = socket.recv_from(&mut recv) {
            let r = device.receive(&recv[..n], from, now);
            if let Some(reply) = r.reply {
                let _ = socket.send_to(reply.bytes, reply.to);
            }
            for e in [r.event, r.then].into_iter().flatten() {
                instruct(device.simulator_mut(), &e, stage);
                report(e);
            }
        }
        let tick = device.tick(now);
        let event = tick.event;
        if let Some(frame) = tick.frame
            && socket.send_to(frame.bytes, frame.to).is_ok()
        {
            frames_sent += 1;
        }
        if let Some(e) = event {
            instruct(device.simulator_mut(), &e, stage);
            report(e);
        }
    }
    (frames_sent, pacer.clock_secs())
}

/// A random seed for the device's session nonces.
fn getrandom_seed() -> Result<u64> {
    getrandom::u64().map_err(|e| anyhow::anyhow!("no random numbers for the session nonces: {e}"))
}
