//! Task streams: the paper's "designated" generator and task lists read from text.
//!
//! Two seeded modes ([`TaskMode`]):
//! - **Gaussian clusters**, as in the DC-MRTA authors' code: five clusters with means
//!   (11, 10), (29, 29), (48, 16), (48, 29), (4, 54) and σ = 5 cells on a 64×64 grid, read as
//!   (x = column, y = row) and scaled to the layout (x by width/64, y by height/64, σ likewise
//!   per axis). A cell is drawn by picking a cluster uniformly, sampling both coordinates from
//!   the normal, and rounding to the nearest cell; a cell outside the grid or outside the main
//!   area (blocked, or cut off from the rest) is rejected and drawn again. Origin and
//!   destination are drawn independently; a destination equal to the origin is drawn again.
//! - **Regions**: the origin uniformly from the layout's pickup region and the destination
//!   uniformly from its drop region ([`Layout::pickup_region`], [`Layout::drop_region`]).
//!
//! Task lists can also be given as CSV (header `origin_x,origin_y,destination_x,destination_y`,
//! optional `id` column) or JSON (an array of `{"id"?, "origin": {"x","y"}, "destination":
//! {"x","y"}}`); every cell must lie in the layout's main area.

use std::str::FromStr;

use dcmrta_alloc::Task;
use dcmrta_layout::{Cell, Layout};
use rand::Rng;
use serde::Deserialize;
use thiserror::Error;

use crate::rng::{Stream, standard_normal, stream};

/// Cluster means of the authors' generator on a 64×64 grid, as (x, y).
pub const PAPER_CLUSTER_MEANS: [(f64, f64); 5] =
    [(11.0, 10.0), (29.0, 29.0), (48.0, 16.0), (48.0, 29.0), (4.0, 54.0)];

/// Cluster standard deviation of the authors' generator on a 64×64 grid, in cells.
pub const PAPER_SIGMA: f64 = 5.0;

/// Draws per cell before the generator gives up on a layout whose clusters fall on too few
/// usable cells.
const MAX_DRAWS: usize = 100_000;

/// How a seeded task stream places pickups and drops.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TaskMode {
    /// Five Gaussian clusters, as in the authors' code (the default).
    #[default]
    Gaussian,
    /// Pickups from the pickup region, drops from the drop region.
    Regions,
}

impl FromStr for TaskMode {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "gaussian" => Ok(TaskMode::Gaussian),
            "regions" => Ok(TaskMode::Regions),
            other => Err(format!("unknown task mode '{other}', expected gaussian or regions")),
        }
    }
}

/// Why tasks could not be generated or read.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TaskError {
    /// The text could not be parsed.
    #[error("{source_name}:{line}: {message}")]
    Parse {
        /// Input name.
        source_name: String,
        /// 1-based line (for JSON, the line where the error was found).
        line: usize,
        /// What was expected.
        message: String,
    },
    /// A task's cell is outside the layout's main area.
    #[error(
        "{source_name}:{line}: task {id}: {which} {cell} is not a reachable free cell of layout '{layout}'"
    )]
    BadCell {
        /// Input name.
        source_name: String,
        /// 1-based line of the task.
        line: usize,
        /// The task's id.
        id: u64,
        /// `origin` or `destination`.
        which: &'static str,
        /// The offending cell.
        cell: Cell,
        /// The layout's name.
        layout: String,
    },
    /// The generator could not find usable cells.
    #[error("cannot place tasks on layout '{layout}': {reason}")]
    CannotPlace {
        /// The layout's name.
        layout: String,
        /// Why.
        reason: String,
    },
    /// The list has no task.
    #[error("{0}: the task list is empty")]
    Empty(String),
}

