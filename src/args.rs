//! Command-line arguments.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};
use dcmrta_sim::TaskMode;

/// Warehouse multi-robot task allocation (DC-MRTA): simulate policies, reproduce the paper's
/// tables, inspect layouts.
#[derive(Debug, Parser)]
#[command(name = "dcmrta", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run one lifelong simulation and print its report.
    Sim(SimArgs),
    /// Reproduce the paper's Table I: layouts × robot counts × policies over seeds.
    Table(TableArgs),
    /// List the built-in layouts or show one (or a layout file).
    Layout(LayoutArgs),
}

/// Arguments shared by `sim` and `table` that describe the runs.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Tasks per run (the run ends when all are completed).
    #[arg(long, default_value_t = 500)]
    pub tasks: usize,
    /// Visible queue length.
    #[arg(long, default_value_t = 10)]
    pub queue: usize,
    /// Task generator: `gaussian` (the authors' five clusters) or `regions` (pickup and drop
    /// regions of the layout).
    #[arg(long, default_value = "gaussian")]
    pub task_mode: TaskMode,
    /// Add execution-time noise N(0.25, 0.25) s per task, as in the authors' code.
    #[arg(long)]
    pub noise: bool,
}

/// `dcmrta sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Built-in layout name (A–E, open, A-256…E-256, direct, direct:WxH, gen:WxH) or a layout
    /// file (.cfg, .map, .lp, .json).
    #[arg(long, default_value = "A")]
    pub layout: String,
    /// Navigation metric: direct, astar (4-connected) or astar8 (8-connected, no corner cutting).
    #[arg(long, default_value = "astar")]
    pub nav: String,
    /// Number of robots.
    #[arg(long, default_value_t = 10)]
    pub robots: usize,
    /// Policy: random, mpdm or rbts.
    #[arg(long, default_value = "mpdm")]
    pub policy: String,
    /// Run seed (tasks, robot starts, policy randomness, noise).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Read the tasks from a CSV or JSON file instead of generating them (`--tasks` is then
    /// ignored).
    #[arg(long)]
    pub task_file: Option<PathBuf>,
    #[command(flatten)]
    pub run: RunArgs,
    /// Print the report as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write every decision as a JSON line to this file.
    #[arg(long)]
    pub decisions: Option<PathBuf>,
}

/// `dcmrta table`.
#[derive(Debug, Args)]
pub struct TableArgs {
    /// Navigation metric for the layout rows (the Direct row always uses `direct`).
    #[arg(long, default_value = "astar")]
    pub nav: String,
    /// Robot counts, comma-separated.
    #[arg(long, default_value = "10,100", value_delimiter = ',')]
    pub robots: Vec<usize>,
    /// Seeds: a range `A..B` (inclusive, so `1..10` is ten seeds) or a comma list.
    #[arg(long, default_value = "1..10")]
    pub seeds: String,
    /// Policies, comma-separated; one column each.
    #[arg(long, default_value = "mpdm,rbts", value_delimiter = ',')]
    pub policies: Vec<String>,
    /// The policy whose % improvement over the others is reported (default: the last).
    #[arg(long)]
    pub candidate: Option<String>,
    /// Rows, comma-separated: `Direct` and/or layout names (built-in or files).
    #[arg(long, default_value = "Direct,A,B,C,D,E", value_delimiter = ',')]
    pub layouts: Vec<String>,
    #[command(flatten)]
    pub run: RunArgs,
    /// Print CSV instead of markdown.
    #[arg(long)]
    pub csv: bool,
    /// Also write the table as CSV to this file.
    #[arg(long)]
    pub csv_out: Option<PathBuf>,
    /// Also write every run's report as a JSON line to this file.
    #[arg(long)]
    pub runs_out: Option<PathBuf>,
    /// Worker threads (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
}

/// `dcmrta layout`.
#[derive(Debug, Args)]
pub struct LayoutArgs {
    /// A built-in name or a layout file; omit to list the built-in layouts.
    pub layout: Option<String>,
    /// Print the layout in the JSON grid format instead of text.
    #[arg(long)]
    pub json: bool,
}
