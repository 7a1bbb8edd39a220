//! The real-time runtime (SPEC §5), an edge layer: it reads the clock, sleeps, and asks the OS
//! for real-time priority. [`clock`] gives loop time, [`pacer`] the absolute deadlines,
//! [`stats`] the timing statistics, [`control_loop`] the control thread's loop over a
//! [`tick::TickCore`] guarded by the [`safety`] supervisor, and [`priority`] the real-time
//! priority of the control thread.

pub mod clock;
pub mod control_loop;
pub mod messages;
pub mod pacer;
pub mod priority;
pub mod safety;
pub mod sample;
pub mod stats;
pub mod tick;

pub use clock::{Clock, MonotonicClock, SimClock};
pub use control_loop::{ControlLoop, LoopChannels, LoopSettings, OnTrip};
pub use messages::{ForceLawParam, LoopEvent, LoopReport, Param, RuntimeCommand, Telemetry};
pub use pacer::{Pacer, run_bare};
pub use priority::{Priority, request_realtime_priority};
pub use stats::LoopStats;
