//! Procedures built on the layers below (pure logic): the identification of the pressure map,
//! the impedance assessment and the seed experiments.

pub mod assess;
pub mod experiment;
pub mod identify;
pub mod reach_experiment;
