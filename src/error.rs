//! The CLI's one error type: every failure becomes a message and exit status 2.

use std::path::PathBuf;

use thiserror::Error;

/// Anything that stops a command.
#[derive(Debug, Error)]
pub enum CliError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// A layout could not be loaded.
    #[error(transparent)]
    Layout(#[from] dcmrta_layout::LayoutError),
    /// Tasks could not be generated or read.
    #[error(transparent)]
    Tasks(#[from] dcmrta_sim::TaskError),
    /// A run failed.
    #[error(transparent)]
    Sim(#[from] dcmrta_sim::SimError),
    /// An argument is not usable.
    #[error("{0}")]
    Usage(String),
}

impl CliError {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> CliError {
        let path = path.into();
        move |source| CliError::Io { path, source }
    }
}
