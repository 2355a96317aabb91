//! `dcmrta sim`: one run, its report, and optionally its decision log, an HTML replay and a
//! snapshot picture.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use dcmrta_sim::{DecisionRecord, Frame, Observer, Report, Rollout, SimConfig, StepClock};
use dcmrta_viz::{ReplayOptions, ReplayRecorder, SnapshotOptions};
use serde::Serialize;

use crate::args::SimArgs;
use crate::error::CliError;
use crate::{output, resolve};

/// The report as printed: the simulator's deterministic report plus the wall time.
#[derive(Serialize)]
struct Printed<'a> {
    #[serde(flatten)]
    report: &'a Report,
    wall_time_s: f64,
}

/// Smallest accepted `--frame-interval`: finer frames only cost memory (the replay keeps at
/// most a few MB of them anyway).
const MIN_FRAME_INTERVAL: f64 = 0.05;

/// The run's observer: writes the decision log and, when a picture was asked for, records
/// frames — compactly for a replay, and the one nearest the snapshot time.
struct Watch {
    log: Option<BufWriter<File>>,
    log_error: Option<std::io::Error>,
    interval: Option<f64>,
    replay: Option<ReplayRecorder>,
    frames: usize,
    snapshot_at: Option<f64>,
    nearest: Option<Frame>,
    last_time: Option<f64>,
}

impl Observer for Watch {
    fn decision(&mut self, d: &DecisionRecord) {
        if let (Some(w), None) = (self.log.as_mut(), self.log_error.as_ref()) {
            let line = serde_json::to_string(d).expect("decision records serialise");
            if let Err(e) = writeln!(w, "{line}") {
                self.log_error = Some(e);
            }
        }
    }

    fn frame_interval(&self) -> Option<f64> {
        self.interval
    }

    fn frame(&mut self, frame: &Frame) {
        self.last_time = Some(frame.time);
        self.frames += 1;
        if let Some(replay) = self.replay.as_mut() {
            replay.push(frame);
        }
        if let Some(t) = self.snapshot_at {
            // Frames come in time order; on a tie the earlier frame stays.
            if self.nearest.as_ref().is_none_or(|n| (frame.time - t).abs() < (n.time - t).abs()) {
                self.nearest = Some(frame.clone());
            }
        }
    }
}

/// Picture files, created before the run so that a bad path fails at once; removed again if
/// the command fails before they are written.
struct Pictures {
    files: Vec<(PathBuf, Option<File>)>,
    written: bool,
}

impl Pictures {
    fn create(paths: impl IntoIterator<Item = PathBuf>) -> Result<Pictures, CliError> {
        let mut pictures = Pictures { files: Vec::new(), written: false };
        for path in paths {
            let file = File::create(&path).map_err(CliError::io(&path))?;
            pictures.files.push((path, Some(file)));
        }
        Ok(pictures)
    }

    fn write(&mut self, path: &Path, bytes: &[u8]) -> Result<(), CliError> {
        let slot = self.files.iter_mut().find(|(p, _)| p == path).and_then(|(_, f)| f.take());
        let mut file = match slot {
            Some(f) => f,
            None => File::create(path).map_err(CliError::io(path))?,
        };
        file.write_all(bytes).and_then(|()| file.flush()).map_err(CliError::io(path))
    }
}

impl Drop for Pictures {
    fn drop(&mut self) {
        if !self.written {
            for (path, file) in self.files.drain(..) {
                drop(file);
                let _ = std::fs::remove_file(path);
            }
        }
    }
}

fn viz_error(what: &Path) -> impl FnOnce(dcmrta_viz::VizError) -> CliError + '_ {
    move |e| CliError::Usage(format!("{}: {e}", what.display()))
}

