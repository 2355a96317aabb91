//! One frame as a picture: the layout, robots by phase with lines to their goals, the queue's
//! unallocated pickups and drops, and the clock (the paper's Fig. 3).

use dcmrta_layout::Layout;
use dcmrta_sim::Frame;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::draw::{self, MapGeometry};
use crate::palette;
use crate::{VizError, draw_err, render_png, render_svg};

/// How a snapshot is drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct SnapshotOptions {
    /// First line of the picture (what was run).
    pub title: String,
    /// Robot radius in cells (the continuous modes' radius; 0.4 is a good size otherwise).
    pub radius: f64,
    /// About how many pixels the map takes on its longer side (cells are 1–16 pixels).
    pub map_pixels: u32,
}

impl Default for SnapshotOptions {
    fn default() -> Self {
        Self { title: String::new(), radius: 0.4, map_pixels: 768 }
    }
}

/// The frame whose time is nearest `time` (the earlier one on a tie), or `None` if there are
/// no frames or `time` is not a number.
pub fn nearest_frame(frames: &[Frame], time: f64) -> Option<&Frame> {
    if time.is_nan() {
        return None;
    }
    let i = frames.partition_point(|f| f.time < time);
    let after = frames.get(i);
    let before = i.checked_sub(1).and_then(|j| frames.get(j));
    match (before, after) {
        (Some(b), Some(a)) => Some(if time - b.time <= a.time - time { b } else { a }),
        (b, a) => b.or(a),
    }
}

const MARGIN: i32 = 12;
const HEADER: i32 = 64;
const LEGEND_WIDTH: i32 = 170;
const LEGEND_STEP: i32 = 24;

struct Plan {
    size: (u32, u32),
    map: MapGeometry,
}

fn plan(layout: &Layout, opts: &SnapshotOptions) -> Plan {
    let cell = draw::cell_pixels(layout, opts.map_pixels.max(1));
    let (mw, mh) = ((layout.width() * cell) as i32, (layout.height() * cell) as i32);
    let width = (MARGIN + mw + 16 + LEGEND_WIDTH + MARGIN).max(640);
    let height = HEADER + mh.max(draw::LEGEND.len() as i32 * LEGEND_STEP) + MARGIN;
    Plan {
        size: (width as u32, height as u32),
        map: MapGeometry { cell, origin: (MARGIN, HEADER) },
    }
}

fn paint<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    layout: &Layout,
    frame: &Frame,
    opts: &SnapshotOptions,
    plan: &Plan,
) -> Result<(), VizError> {
    let ink = RGBColor(palette::INK.0, palette::INK.1, palette::INK.2);
    root.fill(&WHITE).map_err(draw_err)?;
    let classes = draw::cell_classes(layout);
    draw::draw_layout(&root, layout, &classes, plan.map)?;
    draw::draw_frame(&root, frame, opts.radius, plan.map)?;
    let title = if opts.title.is_empty() { layout.name().to_string() } else { opts.title.clone() };
    root.draw(&Text::new(title, (MARGIN, 10), ("sans-serif", 18).into_font().color(&ink)))
        .map_err(draw_err)?;
    let (idle, to_pickup, to_drop) = draw::phase_counts(frame);
    let line = format!(
        "t = {:.1} s · {} queued task{} · robots: {idle} idle, {to_pickup} → pickup, {to_drop} → drop{}",
        frame.time,
        frame.queue.len(),
        if frame.queue.len() == 1 { "" } else { "s" },
        if frame.collisions.is_empty() {
            String::new()
        } else {
            format!(" · {} new collision(s)", frame.collisions.len())
        }
    );
    root.draw(&Text::new(line, (MARGIN, 38), ("sans-serif", 14).into_font().color(&ink)))
        .map_err(draw_err)?;
    let mw = (layout.width() * plan.map.cell) as i32;
    draw::draw_legend(&root, (MARGIN + mw + 16, HEADER + 4), LEGEND_STEP)
}

/// `frame` on `layout` as an SVG document.
pub fn snapshot_svg(
    layout: &Layout,
    frame: &Frame,
    opts: &SnapshotOptions,
) -> Result<String, VizError> {
    let plan = plan(layout, opts);
    render_svg(plan.size, |root| paint(root, layout, frame, opts, &plan))
}

