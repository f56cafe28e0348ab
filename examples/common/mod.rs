//! What every example shares: the app (a window, or headless with a screenshot), the generated
//! humanoid, camera and lights, goal sequences, scene-file obstacles, the settings and
//! statistics panel, and the tally of reaches that decides a headless run's exit code.
//!
//! Headless runs: `REACH_HEADLESS_FRAMES=N` runs without a window for at most N frames (each
//! advancing the clock by 1/30 s, so motion does not depend on how fast the machine renders),
//! rendering into an image; `REACH_SCREENSHOT=path.png` saves that image when every expected
//! reach has completed (or at frame N). Only the last frames are rendered (software
//! rasterisers spend most of a run drawing otherwise). The process exits 0 only if the
//! example's reaches succeeded and none failed; a failure logs the arm, its posture, the goal
//! and every obstacle's clearance. `REACH_SIZE=WxH` sets the image size (default 640x400).
#![allow(dead_code)] // each example uses part of this module

use std::path::PathBuf;
use std::time::Duration;

use bevy::camera::RenderTarget;
use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll};
use bevy::prelude::*;
use bevy::render::RenderPlugin;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat, TextureUsages};
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured};
use bevy::time::TimeUpdateStrategy;
use bevy::window::ExitCondition;
use bevy_reach::character::{CharacterRigPlugin, HUMANOID_ASSET_PATH, RigFromSkeleton};
use bevy_reach::collision::{ObstacleKind, ObstacleShape};
use bevy_reach::prelude::*;
use bevy_reach::scene::{SceneFile, SceneFrame};

#[cfg(feature = "egui")]
mod panel;

/// How an example is set up.
pub struct ExampleSpec {
    /// Window title and log prefix.
    pub title: &'static str,
    /// Completed reaches a headless run needs to succeed.
    pub expected_reaches: usize,
    /// Camera position and the point it looks at.
    pub camera: (Vec3, Vec3),
    /// The planner plugin, configured for the scene.
    pub plugin: ReachPlannerPlugin,
}

/// Set when the example runs without a window (`REACH_HEADLESS_FRAMES`).
#[derive(Resource, Clone, Debug)]
pub struct Headless {
    /// Frame limit.
    pub frames: u32,
    /// Where to save the final image.
    pub screenshot: Option<PathBuf>,
    /// The image the camera renders into.
    pub target: Handle<Image>,
    frame: u32,
    shot_requested: bool,
    shot_saved: bool,
    done_at: Option<u32>,
    rendering_since: Option<u32>,
}

/// Reaches seen so far; a headless run succeeds when `completed >= expected` and none failed.
#[derive(Resource, Clone, Debug, Default)]
pub struct ReachTally {
    /// `ReachCompleted` messages seen.
    pub completed: usize,
    /// `ReachFailed` messages seen.
    pub failed: usize,
    /// Completions the example needs.
    pub expected: usize,
    /// The last failure, for the exit message.
    pub last_failure: Option<String>,
    /// Characters that completed at least one reach.
    pub characters_done: bevy::ecs::entity::EntityHashSet,
}

impl ReachTally {
    /// Whether the run succeeded: enough completions, no failure, and every character with a
    /// rig among `characters` completed at least one.
    pub fn succeeded(&self, characters: impl IntoIterator<Item = Entity>) -> bool {
        let mut any = false;
        let all_done = characters.into_iter().all(|c| {
            any = true;
            self.characters_done.contains(&c)
        });
        any && all_done && self.failed == 0 && self.completed >= self.expected
    }
}

