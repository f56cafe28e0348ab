//! The plugin's configuration: which collision backend, how the planner searches, where and
//! how much it works per tick, how the arm moves along a found path.

use std::sync::Arc;
use std::time::Duration;

use bevy::ecs::schedule::{InternedScheduleLabel, InternedSystemSet, ScheduleLabel};
use bevy::prelude::*;

use crate::collision::{
    CollisionBackend, CollisionScene, DepthBackend, DepthSettings, ExactBackend,
};
use crate::planner::{PlannerConfig, PlannerMode, StepBudget};

/// Builds a collision backend over a copy of the world's obstacle scene.
///
/// Every backend owns the scene it checks against (see [`CollisionBackend`]), so the plugin
/// keeps one authoritative [`CollisionScene`] and hands a clone of it to this function
/// whenever it needs a backend (one per character with [`BackendSharing::PerCharacter`], one
/// per world with [`BackendSharing::Shared`]). Later obstacle changes are replayed into the
/// backend's own scene through [`CollisionBackend::scene_mut`].
pub type BackendFactory =
    Arc<dyn Fn(CollisionScene, &DepthSettings) -> Box<dyn CollisionBackend> + Send + Sync>;

/// Which collision backend the planners check postures with.
///
/// The two CPU backends are built in; anything else (the GPU depth views of the render module,
/// a physics-engine query, a test double) plugs in as [`ReachBackend::Custom`] without changes
/// to the plugin.
#[derive(Clone, Default)]
pub enum ReachBackend {
    /// Exact capsule geometry ([`ExactBackend`]): the ground truth, fast for few obstacles.
    #[default]
    Exact,
    /// The paper's per-link depth maps in software ([`DepthBackend`]) with the plugin's
    /// [`DepthSettings`].
    Depth,
    /// A backend built by a user-supplied factory.
    Custom {
        /// Name for logs.
        name: String,
        /// Builds the backend from a copy of the obstacle scene.
        factory: BackendFactory,
        /// Whether each character gets its own backend or all share one.
        sharing: BackendSharing,
    },
}

impl std::fmt::Debug for ReachBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Exact => write!(f, "Exact"),
            Self::Depth => write!(f, "Depth"),
            Self::Custom { name, sharing, .. } => f
                .debug_struct("Custom")
                .field("name", name)
                .field("sharing", sharing)
                .finish_non_exhaustive(),
        }
    }
}

impl ReachBackend {
    /// A custom backend from a factory.
    pub fn custom(
        name: impl Into<String>,
        sharing: BackendSharing,
        factory: impl Fn(CollisionScene, &DepthSettings) -> Box<dyn CollisionBackend>
        + Send
        + Sync
        + 'static,
    ) -> Self {
        Self::Custom {
            name: name.into(),
            factory: Arc::new(factory),
            sharing,
        }
    }

    /// The factory that builds this backend.
    pub fn factory(&self) -> BackendFactory {
        match self {
            Self::Exact => Arc::new(|scene, _| Box::new(ExactBackend::new(scene))),
            Self::Depth => {
                Arc::new(|scene, settings| Box::new(DepthBackend::new(scene, *settings)))
            }
            Self::Custom { factory, .. } => factory.clone(),
        }
    }

    /// How characters share the backend unless the plugin overrides it.
    pub fn default_sharing(&self) -> BackendSharing {
        match self {
            Self::Exact | Self::Depth => BackendSharing::PerCharacter,
            Self::Custom { sharing, .. } => *sharing,
        }
    }
}

/// How the characters of a world use collision backends.
///
/// [`CollisionBackend::submit`] takes `&mut self` (backends keep scratch buffers and in-flight
/// checks), so characters cannot step against one backend from several threads. The CPU
/// backends are cheap to clone (mesh geometry is shared behind `Arc`), so by default every
/// character owns one and all planners step in parallel (`par_iter_mut`); a backend that must
/// exist once per world (a GPU backend with its render-world views) is shared and the
/// planners step one after another against it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Reflect)]
pub enum BackendSharing {
    /// Each character owns a backend over its own copy of the scene; planners run in parallel.
    #[default]
    PerCharacter,
    /// One backend for the world; planners run one after another.
    Shared,
}

/// Which schedule the search and the execution run in. Joint writing always runs in
/// [`PostUpdate`], after animation and before transform propagation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Reflect)]
pub enum ReachSchedule {
    /// Once per frame in [`Update`].
    #[default]
    Update,
    /// Once per frame in [`PostUpdate`], just before joint writing.
    PostUpdate,
    /// At the fixed timestep in [`FixedUpdate`]: the work per second is independent of the
    /// frame rate.
    FixedUpdate,
}

impl ReachSchedule {
    /// The schedule label.
    pub fn label(self) -> InternedScheduleLabel {
        match self {
            Self::Update => Update.intern(),
            Self::PostUpdate => PostUpdate.intern(),
            Self::FixedUpdate => FixedUpdate.intern(),
        }
    }
}

