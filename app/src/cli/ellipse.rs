//! `tonus ellipse`: the stiffness maps of seed 000 (eq. 1, 2, 8) at one posture.

use super::args::{bounded, bounded_list};
use super::output::print_json;
use crate::disk::files;
use anyhow::{Result, bail};
use clap::{ArgGroup, Args};
use control_core::model::kinematics::{ArmGeometry, JointAngles};
use control_core::model::math::{Mat2, Mat2Ext};
use control_core::model::stiffness::{Feasibility, MuscleStiffness, StiffnessEllipse, StiffnessRange, feasibility};
use serde::Serialize;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `tonus ellipse`.
#[derive(Debug, Args)]
#[command(group(ArgGroup::new("given").required(true).args(["muscle", "endpoint"])), allow_negative_numbers = true)]
pub struct EllipseArgs {
    /// Upper-arm length l1, m.
    #[arg(long, value_parser = bounded("--l1"))]
    pub l1: f64,
    /// Forearm length l2, m.
    #[arg(long, value_parser = bounded("--l2"))]
    pub l2: f64,
    /// Shoulder angle θ1, rad.
    #[arg(long, value_parser = bounded("--theta1"), allow_hyphen_values = true)]
    pub theta1: f64,
    /// Elbow angle θ2 relative to the upper arm, rad.
    #[arg(long, value_parser = bounded("--theta2"), allow_hyphen_values = true)]
    pub theta2: f64,
    /// Muscle stiffness K1,K2,K3 (shoulder, elbow, bi-articular), N·m/rad.
    #[arg(long, value_parser = bounded_list::<3>("--muscle"), allow_hyphen_values = true)]
    pub muscle: Option<[f64; 3]>,
    /// Endpoint stiffness KXX,KXY,KYY, N/m.
    #[arg(long, value_parser = bounded_list::<3>("--endpoint"), allow_hyphen_values = true)]
    pub endpoint: Option<[f64; 3]>,
    /// Robot config whose muscle ranges and singularity margin apply. Default: the simulator's.
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// A stiffness ellipse in the JSON: its principal stiffnesses and the direction of its major axis.
#[derive(Debug, Serialize)]
struct EllipseJson {
    /// `[major, minor]`, N/m.
    principal_stiffness_n_per_m: [f64; 2],
    /// Of the major axis, in (−π/2, π/2].
    major_axis_angle_rad: f64,
}

impl EllipseJson {
    fn of(k: Mat2) -> Self {
        let e = StiffnessEllipse::of(k);
        Self {
            principal_stiffness_n_per_m: [e.major_n_per_m, e.minor_n_per_m],
            major_axis_angle_rad: e.major_axis_angle_rad,
        }
    }
}

/// `ellipse --muscle … --json`.
#[derive(Debug, Serialize)]
struct MuscleJson {
    /// `[[kxx, kxy], [kyx, kyy]]`.
    endpoint_stiffness_n_per_m: [[f64; 2]; 2],
    #[serde(flatten)]
    ellipse: EllipseJson,
    joint_stiffness_nm_per_rad: [[f64; 2]; 2],
    /// No negative muscle stiffness.
    muscles_physical: bool,
    /// The endpoint stiffness has an ellipse at all.
    positive_definite: bool,
}

/// `ellipse --endpoint … --json`.
#[derive(Debug, Serialize)]
struct EndpointJson {
    /// `[k1, k2, k3]` (eq. 8).
    muscle_stiffness_nm_per_rad: [f64; 3],
    feasible: bool,
    pair_feasible: [bool; 3],
    /// Per pair `[min, max]`.
    ranges_nm_per_rad: [[f64; 2]; 3],
    #[serde(flatten)]
    ellipse: EllipseJson,
    /// When infeasible.
    #[serde(skip_serializing_if = "Option::is_none")]
    nearest_feasible: Option<NearestJson>,
}

/// `ellipse --endpoint … --json`: the nearest feasible ellipse.
#[derive(Debug, Serialize)]
struct NearestJson {
    muscle_stiffness_nm_per_rad: [f64; 3],
    endpoint_stiffness_n_per_m: [[f64; 2]; 2],
    #[serde(flatten)]
    ellipse: EllipseJson,
    /// Frobenius distance to the endpoint stiffness asked for.
    distance_n_per_m: f64,
    /// How "nearest" is measured.
    metric: &'static str,
}

impl EndpointJson {
    fn of(k_cmd: Mat2, f: &Feasibility, ranges: &[StiffnessRange; 3]) -> Self {
        Self {
            muscle_stiffness_nm_per_rad: f.required.to_array(),
            feasible: f.feasible(),
            pair_feasible: f.pair_feasible,
            ranges_nm_per_rad: ranges.map(|r| [r.min_nm_per_rad, r.max_nm_per_rad]),
            ellipse: EllipseJson::of(k_cmd),
            nearest_feasible: f.nearest.map(|n| NearestJson {
                muscle_stiffness_nm_per_rad: n.muscle.to_array(),
                endpoint_stiffness_n_per_m: n.endpoint_n_per_m.to_rows(),
                ellipse: EllipseJson::of(n.endpoint_n_per_m),
                distance_n_per_m: n.distance_n_per_m,
                metric: "frobenius norm of the endpoint stiffness difference, over the pairs' ranges",
            }),
        }
    }
}

/// Runs `tonus ellipse`.
///
/// # Errors
/// A singular posture or an unreadable robot config.
pub fn run(a: &EllipseArgs) -> Result<ExitCode> {
    let robot = files::robot_config(a.robot.as_deref())?;
    let arm = ArmGeometry { l1_m: a.l1, l2_m: a.l2 };
    let q = JointAngles::new(a.theta1, a.theta2);
    let sin2 = a.theta2.sin().abs();
    if sin2 < robot.singularity_margin {
        bail!(
            "posture θ2 = {} rad is within the singularity margin (|sin θ2| = {sin2:.4} < {}): \
             the arm is (nearly) stretched or folded and the endpoint stiffness is unbounded",
            a.theta2,
            robot.singularity_margin
        );
    }
    if let Some(k) = a.muscle {
        return muscle_to_endpoint(a, &arm, q, k);
    }
    let Some([kxx, kxy, kyy]) = a.endpoint else { bail!("give --muscle or --endpoint") };
    endpoint_to_muscle(a, &arm, q, Mat2::symmetric(kxx, kxy, kyy), &robot.stiffness_range)
}

/// `--endpoint`: the muscle stiffness it needs, its feasibility and the nearest feasible ellipse.
fn endpoint_to_muscle(
    a: &EllipseArgs,
    arm: &ArmGeometry,
    q: JointAngles,
    k_cmd: Mat2,
    ranges: &[StiffnessRange; 3],
) -> Result<ExitCode> {
    let Some(f) = feasibility(k_cmd, arm, q, ranges).filter(|f| f.required.to_array().iter().all(|k| k.is_finite()))
    else {
        bail!("the muscle stiffness overflows (not a finite number): use smaller endpoint stiffnesses")
    };
    if a.json {
        print_json(&EndpointJson::of(k_cmd, &f, ranges));
        return Ok(ExitCode::SUCCESS);
    }
    let req = f.required.to_array();
    crate::outln!("muscle stiffness (eq. 8): k1 = {:.4}, k2 = {:.4}, k3 = {:.4} N·m/rad", req[0], req[1], req[2]);
    for (i, name) in ["shoulder", "elbow", "bi-articular"].iter().enumerate() {
        crate::outln!(
            "  {name:<13} {:>9.4}  range {:.3}..{:.3}  {}",
            req[i],
            ranges[i].min_nm_per_rad,
            ranges[i].max_nm_per_rad,
            if f.pair_feasible[i] { "ok" } else { "OUT OF RANGE" }
        );
    }
    match f.nearest {
        None => crate::outln!("feasible"),
        Some(n) => {
            let e = StiffnessEllipse::of(n.endpoint_n_per_m);
            crate::outln!(
                "infeasible; nearest feasible ellipse (least Frobenius distance, {:.3} N/m):",
                n.distance_n_per_m
            );
            let [m1, m2, m3] = n.muscle.to_array();
            crate::outln!("  muscles {m1:.4}, {m2:.4}, {m3:.4} N·m/rad");
            let k = n.endpoint_n_per_m;
            crate::outln!("  endpoint [[{:.3}, {:.3}], [{:.3}, {:.3}]] N/m", k.m11, k.m12, k.m21, k.m22);
            crate::outln!(
                "  principal {:.3} / {:.3} N/m at {:.4} rad",
                e.major_n_per_m,
                e.minor_n_per_m,
                e.major_axis_angle_rad
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `--muscle`: endpoint stiffness and its ellipse.
fn muscle_to_endpoint(a: &EllipseArgs, arm: &ArmGeometry, q: JointAngles, [k1, k2, k3]: [f64; 3]) -> Result<ExitCode> {
    let m = MuscleStiffness::new(k1, k2, k3);
    let Some(k) = m.endpoint_stiffness(arm, q).filter(|k| k.all_finite()) else {
        bail!("the endpoint stiffness overflows (not a finite number): use smaller muscle stiffnesses")
    };
    // Muscles only add stiffness: a negative k is not a muscle, and an indefinite K is no ellipse.
    let muscles_physical = [k1, k2, k3].iter().all(|&v| v >= 0.0);
    let positive_definite = StiffnessEllipse::of(k).minor_n_per_m > 0.0;
    if a.json {
        print_json(&MuscleJson {
            endpoint_stiffness_n_per_m: k.to_rows(),
            ellipse: EllipseJson::of(k),
            joint_stiffness_nm_per_rad: m.joint_stiffness().to_rows(),
            muscles_physical,
            positive_definite,
        });
    } else {
        let e = StiffnessEllipse::of(k);
        crate::outln!("endpoint stiffness K = J⁻ᵀ Kj J⁻¹ (N/m):");
        crate::outln!("  [{:10.3} {:10.3}]", k.m11, k.m12);
        crate::outln!("  [{:10.3} {:10.3}]", k.m21, k.m22);
        crate::outln!(
            "principal stiffness {:.3} / {:.3} N/m, major axis at {:.4} rad ({:.1}°)",
            e.major_n_per_m,
            e.minor_n_per_m,
            e.major_axis_angle_rad,
            e.major_axis_angle_rad.to_degrees()
        );
        if !muscles_physical {
            crate::outln!("note: a negative muscle stiffness is not physical (muscles only add stiffness)");
        }
        if !positive_definite {
            crate::outln!("note: K is not positive definite, so it has no stiffness ellipse");
        }
    }
    Ok(ExitCode::SUCCESS)
}
