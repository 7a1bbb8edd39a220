//! Tonus control core: models, controllers, the simulator, devices, the real-time runtime and
//! the headless session runner.
//!
//! The crate is built in layers, one folder each (see `ARCHITECTURE.md` at the repository root):
//! - pure layers, checked by `tests/purity.rs` to name no clock, file, socket, thread or process:
//!   [`model`] (maths, kinematics, stiffness, trajectory), [`control`] (stages, command, pressure,
//!   controller, filters), [`config`], [`sim`], [`session`] (types, headless runner, metrics) and
//!   [`procedures`] (identification, experiments). Algorithms are plain structs stepped with an
//!   explicit `dt_secs`; time comes from the caller, so the simulator is deterministic.
//! - layers at the edge, which may: [`device`] (the trait, the simulator device, the UDP link)
//!   and [`runtime`] (clocks, pacer, the control loop, the tick and its safety supervisor).

pub mod config;
pub mod control;
pub mod device;
pub mod model;
pub mod procedures;
pub mod runtime;
pub mod session;
pub mod sim;

pub use model::math::{Mat2, Mat2Ext, Vec2, Vec2Ext};
pub use model::stage::Stage;
