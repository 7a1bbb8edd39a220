//! The models of the arm (pure): fixed-size linear algebra, kinematics, stiffness maps and the
//! moving target.

pub mod impedance;
pub mod kinematics;
pub mod math;
pub mod stage;
pub mod stiffness;
pub mod trajectory;