/// The app every example runs: Bevy's default plugins (windowed or headless), the reach
/// planner with debug drawing, rigs from skeletons, the panel, and the headless harness.
pub fn example_app(spec: ExampleSpec) -> App {
    let headless_frames = std::env::var("REACH_HEADLESS_FRAMES")
        .ok()
        .and_then(|v| v.parse::<u32>().ok());
    let size = std::env::var("REACH_SIZE")
        .ok()
        .and_then(|v| {
            let (w, h) = v.split_once('x')?;
            Some(UVec2::new(w.parse().ok()?, h.parse().ok()?))
        })
        .unwrap_or(UVec2::new(640, 400));
    let mut app = App::new();
    // Assets from the repository, wherever the binary is run from.
    let defaults = DefaultPlugins.build().set(AssetPlugin {
        file_path: concat!(env!("CARGO_MANIFEST_DIR"), "/assets").into(),
        ..default()
    });
    if let Some(frames) = headless_frames {
        app.add_plugins(
            defaults
                .disable::<bevy::winit::WinitPlugin>()
                .set(WindowPlugin {
                    primary_window: None,
                    exit_condition: ExitCondition::DontExit,
                    close_when_requested: false,
                    ..default()
                })
                .set(RenderPlugin {
                    synchronous_pipeline_compilation: true,
                    ..default()
                }),
        )
        .add_plugins(bevy::app::ScheduleRunnerPlugin::run_loop(Duration::ZERO))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
            1.0 / 30.0,
        )));
        let target = app
            .world_mut()
            .resource_mut::<Assets<Image>>()
            .add(render_target_image(size));
        app.insert_resource(Headless {
            frames,
            screenshot: std::env::var_os("REACH_SCREENSHOT").map(PathBuf::from),
            target,
            frame: 0,
            shot_requested: false,
            shot_saved: false,
            done_at: None,
            rendering_since: None,
        })
        .add_systems(Last, headless_progress);
    } else {
        app.add_plugins(defaults.set(WindowPlugin {
            primary_window: Some(Window {
                title: format!("bevy_reach — {}", spec.title),
                resolution: (1280, 800).into(),
                ..default()
            }),
            ..default()
        }))
        .add_systems(Update, orbit_camera);
        if let Some(path) = std::env::var_os("REACH_SCREENSHOT") {
            app.insert_resource(WindowShot {
                path: PathBuf::from(path),
                done_at: None,
                requested: false,
            })
            .add_systems(Last, window_screenshot);
        }
        #[cfg(feature = "egui")]
        app.add_plugins(panel::PanelPlugin);
    }
    app.add_plugins((
        spec.plugin,
        ReachDebugPlugin::default(),
        CharacterRigPlugin,
        bevy::diagnostic::FrameTimeDiagnosticsPlugin::default(),
    ))
    .insert_resource(ReachTally {
        expected: spec.expected_reaches,
        ..default()
    })
    .insert_resource(ClearColor(Color::srgb(0.78, 0.82, 0.88)))
    .insert_resource(CameraSpec(spec.camera.0, spec.camera.1))
    .add_systems(Startup, (spawn_camera_and_lights, spawn_floor))
    .add_systems(
        Update,
        (
            count_reaches,
            diagnose_failures,
            advance_goal_sequences,
            seat_characters,
            show_goal_markers,
        ),
    );
    app
}

fn render_target_image(size: UVec2) -> Image {
    let mut image = Image::new_fill(
        Extent3d {
            width: size.x,
            height: size.y,
            depth_or_array_layers: 1,
        },
        TextureDimension::D2,
        &[0, 0, 0, 255],
        TextureFormat::Rgba8UnormSrgb,
        default(),
    );
    image.texture_descriptor.usage = TextureUsages::TEXTURE_BINDING
        | TextureUsages::COPY_SRC
        | TextureUsages::COPY_DST
        | TextureUsages::RENDER_ATTACHMENT;
    image
}

#[derive(Resource)]
struct CameraSpec(Vec3, Vec3);

/// The example's camera; in windowed runs the right mouse button orbits it and the wheel
/// zooms.
#[derive(Component)]
pub struct OrbitCamera {
    /// The point orbited.
    pub focus: Vec3,
}

fn spawn_camera_and_lights(
    mut commands: Commands,
    spec: Res<CameraSpec>,
    headless: Option<Res<Headless>>,
) {
    let mut camera = commands.spawn((
        Camera3d::default(),
        Transform::from_translation(spec.0).looking_at(spec.1, Vec3::Y),
        OrbitCamera { focus: spec.1 },
        // Bevy's default tone mapping needs the `tonemapping_luts` feature.
        bevy::core_pipeline::tonemapping::Tonemapping::Reinhard,
    ));
    if let Some(h) = headless {
        // Headless runs render only the final frame: on a software rasteriser (lavapipe in
        // CI) drawing every frame costs most of the run, and nothing but the screenshot is
        // looked at. `headless_progress` switches the camera on.
        camera.insert((
            RenderTarget::Image(h.target.clone().into()),
            Camera {
                is_active: false,
                ..default()
            },
        ));
    }
    commands.spawn((
        DirectionalLight {
            illuminance: 9000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::from_xyz(2.0, 5.0, 3.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.insert_resource(GlobalAmbientLight {
        brightness: 500.0,
        ..default()
    });
}

fn spawn_floor(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(12.0, 12.0))),
        MeshMaterial3d(materials.add(Color::srgb(0.55, 0.52, 0.48))),
    ));
}

