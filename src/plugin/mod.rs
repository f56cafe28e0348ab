//! The Bevy face of the crate: [`ReachPlannerPlugin`], components, system sets and messages.
//!
//! ## What runs when
//! The plugin's systems form the chained set [`ReachPlannerSystems`]:
//! 1. [`ReachPlannerSystems::SyncObstacles`]: [`Obstacle`] entities into the collision scene.
//! 2. [`ReachPlannerSystems::Plan`]: rigs built, goals followed (new goal → `begin`, moved
//!    goal → `retarget` from the current posture, removed goal → stay or return to rest),
//!    moved obstacles → `revalidate` of the remaining path, then one bounded search step per
//!    character.
//! 3. [`ReachPlannerSystems::Execute`]: the arm moves along the found path at the configured
//!    joint speed; every new posture is checked first and a blocked one stops the arm and
//!    replans, so the arm is never written into a collision; then messages and entity events.
//! 4. [`ReachPlannerSystems::WriteJoints`] in [`PostUpdate`], after Bevy's
//!    [`AnimationSystems`](bevy::app::AnimationSystems) and the sets given to
//!    [`ReachPlannerPlugin::with_joint_writes_after`], and before
//!    [`TransformSystems::Propagate`]: the posture onto the skeleton, blended by
//!    [`ReachBlend`].
//!
//! Steps 1–3 run in the schedule of [`ReachSchedule`] (per frame or fixed). Obstacles are read
//! from their [`GlobalTransform`], so a move made in frame f is planned against from frame
//! f + 1 (after that frame's propagation).
//!
//! ## Execution
//! A found plan is executed by joint-space interpolation between its waypoints, timed by
//! minimum jerk (or constant speed) so that the fastest joint peaks at
//! [`ReachSettings::speed`]. While a query still searches, the arm already moves along the
//! search's best partial path at that speed (the paper's "planning and execution";
//! [`ReachSettings::execute_while_planning`]): every motion on it is proven free, and when
//! the search backtracks the arm goes back along the way it came, never across unproven
//! space. The planner's smoother keeps the waypoints the arm has passed and the one it heads
//! for ([`crate::planner::ReachPlanner::keep_executed`]), so when the plan arrives the arm
//! carries on along it; only a plan whose search branched off the way the arm went is joined
//! the same way, back along the trail to the branch. A retargeted goal continues
//! from the current posture. Plans are made in world space
//! for the character's current placement: if the character moves or turns by more than 1 cm
//! or 0.02 rad the planner replans from the current posture, and every executed posture is
//! checked against the true placement in the meantime.
//!
//! ## Many characters
//! Every character has its own planner. With the CPU backends each character also owns a
//! backend over its own copy of the obstacle scene (geometry shared behind `Arc`, moves
//! replayed as pose updates), so the planners step in parallel with `par_iter_mut`; a
//! backend that must exist once (GPU) is shared and the planners take turns
//! ([`BackendSharing`]). Arms do not collide with other characters' arms; make a character's
//! torso and head [`Obstacle::body`] entities so other arms avoid them.

mod components;
mod config;
mod debug;
mod messages;
mod obstacles;
mod rig;
mod systems;

pub use components::{GoalTarget, ReachBlend, ReachFailure, ReachGoal, ReachPhase, ReachState};
pub use config::{
    BackendFactory, BackendSharing, ExecutionTiming, GoalRemoved, ReachBackend, ReachPlannerPlugin,
    ReachSchedule, ReachSettings,
};
pub use debug::{ReachDebugPlugin, ReachDebugSettings, ReachGizmos};
pub use messages::{ReachCompleted, ReachFailed, ReachStarted};
pub use obstacles::{
    MeshObstacleError, Obstacle, ObstacleSource, ReachCollisionWorld, triangle_mesh_from_mesh,
};
pub use rig::{ArmRig, RigError, RigJoint, spawn_plain_arm};
pub use systems::ArmPlanner;

use bevy::prelude::*;

/// The plugin's systems, chained in this order.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ReachPlannerSystems {
    /// Obstacle entities into the collision scene.
    SyncObstacles,
    /// Goals, revalidation and the bounded search step.
    Plan,
    /// Motion along the found path, messages.
    Execute,
    /// Postures onto the skeleton ([`PostUpdate`]).
    WriteJoints,
}

