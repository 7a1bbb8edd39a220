//! The real-time control loop (SPEC §5): a named thread that runs [`TickCore`] at absolute
//! deadlines — sleep to just before each deadline, spin the rest — measures its own period
//! error, skips (and counts) the periods it missed after a stall instead of running a burst of
//! late ticks, and talks to the rest of the program only through bounded channels: commands
//! in, telemetry, samples and events out, always with `try_send` (a stalled consumer costs
//! dropped messages, counted, never a late tick).
//!
//! Time comes from a [`Clock`]: [`MonotonicClock`](crate::runtime::MonotonicClock) for real
//! runs, [`SimClock`](crate::runtime::SimClock) for tests, with stalls injected on purpose.

use crate::config::CommandParams;
use crate::config::HybridParams;
use crate::config::{ForceProfile, ForceTraining, RobotConfig};
use crate::device::Device;
use crate::runtime::clock::Clock;
use crate::runtime::messages::{AdaptiveParam, ForceLawParam, LoopEvent, LoopReport, Param, RuntimeCommand, Telemetry};
use crate::runtime::pacer::Pacer;
use crate::runtime::sample::Sample;
use crate::runtime::stats::LoopStats;
use crate::runtime::tick::{TickCore, TickOutcome};
use crossbeam_channel::{Receiver, Sender, TrySendError};

/// The channels the loop talks over (all bounded).
#[derive(Debug)]
pub struct LoopChannels {
    /// Commands in.
    pub commands: Receiver<RuntimeCommand>,
    /// Telemetry out.
    pub telemetry: Sender<Telemetry>,
    /// Every tick's sample out (to the recorder).
    pub samples: Option<Sender<Sample>>,
    /// Events out (to the recorder).
    pub events: Sender<LoopEvent>,
}

/// What a trip does to the loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OnTrip {
    /// The loop ends after the tick that tripped (`tonus run`: the session ends there).
    EndRun,
    /// The loop runs on in the safe state, until a reset or the end (the console).
    KeepRunning,
}

/// How a control loop is paced and when it ends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopSettings {
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// Before each deadline the loop stops sleeping and spins this long, s.
    pub spin_secs: f64,
    /// A tick that starts this much after its deadline counts as an overrun, s.
    pub overrun_threshold_secs: f64,
    /// The loop ends after this many ticks; `None`: only on [`RuntimeCommand::Stop`] (or a
    /// trip, see `on_trip`).
    pub max_ticks: Option<u64>,
    /// What a trip does to the loop.
    pub on_trip: OnTrip,
}

impl LoopSettings {
    /// The robot's rate and timing; the loop runs until [`RuntimeCommand::Stop`], on through
    /// trips. Change the rest with struct update syntax:
    /// `LoopSettings { max_ticks: Some(n), on_trip: OnTrip::EndRun, ..LoopSettings::for_robot(robot) }`.
    #[must_use]
    pub const fn for_robot(robot: &RobotConfig) -> Self {
        Self {
            rate_hz: robot.rate_hz,
            spin_secs: robot.timing.spin_secs,
            overrun_threshold_secs: robot.timing.overrun_threshold_secs,
            max_ticks: None,
            on_trip: OnTrip::KeepRunning,
        }
    }
}

/// The control loop.
#[derive(Debug)]
pub struct ControlLoop<D: Device, C: Clock> {
    core: TickCore<D>,
    pacer: Pacer<C>,
    on_trip: OnTrip,
    max_ticks: Option<u64>,
    channels: LoopChannels,
    dropped_telemetry: u64,
    dropped_samples: u64,
    dropped_events: u64,
}

impl<D: Device, C: Clock> ControlLoop<D, C> {
    /// A loop over `core`, timed by `clock`, paced as `settings` say; ends after
    /// `settings.max_ticks` ticks (if given), on [`RuntimeCommand::Stop`], or — with
    /// [`OnTrip::EndRun`] — after a trip.
    pub fn new(core: TickCore<D>, clock: C, settings: LoopSettings, channels: LoopChannels) -> Self {
        let LoopSettings { rate_hz, spin_secs, overrun_threshold_secs, max_ticks, on_trip } = settings;
        Self {
            core,
            pacer: Pacer::new(clock, 1.0 / rate_hz, spin_secs, overrun_threshold_secs),
            on_trip,
            max_ticks,
            channels,
            dropped_telemetry: 0,
            dropped_samples: 0,
            dropped_events: 0,
        }
    }

    /// The timing statistics so far.
    pub const fn stats(&self) -> &LoopStats {
        self.pacer.stats()
    }