/// `frame` on `layout` as a PNG file's bytes.
pub fn snapshot_png(
    layout: &Layout,
    frame: &Frame,
    opts: &SnapshotOptions,
) -> Result<Vec<u8>, VizError> {
    let plan = plan(layout, opts);
    render_png(plan.size, |root| paint(root, layout, frame, opts, &plan))
}

#[cfg(test)]
mod tests {
    use super::*;
    use dcmrta_layout::Cell;
    use dcmrta_sim::{RobotFrame, RobotPhase};

    pub(crate) fn frame(time: f64) -> Frame {
        Frame {
            time,
            robots: vec![
                RobotFrame { id: 0, x: 1.5, y: 1.5, phase: RobotPhase::Idle, goal: None },
                RobotFrame {
                    id: 1,
                    x: 5.0,
                    y: 3.5,
                    phase: RobotPhase::ToPickup,
                    goal: Some(Cell::new(7, 7)),
                },
                RobotFrame {
                    id: 2,
                    x: 5.6,
                    y: 3.5,
                    phase: RobotPhase::ToDrop,
                    goal: Some(Cell::new(0, 7)),
                },
            ],
            queue: vec![(Cell::new(2, 6), Cell::new(6, 0))],
            collisions: vec![(1, 2)],
        }
    }

    #[test]
    fn nearest_frame_picks_the_closest_time() {
        let frames: Vec<Frame> = [0.0, 0.5, 1.0].map(frame).to_vec();
        let at = |t| nearest_frame(&frames, t).map(|f| f.time);
        assert_eq!(at(-3.0), Some(0.0));
        assert_eq!(at(0.26), Some(0.5));
        assert_eq!(at(0.25), Some(0.0));
        assert_eq!(at(0.9), Some(1.0));
        assert_eq!(at(7.0), Some(1.0));
        assert_eq!(at(f64::NAN), None);
        assert_eq!(nearest_frame(&[], 1.0), None);
    }

    fn count(rgb: &[u8], c: palette::Rgb) -> usize {
        rgb.chunks(3).filter(|p| (p[0], p[1], p[2]) == c).count()
    }

    #[test]
    fn png_shows_layout_robots_queue_and_text() {
        let layout = dcmrta_layout::builtin("B").unwrap();
        let png = snapshot_png(&layout, &frame(42.5), &SnapshotOptions::default()).unwrap();
        let mut reader = png::Decoder::new(std::io::Cursor::new(png)).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        let rgb = &buf[..info.buffer_size()];
        // 64 cells of 12 px, the legend beside.
        assert_eq!(info.width, 12 + 768 + 16 + 170 + 12);
        assert!(count(rgb, palette::BLOCKED) > 20_000);
        for c in [
            palette::IDLE,
            palette::TO_PICKUP,
            palette::TO_DROP,
            palette::QUEUE_PICKUP,
            palette::COLLISION,
        ] {
            assert!(count(rgb, c) > 20, "{c:?}");
        }
        // Text was rasterised: dark pixels in the header band.
        let header = &rgb[..(info.width as usize * 60 * 3)];
        assert!(header.chunks(3).filter(|p| p[0] < 100 && p[1] < 100 && p[2] < 100).count() > 300);
    }

    #[test]
    fn svg_has_every_part() {
        let layout = dcmrta_layout::builtin("direct:8x8").unwrap();
        let svg = snapshot_svg(
            &layout,
            &frame(1.0),
            &SnapshotOptions { title: "my run".into(), ..Default::default() },
        )
        .unwrap();
        assert!(svg.starts_with("<svg"), "{}", &svg[..80]);
        assert!(svg.contains("my run"));
        assert!(svg.contains("t = 1.0 s"));
        for c in [
            palette::IDLE,
            palette::TO_PICKUP,
            palette::TO_DROP,
            palette::QUEUE_PICKUP,
            palette::QUEUE_DROP,
        ] {
            assert!(
                svg.contains(&palette::hex(c).to_uppercase()) || svg.contains(&palette::hex(c)),
                "{c:?}"
            );
        }
    }
}