fn orbit_camera(
    buttons: Res<ButtonInput<MouseButton>>,
    motion: Res<AccumulatedMouseMotion>,
    scroll: Res<AccumulatedMouseScroll>,
    mut cameras: Query<(&mut Transform, &OrbitCamera)>,
) {
    for (mut transform, orbit) in &mut cameras {
        let mut offset = transform.translation - orbit.focus;
        if buttons.pressed(MouseButton::Right) && motion.delta != Vec2::ZERO {
            let yaw = Quat::from_rotation_y(-motion.delta.x * 0.005);
            let right = transform.right().as_vec3();
            let pitch = Quat::from_axis_angle(right, -motion.delta.y * 0.005);
            let turned = pitch * yaw * offset;
            // Keep away from the poles so `looking_at` stays well defined.
            if turned.normalize().y.abs() < 0.98 {
                offset = turned;
            } else {
                offset = yaw * offset;
            }
        }
        if scroll.delta.y != 0.0 {
            offset *= (1.0 - scroll.delta.y * 0.1).clamp(0.5, 1.5);
        }
        *transform =
            Transform::from_translation(orbit.focus + offset).looking_at(orbit.focus, Vec3::Y);
    }
}

/// Counts reaches for the exit code, logs failures.
fn count_reaches(
    mut tally: ResMut<ReachTally>,
    mut completed: MessageReader<ReachCompleted>,
    mut failed: MessageReader<ReachFailed>,
    states: Query<&ReachState>,
) {
    for c in completed.read() {
        tally.completed += 1;
        tally.characters_done.insert(c.entity);
        let stats = states.get(c.entity).map(|s| *s.stats()).unwrap_or_default();
        info!(
            "reach completed by {} ({}/{}): {} visited, {} solution nodes, {:.2} ms planning",
            c.entity,
            tally.completed,
            tally.expected,
            stats.visited_nodes,
            stats.solution_nodes,
            stats.elapsed.as_secs_f64() * 1e3
        );
    }
    for f in failed.read() {
        tally.failed += 1;
        warn!("reach failed for {}: {}", f.entity, f.reason);
        tally.last_failure = Some(f.reason.to_string());
    }
}

/// Headless runs: count frames, take the screenshot once the reaches are done (or at the
/// limit), then exit with the verdict.
fn headless_progress(
    mut commands: Commands,
    mut headless: ResMut<Headless>,
    tally: Res<ReachTally>,
    rigs: Query<Entity, With<ArmRig>>,
    mut exit: MessageWriter<AppExit>,
    mut cameras: Query<&mut Camera, With<OrbitCamera>>,
) {
    headless.frame += 1;
    let frame = headless.frame;
    let ok = tally.succeeded(rigs.iter());
    if headless.done_at.is_none() && ok {
        headless.done_at = Some(frame);
    }
    // A few frames after the last reach so the final posture is on screen.
    let finished = headless.done_at.is_some_and(|d| frame >= d + 8) || frame >= headless.frames;
    if !finished {
        return;
    }
    for mut camera in &mut cameras {
        camera.is_active = true;
    }
    let rendering_since = *headless.rendering_since.get_or_insert(frame);
    if let Some(path) = headless.screenshot.clone() {
        // Two rendered frames first, so that anything prepared on the first (shadow maps,
        // pipelines) is in the picture.
        if !headless.shot_requested && frame >= rendering_since + 2 {
            headless.shot_requested = true;
            let target = headless.target.clone();
            commands.spawn(Screenshot::image(target)).observe(
                move |shot: On<ScreenshotCaptured>, mut h: ResMut<Headless>| {
                    match shot.image.clone().try_into_dynamic() {
                        Ok(image) => match image.to_rgb8().save(&path) {
                            Ok(()) => info!("screenshot saved to {}", path.display()),
                            Err(e) => error!("cannot save {}: {e}", path.display()),
                        },
                        Err(e) => error!("cannot convert the screenshot: {e:?}"),
                    }
                    h.shot_saved = true;
                },
            );
        }
        // Screenshots arrive a few frames later; give up after 60.
        if !headless.shot_saved && frame < headless.frames.max(headless.done_at.unwrap_or(0)) + 60 {
            return;
        }
    }
    println!(
        "headless run: {} {}: {} of {} reaches completed by {} of {} characters, {} failed, {} frames{}",
        std::env::args().next().unwrap_or_default(),
        if ok { "succeeded" } else { "FAILED" },
        tally.completed,
        tally.expected,
        tally.characters_done.len(),
        rigs.iter().len(),
        tally.failed,
        frame,
        tally
            .last_failure
            .as_ref()
            .map(|f| format!(" (last failure: {f})"))
            .unwrap_or_default()
    );
    exit.write(if ok {
        AppExit::Success
    } else {
        AppExit::from_code(1)
    });
}

