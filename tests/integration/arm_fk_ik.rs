//! Forward and inverse kinematics of the 7-DOF arm: IK round trips over random postures
//! (position and full pose), feasible swivel intervals against a brute-force scan, the error
//! cases, the mirrored left arm and the Bevy frame.

use std::f64::consts::{PI, TAU};

use bevy::math::{DQuat, DVec3};
use bevy_reach::arm::{
    ArmModel, ArmPosture, ArmSide, FILE_TO_BEVY, IkError, IkGoal, MIN_WALK_SPACING, ReachIk,
};
use bevy_reach::collision::accuracy::random_posture;
use bevy_reach::random::SplitMix64;

fn scene_arm() -> ArmModel {
    ArmModel::human(ArmSide::Right).with_shoulder(DVec3::new(0.0, -0.2, 1.4))
}

/// Rotation angle between two orientations (rad).
fn angle_between(a: DQuat, b: DQuat) -> f64 {
    // atan2 of the relative rotation's parts stays accurate for tiny angles (acos does not).
    let r = a.inverse() * b;
    2.0 * DVec3::new(r.x, r.y, r.z).length().atan2(r.w.abs())
}

#[test]
fn position_ik_of_100k_random_postures_lands_within_a_micrometre_and_within_limits() {
    let arm = scene_arm();
    let mut rng = SplitMix64::new(1);
    let mut worst = 0.0_f64;
    let mut clamped = 0;
    for _ in 0..100_000 {
        let q = random_posture(&arm, &mut rng);
        let wrist = arm.wrist_position(&q);
        let ik = ReachIk::new(&arm, &IkGoal::Position(wrist)).expect("reachable by construction");
        let phi = ik.swivel_of(&q);
        let sol = ik
            .solve(None)
            .expect("a feasible swivel exists (the original)");
        assert!(arm.within_limits(&sol, 1e-12), "{sol:?} breaks a limit");
        let err = arm.wrist_position(&sol).distance(wrist);
        worst = worst.max(err);
        assert!(err < 1e-6, "IK of {q:?} misses by {err} m");
        // The original swivel reproduces the original shoulder (up to branch choice).
        let same = ik
            .feasible_posture(phi)
            .expect("the original swivel is feasible");
        let elbow_err = arm.forward(&same).elbow.distance(arm.forward(&q).elbow);
        assert!(
            elbow_err < 1e-6,
            "swivel_of/posture disagree by {elbow_err} m"
        );
        if sol.0 != ik.posture(ik.natural_swivel()).0 {
            clamped += 1;
        }
    }
    println!("worst position error {worst:e} m; {clamped} solves moved off the natural swivel");
}

#[test]
fn pose_ik_of_100k_random_postures_matches_position_and_orientation() {
    let arm = scene_arm();
    let mut rng = SplitMix64::new(2);
    let (mut worst_p, mut worst_r) = (0.0_f64, 0.0_f64);
    for _ in 0..100_000 {
        let q = random_posture(&arm, &mut rng);
        let pose = arm.forward(&q);
        let goal = IkGoal::Pose {
            position: pose.wrist,
            orientation: pose.hand_rotation,
        };
        let sol = arm
            .solve_ik(&goal, None)
            .expect("reachable by construction");
        assert!(arm.within_limits(&sol, 1e-12), "{sol:?} breaks a limit");
        let got = arm.forward(&sol);
        let ep = got.wrist.distance(pose.wrist);
        let er = angle_between(got.hand_rotation, pose.hand_rotation);
        worst_p = worst_p.max(ep);
        worst_r = worst_r.max(er);
        assert!(ep < 1e-6, "pose IK of {q:?} misses the wrist by {ep} m");
        assert!(er < 1e-6, "pose IK of {q:?} misses the hand by {er} rad");
    }
    println!("worst pose errors {worst_p:e} m, {worst_r:e} rad");
}

