//! The impedance assessment (seed 002): on the simulator at once, or on the robot over the
//! device link as a live session that is fitted when it ends.

use super::{AssessmentResult, Mode, Session};
use crate::gui::action::AssessRequest;
use crate::gui::notice::{Outcome, Refusal, refuse};
use crate::live::{Driver, LiveSession, LiveStart};
use control_core::Vec2;
use control_core::model::impedance::perturbation::PerturbationPlan;
use control_core::procedures::assess::AssessSetup;
use control_core::runtime::RuntimeCommand;
use std::path::Path;

impl Session {
    /// Runs an impedance assessment (seed 002) at the posture asked for on the simulator: the
    /// robot holds the posture, perturbs the virtual patient's arm in eight directions, and
    /// the estimate is recorded as a session in the sessions folder. The simulator runs it at
    /// once (25 s of simulated time); on a robot it runs over the device link.
    ///
    /// # Errors
    /// While a session runs or a trip is latched, with no patient chosen, or when it fails.
    pub fn assess(&mut self, req: AssessRequest) -> Outcome {
        use control_core::procedures::assess::assess_on_simulator;
        if self.is_running() || self.is_latched() {
            return refuse("Assessment refused: stop the session (and reset any trip) first.");
        }
        if self.needs_patient() {
            return refuse("Assessment refused: choose the patient first.");
        }
        let plan = PerturbationPlan { rounds: req.rounds, ..PerturbationPlan::standard() };
        if self.cfg.device != crate::live::DeviceChoice::Simulator {
            return self.assess_over_the_link(plan, req.posture_m);
        }
        let patient = control_core::config::PatientConfig::builtin(&self.patient)
            .map_err(|e| Refusal(format!("Assessment refused: {e}")))?;
        let setup = self.assess_setup(patient, req.posture_m, plan);
        let out = self.new_session_path()?;
        let result = assess_on_simulator(&setup).map_err(anyhow::Error::from).and_then(|a| {
            let mut file = crate::disk::files::SessionFile::create(&out, &a.session.header)?;
            for sample in &a.session.samples {
                file.push(sample)?;
            }
            file.finish(&a.session.events, 0)?;
            Ok(a)
        });
        match result {
            Ok(a) => {
                self.inform(format!("Impedance assessment recorded to {}", out.display()));
                self.register(&out);
                self.assessment =
                    Some(AssessmentResult { posture_m: setup.posture_m, fit: a.fit, truth: a.truth, file: out });
                Ok(())
            }
            Err(e) => {
                self.drop_unused(&out);
                refuse(format!("Assessment failed: {e:#}"))
            }
        }
    }

    fn assess_setup(
        &self,
        patient: control_core::config::PatientConfig,
        posture_m: Vec2,
        plan: PerturbationPlan,
    ) -> AssessSetup {
        AssessSetup {
            robot: self.cfg.robot.clone(),
            protocol: self.protocol.clone(),
            patient,
            posture_m,
            plan,
            seed: self.cfg.seed,
            patient_pseudonym: self.cfg.pseudonym.clone(),
        }
    }

    /// The assessment on the robot over the device link: the passive stage at the posture as a
    /// live session, the pulses sent to the loop as it starts; it ends by itself after the
    /// pulses, and [`Session::finish`] fits it and writes the assessment into the file.
    fn assess_over_the_link(&mut self, plan: PerturbationPlan, posture_m: Vec2) -> Outcome {
        let healthy = control_core::config::PatientConfig::builtin("healthy").unwrap_or_else(|_| unreachable!());
        let setup = control_core::procedures::assess::session_setup(&self.assess_setup(healthy, posture_m, plan));
        let out = self.new_session_path()?;
        let how = LiveStart { device: &self.cfg.device, out: &out, driver: Driver::Console, device_name: None };
        let checked = control_core::session::runner::check_path(
            &setup.robot,
            &setup.protocol.trajectory,
            setup.protocol.mech_stiffness_n_per_m,
        )
        .map_err(anyhow::Error::from)
        .and_then(|()| LiveSession::start(&setup, &how));
        match checked {
            Ok(live) => {
                live.send(RuntimeCommand::SetPerturbation(Some(plan)));
                self.clear_for_live();
                self.pending_assessment = Some((plan, posture_m));
                // An assessment runs no therapy plan (the last session's is done with).
                self.plans.set_run(None);
                self.inform(format!(
                    "Assessing over the device link ({:.0} s): the patient holds still. Recording to {}",
                    plan.end_secs(),
                    out.display()
                ));
                self.mode = Mode::Live(Box::new(live));
                Ok(())
            }
            Err(e) => {
                self.drop_unused(&out);
                refuse(format!("Assessment refused: {e:#}"))
            }
        }
    }

    /// Fits a finished assessment over the link and writes the assessment into its recording
    /// (a copy written whole, then renamed over it); the recording is kept as it was when the
    /// fit fails.
    pub(super) fn complete_assessment(&mut self, out: &Path, (plan, posture_m): (PerturbationPlan, Vec2)) {
        let result = crate::disk::files::load_session(out).and_then(|mut recorded| {
            let fit = control_core::procedures::assess::add_assessment(&mut recorded, &plan, posture_m)
                .map_err(|e| anyhow::anyhow!("no estimate: {e}"))?;
            // The console's own recording: in its data folder, or an output of the user's.
            let place = if crate::disk::output::data_folder_of(out).is_some() {
                crate::disk::output::Place::DataFolder
            } else {
                crate::disk::output::Place::Output
            };
            crate::disk::files::write_session_whole(out, &recorded, place)?;
            Ok(fit)
        });
        match result {
            Ok(fit) => {
                self.inform(format!("Impedance assessment recorded to {}", out.display()));
                self.assessment = Some(AssessmentResult { posture_m, fit, truth: None, file: out.to_path_buf() });
            }
            Err(e) => {
                self.report(Refusal(format!("Assessment failed: {e:#}; the recording is kept at {}", out.display())));
            }
        }
    }
}
