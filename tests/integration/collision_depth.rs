//! The software depth-map backend: link maps, detection, the blind-zone fix, the fused
//! compare-while-drawing path against a classic z-buffer, and statistics.

use std::sync::Arc;

use bevy::math::{Quat, Vec3};
use bevy_reach::collision::depth::blind_zone_fraction;
use bevy_reach::collision::{
    ArmCapsules, ArmLink, CollisionBackend, CollisionScene, DepthBackend, DepthSettings,
    LinkDepthMap, LinkSegment, LinkView, Obstacle, SPHERE_SUBDIVISIONS, TriangleMesh, box_mesh,
    circumscribed_icosphere, icosphere,
};
use bevy_reach::random::SplitMix64;

fn sphere(center: Vec3, radius: f32) -> Obstacle {
    Obstacle::sphere(radius)
        .with_name("ball")
        .with_translation(center)
}

fn cuboid(center: Vec3, half: Vec3, rotation: Quat) -> Obstacle {
    Obstacle::cuboid(half)
        .with_name("box")
        .with_translation(center)
        .with_rotation(rotation)
}

/// An L-shaped arm: upper arm down −z, forearm along +x, hand along +x.
pub fn arm() -> ArmCapsules {
    let s = Vec3::ZERO;
    let e = Vec3::new(0.0, 0.0, -0.3);
    let w = e + Vec3::new(0.27, 0.0, 0.0);
    let h = w + Vec3::new(0.19, 0.0, 0.0);
    ArmCapsules {
        links: [
            LinkSegment { start: s, end: e },
            LinkSegment { start: e, end: w },
            LinkSegment { start: w, end: h },
        ],
        radius: 0.045,
    }
}

#[test]
fn link_map_is_the_capsule_interior_surface() {
    let (l, r) = (0.3, 0.045);
    let map = LinkDepthMap::new(l, r, 100, 45f32.to_radians(), 0.0);
    // Near the centre the ray leaves through the far cap, just short of its tip.
    let c = map.depth(50, 50);
    assert!(c > l + r - 1e-3 && c <= l + r, "centre {c}");
    // At a corner the ray leaves through the cylinder wall: lateral distance r.
    let t = (22.5f32.to_radians()).tan() * (99.5 / 50.0 - 1.0);
    let corner = map.depth(99, 99);
    assert!(
        (corner * t * 2f32.sqrt() - r).abs() < 1e-5,
        "corner {corner}"
    );
    // Symmetric under the capsule's symmetry (roll does not matter).
    assert!((map.depth(10, 30) - map.depth(30, 10)).abs() < 1e-6);
    assert!((map.depth(10, 30) - map.depth(89, 69)).abs() < 1e-6);
}

#[test]
fn penetrating_obstacles_are_found_on_the_right_link_and_clear_ones_are_not() {
    let settings = DepthSettings::default();
    // A ball poking 1 cm into the middle of the forearm from above.
    let mid = Vec3::new(0.135, 0.0, -0.3);
    let mut d = DepthBackend::new(
        CollisionScene::from_obstacles([sphere(
            mid + Vec3::new(0.0, 0.0, 0.045 + 0.03 - 0.01),
            0.03,
        )]),
        settings,
    );
    let v = d.check_now(&arm()).unwrap();
    assert!(v.colliding);
    assert_eq!(v.link, Some(ArmLink::Forearm));
    // The same ball 5 mm clear.
    let mut d = DepthBackend::new(
        CollisionScene::from_obstacles([sphere(
            mid + Vec3::new(0.0, 0.0, 0.045 + 0.03 + 0.005),
            0.03,
        )]),
        settings,
    );
    assert!(!d.check_now(&arm()).unwrap().colliding);
    // A big box swallowing the hand's tip (the box's faces cut through the hand).
    let mut d = DepthBackend::new(
        CollisionScene::from_obstacles([cuboid(
            Vec3::new(0.5, 0.0, -0.3),
            Vec3::splat(0.05),
            Quat::from_rotation_z(0.3),
        )]),
        settings,
    );
    assert_eq!(d.check(&arm()).link, Some(ArmLink::Hand));
}

