//! MQTT topics: `{interface}/{majorVersion}/{manufacturer}/{serialNumber}/{subtopic}`, e.g.
//! `uagv/v2/acme/agv-007/state`, and the vehicle identity they carry.

use std::fmt;
use std::str::FromStr;

/// The interface name the spec suggests, used unless a deployment says otherwise.
pub const DEFAULT_INTERFACE: &str = "uagv";
/// The topic's major version for VDA 5050 2.x.
pub const DEFAULT_MAJOR_VERSION: &str = "v2";

/// A topic that is not a VDA 5050 topic.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TopicError {
    /// Not five `/`-separated levels.
    #[error(
        "a VDA 5050 topic has 5 levels (interface/version/manufacturer/serial/topic), {0:?} has {1}"
    )]
    Levels(String, usize),
    /// A level is empty.
    #[error("the {0} of a VDA 5050 topic is empty")]
    Empty(&'static str),
    /// A level holds `/` or an MQTT wildcard (`+`, `#`).
    #[error("the {level} {value:?} holds {character:?}, which a topic level cannot")]
    Character {
        /// Which level.
        level: &'static str,
        /// The level as given.
        value: String,
        /// The character it cannot hold.
        character: char,
    },
    /// The major version is not `v` and a number.
    #[error("the major version must be `v` and a number, like `v2`, not {0:?}")]
    MajorVersion(String),
    /// The last level names no VDA 5050 topic.
    #[error(
        "unknown VDA 5050 topic {0:?} (order, instantActions, state, connection, visualization, factsheet)"
    )]
    Subtopic(String),
}

fn check_level(level: &'static str, value: &str) -> Result<(), TopicError> {
    if value.is_empty() {
        return Err(TopicError::Empty(level));
    }
    match value.chars().find(|c| matches!(c, '/' | '+' | '#')) {
        Some(character) => Err(TopicError::Character { level, value: value.to_owned(), character }),
        None => Ok(()),
    }
}

/// A vehicle, as topics and headers name it: manufacturer and serial number.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct VehicleId {
    manufacturer: String,
    serial_number: String,
}

impl VehicleId {
    /// Checks that both can stand as topic levels (not empty, no `/`, `+` or `#`).
    pub fn new(manufacturer: &str, serial_number: &str) -> Result<Self, TopicError> {
        check_level("manufacturer", manufacturer)?;
        check_level("serial number", serial_number)?;
        Ok(Self { manufacturer: manufacturer.to_owned(), serial_number: serial_number.to_owned() })
    }

    /// The manufacturer.
    pub fn manufacturer(&self) -> &str {
        &self.manufacturer
    }

    /// The serial number.
    pub fn serial_number(&self) -> &str {
        &self.serial_number
    }
}

impl fmt::Display for VehicleId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.manufacturer, self.serial_number)
    }
}

/// The last level of a topic: which message it carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Subtopic {
    /// `order`: master control to vehicle.
    Order,
    /// `instantActions`: master control to vehicle.
    InstantActions,
    /// `state`: vehicle to master control.
    State,
    /// `connection`: vehicle (or its broker's last will) to master control.
    Connection,
    /// `visualization`: vehicle to whoever watches, at a higher rate than `state`.
    Visualization,
    /// `factsheet`: the vehicle's capabilities.
    Factsheet,
}

impl Subtopic {
    /// Every subtopic, in the spec's order.
    pub const ALL: [Self; 6] = [
        Self::Order,
        Self::InstantActions,
        Self::State,
        Self::Connection,
        Self::Visualization,
        Self::Factsheet,
    ];

    /// The name as it appears in topics.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Order => "order",
            Self::InstantActions => "instantActions",
            Self::State => "state",
            Self::Connection => "connection",
            Self::Visualization => "visualization",
            Self::Factsheet => "factsheet",
        }
    }
}

impl fmt::Display for Subtopic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Subtopic {
    type Err = TopicError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|t| t.as_str() == s)
            .ok_or_else(|| TopicError::Subtopic(s.to_owned()))
    }
}

/// A VDA 5050 MQTT topic.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Topic {
    interface: String,
    major_version: String,
    vehicle: VehicleId,
    subtopic: Subtopic,
}

impl Topic {
    /// `uagv/v2/{manufacturer}/{serialNumber}/{subtopic}`.
    pub fn new(vehicle: &VehicleId, subtopic: Subtopic) -> Self {
        Self {
            interface: DEFAULT_INTERFACE.to_owned(),
            major_version: DEFAULT_MAJOR_VERSION.to_owned(),
            vehicle: vehicle.clone(),
            subtopic,
        }
    }