    /// Applies the pending commands; returns false on `Stop`.
    fn drain_commands(&mut self, now: f64) -> bool {
        while let Ok(cmd) = self.channels.commands.try_recv() {
            match cmd {
                RuntimeCommand::SetStage(stage) => {
                    if stage != self.core.controller().stage() {
                        self.core.set_stage(stage);
                        self.send(LoopEvent::StageChanged { at_secs: now, stage });
                    }
                }
                RuntimeCommand::EmergencyStop => {
                    let already = self.core.safety().tripped().is_some();
                    let trip = self.core.safety_mut().emergency_stop(now);
                    if !already {
                        self.send(LoopEvent::Tripped(trip));
                    }
                }
                RuntimeCommand::Reset => {
                    if self.core.safety().tripped().is_some() {
                        self.core.reset(now);
                        self.send(LoopEvent::Reset { at_secs: now });
                    }
                }
                RuntimeCommand::RequireHeartbeat => self.core.safety_mut().require_heartbeat(now),
                RuntimeCommand::Heartbeat => self.core.safety_mut().heartbeat(now),
                RuntimeCommand::SetMechStiffness(k) => {
                    self.core.controller_mut().set_mech_stiffness(k);
                    self.changed(now, Param::MechStiffness, k);
                }
                RuntimeCommand::SetStageStiffness(stage, s) => {
                    self.core.controller_mut().set_stage_stiffness(stage, s);
                    self.changed(now, Param::MovementStiffness(stage), s.movement_n_per_m);
                    self.changed(now, Param::CrossStiffness(stage), s.cross_n_per_m);
                }
                RuntimeCommand::SetCommandParams(p) => self.set_command_params(now, p),
                RuntimeCommand::SetForceLaw { desired_force, hybrid } => self.set_force_law(now, desired_force, hybrid),
                RuntimeCommand::SetAdaptiveDamping(a) => self.set_adaptive_damping(now, a),
                RuntimeCommand::SetPerturbation(p) => self.core.controller_mut().set_perturbation(p),
                RuntimeCommand::Pause => self.set_paused(now, true),
                RuntimeCommand::Resume => self.set_paused(now, false),
                RuntimeCommand::Stop => return false,
            }
        }
        true
    }

    fn set_command_params(&mut self, now: f64, p: CommandParams) {
        let old = *self.core.controller().command_params();
        self.core.controller_mut().set_command_params(p);
        if (old.v_max_m_per_s - p.v_max_m_per_s).abs() > 0.0 {
            self.changed(now, Param::VMax, p.v_max_m_per_s);
        }
        if (old.dead_band_n - p.dead_band_n).abs() > 0.0 {
            self.changed(now, Param::DeadBand, p.dead_band_n);
        }
    }

    /// Applies a force law the controller accepts, with an event per number that changed.
    fn set_force_law(&mut self, now: f64, desired_force: ForceProfile, hybrid: HybridParams) {
        let old = *self.core.controller().force_training();
        let new = ForceTraining { desired_force, hybrid, ..old };
        if self.core.set_force_training(new).is_err() {
            return;
        }
        let before = ForceLawParam::values(old.desired_force, &old.hybrid);
        let after = ForceLawParam::values(desired_force, &hybrid);
        for ((param, a), (_, b)) in before.into_iter().zip(after) {
            if (a - b).abs() > 0.0 {
                self.changed(now, Param::ForceLaw(param), b);
            }
        }
    }

    /// Applies adaptive damping the controller accepts, with an event per number that changed.
    fn set_adaptive_damping(&mut self, now: f64, new: crate::config::AdaptiveDamping) {
        use crate::config::DampingLaw;
        let old = *self.core.controller().adaptive_damping();
        if self.core.controller_mut().set_adaptive_damping(new).is_err() {
            return;
        }
        if old.law != new.law {
            let (param, value) = match new.law {
                Some(DampingLaw::Fixed { zeta }) => (AdaptiveParam::Zeta, zeta),
                Some(DampingLaw::Graded) => (AdaptiveParam::Graded, 1.0),
                None => (AdaptiveParam::Off, 0.0),
            };
            self.changed(now, Param::AdaptiveDamping(param), value);
        }
        for (param, a, b) in [
            (AdaptiveParam::RobotMass, old.robot_mass_kg, new.robot_mass_kg),
            (AdaptiveParam::HumanMass, old.human.mass_kg, new.human.mass_kg),
            (AdaptiveParam::HumanDamping, old.human.damping_ns_per_m, new.human.damping_ns_per_m),
            (AdaptiveParam::HumanStiffness, old.human.stiffness_n_per_m, new.human.stiffness_n_per_m),
        ] {
            if (a - b).abs() > 0.0 {
                self.changed(now, Param::AdaptiveDamping(param), b);
            }
        }
    }

    fn set_paused(&mut self, now: f64, pause: bool) {
        if pause != self.core.controller().paused() {
            self.core.set_paused(pause);
            self.send(if pause { LoopEvent::Paused { at_secs: now } } else { LoopEvent::Resumed { at_secs: now } });
        }
    }

    /// Sends an event; a full channel drops it, counted (the loop never waits).
    fn send(&mut self, event: LoopEvent) {
        if let Err(TrySendError::Full(_)) = self.channels.events.try_send(event) {
            self.dropped_events += 1;
        }
    }

