//! The colours of every picture (replays, snapshots, plots), as sRGB triples.
//!
//! They are part of the interface: a test can count a screenshot's pixels of [`BLOCKED`] or of
//! the robot colours to see that the layout and the robots were drawn.

/// An sRGB colour.
pub type Rgb = (u8, u8, u8);

/// Open floor.
pub const FREE: Rgb = (250, 250, 246);
/// Obstacles: shelves, racks, walls.
pub const BLOCKED: Rgb = (68, 74, 82);
/// Pickup cells (shelf access), declared or derived.
pub const PICKUP: Rgb = (250, 228, 190);
/// Drop cells (stations), declared or derived.
pub const DROP: Rgb = (200, 224, 246);
/// Passable cells outside the main area (no robot or task ever goes there).
pub const UNREACHABLE: Rgb = (212, 212, 208);

/// A robot without a task.
pub const IDLE: Rgb = (31, 119, 180);
/// A robot driving to its task's pickup.
pub const TO_PICKUP: Rgb = (44, 160, 44);
/// A robot carrying its task to the drop.
pub const TO_DROP: Rgb = (148, 103, 189);
/// The robots' outline.
pub const ROBOT_EDGE: Rgb = (20, 20, 20);

/// The pickup of a queued, unallocated task.
pub const QUEUE_PICKUP: Rgb = (214, 39, 40);
/// The drop of a queued, unallocated task.
pub const QUEUE_DROP: Rgb = (255, 127, 14);
/// The ring flashed around robots that just collided.
pub const COLLISION: Rgb = (255, 0, 255);

/// Text and axes.
pub const INK: Rgb = (34, 34, 34);

/// Bar colours of a plot's policies, in order (repeating).
pub const SERIES: [Rgb; 6] =
    [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75)];

/// The colour of a robot in `phase`.
pub fn phase_colour(phase: dcmrta_sim::RobotPhase) -> Rgb {
    match phase {
        dcmrta_sim::RobotPhase::Idle => IDLE,
        dcmrta_sim::RobotPhase::ToPickup => TO_PICKUP,
        dcmrta_sim::RobotPhase::ToDrop => TO_DROP,
    }
}

/// `#rrggbb`.
pub fn hex(c: Rgb) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_are_distinct() {
        let all = [
            FREE,
            BLOCKED,
            PICKUP,
            DROP,
            UNREACHABLE,
            IDLE,
            TO_PICKUP,
            TO_DROP,
            ROBOT_EDGE,
            QUEUE_PICKUP,
            QUEUE_DROP,
            COLLISION,
        ];
        for (i, a) in all.iter().enumerate() {
            for b in &all[i + 1..] {
                let d = (i32::from(a.0) - i32::from(b.0)).abs()
                    + (i32::from(a.1) - i32::from(b.1)).abs()
                    + (i32::from(a.2) - i32::from(b.2)).abs();
                assert!(d > 30, "{a:?} vs {b:?}");
            }
        }
        assert_eq!(hex(BLOCKED), "#444a52");
    }
}
