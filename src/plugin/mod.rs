//! The Bevy face of the crate: [`ReachPlannerPlugin`], components, system sets and messages.
//!
//! SKELETON: the plugin work fills this in.

use bevy::prelude::*;

/// Adds reach planning to an app.
#[derive(Clone, Debug, Default)]
pub struct ReachPlannerPlugin;

impl Plugin for ReachPlannerPlugin {
    fn build(&self, _app: &mut App) {}
}
