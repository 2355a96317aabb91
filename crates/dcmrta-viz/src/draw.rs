//! What replays and snapshots share: cell classes of a layout and drawing one frame with
//! plotters.

use dcmrta_layout::{CellKind, Layout};
use dcmrta_sim::{Frame, RobotPhase};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::palette::{self, Rgb};
use crate::{VizError, draw_err};

/// Cell classes as drawn (also the codes in the replay's data).
pub const FREE: u8 = 0;
/// Blocked.
pub const BLOCKED: u8 = 1;
/// Pickup (declared, or the derived shelf-access region).
pub const PICKUP: u8 = 2;
/// Drop (declared, or the derived side-wall region).
pub const DROP: u8 = 3;
/// Passable, outside the main area.
pub const UNREACHABLE: u8 = 4;

/// The colour of a cell class.
pub fn class_colour(class: u8) -> Rgb {
    match class {
        BLOCKED => palette::BLOCKED,
        PICKUP => palette::PICKUP,
        DROP => palette::DROP,
        UNREACHABLE => palette::UNREACHABLE,
        _ => palette::FREE,
    }
}

/// Each cell's class, row-major. Layouts that declare no pickup or drop cells (the SBPL
/// files) show the regions tasks are drawn from in `regions` mode
/// ([`Layout::pickup_region`], [`Layout::drop_region`]), unless a region is the whole main
/// area (an obstacle-free grid), which would only tint everything.
pub fn cell_classes(layout: &Layout) -> Vec<u8> {
    let mut classes: Vec<u8> = layout
        .kinds()
        .iter()
        .enumerate()
        .map(|(i, kind)| match kind {
            CellKind::Blocked => BLOCKED,
            CellKind::Pickup => PICKUP,
            CellKind::Drop => DROP,
            CellKind::Free if layout.in_main_area(layout.cell(i)) => FREE,
            CellKind::Free => UNREACHABLE,
        })
        .collect();
    let main = classes.iter().filter(|&&c| c == FREE).count();
    for (kind, class, region) in [
        (CellKind::Pickup, PICKUP, layout.pickup_region()),
        (CellKind::Drop, DROP, layout.drop_region()),
    ] {
        if layout.cells_of(kind).is_empty() && region.len() < main {
            for cell in region {
                classes[layout.index(cell)] = class;
            }
        }
    }
    classes
}

/// Horizontal runs `(row, first column, end column, class)` of cells that are not free.
pub fn runs(classes: &[u8], width: usize) -> Vec<(usize, usize, usize, u8)> {
    let mut out = Vec::new();
    for (y, row) in classes.chunks(width).enumerate() {
        let mut x = 0;
        while x < row.len() {
            let c = row[x];
            let start = x;
            while x < row.len() && row[x] == c {
                x += 1;
            }
            if c != FREE {
                out.push((y, start, x, c));
            }
        }
    }
    out
}

/// Pixels per cell so that the map is about `target` pixels on its longer side.
pub fn cell_pixels(layout: &Layout, target: u32) -> u32 {
    (target / layout.width().max(layout.height())).clamp(1, 16)
}

/// Where the map sits in a picture.
#[derive(Debug, Clone, Copy)]
pub struct MapGeometry {
    /// Pixels per cell.
    pub cell: u32,
    /// Top-left corner of the map in pixels.
    pub origin: (i32, i32),
}

impl MapGeometry {
    /// A point in cell units to pixels.
    fn px(&self, x: f64, y: f64) -> (i32, i32) {
        let s = f64::from(self.cell);
        (self.origin.0 + (x * s).round() as i32, self.origin.1 + (y * s).round() as i32)
    }
}

fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
}

/// A rectangle's outline as a closed path (the SVG backend ignores the stroke width of
/// outlined rectangles, not of paths).
fn outline(a: (i32, i32), b: (i32, i32), style: ShapeStyle) -> PathElement<(i32, i32)> {
    PathElement::new(vec![a, (b.0, a.1), b, (a.0, b.1), a, (b.0, a.1)], style)
}

