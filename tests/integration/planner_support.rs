//! Shared helpers of the planner tests: scene loading, the exact-backend oracle, a delayed
//! (GPU-like) backend and seeded random scenes.

use bevy::math::{DVec3, Quat, Vec3};
use bevy_reach::arm::{ArmModel, ArmPosture, IkGoal};
use bevy_reach::collision::accuracy::random_posture;
use bevy_reach::collision::{
    ArmCapsules, CheckId, CheckStats, CollisionBackend, CollisionScene, CollisionVerdict,
    DepthBackend, DepthSettings, ExactBackend, KindFilter, Obstacle, ObstacleKind, ObstacleShape,
};
use bevy_reach::planner::{
    Plan, PlanStats, PlanStatus, PlannerConfig, ReachPlanner, ReachTarget, StepBudget,
};
use bevy_reach::random::SplitMix64;
use bevy_reach::scene::random_arm::random_arm_scene;
use bevy_reach::scene::{SceneFile, SceneFrame};

/// `config` with a time limit for debug builds: tests pin behaviour, benchmarks pin speed.
pub fn untimed(config: PlannerConfig) -> PlannerConfig {
    config.with_time_limit(std::time::Duration::from_secs(60))
}

/// One reach task.
#[derive(Clone)]
pub struct Task {
    pub name: String,
    pub model: ArmModel,
    pub scene: CollisionScene,
    pub start: ArmPosture,
    pub target: ReachTarget,
}

