//! `tonus damping`: the robot viscosity that gives patient and robot together a chosen damping
//! ratio (seed 002, eq. 4), from a patient's impedance given or looked up in seed 002's table.

use super::args::bounded;
use super::output::print_json;
use anyhow::{Result, anyhow, bail};
use clap::{ArgGroup, Args};
use control_core::model::impedance::damping::{
    DampingInputs, SEED002_ROBOT_MASS_KG, SEED002_ROBOT_STIFFNESS_N_PER_M, robot_damping_ns_per_m,
};
use control_core::model::impedance::table::{Condition, HumanImpedanceTable};
use serde::Serialize;
use std::process::ExitCode;

/// Arguments of `tonus damping`.
#[derive(Debug, Args)]
#[command(
    group(ArgGroup::new("patient").required(true).args(["me", "table"])),
    allow_negative_numbers = true
)]
pub struct DampingArgs {
    /// The damping ratio ζ of patient and robot together.
    #[arg(long, value_parser = bounded("--zeta"))]
    pub zeta: f64,
    /// The patient's inertia `M_e`, kg (with --be and --ke).
    #[arg(long, value_parser = bounded("--me"), requires_all = ["be", "ke"])]
    pub me: Option<f64>,
    /// The patient's viscosity `B_e`, N·s/m.
    #[arg(long, value_parser = bounded("--be"), requires = "me")]
    pub be: Option<f64>,
    /// The patient's stiffness `K_e`, N/m.
    #[arg(long, value_parser = bounded("--ke"), requires = "me")]
    pub ke: Option<f64>,
    /// Take `M_e`, `B_e`, `K_e` from seed 002's Table I for this subject: A, B or C (with
    /// --condition, --distance-cm and --force-n).
    #[arg(long, requires_all = ["condition", "distance_cm", "force_n"], conflicts_with_all = ["me", "be", "ke"])]
    pub table: Option<String>,
    /// The table's condition: I (heel on the ground) or II (heel off).
    #[arg(long, value_parser = parse_condition, requires = "table")]
    pub condition: Option<Condition>,
    /// The table's distance l, cm (80–95).
    #[arg(long, value_parser = bounded("--distance-cm"), requires = "table")]
    pub distance_cm: Option<f64>,
    /// The table's foot force `F_d`, N (0–40).
    #[arg(long, value_parser = bounded("--force-n"), requires = "table", allow_hyphen_values = true)]
    pub force_n: Option<f64>,
    /// The robot's inertia `M_r`, kg (seed 002: 2.0).
    #[arg(long, value_parser = bounded("--mr"), default_value_t = SEED002_ROBOT_MASS_KG)]
    pub mr: f64,
    /// The robot's stiffness `K_r`, N/m (seed 002: 500).
    #[arg(long, value_parser = bounded("--kr"), default_value_t = SEED002_ROBOT_STIFFNESS_N_PER_M)]
    pub kr: f64,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

fn parse_condition(s: &str) -> Result<Condition, String> {
    Condition::parse(s).ok_or_else(|| format!("'{s}' is not a condition: I (heel on the ground) or II (heel off)"))
}

/// `damping --json`.
#[derive(Debug, Serialize)]
struct DampingJson {
    robot_damping_ns_per_m: f64,
    me: f64,
    be: f64,
    ke: f64,
    mr: f64,
    kr: f64,
    zeta: f64,
    /// `table` (seed 002's Table I, with subject, condition, distance and force) or `given`.
    source: String,
}

/// Runs `tonus damping`.
///
/// # Errors
/// A table query the table refuses, or an infeasible ζ (a negative robot damping).
pub fn run(a: &DampingArgs) -> Result<ExitCode> {
    let (me, be, ke, source) = match (&a.table, a.me, a.be, a.ke) {
        (Some(subject), ..) => {
            let (Some(condition), Some(distance), Some(force)) = (a.condition, a.distance_cm, a.force_n) else {
                bail!("--table needs --condition, --distance-cm and --force-n");
            };
            let table = HumanImpedanceTable::seed002().map_err(|e| anyhow!("{e}"))?;
            let z = table.lookup(subject, condition, distance, force).map_err(|e| anyhow!("--table: {e}"))?;
            let source = format!(
                "table: seed 002 Table I, subject {subject}, condition {}, {distance} cm, {force} N",
                condition.name()
            );
            (z.mass_kg, z.damping_ns_per_m, z.stiffness_n_per_m, source)
        }
        (None, Some(me), Some(be), Some(ke)) => (me, be, ke, "given".to_owned()),
        _ => bail!("give the patient's impedance: --me, --be and --ke, or --table with its query"),
    };
    let inputs = DampingInputs { me_kg: me, be_ns_per_m: be, ke_n_per_m: ke, mr_kg: a.mr, kr_n_per_m: a.kr };
    let b = robot_damping_ns_per_m(a.zeta, &inputs).map_err(|e| anyhow!("{e}"))?;
    if a.json {
        print_json(&DampingJson { robot_damping_ns_per_m: b, me, be, ke, mr: a.mr, kr: a.kr, zeta: a.zeta, source });
    } else {
        // Numbers in few characters (`1e-300`, not 300 zeros).
        let c = control_core::model::math::compact;
        crate::outln!("robot damping B_r = {b:.2} N·s/m for ζ = {}", c(a.zeta));
        crate::outln!("  patient M_e {} kg, B_e {} N·s/m, K_e {} N/m ({source})", c(me), c(be), c(ke));
        crate::outln!("  robot   M_r {} kg, K_r {} N/m", c(a.mr), c(a.kr));
    }
    Ok(ExitCode::SUCCESS)
}