impl Plugin for ReachPlannerPlugin {
    fn build(&self, app: &mut App) {
        app.add_message::<ReachStarted>()
            .add_message::<ReachCompleted>()
            .add_message::<ReachFailed>()
            .register_type::<ArmRig>()
            .register_type::<RigJoint>()
            .register_type::<ReachGoal>()
            .register_type::<GoalTarget>()
            .register_type::<ReachBlend>()
            .register_type::<ReachState>()
            .register_type::<ReachPhase>()
            .register_type::<Obstacle>()
            .register_type::<ReachSettings>()
            .register_type::<ReachSchedule>()
            .register_type::<GoalRemoved>()
            .register_type::<ExecutionTiming>()
            .register_type::<BackendSharing>()
            .register_type::<crate::arm::ArmSide>()
            .register_type::<crate::arm::ArmPosture>()
            .register_type::<crate::arm::JointLimit>()
            .register_type::<crate::collision::ObstacleKind>()
            .register_type::<crate::collision::KindFilter>()
            .register_type::<crate::collision::DepthSettings>()
            .register_type::<crate::planner::PlannerConfig>()
            .register_type::<crate::planner::PlannerMode>()
            .register_type::<crate::planner::Neighbourhood>()
            .register_type::<crate::planner::PlanStats>()
            .register_type::<crate::planner::StepBudget>()
            .insert_resource(self.settings.clone())
            .insert_resource(ReachCollisionWorld::new(
                self.backend.clone(),
                self.depth,
                self.sharing(),
            ));

        let schedule = self.schedule.label();
        if self.schedule == ReachSchedule::PostUpdate {
            app.configure_sets(
                PostUpdate,
                (
                    ReachPlannerSystems::SyncObstacles,
                    ReachPlannerSystems::Plan,
                    ReachPlannerSystems::Execute,
                    ReachPlannerSystems::WriteJoints,
                )
                    .chain(),
            );
        } else {
            app.configure_sets(
                schedule,
                (
                    ReachPlannerSystems::SyncObstacles,
                    ReachPlannerSystems::Plan,
                    ReachPlannerSystems::Execute,
                )
                    .chain(),
            );
        }
        // After animation (an app without it has an empty set there), before propagation.
        app.configure_sets(
            PostUpdate,
            ReachPlannerSystems::WriteJoints
                .after(bevy::app::AnimationSystems)
                .before(TransformSystems::Propagate),
        );
        app.add_systems(
            schedule,
            (
                obstacles::sync_obstacles.in_set(ReachPlannerSystems::SyncObstacles),
                systems::plan_reaches.in_set(ReachPlannerSystems::Plan),
                (systems::execute_reaches, messages::send_reach_notices)
                    .chain()
                    .in_set(ReachPlannerSystems::Execute),
            ),
        );
        app.add_systems(
            PostUpdate,
            systems::write_joints.in_set(ReachPlannerSystems::WriteJoints),
        );
    }

    fn finish(&self, app: &mut App) {
        // Order joint writing after animation only where the app has those sets:
        // `MinimalPlugins` apps have no animation, and configuring an absent set would add it.
        let present: Vec<_> = {
            let schedules = app.world().resource::<Schedules>();
            self.joint_writes_after
                .iter()
                .copied()
                .filter(|set| {
                    schedules
                        .get(PostUpdate)
                        .is_some_and(|s| s.graph().system_sets.contains(*set))
                })
                .collect()
        };
        for set in present {
            app.configure_sets(PostUpdate, ReachPlannerSystems::WriteJoints.after(set));
        }
        // Mesh obstacles follow edits of their mesh assets when the app has meshes.
        if app.world().contains_resource::<Assets<Mesh>>()
            && app
                .world()
                .contains_resource::<Messages<AssetEvent<Mesh>>>()
        {
            app.add_systems(
                self.schedule.label(),
                obstacles::track_mesh_changes.before(ReachPlannerSystems::SyncObstacles),
            );
        }
    }
}