/// `count` tasks with ids `0..count`, drawn from the seeded stream for `seed`.
pub fn generate_tasks(
    layout: &Layout,
    mode: TaskMode,
    count: usize,
    seed: u64,
) -> Result<Vec<Task>, TaskError> {
    let mut rng = stream(seed, Stream::Tasks);
    let cannot = |reason: &str| TaskError::CannotPlace {
        layout: layout.name().to_string(),
        reason: reason.to_string(),
    };
    let mut tasks = Vec::with_capacity(count);
    match mode {
        TaskMode::Gaussian => {
            let sx = f64::from(layout.width()) / 64.0;
            let sy = f64::from(layout.height()) / 64.0;
            let draw = |rng: &mut rand_chacha::ChaCha8Rng| -> Option<Cell> {
                (0..MAX_DRAWS).find_map(|_| {
                    let (mx, my) =
                        PAPER_CLUSTER_MEANS[rng.random_range(0..PAPER_CLUSTER_MEANS.len())];
                    let x = (mx * sx + PAPER_SIGMA * sx * standard_normal(rng)).round();
                    let y = (my * sy + PAPER_SIGMA * sy * standard_normal(rng)).round();
                    let inside = x >= 0.0
                        && y >= 0.0
                        && x < f64::from(layout.width())
                        && y < f64::from(layout.height());
                    let cell = Cell::new(x as u32, y as u32);
                    (inside && layout.in_main_area(cell)).then_some(cell)
                })
            };
            for id in 0..count as u64 {
                let origin = draw(&mut rng)
                    .ok_or_else(|| cannot("the Gaussian clusters cover no reachable free cell"))?;
                let destination = (0..MAX_DRAWS)
                    .find_map(|_| draw(&mut rng).filter(|&d| d != origin))
                    .ok_or_else(|| cannot("the Gaussian clusters cover only one reachable cell"))?;
                tasks.push(Task { id, origin, destination });
            }
        }
        TaskMode::Regions => {
            let pickups = layout.pickup_region();
            let drops = layout.drop_region();
            if pickups.is_empty() || drops.is_empty() {
                return Err(cannot("the pickup or drop region is empty"));
            }
            for id in 0..count as u64 {
                let origin = pickups[rng.random_range(0..pickups.len())];
                let destination = (0..MAX_DRAWS)
                    .map(|_| drops[rng.random_range(0..drops.len())])
                    .find(|&d| d != origin)
                    .ok_or_else(|| {
                        cannot("the pickup and drop regions are the same single cell")
                    })?;
                tasks.push(Task { id, origin, destination });
            }
        }
    }
    Ok(tasks)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonTask {
    id: Option<u64>,
    origin: Cell,
    destination: Cell,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CsvTask {
    id: Option<u64>,
    origin_x: u32,
    origin_y: u32,
    destination_x: u32,
    destination_y: u32,
}

/// Parses a task list for `layout` from CSV or JSON text (chosen by the extension of
/// `source_name`, else by whether the text starts with `[`). Tasks without an id are numbered
/// by their position in the list.
pub fn parse_tasks(text: &str, source_name: &str, layout: &Layout) -> Result<Vec<Task>, TaskError> {
    let lower = source_name.to_ascii_lowercase();
    let json = lower.ends_with(".json")
        || (!lower.ends_with(".csv") && text.trim_start().starts_with('['));
    let parse_err = |line: usize, message: String| TaskError::Parse {
        source_name: source_name.to_string(),
        line,
        message,
    };
    // (line, task) pairs: lines let a bad cell be reported where it is.
    let mut raw: Vec<(usize, Option<u64>, Cell, Cell)> = Vec::new();
    if json {
        let items: Vec<JsonTask> =
            serde_json::from_str(text).map_err(|e| parse_err(e.line(), e.to_string()))?;
        // serde_json does not give per-element positions; report the element number instead.
        raw.extend(
            items.into_iter().enumerate().map(|(i, t)| (i + 1, t.id, t.origin, t.destination)),
        );
    } else {
        let mut reader =
            csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(text.as_bytes());
        let headers = reader.headers().map_err(|e| parse_err(1, e.to_string()))?.clone();
        for need in ["origin_x", "origin_y", "destination_x", "destination_y"] {
            if !headers.iter().any(|h| h == need) {
                return Err(parse_err(
                    1,
                    format!(
                        "missing column '{need}' (header must name origin_x,origin_y,destination_x,destination_y and optionally id)"
                    ),
                ));
            }
        }
        for record in reader.deserialize::<CsvTask>() {
            let record = record.map_err(|e| {
                let line = e.position().map_or(0, |p| p.line() as usize);
                parse_err(line, e.to_string())
            })?;
            let line = raw.len() + 2;
            raw.push((
                line,
                record.id,
                Cell::new(record.origin_x, record.origin_y),
                Cell::new(record.destination_x, record.destination_y),
            ));
        }
    }
    if raw.is_empty() {
        return Err(TaskError::Empty(source_name.to_string()));
    }
    let mut tasks = Vec::with_capacity(raw.len());
    let mut seen = std::collections::HashSet::new();
    for (i, (line, id, origin, destination)) in raw.into_iter().enumerate() {
        let id = id.unwrap_or(i as u64);
        if !seen.insert(id) {
            return Err(parse_err(line, format!("duplicate task id {id}")));
        }
        for (which, cell) in [("origin", origin), ("destination", destination)] {
            if !layout.in_main_area(cell) {
                return Err(TaskError::BadCell {
                    source_name: source_name.to_string(),
                    line,
                    id,
                    which,
                    cell,
                    layout: layout.name().to_string(),
                });
            }
        }
        tasks.push(Task { id, origin, destination });
    }
    Ok(tasks)
}

#[cfg(test)]
mod tests {
    use dcmrta_layout::{CellKind, Layout};

    use super::*;

    fn open(w: u32, h: u32) -> Layout {
        Layout::new("open", w, h, vec![CellKind::Free; (w * h) as usize]).unwrap()
    }

    #[test]
    fn gaussian_stream_is_seeded_and_valid() {
        let mut cells = vec![CellKind::Free; 64 * 64];
        for x in 10..30 {
            cells[6 * 64 + x] = CellKind::Blocked;
        }
        let layout = Layout::new("t", 64, 64, cells).unwrap();
        let a = generate_tasks(&layout, TaskMode::Gaussian, 500, 7).unwrap();
        assert_eq!(a, generate_tasks(&layout, TaskMode::Gaussian, 500, 7).unwrap());
        assert_ne!(a, generate_tasks(&layout, TaskMode::Gaussian, 500, 8).unwrap());
        assert!(
            a.iter().all(|t| layout.in_main_area(t.origin) && layout.in_main_area(t.destination))
        );
        assert!(a.iter().all(|t| t.origin != t.destination));
        assert_eq!(a.iter().map(|t| t.id).collect::<Vec<_>>(), (0..500).collect::<Vec<_>>());
        // Clustered: most origins lie within 3σ of some mean.
        let near = a
            .iter()
            .filter(|t| {
                PAPER_CLUSTER_MEANS.iter().any(|&(mx, my)| {
                    let (dx, dy) = (f64::from(t.origin.x) - mx, f64::from(t.origin.y) - my);
                    (dx * dx + dy * dy).sqrt() <= 15.0
                })
            })
            .count();
        assert!(near >= 480, "{near} of 500 origins near a cluster");
    }

    /// The first tasks of seed 1 on an open 64×64 grid, pinned so that a change to the stream
    /// (and so to every published number) cannot go unnoticed.
    #[test]
    fn gaussian_stream_is_pinned() {
        let t = generate_tasks(&open(64, 64), TaskMode::Gaussian, 3, 1).unwrap();
        let got: Vec<_> =
            t.iter().map(|t| (t.origin.x, t.origin.y, t.destination.x, t.destination.y)).collect();
        assert_eq!(got, PINNED);
    }
    const PINNED: [(u32, u32, u32, u32); 3] = [(6, 58, 8, 59), (31, 27, 7, 50), (17, 7, 6, 55)];

    #[test]
    fn scaled_to_layout() {
        let t = generate_tasks(&open(256, 256), TaskMode::Gaussian, 300, 3).unwrap();
        let max_x = t.iter().map(|t| t.origin.x).max().unwrap();
        assert!(max_x > 200, "clusters scale with the layout, max x {max_x}");
    }

    #[test]
    fn regions_mode_uses_regions() {
        let rows = ["D....P", "D.##.P", "D....P"];
        let cells = rows
            .iter()
            .flat_map(|r| r.chars())
            .map(|c| match c {
                '#' => CellKind::Blocked,
                'P' => CellKind::Pickup,
                'D' => CellKind::Drop,
                _ => CellKind::Free,
            })
            .collect();
        let layout = Layout::new("r", 6, 3, cells).unwrap();
        let t = generate_tasks(&layout, TaskMode::Regions, 50, 1).unwrap();
        assert!(t.iter().all(|t| t.origin.x == 5 && t.destination.x == 0));
    }

    #[test]
    fn impossible_clusters_are_an_error() {
        // A 64×64 grid whose only free cells are a far corner the clusters never reach.
        let mut cells = vec![CellKind::Blocked; 64 * 64];
        cells[63] = CellKind::Free;
        let layout = Layout::new("corner", 64, 64, cells).unwrap();
        let err = generate_tasks(&layout, TaskMode::Gaussian, 1, 1).unwrap_err();
        assert!(matches!(err, TaskError::CannotPlace { .. }), "{err}");
    }

    /// (id, origin x, origin y, destination x, destination y).
    type Row = (u64, u32, u32, u32, u32);

    fn check_parse(text: &str, name: &str, expected: Result<Vec<Row>, &str>) {
        let got = parse_tasks(text, name, &open(8, 8));
        match (got, expected) {
            (Ok(t), Ok(e)) => {
                let t: Vec<_> = t
                    .iter()
                    .map(|t| (t.id, t.origin.x, t.origin.y, t.destination.x, t.destination.y))
                    .collect();
                assert_eq!(t, e, "{text}");
            }
            (Err(g), Err(e)) => assert_eq!(g.to_string(), e, "{text}"),
            (g, e) => panic!("{text}: got {g:?}, expected {e:?}"),
        }
    }

    #[test]
    fn parse_csv_and_json() {
        check_parse(
            "origin_x,origin_y,destination_x,destination_y\n1,2,3,4\n5,6,7,0\n",
            "t.csv",
            Ok(vec![(0, 1, 2, 3, 4), (1, 5, 6, 7, 0)]),
        );
        check_parse(
            "id,origin_x,origin_y,destination_x,destination_y\n9, 1,2,3,4\n",
            "t.csv",
            Ok(vec![(9, 1, 2, 3, 4)]),
        );
        check_parse(
            r#"[{"origin":{"x":1,"y":2},"destination":{"x":3,"y":4}}]"#,
            "t.json",
            Ok(vec![(0, 1, 2, 3, 4)]),
        );
        check_parse(
            "origin_x,origin_y,destination_x\n1,2,3\n",
            "t.csv",
            Err(
                "t.csv:1: missing column 'destination_y' (header must name origin_x,origin_y,destination_x,destination_y and optionally id)",
            ),
        );
        check_parse(
            "origin_x,origin_y,destination_x,destination_y\n1,2,3,4\n1,x,3,4\n",
            "t.csv",
            Err(
                "t.csv:3: CSV deserialize error: record 2 (line: 3, byte: 54): field 1: invalid digit found in string",
            ),
        );
        check_parse(
            "origin_x,origin_y,destination_x,destination_y\n1,2,3,9\n",
            "t.csv",
            Err(
                "t.csv:2: task 0: destination (3, 9) is not a reachable free cell of layout 'open'",
            ),
        );
        check_parse(
            "id,origin_x,origin_y,destination_x,destination_y\n1,1,1,1,1\n1,2,2,2,2\n",
            "t.csv",
            Err("t.csv:3: duplicate task id 1"),
        );
        check_parse(
            "origin_x,origin_y,destination_x,destination_y\n",
            "t.csv",
            Err("t.csv: the task list is empty"),
        );
        check_parse(
            "[{\"origin\":{\"x\":1},\n\"destination\":{\"x\":3,\"y\":4}}]",
            "t.json",
            Err("t.json:1: missing field `y` at line 1 column 18"),
        );
    }
}
