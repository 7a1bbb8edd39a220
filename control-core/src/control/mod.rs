//! The controller (pure): therapy stages and their stiffness, command value creation, the
//! pressure map and pressure controller, the per-tick `Controller`, the one first-order
//! low-pass filter they all use, and seed 001's hybrid position/force law (`hybrid`, not yet a
//! stage).

pub mod approach;
pub mod command;
pub mod controller;
pub mod filter;
pub mod hybrid;
pub mod pressure;
pub mod progression;
pub mod reach;
