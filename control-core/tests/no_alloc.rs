//! The control tick allocates nothing: a counting global allocator watches 10 000 controller
//! updates (and simulator steps) after warm-up.
//!
//! `unsafe` is allowed in this file only: implementing `GlobalAlloc` requires it. The
//! implementation forwards to the system allocator and adds a counter.
#![allow(unsafe_code)]

use control_core::config::{PatientConfig, Protocol, RobotConfig};
use control_core::controller::{ControlInput, Controller};
use control_core::sim::Simulator;
use control_core::stage::Stage;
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
fn controller_and_simulator_ticks_do_not_allocate() {
    let robot = RobotConfig::simulator_default();
    let protocol = Protocol::seed000();
    let patient = PatientConfig::builtin("impaired").expect("patient");
    let mut sim = Simulator::new(&robot, patient, protocol.trajectory, 7).expect("sim");
    let mut controller = Controller::new(&robot, &protocol, Stage::ActiveAssistive);
    let dt = sim.dt_secs();
    let tick = |sim: &mut Simulator, controller: &mut Controller| {
        let frame = sim.read();
        let input = ControlInput { t_secs: frame.t_secs, joints: frame.joints, force_n: frame.force_n };
        let out = controller.update(&input, dt);
        sim.write(out.pressure.pressures_pa);
        sim.step();
        out
    };
    for _ in 0..100 {
        tick(&mut sim, &mut controller);
    }
    let before = allocations();
    let mut checksum = 0.0;
    for i in 0..10_000 {
        if i == 5_000 {
            // A stage change happens inside the tick loop too.
            controller.set_stage(Stage::Active);
        }
        checksum += tick(&mut sim, &mut controller).feedback_force_n.x;
    }
    let after = allocations();
    assert!(checksum.is_finite());
    assert_eq!(after - before, 0, "the control tick allocated {} times", after - before);
}

#[test]
fn the_counter_does_count() {
    // Guards the test above against a counter that never moves.
    let before = allocations();
    let v: Vec<u64> = std::hint::black_box(vec![1, 2, 3]);
    assert_eq!(v.len(), 3);
    assert!(allocations() > before);
}
