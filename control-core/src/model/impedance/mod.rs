//! Human limb impedance (seed 002, SPEC §3.8): the least-squares estimate of `M_e`, `B_e`,
//! `K_e` from a perturbation ([`estimate`]), the zero-phase filter it needs ([`filter`]), the
//! seed's measured table ([`table`]) and the robot damping for a chosen damping ratio
//! ([`damping`]).

pub mod damping;
pub mod estimate;
pub mod filter;
pub mod table;
