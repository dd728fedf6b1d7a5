//! Habitat's discrete action space.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Habitat's discrete actions, in habitat-lab's index order (0..=5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    Stop,
    MoveForward,
    TurnLeft,
    TurnRight,
    LookUp,
    LookDown,
}

impl Action {
    pub const ALL: [Action; 6] = [Action::Stop, Action::MoveForward, Action::TurnLeft, Action::TurnRight, Action::LookUp, Action::LookDown];

    /// habitat-lab's action index.
    pub fn id(self) -> u8 {
        self as u8
    }
    pub fn from_id(id: u8) -> Option<Action> {
        Action::ALL.get(id as usize).copied()
    }
    pub fn name(self) -> &'static str {
        match self {
            Action::Stop => "stop",
            Action::MoveForward => "move_forward",
            Action::TurnLeft => "turn_left",
            Action::TurnRight => "turn_right",
            Action::LookUp => "look_up",
            Action::LookDown => "look_down",
        }
    }
}

impl fmt::Display for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Action {
    type Err = String;
    /// Accepts the snake_case names (any case, e.g. habitat's "MOVE_FORWARD") or the ids "0".."5".
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim();
        if let Ok(id) = t.parse::<u8>() {
            return Action::from_id(id).ok_or_else(|| format!("unknown action id {id} (expected 0..=5)"));
        }
        Action::ALL.into_iter().find(|a| a.name().eq_ignore_ascii_case(t)).ok_or_else(|| {
            let names: Vec<_> = Action::ALL.iter().map(|a| a.name()).collect();
            format!("unknown action '{s}' (expected one of {})", names.join(", "))
        })
    }
}

impl TryFrom<u8> for Action {
    type Error = String;
    fn try_from(id: u8) -> Result<Self, Self::Error> {
        Action::from_id(id).ok_or_else(|| format!("unknown action id {id} (expected 0..=5)"))
    }
}
