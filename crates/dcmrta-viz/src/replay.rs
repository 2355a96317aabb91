//! A run as one self-contained HTML file: a canvas, a script and the run's frames as compact
//! data. No network, no external files; it opens in any current browser.
//!
//! The data: the layout as run-length cell classes; frame times in centiseconds; robot
//! positions quantised to 1/100 cell (coarser on layouts wider than 655 cells) as
//! little-endian `u16` pairs in base64; phases and goals as change events; the queue as a list
//! of changes; collisions as `(frame, a, b)` triples. A run with more robot-frames than
//! [`ReplayOptions::max_robot_frames`] keeps every k-th frame (collisions of dropped frames
//! move to the next kept one), so a 100-robot, 500-task run stays a few MB.
//!
//! The page plays the run (positions interpolated between frames), with play/pause, a speed
//! menu, a timeline and a clock. A URL fragment `#t=42.5&paused&speed=10` opens it at a time.
//! For automated checks the page keeps its state in attributes of `<html>`: `data-time`,
//! `data-frame`, `data-playing`, `data-robots`, `data-queued`, `data-canvas` (the map's box
//! in page pixels, `x,y,w,h`), `data-ready`, and `data-errors` (every script error and
//! `console.error`, empty when there were none).

use dcmrta_layout::{Cell, Layout};
use dcmrta_sim::{Frame, RobotPhase};
use serde_json::json;

use crate::VizError;
use crate::draw::{self, LEGEND, Swatch};
use crate::palette::{self, Rgb};

/// How a replay is made.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayOptions {
    /// The page's title and heading (what was run).
    pub title: String,
    /// Robot radius in cells.
    pub radius: f64,
    /// At most this many robot positions are stored (frames × robots); longer runs keep every
    /// k-th frame. Each costs about 5.3 bytes of the file.
    pub max_robot_frames: usize,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        Self { title: "dcmrta replay".into(), radius: 0.4, max_robot_frames: 500_000 }
    }
}

/// The page, with `{{TITLE}}`, `{{LEGEND}}` and `{{DATA}}` to fill in.
const TEMPLATE: &str = include_str!("replay.html");

/// The replay page of `frames` (in time order) on `layout`.
pub fn replay_html(
    layout: &Layout,
    frames: &[Frame],
    opts: &ReplayOptions,
) -> Result<String, VizError> {
    let mut recorder = ReplayRecorder::new(layout);
    for f in frames {
        recorder.push(f);
    }
    recorder.finish(layout, opts)
}

fn legend_item(swatch: Swatch, label: &str) -> String {
    let style = match swatch {
        Swatch::Disk(c) => {
            format!("background:{};border-radius:50%;border:1px solid #141414", palette::hex(c))
        }
        Swatch::Square(c) => format!("background:{};border:1px solid #999", palette::hex(c)),
        Swatch::Outline(c) => format!("border:2px solid {}", palette::hex(c)),
        Swatch::Ring(c) => format!("border:3px solid {};border-radius:50%", palette::hex(c)),
    };
    format!("<li><i style=\"{style}\"></i>{}</li>", escape_html(label))
}

