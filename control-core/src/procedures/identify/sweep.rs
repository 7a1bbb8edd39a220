//! The sweep of an identification: each pair's mean pressure stepped over the plan's levels,
//! one tick at a time at the control loop's pacing, the still samples of each level summed.

use super::levels::LevelSums;
use super::plan::{IdentifyError, IdentifyPlan, LevelResult};
use crate::config::RobotConfig;
use crate::control::filter::LowPass;
use crate::device::{Device, DeviceFrame};
use crate::model::kinematics::JointAngles;
use crate::model::math::Vec2;
use crate::runtime::safety::{Motion, SafetySupervisor};
use crate::runtime::{Clock, Pacer};
use std::collections::VecDeque;

/// How long the arm must stay still after a sample for the sample to count, s (device time,
/// so missed ticks do not stretch it).
const STILL_WINDOW_SECS: f64 = 0.05;

/// The valve pressures of `level` of `pair`: the pair at the level, the others at the base, no
/// pressure difference anywhere, Pa.
fn pressures(plan: &IdentifyPlan, pair: usize, level: usize) -> [f64; 6] {
    let mut p = [0.0; 6];
    for j in 0..3 {
        let mean = if j == pair { plan.level_pa(level) } else { plan.base_mean_pa };
        p[2 * j] = mean;
        p[2 * j + 1] = mean;
    }
    p
}

/// Sweeps every pair over every level, one [`Sweep::level`] each, paced by one [`Pacer`].
pub(super) fn sweep<D: Device, C: Clock>(
    device: &mut D,
    clock: &mut C,
    robot: &RobotConfig,
    plan: &IdentifyPlan,
    rest_q: JointAngles,
    progress: &mut impl FnMut(f64) -> bool,
) -> Result<Vec<LevelResult>, IdentifyError> {
    let dt = 1.0 / robot.rate_hz;
    let mut pacer = Pacer::new(Lent(clock), dt, robot.timing.spin_secs, f64::INFINITY);
    let mut run = Sweep::new(device, robot, plan, rest_q, pacer.clock_secs());
    let total = 3 * plan.levels;
    let mut out = Vec::with_capacity(total);
    // The first tick is due at once; each level ends at the tick that begins the next.
    let mut tick = pacer.wait();
    for pair in 0..3 {
        for level in 0..plan.levels {
            let done = out.len() as f64;
            // Asked every tenth of a second within a level too: a stop is heard at once.
            let mut within = |f: f64| progress((done + f) / total as f64);
            let sums = run.level(&mut pacer, &mut tick, &pressures(plan, pair, level), &mut within)?;
            out.push(sums.finish(pair, plan.level_pa(level), plan)?);
            if !progress(out.len() as f64 / total as f64) {
                return Err(IdentifyError::Interrupted);
            }
        }
    }
    Ok(out)
}

/// The caller's clock, lent to the run's pacer.
struct Lent<'a, C>(&'a mut C);

impl<C: Clock> Clock for Lent<'_, C> {
    fn now_secs(&self) -> f64 {
        self.0.now_secs()
    }
    fn sleep_until(&mut self, deadline_secs: f64, spin_secs: f64) {
        self.0.sleep_until(deadline_secs, spin_secs);
    }
}

/// Cut-off of the tip-position filter, Hz: the encoder steps are 5 µm, so a raw difference
/// per tick would read as mm/s.
const TIP_FILTER_HZ: f64 = 30.0;

/// Cut-off of the tip-speed filter, Hz.
const SPEED_FILTER_HZ: f64 = 10.0;

/// A still sample waiting for its window: device time (s), joint offset from rest (rad), joint
/// torque of the handle force (N·m), tip offset from rest (m), pressures (Pa).
type PendingSample = (f64, Vec2, Vec2, Vec2, [f64; 6]);

/// The tip's speed over the frames' own time steps (over a loaded link, frames arrive late
/// and some ticks are missed): the tip position low-passed at [`TIP_FILTER_HZ`], the speed of
/// the filtered tip low-passed at [`SPEED_FILTER_HZ`].
#[derive(Clone, Copy, Debug)]
struct TipSpeed {
    /// The filtered tip, m, and the device time of the frame it last took, s.
    tip: Option<(LowPass<Vec2>, f64)>,
    /// The filtered speed, m/s; infinite until two frames came.
    speed: LowPass<f64>,
}

impl TipSpeed {
    const fn new() -> Self {
        Self { tip: None, speed: LowPass::new(SPEED_FILTER_HZ, f64::INFINITY) }
    }

    /// Takes the tip of a frame at device time `t_secs`; returns the filtered speed, m/s.
    fn update(&mut self, t_secs: f64, tip_m: Vec2) -> f64 {
        match &mut self.tip {
            Some((x, t)) if t_secs > *t => {
                let step = t_secs - *t;
                let before = x.value();
                let v = (x.update(tip_m, step) - before).norm() / step;
                if self.speed.value().is_finite() {
                    self.speed.update(v, step);
                } else {
                    self.speed.reset(v);
                }
                *t = t_secs;
            }
            Some(_) => {}
            None => self.tip = Some((LowPass::new(TIP_FILTER_HZ, tip_m), t_secs)),
        }
        self.speed.value()
    }
}

