//! Faults a mock vehicle can be made to show, at a simulated time and for a while: what the
//! adapter driving it must survive.
//!
//! Written `KIND:SERIAL@AT[+FOR]`, e.g. `disconnect:agv-3@30+20` (vehicle `agv-3` drops off the
//! broker at simulated second 30 and comes back 20 s later), `error:agv-2@20` (a FATAL error
//! from second 20 on, never cleared) or `stall:agv-1@10+5`.

use std::fmt;
use std::str::FromStr;

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FaultKind {
    /// The vehicle's connection drops without a goodbye, so the broker publishes its last will
    /// (`CONNECTIONBROKEN`); the vehicle goes on with its order, unreachable, until it comes
    /// back (publishing `ONLINE` again).
    Disconnect,
    /// A FATAL error in the state's `errors`; the vehicle stands still and its actions stop
    /// counting down until the error clears.
    Error,
    /// The vehicle stops moving but goes on reporting `driving: true`, with no error: a wheel
    /// that spins, a sensor that blocks without saying so.
    Stall,
}

impl FaultKind {
    /// The name in a fault's text form.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Disconnect => "disconnect",
            Self::Error => "error",
            Self::Stall => "stall",
        }
    }
}

/// One fault of one vehicle.
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    /// What goes wrong.
    pub kind: FaultKind,
    /// The vehicle's serial number, e.g. `agv-3`.
    pub serial_number: String,
    /// When it starts, in simulated seconds from the fleet's start.
    pub at_s: f64,
    /// How long it lasts, in simulated seconds; `None` for the rest of the run.
    pub for_s: Option<f64>,
}

/// A fault's text that does not read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "invalid fault {text:?}: {reason} (expected KIND:SERIAL@SECONDS[+SECONDS], KIND one of disconnect, error, stall, e.g. disconnect:agv-3@30+20)"
)]
pub struct FaultError {
    /// The text as given.
    pub text: String,
    /// What is wrong with it.
    pub reason: String,
}

fn seconds(text: &str, what: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(s) if s.is_finite() && s >= 0.0 => Ok(s),
        _ => Err(format!("the {what} {text:?} is not a non-negative number of seconds")),
    }
}

impl FromStr for Fault {
    type Err = FaultError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let parse = || -> Result<Fault, String> {
            let (kind, rest) = text.split_once(':').ok_or("no `:` after the kind")?;
            let kind = match kind {
                "disconnect" => FaultKind::Disconnect,
                "error" => FaultKind::Error,
                "stall" => FaultKind::Stall,
                other => return Err(format!("unknown kind {other:?}")),
            };
            let (serial, when) = rest.split_once('@').ok_or("no `@` before the start time")?;
            if serial.is_empty() {
                return Err("the serial number is empty".into());
            }
            let (at, lasting) = match when.split_once('+') {
                Some((at, lasting)) => (at, Some(lasting)),
                None => (when, None),
            };
            let at_s = seconds(at, "start time")?;
            let for_s = lasting.map(|l| seconds(l, "duration")).transpose()?;
            Ok(Fault { kind, serial_number: serial.to_owned(), at_s, for_s })
        };
        parse().map_err(|reason| FaultError { text: text.to_owned(), reason })
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}@{}", self.kind.as_str(), self.serial_number, self.at_s)?;
        match self.for_s {
            Some(for_s) => write!(f, "+{for_s}"),
            None => Ok(()),
        }
    }
}