/// A slab `2·length` long under [`arm`]'s forearm, its top `gap` below the forearm's surface
/// (negative: into it).
pub fn slab_under_the_forearm(length: f32, gap: f32) -> Obstacle {
    let top = -0.3 - 0.045 - gap;
    cuboid(
        Vec3::new(0.1, 0.0, top - 0.05),
        Vec3::new(length, 0.02, 0.05),
        Quat::from_rotation_z(0.2),
    )
}

#[test]
fn a_box_far_larger_than_the_scene_is_seen_where_its_face_is() {
    // A slab 2·10⁹ m long under the forearm: its faces' edges run from far behind the camera
    // to far ahead, and where they cross the near plane was interpolated metres off in `f32`
    // (a shared scene with its torso stretched so was planned 7 cm into it).
    let settings = DepthSettings::default();
    for (gap, colliding) in [(-0.01, true), (-0.002, true), (0.004, false)] {
        for length in [1.0, 1e9] {
            let slab = slab_under_the_forearm(length, gap);
            let mut d = DepthBackend::new(CollisionScene::from_obstacles([slab]), settings);
            let v = d.check_now(&arm()).unwrap();
            assert_eq!(v.colliding, colliding, "gap {gap}, length {length}: {v:?}");
        }
    }
}

#[test]
fn paper_setup_misses_the_blind_zone_and_the_fix_sees_it() {
    // A small ball poking 8 mm into the forearm from below, 7 cm past the elbow: outside the
    // 45° cone of the forearm camera at the elbow, and clear of the upper arm.
    let p = Vec3::new(0.07, 0.0, -0.3 - 0.045 - 0.01 + 0.008);
    let scene = CollisionScene::from_obstacles([sphere(p, 0.01)]);
    let mut paper = DepthBackend::new(scene.clone(), DepthSettings::paper());
    assert!(!paper.check(&arm()).colliding);
    let mut fixed = DepthBackend::new(scene, DepthSettings::default());
    assert!(fixed.check(&arm()).colliding);

    let s = DepthSettings::default();
    for length in [0.30, 0.27, 0.19] {
        let before = blind_zone_fraction(length, 0.045, &DepthSettings::paper(), 100_000);
        let after = blind_zone_fraction(length, 0.045, &s, 100_000);
        assert!(before > 0.2, "paper blind zone {before} for {length}");
        assert!(after < 0.002, "fixed blind zone {after} for {length}");
    }
}

/// A hand 0.157 m long at 6.9 cm (a 5.9 cm link with the planner's 1 cm margin) along +x from
/// the origin, the other links well away: at a 45° field of view each of its two views saw
/// its whole cross-section only from 12.7 cm past its camera's joint on, so its middle went
/// unseen (session 22's generated arm 5079).
pub fn short_thick_hand() -> ArmCapsules {
    ArmCapsules {
        links: [
            LinkSegment {
                start: Vec3::new(-0.4, 0.0, 0.3),
                end: Vec3::new(-0.3, 0.0, 0.15),
            },
            LinkSegment {
                start: Vec3::new(-0.3, 0.0, 0.15),
                end: Vec3::new(-0.2, 0.0, 0.3),
            },
            LinkSegment {
                start: Vec3::ZERO,
                end: Vec3::new(0.157, 0.0, 0.0),
            },
        ],
        radius: 0.069,
    }
}

/// A 1 cm ball under the middle of [`short_thick_hand`], `depth` into it (negative: that far
/// clear of it).
pub fn ball_under_the_short_thick_hand(depth: f32) -> Obstacle {
    let radius = short_thick_hand().radius;
    sphere(Vec3::new(0.08, 0.0, -(radius - depth) - 0.01), 0.01)
}

