//! The impedance assessment on the simulator (seed 002, SPEC §3.8; `tonus assess --device
//! sim`): the robot holds the hand at a posture in the passive stage (a path of zero amplitude),
//! the virtual patient is told to hold it and not to react, and the robot adds
//! [`PerturbationPlan`]'s pulses to its target — out and back in eight directions, a few
//! millimetres at the hand. The session is recorded as any other; the tip position and handle
//! force from the first pulse on are fitted with [`estimate`] (2-D), and the result becomes an
//! [`EventKind::Assessment`] in the session. The virtual patient's true endpoint impedance at
//! the posture is known ([`crate::sim::patient::Patient::hold_impedance`]), so the estimate can
//! be checked against it.

use crate::config::{PatientConfig, Protocol, RobotConfig};
use crate::model::impedance::EndpointImpedance;
use crate::model::impedance::estimate::{EstimateError, EstimateOptions, ImpedanceFit, Record, estimate};
use crate::model::impedance::perturbation::PerturbationPlan;
use crate::model::math::{Mat2, Vec2};
use crate::model::stage::{DirectionalStiffness, Stage};
use crate::model::trajectory::Trajectory;
use crate::session::runner::{HeadlessRunner, RunError, SessionSetup};
use crate::session::{Event, EventKind, Session};

/// The robot's control stiffness while it holds the posture and makes the pulses, N/m (the
/// stages' upper limit).
pub const ASSESS_STIFFNESS_N_PER_M: f64 = 1000.0;

/// What an assessment run needs.
#[derive(Clone, Debug)]
pub struct AssessSetup {
    /// Robot.
    pub robot: RobotConfig,
    /// Protocol (its stage stiffness and mechanical stiffness hold the posture; its path is
    /// replaced by the posture).
    pub protocol: Protocol,
    /// Virtual patient.
    pub patient: PatientConfig,
    /// The posture held, m.
    pub posture_m: Vec2,
    /// The pulses.
    pub plan: PerturbationPlan,
    /// Random seed.
    pub seed: u64,
    /// Patient pseudonym stored in the session.
    pub patient_pseudonym: String,
}

/// What an assessment gives.
#[derive(Clone, Debug)]
pub struct Assessment {
    /// The recorded session, its last events the assessment and the end.
    pub session: Session,
    /// The estimate.
    pub fit: ImpedanceFit,
    /// The virtual patient's true endpoint impedance at the posture (`None` for `none`, who
    /// holds nothing).
    pub truth: Option<EndpointImpedance>,
}

