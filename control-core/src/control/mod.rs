//! The controller (pure): therapy stages and their stiffness, command value creation, the
//! pressure map and pressure controller, the per-tick `Controller`, and the one first-order
//! low-pass filter they all use.

pub mod command;
pub mod controller;
pub mod filter;
pub mod pressure;
pub mod stage;