#[test]
fn short_thick_links_are_seen_whole_through_a_wider_field_of_view() {
    let s = DepthSettings::default();
    // Links from a fingertip-short hand to a long upper arm, from thin to thick (the radius
    // includes the planner's 1 cm margin): no part of any is left unseen.
    for length in [0.08, 0.1, 0.13, 0.157, 0.19, 0.27, 0.4] {
        for radius in [0.03, 0.045, 0.055, 0.069, 0.08] {
            let blind = blind_zone_fraction(length, radius, &s, 20_000);
            assert!(blind == 0.0, "{blind} of {length} m at {radius} m unseen");
        }
    }
    // The shared scenes' arm keeps the set 45° (hand 0.19 m at 4.5 cm, 5.5 cm at the margin).
    for length in [0.3, 0.27, 0.19] {
        for radius in [0.045, 0.055] {
            assert_eq!(s.effective_fov(length, radius), s.fov);
        }
    }
    // At 45° neither view of the short thick hand saw a ball poking 5 mm into its middle.
    let caps = short_thick_hand();
    let hand = caps.links[2];
    assert!(s.effective_fov(hand.start.distance(hand.end), caps.radius) > 50f32.to_radians());
    let ball = ball_under_the_short_thick_hand(0.005);
    let mut d = DepthBackend::new(CollisionScene::from_obstacles([ball]), s);
    let verdict = d.check(&caps);
    assert!(verdict.colliding, "{verdict:?}");
    assert_eq!(verdict.link, Some(ArmLink::Hand));
}

#[test]
fn comparing_while_drawing_agrees_with_a_full_z_buffer() {
    let mesh = Arc::new(icosphere(0.08, 3));
    let mut scene = CollisionScene::new();
    let ball = scene.insert(Obstacle::mesh(mesh).with_name("mesh ball"));
    scene.insert(cuboid(
        Vec3::new(0.2, 0.1, -0.35),
        Vec3::new(0.1, 0.04, 0.02),
        Quat::from_rotation_x(0.4),
    ));
    let settings = DepthSettings::default().with_resolution(64);
    let mut d = DepthBackend::new(scene, settings);
    let caps = arm();
    let (mut hits, mut misses) = (0, 0);
    for i in 0..120 {
        let a = i as f32 * 0.37;
        let c = Vec3::new(
            0.15 + 0.2 * a.cos(),
            0.12 * a.sin(),
            -0.3 + 0.1 * (a * 0.7).sin(),
        );
        d.scene_mut().set_pose(ball, c, Quat::from_rotation_y(a));
        let fused = d.check(&caps).colliding;
        let mut buffered = false;
        for seg in caps.links {
            let length = (seg.end - seg.start).length();
            let map = d.link_depth_map(length, caps.radius);
            for view in LinkView::for_link(seg, caps.radius, &settings)
                .into_iter()
                .flatten()
            {
                let zbuf = d.obstacle_depth_map(&view, caps.radius);
                buffered |= zbuf.iter().zip(map.depths()).any(|(e, a)| e < a);
            }
        }
        assert_eq!(fused, buffered, "pose {i}");
        if fused {
            hits += 1;
        } else {
            misses += 1;
        }
    }
    assert!(hits > 10 && misses > 10, "{hits} hits, {misses} misses");
}