pub fn scene_path(name: &str) -> String {
    format!(
        "{}/../shared/scenes/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    )
}

/// A shared scene, in the file's frame.
pub fn shared_task(name: &str) -> Task {
    scene_file_task(name, &scene_path(name))
}

/// One of the crate's own scene files under `assets/scenes/` (`relative` without `.json`),
/// in the file's frame.
pub fn asset_task(relative: &str) -> Task {
    let path = format!(
        "{}/assets/scenes/{relative}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    scene_file_task(relative, &path)
}

fn scene_file_task(name: &str, path: &str) -> Task {
    let file = SceneFile::load(path).unwrap_or_else(|e| panic!("{path} loads: {e}"));
    file_task(name, &file)
}

/// A scene file's task, in the file's frame.
fn file_task(name: &str, file: &SceneFile) -> Task {
    Task {
        name: name.to_string(),
        model: file.arm_model(SceneFrame::File),
        scene: file.collision_scene(SceneFrame::File),
        start: file.start,
        target: ReachTarget {
            position: file.goal.wrist_position,
            orientation: file.goal.orientation,
            tolerance: file.goal.tolerance,
        },
    }
}

/// Exact clearance of one posture at the model's real radius.
pub fn clearance(oracle: &ExactBackend, model: &ArmModel, q: &ArmPosture) -> f32 {
    oracle.clearance(&ArmCapsules::from_pose(
        &model.forward(q),
        model.link_radius,
    ))
}

/// The oracle: the plan starts at `start`, stays within the joint limits, never changes a
/// joint by more than `max_joint_step` between waypoints, is free along the whole
/// interpolated motion (sampled at ≤ 0.01 rad) at the real radius, and ends on the target.
pub fn assert_plan_valid(
    what: &str,
    model: &ArmModel,
    scene: &CollisionScene,
    start: &ArmPosture,
    target: &ReachTarget,
    plan: &Plan,
    max_joint_step: f64,
) {
    let oracle = ExactBackend::new(scene.clone());
    let first = plan.waypoints.first().expect("plan has waypoints");
    assert!(
        first.max_abs_diff(start) < 1e-9,
        "{what}: plan does not start at the start"
    );
    for (i, w) in plan.waypoints.iter().enumerate() {
        assert!(
            model.within_limits(w, 1e-9),
            "{what}: waypoint {i} breaks a limit: {w:?}"
        );
    }
    for (i, pair) in plan.waypoints.windows(2).enumerate() {
        let d = pair[0].max_abs_diff(&pair[1]);
        assert!(
            d <= max_joint_step + 1e-9,
            "{what}: joint jump {d} > {max_joint_step} at waypoint {i}"
        );
    }
    let mut worst = f32::INFINITY;
    for q in plan.sample(0.01) {
        worst = worst.min(clearance(&oracle, model, &q));
    }
    assert!(
        worst >= 0.0,
        "{what}: the executed motion penetrates by {}",
        -worst
    );
    let end = model.forward(plan.waypoints.last().unwrap());
    let miss = end.wrist.distance(target.position);
    assert!(
        miss <= target.tolerance + 1e-9,
        "{what}: ends {miss} m from the goal"
    );
    if let Some(orientation) = target.orientation {
        let off = end.hand_rotation.angle_between(orientation.normalize());
        assert!(
            off < 1e-6,
            "{what}: ends with the hand {off} rad off its goal"
        );
    }
}

/// [`assert_plan_valid`] for `task`'s own arm, scene, start and target.
pub fn assert_task_plan_valid(what: &str, task: &Task, plan: &Plan, max_joint_step: f64) {
    assert_plan_valid(
        what,
        &task.model,
        &task.scene,
        &task.start,
        &task.target,
        plan,
        max_joint_step,
    );
}

/// Worst exact clearance (real radius) of the executed motion.
pub fn worst_clearance(model: &ArmModel, scene: &CollisionScene, plan: &Plan) -> f32 {
    let oracle = ExactBackend::new(scene.clone());
    plan.sample(0.01)
        .iter()
        .map(|q| clearance(&oracle, model, q))
        .fold(f32::INFINITY, f32::min)
}

/// A backend that answers like `inner` but only after `delay` calls of [`Delayed::tick`]
/// (alternating `delay` and `delay + 1`), like a GPU readback a few frames late.
pub struct Delayed<B: CollisionBackend> {
    pub inner: B,
    delay: u64,
    tick: u64,
    pending: Vec<(u64, CheckId, CollisionVerdict)>,
    next_id: u64,
    flip: bool,
    scratch: Vec<(CheckId, CollisionVerdict)>,
    /// Each `collect` is a tick ([`Delayed::ticking`]).
    ticks_on_collect: bool,
}

impl<B: CollisionBackend> Delayed<B> {
    pub fn new(inner: B, delay: u64) -> Self {
        Self {
            inner,
            delay,
            tick: 0,
            pending: Vec::new(),
            next_id: 0,
            flip: false,
            scratch: Vec::new(),
            ticks_on_collect: false,
        }
    }

    /// One frame passes.
    pub fn tick(&mut self) {
        self.tick += 1;
    }

    /// Builder: every `collect` call is a tick of its own, for callers that never call
    /// [`Delayed::tick`] (the plugin).
    pub fn ticking(mut self) -> Self {
        self.ticks_on_collect = true;
        self
    }
}

/// One of the CPU backends on `scene`: the depth maps (default settings) or exact geometry.
pub fn cpu_backend(scene: &CollisionScene, depth: bool) -> Box<dyn CollisionBackend> {
    if depth {
        Box::new(DepthBackend::new(scene.clone(), DepthSettings::default()))
    } else {
        Box::new(ExactBackend::new(scene.clone()))
    }
}

/// Plans `task`, checks the found plan with the exact oracle, returns the statistics.
pub fn plan_checked(
    task: &Task,
    config: PlannerConfig,
    backend: &mut dyn CollisionBackend,
) -> PlanStats {
    let what = format!("{} / {:?} / {}", task.name, config.mode, backend.name());
    let (plan, stats) = plan_found(task, config, backend);
    assert_task_plan_valid(&what, task, &plan, config.max_joint_step);
    stats
}

/// Plans `task` with `config` (untimed) on `backend`, expecting a path: the plan and the
/// statistics, for tests that compare two settings (the oracle is theirs to ask).
pub fn plan_found(
    task: &Task,
    config: PlannerConfig,
    backend: &mut dyn CollisionBackend,
) -> (Plan, PlanStats) {
    let what = format!("{} / {:?} / {}", task.name, config.mode, backend.name());
    let mut planner = ReachPlanner::new(task.model.clone(), untimed(config));
    planner.begin(task.start, task.target);
    let plan = match planner.run_to_end(backend) {
        Ok(plan) => plan.clone(),
        Err(e) => panic!("{what}: planning failed: {e} ({:?})", planner.stats()),
    };
    assert_eq!(planner.status(), &PlanStatus::Found, "{what}");
    (plan, *planner.stats())
}

/// Steps `planner` a frame at a time, with `budget` per step, until it is no longer
/// searching, checking each frame that it never keeps more checks in flight than its
/// `max_in_flight`; the frames it took. Panics after `max_frames`.
pub fn step_until_done<B: CollisionBackend>(
    planner: &mut ReachPlanner,
    backend: &mut Delayed<B>,
    budget: StepBudget,
    max_frames: usize,
    what: &str,
) -> usize {
    let mut frames = 0;
    while planner.step(backend, budget) == &PlanStatus::Searching {
        // The planner keeps a batch in flight without ever blocking on it.
        assert!(
            backend.in_flight() <= planner.config().max_in_flight,
            "{what}"
        );
        backend.tick();
        frames += 1;
        assert!(frames < max_frames, "{what}: never finishes");
    }
    frames
}

impl<B: CollisionBackend> CollisionBackend for Delayed<B> {
    fn name(&self) -> &str {
        "delayed"
    }

    fn submit(&mut self, capsules: &ArmCapsules) -> CheckId {
        let inner_id = self.inner.submit(capsules);
        self.scratch.clear();
        self.inner.collect(&mut self.scratch);
        let verdict = self
            .scratch
            .iter()
            .find(|(i, _)| *i == inner_id)
            .map(|(_, v)| *v)
            .expect("inner backend is synchronous");
        let id = CheckId(self.next_id);
        self.next_id += 1;
        self.flip = !self.flip;
        let ready = self.tick + self.delay + self.flip as u64;
        self.pending.push((ready, id, verdict));
        id
    }

    fn collect(&mut self, verdicts: &mut Vec<(CheckId, CollisionVerdict)>) {
        if self.ticks_on_collect {
            self.tick += 1;
        }
        let tick = self.tick;
        self.pending.retain(|(ready, id, v)| {
            if *ready <= tick {
                verdicts.push((*id, *v));
                false
            } else {
                true
            }
        });
    }

    fn in_flight(&self) -> usize {
        self.pending.len()
    }

    fn scene(&self) -> &CollisionScene {
        self.inner.scene()
    }

    fn scene_mut(&mut self) -> &mut CollisionScene {
        self.inner.scene_mut()
    }

    fn is_synchronous(&self) -> bool {
        false
    }

    fn exact_geometry_filter(&self) -> Option<KindFilter> {
        self.inner.exact_geometry_filter()
    }

    /// Forwarded, so that the asynchronous tests run with wrist culling as a GPU backend does.
    fn ball_blocked(&self, centre: Vec3, radius: f32) -> bool {
        self.inner.ball_blocked(centre, radius)
    }

    /// Forwarded too: the goal connections and sight tests then see what a GPU backend's do.
    fn capsule_blocked(&self, a: Vec3, b: Vec3, radius: f32) -> bool {
        self.inner.capsule_blocked(a, b, radius)
    }

    /// Forwarded: the motion checks then prove intervals as with the backend itself.
    fn hull_clear(&self, points: &[Vec3; 4], radius: f32) -> bool {
        self.inner.hull_clear(points, radius)
    }

    fn stats(&self) -> CheckStats {
        self.inner.stats()
    }

    fn reset_stats(&mut self) {
        self.inner.reset_stats();
    }
}

/// A seeded random task on the cube scene's arm and torso: a free random start, a goal at the
/// wrist of a free random posture, and random boxes and spheres placed so that they cover
/// neither (each keeps 2 cm off both postures).
pub fn random_task(seed: u64, obstacles: usize) -> Task {
    let base = shared_task("cube");
    let model = base.model.clone();
    let mut rng = SplitMix64::new(seed);
    let mut scene = CollisionScene::new();
    for (_, o) in base.scene.iter() {
        if o.kind == ObstacleKind::Body {
            scene.insert(o.clone());
        }
    }
    let free = |scene: &CollisionScene, q: &ArmPosture, extra: f64| {
        let oracle = ExactBackend::new(scene.clone());
        oracle.clearance(&ArmCapsules::from_pose(
            &model.forward(q),
            model.link_radius,
        )) as f64
            >= extra
    };
    let pick = |rng: &mut SplitMix64, scene: &CollisionScene| loop {
        let q = random_posture(&model, rng);
        // Keep the wrist in front of the body, where reaches happen.
        if free(scene, &q, 0.03) && model.wrist_position(&q).x > 0.1 {
            break q;
        }
    };
    let start = pick(&mut rng, &scene);
    // The goal is a point, so what must stay free is a posture the planner itself tries there:
    // its IK's natural solution from the start (the first of its goal postures). A random
    // posture's own hand angles, kept free instead, left one seed in 400 whose every tried
    // goal posture collided (`GoalInCollision`, a correct report, not a search failure).
    let goal_posture = loop {
        let q = pick(&mut rng, &scene);
        let wrist = model.wrist_position(&q);
        if wrist.distance(model.wrist_position(&start)) <= 0.3 {
            continue;
        }
        if let Ok(natural) = model.solve_ik(&IkGoal::Position(wrist), Some(&start))
            && free(&scene, &natural, 0.03)
        {
            break natural;
        }
    };
    let (a, b) = (
        model.wrist_position(&start),
        model.wrist_position(&goal_posture),
    );
    let mut placed = 0;
    let mut tries = 0;
    while placed < obstacles && tries < 500 {
        tries += 1;
        // Around the straight wrist path, so the obstacles are in the way.
        let t = rng.range(0.2, 0.8);
        let centre = a.lerp(b, t)
            + DVec3::new(
                rng.range(-0.12, 0.12),
                rng.range(-0.12, 0.12),
                rng.range(-0.12, 0.12),
            );
        let shape = if rng.next_f64() < 0.5 {
            ObstacleShape::Box {
                half_extents: Vec3::new(
                    rng.range(0.02, 0.08) as f32,
                    rng.range(0.02, 0.08) as f32,
                    rng.range(0.02, 0.08) as f32,
                ),
            }
        } else {
            ObstacleShape::Sphere {
                radius: rng.range(0.02, 0.07) as f32,
            }
        };
        let obstacle = Obstacle::shape(shape)
            .with_name(format!("random{placed}"))
            .with_translation(centre.as_vec3())
            .with_rotation(Quat::from_rotation_z(rng.range(0.0, 3.0) as f32));
        let mut trial = scene.clone();
        trial.insert(obstacle.clone());
        if free(&trial, &start, 0.02) && free(&trial, &goal_posture, 0.02) {
            scene.insert(obstacle);
            placed += 1;
        }
    }
    Task {
        name: format!("random seed {seed}"),
        model,
        scene,
        start,
        target: ReachTarget::point(b),
    }
}

/// [`random_arm_scene`]'s task of `seed`: an arm unlike the shared scenes' among random
/// obstacles, as other scene files may hold.
pub fn random_arm_task(seed: u64) -> Task {
    file_task(&format!("random arm {seed}"), &random_arm_scene(seed))
}

/// The desk scene's arm and torso among `boards` (name, centre, half extents; axis-aligned),
/// reaching from the desk's start to `goal`.
pub fn boards_task(name: &str, boards: &[(&str, [f32; 3], [f32; 3])], goal: DVec3) -> Task {
    let base = shared_task("desk");
    let mut scene = CollisionScene::new();
    for (_, o) in base.scene.iter() {
        if o.kind == ObstacleKind::Body {
            scene.insert(o.clone());
        }
    }
    for (name, centre, half) in boards {
        scene.insert(
            Obstacle::cuboid(Vec3::from(*half))
                .with_name(*name)
                .with_translation(Vec3::from(*centre)),
        );
    }
    Task {
        name: name.to_string(),
        model: base.model,
        scene,
        start: base.start,
        target: ReachTarget::point(goal),
    }
}

/// A board just beyond a random point goal, roughly across the line from the shoulder, and up
/// to two small boxes near it (clear of the goal and of the starting arm), around the desk
/// scene's arm: the straight hand usually goes
/// through the board, so the goal is reached with the hand turned, or not at all.
pub fn random_board_task(seed: u64) -> Task {
    let mut rng = SplitMix64::new(seed);
    let shoulder = DVec3::new(0.0, -0.2, 1.05);
    let mut task = boards_task(&format!("random board {seed}"), &[], DVec3::ZERO);
    // Whether `obstacle` keeps 3 cm from the arm as it starts.
    let clear_of_start = |task: &Task, obstacle: &Obstacle| {
        let mut alone = CollisionScene::new();
        alone.insert(obstacle.clone());
        clearance(&ExactBackend::new(alone), &task.model, &task.start) >= 0.03
    };
    let (goal, board) = loop {
        let direction = DVec3::new(
            rng.range(0.1, 1.0),
            rng.range(-1.0, 0.3),
            rng.range(-0.6, 0.9),
        )
        .normalize();
        let goal = shoulder + rng.range(0.3, 0.5) * direction;
        let normal = (direction
            + DVec3::new(
                rng.range(-0.4, 0.4),
                rng.range(-0.4, 0.4),
                rng.range(-0.4, 0.4),
            ))
        .normalize();
        let board = Obstacle::cuboid(Vec3::new(
            rng.range(0.08, 0.3) as f32,
            rng.range(0.08, 0.3) as f32,
            0.01,
        ))
        .with_name("board")
        .with_translation((goal + rng.range(0.09, 0.14) * normal).as_vec3())
        .with_rotation(Quat::from_rotation_arc(Vec3::Z, normal.as_vec3()));
        if goal.x >= 0.12 && clear_of_start(&task, &board) {
            break (goal, board);
        }
    };
    task.target = ReachTarget::point(goal);
    task.scene.insert(board);
    for k in 0..(rng.next_u64() % 3) {
        let centre = goal
            + DVec3::new(
                rng.range(-0.3, 0.3),
                rng.range(-0.3, 0.3),
                rng.range(-0.3, 0.3),
            );
        let clutter = Obstacle::cuboid(Vec3::new(
            rng.range(0.03, 0.1) as f32,
            rng.range(0.03, 0.1) as f32,
            rng.range(0.03, 0.1) as f32,
        ))
        .with_name(format!("clutter {k}"))
        .with_translation(centre.as_vec3());
        if centre.distance(goal) >= 0.2 && clear_of_start(&task, &clutter) {
            task.scene.insert(clutter);
        }
    }
    task
}

/// An open shelf before the desk scene's arm, whose middle compartment (18 cm high, 30 cm
/// deep) holds the goal, 12 cm in: with the hand straight along the forearm, as the start
/// holds it, the hand tip would go through the back board, so every goal posture with the
/// start's hand collides.
pub fn shelf_task() -> Task {
    let x = 0.45;
    boards_task(
        "shelf",
        &[
            ("board_low", [x, -0.2, 0.85], [0.15, 0.3, 0.01]),
            ("board_mid", [x, -0.2, 1.05], [0.15, 0.3, 0.01]),
            ("board_top", [x, -0.2, 1.25], [0.15, 0.3, 0.01]),
            ("back", [x + 0.15, -0.2, 1.05], [0.01, 0.3, 0.25]),
            ("side_left", [x, 0.1, 1.05], [0.15, 0.01, 0.25]),
            ("side_right", [x, -0.5, 1.05], [0.15, 0.01, 0.25]),
        ],
        DVec3::new(0.42, -0.25, 0.95),
    )
}

/// A board overhead, the goal 10 cm under it: the straight hand, pointing up there, would go
/// through the board.
pub fn overhead_board_task() -> Task {
    boards_task(
        "overhead board",
        &[("board", [0.35, -0.25, 1.55], [0.15, 0.3, 0.01])],
        DVec3::new(0.30, -0.3, 1.45),
    )
}