/// Brute force: feasibility on a fine grid, each change of feasibility refined by bisection.
fn scanned_ends(ik: &ReachIk, samples: usize) -> Vec<f64> {
    let arm = ik.model();
    let feasible = |phi: f64| arm.within_limits(&ik.posture(phi), 0.0);
    let step = TAU / samples as f64;
    let mut ends = Vec::new();
    let mut prev = feasible(-PI);
    for i in 1..=samples {
        let phi = -PI + step * i as f64;
        let now = feasible(phi);
        if now != prev {
            let (mut lo, mut hi) = (phi - step, phi);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if feasible(mid) == prev {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            ends.push(0.5 * (lo + hi));
        }
        prev = now;
    }
    ends
}

#[test]
fn feasible_interval_ends_agree_with_a_brute_force_scan() {
    let arm = scene_arm();
    let mut rng = SplitMix64::new(3);
    let samples = 4000;
    let mut checked_ends = 0;
    for trial in 0..150 {
        let q = random_posture(&arm, &mut rng);
        let pose = arm.forward(&q);
        let goal = if trial % 2 == 0 {
            IkGoal::Position(pose.wrist)
        } else {
            IkGoal::Pose {
                position: pose.wrist,
                orientation: pose.hand_rotation,
            }
        };
        let ik = ReachIk::new(&arm, &goal).unwrap();
        let intervals = ik.feasible_intervals();
        assert!(
            !intervals.is_empty(),
            "the sampled posture's swivel is feasible"
        );
        assert!(
            intervals
                .iter()
                .any(|iv| iv.contains(ik.swivel_of(&q), 1e-9)),
            "the sampled posture's swivel lies in an interval"
        );
        for w in intervals.windows(2) {
            assert!(
                w[0].end < w[1].start,
                "intervals sorted and disjoint: {intervals:?}"
            );
        }
        // Closed-form ends, except the ±π cut of a wrapped interval (not a real end).
        let mut ends: Vec<f64> = Vec::new();
        for iv in &intervals {
            for e in [iv.start, iv.end] {
                if (e.abs() - PI).abs() > 1e-12 {
                    ends.push(e);
                }
            }
        }
        let scanned = scanned_ends(&ik, samples);
        // Every end the scan finds is a closed-form end to 1e-6 rad.
        for s in &scanned {
            let nearest = ends
                .iter()
                .map(|e| (e - s).abs())
                .fold(f64::INFINITY, f64::min);
            assert!(
                nearest < 1e-6,
                "scan end {s} vs closed form {ends:?} (trial {trial})"
            );
            checked_ends += 1;
        }
        // Every closed-form end is found by the scan, unless it bounds a piece narrower than
        // the scan's step (which the scan can miss).
        let step = TAU / samples as f64;
        for iv in &intervals {
            let narrow = iv.width() < 2.0 * step;
            for e in [iv.start, iv.end] {
                if (e.abs() - PI).abs() <= 1e-12 || narrow {
                    continue;
                }
                let nearest = scanned
                    .iter()
                    .map(|s| (e - s).abs())
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    nearest < 1e-6,
                    "closed-form end {e} missing from scan {scanned:?}"
                );
            }
        }
        // Inside each interval every sampled swivel is feasible.
        for iv in &intervals {
            for k in 1..8 {
                let phi = iv.start + iv.width() * k as f64 / 8.0;
                assert!(ik.feasible_posture(phi).is_some());
            }
        }
    }
    assert!(
        checked_ends > 100,
        "only {checked_ends} interval ends were exercised"
    );
}

