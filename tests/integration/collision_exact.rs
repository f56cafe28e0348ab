//! The exact backend against brute force: dense points on the capsule axis and analytic point
//! distances, on random boxes, spheres and meshes.

use std::sync::Arc;

use bevy::math::{Quat, Vec3};
use bevy_reach::collision::{
    ArmCapsules, ArmLink, CollisionBackend, CollisionScene, ExactBackend, KindFilter, LinkSegment,
    Obstacle, ObstacleKind, ObstacleShape, box_mesh, icosphere,
};
use bevy_reach::random::SplitMix64;

fn obstacle(shape: ObstacleShape, t: Vec3, r: Quat) -> Obstacle {
    Obstacle::shape(shape).with_translation(t).with_rotation(r)
}

fn box_sdf(p: Vec3, h: Vec3) -> f32 {
    let q = p.abs() - h;
    q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
}

/// Minimum of a point distance over 2001 points of the axis, minus the radius.
fn brute(seg: LinkSegment, radius: f32, f: impl Fn(Vec3) -> f32) -> f32 {
    (0..=2000)
        .map(|i| f(seg.start.lerp(seg.end, i as f32 / 2000.0)))
        .fold(f32::INFINITY, f32::min)
        - radius
}

#[test]
fn capsule_box_and_sphere_clearances_match_brute_force_sampling() {
    let mut rng = SplitMix64::new(42);
    for case in 0..1500 {
        let t = rng.vec3(0.3);
        let r = rng.rotation();
        let sphere = case % 3 == 0;
        let h = Vec3::new(
            rng.range(0.02, 0.3) as f32,
            rng.range(0.02, 0.3) as f32,
            rng.range(0.02, 0.3) as f32,
        );
        let shape = if sphere {
            ObstacleShape::Sphere { radius: h.x }
        } else {
            ObstacleShape::Box { half_extents: h }
        };
        let backend = ExactBackend::new(CollisionScene::from_obstacles([obstacle(shape, t, r)]));
        let seg = LinkSegment {
            start: rng.vec3(0.6),
            end: rng.vec3(0.6),
        };
        let radius = 0.045;
        let exact = backend.link_clearance(seg, radius);
        let expected = brute(seg, radius, |p| {
            let local = r.inverse() * (p - t);
            if sphere {
                local.length() - h.x
            } else {
                box_sdf(local, h)
            }
        });
        let slack = (seg.end - seg.start).length() / 2000.0 + 1e-4;
        assert!(
            exact <= expected + 1e-4 && exact >= expected - slack,
            "case {case}: exact {exact}, sampled {expected}"
        );
    }
}

#[test]
fn capsule_mesh_clearance_matches_brute_force_outside_and_is_negative_inside() {
    let mut rng = SplitMix64::new(7);
    let mut inside_cases = 0;
    for case in 0..600 {
        let t = rng.vec3(0.2);
        let r = rng.rotation();
        let h = Vec3::new(
            rng.range(0.05, 0.3) as f32,
            rng.range(0.05, 0.3) as f32,
            rng.range(0.05, 0.3) as f32,
        );
        let mesh = Arc::new(box_mesh(h));
        let backend = ExactBackend::new(CollisionScene::from_obstacles([obstacle(
            ObstacleShape::Mesh(mesh),
            t,
            r,
        )]));
        // Half the cases: short segments, often entirely inside the box.
        let c = rng.vec3(0.4);
        let d = rng.vec3(if case % 2 == 0 { 0.05 } else { 0.4 });
        let seg = LinkSegment {
            start: c - d,
            end: c + d,
        };
        let radius = 0.03;
        let exact = backend.link_clearance(seg, radius);
        let expected = brute(seg, radius, |p| box_sdf(r.inverse() * (p - t), h));
        if expected > -radius + 1e-4 {
            // The axis stays outside: the mesh distance is exact.
            let slack = (seg.end - seg.start).length() / 2000.0 + 1e-4;
            assert!(
                exact <= expected + 1e-4 && exact >= expected - slack,
                "case {case}: exact {exact}, sampled {expected}"
            );
        } else {
            // The axis is inside: penetrating, never deeper than the truth.
            inside_cases += 1;
            assert!(
                exact <= -radius,
                "case {case}: {exact} should be at most {}",
                -radius
            );
            assert!(
                exact >= expected - 1e-4,
                "case {case}: {exact} deeper than {expected}"
            );
        }
    }
    assert!(inside_cases > 50, "only {inside_cases} inside cases");
}