#[test]
fn boxes_and_spheres_drawn_without_back_faces_give_the_depths_of_their_whole_tessellation() {
    // A box or a sphere skips its back faces; the same tessellation given as a mesh is drawn
    // whole. Within the capsule's square prism (the only place a fragment can be inside the
    // capsule; a triangle wholly outside it is not drawn), every pixel's nearest depth must be
    // the same.
    let (half, radius) = (Vec3::new(0.12, 0.05, 0.08), 0.07);
    let rotation = Quat::from_rotation_y(0.5) * Quat::from_rotation_x(0.3);
    let (box_at, ball_at) = (Vec3::new(0.2, 0.0, -0.3), Vec3::new(-0.1, 0.15, -0.35));
    let mesh = |m: TriangleMesh, translation: Vec3, rotation: Quat| {
        Obstacle::mesh(Arc::new(m))
            .with_name("mesh")
            .with_translation(translation)
            .with_rotation(rotation)
    };
    let n = 64;
    let settings = DepthSettings::default().with_resolution(n);
    let primitives = DepthBackend::new(
        CollisionScene::from_obstacles([cuboid(box_at, half, rotation), sphere(ball_at, radius)]),
        settings,
    );
    let meshes = DepthBackend::new(
        CollisionScene::from_obstacles([
            mesh(box_mesh(half), box_at, rotation),
            mesh(
                circumscribed_icosphere(radius, SPHERE_SUBDIVISIONS),
                ball_at,
                Quat::IDENTITY,
            ),
        ]),
        settings,
    );
    let mut rng = SplitMix64::new(21);
    let r = 0.045;
    let (mut views, mut compared) = (0, 0);
    for _ in 0..300 {
        let mut point = || {
            Vec3::new(
                rng.range(-0.4, 0.5) as f32,
                rng.range(-0.3, 0.4) as f32,
                rng.range(-0.7, 0.05) as f32,
            )
        };
        let seg = LinkSegment {
            start: point(),
            end: point(),
        };
        for view in LinkView::for_link(seg, r, &settings).into_iter().flatten() {
            let culled = primitives.obstacle_depth_map(&view, r);
            let whole = meshes.obstacle_depth_map(&view, r);
            // Pixel centres as view-space x/z and y/z.
            let scale = n as f32 * 0.5 / view.tan_half_fov();
            let slope = |i: u32| (i as f32 + 0.5 - n as f32 * 0.5) / scale;
            for (pixel, (a, b)) in culled.iter().zip(&whole).enumerate() {
                let (x, y) = (slope(pixel as u32 % n), slope(pixel as u32 / n));
                let z = a.min(*b);
                if !(z.is_finite() && (z * x).abs() <= r && (z * y).abs() <= r) {
                    continue;
                }
                compared += 1;
                assert!(
                    a == b,
                    "{seg:?}: pixel {pixel}: {a} without back faces, {b} whole"
                );
            }
            views += 1;
        }
    }
    assert!(
        views > 500 && compared > 2_000,
        "{views} views, {compared} pixels"
    );
}

#[test]
fn statistics_count_culled_drawn_triangles_and_compared_pixels() {
    let scene = CollisionScene::from_obstacles([
        sphere(Vec3::new(2.0, 2.0, 2.0), 0.2),
        cuboid(
            Vec3::new(0.3, 0.0, -0.3),
            Vec3::new(0.02, 0.3, 0.3),
            Quat::IDENTITY,
        ),
    ]);
    let total = scene.triangle_count() as u64;
    let mut d = DepthBackend::new(scene, DepthSettings::default());
    assert!(d.check(&arm()).colliding);
    let s = d.stats();
    assert_eq!(s.checks, 1);
    assert!(s.links >= 1);
    assert!(s.triangles_drawn >= 1 && s.pixels_compared >= 1);
    // The far sphere is culled whole in every view drawn.
    assert!(s.triangles_culled >= 1280, "{s:?}");
    assert!(s.triangles_drawn + s.triangles_culled <= total * s.links);
    d.reset_stats();
    assert_eq!(d.stats().checks, 0);
}

