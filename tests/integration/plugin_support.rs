//! Shared helpers of the plugin tests: a headless app with manual time, characters built from
//! the shared scenes as plain entities, and the exact per-frame collision oracle.

use std::time::Duration;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_reach::arm::{ArmModel, ArmPosture};
use bevy_reach::collision::{
    self, ArmCapsules, CollisionScene, ExactBackend, LinkSegment, ObstacleShape,
};
use bevy_reach::prelude::*;
use bevy_reach::scene::{SceneFile, SceneFrame};

/// Frame time of every test app.
pub const DT: Duration = Duration::from_millis(16);

pub fn scene_path(name: &str) -> String {
    format!(
        "{}/../shared/scenes/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    )
}

pub fn load_scene(name: &str) -> SceneFile {
    SceneFile::load(scene_path(name)).expect("shared scene loads")
}

/// `MinimalPlugins` + transforms + the plugin, time advancing 16 ms per update.
pub fn app(plugin: ReachPlannerPlugin) -> App {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, TransformPlugin))
        .insert_resource(TimeUpdateStrategy::ManualDuration(DT))
        .add_plugins(plugin);
    app
}

/// The settings the tests use: generous planning time (debug builds are slow, and many
/// characters share two cores) and a brisk arm.
pub fn test_plugin() -> ReachPlannerPlugin {
    ReachPlannerPlugin::default()
        .with_time_limit(Duration::from_secs(20))
        .with_speed(3.0)
}

/// A character of a scene: the arm as plain entities in the scene's start posture, placed at
/// `offset` (Bevy frame, character facing −Z as the scene's x-forward maps to Bevy).
pub struct SceneCharacter {
    pub character: Entity,
    pub rig: ArmRig,
    pub model: ArmModel,
    pub goal: Vec3,
    pub obstacles: Vec<Entity>,
}

/// Spawns a scene's character and its obstacles (as `Obstacle` entities) shifted by `offset`.
pub fn spawn_scene_character(app: &mut App, scene: &SceneFile, offset: Vec3) -> SceneCharacter {
    let world = app.world_mut();
    let character = world.spawn(Transform::from_translation(offset)).id();
    let mut model = scene.arm_model(SceneFrame::Bevy);
    model.shoulder += offset.as_dvec3();
    let rig = spawn_plain_arm(world, character, &model, &scene.start, [Quat::IDENTITY; 3]);
    world.entity_mut(character).insert(rig.clone());
    let obstacles = scene
        .obstacles
        .iter()
        .map(|o| {
            let o = SceneFile::obstacle_to(SceneFrame::Bevy, o);
            world
                .spawn((
                    Name::new(o.name.clone()),
                    Obstacle::shape(o.shape.clone()).with_kind(o.kind),
                    Transform::from_translation(o.translation + offset).with_rotation(o.rotation),
                ))
                .id()
        })
        .collect();
    let goal =
        (SceneFile::point_to(SceneFrame::Bevy, scene.goal.wrist_position).as_vec3()) + offset;
    SceneCharacter {
        character,
        rig,
        model,
        goal,
        obstacles,
    }
}

impl SceneCharacter {
    /// Gives the character the scene's goal, with the scene's tolerance.
    pub fn reach_scene_goal(&self, app: &mut App, scene: &SceneFile) {
        app.world_mut()
            .entity_mut(self.character)
            .insert(ReachGoal::point(self.goal).with_tolerance(scene.goal.tolerance as f32));
    }
}

/// The ground truth, independent of the plugin's own scene: every `Obstacle` entity with a
/// shape, at its current `GlobalTransform` (scale baked as the plugin documents).
pub fn oracle(app: &mut App) -> ExactBackend {
    let mut scene = CollisionScene::new();
    let mut q = app.world_mut().query::<(&Obstacle, &GlobalTransform)>();
    for (obstacle, global) in q.iter(app.world()) {
        let (scale, rotation, translation) = global.to_scale_rotation_translation();
        let ObstacleSource::Shape(shape) = &obstacle.source else {
            continue;
        };
        let shape = match shape {
            ObstacleShape::Box { half_extents } => ObstacleShape::Box {
                half_extents: *half_extents * scale.abs(),
            },
            ObstacleShape::Sphere { radius } => ObstacleShape::Sphere {
                radius: radius * scale.abs().max_element(),
            },
            other => other.clone(),
        };
        scene.insert(collision::Obstacle {
            name: String::new(),
            kind: obstacle.kind,
            shape,
            translation,
            rotation,
        });
    }
    ExactBackend::new(scene)
}