/// Checks the picture flags before anything runs.
fn check_picture_args(a: &SimArgs) -> Result<(), CliError> {
    let wants_frames = a.replay.is_some() || a.snapshot.is_some();
    if wants_frames && !(a.frame_interval.is_finite() && a.frame_interval >= MIN_FRAME_INTERVAL) {
        return Err(CliError::Usage(format!(
            "--frame-interval {} is not usable: give seconds, at least {MIN_FRAME_INTERVAL}",
            a.frame_interval
        )));
    }
    match (a.snapshot, a.png.is_some() || a.svg.is_some()) {
        (Some(t), _) if !(t.is_finite() && t >= 0.0) => {
            Err(CliError::Usage(format!("--snapshot {t} is not a time: give seconds, 0 or more")))
        }
        (Some(_), false) => {
            Err(CliError::Usage("--snapshot needs --png FILE and/or --svg FILE to draw to".into()))
        }
        (None, true) => Err(CliError::Usage(
            "--png and --svg draw a --snapshot TIME (seconds); give one".into(),
        )),
        _ => Ok(()),
    }
}

/// Seconds since the first call: the clock that times a run's motion steps (`--threads`).
fn seconds() -> f64 {
    static START: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_secs_f64()
}

pub fn run(a: &SimArgs) -> Result<(), CliError> {
    let layout = Arc::new(resolve::layout(&a.layout)?);
    let mut nav = resolve::navigation(&a.nav, &layout)?;
    match &mut nav {
        resolve::Navigation::Motion(_, motion) => {
            motion.threads = a.threads.max(1);
            motion.clock = Some(StepClock(seconds));
            motion.max_time = a.max_time;
            if let Some(r) = a.radius {
                motion.agent.radius = r;
            }
            motion.speed_clamp = !a.no_speed_clamp;
        }
        resolve::Navigation::Metric(_) if a.radius.is_some() || a.no_speed_clamp => {
            let flag = if a.radius.is_some() { "--radius" } else { "--no-speed-clamp" };
            return Err(CliError::Usage(format!(
                "{flag} is for the continuous modes (--nav orca or astar-continuous), not --nav {}",
                a.nav
            )));
        }
        resolve::Navigation::Metric(_) => {}
    }
    let mut remote = None;
    let allocator = match &a.server {
        Some(_) if Rollout::is_named(&a.policy) => {
            return Err(CliError::Usage(format!(
                "{} is a rollout reference that only the simulator runs (it rolls copies of the \
                 simulation on); a service has none: drop --server",
                a.policy
            )));
        }
        // Check the name here too, so a typo fails before connecting.
        Some(url) => {
            resolve::policy(&a.policy)?;
            let policy = Arc::new(crate::remote::RemotePolicy::connect(
                url,
                a.token.as_deref(),
                &a.policy,
                &layout,
                &a.nav,
            )?);
            remote = Some(Arc::clone(&policy));
            resolve::Allocator::Policy(policy)
        }
        None => resolve::allocator(&a.policy)?,
    };
    nav.check(&allocator)?;
    let tasks =
        resolve::tasks(&layout, a.task_file.as_deref(), a.run.task_mode, a.run.tasks, a.seed)?;
    let config = SimConfig {
        robots: a.robots,
        queue: a.run.queue,
        seed: a.seed,
        noise: a.run.noise,
        starts: None,
    };

    check_picture_args(a)?;
    let mut pictures = Pictures::create(a.replay.iter().chain(&a.png).chain(&a.svg).cloned())?;
    let log = match &a.decisions {
        Some(path) => Some(BufWriter::new(File::create(path).map_err(CliError::io(path))?)),
        None => None,
    };
    let wants_frames = a.replay.is_some() || a.snapshot.is_some();
    let mut watch = Watch {
        log,
        log_error: None,
        interval: wants_frames.then_some(a.frame_interval),
        replay: a.replay.is_some().then(|| ReplayRecorder::new(&layout)),
        frames: 0,
        snapshot_at: a.snapshot,
        nearest: None,
        last_time: None,
    };
    let start = Instant::now();
    let report = nav.run(&layout, &allocator, &tasks, &config, Some(&mut watch))?;
    let wall_time_s = start.elapsed().as_secs_f64();
    if let Some(remote) = &remote {
        let (decisions, whole) = remote.messages();
        eprintln!(
            "over the service's scene socket: {decisions} decisions, {whole} of them sent with \
             the whole scene"
        );
    }
    if let (Some(path), Some(mut w)) = (&a.decisions, watch.log.take()) {
        if let Some(e) = watch.log_error.take() {
            return Err(CliError::io(path)(e));
        }
        w.flush().map_err(CliError::io(path))?;
    }

    let r = &report;
    let title = format!(
        "layout {} · {} · {} · {} robots · {} tasks (queue {}) · seed {}",
        r.layout, r.nav, r.policy, r.robots, r.tasks, r.queue, r.seed
    );
    let radius = r.motion.as_ref().map_or(0.4, |m| m.radius);
    if let Some(t) = a.snapshot {
        let last = watch.last_time.unwrap_or(0.0);
        if t > last + a.frame_interval {
            return Err(CliError::Usage(format!(
                "--snapshot {t} s is after the end of the run (its last frame is at {last:.1} s)"
            )));
        }
        let frame = watch
            .nearest
            .as_ref()
            .ok_or_else(|| CliError::Usage("the run recorded no frames to draw".into()))?;
        let opts = SnapshotOptions { title: title.clone(), radius, ..SnapshotOptions::default() };
        if let Some(path) = &a.png {
            let png = dcmrta_viz::snapshot_png(&layout, frame, &opts).map_err(viz_error(path))?;
            pictures.write(path, &png)?;
            eprintln!("snapshot at t = {:.1} s: {}", frame.time, path.display());
        }
        if let Some(path) = &a.svg {
            let svg = dcmrta_viz::snapshot_svg(&layout, frame, &opts).map_err(viz_error(path))?;
            pictures.write(path, svg.as_bytes())?;
            eprintln!("snapshot at t = {:.1} s: {}", frame.time, path.display());
        }
    }
    if let (Some(path), Some(replay)) = (&a.replay, &watch.replay) {
        let opts = ReplayOptions { title: title.clone(), radius, ..ReplayOptions::default() };
        let html = replay.finish(&layout, &opts).map_err(viz_error(path))?;
        pictures.write(path, html.as_bytes())?;
        eprintln!(
            "replay: {} ({} frames to t = {:.1} s, {:.2} MB)",
            path.display(),
            watch.frames,
            watch.last_time.unwrap_or(0.0),
            html.len() as f64 / 1e6
        );
    }
    pictures.written = true;

    if a.json {
        let printed = Printed { report: &report, wall_time_s };
        output::print(&(serde_json::to_string(&printed).expect("reports serialise") + "\n"))
    } else {
        let mut text = String::new();
        text += &format!("layout       {}\n", r.layout);
        text += &format!("navigation   {}\n", r.nav);
        text += &format!("policy       {}\n", r.policy);
        text += &format!("robots       {}\n", r.robots);
        text += &format!("tasks        {} (queue {})\n", r.tasks, r.queue);
        text += &format!("seed         {}\n", r.seed);
        text += &format!("total TTD    {:.1} s (mean {:.2} s per task)\n", r.ttd, r.mean_ttd);
        text += &format!("makespan     {:.1} s\n", r.makespan);
        text += &format!("wait         mean {:.2} s, p95 {:.2} s\n", r.mean_wait, r.p95_wait);
        text += &format!("utilisation  {:.1} %\n", 100.0 * r.utilisation);
        text += &format!("decisions    {}\n", r.decisions);
        if let Some(m) = &r.motion {
            text += &format!(
                "motion       {} steps of {} s, radius {} cells{}\n",
                m.steps,
                m.time_step,
                m.radius,
                if m.incomplete {
                    format!(", INCOMPLETE: {} of {} tasks delivered", m.completed, r.tasks)
                } else {
                    String::new()
                }
            );
            text += &format!(
                "collisions   {} robot–robot (deepest overlap {:.0}% of the radius), {} robot–wall\n",
                m.robot_collisions,
                100.0 * m.max_overlap,
                m.wall_collisions
            );
            text += &format!(
                "stuck        {} recoveries, {} pickups/drops reached stuck inside the goal cell\n",
                m.stuck_events, m.stuck_arrivals
            );
        }
        text += &format!("wall time    {:.3} s\n", wall_time_s);
        output::print(&text)
    }
}
