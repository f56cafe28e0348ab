//! # bevy_reach
//!
//! Real-time, collision-free reach planning for animated characters, after Liu & Badler's
//! planner: a best-first search over a lazily discretised workspace for the wrist, analytic
//! IKAN-style inverse kinematics for a 7-DOF human arm, and per-link depth-map collision checks.
//!
//! The pure cores ([`arm`], [`collision`], [`planner`], [`scene`]) use glam types only and can
//! be used without an ECS; [`plugin`] is the Bevy face of the crate.
#![warn(missing_docs)]
#![deny(unsafe_code)]

pub mod arm;
pub mod character;
pub mod collision;
pub mod planner;
pub mod plugin;
pub mod random;
pub mod scene;

/// The types most apps need: `use bevy_reach::prelude::*;`.
pub mod prelude {
    pub use crate::arm::{ArmModel, ArmPosture, ArmSide};
    pub use crate::plugin::*;
}