    /// A topic under another interface name or major version.
    pub fn with_interface(
        interface: &str,
        major_version: &str,
        vehicle: &VehicleId,
        subtopic: Subtopic,
    ) -> Result<Self, TopicError> {
        check_level("interface", interface)?;
        check_level("major version", major_version)?;
        let number = major_version.strip_prefix('v').unwrap_or("");
        if number.is_empty() || !number.bytes().all(|b| b.is_ascii_digit()) {
            return Err(TopicError::MajorVersion(major_version.to_owned()));
        }
        Ok(Self {
            interface: interface.to_owned(),
            major_version: major_version.to_owned(),
            vehicle: vehicle.clone(),
            subtopic,
        })
    }

    /// The interface name, e.g. `uagv`.
    pub fn interface(&self) -> &str {
        &self.interface
    }

    /// The major version, e.g. `v2`.
    pub fn major_version(&self) -> &str {
        &self.major_version
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &VehicleId {
        &self.vehicle
    }

    /// The message kind.
    pub fn subtopic(&self) -> Subtopic {
        self.subtopic
    }
}

impl fmt::Display for Topic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}/{}/{}", self.interface, self.major_version, self.vehicle, self.subtopic)
    }
}

impl FromStr for Topic {
    type Err = TopicError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let levels: Vec<&str> = s.split('/').collect();
        let &[interface, major_version, manufacturer, serial_number, subtopic] = levels.as_slice()
        else {
            return Err(TopicError::Levels(s.to_owned(), levels.len()));
        };
        let vehicle = VehicleId::new(manufacturer, serial_number)?;
        let subtopic = subtopic.parse()?;
        Self::with_interface(interface, major_version, &vehicle, subtopic)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_format_and_parse_back() {
        let vehicle = VehicleId::new("acme", "agv-007").unwrap();
        for subtopic in Subtopic::ALL {
            let topic = Topic::new(&vehicle, subtopic);
            let text = topic.to_string();
            assert_eq!(text, format!("uagv/v2/acme/agv-007/{subtopic}"));
            assert_eq!(text.parse::<Topic>(), Ok(topic));
        }
        let custom = Topic::with_interface("fleet", "v10", &vehicle, Subtopic::State).unwrap();
        assert_eq!(custom.to_string(), "fleet/v10/acme/agv-007/state");
        let parsed: Topic = "fleet/v10/acme/agv-007/state".parse().unwrap();
        assert_eq!(parsed, custom);
        assert_eq!(
            (parsed.interface(), parsed.major_version(), parsed.subtopic()),
            ("fleet", "v10", Subtopic::State)
        );
        assert_eq!(parsed.vehicle().manufacturer(), "acme");
        assert_eq!(parsed.vehicle().serial_number(), "agv-007");
    }

    #[test]
    fn bad_topics_are_refused_with_the_reason() {
        let check = |topic: &str, expected: TopicError| {
            assert_eq!(topic.parse::<Topic>(), Err(expected), "{topic}");
        };
        check("uagv/v2/acme/state", TopicError::Levels("uagv/v2/acme/state".into(), 4));
        check("uagv/v2/acme/1/x/state", TopicError::Levels("uagv/v2/acme/1/x/state".into(), 6));
        check("", TopicError::Levels(String::new(), 1));
        check("uagv/v2//1/state", TopicError::Empty("manufacturer"));
        check("uagv/v2/acme//state", TopicError::Empty("serial number"));
        check("/v2/acme/1/state", TopicError::Empty("interface"));
        check(
            "uagv/v2/+/1/state",
            TopicError::Character { level: "manufacturer", value: "+".into(), character: '+' },
        );
        check(
            "uagv/v2/acme/#/state",
            TopicError::Character { level: "serial number", value: "#".into(), character: '#' },
        );
        check("uagv/2/acme/1/state", TopicError::MajorVersion("2".into()));
        check("uagv/v/acme/1/state", TopicError::MajorVersion("v".into()));
        check("uagv/v2.1/acme/1/state", TopicError::MajorVersion("v2.1".into()));
        check("uagv/v2/acme/1/State", TopicError::Subtopic("State".into()));
        check("uagv/v2/acme/1/", TopicError::Subtopic(String::new()));
        assert_eq!(
            VehicleId::new("a/b", "1"),
            Err(TopicError::Character {
                level: "manufacturer",
                value: "a/b".into(),
                character: '/'
            })
        );
    }
}