#[test]
fn unreachable_and_non_finite_goals_are_errors_not_panics() {
    let arm = scene_arm();
    let s = arm.shoulder;
    let far = IkGoal::Position(s + DVec3::new(0.58, 0.0, 0.0));
    assert!(matches!(
        arm.solve_ik(&far, None),
        Err(IkError::TooFar { .. })
    ));
    let at_shoulder = IkGoal::Position(s);
    assert!(matches!(
        arm.solve_ik(&at_shoulder, None),
        Err(IkError::TooNear { .. })
    ));
    // 0.05 m from the shoulder needs a flexion beyond the elbow's 2.5 rad.
    let near = IkGoal::Position(s + DVec3::new(0.05, 0.0, 0.0));
    assert!(matches!(
        arm.solve_ik(&near, None),
        Err(IkError::ElbowLimit { .. })
    ));
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let p = IkGoal::Position(DVec3::new(bad, 0.0, 1.0));
        assert_eq!(arm.solve_ik(&p, None), Err(IkError::NonFiniteGoal));
        let o = IkGoal::Pose {
            position: s + DVec3::new(0.3, 0.0, -0.2),
            orientation: DQuat::from_xyzw(bad, 0.0, 0.0, 1.0),
        };
        assert_eq!(arm.solve_ik(&o, None), Err(IkError::NonFiniteGoal));
    }
    let zero_rotation = IkGoal::Pose {
        position: s + DVec3::new(0.3, 0.0, -0.2),
        orientation: DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0),
    };
    assert_eq!(
        arm.solve_ik(&zero_rotation, None),
        Err(IkError::NonFiniteGoal)
    );
    let broken = arm.clone().with_lengths(0.3, f64::NAN, 0.19);
    let goal = IkGoal::Position(s + DVec3::new(0.3, 0.0, 0.0));
    assert!(matches!(
        broken.solve_ik(&goal, None),
        Err(IkError::InvalidModel(_))
    ));
    // A nearly straight arm reaching forward with the hand pointing back at the shoulder:
    // reachable, but no wrist bends that far, so no swivel is feasible.
    let bent_back = IkGoal::Pose {
        position: s + DVec3::new(0.565, 0.0, 0.0),
        orientation: DQuat::from_rotation_y(PI / 2.0),
    };
    match arm.solve_ik(&bent_back, None) {
        Err(IkError::NoFeasibleSwivel) => {}
        Ok(q) => panic!("a hand bent back 180° should be infeasible, got {q:?}"),
        Err(e) => panic!("expected NoFeasibleSwivel, got {e}"),
    }
}

#[test]
fn random_goals_never_panic_and_every_answer_is_valid() {
    let arm = scene_arm();
    let mut rng = SplitMix64::new(4);
    let mut solved = 0;
    for i in 0..20_000 {
        let spread = if i % 10 == 0 { 1e3 } else { 0.7 };
        let p = arm.shoulder
            + DVec3::new(
                rng.range(-spread, spread),
                rng.range(-spread, spread),
                rng.range(-spread, spread),
            );
        let goal = if i % 3 == 0 {
            IkGoal::Pose {
                position: p,
                orientation: DQuat::from_xyzw(
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                ),
            }
        } else {
            IkGoal::Position(p)
        };
        if let Ok(q) = arm.solve_ik(&goal, None) {
            solved += 1;
            assert!(arm.within_limits(&q, 1e-12));
            assert!(arm.wrist_position(&q).distance(p) < 1e-6);
        }
        if let Ok(ik) = ReachIk::new(&arm, &goal) {
            for phi in ik.alternatives(0.3, 0.4, 6) {
                assert!(ik.feasible_posture(phi).is_some());
            }
        }
    }
    assert!(
        solved > 1000,
        "only {solved} of the random goals were solved"
    );
}

#[test]
fn left_arm_solves_the_mirrored_goal_with_the_same_angles() {
    let right = scene_arm();
    let left = right.mirrored();
    let mut rng = SplitMix64::new(5);
    for _ in 0..2000 {
        let q = random_posture(&right, &mut rng);
        let r = right.forward(&q);
        let l = left.forward(&q);
        let goal_l = IkGoal::Pose {
            position: l.wrist,
            orientation: l.hand_rotation,
        };
        let goal_r = IkGoal::Pose {
            position: r.wrist,
            orientation: r.hand_rotation,
        };
        let sol_l = left.solve_ik(&goal_l, None).unwrap();
        let sol_r = right.solve_ik(&goal_r, None).unwrap();
        assert!(sol_l.max_abs_diff(&sol_r) < 1e-9, "{sol_l:?} vs {sol_r:?}");
        let got = left.forward(&sol_l);
        assert!(got.wrist.distance(l.wrist) < 1e-6);
        assert!(angle_between(got.hand_rotation, l.hand_rotation) < 1e-6);
    }
    // A goal out to the left (+y, away from the body) is reached by abduction.
    let reach_out = left.shoulder + DVec3::new(0.1, 0.35, -0.3);
    let q = left.solve_ik(&IkGoal::Position(reach_out), None).unwrap();
    assert!(left.wrist_position(&q).distance(reach_out) < 1e-6);
    assert!(
        q.0[1] > 0.3,
        "abduction {} should carry the arm out",
        q.0[1]
    );
}