/// Spawns the generated humanoid at `transform` with a rig built from its skeleton.
pub fn spawn_humanoid(
    commands: &mut Commands,
    assets: &AssetServer,
    transform: Transform,
) -> Entity {
    commands
        .spawn((
            WorldAssetRoot(assets.load(GltfAssetLabel::Scene(0).from_asset(HUMANOID_ASSET_PATH))),
            transform,
            RigFromSkeleton::new(ArmSide::Right),
        ))
        .id()
}

/// The transform that places the humanoid (which faces +z, glTF's convention) into a scene
/// file converted to Bevy's frame: facing the file's +x (Bevy's −z), standing at the origin so
/// its right shoulder is where the shared scenes put the arm's shoulder, lowered by `drop`
/// metres (0.35 seats it with the shoulder at `desk.json`'s 1.05 m).
pub fn humanoid_in_scene_frame(drop: f32) -> Transform {
    Transform::from_xyz(0.0, -drop, 0.0).with_rotation(Quat::from_rotation_y(std::f32::consts::PI))
}

/// Seats a humanoid: thighs forward, shins down, once its skeleton has spawned.
#[derive(Component)]
pub struct Seated;

fn seat_characters(
    mut commands: Commands,
    roots: Query<Entity, With<Seated>>,
    children: Query<&Children>,
    mut bones: Query<(&Name, &mut Transform)>,
) {
    for root in &roots {
        let mut seated = false;
        for e in children.iter_descendants(root) {
            let Ok((name, mut t)) = bones.get_mut(e) else {
                continue;
            };
            // Leg bones point along their local +y (down) with local x to the character's
            // right (see `bone_rotation` in the generator): +90° about it swings the thigh
            // forward, −90° brings the shin back down.
            match name.as_str() {
                "thigh_r" | "thigh_l" => {
                    t.rotate_local_x(std::f32::consts::FRAC_PI_2);
                    seated = true;
                }
                "shin_r" | "shin_l" => t.rotate_local_x(-std::f32::consts::FRAC_PI_2),
                _ => {}
            }
        }
        if seated {
            commands.entity(root).remove::<Seated>();
        }
    }
}

/// A list of goals a character reaches one after another, pausing between them.
#[derive(Component, Clone, Debug)]
pub struct GoalSequence {
    /// Goal points (world).
    pub goals: Vec<Vec3>,
    /// Index of the goal being reached; `goals.len()` when done.
    pub current: usize,
    /// Start again after the last goal.
    pub repeat: bool,
    /// Seconds to wait after each reach.
    pub pause: f32,
    waiting: Option<f32>,
}

impl GoalSequence {
    /// Reach `goals` in order, once.
    pub fn new(goals: Vec<Vec3>) -> Self {
        Self {
            goals,
            current: 0,
            repeat: false,
            pause: 0.5,
            waiting: None,
        }
    }

    /// Builder: start over after the last goal.
    pub fn repeating(mut self) -> Self {
        self.repeat = true;
        self
    }
}

/// A visible goal marker (orange sphere) for a character's sequence.
#[derive(Component)]
pub struct GoalMarker {
    /// The character.
    pub character: Entity,
    /// Index into its sequence.
    pub index: usize,
}