/// Draws the layout: free background, then runs of the other classes.
pub fn draw_layout<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    layout: &Layout,
    classes: &[u8],
    g: MapGeometry,
) -> Result<(), VizError> {
    let s = g.cell as i32;
    let (w, h) = (layout.width() as i32, layout.height() as i32);
    let (ox, oy) = g.origin;
    area.draw(&Rectangle::new([(ox, oy), (ox + w * s, oy + h * s)], rgb(palette::FREE).filled()))
        .map_err(draw_err)?;
    for (y, x0, x1, class) in runs(classes, layout.width() as usize) {
        let (y, x0, x1) = (y as i32, x0 as i32, x1 as i32);
        area.draw(&Rectangle::new(
            [(ox + x0 * s, oy + y * s), (ox + x1 * s, oy + (y + 1) * s)],
            rgb(class_colour(class)).filled(),
        ))
        .map_err(draw_err)?;
    }
    Ok(())
}

/// Draws the moving parts of `frame` over the map: queued tasks, goal lines, robots (a disk
/// of `radius` cells each) and rings around robots in the frame's new collisions.
pub fn draw_frame<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    frame: &Frame,
    radius: f64,
    g: MapGeometry,
) -> Result<(), VizError> {
    let s = f64::from(g.cell);
    let line = if g.cell >= 8 { 2 } else { 1 };
    for &(p, d) in &frame.queue {
        let (a, b) = (
            g.px(f64::from(p.x) + 0.5, f64::from(p.y) + 0.5),
            g.px(f64::from(d.x) + 0.5, f64::from(d.y) + 0.5),
        );
        area.draw(&PathElement::new(
            vec![a, b],
            rgb(palette::QUEUE_PICKUP).mix(0.3).stroke_width(1),
        ))
        .map_err(draw_err)?;
    }
    for &(p, d) in &frame.queue {
        let inset = 0.15;
        let (a, b) = (
            g.px(f64::from(d.x) + inset, f64::from(d.y) + inset),
            g.px(f64::from(d.x) + 1.0 - inset, f64::from(d.y) + 1.0 - inset),
        );
        area.draw(&outline(a, b, rgb(palette::QUEUE_DROP).stroke_width(line))).map_err(draw_err)?;
        let (a, b) = (
            g.px(f64::from(p.x) + inset, f64::from(p.y) + inset),
            g.px(f64::from(p.x) + 1.0 - inset, f64::from(p.y) + 1.0 - inset),
        );
        area.draw(&Rectangle::new([a, b], rgb(palette::QUEUE_PICKUP).filled()))
            .map_err(draw_err)?;
    }
    for r in &frame.robots {
        if let Some(goal) = r.goal {
            let c = palette::phase_colour(r.phase);
            let pts = vec![g.px(r.x, r.y), g.px(f64::from(goal.x) + 0.5, f64::from(goal.y) + 0.5)];
            area.draw(&PathElement::new(pts, rgb(c).mix(0.8).stroke_width(line)))
                .map_err(draw_err)?;
        }
    }
    let r_px = ((radius * s).round() as u32).max(2);
    for r in &frame.robots {
        let centre = g.px(r.x, r.y);
        area.draw(&Circle::new(centre, r_px, rgb(palette::phase_colour(r.phase)).filled()))
            .map_err(draw_err)?;
        if g.cell >= 6 {
            area.draw(&Circle::new(centre, r_px, rgb(palette::ROBOT_EDGE).stroke_width(1)))
                .map_err(draw_err)?;
        }
    }
    for &(a, b) in &frame.collisions {
        for id in [a, b] {
            if let Some(r) = frame.robots.iter().find(|r| r.id == id) {
                area.draw(&Circle::new(
                    g.px(r.x, r.y),
                    r_px + 3,
                    rgb(palette::COLLISION).stroke_width(3),
                ))
                .map_err(draw_err)?;
            }
        }
    }
    Ok(())
}

/// Counts of robots per phase: (idle, to pickup, to drop).
pub fn phase_counts(frame: &Frame) -> (usize, usize, usize) {
    let count = |p: RobotPhase| frame.robots.iter().filter(|r| r.phase == p).count();
    (count(RobotPhase::Idle), count(RobotPhase::ToPickup), count(RobotPhase::ToDrop))
}