    fn changed(&mut self, at_secs: f64, param: Param, value: f64) {
        self.send(LoopEvent::ParameterChanged { at_secs, param, value });
    }

    /// Runs until the end condition; returns the report. Nothing in a normal tick allocates.
    pub fn run(self) -> (LoopReport, TickCore<D>) {
        let (report, _, core) = self.run_with_stats();
        (report, core)
    }

    /// [`ControlLoop::run`], also returning the full timing statistics.
    pub fn run_with_stats(mut self) -> (LoopReport, LoopStats, TickCore<D>) {
        // Deadlines count from the start of the run, not from construction.
        self.pacer.restart();
        // Ticks run: the pacer also counts the wake-up on which a Stop arrived.
        let mut ran = 0_u64;
        loop {
            let (t, lateness) = self.pacer.wait();
            if !self.drain_commands(t) {
                break;
            }
            let outcome = self.core.tick(t, lateness);
            ran += 1;
            self.publish(&outcome, lateness);
            if (self.on_trip == OnTrip::EndRun && self.core.safety().tripped().is_some())
                || self.max_ticks.is_some_and(|m| self.pacer.stats().ticks >= m)
            {
                break;
            }
        }
        let report = self.report(ran);
        (report, self.pacer.into_stats(), self.core)
    }

    /// Sends a tick's new trip, sample and telemetry, counting what the consumers dropped.
    fn publish(&mut self, outcome: &TickOutcome, lateness_secs: f64) {
        if let Some(trip) = outcome.new_trip {
            self.send(LoopEvent::Tripped(trip));
        }
        for change in self.core.controller_mut().take_approach_changes().into_iter().flatten() {
            self.send(LoopEvent::Approach(change.at(outcome.sample.t_secs)));
        }
        if let Some(tx) = &self.channels.samples
            && tx.try_send(outcome.sample).is_err()
        {
            self.dropped_samples += 1;
        }
        let out = self.core.output();
        let controller = self.core.controller();
        let stats = self.pacer.stats();
        let telemetry = Telemetry {
            sample: outcome.sample,
            lateness_secs,
            clock_secs: self.pacer.clock_secs(),
            control_stiffness_n_per_m: out.control_stiffness_n_per_m,
            mech_stiffness_n_per_m: controller.mech_stiffness_n_per_m(),
            stage_blend: out.stage_blend,
            approach: out.approach,
            paused: controller.paused(),
            trip: self.core.safety().tripped(),
            missed_periods: stats.missed_periods,
            overruns: stats.overruns,
            dropped_events: self.dropped_events,
            dropped_samples: self.dropped_samples,
        };
        match self.channels.telemetry.try_send(telemetry) {
            Ok(()) | Err(TrySendError::Disconnected(_)) => {}
            Err(TrySendError::Full(_)) => self.dropped_telemetry += 1,
        }
    }

