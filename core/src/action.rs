//! The agent's discrete actions: core's own, which environments map to theirs (Habitat's
//! STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT, LOOK_UP, LOOK_DOWN).

/// One discrete action of the agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Action {
    Stop,
    Forward,
    TurnLeft,
    TurnRight,
    LookUp,
    LookDown,
}
