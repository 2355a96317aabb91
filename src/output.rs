//! Writing results to standard output.
//!
//! `println!` panics when the reader goes away (`dcmrta layout A | head`); a command-line tool
//! should just stop. Every command builds its output and hands it here.

use std::io::{ErrorKind, Write};

use crate::error::CliError;

/// Writes `text` to standard output. A closed pipe ends the output silently.
pub fn print(text: &str) -> Result<(), CliError> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != ErrorKind::BrokenPipe => Err(CliError::io("<stdout>")(e)),
        _ => Ok(()),
    }
}
