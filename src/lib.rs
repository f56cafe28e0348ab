#![doc = include_str!("../README.md")]
//!
//! ## Crate layout
//!
//! The pure cores ([`arm`], [`collision`], [`planner`], [`scene`]) use glam types only (through
//! `bevy::math`) and are tested without an ECS; [`plugin`] is the Bevy face of the crate and
//! [`render`] the GPU collision backend, added only to apps that render.
#![warn(missing_docs)]
#![deny(unsafe_code)]

pub mod arm;
pub mod bench_report;
pub mod character;
pub mod collision;
pub mod planner;
pub mod plugin;
pub mod random;
pub mod render;
pub mod scene;

/// The types most apps need: `use bevy_reach::prelude::*;`.
pub mod prelude {
    pub use crate::arm::{ArmModel, ArmPosture, ArmSide};
    pub use crate::plugin::*;
    pub use crate::render::{GpuCollision, GpuCollisionPlugin};
}
