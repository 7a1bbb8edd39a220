//! Benchmarks of the control tick and the simulator (SPEC §9):
//! - `controller_tick`: one `Controller::update` (target ≤ 2 µs median, no allocation — the
//!   allocation part is proven by `tests/no_alloc.rs`);
//! - `closed_loop_tick`: read → control → write → physics, one tick of the simulator;
//! - `session_100s`: a whole 100 s, 1 kHz simulated session streamed into the session format
//!   in memory (target ≥ 1000× real time, i.e. ≤ 100 ms).

use control_core::config::{PatientConfig, Protocol, RobotConfig};
use control_core::control::controller::{ControlInput, Controller};
use control_core::model::stage::Stage;
use control_core::session::runner::{HeadlessRunner, SessionSetup};
use control_core::sim::Simulator;
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn warmed_up() -> (Simulator, Controller) {
    let robot = RobotConfig::simulator_default();
    let protocol = Protocol::seed000();
    let mut sim = Simulator::new(&robot, PatientConfig::builtin("healthy").expect("patient"), protocol.trajectory, 1)
        .expect("sim");
    let mut controller = Controller::new(&robot, &protocol, Stage::ActiveAssistive);
    for _ in 0..2000 {
        let f = sim.read();
        let out = controller.update(&ControlInput { t_secs: f.t_secs, joints: f.joints, force_n: f.force_n }, 0.001);
        sim.write(out.pressure.pressures_pa);
        sim.step();
    }
    (sim, controller)
}

fn controller_tick(c: &mut Criterion) {
    // Replay 10 s of recorded sensor frames through a fresh controller, one per iteration, so
    // the controller sees what it sees in a session (not a constant input).
    let (mut sim, mut recording_controller) = warmed_up();
    let inputs: Vec<ControlInput> = (0..10_000)
        .map(|_| {
            let f = sim.read();
            let input = ControlInput { t_secs: f.t_secs, joints: f.joints, force_n: f.force_n };
            let out = recording_controller.update(&input, 0.001);
            sim.write(out.pressure.pressures_pa);
            sim.step();
            input
        })
        .collect();
    let fresh = recording_controller.clone();
    let mut controller = fresh.clone();
    let mut i = 0;
    c.bench_function("controller_tick", |b| {
        b.iter(|| {
            if i == inputs.len() {
                i = 0;
                controller = fresh.clone();
            }
            let out = controller.update(black_box(&inputs[i]), 0.001);
            i += 1;
            black_box(out.feedback_force_n)
        });
    });
}

fn closed_loop_tick(c: &mut Criterion) {
    let (mut sim, mut controller) = warmed_up();
    c.bench_function("closed_loop_tick", |b| {
        b.iter(|| {
            let f = sim.read();
            let out =
                controller.update(&ControlInput { t_secs: f.t_secs, joints: f.joints, force_n: f.force_n }, 0.001);
            sim.write(out.pressure.pressures_pa);
            sim.step();
            black_box(out.feedback_force_n)
        });
    });
}

fn session_100s(c: &mut Criterion) {
    let setup = SessionSetup {
        robot: RobotConfig::simulator_default(),
        protocol: Protocol::seed000(),
        patient: PatientConfig::builtin("healthy").expect("patient"),
        stage: Stage::ActiveAssistive,
        duration_secs: 100.0,
        seed: 1,
        patient_pseudonym: "bench".into(),
        faults: Vec::new(),
    };
    let mut group = c.benchmark_group("session");
    group.sample_size(10);
    group.bench_function("session_100s", |b| {
        b.iter(|| {
            let mut runner = HeadlessRunner::new(setup.clone()).expect("runner");
            // The samples in memory; writing the file is the app's (see `tonus bench record`).
            let mut samples = Vec::with_capacity(100_000);
            while let Some(s) = runner.step() {
                samples.push(s);
            }
            black_box((samples.len(), runner.finish().len()))
        });
    });
    group.finish();
}

/// One frame of the device link encoded and decoded, with and without the pairing tag: what
/// the tag costs each datagram.
fn link_frame(c: &mut Criterion) {
    use control_core::device::link::{Datagram, LinkKey, MAX_DATAGRAM, Message, Nonces, decode, encode};
    use control_core::model::kinematics::JointAngles;
    use control_core::model::math::Vec2;
    let frame = Message::Frame {
        command_seq: 7,
        t_secs: 1.25,
        joints: JointAngles::new(-0.2, 1.6),
        force_n: Vec2::new(0.5, -3.0),
        pressures_pa: [1e5; 6],
        safe_state: false,
    };
    let d = Datagram { seq: 42, timestamp_us: 1, message: frame };
    let nonces = Nonces { console: 1, device: 2 };
    let paired = LinkKey::from_hex(&"3c".repeat(32)).expect("key");
    for (name, key) in [("link_frame_untagged", LinkKey::none()), ("link_frame_tagged", paired)] {
        let mut buf = [0_u8; MAX_DATAGRAM];
        c.bench_function(name, |b| {
            b.iter(|| {
                let n = encode(std::hint::black_box(&d), &key, nonces, &mut buf);
                decode(&buf[..n], &key, nonces).expect("valid")
            });
        });
    }
}

criterion_group!(benches, controller_tick, closed_loop_tick, session_100s, link_frame);
criterion_main!(benches);