#[test]
fn culled_links_report_conservative_clearances_below_the_exact_ones() {
    use bevy_reach::collision::ExactBackend;
    let scene = CollisionScene::from_obstacles([
        sphere(Vec3::new(0.0, 0.0, 0.5), 0.1),
        cuboid(
            Vec3::new(0.23, 0.0, -0.5),
            Vec3::new(0.2, 0.2, 0.05),
            Quat::from_rotation_z(0.3),
        ),
    ]);
    let exact = ExactBackend::new(scene.clone());
    let mut d = DepthBackend::new(scene, DepthSettings::default());
    let v = d.check(&arm());
    assert!(!v.colliding, "{v:?}");
    let links = v.link_clearance.expect("per-link bounds");
    let caps = arm();
    for (i, link) in caps.links.iter().enumerate() {
        let c = exact.link_clearance(*link, caps.radius);
        assert!(
            links[i] >= 0.0 && links[i] <= c + 1e-6,
            "link {i}: {} vs {c}",
            links[i]
        );
    }
    assert_eq!(v.clearance, Some(links[0].min(links[1]).min(links[2])));
    // Far from everything: every link is culled, nothing is drawn, the bound is positive.
    assert!(v.clearance.unwrap() > 0.0);
    assert_eq!(d.stats().links, 0);
}

#[test]
fn among_boxes_only_links_touching_a_box_are_drawn_and_the_others_get_their_exact_clearance() {
    use bevy_reach::collision::ExactBackend;
    use bevy_reach::collision::accuracy::random_posture;
    use bevy_reach::random::SplitMix64;
    use bevy_reach::scene::{SceneFile, SceneFrame};
    let file = SceneFile::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/scenes/desk.json"
    ))
    .expect("shared scene");
    let arm = file.arm_model(SceneFrame::File);
    let scene = file.collision_scene(SceneFrame::File);
    let exact = ExactBackend::new(scene.clone());
    let mut d = DepthBackend::new(scene, DepthSettings::default().with_resolution(32));
    let mut rng = SplitMix64::new(8);
    let (mut drawn, mut culled) = (0, 0);
    for i in 0..400 {
        let q = random_posture(&arm, &mut rng);
        let caps = ArmCapsules::from_pose(&arm.forward(&q), arm.link_radius);
        let per_link = caps.links.map(|l| exact.link_clearance(l, caps.radius));
        let before = d.stats().links;
        let v = d.check(&caps);
        let views = d.stats().links - before;
        if per_link.iter().all(|c| *c > 0.0) {
            // Every capsule misses every box: nothing is drawn, and each link's clearance
            // is its exact one.
            assert_eq!(views, 0, "posture {i}");
            let links = v.link_clearance.expect("per-link bounds");
            for l in 0..3 {
                assert!(
                    (links[l] - per_link[l]).abs() < 1e-5,
                    "posture {i} link {l}: {} vs {}",
                    links[l],
                    per_link[l]
                );
            }
            culled += 1;
        } else {
            assert!(views > 0, "posture {i}: a touching link must be drawn");
            drawn += 1;
        }
    }
    assert!(drawn > 40 && culled > 40, "{drawn} drawn, {culled} culled");
}

#[test]
fn backends_with_the_same_settings_share_link_maps_and_other_settings_get_their_own() {
    let settings = DepthSettings::default().with_resolution(24);
    let mut a = DepthBackend::new(CollisionScene::new(), settings);
    let mut b = DepthBackend::new(CollisionScene::new(), settings);
    let mut c = DepthBackend::new(CollisionScene::new(), settings.with_resolution(25));
    let (length, radius) = (0.2731, 0.0417);
    let from_a = a.link_depth_map(length, radius);
    assert!(Arc::ptr_eq(&from_a, &b.link_depth_map(length, radius)));
    let from_c = c.link_depth_map(length, radius);
    assert!(!Arc::ptr_eq(&from_a, &from_c));
    assert_eq!(from_c.depths().len(), 25 * 25);
    // The shared map is the map the backend would compute itself (for the length quantised
    // to 0.1 mm).
    let own = LinkDepthMap::new(
        length,
        radius,
        24,
        settings.fov,
        settings.effective_setback(radius),
    );
    let worst = from_a
        .depths()
        .iter()
        .zip(own.depths())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max);
    assert!(worst < 1e-5, "maps differ by {worst}");
}
