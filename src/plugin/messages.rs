//! What the plugin tells the game: reaches started, completed and failed.
//!
//! Each type is both a [`Message`] (read them in bulk with a [`MessageReader`]) and an
//! [`EntityEvent`] triggered on the character (watch one character with an observer,
//! `world.entity_mut(character).observe(|ev: On<ReachCompleted>| ...)`).

use bevy::prelude::*;

use super::components::ReachFailure;

/// A character started a reach: a goal was added, or changed after the previous reach ended.
#[derive(Message, EntityEvent, Clone, Debug, PartialEq)]
pub struct ReachStarted {
    /// The character.
    pub entity: Entity,
}

/// A character's wrist arrived at its goal.
#[derive(Message, EntityEvent, Clone, Debug, PartialEq)]
pub struct ReachCompleted {
    /// The character.
    pub entity: Entity,
}

/// A character's reach failed; its [`super::ReachState`] says the same.
#[derive(Message, EntityEvent, Clone, Debug, PartialEq)]
pub struct ReachFailed {
    /// The character.
    pub entity: Entity,
    /// Why.
    pub reason: ReachFailure,
}

/// What a character's systems want announced; collected while planners run in parallel and
/// sent afterwards, because messages and triggers need exclusive access.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum ReachNotice {
    Started,
    Completed,
    Failed(ReachFailure),
}

/// Sends the notices collected this tick as messages and entity events.
pub(crate) fn send_reach_notices(
    mut commands: Commands,
    mut characters: Query<(Entity, &mut super::systems::ArmPlanner)>,
    mut started: MessageWriter<ReachStarted>,
    mut completed: MessageWriter<ReachCompleted>,
    mut failed: MessageWriter<ReachFailed>,
) {
    for (entity, mut planner) in &mut characters {
        if planner.notices.is_empty() {
            continue;
        }
        for notice in std::mem::take(&mut planner.notices) {
            match notice {
                ReachNotice::Started => {
                    started.write(ReachStarted { entity });
                    commands.trigger(ReachStarted { entity });
                }
                ReachNotice::Completed => {
                    completed.write(ReachCompleted { entity });
                    commands.trigger(ReachCompleted { entity });
                }
                ReachNotice::Failed(reason) => {
                    failed.write(ReachFailed {
                        entity,
                        reason: reason.clone(),
                    });
                    commands.trigger(ReachFailed { entity, reason });
                }
            }
        }
    }
}