fn escape_html(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Which recorded frames are kept: every `stride`-th and the last.
fn kept(len: usize, robots: usize, max_robot_frames: usize) -> (usize, Vec<usize>) {
    let budget = max_robot_frames.max(2);
    let stride = (len * robots.max(1)).div_ceil(budget).max(1);
    let mut keep: Vec<usize> = (0..len).step_by(stride).collect();
    if keep.last() != Some(&(len - 1)) {
        keep.push(len - 1);
    }
    (stride, keep)
}

/// Collects a run's frames for a replay as they come, already in the page's compact form
/// (about 4 bytes per robot and frame, plus changes), so that a long run with many robots does
/// not hold every [`Frame`] in memory. [`replay_html`] is this over a slice of frames.
#[derive(Debug, Clone)]
pub struct ReplayRecorder {
    width: u32,
    height: u32,
    scale: u32,
    ids: Vec<u32>,
    times: Vec<i64>,
    /// Quantised `x, y` per robot per frame.
    positions: Vec<u16>,
    /// `(frame, robot slot, phase, goal cell index or -1)` when a robot's phase or goal changes.
    events: Vec<(usize, usize, u8, i64)>,
    state: Vec<Option<(u8, i64)>>,
    /// `(frame, [pickup, drop, ...])` when the queue changes.
    queues: Vec<(usize, Vec<i64>)>,
    /// `(frame, a, b)` robot slots that started overlapping.
    collisions: Vec<(usize, usize, usize)>,
}

impl ReplayRecorder {
    /// An empty recorder for a run on `layout`.
    pub fn new(layout: &Layout) -> Self {
        let (width, height) = (layout.width(), layout.height());
        Self {
            width,
            height,
            // 1/100 cell, or as fine as u16 allows on layouts wider than 655 cells.
            scale: (65_535 / width.max(height)).min(100),
            ids: Vec::new(),
            times: Vec::new(),
            positions: Vec::new(),
            events: Vec::new(),
            state: Vec::new(),
            queues: Vec::new(),
            collisions: Vec::new(),
        }
    }

    /// Frames recorded so far.
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// Whether no frame was recorded.
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// Simulated time of the last frame, if any.
    pub fn last_time(&self) -> Option<f64> {
        self.times.last().map(|&t| t as f64 / 100.0)
    }

    /// Adds the next frame (frames come in time order). The first frame fixes the robots; a
    /// robot missing from a later frame stays where it was.
    pub fn push(&mut self, frame: &Frame) {
        if self.times.is_empty() {
            self.ids = frame.robots.iter().map(|r| r.id).collect();
            self.state = vec![None; self.ids.len()];
        }
        let k = self.times.len();
        let n = self.ids.len();
        self.times.push((frame.time * 100.0).round() as i64);
        let w = self.width;
        let cell_index = |c: Cell| i64::from(c.y) * i64::from(w) + i64::from(c.x);
        let scale = f64::from(self.scale);
        let quantise = |v: f64, max: u32| {
            let v = if v.is_finite() { v.clamp(0.0, f64::from(max)) } else { 0.0 };
            (v * scale).round() as u16
        };
        let base = self.positions.len();
        if k == 0 {
            self.positions.resize(base + 2 * n, 0);
        } else {
            self.positions.extend_from_within(base - 2 * n..base);
        }
        for slot in 0..n {
            let id = self.ids[slot];
            // Robots are listed by id; look the id up only if a frame lists them otherwise.
            let robot = match frame.robots.get(slot) {
                Some(r) if r.id == id => Some(r),
                _ => frame.robots.iter().find(|r| r.id == id),
            };
            let Some(r) = robot else { continue };
            self.positions[base + 2 * slot] = quantise(r.x, self.width);
            self.positions[base + 2 * slot + 1] = quantise(r.y, self.height);
            let phase = match r.phase {
                RobotPhase::Idle => 0u8,
                RobotPhase::ToPickup => 1,
                RobotPhase::ToDrop => 2,
            };
            let goal = r.goal.map_or(-1, cell_index);
            if self.state[slot] != Some((phase, goal)) {
                self.state[slot] = Some((phase, goal));
                self.events.push((k, slot, phase, goal));
            }
        }
        let queue: Vec<i64> =
            frame.queue.iter().flat_map(|&(p, d)| [cell_index(p), cell_index(d)]).collect();
        if self.queues.last().is_none_or(|(_, q)| *q != queue) {
            self.queues.push((k, queue));
        }
        let slot_of = |id: u32| self.ids.iter().position(|&i| i == id);
        for &(a, b) in &frame.collisions {
            if let (Some(a), Some(b)) = (slot_of(a), slot_of(b)) {
                self.collisions.push((k, a, b));
            }
        }
    }

    /// The replay page of the frames recorded.
    pub fn finish(&self, layout: &Layout, opts: &ReplayOptions) -> Result<String, VizError> {
        let data = self.encode(layout, opts)?;
        // JSON cannot contain `<` outside strings, and inside them `\u003c` means the same:
        // this keeps `</script>` (say, in a layout file's name) from ending the data block.
        let data = data.to_string().replace('<', "\\u003c");
        let title = escape_html(&opts.title);
        let legend: String =
            LEGEND.iter().map(|(swatch, label)| legend_item(*swatch, label)).collect();
        Ok(TEMPLATE
            .replace("{{TITLE}}", &title)
            .replace("{{LEGEND}}", &legend)
            .replace("{{DATA}}", &data))
    }

    fn encode(&self, layout: &Layout, opts: &ReplayOptions) -> Result<serde_json::Value, VizError> {
        if self.times.is_empty() {
            return Err(VizError::Empty("the run recorded no frames".into()));
        }
        if (layout.width(), layout.height()) != (self.width, self.height) {
            return Err(VizError::Draw("the frames were recorded on another layout".into()));
        }
        if !(opts.radius.is_finite() && opts.radius > 0.0) {
            return Err(VizError::Draw(format!("robot radius {} is not positive", opts.radius)));
        }
        let n = self.ids.len();
        let (stride, keep) = kept(self.times.len(), n, opts.max_robot_frames);
        // The kept frame that shows what happened at recorded frame `f`: the first kept one at
        // or after it.
        let shown_at = |f: usize| keep.partition_point(|&k| k < f);

        let times: Vec<i64> = keep.iter().map(|&f| self.times[f]).collect();
        let mut positions = Vec::with_capacity(keep.len() * n * 4);
        for &f in &keep {
            for v in &self.positions[2 * n * f..2 * n * (f + 1)] {
                positions.extend(v.to_le_bytes());
            }
        }
        // Phases and goals: each robot's state at each kept frame, as changes.
        let mut events: Vec<i64> = Vec::new();
        let mut state: Vec<Option<(u8, i64)>> = vec![None; n];
        let mut shown: Vec<Option<(u8, i64)>> = vec![None; n];
        let mut e = 0;
        for (k, &f) in keep.iter().enumerate() {
            while e < self.events.len() && self.events[e].0 <= f {
                let (_, slot, phase, goal) = self.events[e];
                state[slot] = Some((phase, goal));
                e += 1;
            }
            for slot in 0..n {
                if state[slot] != shown[slot]
                    && let Some((phase, goal)) = state[slot]
                {
                    events.extend([k as i64, slot as i64, i64::from(phase), goal]);
                    shown[slot] = state[slot];
                }
            }
        }
        // The queue at each kept frame, as changes.
        let mut queue_frames: Vec<usize> = Vec::new();
        let mut queues: Vec<&Vec<i64>> = Vec::new();
        let mut q = 0;
        for (k, &f) in keep.iter().enumerate() {
            while q + 1 < self.queues.len() && self.queues[q + 1].0 <= f {
                q += 1;
            }
            let current = &self.queues[q].1;
            if queues.last() != Some(&current) {
                queue_frames.push(k);
                queues.push(current);
            }
        }
        let collisions: Vec<usize> =
            self.collisions.iter().flat_map(|&(f, a, b)| [shown_at(f), a, b]).collect();

        let classes = draw::cell_classes(layout);
        let mut cells: Vec<u64> = Vec::new();
        for run in classes.chunk_by(|a, b| a == b) {
            cells.extend([u64::from(run[0]), run.len() as u64]);
        }
        let rgb = |c: Rgb| json!([c.0, c.1, c.2]);
        let cell_colours: Vec<serde_json::Value> =
            (0..=draw::UNREACHABLE).map(|c| rgb(draw::class_colour(c))).collect();
        Ok(json!({
            "version": 1,
            "width": self.width,
            "height": self.height,
            "cell": draw::cell_pixels(layout, 768),
            "cells": cells,
            "radius": opts.radius,
            "robots": n,
            "scale": self.scale,
            "stride": stride,
            "recorded_frames": self.times.len(),
            "times": times,
            "positions": base64(&positions),
            "events": events,
            "queue_frames": queue_frames,
            "queue": queues,
            "collisions": collisions,
            "colours": {
                "cells": cell_colours,
                "idle": rgb(palette::IDLE),
                "to_pickup": rgb(palette::TO_PICKUP),
                "to_drop": rgb(palette::TO_DROP),
                "edge": rgb(palette::ROBOT_EDGE),
                "queue_pickup": rgb(palette::QUEUE_PICKUP),
                "queue_drop": rgb(palette::QUEUE_DROP),
                "collision": rgb(palette::COLLISION),
            },
        }))
    }
}

#[cfg(test)]
fn encode(
    layout: &Layout,
    frames: &[Frame],
    opts: &ReplayOptions,
) -> Result<serde_json::Value, VizError> {
    let mut recorder = ReplayRecorder::new(layout);
    for f in frames {
        recorder.push(f);
    }
    recorder.encode(layout, opts)
}

/// Standard base64 with padding.
fn base64(bytes: &[u8]) -> String {
    use base64::Engine as _;
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use dcmrta_sim::RobotFrame;

    fn decode_base64(s: &str) -> Vec<u8> {
        use base64::Engine as _;
        base64::engine::general_purpose::STANDARD.decode(s).expect("valid base64")
    }

    fn frames(count: usize, robots: u32) -> Vec<Frame> {
        (0..count)
            .map(|i| Frame {
                time: i as f64 * 0.5,
                robots: (0..robots)
                    .map(|id| RobotFrame {
                        id,
                        x: 0.5 + (i % 7) as f64 * 0.123456,
                        y: 1.5 + f64::from(id),
                        phase: if i < 3 { RobotPhase::Idle } else { RobotPhase::ToPickup },
                        goal: (i >= 3).then_some(Cell::new(3, id)),
                    })
                    .collect(),
                queue: if i < 5 { vec![(Cell::new(1, 1), Cell::new(2, 2))] } else { vec![] },
                collisions: if i == 3 { vec![(0, 1)] } else { vec![] },
            })
            .collect()
    }

    #[test]
    fn data_is_compact_and_complete() {
        let layout = dcmrta_layout::builtin("direct:8x8").unwrap();
        let d = encode(&layout, &frames(10, 2), &ReplayOptions::default()).unwrap();
        assert_eq!(d["robots"], 2);
        assert_eq!(d["stride"], 1);
        assert_eq!(d["times"].as_array().unwrap().len(), 10);
        assert_eq!(d["times"][3], 150);
        let pos = decode_base64(d["positions"].as_str().unwrap());
        assert_eq!(pos.len(), 10 * 2 * 4);
        // Frame 1, robot 1: x = 0.623456 → 62, y = 2.5 → 250 (2-decimal quantisation).
        let at = |i: usize| u16::from_le_bytes([pos[2 * i], pos[2 * i + 1]]);
        assert_eq!((at(6), at(7)), (62, 250));
        // Each robot: idle at frame 0, to pickup of (3, id) from frame 3.
        assert_eq!(d["events"], json!([0, 0, 0, -1, 0, 1, 0, -1, 3, 0, 1, 3, 3, 1, 1, 11]));
        assert_eq!(d["queue_frames"], json!([0, 5]));
        assert_eq!(d["queue"], json!([[9, 18], []]));
        assert_eq!(d["collisions"], json!([3, 0, 1]));
        // direct:8x8 is free with derived drop columns: runs of free and drop cells.
        let total: u64 =
            d["cells"].as_array().unwrap().chunks(2).map(|c| c[1].as_u64().unwrap()).sum();
        assert_eq!(total, 64);
    }

    #[test]
    fn long_runs_are_subsampled_keeping_collisions_and_the_end() {
        let layout = dcmrta_layout::builtin("direct:8x8").unwrap();
        let opts = ReplayOptions { max_robot_frames: 8, ..Default::default() };
        let d = encode(&layout, &frames(10, 2), &opts).unwrap();
        // 20 robot-frames over a budget of 8: every 3rd frame, plus the last.
        assert_eq!(d["stride"], 3);
        assert_eq!(d["times"], json!([0, 150, 300, 450]));
        // The collision at frame 3 is kept frame 1; the queue empties at kept frame 2 (frame 6).
        assert_eq!(d["collisions"], json!([1, 0, 1]));
        assert_eq!(d["queue_frames"], json!([0, 2]));
    }

    #[test]
    fn page_is_self_contained_and_escaped() {
        let layout = dcmrta_layout::builtin("A").unwrap();
        let opts = ReplayOptions { title: "run </script><b>&".into(), ..Default::default() };
        let html = replay_html(&layout, &frames(4, 3), &opts).unwrap();
        assert!(html.starts_with("<!DOCTYPE html>"));
        assert!(!html.contains("{{"), "a placeholder was left");
        assert!(html.contains("run &lt;/script&gt;&lt;b&gt;&amp;"));
        assert_eq!(html.matches("</script>").count(), 3, "the title must not close a script");
        for banned in ["http://", "https://", "src=", "<link", "@import"] {
            assert!(!html.contains(banned), "{banned}");
        }
        let start = html.find("type=\"application/json\">").unwrap() + 24;
        let end = start + html[start..].find("</script>").unwrap();
        let data: serde_json::Value = serde_json::from_str(&html[start..end]).unwrap();
        assert_eq!(data["width"], 64);
        assert_eq!(data["cell"], 12);
        assert!(matches!(replay_html(&layout, &[], &opts), Err(VizError::Empty(_))));
    }
}