/// What the arm does when its [`crate::plugin::ReachGoal`] is removed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Reflect)]
pub enum GoalRemoved {
    /// Hold the current posture.
    #[default]
    Stay,
    /// Plan a collision-free way back to the rig's rest posture, then hand the joints back to
    /// animation.
    ReturnToRest,
}

/// How the arm is timed along a found path.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Reflect)]
pub enum ExecutionTiming {
    /// Constant joint speed: the fastest joint moves at the configured speed all the way.
    ConstantSpeed,
    /// Minimum-jerk time scaling over the whole path (Flash & Hogan): starts and ends at rest,
    /// peaks at the configured speed mid-way, as human reaches do.
    #[default]
    MinJerk,
}

/// Settings the systems read every tick; inserted by [`crate::plugin::ReachPlannerPlugin`] and
/// editable at run time (changes apply from the next query or tick).
#[derive(Resource, Clone, Debug, Reflect)]
#[reflect(Resource)]
pub struct ReachSettings {
    /// Planner settings for every query (step size, mode, time limit, ...).
    pub planner: PlannerConfig,
    /// Work each character's planner may do per tick.
    pub budget: StepBudget,
    /// Largest joint speed during execution (rad/s).
    pub speed: f64,
    /// Timing along the path.
    pub timing: ExecutionTiming,
    /// What happens when a goal is removed.
    pub goal_removed: GoalRemoved,
    /// The goal must move by more than this fraction of its tolerance before the planner is
    /// retargeted; keeps a goal that follows a jittering entity from restarting the search
    /// every frame.
    pub retarget_fraction: f64,
    /// Check every executed posture with the backend before writing it (synchronous backends
    /// only); a blocked posture stops the arm and replans.
    pub verify_motion: bool,
    /// How often in a row a query may be replanned because execution found the path blocked
    /// before it fails with [`crate::plugin::ReachFailure::Blocked`].
    pub max_blocked_replans: u32,
    /// Planning and execution: while a search goes on, move the arm along its best partial
    /// path (every motion on it is already proven free), so a long search does not freeze the
    /// character. The plan then keeps the waypoints the arm has passed and the one it heads
    /// for, so the arm carries on along it; only where the search's path branches off the way
    /// the arm went does the arm go back along its proven way to the branch. Needs the
    /// planner's motion checks; without them the arm waits for the plan.
    pub execute_while_planning: bool,
}

impl Default for ReachSettings {
    fn default() -> Self {
        Self {
            planner: PlannerConfig::default(),
            budget: StepBudget::default(),
            speed: 1.5,
            timing: ExecutionTiming::default(),
            goal_removed: GoalRemoved::default(),
            retarget_fraction: 0.5,
            verify_motion: true,
            max_blocked_replans: 8,
            execute_while_planning: true,
        }
    }
}

/// Adds collision-free reach planning to an app.
///
/// Put an [`crate::plugin::ArmRig`] on a character, [`crate::plugin::Obstacle`] on the things
/// its arm must avoid, and a [`crate::plugin::ReachGoal`] when it should reach; read
/// [`crate::plugin::ReachState`] or listen to [`crate::plugin::ReachCompleted`] and friends.
///
/// ```
/// use bevy::prelude::*;
/// use bevy::time::TimeUpdateStrategy;
/// use bevy_reach::prelude::*;
/// use std::time::Duration;
///
/// let mut app = App::new();
/// app.add_plugins((MinimalPlugins, TransformPlugin))
///     .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_millis(16)))
///     .add_plugins(
///         ReachPlannerPlugin::default()
///             .with_backend(ReachBackend::Exact)
///             .with_step_size(0.03)
///             .with_speed(2.0)
///             .with_goal_removed(GoalRemoved::ReturnToRest),
///     );
///
/// // A character facing +Z (glTF's convention), its right arm at -X with the upper arm
/// // forward-down and the forearm pointing forward: upper arm 0.30 m, forearm 0.27 m,
/// // hand 0.19 m. Any bone orientation works; the rig measures the joints' positions.
/// let world = app.world_mut();
/// let character = world.spawn(Transform::default()).id();
/// let shoulder = world
///     .spawn((Transform::from_xyz(-0.2, 1.4, 0.0), ChildOf(character)))
///     .id();
/// let elbow = world
///     .spawn((Transform::from_xyz(-0.03, -0.26, 0.15), ChildOf(shoulder)))
///     .id();
/// let wrist = world
///     .spawn((Transform::from_xyz(0.0, -0.02, 0.27), ChildOf(elbow)))
///     .id();
/// let hand_end = world
///     .spawn((Transform::from_xyz(0.0, 0.0, 0.19), ChildOf(wrist)))
///     .id();
/// world.entity_mut(character).insert((
///     ArmRig::new(ArmSide::Right, shoulder, elbow, wrist, hand_end),
///     ReachGoal::point(Vec3::new(-0.25, 1.3, 0.4)),
/// ));
/// // Something to reach around.
/// world.spawn((Obstacle::sphere(0.05), Transform::from_xyz(0.3, 1.0, 0.5)));
///
/// for _ in 0..300 {
///     app.update();
/// }
/// let state = app.world().get::<ReachState>(character).unwrap();
/// assert!(state.is_reached(), "{:?}", state.phase());
/// ```
#[derive(Clone, Debug, Default)]
pub struct ReachPlannerPlugin {
    /// Collision backend.
    pub backend: ReachBackend,
    /// Overrides the backend's default [`BackendSharing`].
    pub sharing: Option<BackendSharing>,
    /// Settings of the depth backends (resolution, field of view, camera set-back).
    pub depth: DepthSettings,
    /// Schedule the search and execution run in.
    pub schedule: ReachSchedule,
    /// Sets in [`PostUpdate`] that joint writing must follow (animation); sets absent from the
    /// app are skipped.
    pub joint_writes_after: Vec<InternedSystemSet>,
    /// The run-time settings, inserted as the [`ReachSettings`] resource.
    pub settings: ReachSettings,
}