/// Why an assessment gave no estimate.
#[derive(Debug, thiserror::Error)]
pub enum AssessError {
    /// The session could not start (posture out of reach, …).
    #[error(transparent)]
    Run(#[from] RunError),
    /// The virtual patient's arm cannot reach the posture.
    #[error(transparent)]
    Patient(#[from] crate::sim::Unreachable),
    /// A safety trip stopped the pulses.
    #[error("the assessment was stopped by a safety trip: {0}")]
    Tripped(String),
    /// The recording gave no estimate.
    #[error("no estimate: {0}")]
    Estimate(#[from] EstimateError),
}

/// A gap between samples longer than this is a stall of the loop: the fit window it falls in
/// is left out, s.
pub const STALL_SECS: f64 = 0.005;

/// Rows of a [`Mat2`].
#[must_use]
pub fn rows(m: Mat2) -> [[f64; 2]; 2] {
    [[m[(0, 0)], m[(0, 1)]], [m[(1, 0)], m[(1, 1)]]]
}

/// The largest error of an entry of `est` against `truth`, as a share of `truth`'s largest
/// entry (off-diagonal entries are small: against themselves they would read as large).
#[must_use]
pub fn relative_error(est: Mat2, truth: Mat2) -> f64 {
    let scale = truth.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    est.iter().zip(truth.iter()).map(|(e, t)| (e - t).abs() / scale).fold(0.0, f64::max)
}

/// The session's setup for an assessment: the path replaced by the posture, passive, as long
/// as the plan.
#[must_use]
pub fn session_setup(a: &AssessSetup) -> SessionSetup {
    let mut protocol = a.protocol.clone();
    protocol.trajectory = Trajectory { centre_m: a.posture_m, amplitude_m: 0.0, ..protocol.trajectory };
    // The robot holds the posture as stiffly as a stage may (seed 002's motor table imposed
    // its perturbation): the stiffer the robot, the less the patient's own force noise moves
    // the hand, and the less that noise biases the estimate.
    protocol.stage_stiffness.passive =
        DirectionalStiffness { movement_n_per_m: ASSESS_STIFFNESS_N_PER_M, cross_n_per_m: ASSESS_STIFFNESS_N_PER_M };
    SessionSetup {
        robot: a.robot.clone(),
        protocol,
        patient: a.patient.clone(),
        stage: Stage::Passive,
        duration_secs: a.plan.end_secs(),
        seed: a.seed,
        patient_pseudonym: a.patient_pseudonym.clone(),
        faults: Vec::new(),
    }
}

/// Estimates the endpoint impedance from a session's samples from `from_secs` on (tip
/// position and handle force, 2-D), fitting the pulses and their settling only, each with a
/// baseline of its own ([`PerturbationPlan::window`], [`Record::fit_windows`]): between
/// pulses the hand moves only with the patient's own force noise, which correlates the
/// displacement with the force error and biases least squares (the stiffness low along the
/// compliant directions); within a pulse the window's baseline takes up the noise's slow part.
///
/// The samples are put on an even grid of the session's period first (a real-time loop over a
/// device link misses periods now and then), interpolated linearly over a few missed periods;
/// a window with a longer stall in it ([`STALL_SECS`]) is left out whole, so a stall of the
/// loop never stretches a pulse (cut in two with a baseline each, a pulse's halves bias K).
///
/// # Errors
/// See [`estimate`].
pub fn estimate_from(
    session: &Session,
    plan: &PerturbationPlan,
    from_secs: f64,
) -> Result<ImpedanceFit, EstimateError> {
    use std::collections::BTreeSet;
    let s: Vec<_> = session.samples.iter().filter(|s| s.t_secs >= from_secs).collect();
    let dt = session.header.dt_secs;
    let (Some(first), Some(last)) = (s.first(), s.last()) else {
        return Err(EstimateError::TooShort { got: 0, needed: EstimateOptions::default().min_samples });
    };
    let n = ((last.t_secs - first.t_secs) / dt + 1e-6).floor() as usize + 1;
    let (mut t, mut windows) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut position = vec![Vec::with_capacity(n), Vec::with_capacity(n)];
    let mut force = vec![Vec::with_capacity(n), Vec::with_capacity(n)];
    let mut j = 0;
    let mut stalled = BTreeSet::new();
    for i in 0..n {
        let ti = (i as f64).mul_add(dt, first.t_secs);
        while j + 2 < s.len() && s[j + 1].t_secs <= ti {
            j += 1;
        }
        let (a, b) = (s[j], s[(j + 1).min(s.len() - 1)]);
        let span = b.t_secs - a.t_secs;
        let w = if span > 0.0 { ((ti - a.t_secs) / span).clamp(0.0, 1.0) } else { 0.0 };
        let tip = a.tip_m + (b.tip_m - a.tip_m) * w;
        let f = a.force_n + (b.force_n - a.force_n) * w;
        t.push(ti);
        position[0].push(tip.x);
        position[1].push(tip.y);
        force[0].push(f.x);
        force[1].push(f.y);
        windows.push(plan.window(ti));
        if span > STALL_SECS {
            stalled.insert(plan.window(ti));
        }
    }
    for w in &mut windows {
        if stalled.contains(w) {
            *w = 0;
        }
    }
    let record = Record { t_secs: &t, position_m: &position, force_n: &force, fit_windows: Some(&windows) };
    estimate(&record, &EstimateOptions::default())
}

/// The assessment event of a fit at `posture_m` over `[from_secs, to_secs]`.
#[must_use]
pub fn event(fit: &ImpedanceFit, posture_m: Vec2, from_secs: f64, to_secs: f64) -> Event {
    Event {
        t_secs: to_secs,
        kind: EventKind::Assessment {
            posture_m: [posture_m.x, posture_m.y],
            from_secs,
            to_secs,
            mass_kg: rows(fit.mass_kg),
            damping_ns_per_m: rows(fit.damping_ns_per_m),
            stiffness_n_per_m: rows(fit.stiffness_n_per_m),
            r_squared: fit.r_squared,
            residual_rms_n: fit.residual_rms_n,
        },
    }
}

/// Runs an assessment on the simulator.
///
/// # Errors
/// A posture out of the robot's or the patient's reach, a trip, or a recording the estimator
/// refuses.
pub fn assess_on_simulator(a: &AssessSetup) -> Result<Assessment, AssessError> {
    let mut runner = HeadlessRunner::new(session_setup(a))?;
    let core = runner.core_mut();
    core.controller_mut().set_perturbation(Some(a.plan));
    let sim = core.device_mut().simulator_mut();
    sim.hold_patient(Some(a.posture_m)).map_err(AssessError::Patient)?;
    let truth = sim.patient().hold_impedance();
    let mut session = runner.run(|_, _| {});
    if let Some(trip) = session.events.iter().find_map(|e| match &e.kind {
        EventKind::Trip { cause, detail } => Some(format!("{cause}: {detail}")),
        _ => None,
    }) {
        return Err(AssessError::Tripped(trip));
    }
    let fit = add_assessment(&mut session, &a.plan, a.posture_m)?;
    Ok(Assessment { session, fit, truth })
}

/// Fits a recorded assessment session (from half a second before the first pulse: the arm has
/// settled at the posture by then) and adds the assessment event before its end event, for the
/// simulator's run and for one recorded live over the device link alike.
///
/// # Errors
/// See [`estimate_from`].
pub fn add_assessment(
    session: &mut Session,
    plan: &PerturbationPlan,
    posture_m: Vec2,
) -> Result<ImpedanceFit, EstimateError> {
    let from = (plan.start_secs - 0.5).max(0.0);
    let to = session.samples.last().map_or(0.0, |s| s.t_secs);
    let fit = estimate_from(session, plan, from)?;
    let ended = session.events.pop_if(|e| matches!(e.kind, EventKind::Ended { .. }));
    session.events.push(event(&fit, posture_m, from, to));
    session.events.extend(ended);
    Ok(fit)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup(patient: &str, posture: Vec2, seed: u64) -> AssessSetup {
        AssessSetup {
            robot: RobotConfig::simulator_default(),
            protocol: Protocol::seed000(),
            patient: PatientConfig::builtin(patient).expect("patient"),
            posture_m: posture,
            plan: PerturbationPlan::standard(),
            seed,
            patient_pseudonym: "P-assess".into(),
        }
    }

    /// A real-time loop misses periods: samples gone in stalls of 60 ms in the middle of every
    /// fifth pulse (and single ticks elsewhere) leave the estimate where it was, as the fit
    /// leaves the stalled pulses out instead of stretching them over the gap.
    #[test]
    fn stalls_of_the_loop_do_not_bend_the_estimate() {
        let a = assess_on_simulator(&setup("healthy", Vec2::new(0.35, 0.175), 1)).expect("assessment");
        let plan = PerturbationPlan::standard();
        let mut holed = a.session.clone();
        let stalled = |t: f64| {
            let k = ((t - plan.start_secs) / plan.period_secs).floor();
            let s = t - plan.start_secs - k * plan.period_secs;
            (k as i64 % 5 == 2 && (0.07..0.13).contains(&s)) || ((t * 1000.0).round() as i64 % 97 == 0)
        };
        holed.samples.retain(|s| !stalled(s.t_secs));
        assert!(holed.samples.len() + 1000 < a.session.samples.len());
        let truth = a.truth.expect("truth");
        let fit = estimate_from(&holed, &plan, plan.start_secs - 0.5).expect("a fit");
        let k = relative_error(fit.stiffness_n_per_m, truth.stiffness_n_per_m);
        let b = relative_error(fit.damping_ns_per_m, truth.damping_ns_per_m);
        assert!(k < 0.05 && b < 0.05, "K {k} B {b}");
        // Stretching the gaps (the samples taken as if evenly spaced) would not be close.
        assert!(relative_error(fit.stiffness_n_per_m, a.fit.stiffness_n_per_m) < 0.02);
    }

    /// On the simulator the estimate is checked against the virtual patient's true endpoint
    /// impedance at the posture, two postures (the ellipse turns) and three seeds: K, B and M
    /// each within 5% of its matrix's largest entry (issue 13), and the stiffness ellipse's
    /// major axis within 5°. Measured 1–3% (the ignored `assessment_accuracy` goes over 36
    /// runs: worst 3.7% K, 1.5% B, 1.8% M).
    #[test]
    fn the_healthy_patients_impedance_on_the_simulator() {
        for (posture, seed) in [(Vec2::new(0.35, 0.175), 1), (Vec2::new(0.35, 0.175), 2), (Vec2::new(0.25, 0.25), 3)] {
            let a = assess_on_simulator(&setup("healthy", posture, seed)).expect("assessment");
            let truth = a.truth.expect("truth");
            let (k, b, m) = (
                relative_error(a.fit.stiffness_n_per_m, truth.stiffness_n_per_m),
                relative_error(a.fit.damping_ns_per_m, truth.damping_ns_per_m),
                relative_error(a.fit.mass_kg, truth.mass_kg),
            );
            eprintln!(
                "posture {posture:?} seed {seed}: K {:.1}% B {:.1}% M {:.1}%  K est {:?} true {:?}  R² {:.3} moved {:.1} mm",
                100.0 * k,
                100.0 * b,
                100.0 * m,
                rows(a.fit.stiffness_n_per_m),
                rows(truth.stiffness_n_per_m),
                a.fit.r_squared,
                a.fit.largest_displacement_m * 1e3
            );
            assert!(k < 0.05 && b < 0.05 && m < 0.05, "K {k} B {b} M {m}");
            let angle = |k: Mat2| crate::model::stiffness::StiffnessEllipse::of(k).major_axis_angle_rad;
            let turn = (angle(a.fit.stiffness_n_per_m) - angle(truth.stiffness_n_per_m)).abs().to_degrees();
            assert!(turn < 5.0, "major axis off by {turn}°");
            assert!(matches!(
                a.session.events.iter().rev().nth(1).map(|e| &e.kind),
                Some(EventKind::Assessment { .. })
            ));
        }
    }
}
#[cfg(test)]
mod accuracy {
    use super::*;

    /// The measurement behind the guide's accuracy table (not a check: run it with
    /// `cargo test -p control-core assessment_accuracy -- --ignored --nocapture`; edit the plan
    /// here to try another): both virtual patients, three postures, twelve seeds;
    /// the worst and mean error of each matrix against its largest true entry.
    #[test]
    #[ignore = "a measurement, printed; the check is the_healthy_patients_impedance_on_the_simulator"]
    fn assessment_accuracy() {
        let standard = PerturbationPlan::standard();
        let (amp, rounds) = (standard.amplitude_m, standard.rounds);
        for patient in ["healthy", "impaired"] {
            let mut worst = [0.0f64; 3];
            let mut sum = [0.0f64; 3];
            let mut n = 0.0;
            for seed in 1..=12u64 {
                for posture in [Vec2::new(0.35, 0.175), Vec2::new(0.25, 0.25), Vec2::new(0.40, 0.10)] {
                    let plan = PerturbationPlan { amplitude_m: amp, rounds, ..standard };
                    let a = AssessSetup {
                        robot: RobotConfig::simulator_default(),
                        protocol: Protocol::seed000(),
                        patient: PatientConfig::builtin(patient).expect("a built-in patient"),
                        posture_m: posture,
                        plan,
                        seed,
                        patient_pseudonym: "x".into(),
                    };
                    let r = match assess_on_simulator(&a) {
                        Ok(r) => r,
                        Err(e) => {
                            eprintln!("{patient} {posture:?} {seed}: {e}");
                            continue;
                        }
                    };
                    let t = r.truth.expect("a patient who holds");
                    let w = relative_error;
                    let errs = [
                        w(r.fit.stiffness_n_per_m, t.stiffness_n_per_m),
                        w(r.fit.damping_ns_per_m, t.damping_ns_per_m),
                        w(r.fit.mass_kg, t.mass_kg),
                    ];
                    for i in 0..3 {
                        worst[i] = worst[i].max(errs[i]);
                        sum[i] += errs[i];
                    }
                    n += 1.0;
                }
            }
            eprintln!(
                "{patient} amp {amp} rounds {rounds}: worst K {:.1}% B {:.1}% M {:.1}%  mean K {:.1}% B {:.1}% M {:.1}%",
                worst[0] * 100.0,
                worst[1] * 100.0,
                worst[2] * 100.0,
                sum[0] / n * 100.0,
                sum[1] / n * 100.0,
                sum[2] / n * 100.0
            );
        }
    }
}
