//! Runs the seed-000 experiment grid in simulation, prints the metrics table and checks the
//! four findings of seed 000 (SPEC §3.6).
//!
//! `cargo run --release -p control-core --example findings -- [SEEDS] [DURATION_SECS]`
//! Reads the assets at run time (from the repository root) so they can be tuned without
//! rebuilding.

use control_core::config::{PatientConfig, Protocol, RobotConfig};
use control_core::metrics::{SegmentMetrics, segment_metrics};
use control_core::runner::{HeadlessRunner, SessionSetup};
use control_core::stage::Stage;

fn main() {
    let mut args = std::env::args().skip(1);
    let seeds: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(3);
    let duration: f64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(100.0);
    let read = |p: &str| std::fs::read_to_string(p).expect(p);
    let robot = RobotConfig::from_ron(&read("assets/robot/simulator.ron")).expect("robot");
    let base = Protocol::from_ron(&read("assets/protocols/seed000_tracking.ron")).expect("protocol");
    let patient = |n: &str| PatientConfig::from_ron(&read(&format!("assets/patients/{n}.ron"))).expect("patient");
    let run = |p: &str, stage: Stage, mech: f64, seed: u64| -> SegmentMetrics {
        let mut protocol = base.clone();
        protocol.mech_stiffness_n_per_m = mech;
        let setup = SessionSetup {
            robot: robot.clone(),
            protocol: protocol.clone(),
            patient: patient(p),
            stage,
            duration_secs: duration,
            seed,
            patient_pseudonym: "P-000".into(),
        };
        let session = HeadlessRunner::new(setup).expect("setup").run(|_, _| {});
        let m = segment_metrics(&session.samples, protocol.trajectory.movement_dir(), session.header.dt_secs)[0];
        println!(
            "| {p} | {stage} | {mech} | {seed} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
            m.mean_distance_m * 1e3,
            m.mean_abs_error_movement_m * 1e3,
            m.mean_abs_error_cross_m * 1e3,
            m.mean_abs_force_movement_n,
            m.mean_abs_force_cross_n
        );
        m
    };
    println!(
        "| patient | stage | mech N/m | seed | distance mm | err move mm | err cross mm | force move N | force cross N |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let mechs = [40.0, 83.0, 160.0];
    let mut ok = [true; 4];
    for seed in 1..=seeds {
        let none: Vec<_> = mechs.iter().map(|&k| run("none", Stage::Passive, k, seed)).collect();
        ok[0] &= none[0].mean_distance_m > none[1].mean_distance_m && none[1].mean_distance_m > none[2].mean_distance_m;
        let act: Vec<_> = mechs.iter().map(|&k| run("healthy", Stage::Active, k, seed)).collect();
        ok[1] &= act[0].mean_distance_m < act[1].mean_distance_m && act[1].mean_distance_m < act[2].mean_distance_m;
        let p = run("healthy", Stage::Passive, 83.0, seed);
        let aa = run("healthy", Stage::ActiveAssistive, 83.0, seed);
        let a = act[1];
        ok[2] &= p.mean_distance_m < a.mean_distance_m
            && aa.mean_distance_m < a.mean_distance_m
            && aa.mean_abs_error_movement_m <= 1.5 * p.mean_abs_error_movement_m
            && aa.mean_abs_error_cross_m <= 1.5 * p.mean_abs_error_cross_m;
        ok[3] &= aa.mean_abs_force_movement_n > p.mean_abs_force_movement_n
            && aa.mean_abs_force_movement_n > a.mean_abs_force_movement_n;
    }
    for (i, f) in ok.iter().enumerate() {
        println!("finding {}: {}", i + 1, if *f { "holds" } else { "FAILS" });
    }
}
