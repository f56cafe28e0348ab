//! Many characters, each with its own goal, planned independently in one world.

use bevy::prelude::*;
use bevy_reach::prelude::*;

use crate::plugin_support::*;

fn twenty_characters_reach(plugin: ReachPlannerPlugin) {
    let scene = load_scene("cube");
    let mut app = app(plugin);
    listen(&mut app);
    let mut characters = Vec::new();
    let mut goals = Vec::new();
    for i in 0..20 {
        // A 5 x 4 grid, 2 m apart: each character with its own torso and cube.
        let offset = Vec3::new((i % 5) as f32 * 2.0, 0.0, (i / 5) as f32 * 2.0);
        let c = spawn_scene_character(&mut app, &scene, offset);
        // Each its own goal: the scene's goal moved up and down a little.
        let goal = c.goal + Vec3::new(0.0, (i as f32 - 10.0) * 0.006, 0.0);
        app.world_mut()
            .entity_mut(c.character)
            .insert(ReachGoal::point(goal));
        characters.push((c.character, c.rig.clone()));
        goals.push(goal);
    }
    let (frames, worst) = run_checked(&mut app, &characters, 900, |app| {
        characters
            .iter()
            .all(|(c, _)| state(app, *c).is_reached() || state(app, *c).is_failed())
    });
    for ((c, rig), goal) in characters.iter().zip(&goals) {
        let s = state(&app, *c);
        assert!(
            s.is_reached(),
            "character {c} after {frames} frames: {:?}",
            s.phase()
        );
        assert!(wrist(&app, rig).distance(*goal) <= 0.0101);
    }
    assert!(worst >= 0.0);
    eprintln!("20 characters reached in {frames} frames, worst clearance {worst:.4} m");
    let heard = app.world().resource::<Heard>();
    assert_eq!(heard.completed.len(), 20);
    assert!(heard.failed.is_empty());
}

#[test]
fn twenty_characters_reach_at_once_with_per_character_backends() {
    twenty_characters_reach(test_plugin());
}

#[test]
fn twenty_characters_reach_at_once_with_one_shared_backend() {
    twenty_characters_reach(test_plugin().with_backend_sharing(BackendSharing::Shared));
}