impl ReachPlannerPlugin {
    /// Builder: collision backend.
    pub fn with_backend(mut self, backend: ReachBackend) -> Self {
        self.backend = backend;
        self
    }

    /// Builder: force per-character or shared backends.
    pub fn with_backend_sharing(mut self, sharing: BackendSharing) -> Self {
        self.sharing = Some(sharing);
        self
    }

    /// Builder: the planner's workspace cell size (m).
    pub fn with_step_size(mut self, step_size: f64) -> Self {
        self.settings.planner.step_size = step_size;
        self
    }

    /// Builder: depth-map resolution (pixels per side) of the depth backends.
    pub fn with_depth_resolution(mut self, resolution: u32) -> Self {
        self.depth.resolution = resolution;
        self
    }

    /// Builder: full field of view (radians) of the depth backends' link cameras.
    pub fn with_depth_fov(mut self, fov: f32) -> Self {
        self.depth.fov = fov;
        self
    }

    /// Builder: all depth settings at once.
    pub fn with_depth_settings(mut self, depth: DepthSettings) -> Self {
        self.depth = depth;
        self
    }

    /// Builder: planning time limit of a query (a goal's own limit overrides it).
    pub fn with_time_limit(mut self, time_limit: Duration) -> Self {
        self.settings.planner.time_limit = time_limit;
        self
    }

    /// Builder: planner mode, switching to that mode's preset options
    /// ([`PlannerConfig::paper`] or [`PlannerConfig::improved`]) while keeping the step size
    /// and time limit set so far.
    pub fn with_planner_mode(mut self, mode: PlannerMode) -> Self {
        let old = self.settings.planner;
        let preset = match mode {
            PlannerMode::Paper => PlannerConfig::paper(),
            PlannerMode::Improved => PlannerConfig::improved(),
        };
        self.settings.planner = preset
            .with_step_size(old.step_size)
            .with_time_limit(old.time_limit);
        self
    }

    /// Builder: every planner option.
    pub fn with_planner_config(mut self, config: PlannerConfig) -> Self {
        self.settings.planner = config;
        self
    }

    /// Builder: the schedule the search and execution run in.
    pub fn with_schedule(mut self, schedule: ReachSchedule) -> Self {
        self.schedule = schedule;
        self
    }

    /// Builder: per-tick work of each character's planner.
    pub fn with_step_budget(mut self, budget: StepBudget) -> Self {
        self.settings.budget = budget;
        self
    }

    /// Builder: largest joint speed during execution (rad/s).
    pub fn with_speed(mut self, speed: f64) -> Self {
        self.settings.speed = speed;
        self
    }

    /// Builder: timing along the path.
    pub fn with_timing(mut self, timing: ExecutionTiming) -> Self {
        self.settings.timing = timing;
        self
    }

    /// Builder: what happens when a goal is removed.
    pub fn with_goal_removed(mut self, behaviour: GoalRemoved) -> Self {
        self.settings.goal_removed = behaviour;
        self
    }

    /// Builder: whether the arm starts along the search's proven partial path while the
    /// search goes on (the paper's planning and execution), instead of waiting for the plan.
    pub fn with_execute_while_planning(mut self, on: bool) -> Self {
        self.settings.execute_while_planning = on;
        self
    }

    /// Builder: whether every executed posture is checked before it is written.
    pub fn with_motion_verification(mut self, on: bool) -> Self {
        self.settings.verify_motion = on;
        self
    }

    /// Builder: joint writing also runs after `set` in [`PostUpdate`] if the app has it (a
    /// procedural-animation or retargeting set of the game's own). Bevy's
    /// [`AnimationSystems`](bevy::app::AnimationSystems) is always followed, so IK lands on
    /// top of the animated pose without this.
    pub fn with_joint_writes_after(mut self, set: impl SystemSet) -> Self {
        self.joint_writes_after.push(set.intern());
        self
    }

    /// The sharing in effect.
    pub fn sharing(&self) -> BackendSharing {
        self.sharing
            .unwrap_or_else(|| self.backend.default_sharing())
    }
}
