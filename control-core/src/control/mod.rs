//! The controller (pure): therapy stages and their stiffness, command value creation, the
//! pressure map and pressure controller, and the per-tick `Controller`.

pub mod command;
pub mod controller;
pub mod pressure;
pub mod stage;