#[test]
fn segment_entirely_inside_a_closed_mesh_counts_as_penetrating() {
    let scene = CollisionScene::from_obstacles([obstacle(
        ObstacleShape::Mesh(Arc::new(icosphere(0.5, 3))),
        Vec3::new(1.0, 0.0, 0.0),
        Quat::IDENTITY,
    )]);
    let backend = ExactBackend::new(scene);
    let seg = LinkSegment {
        start: Vec3::new(0.95, 0.0, 0.0),
        end: Vec3::new(1.05, 0.0, 0.0),
    };
    let c = backend.link_clearance(seg, 0.01);
    assert!(c < -0.4, "clearance {c}");
}

#[test]
fn an_open_mesh_is_a_surface_nothing_is_inside_and_a_split_closed_one_is_still_solid() {
    use bevy_reach::collision::{DepthBackend, DepthSettings, TriangleMesh};
    // One triangle in the plane z = 0. The old inside test (ray parity) took the skewed prism
    // under it for solid: a link 10 cm below it was 'inside', by the exact backend only.
    let triangle = TriangleMesh::new(
        vec![
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ],
        vec![[0, 1, 2]],
    )
    .unwrap();
    assert!(!triangle.is_closed());
    let scene =
        CollisionScene::from_obstacles([Obstacle::shape(ObstacleShape::Mesh(Arc::new(triangle)))]);
    let exact = ExactBackend::new(scene.clone());
    let below = LinkSegment {
        start: Vec3::new(-0.1, 0.0, -0.1),
        end: Vec3::new(0.1, 0.0, -0.1),
    };
    let c = exact.link_clearance(below, 0.02);
    assert!((c - 0.08).abs() < 1e-5, "clearance {c}");
    // Through it: a collision for both backends.
    let through = LinkSegment {
        start: Vec3::new(0.0, 0.0, -0.1),
        end: Vec3::new(0.0, 0.0, 0.1),
    };
    assert!(exact.link_clearance(through, 0.02) < 0.0);
    let arm = |seg: LinkSegment| ArmCapsules {
        links: [
            LinkSegment {
                start: seg.start - Vec3::new(0.0, 0.6, 0.0),
                end: seg.start - Vec3::new(0.0, 0.3, 0.0),
            },
            LinkSegment {
                start: seg.start - Vec3::new(0.0, 0.3, 0.0),
                end: seg.start,
            },
            seg,
        ],
        radius: 0.02,
    };
    let mut depth = DepthBackend::new(scene, DepthSettings::default());
    for (seg, colliding) in [(below, false), (through, true)] {
        let (e, d) = (exact.clone().check(&arm(seg)), depth.check(&arm(seg)));
        assert_eq!(e.colliding, colliding, "{seg:?}");
        assert_eq!(d.colliding, colliding, "{seg:?}");
    }
    // A box split at its corners (24 vertices, as Bevy's `Cuboid` mesh is) bounds a solid.
    let b = box_mesh(Vec3::splat(0.5));
    let (v, t) = (b.vertices(), b.triangles());
    let split: Vec<Vec3> = t.iter().flatten().map(|&i| v[i as usize]).collect();
    let tris: Vec<[u32; 3]> = (0..t.len() as u32)
        .map(|k| [3 * k, 3 * k + 1, 3 * k + 2])
        .collect();
    let split = TriangleMesh::new(split, tris).unwrap();
    assert!(b.is_closed() && split.is_closed());
    let inside =
        CollisionScene::from_obstacles([Obstacle::shape(ObstacleShape::Mesh(Arc::new(split)))]);
    let deep = LinkSegment {
        start: Vec3::new(-0.1, 0.0, 0.0),
        end: Vec3::new(0.1, 0.0, 0.0),
    };
    let c = ExactBackend::new(inside).link_clearance(deep, 0.02);
    assert!(c < -0.4, "clearance {c}");
}

