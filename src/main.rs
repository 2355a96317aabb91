//! `dcmrta`: the command-line edge of the DC-MRTA warehouse task-allocation system.
//!
//! This binary is glue: it parses arguments, reads and writes files, runs jobs on threads and
//! draws progress; every decision about layouts, navigation, allocation and simulation is made
//! by the pure crates under `crates/`.

mod ab_cmd;
mod agvs_cmd;
mod args;
mod collisions_cmd;
mod error;
mod fleet_cmd;
mod http;
mod layout_cmd;
mod orca_cmd;
mod output;
mod parallel;
mod plot_cmd;
mod remote;
mod resolve;
mod serve_cmd;
mod sim_cmd;
mod table_cmd;

use std::process::ExitCode;

use clap::Parser;

use crate::args::{Cli, Command};

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sim(a) => sim_cmd::run(&a),
        Command::Table(a) => table_cmd::run(&a),
        Command::Layout(a) => layout_cmd::run(&a),
        Command::Collisions(a) => collisions_cmd::run(&a),
        Command::Orca(a) => orca_cmd::run(&a),
        Command::Plot(a) => plot_cmd::run(&a),
        Command::Serve(a) => serve_cmd::run(&a),
        Command::Ab(a) => ab_cmd::run(&a),
        Command::Agvs(a) => agvs_cmd::run(&a),
        Command::Fleet(a) => fleet_cmd::run(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