/// The joints' world positions after propagation, shoulder to hand end.
pub fn joint_positions(app: &App, rig: &ArmRig) -> [Vec3; 4] {
    rig.joints()
        .map(|e| app.world().get::<GlobalTransform>(e).unwrap().translation())
}

/// The arm's capsules as the skeleton shows them.
pub fn skeleton_capsules(app: &App, rig: &ArmRig) -> ArmCapsules {
    let p = joint_positions(app, rig);
    ArmCapsules {
        links: [
            LinkSegment {
                start: p[0],
                end: p[1],
            },
            LinkSegment {
                start: p[1],
                end: p[2],
            },
            LinkSegment {
                start: p[2],
                end: p[3],
            },
        ],
        radius: rig.link_radius,
    }
}

/// Largest distance between the skeleton's joints and the forward kinematics of the posture
/// the plugin reports.
pub fn fk_mismatch(app: &App, character: Entity, rig: &ArmRig) -> f32 {
    let planner = app.world().get::<ArmPlanner>(character).unwrap();
    let state = app.world().get::<ReachState>(character).unwrap();
    let Some(model) = planner.model() else {
        // Not built yet (a fixed-timestep schedule may not have run): the skeleton is at rest.
        return 0.0;
    };
    let pose = model.forward(&state.posture());
    let expected = [pose.shoulder, pose.elbow, pose.wrist, pose.hand_tip];
    joint_positions(app, rig)
        .iter()
        .zip(expected)
        .map(|(a, b)| a.as_dvec3().distance(b) as f32)
        .fold(0.0, f32::max)
}

/// The wrist's world position on the skeleton.
pub fn wrist(app: &App, rig: &ArmRig) -> Vec3 {
    joint_positions(app, rig)[2]
}

pub fn state(app: &App, character: Entity) -> ReachState {
    app.world().get::<ReachState>(character).unwrap().clone()
}

/// Collects every reach message of the app, for assertions.
#[derive(Resource, Default, Debug)]
pub struct Heard {
    pub started: Vec<Entity>,
    pub completed: Vec<Entity>,
    pub failed: Vec<(Entity, ReachFailure)>,
}

pub fn listen(app: &mut App) {
    app.init_resource::<Heard>().add_systems(
        Last,
        |mut heard: ResMut<Heard>,
         mut s: MessageReader<ReachStarted>,
         mut c: MessageReader<ReachCompleted>,
         mut f: MessageReader<ReachFailed>| {
            heard.started.extend(s.read().map(|m| m.entity));
            heard.completed.extend(c.read().map(|m| m.entity));
            heard
                .failed
                .extend(f.read().map(|m| (m.entity, m.reason.clone())));
        },
    );
}

/// Runs frames until `done` holds or `max_frames` pass, checking after every frame that the
/// skeleton is collision-free (exact, at the real radius) and on the reported posture's FK.
/// Returns the frames run and the worst clearance seen.
pub fn run_checked(
    app: &mut App,
    characters: &[(Entity, ArmRig)],
    max_frames: usize,
    mut done: impl FnMut(&mut App) -> bool,
) -> (usize, f32) {
    let mut worst = f32::INFINITY;
    for frame in 1..=max_frames {
        app.update();
        let oracle = oracle(app);
        for (character, rig) in characters {
            let c = oracle.clearance(&skeleton_capsules(app, rig));
            assert!(
                c >= -1e-4,
                "frame {frame}: character {character} penetrates an obstacle by {} m ({:?})",
                -c,
                state(app, *character).phase()
            );
            worst = worst.min(c);
            let m = fk_mismatch(app, *character, rig);
            assert!(
                m < 1e-4,
                "frame {frame}: joints are {m} m off the posture's FK"
            );
        }
        if done(app) {
            return (frame, worst);
        }
    }
    (max_frames, worst)
}

pub fn posture_of(app: &App, character: Entity) -> ArmPosture {
    state(app, character).posture()
}
