//! The navigation modes by name: how travel is measured and whether robots move in
//! continuous space. One parser for the CLI, the trainer and the simulator's clients.

use std::fmt;
use std::str::FromStr;

use crate::MotionMode;

/// A navigation mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NavKind {
    /// Euclidean distance between cell centres (no obstacles).
    Direct,
    /// 4-connected A* on the grid (event-driven).
    Astar,
    /// 8-connected A* on the grid (event-driven).
    Astar8,
    /// Continuous motion along 4-connected A* paths with ORCA collision avoidance.
    Orca,
    /// Continuous motion along 4-connected A* paths, without avoidance.
    AstarContinuous,
}

impl NavKind {
    /// Every mode, in the order the help texts list them.
    pub const ALL: [NavKind; 5] =
        [NavKind::Direct, NavKind::Astar, NavKind::Astar8, NavKind::Orca, NavKind::AstarContinuous];

    /// The names, as an error message lists them.
    pub const NAMES: &'static str = "direct, astar, astar8, orca or astar-continuous";

    /// The mode's name.
    pub fn name(self) -> &'static str {
        match self {
            NavKind::Direct => "direct",
            NavKind::Astar => "astar",
            NavKind::Astar8 => "astar8",
            NavKind::Orca => "orca",
            NavKind::AstarContinuous => "astar-continuous",
        }
    }

    /// The continuous motion mode, or `None` for the event-driven metrics.
    pub fn motion(self) -> Option<MotionMode> {
        match self {
            NavKind::Orca => Some(MotionMode::Orca),
            NavKind::AstarContinuous => Some(MotionMode::Free),
            NavKind::Direct | NavKind::Astar | NavKind::Astar8 => None,
        }
    }

    /// Whether travel follows 4-connected A* paths on the grid (the metric the allocation
    /// service measures grid layouts with).
    pub fn is_four_connected_grid(self) -> bool {
        matches!(self, NavKind::Astar | NavKind::Orca | NavKind::AstarContinuous)
    }
}

impl fmt::Display for NavKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for NavKind {
    type Err = String;

    fn from_str(s: &str) -> Result<NavKind, String> {
        NavKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown navigation '{s}', expected {}", NavKind::NAMES))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for k in NavKind::ALL {
            assert_eq!(k.name().parse::<NavKind>(), Ok(k));
            assert!(NavKind::NAMES.contains(k.name()));
        }
        assert!("ORCA".parse::<NavKind>().unwrap_err().contains("expected direct, astar"));
        assert_eq!(NavKind::Orca.motion(), Some(MotionMode::Orca));
        assert_eq!(NavKind::Astar8.motion(), None);
    }
}