/// One legend entry: how it is drawn and its label.
#[derive(Debug, Clone, Copy)]
pub enum Swatch {
    /// A filled disk.
    Disk(Rgb),
    /// A filled square.
    Square(Rgb),
    /// An outlined square.
    Outline(Rgb),
    /// A ring.
    Ring(Rgb),
}

/// The legend of replays and snapshots.
pub const LEGEND: [(Swatch, &str); 10] = [
    (Swatch::Disk(palette::IDLE), "robot, idle"),
    (Swatch::Disk(palette::TO_PICKUP), "robot → pickup"),
    (Swatch::Disk(palette::TO_DROP), "robot → drop"),
    (Swatch::Square(palette::QUEUE_PICKUP), "queued pickup"),
    (Swatch::Outline(palette::QUEUE_DROP), "queued drop"),
    (Swatch::Ring(palette::COLLISION), "collision"),
    (Swatch::Square(palette::BLOCKED), "shelf / wall"),
    (Swatch::Square(palette::PICKUP), "pickup cells"),
    (Swatch::Square(palette::DROP), "drop cells"),
    (Swatch::Square(palette::FREE), "free"),
];

/// Draws [`LEGEND`] as a column from `top_left`, `step` pixels per entry.
pub fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    top_left: (i32, i32),
    step: i32,
) -> Result<(), VizError> {
    let font = ("sans-serif", 14).into_font().color(&rgb(palette::INK));
    let (x, mut y) = top_left;
    let k = 12;
    for (swatch, label) in LEGEND {
        let c = (x + k / 2, y + k / 2);
        let square = [(x, y), (x + k, y + k)];
        match swatch {
            Swatch::Disk(col) => {
                area.draw(&Circle::new(c, (k / 2) as u32, rgb(col).filled())).map_err(draw_err)?;
                area.draw(&Circle::new(
                    c,
                    (k / 2) as u32,
                    rgb(palette::ROBOT_EDGE).stroke_width(1),
                ))
                .map_err(draw_err)?;
            }
            Swatch::Square(col) => {
                area.draw(&Rectangle::new(square, rgb(col).filled())).map_err(draw_err)?;
                area.draw(&Rectangle::new(square, rgb(palette::INK).mix(0.4).stroke_width(1)))
                    .map_err(draw_err)?;
            }
            Swatch::Outline(col) => {
                area.draw(&outline(square[0], square[1], rgb(col).stroke_width(2)))
                    .map_err(draw_err)?;
            }
            Swatch::Ring(col) => {
                area.draw(&Circle::new(c, (k / 2) as u32, rgb(col).stroke_width(3)))
                    .map_err(draw_err)?;
            }
        }
        area.draw(&Text::new(
            label,
            (x + k + 8, c.1),
            font.pos(Pos::new(HPos::Left, VPos::Center)),
        ))
        .map_err(draw_err)?;
        y += step;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classes_and_runs() {
        let layout = dcmrta_layout::parse_json(
            r##"{"name": "t", "rows": ["...P", "D..#", "#.#."]}"##,
            "t.json",
        )
        .unwrap();
        let classes = cell_classes(&layout);
        // (3, 2) is free but cut off from the main area.
        assert_eq!(classes, vec![0, 0, 0, 2, 3, 0, 0, 1, 1, 0, 1, 4]);
        assert_eq!(
            runs(&classes, 4),
            vec![
                (0, 3, 4, 2),
                (1, 0, 1, 3),
                (1, 3, 4, 1),
                (2, 0, 1, 1),
                (2, 2, 3, 1),
                (2, 3, 4, 4)
            ]
        );
    }

    #[test]
    fn derived_regions_are_shown_for_sbpl_layouts() {
        let layout = dcmrta_layout::builtin("A").unwrap();
        let classes = cell_classes(&layout);
        assert!(classes.contains(&PICKUP) && classes.contains(&DROP) && classes.contains(&BLOCKED));
        // An obstacle-free grid gets no tint: its derived regions would be everything.
        let open = dcmrta_layout::builtin("direct:8x8").unwrap();
        let classes = cell_classes(&open);
        assert!(classes.iter().all(|&c| c == FREE || c == DROP), "{classes:?}");
    }
}
