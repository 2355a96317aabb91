//! Starting a `dcmrta serve` process and reading the address it listens on. Shared, through
//! `#[path]`, by the CLI tests (`tests/cli/service/support.rs`) and the benches.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

/// Spawns `command` (a `dcmrta serve … --listen 127.0.0.1:0`) with its standard output piped,
/// and returns the process with the `host:port` its first line names.
pub fn spawn(mut command: Command) -> (Child, String) {
    let mut child = command.stdout(Stdio::piped()).spawn().expect("the binary runs");
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("piped")).read_line(&mut line).unwrap();
    let addr = line
        .trim()
        .strip_prefix("dcmrta serve: listening on http://")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .to_owned();
    (child, addr)
}
