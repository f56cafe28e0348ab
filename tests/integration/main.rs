//! The crate's integration tests, one module per concern, in one test binary.
//!
//! Every test binary links all of Bevy (about 80 MB each in a debug build), so one binary
//! instead of twenty-two saves CI most of its disk and link time; the harness still runs the
//! tests of every module in parallel. `cargo test --test integration plugin_reach::` runs one
//! module's tests.

mod planner_support;
mod plugin_support;

mod arm_fk_ik;
#[cfg(feature = "gltf")]
mod character_glb;
mod character_rig;
mod collision_accuracy;
mod collision_depth;
mod collision_exact;
mod collision_scene_files;
#[cfg(all(feature = "gltf", feature = "window", feature = "picking"))]
mod examples_headless;
mod gpu_depth;
mod gpu_reach;
mod peer_task;
mod planner_dynamic;
mod planner_failures;
mod planner_joint_space;
mod planner_random;
mod planner_scenes;
mod plugin_failures;
mod plugin_many;
mod plugin_obstacles;
mod plugin_reach;
mod plugin_replanning;
mod plugin_schedule;
mod reach_bench;
mod scene_files;
