//! Human limb impedance (seed 002, SPEC §3.8): the least-squares estimate of `M_e`, `B_e`,
//! `K_e` from a perturbation ([`estimate`]), the zero-phase filter it needs ([`filter`]), the
//! seed's measured table ([`table`]), the robot damping for a chosen damping ratio
//! ([`damping`]) and the assessment's perturbation pulses ([`perturbation`]).

pub mod damping;
pub mod estimate;
pub mod filter;
pub mod perturbation;
pub mod table;

use crate::model::math::Mat2;

/// An endpoint impedance: inertia, damping and stiffness at the hand.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EndpointImpedance {
    /// Inertia, kg.
    pub mass_kg: Mat2,
    /// Damping, N·s/m.
    pub damping_ns_per_m: Mat2,
    /// Stiffness, N/m.
    pub stiffness_n_per_m: Mat2,
}