fn advance_goal_sequences(
    mut commands: Commands,
    time: Res<Time>,
    mut completed: MessageReader<ReachCompleted>,
    mut sequences: Query<(Entity, &mut GoalSequence, Has<ArmRig>, Has<ReachGoal>)>,
) {
    let done: Vec<Entity> = completed.read().map(|c| c.entity).collect();
    for (entity, mut seq, has_rig, has_goal) in &mut sequences {
        if !has_rig {
            continue;
        }
        if done.contains(&entity) {
            seq.waiting = Some(seq.pause);
        }
        if let Some(w) = seq.waiting.as_mut() {
            *w -= time.delta_secs();
            if *w > 0.0 {
                continue;
            }
            seq.waiting = None;
            seq.current += 1;
            if seq.current >= seq.goals.len() && seq.repeat {
                seq.current = 0;
            }
        } else if has_goal {
            continue;
        }
        if let Some(goal) = seq.goals.get(seq.current) {
            commands
                .entity(entity)
                .insert(ReachGoal::point(*goal).with_tolerance(0.02));
        }
    }
}

fn show_goal_markers(
    sequences: Query<&GoalSequence>,
    mut markers: Query<(&GoalMarker, &mut MeshMaterial3d<StandardMaterial>)>,
    palette: Option<Res<MarkerPalette>>,
) {
    let Some(palette) = palette else {
        return;
    };
    for (marker, mut material) in &mut markers {
        let Ok(seq) = sequences.get(marker.character) else {
            continue;
        };
        let wanted = match marker.index.cmp(&seq.current) {
            std::cmp::Ordering::Less => &palette.done,
            std::cmp::Ordering::Equal => &palette.active,
            std::cmp::Ordering::Greater => &palette.waiting,
        };
        if material.0 != *wanted {
            material.0 = wanted.clone();
        }
    }
}

/// Materials of the goal markers: reached, current, still to come.
#[derive(Resource)]
pub struct MarkerPalette {
    done: Handle<StandardMaterial>,
    active: Handle<StandardMaterial>,
    waiting: Handle<StandardMaterial>,
    mesh: Handle<Mesh>,
}

/// Spawns orange spheres at a sequence's goals.
pub fn spawn_goal_markers(
    commands: &mut Commands,
    meshes: &mut Assets<Mesh>,
    materials: &mut Assets<StandardMaterial>,
    character: Entity,
    goals: &[Vec3],
) {
    let palette = MarkerPalette {
        done: materials.add(Color::srgb(0.55, 0.45, 0.35)),
        active: materials.add(StandardMaterial {
            base_color: Color::srgb(1.0, 0.45, 0.0),
            emissive: LinearRgba::rgb(0.6, 0.2, 0.0),
            ..default()
        }),
        waiting: materials.add(Color::srgb(1.0, 0.6, 0.25)),
        mesh: meshes.add(Sphere::new(0.03).mesh().uv(16, 8)),
    };
    for (index, goal) in goals.iter().enumerate() {
        commands.spawn((
            Mesh3d(palette.mesh.clone()),
            MeshMaterial3d(palette.waiting.clone()),
            Transform::from_translation(*goal),
            GoalMarker { character, index },
        ));
    }
    commands.insert_resource(palette);
}

/// Spawns a scene file's environment obstacles in Bevy's frame, visible and as [`Obstacle`]s.
/// Body obstacles are skipped: the humanoid brings its own torso and head.
pub fn spawn_scene_obstacles(
    commands: &mut Commands,
    meshes: &mut Assets<Mesh>,
    materials: &mut Assets<StandardMaterial>,
    scene: &SceneFile,
    colour: impl Fn(&str) -> Color,
) -> Vec<Entity> {
    let collision = scene.collision_scene(SceneFrame::Bevy);
    let mut spawned = Vec::new();
    for (_, obstacle) in collision.iter() {
        if obstacle.kind == ObstacleKind::Body {
            continue;
        }
        let mesh = match &obstacle.shape {
            ObstacleShape::Box { half_extents } => Cuboid::from_size(*half_extents * 2.0).into(),
            ObstacleShape::Sphere { radius } => Sphere::new(*radius).mesh().uv(24, 12),
            ObstacleShape::Mesh(tri) => triangle_mesh_to_render_mesh(tri),
        };
        let id = commands
            .spawn((
                Mesh3d(meshes.add(mesh)),
                MeshMaterial3d(materials.add(StandardMaterial {
                    base_color: colour(&obstacle.name),
                    perceptual_roughness: 0.8,
                    ..default()
                })),
                Transform::from_translation(obstacle.translation).with_rotation(obstacle.rotation),
                Obstacle::shape(obstacle.shape.clone()),
                Name::new(obstacle.name.clone()),
            ))
            .id();
        spawned.push(id);
    }
    spawned
}