fn caps(points: [Vec3; 4], radius: f32) -> ArmCapsules {
    ArmCapsules {
        links: [
            LinkSegment {
                start: points[0],
                end: points[1],
            },
            LinkSegment {
                start: points[1],
                end: points[2],
            },
            LinkSegment {
                start: points[2],
                end: points[3],
            },
        ],
        radius,
    }
}

#[test]
fn verdict_reports_the_penetrating_link_and_the_minimum_clearance() {
    let mut scene = CollisionScene::new();
    let cube = scene.insert(obstacle(
        ObstacleShape::Box {
            half_extents: Vec3::splat(0.1),
        },
        Vec3::new(0.0, 0.0, -0.6),
        Quat::IDENTITY,
    ));
    let mut backend = ExactBackend::new(scene);
    let arm = caps(
        [
            Vec3::ZERO,
            Vec3::new(0.0, 0.0, -0.3),
            Vec3::new(0.0, 0.0, -0.45),
            Vec3::new(0.0, 0.0, -0.55),
        ],
        0.04,
    );
    let v = backend.check_now(&arm).unwrap();
    assert!(v.colliding);
    assert_eq!(v.link, Some(ArmLink::Hand));
    // The hand's tip is 0.05 inside the box top (z = −0.5): clearance −0.05 − 0.04.
    assert!((v.clearance.unwrap() + 0.09).abs() < 1e-5, "{v:?}");
    // Moving the cube away frees the arm and bumps the epoch.
    let e = backend.epoch();
    backend
        .scene_mut()
        .set_pose(cube, Vec3::new(0.0, 0.0, -0.9), Quat::IDENTITY);
    assert!(backend.epoch() > e);
    let v = backend.check_now(&arm).unwrap();
    assert!(!v.colliding && v.link.is_none());
    assert!(
        (v.clearance.unwrap() - (0.8 - 0.55 - 0.04)).abs() < 1e-5,
        "{v:?}"
    );
    assert_eq!(backend.stats().checks, 2);
}

#[test]
fn environment_only_filter_ignores_the_body() {
    let mut torso = obstacle(
        ObstacleShape::Box {
            half_extents: Vec3::splat(0.2),
        },
        Vec3::ZERO,
        Quat::IDENTITY,
    );
    torso.kind = ObstacleKind::Body;
    let scene = CollisionScene::from_obstacles([torso]);
    let arm = caps(
        [
            Vec3::new(0.1, 0.0, 0.0),
            Vec3::new(0.1, 0.0, -0.3),
            Vec3::new(0.1, 0.0, -0.5),
            Vec3::new(0.1, 0.0, -0.6),
        ],
        0.04,
    );
    assert!(ExactBackend::new(scene.clone()).check(&arm).colliding);
    let mut env_only = ExactBackend::new(scene).with_filter(KindFilter::EnvironmentOnly);
    let v = env_only.check(&arm);
    assert!(!v.colliding && v.clearance == Some(f32::INFINITY));
}

#[test]
fn verdicts_carry_each_links_clearance_with_the_minimum_as_the_clearance() {
    let mut rng = SplitMix64::new(11);
    for _ in 0..50 {
        let scene = CollisionScene::from_obstacles((0..4).map(|_| {
            obstacle(
                ObstacleShape::Box {
                    half_extents: Vec3::splat(0.1) + rng.vec3(0.05).abs(),
                },
                rng.vec3(0.6),
                rng.rotation(),
            )
        }));
        let mut backend = ExactBackend::new(scene);
        let start = rng.vec3(0.3);
        let e = start + rng.vec3(0.3);
        let w = e + rng.vec3(0.3);
        let h = w + rng.vec3(0.2);
        let caps = ArmCapsules {
            links: [
                LinkSegment { start, end: e },
                LinkSegment { start: e, end: w },
                LinkSegment { start: w, end: h },
            ],
            radius: 0.04,
        };
        let v = backend.check(&caps);
        let links = v.link_clearance.expect("exact backends measure every link");
        for (i, link) in caps.links.iter().enumerate() {
            let c = backend.link_clearance(*link, caps.radius);
            assert!((links[i] - c).abs() < 1e-5, "link {i}: {} vs {c}", links[i]);
        }
        let min = links[0].min(links[1]).min(links[2]);
        assert_eq!(v.clearance, Some(min));
        assert_eq!(v.colliding, min < 0.0);
    }
}
