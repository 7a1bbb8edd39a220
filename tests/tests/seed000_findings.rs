//! The four conclusions of seed 000 hold in simulation at the seed's settings, for every seed
//! tried (five virtual subjects, like the seed's five), not for one tuned seed.

use control_core::procedures::experiment::ExperimentConfig;

#[test]
fn the_four_findings_of_seed_000_hold_for_every_seed() {
    let cfg = ExperimentConfig::shipped().expect("configs");
    for seed in 1..=5 {
        let r = cfg.run_seed(seed).expect("runs");
        for (i, holds) in r.findings.iter().enumerate() {
            assert!(holds, "finding {} fails for seed {seed}: {:#?}", i + 1, r.runs);
        }
    }
}