#[test]
fn bevy_frame_gives_the_same_angles_as_the_file_frame() {
    let file = scene_arm();
    let bevy = file
        .clone()
        .with_shoulder(FILE_TO_BEVY * file.shoulder)
        .with_frame(FILE_TO_BEVY);
    let mut rng = SplitMix64::new(6);
    for i in 0..2000 {
        let q = random_posture(&file, &mut rng);
        let pose = file.forward(&q);
        let (goal_file, goal_bevy) = if i % 2 == 0 {
            (
                IkGoal::Position(pose.wrist),
                IkGoal::Position(FILE_TO_BEVY * pose.wrist),
            )
        } else {
            (
                IkGoal::Pose {
                    position: pose.wrist,
                    orientation: pose.hand_rotation,
                },
                IkGoal::Pose {
                    position: FILE_TO_BEVY * pose.wrist,
                    orientation: FILE_TO_BEVY * pose.hand_rotation,
                },
            )
        };
        let a = file.solve_ik(&goal_file, None).unwrap();
        let b = bevy.solve_ik(&goal_bevy, None).unwrap();
        assert!(a.max_abs_diff(&b) < 1e-9, "{a:?} vs {b:?}");
        let wb = bevy.wrist_position(&b);
        assert!((FILE_TO_BEVY.inverse() * wb).distance(pose.wrist) < 1e-6);
    }
}

#[test]
fn solve_prefers_the_previous_swivel_and_keeps_its_hand() {
    let arm = scene_arm();
    let mut rng = SplitMix64::new(7);
    for _ in 0..2000 {
        let q = random_posture(&arm, &mut rng);
        let wrist = arm.wrist_position(&q);
        let ik = ReachIk::new(&arm, &IkGoal::Position(wrist)).unwrap();
        let sol = ik.solve(Some(&q)).unwrap();
        // The previous posture is itself a solution: solve returns it.
        assert!(sol.max_abs_diff(&q) < 1e-6, "{sol:?} vs {q:?}");
    }
}

#[test]
fn solve_clamps_an_infeasible_preferred_swivel_to_the_nearest_interval_end() {
    let arm = scene_arm();
    let mut rng = SplitMix64::new(8);
    let mut moved = 0;
    for _ in 0..3000 {
        let q = random_posture(&arm, &mut rng);
        let pose = arm.forward(&q);
        let goal = IkGoal::Pose {
            position: pose.wrist,
            orientation: pose.hand_rotation,
        };
        let ik = ReachIk::new(&arm, &goal).unwrap();
        let natural = ik.natural_swivel();
        if ik.feasible_posture(natural).is_some() {
            continue;
        }
        moved += 1;
        let sol = ik.solve(None).unwrap();
        let phi = ik.swivel_of(&sol);
        let intervals = ik.feasible_intervals();
        let dist = |a: f64| {
            let d = (a - natural).rem_euclid(TAU);
            d.min(TAU - d)
        };
        let best = intervals
            .iter()
            .flat_map(|iv| [iv.start, iv.end])
            .map(dist)
            .fold(f64::INFINITY, f64::min);
        assert!(
            (dist(phi) - best).abs() < 1e-6,
            "moved to {phi}, nearest end is {best} away"
        );
    }
    assert!(
        moved > 50,
        "only {moved} goals had an infeasible natural swivel"
    );
}

#[test]
fn alternatives_are_feasible_spaced_and_nearest_the_reference_first() {
    let arm = scene_arm();
    let goal = IkGoal::Position(arm.shoulder + DVec3::new(0.35, -0.15, -0.1));
    let ik = ReachIk::new(&arm, &goal).unwrap();
    let reference = ik.natural_swivel();
    let alts = ik.alternatives(reference, 0.2, 8);
    assert!(!alts.is_empty());
    let dist = |a: f64| {
        let d = (a - reference).rem_euclid(TAU);
        d.min(TAU - d)
    };
    for w in alts.windows(2) {
        assert!(
            dist(w[0]) <= dist(w[1]) + 1e-12,
            "{alts:?} not nearest first"
        );
    }
    for a in &alts {
        assert!(ik.feasible_posture(*a).is_some());
        let k = ((a - reference) / 0.2).round();
        let off = (a - reference - k * 0.2).rem_euclid(TAU);
        assert!(off.min(TAU - off) < 1e-9, "{a} is not on the 0.2 rad grid");
    }
    assert!(ik.alternatives(reference, 0.2, 0).is_empty());
    assert_eq!(ik.alternatives(reference, 0.0, 5).len(), 1);
}