/// An identification run in progress: the device under the safety supervisor, the last command
/// written, the tip's speed and the still samples waiting for their window.
struct Sweep<'a, D: Device> {
    device: &'a mut D,
    robot: &'a RobotConfig,
    plan: &'a IdentifyPlan,
    rest_q: JointAngles,
    safety: SafetySupervisor,
    written: Option<[f64; 6]>,
    tip_speed: TipSpeed,
    /// Still samples wait here until the arm has stayed still `STILL_WINDOW_SECS` after them.
    pending: VecDeque<PendingSample>,
    /// The window less half a tick of slack, so that, at one frame a tick, exactly the window's
    /// ticks count, s.
    window_secs: f64,
}

impl<'a, D: Device> Sweep<'a, D> {
    fn new(
        device: &'a mut D,
        robot: &'a RobotConfig,
        plan: &'a IdentifyPlan,
        rest_q: JointAngles,
        start_secs: f64,
    ) -> Self {
        let dt = 1.0 / robot.rate_hz;
        Self {
            device,
            robot,
            plan,
            rest_q,
            safety: SafetySupervisor::new(robot, start_secs),
            written: None,
            tip_speed: TipSpeed::new(),
            pending: VecDeque::with_capacity(((STILL_WINDOW_SECS / dt).ceil() as usize + 1).max(2)),
            window_secs: STILL_WINDOW_SECS - 0.5 * dt,
        }
    }

    /// Holds `command` for one level, from the tick due (`tick`: its time since the start and its
    /// lateness, s) until the level has run its time and is excited (or has run its extra time
    /// too); leaves in `tick` the tick that begins the next level.
    fn level<C: Clock>(
        &mut self,
        pacer: &mut Pacer<C>,
        tick: &mut (f64, f64),
        command: &[f64; 6],
        progress: &mut impl FnMut(f64) -> bool,
    ) -> Result<LevelSums, IdentifyError> {
        /// Ticks between two asks whether to go on.
        const ASK_EVERY: u64 = 100;
        let plan = self.plan;
        let level_start = tick.0 - tick.1;
        let mut sums = LevelSums::default();
        self.pending.clear();
        let mut ticks = 0_u64;
        loop {
            let (t, lateness) = *tick;
            let elapsed = t - lateness - level_start;
            if elapsed >= plan.level_secs && (sums.excited(plan) || elapsed >= plan.level_secs + plan.max_extra_secs) {
                return Ok(sums);
            }
            ticks += 1;
            if ticks.is_multiple_of(ASK_EVERY) && !progress((elapsed / plan.level_secs).min(1.0)) {
                let _ = self.device.write(&self.safety.safe_pressures_pa(), pacer.clock_secs());
                return Err(IdentifyError::Interrupted);
            }
            self.tick(pacer.clock_secs(), lateness, elapsed, command, &mut sums)?;
            *tick = pacer.wait();
        }
    }

    /// One tick at clock time `now` (`lateness` after its deadline, `elapsed` into the level):
    /// read, check, take the sample, write `command`.
    fn tick(
        &mut self,
        now: f64,
        lateness: f64,
        elapsed: f64,
        command: &[f64; 6],
        sums: &mut LevelSums,
    ) -> Result<(), IdentifyError> {
        let robot = self.robot;
        let frame = self.device.read(now)?;
        let pose = frame.map(|f| robot.arm.pose(f.joints));
        let checked = frame.as_ref().zip(pose.map(|p| p.tip_m));
        let check = self.safety.check_timing(now, lateness).and_then(|()| {
            self.safety.check_frame(now, checked, self.written.as_ref(), Motion::still(robot.rest_tip_m))
        });
        if let Err(trip) = check {
            let _ = self.device.write(&self.safety.safe_pressures_pa(), now);
            return Err(IdentifyError::Trip(trip));
        }
        if let (Some(f), Some(pose)) = (frame, pose) {
            self.sample(&f, pose.tip_m, elapsed >= self.plan.settle_secs, sums);
        }
        self.device.write(command, now)?;
        self.written = Some(*command);
        Ok(())
    }

    /// Takes a frame's sample (after the pressures settled) once the arm has stayed still for
    /// `STILL_WINDOW_SECS` after it: the speed estimate lags, so the first instants of a move
    /// look still.
    fn sample(&mut self, f: &DeviceFrame, tip_m: Vec2, settled: bool, sums: &mut LevelSums) {
        let speed = self.tip_speed.update(f.t_secs, tip_m);
        if settled && speed < self.plan.still_speed_m_per_s {
            while let Some(&(t, dq, tau, dx, p)) = self.pending.front()
                && f.t_secs - t >= self.window_secs
            {
                sums.add(dq, tau, dx, &p);
                self.pending.pop_front();
            }
            let tau = self.robot.arm.jacobian(f.joints).transpose() * f.force_n;
            let dq = f.joints.as_vec() - self.rest_q.as_vec();
            self.pending.push_back((f.t_secs, dq, tau, tip_m - self.robot.rest_tip_m, f.pressures_pa));
        } else {
            self.pending.clear();
        }
    }
}
