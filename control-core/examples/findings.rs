//! Runs the seed-000 experiment grid with the assets read from disk at run time (so they can
//! be tuned without rebuilding), prints the table and checks the four findings.
//!
//! `cargo run --release -p control-core --example findings -- [SEEDS] [DURATION_SECS]`
//! (from the repository root). `tonus experiment seed000` does the same with the shipped,
//! compiled-in configs.

use control_core::config::{PatientConfig, Protocol, RobotConfig};
use control_core::procedures::experiment::ExperimentConfig;

#[expect(clippy::too_many_lines, reason = "an example reads top to bottom")]
fn main() {
    let mut args = std::env::args().skip(1);
    let seeds: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(3);
    let duration_secs: f64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(100.0);
    let read = |p: &str| std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{p}: {e}"));
    let patient = |n: &str| PatientConfig::from_ron(&read(&format!("assets/patients/{n}.ron"))).expect("patient");
    let cfg = ExperimentConfig {
        robot: RobotConfig::from_ron(&read("assets/robot/simulator.ron")).expect("robot"),
        protocol: Protocol::from_ron(&read("assets/protocols/seed000_tracking.ron")).expect("protocol"),
        none: patient("none"),
        healthy: patient("healthy"),
        duration_secs,
    };
    println!(
        "| patient | stage | mech N/m | seed | distance mm | err move mm | err cross mm | force move N | force cross N |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let mut ok = [true; 4];
    for seed in 1..=seeds {
        let r = cfg.run_seed(seed).expect("run");
        for g in &r.runs {
            let m = g.metrics;
            println!(
                "| {} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
                g.patient,
                g.stage,
                g.mech_stiffness_n_per_m,
                g.seed,
                m.mean_distance_m * 1e3,
                m.mean_abs_error_movement_m * 1e3,
                m.mean_abs_error_cross_m * 1e3,
                m.mean_abs_force_movement_n,
                m.mean_abs_force_cross_n
            );
        }
        let get = |p: &str, st: &str, k: f64| {
            r.runs
                .iter()
                .find(|g| g.patient == p && g.stage.name() == st && (g.mech_stiffness_n_per_m - k).abs() < 1e-9)
                .expect("cell")
                .metrics
        };
        let d = |m: control_core::session::metrics::SegmentMetrics| m.mean_distance_m;
        let (n40, n83, n160) =
            (get("none", "passive", 40.0), get("none", "passive", 83.0), get("none", "passive", 160.0));
        let (a40, a83, a160) =
            (get("healthy", "active", 40.0), get("healthy", "active", 83.0), get("healthy", "active", 160.0));
        let (p, aa) = (get("healthy", "passive", 83.0), get("healthy", "active-assistive", 83.0));
        println!(
            "margins seed {seed}: f1 {:.3} f2 {:.3} f3 {:.3}/{:.3} f4 {:.3}",
            (d(n40) / d(n83)).min(d(n83) / d(n160)) - 1.0,
            (d(a83) / d(a40)).min(d(a160) / d(a83)) - 1.0,
            (d(a83) / d(p)).min(d(a83) / d(aa)) - 1.0,
            1.5 - (aa.mean_abs_error_movement_m / p.mean_abs_error_movement_m)
                .max(aa.mean_abs_error_cross_m / p.mean_abs_error_cross_m),
            (aa.mean_abs_force_movement_n / p.mean_abs_force_movement_n)
                .min(aa.mean_abs_force_movement_n / a83.mean_abs_force_movement_n)
                - 1.0
        );
        for (o, f) in ok.iter_mut().zip(r.findings) {
            *o &= f;
        }
    }
    for (i, f) in ok.iter().enumerate() {
        println!("finding {}: {}", i + 1, if *f { "holds" } else { "FAILS" });
    }
}
