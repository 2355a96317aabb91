//! The errors that the simulator reports for invalid input.
//!
//! Every public entry point validates what it is given, so that invalid numbers
//! never reach the geometry (where RVO2 would silently produce NaN).

use crate::math::Real;

/// Why the simulator refused an input.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum OrcaError {
    /// The simulation time step must be a finite, strictly positive number of seconds.
    #[error("time step must be finite and positive, got {0}")]
    InvalidTimeStep(Real),

    /// An agent parameter is out of its physical range.
    #[error("agent parameter `{name}` must be {requirement}, got {value}")]
    InvalidParam {
        /// The field of [`AgentParams`](crate::AgentParams) at fault.
        name: &'static str,
        /// The rejected value (for `max_neighbors` its conversion to a real number).
        value: Real,
        /// What the value must satisfy, in words.
        requirement: &'static str,
    },

    /// A position, velocity or obstacle vertex has a NaN or infinite component.
    #[error("{what} must be finite, got ({x}, {y})")]
    NonFinite {
        /// Which input was rejected (e.g. "position", "preferred velocity").
        what: &'static str,
        /// Its x component.
        x: Real,
        /// Its y component.
        y: Real,
    },

    /// An obstacle needs at least two vertices (two vertices make a segment).
    #[error("an obstacle needs at least 2 vertices, got {0}")]
    TooFewVertices(usize),

    /// Two consecutive obstacle vertices coincide, so the edge between them has no
    /// direction (RVO2 would divide by zero here).
    #[error("obstacle vertices {first} and {second} coincide (zero-length edge)")]
    DegenerateEdge {
        /// Index (within the obstacle's vertex list) of the edge's first vertex.
        first: usize,
        /// Index of the edge's second vertex (0 for the closing edge).
        second: usize,
    },

    /// An agent index does not name an agent of this simulator.
    #[error("agent index {index} is out of range ({count} agents)")]
    AgentOutOfRange {
        /// The rejected index.
        index: usize,
        /// How many agents the simulator has.
        count: usize,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_precise() {
        let cases = [
            (OrcaError::InvalidTimeStep(0.0), "time step must be finite and positive, got 0"),
            (
                OrcaError::InvalidParam {
                    name: "radius",
                    value: -1.0,
                    requirement: "finite and non-negative",
                },
                "agent parameter `radius` must be finite and non-negative, got -1",
            ),
            (
                OrcaError::NonFinite { what: "position", x: Real::NAN, y: 1.0 },
                "position must be finite, got (NaN, 1)",
            ),
            (OrcaError::TooFewVertices(1), "an obstacle needs at least 2 vertices, got 1"),
            (
                OrcaError::DegenerateEdge { first: 2, second: 0 },
                "obstacle vertices 2 and 0 coincide (zero-length edge)",
            ),
            (
                OrcaError::AgentOutOfRange { index: 5, count: 3 },
                "agent index 5 is out of range (3 agents)",
            ),
        ];
        for (error, message) in cases {
            assert_eq!(error.to_string(), message);
        }
    }
}