/// What [`ReachIk::alternative_postures`] promises: the feasible postures at
/// `alternatives`'s angles, grid angles first in its order, then the narrow intervals' points.
fn expected_alternative_postures(
    ik: &ReachIk,
    reference: f64,
    spacing: f64,
    max: usize,
) -> (Vec<ArmPosture>, usize, bool) {
    let (mut narrow_points, mut grid_cut) = (0, false);
    let angles = if spacing.is_finite() && spacing >= MIN_WALK_SPACING {
        let all = ik.alternatives(reference, spacing, 10_000);
        let on_grid = |phi: f64| {
            let offset = (phi - reference + PI).rem_euclid(TAU) - PI;
            (offset - (offset / spacing).round() * spacing).abs() < 1e-9
        };
        let (grid, narrow): (Vec<f64>, Vec<f64>) = all.into_iter().partition(|p| on_grid(*p));
        narrow_points = max.saturating_sub(grid.len()).min(narrow.len());
        let whole_grid = 2.0 * (PI / spacing).floor() + 1.0;
        grid_cut = (grid.len() as f64) < whole_grid - 1.0;
        grid.into_iter().chain(narrow).collect::<Vec<_>>()
    } else {
        ik.alternatives(reference, spacing, max)
    };
    let postures = angles
        .into_iter()
        .filter_map(|phi| ik.feasible_posture(phi))
        .take(max)
        .collect();
    (postures, narrow_points, grid_cut)
}

#[test]
fn alternative_postures_are_the_feasible_postures_of_the_alternatives_grid_first() {
    let arm = scene_arm();
    let mut rng = SplitMix64::new(17);
    let spacings = [0.25, 0.4, 0.7, PI / 8.0, MIN_WALK_SPACING, 0.01, 0.0];
    let (mut compared, mut cut, mut narrow) = (0, 0, 0);
    for i in 0..3000 {
        let q = random_posture(&arm, &mut rng);
        let pose = arm.forward(&q);
        let goal = if i % 3 == 0 {
            IkGoal::Pose {
                position: pose.wrist,
                orientation: pose.hand_rotation,
            }
        } else {
            IkGoal::Position(pose.wrist)
        };
        let Ok(ik) = ReachIk::new(&arm, &goal) else {
            continue;
        };
        let reference = rng.range(-PI, PI);
        let spacing = spacings[i % spacings.len()];
        let max = [1, 3, 7, 40][(i / spacings.len()) % 4];
        let got: Vec<ArmPosture> = ik.alternative_postures(reference, spacing, max).collect();
        let (want, narrow_points, grid_cut) =
            expected_alternative_postures(&ik, reference, spacing, max);
        narrow += narrow_points;
        cut += usize::from(grid_cut);
        assert_eq!(
            got.len(),
            want.len(),
            "goal {i}, spacing {spacing}, max {max}: {got:?} against {want:?}"
        );
        for (g, w) in got.iter().zip(&want) {
            assert!(
                g.max_abs_diff(w) < 1e-12,
                "goal {i}, spacing {spacing}, max {max}: {g:?} against {w:?}"
            );
        }
        compared += 1;
    }
    // The comparison covers grids cut by joint limits and narrow intervals' points.
    assert!(compared > 2000, "only {compared} goals compared");
    assert!(cut > 500, "only {cut} goals had limits across the grid");
    assert!(
        narrow > 50,
        "only {narrow} narrow intervals' points were taken"
    );
}

#[test]
fn natural_swivel_puts_the_elbow_down_and_out() {
    let arm = scene_arm();
    // A forward reach at chest height.
    let goal = IkGoal::Position(arm.shoulder + DVec3::new(0.45, 0.0, -0.1));
    let ik = ReachIk::new(&arm, &goal).unwrap();
    let phi = ik.natural_swivel();
    assert!(
        (phi + 20f64.to_radians()).abs() < 0.05,
        "natural swivel {phi}"
    );
    let elbow = ik.elbow_position(phi);
    let centre = ik.elbow_circle().centre;
    assert!(elbow.z < centre.z, "elbow below the shoulder–wrist axis");
    assert!(elbow.y < centre.y, "elbow out (−y for a right arm)");
    let q = ik.solve(None).unwrap();
    assert!(arm.forward(&q).elbow.distance(elbow) < 1e-9);
    // The hand continues the forearm for a position goal.
    assert_eq!(&q.0[4..], &[0.0, 0.0, 0.0]);
}