/// A flat-shaded render mesh of a collision triangle mesh.
pub fn triangle_mesh_to_render_mesh(tri: &bevy_reach::collision::TriangleMesh) -> Mesh {
    let v = tri.vertices();
    let mut positions = Vec::with_capacity(tri.triangles().len() * 3);
    for t in tri.triangles() {
        for &i in t {
            positions.push(v[i as usize].to_array());
        }
    }
    let mut mesh = Mesh::new(
        bevy::mesh::PrimitiveTopology::TriangleList,
        bevy::asset::RenderAssetUsages::default(),
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, positions);
    mesh.compute_flat_normals();
    mesh
}

/// A point of a scene file (file frame) in Bevy's frame.
pub fn to_bevy(p: bevy::math::DVec3) -> Vec3 {
    SceneFile::point_to(SceneFrame::Bevy, p).as_vec3()
}

/// Whether the example runs headless.
pub fn is_headless(world: &World) -> bool {
    world.contains_resource::<Headless>()
}

/// On a failed reach, logs what the planner saw: the measured arm, its posture, the goal, and
/// every obstacle's exact clearance to the posture's capsules (so a body obstacle that traps
/// the arm is named, not guessed).
fn diagnose_failures(
    mut failed: MessageReader<ReachFailed>,
    planners: Query<(&ArmPlanner, Option<&ReachGoal>)>,
    world: Res<ReachCollisionWorld>,
) {
    use bevy_reach::collision::{ArmCapsules, CollisionScene, ExactBackend};
    for f in failed.read() {
        let Ok((planner, goal)) = planners.get(f.entity) else {
            continue;
        };
        let Some(model) = planner.model() else {
            continue;
        };
        let q = planner.posture();
        let pose = model.forward(&q);
        warn!(
            "diagnose {}: shoulder {:?} frame {:?} lengths {:.3}/{:.3}/{:.3} r {:.3}; rest {:?}; posture {:?}; elbow {:?} wrist {:?} tip {:?}; goal {:?}",
            f.entity,
            model.shoulder,
            model.frame,
            model.upper_arm,
            model.forearm,
            model.hand,
            model.link_radius,
            planner.rest_posture(),
            q,
            pose.elbow,
            pose.wrist,
            pose.hand_tip,
            goal.map(|g| &g.target),
        );
        let capsules = ArmCapsules::from_pose(&pose, model.link_radius);
        for (_, obstacle) in world.scene().iter() {
            let single = ExactBackend::new(CollisionScene::from_obstacles([obstacle.clone()]));
            warn!(
                "  {:<24} {:?} at {:?}: clearance {:.4} m",
                obstacle.name,
                obstacle.kind,
                obstacle.translation,
                single.clearance(&capsules)
            );
        }
    }
}

/// Windowed runs with `REACH_SCREENSHOT`: a picture of the whole window, panel included, once
/// the reaches are done; then the app exits with the run's verdict.
#[derive(Resource)]
struct WindowShot {
    path: PathBuf,
    done_at: Option<Duration>,
    requested: bool,
}

fn window_screenshot(
    mut commands: Commands,
    mut shot: ResMut<WindowShot>,
    time: Res<Time<Real>>,
    tally: Res<ReachTally>,
    rigs: Query<Entity, With<ArmRig>>,
) {
    if shot.done_at.is_none() && tally.succeeded(rigs.iter()) {
        shot.done_at = Some(time.elapsed());
    }
    // A second after the last reach, so the panel's statistics are up to date.
    let Some(done) = shot.done_at else {
        return;
    };
    if shot.requested || time.elapsed() < done + Duration::from_secs(1) {
        return;
    }
    shot.requested = true;
    let path = shot.path.clone();
    commands.spawn(Screenshot::primary_window()).observe(
        move |captured: On<ScreenshotCaptured>, mut exit: MessageWriter<AppExit>| {
            match captured.image.clone().try_into_dynamic() {
                Ok(image) => match image.to_rgb8().save(&path) {
                    Ok(()) => info!("screenshot saved to {}", path.display()),
                    Err(e) => error!("cannot save {}: {e}", path.display()),
                },
                Err(e) => error!("cannot convert the screenshot: {e:?}"),
            }
            exit.write(AppExit::Success);
        },
    );
}
