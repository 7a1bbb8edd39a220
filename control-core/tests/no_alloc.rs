//! The control tick allocates nothing: a counting global allocator watches 10 000 ticks
//! (device read, safety check, controller, device write, simulator physics) after warm-up,
//! and a tick that trips.
//!
//! `unsafe` is allowed in this file only: implementing `GlobalAlloc` requires it. The
//! implementation forwards to the system allocator and adds a counter.
#![allow(unsafe_code)]

use control_core::config::{PatientConfig, Protocol, RobotConfig};
use control_core::control::controller::Controller;
use control_core::device::{Device, Fault, FaultKind, SimDevice};
use control_core::model::stage::Stage;
use control_core::runtime::safety::SafetySupervisor;
use control_core::runtime::tick::TickCore;
use control_core::sim::Simulator;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    /// Allocations made by this thread (other test threads and the harness do not count).
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

fn count() {
    // `try_with`: during thread teardown the slot may already be gone.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: forwards every call unchanged to `System`, which upholds the `GlobalAlloc` contract.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same layout the caller gave us.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_control_tick_does_not_allocate() {
    // The real tick: simulator as a device → safety supervisor → controller → device.
    let robot = RobotConfig::simulator_default();
    let protocol = Protocol::seed000();
    let patient = PatientConfig::builtin("impaired").expect("patient");
    let sim = Simulator::new(&robot, patient, protocol.trajectory, 7).expect("sim");
    let mut device = SimDevice::new(sim, &robot, Vec::new());
    device.configure(&robot).expect("configure");
    device.activate().expect("activate");
    let controller = Controller::new(&robot, &protocol, Stage::ActiveAssistive);
    let dt = 1.0 / robot.rate_hz;
    let mut core = TickCore::new(device, controller, SafetySupervisor::new(&robot, 0.0), dt).with_virtual_patient();
    for i in 0..100_u32 {
        core.tick(f64::from(i) * dt, 0.0);
    }
    let before = allocations();
    let mut checksum = 0.0;
    for i in 100..10_100_u32 {
        if i == 5_000 {
            // A stage change happens inside the tick loop too.
            core.set_stage(Stage::Active);
        }
        let out = core.tick(f64::from(i) * dt, 0.0);
        assert!(out.new_trip.is_none(), "unexpected trip {:?}", out.new_trip);
        checksum += core.output().feedback_force_n.x;
    }
    let after = allocations();
    assert!(checksum.is_finite());
    assert_eq!(after - before, 0, "the control tick allocated {} times", after - before);
}

#[test]
fn tripping_does_not_allocate_either() {
    let robot = RobotConfig::simulator_default();
    let protocol = Protocol::seed000();
    let sim =
        Simulator::new(&robot, PatientConfig::builtin("none").expect("patient"), protocol.trajectory, 7).expect("sim");
    let faults = vec![Fault { kind: FaultKind::SensorNan, at_secs: 0.05 }];
    let mut device = SimDevice::new(sim, &robot, faults);
    device.configure(&robot).expect("configure");
    device.activate().expect("activate");
    let dt = 1.0 / robot.rate_hz;
    let controller = Controller::new(&robot, &protocol, Stage::Passive);
    let mut core = TickCore::new(device, controller, SafetySupervisor::new(&robot, 0.0), dt).with_virtual_patient();
    core.tick(0.0, 0.0);
    let before = allocations();
    let mut trips = 0;
    for i in 1..200_u32 {
        trips += usize::from(core.tick(f64::from(i) * dt, 0.0).new_trip.is_some());
    }
    assert_eq!(allocations() - before, 0);
    assert_eq!(trips, 1);
}

#[test]
fn the_counter_does_count() {
    // Guards the test above against a counter that never moves.
    let before = allocations();
    let v: Vec<u64> = std::hint::black_box(vec![1, 2, 3]);
    assert_eq!(v.len(), 3);
    assert!(allocations() > before);
}