#[test]
fn gimbal_locked_shoulder_and_wrist_still_reproduce_the_pose() {
    // q1 = π/2 aligns the flexion and rotation axes; q5 = π/2 (allowed by a wider wrist
    // limit here) aligns pronation and deviation. The decomposition must still land exactly.
    let mut limits = ArmModel::HUMAN_LIMITS;
    limits[5] = bevy_reach::arm::JointLimit::new(-2.0, 2.0);
    let arm = scene_arm().with_limits(limits);
    let mut rng = SplitMix64::new(9);
    for i in 0..500 {
        let mut q = random_posture(&arm, &mut rng);
        if i % 2 == 0 {
            q.0[1] = std::f64::consts::FRAC_PI_2;
        } else {
            q.0[5] = std::f64::consts::FRAC_PI_2;
        }
        let pose = arm.forward(&q);
        let goal = IkGoal::Pose {
            position: pose.wrist,
            orientation: pose.hand_rotation,
        };
        let ik = ReachIk::new(&arm, &goal).unwrap();
        let at_gimbal = ik.posture(ik.swivel_of(&q));
        let got = arm.forward(&at_gimbal);
        assert!(
            got.wrist.distance(pose.wrist) < 1e-6,
            "{q:?} -> {at_gimbal:?}"
        );
        assert!(
            got.elbow.distance(pose.elbow) < 1e-6,
            "{q:?} -> {at_gimbal:?}"
        );
        assert!(
            angle_between(got.hand_rotation, pose.hand_rotation) < 1e-6,
            "{q:?} -> {at_gimbal:?}"
        );
        let sol = ik.solve(None).unwrap();
        assert!(arm.within_limits(&sol, 1e-12));
        assert!(arm.forward(&sol).wrist.distance(pose.wrist) < 1e-6);
    }
}

#[test]
fn arbitrary_pose_goals_have_interval_ends_matching_a_scan() {
    // Goals not built from a posture: random positions and hand orientations, so intervals
    // are often empty, split or narrow.
    let arm = scene_arm();
    let mut rng = SplitMix64::new(10);
    let samples = 4000;
    let step = TAU / samples as f64;
    let mut nonempty = 0;
    for _ in 0..120 {
        let dir = DVec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        )
        .normalize();
        let position = arm.shoulder + dir * rng.range(0.2, 0.56);
        let orientation = DQuat::from_xyzw(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        )
        .normalize();
        let Ok(ik) = ReachIk::new(
            &arm,
            &IkGoal::Pose {
                position,
                orientation,
            },
        ) else {
            continue;
        };
        let intervals = ik.feasible_intervals();
        if !intervals.is_empty() {
            nonempty += 1;
        }
        let ends: Vec<f64> = intervals
            .iter()
            .flat_map(|iv| [iv.start, iv.end])
            .filter(|e| (e.abs() - PI).abs() > 1e-12)
            .collect();
        let scanned = scanned_ends(&ik, samples);
        for s in &scanned {
            let nearest = ends
                .iter()
                .map(|e| (e - s).abs())
                .fold(f64::INFINITY, f64::min);
            assert!(nearest < 1e-6, "scan end {s} vs closed form {ends:?}");
        }
        for iv in intervals.iter().filter(|iv| iv.width() >= 2.0 * step) {
            for e in [iv.start, iv.end] {
                if (e.abs() - PI).abs() <= 1e-12 {
                    continue;
                }
                let nearest = scanned
                    .iter()
                    .map(|s| (e - s).abs())
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    nearest < 1e-6,
                    "closed-form end {e} missing from scan {scanned:?}"
                );
            }
        }
        match ik.solve(None) {
            Ok(q) => {
                assert!(!intervals.is_empty());
                assert!(arm.within_limits(&q, 1e-12));
            }
            Err(e) => {
                assert_eq!(e, IkError::NoFeasibleSwivel);
                assert!(intervals.is_empty());
            }
        }
    }
    assert!(
        nonempty > 5,
        "only {nonempty} random pose goals were feasible"
    );
}
