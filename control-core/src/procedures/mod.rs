//! Procedures built on the layers below (pure logic): the identification of the pressure map and
//! the seed experiments.

pub mod experiment;
pub mod identify;
