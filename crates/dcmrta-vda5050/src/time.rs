//! Message timestamps: ISO 8601 / RFC 3339 date-times in UTC, made from a Unix time the caller
//! reads from its own clock (this crate reads none).

use std::fmt;

use time::format_description::well_known::Rfc3339;
use time::{Date, Month, OffsetDateTime, PrimitiveDateTime};

/// A timestamp as the headers carry it: an RFC 3339 date-time, e.g. `2026-12-15T22:50:46.123Z`.
///
/// A `Timestamp` that exists is well-formed, so every header built from one validates against
/// the schemas' `date-time` format.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Timestamp(String);

/// A string that is not an RFC 3339 date-time.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("not an RFC 3339 date-time (like 2026-12-15T22:50:46.123Z): {0:?}")]
pub struct TimestampError(pub String);

impl Timestamp {
    /// The UTC time `millis` milliseconds after 1970-01-01T00:00:00Z, with millisecond
    /// precision, e.g. `Timestamp::from_unix_millis(0)` is `1970-01-01T00:00:00.000Z`. Times
    /// after 9999-12-31T23:59:59.999Z, the last an RFC 3339 date-time can write, give that one.
    pub fn from_unix_millis(millis: u64) -> Self {
        let nanos = i128::from(millis) * 1_000_000;
        let at = OffsetDateTime::from_unix_timestamp_nanos(nanos).unwrap_or_else(|_| {
            let last = Date::from_calendar_date(9999, Month::December, 31)
                .and_then(|d| d.with_hms_milli(23, 59, 59, 999));
            last.map_or(OffsetDateTime::UNIX_EPOCH, PrimitiveDateTime::assume_utc)
        });
        Self(format!(
            "{:04}-{:02}-{:02}T{:02}:{:02}:{:02}.{:03}Z",
            at.year(),
            u8::from(at.month()),
            at.day(),
            at.hour(),
            at.minute(),
            at.second(),
            at.millisecond()
        ))
    }

    /// Checks an RFC 3339 date-time (`T` or `t` between date and time, an optional fraction,
    /// `Z` or a `±hh:mm` offset) and keeps it as written.
    pub fn parse(text: &str) -> Result<Self, TimestampError> {
        // `time` also takes the space between date and time that a note of RFC 3339 allows;
        // the schemas' `date-time` (RFC 3339's `date-time` production) does not.
        let separated = matches!(text.as_bytes().get(10), Some(b'T' | b't'));
        if separated && OffsetDateTime::parse(text, &Rfc3339).is_ok() {
            Ok(Self(text.to_owned()))
        } else {
            Err(TimestampError(text.to_owned()))
        }
    }

    /// The timestamp as written.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for Timestamp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unix_millis_format_as_utc_with_milliseconds() {
        let check = |millis: u64, expected: &str| {
            let ts = Timestamp::from_unix_millis(millis);
            assert_eq!(ts.as_str(), expected);
            assert_eq!(Timestamp::parse(expected), Ok(ts));
        };
        check(0, "1970-01-01T00:00:00.000Z");
        check(951_782_400_000, "2000-02-29T00:00:00.000Z");
        check(1_797_375_046_123, "2026-12-15T22:50:46.123Z");
        check(4_107_542_399_999, "2100-02-28T23:59:59.999Z");
        check(253_402_300_799_999, "9999-12-31T23:59:59.999Z");
        check(u64::MAX, "9999-12-31T23:59:59.999Z");
    }

    #[test]
    fn parse_accepts_rfc3339_and_rejects_the_rest() {
        for good in ["1991-03-11T11:40:03.12Z", "2024-02-29t00:00:00+01:00", "2016-12-31T23:59:60Z"]
        {
            assert!(Timestamp::parse(good).is_ok(), "{good}");
        }
        for bad in [
            "",
            "2023-02-29T00:00:00Z",
            "2024-13-01T00:00:00Z",
            "2024-01-01 00:00:00Z",
            "2024-01-01T24:00:00Z",
            "2024-01-01T00:00:00",
            "2024-01-01T00:00:00.Z",
            "2024-01-01T00:00:00+0100",
            "2024-01-01T00:00:00Z ",
        ] {
            assert_eq!(Timestamp::parse(bad), Err(TimestampError(bad.to_owned())), "{bad}");
        }
    }
}