    /// The report of a run of `ticks` ticks.
    fn report(&self, ticks: u64) -> LoopReport {
        let s = self.pacer.stats();
        LoopReport {
            rate_hz: 1.0 / self.pacer.period_secs(),
            ticks,
            period_error_p50_us: s.quantile_us(0.5),
            period_error_p99_us: s.quantile_us(0.99),
            period_error_p9999_us: s.quantile_us(0.9999),
            period_error_max_us: s.max_error_secs * 1e6,
            overruns: s.overruns,
            missed_periods: s.missed_periods,
            dropped_telemetry: self.dropped_telemetry,
            dropped_samples: self.dropped_samples,
            dropped_events: self.dropped_events,
            link: self.core.device().link_stats(),
            trip: self.core.safety().tripped(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{PatientConfig, Protocol, RobotConfig};
    use crate::device::SimDevice;
    use crate::model::math::Mat2Ext;
    use crate::model::stage::Stage;
    use crate::runtime::clock::SimClock;
    use crate::runtime::pacer::run_bare;
    use crate::runtime::safety::Trip;
    use crate::runtime::safety::{TripCause, TripKind};
    use crate::session::SafetyState;
    use crate::session::metrics::ForceTrainingMetrics;
    use crate::session::runner::SessionSetup;
    use crossbeam_channel::bounded;

    fn setup(robot: RobotConfig) -> SessionSetup {
        SessionSetup {
            robot,
            protocol: Protocol::seed000(),
            patient: PatientConfig::builtin("healthy").expect("patient"),
            stage: Stage::ActiveAssistive,
            duration_secs: 10.0,
            seed: 2,
            patient_pseudonym: "P-rt".into(),
            faults: Vec::new(),
        }
    }

    struct Ends {
        commands: Sender<RuntimeCommand>,
        telemetry: Receiver<Telemetry>,
        samples: Receiver<Sample>,
        events: Receiver<LoopEvent>,
    }

    /// The parameter edits the loop reported, by recorded name, in order.
    fn parameter_edits(ends: &Ends) -> Vec<(String, f64)> {
        ends.events
            .try_iter()
            .filter_map(|e| match e {
                LoopEvent::ParameterChanged { param, value, .. } => Some((param.name(), value)),
                _ => None,
            })
            .collect()
    }

    fn make_loop<D: Device>(
        robot: &RobotConfig,
        core: TickCore<D>,
        clock: SimClock,
        max_ticks: u64,
        on_trip: OnTrip,
    ) -> (ControlLoop<D, SimClock>, Ends) {
        let (ctx, crx) = bounded(16);
        let (ttx, trx) = bounded(1);
        let (stx, srx) = bounded(20_000);
        let (etx, erx) = bounded(64);
        let channels = LoopChannels { commands: crx, telemetry: ttx, samples: Some(stx), events: etx };
        let settings = LoopSettings { max_ticks: Some(max_ticks), on_trip, ..LoopSettings::for_robot(robot) };
        let l = ControlLoop::new(core, clock, settings, channels);
        (l, Ends { commands: ctx, telemetry: trx, samples: srx, events: erx })
    }

    #[test]
    fn the_reported_ticks_are_the_samples_sent_when_a_stop_ends_the_run() {
        // The Stop arrives on a wake-up that then runs no tick: it must not be counted.
        let robot = RobotConfig::simulator_default();
        let core = setup(robot.clone()).sim_core().expect("core");
        let (l, ends) = make_loop(&robot, core, SimClock::default(), 1000, OnTrip::EndRun);
        ends.commands.send(RuntimeCommand::Stop).expect("send");
        let (report, _) = l.run();
        assert_eq!(report.ticks, 0);
        assert_eq!(ends.samples.try_iter().count(), 0);
    }

    #[test]
    fn a_stall_skips_its_periods_and_never_bursts() {
        let robot = RobotConfig::simulator_default();
        let core = setup(robot.clone()).sim_core().expect("core");
        // A 45 ms stall at 0.5 s, like the ones these machines have.
        let (l, ends) = make_loop(&robot, core, SimClock::with_stalls(vec![(0.5, 0.045)]), 1000, OnTrip::EndRun);
        let (report, _) = l.run();
        assert_eq!(report.ticks, 1000);
        assert_eq!(report.missed_periods, 45);
        assert!(report.trip.is_none(), "{:?}", report.trip.map(|t| t.detail()));
        assert!((report.period_error_max_us - 45_000.0).abs() < 1.0, "{}", report.period_error_max_us);
        // No burst: consecutive samples are at least one period apart.
        let times: Vec<f64> = ends.samples.try_iter().map(|s| s.t_secs).collect();
        assert_eq!(times.len(), 1000);
        assert!(times.windows(2).all(|w| w[1] - w[0] > 0.000_999), "ticks ran closer than a period");
        let gap = times.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
        assert!((gap - 0.046).abs() < 1e-6, "the stall shows as one gap of 46 ms, got {gap}");
        // Telemetry nobody read: all but one dropped, and the loop did not care.
        assert_eq!(report.dropped_telemetry, 999);
        assert_eq!(ends.telemetry.len(), 1);
    }

    #[test]
    fn events_a_full_channel_cannot_take_are_dropped_and_counted() {
        // An event channel of 4 nobody reads; 16 pauses and resumes make 16 events.
        let robot = RobotConfig::simulator_default();
        let core = setup(robot.clone()).sim_core().expect("core");
        let (ctx, crx) = bounded(16);
        let (ttx, trx) = bounded(1);
        let (etx, erx) = bounded(4);
        let channels = LoopChannels { commands: crx, telemetry: ttx, samples: None, events: etx };
        let settings =
            LoopSettings { max_ticks: Some(100), on_trip: OnTrip::EndRun, ..LoopSettings::for_robot(&robot) };
        let l = ControlLoop::new(core, SimClock::default(), settings, channels);
        for _ in 0..8 {
            ctx.send(RuntimeCommand::Pause).expect("send");
            ctx.send(RuntimeCommand::Resume).expect("send");
        }
        let (report, _) = l.run();
        assert_eq!(erx.len(), 4, "the channel holds the first four");
        assert_eq!(report.dropped_events, 12);
        let last = trx.try_recv().expect("the last telemetry");
        assert_eq!(last.dropped_events, 12, "the telemetry carries the count, for the console");
    }

    #[test]
    fn the_bare_loop_is_paced_like_the_control_loop() {
        let stalls = vec![(0.2, 0.0035), (0.6, 0.045)];
        let bare = run_bare(SimClock::with_stalls(stalls.clone()), 0.001, 0.0002, 1000);
        let robot = RobotConfig::simulator_default();
        let core = setup(robot.clone()).sim_core().expect("core");
        let (l, _ends) = make_loop(&robot, core, SimClock::with_stalls(stalls), 1000, OnTrip::EndRun);
        let control = l.run().0;
        assert_eq!(bare.ticks, 1000);
        assert_eq!(bare.missed_periods, 3 + 45);
        assert_eq!((control.ticks, control.missed_periods), (bare.ticks, bare.missed_periods));
        assert!((bare.max_error_secs * 1e6 - control.period_error_max_us).abs() < 1e-6);
        let mut merged = bare.clone();
        merged.merge(&bare);
        assert_eq!((merged.ticks, merged.missed_periods), (2000, 96));
        assert!((merged.quantile_us(0.5) - bare.quantile_us(0.5)).abs() < 1e-9);
    }

    #[test]
    fn a_stall_beyond_the_bound_trips_and_names_the_stall() {
        let robot: RobotConfig = RobotConfig::from_ron(
            crate::config::SIMULATOR_ROBOT_RON
                .replace("overrun_bound_secs: 0.25,", "overrun_bound_secs: 0.002,")
                .as_str(),
        )
        .expect("robot");
        let core = setup(robot.clone()).sim_core().expect("core");
        let (l, ends) = make_loop(&robot, core, SimClock::with_stalls(vec![(0.3, 0.005)]), 1000, OnTrip::EndRun);
        let (report, _) = l.run();
        let trip = report.trip.expect("trip");
        assert_eq!(trip.cause(), TripCause::DeadlineOverrun);
        let TripKind::DeadlineOverrun { lateness_secs, .. } = trip.kind else { panic!("{trip:?}") };
        assert!((lateness_secs - 0.005).abs() < 1e-9, "{lateness_secs}");
        assert!(trip.detail().contains("5.0 ms late"), "{}", trip.detail());
        assert!(matches!(ends.events.try_recv(), Ok(LoopEvent::Tripped(t)) if t.cause() == TripCause::DeadlineOverrun));
        assert!(report.ticks < 400, "the session ended at the trip");
    }

    #[test]
    fn emergency_stop_acts_within_one_tick_and_latches_until_reset() {
        let robot = RobotConfig::simulator_default();
        let core = setup(robot.clone()).sim_core().expect("core");
        let (l, ends) = make_loop(&robot, core, SimClock::default(), 100, OnTrip::KeepRunning);
        ends.commands.send(RuntimeCommand::EmergencyStop).expect("send");
        let (_, core) = l.run();
        let samples: Vec<Sample> = ends.samples.try_iter().collect();
        assert!(samples.iter().all(|s| s.safety == SafetyState::Tripped), "tripped from the first tick on");
        assert!(
            matches!(ends.events.try_recv(), Ok(LoopEvent::Tripped(t)) if t.cause() == TripCause::EmergencyStop && t.at_secs == 0.0)
        );
        // The valves were commanded to the safe pressure in that first tick and after.
        let safe = robot.safety.safe_pressure_pa;
        assert!(samples.last().expect("sample").pressures_pa.iter().all(|p| (p - safe).abs() < 5_000.0));
        // Still latched in a new run until a reset comes.
        let (l, ends) = make_loop(&robot, core, SimClock::default(), 50, OnTrip::KeepRunning);
        let (report, core) = l.run();
        assert!(report.trip.is_some());
        assert!(ends.samples.try_iter().all(|s| s.safety == SafetyState::Tripped));
        let (l, ends) = make_loop(&robot, core, SimClock::default(), 50, OnTrip::KeepRunning);
        ends.commands.send(RuntimeCommand::Reset).expect("send");
        let (report, _) = l.run();
        assert!(report.trip.is_none());
        assert!(matches!(ends.events.try_recv(), Ok(LoopEvent::Reset { .. })));
    }

    /// A passive session tripped by the emergency stop at 1 s, held tripped for 3 s (the
    /// target moves on, the vented arm rests where it is), then reset: the largest handle
    /// force and tip speed in the 2 s after the reset, and any new trip. `bumpless` uses the
    /// core's reset; otherwise only the supervisor's latch is cleared (as before).
    fn after_reset(bumpless: bool) -> (f64, f64, Option<Trip>) {
        let robot = RobotConfig::simulator_default();
        let mut s = setup(robot);
        s.stage = Stage::Passive;
        let mut core = s.sim_core().expect("core");
        let dt = 0.001;
        let (mut force, mut speed, mut trip) = (0.0_f64, 0.0_f64, None);
        for k in 0..6000_u32 {
            let now = f64::from(k) * dt;
            if k == 1000 {
                core.safety_mut().emergency_stop(now);
            }
            if k == 4000 {
                if bumpless {
                    core.reset(now);
                } else {
                    core.safety_mut().reset(now);
                }
            }
            let out = core.tick(now, 0.0);
            if k >= 4000 {
                force = force.max(out.sample.force_n.norm());
                speed = speed.max(out.sample.tip_velocity_m_per_s.norm());
                trip = trip.or(out.new_trip);
            }
        }
        (force, speed, trip)
    }

    #[test]
    fn while_tripped_the_samples_follow_the_measured_arm() {
        // The controller does not run while tripped, but the patient still moves the vented
        // arm: the recorded tip is that of the measured joints, not the controller's last one.
        let robot = RobotConfig::simulator_default();
        let mut core = setup(robot.clone()).sim_core().expect("core");
        let mut tips = Vec::new();
        for k in 0..3000_u32 {
            let now = f64::from(k) * 0.001;
            if k == 1000 {
                core.safety_mut().emergency_stop(now);
            }
            let s = core.tick(now, 0.0).sample;
            if k > 1000 {
                assert_eq!(s.safety, SafetyState::Tripped);
                assert!((s.tip_m - robot.arm.forward(s.joints)).norm() < 1e-12);
                tips.push(s.tip_m);
            }
        }
        let moved = (tips[tips.len() - 1] - tips[0]).norm();
        assert!(moved > 0.001, "the arm moved {moved} m while tripped");
    }

    #[test]
    fn a_reset_restarts_the_control_bumplessly_from_where_the_arm_is() {
        let (force, speed, trip) = after_reset(true);
        assert!(trip.is_none(), "{:?}", trip.map(|t| t.detail()));
        // Passive takes the arm back onto the target over the 1 s ramp: measured 0.9 N and
        // 0.02 m/s at most.
        assert!(force < 3.0 && speed < 0.05, "force {force:.1} N, speed {speed:.3} m/s");
        // Clearing only the latch restarted from the state before the trip: measured 5.8 N
        // and a 1.15 m/s velocity spike (the stale last tip), which the damping acts on.
        let (old_force, old_speed, _) = after_reset(false);
        assert!(old_force > 3.0 && old_speed > 0.5, "{old_force} N, {old_speed} m/s");
    }

    #[test]
    fn a_console_that_stops_sending_heartbeats_trips_the_loop() {
        let robot = RobotConfig::simulator_default();
        let core = setup(robot.clone()).sim_core().expect("core");
        let (l, ends) = make_loop(&robot, core, SimClock::default(), 3000, OnTrip::EndRun);
        // The console attaches and sends one heartbeat, then falls silent.
        ends.commands.send(RuntimeCommand::RequireHeartbeat).expect("send");
        ends.commands.send(RuntimeCommand::Heartbeat).expect("send");
        let (report, _) = l.run();
        let trip = report.trip.expect("trip");
        assert_eq!(trip.cause(), TripCause::HeartbeatLost);
        // The first tick past the timeout (1 s in the simulator config), not later.
        let timeout = robot.timing.heartbeat_timeout_secs;
        assert!(trip.at_secs > timeout && trip.at_secs <= timeout + 0.0011, "{}", trip.at_secs);
        assert!(trip.detail().contains("no heartbeat from the console"), "{}", trip.detail());
    }

    #[test]
    fn a_stage_change_in_the_loop_instructs_the_virtual_patient() {
        let robot = RobotConfig::simulator_default();
        let mut s = setup(robot.clone());
        s.stage = Stage::Passive;
        let core = s.sim_core().expect("core");
        let (l, ends) = make_loop(&robot, core, SimClock::default(), 10, OnTrip::EndRun);
        ends.commands.send(RuntimeCommand::SetStage(Stage::Active)).expect("send");
        let (_, core) = l.run();
        let focus = s.patient.focus.get(Stage::Active);
        let expected =
            crate::model::math::Mat2::oriented(s.protocol.trajectory.direction_rad, focus.movement, focus.cross);
        let got = core.device().simulator().patient().effort();
        assert!((got - expected).to_rows().iter().flatten().all(|v| v.abs() < 1e-12), "{got:?} vs {expected:?}");
    }

    #[test]
    fn pause_holds_the_command_and_resume_carries_on() {
        let robot = RobotConfig::simulator_default();
        let mut s = setup(robot.clone());
        s.stage = Stage::Passive;
        let core = s.sim_core().expect("core");
        let (l, ends) = make_loop(&robot, core, SimClock::default(), 2000, OnTrip::EndRun);
        ends.commands.send(RuntimeCommand::Pause).expect("send");
        let (_, core) = l.run();
        let held: Vec<Sample> = ends.samples.try_iter().collect();
        // Paused from the first tick: the target and the command stand still for 2 s.
        let (first, last) = (held[1], held[held.len() - 1]);
        assert!((last.target_m - first.target_m).norm() < 1e-12, "{:?} {:?}", first.target_m, last.target_m);
        assert!((last.command_m - first.command_m).norm() < 1e-12);
        assert!(matches!(ends.events.try_recv(), Ok(LoopEvent::Paused { at_secs }) if at_secs == 0.0));
        // Resumed: the target moves again from where it stopped (no jump).
        let (l, ends) = make_loop(&robot, core, SimClock::default(), 500, OnTrip::EndRun);
        ends.commands.send(RuntimeCommand::Resume).expect("send");
        let _ = l.run();
        let resumed: Vec<Sample> = ends.samples.try_iter().collect();
        assert!((resumed[0].target_m - last.target_m).norm() < 1e-5, "no jump on resume");
        assert!((resumed[499].target_m - last.target_m).norm() > 1e-4, "moving again");
    }

    #[test]
    fn a_live_force_law_is_applied_recorded_and_shown_or_refused_whole() {
        use crate::config::ForceProfile;
        let robot = RobotConfig::simulator_default();
        let mut s = setup(robot.clone());
        s.stage = Stage::ForceTraining;
        let core = s.sim_core().expect("core");
        let (l, ends) = make_loop(&robot, core, SimClock::default(), 10, OnTrip::EndRun);
        let mut hybrid = s.protocol.force_training.hybrid;
        hybrid.alpha_min = 0.1;
        let desired_force = ForceProfile::Rotating { amplitude_n: 20.0 };
        ends.commands.send(RuntimeCommand::SetForceLaw { desired_force, hybrid }).expect("send");
        // 50 N is over the cap (2/3 of the 60 N force limit): refused, nothing changes.
        let too_much = ForceProfile::Rotating { amplitude_n: 50.0 };
        ends.commands.send(RuntimeCommand::SetForceLaw { desired_force: too_much, hybrid }).expect("send");
        let (_, core) = l.run();
        let ft = core.controller().force_training();
        assert_eq!(ft.desired_force, desired_force);
        assert!((ft.hybrid.alpha_min - 0.1).abs() < 1e-15);
        assert_eq!(ft.path, s.protocol.force_training.path, "the circle stays");
        assert_eq!(core.device().simulator().force_training().desired_force, desired_force, "the patient sees it");
        let edits = parameter_edits(&ends);
        assert_eq!(
            edits,
            vec![
                ("force_training.desired_force.amplitude_n".to_owned(), 20.0),
                ("force_training.hybrid.alpha_min".to_owned(), 0.1)
            ]
        );
    }

    #[test]
    fn live_adaptive_damping_is_applied_recorded_or_refused() {
        use crate::config::{AdaptiveDamping, DampingLaw};
        let robot = RobotConfig::simulator_default();
        let mut s = setup(robot.clone());
        s.stage = Stage::Resistive;
        let core = s.sim_core().expect("core");
        let (l, ends) = make_loop(&robot, core, SimClock::default(), 10, OnTrip::EndRun);
        let on = AdaptiveDamping { law: Some(DampingLaw::Fixed { zeta: 1.0 }), ..AdaptiveDamping::off() };
        ends.commands.send(RuntimeCommand::SetAdaptiveDamping(on)).expect("send");
        // ζ = 0.3 needs a negative robot damping for this patient: refused, nothing changes.
        let weak = AdaptiveDamping { law: Some(DampingLaw::Fixed { zeta: 0.3 }), ..on };
        ends.commands.send(RuntimeCommand::SetAdaptiveDamping(weak)).expect("send");
        let graded = AdaptiveDamping { law: Some(DampingLaw::Graded), ..on };
        let graded =
            AdaptiveDamping { human: crate::config::HumanImpedance { stiffness_n_per_m: 400.0, ..on.human }, ..graded };
        ends.commands.send(RuntimeCommand::SetAdaptiveDamping(graded)).expect("send");
        let (_, core) = l.run();
        assert_eq!(*core.controller().adaptive_damping(), graded);
        // The resistive load's viscosity is eq. 4's: between ζ 0.65 and 1 for the patient
        // (1.5 kg, 25 N·s/m, 400 N/m) and the load's 100 N/m: 2√(3.5·500) = 83.666 N·s/m.
        let (_, resistive) = core.controller().adaptive_damping_ns_per_m().expect("on");
        assert!((0.65 * 83.666 - 25.0 - 1e-3..=83.666 - 25.0 + 1e-3).contains(&resistive), "{resistive}");
        let edits = parameter_edits(&ends);
        assert_eq!(
            edits,
            vec![
                ("adaptive_damping.law.zeta".to_owned(), 1.0),
                ("adaptive_damping.law.graded".to_owned(), 1.0),
                ("adaptive_damping.human.stiffness_n_per_m".to_owned(), 400.0)
            ]
        );
    }

    /// The simulator as a device whose every `every`-th frame comes too late for its tick (0:
    /// none), as a device's frames do when its clock and the loop's drift past each other:
    /// that tick has no fresh frame, the next one has the newest, two periods on.
    #[derive(Debug)]
    struct LateFrames {
        sim: SimDevice,
        every: u64,
        reads: u64,
    }

    impl Device for LateFrames {
        fn name(&self) -> String {
            self.sim.name()
        }
        fn state(&self) -> crate::device::LifecycleState {
            self.sim.state()
        }
        fn enter(&mut self, transition: crate::device::Transition) {
            self.sim.enter(transition);
        }
        fn read(&mut self, now_secs: f64) -> Result<Option<crate::device::DeviceFrame>, crate::device::DeviceError> {
            self.reads += 1;
            let frame = self.sim.read(now_secs)?;
            Ok(frame.filter(|_| self.every == 0 || !self.reads.is_multiple_of(self.every)))
        }
        fn write(&mut self, pressures_pa: &[f64; 6], now_secs: f64) -> Result<(), crate::device::DeviceError> {
            self.sim.write(pressures_pa, now_secs)
        }
    }

    /// Force training on the simulator (healthy patient, seed 2) through the control loop,
    /// for `ticks` ticks of a loop that stalls as `stalls` say, every `late`-th frame late
    /// (0: none): the segment's figures, the largest error |tip − target| after 1.5 s, m, and
    /// the largest |tip velocity| the controller took after 1 s, m/s.
    fn force_training_through(stalls: Vec<(f64, f64)>, late: u64, ticks: u64) -> (ForceTrainingMetrics, f64, f64) {
        use crate::control::controller::{ControlInput, Controller};
        use crate::runtime::safety::SafetySupervisor;
        let robot = RobotConfig::simulator_default();
        let s = SessionSetup { stage: Stage::ForceTraining, ..setup(robot.clone()) };
        // As `SessionSetup::sim_core`, around the late frames.
        let mut sim =
            crate::sim::Simulator::new(&robot, s.patient.clone(), s.protocol.trajectory, s.seed).expect("sim");
        sim.set_force_training(s.protocol.force_training);
        sim.set_force_ramp_secs(s.protocol.stage_ramp_secs);
        let controller = Controller::new(&robot, &s.protocol, s.stage);
        let frame = sim.read();
        let input = ControlInput { t_secs: 0.0, joints: frame.joints, force_n: frame.force_n };
        sim.precharge(controller.clone().update(&input, sim.dt_secs()).pressure.pressures_pa);
        sim.instruct_patient(s.stage);
        let mut sim = SimDevice::new(sim, &robot, Vec::new());
        sim.configure(&robot).and_then(|()| sim.activate()).expect("lifecycle");
        let device = LateFrames { sim, every: late, reads: 0 };
        let core = TickCore::new(device, controller, SafetySupervisor::new(&robot, 0.0), 0.001);
        let (l, ends) = make_loop(&robot, core, SimClock::with_stalls(stalls), ticks, OnTrip::EndRun);
        let (report, _) = l.run();
        assert!(report.trip.is_none(), "{:?}", report.trip.map(|t| t.detail()));
        let samples: Vec<Sample> = ends.samples.try_iter().collect();
        let error = samples.iter().filter(|s| s.t_secs > 1.5).map(|s| (s.tip_m - s.target_m).norm());
        let speed = samples.iter().filter(|s| s.t_secs > 1.0).map(|s| s.tip_velocity_m_per_s.norm());
        let u = s.protocol.trajectory.movement_dir();
        let m = crate::session::metrics::segment_metrics_within(&samples, u, 0.001, 0.03);
        assert_eq!(m.len(), 1, "one segment: {m:?}");
        (m[0].force_training.expect("force training"), error.fold(0.0, f64::max), speed.fold(0.0, f64::max))
    }

    #[test]
    fn force_training_keeps_to_its_circle_through_stalls_and_late_frames() {
        // The flaky link test's causes, without a wall clock. A 6 s session whose loop stalls
        // 50 ms every half second (these VMs stall 10-90 ms, about twice a second under load):
        // after a stall the frame is 50 ms further on. And one whose every fifth frame comes
        // too late for its tick (over the link 11-36 % of the ticks had no fresh frame): the
        // next frame is 2 ms on. A controller that steps one period per frame falls behind
        // the circle (its admittance ran 20 % slow) and reads a stall's movement as a
        // velocity 50 times too fast.
        let stalls: Vec<(f64, f64)> = (0..12).map(|k| (0.25 + 0.5 * f64::from(k), 0.05)).collect();
        let steady = force_training_through(Vec::new(), 0, 6000);
        let stalled = force_training_through(stalls, 0, 6000 - 12 * 50);
        let late = force_training_through(Vec::new(), 5, 6000);
        eprintln!("steady {steady:?}\nstalled {stalled:?}\nlate {late:?}");
        let converged = |m: &ForceTrainingMetrics| m.position_converged_secs.expect("converged");
        for (what, run) in [("stalled", stalled), ("late frames", late)] {
            assert!(converged(&run.0) < converged(&steady.0) + 0.5, "{what}: {run:?}; steady {steady:?}");
            assert!(run.1 < steady.1 + 0.005, "{what}: the hand left the circle: {run:?}; steady {steady:?}");
            assert!(run.2 < 1.5 * steady.2, "{what}: the tip velocity taken: {run:?}; steady {steady:?}");
        }
    }
}
