//! The small types of the manifest that several parts share: a point, the elbow's branch,
//! the stage, and the faults injected.

use serde::{Deserialize, Serialize};

/// A planar vector, `(x: …, y: …)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Xy {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
}

impl From<control_core::Vec2> for Xy {
    fn from(v: control_core::Vec2) -> Self {
        Self { x: v.x, y: v.y }
    }
}

impl From<Xy> for control_core::Vec2 {
    fn from(v: Xy) -> Self {
        Self::new(v.x, v.y)
    }
}

/// Which way the elbow bends.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub enum ElbowBranch {
    Positive,
    Negative,
}

impl From<control_core::model::kinematics::ElbowBranch> for ElbowBranch {
    fn from(b: control_core::model::kinematics::ElbowBranch) -> Self {
        use control_core::model::kinematics::ElbowBranch as B;
        match b {
            B::Positive => Self::Positive,
            B::Negative => Self::Negative,
        }
    }
}

impl From<ElbowBranch> for control_core::model::kinematics::ElbowBranch {
    fn from(b: ElbowBranch) -> Self {
        match b {
            ElbowBranch::Positive => Self::Positive,
            ElbowBranch::Negative => Self::Negative,
        }
    }
}

/// A therapy stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub enum Stage {
    Passive,
    ActiveAssistive,
    Active,
    Resistive,
    ForceTraining,
    Reach,
}

impl From<control_core::Stage> for Stage {
    fn from(s: control_core::Stage) -> Self {
        use control_core::Stage as S;
        match s {
            S::Passive => Self::Passive,
            S::ActiveAssistive => Self::ActiveAssistive,
            S::Active => Self::Active,
            S::Resistive => Self::Resistive,
            S::ForceTraining => Self::ForceTraining,
            S::Reach => Self::Reach,
        }
    }
}

impl From<Stage> for control_core::Stage {
    fn from(s: Stage) -> Self {
        match s {
            Stage::Passive => Self::Passive,
            Stage::ActiveAssistive => Self::ActiveAssistive,
            Stage::Active => Self::Active,
            Stage::Resistive => Self::Resistive,
            Stage::ForceTraining => Self::ForceTraining,
            Stage::Reach => Self::Reach,
        }
    }
}

/// A fault injected into the simulator.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    /// Which fault.
    pub kind: FaultKind,
    /// When, s.
    pub at_secs: f64,
}

/// The kinds of fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub enum FaultKind {
    ForceSpike,
    SensorNan,
    EncoderStuck,
    ValveStuck,
    LinkDrop,
}

impl From<control_core::device::FaultKind> for FaultKind {
    fn from(k: control_core::device::FaultKind) -> Self {
        use control_core::device::FaultKind as K;
        match k {
            K::ForceSpike => Self::ForceSpike,
            K::SensorNan => Self::SensorNan,
            K::EncoderStuck => Self::EncoderStuck,
            K::ValveStuck => Self::ValveStuck,
            K::LinkDrop => Self::LinkDrop,
        }
    }
}

impl From<FaultKind> for control_core::device::FaultKind {
    fn from(k: FaultKind) -> Self {
        match k {
            FaultKind::ForceSpike => Self::ForceSpike,
            FaultKind::SensorNan => Self::SensorNan,
            FaultKind::EncoderStuck => Self::EncoderStuck,
            FaultKind::ValveStuck => Self::ValveStuck,
            FaultKind::LinkDrop => Self::LinkDrop,
        }
    }
}
