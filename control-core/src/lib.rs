//! Tonus control core: models, controllers, the simulator and the headless session runner.
//!
//! Pure by construction: no GUI, no files, no wall clock. Algorithms are plain structs stepped
//! with an explicit `dt_secs`; time comes from the caller, so the simulator is deterministic.
//! See `ARCHITECTURE.md` at the repository root for how the modules fit together.

pub mod command;
pub mod config;
pub mod controller;
pub mod device;
pub mod experiment;
pub mod identify;
pub mod kinematics;
pub mod link;
pub mod math;
pub mod metrics;
pub mod pressure;
pub mod runner;
pub mod runtime;
pub mod safety;
pub mod session;
pub mod sim;
pub mod stage;
pub mod stiffness;
pub mod tick;
pub mod trajectory;

pub use math::{Mat2, Vec2};
pub use stage::Stage;
