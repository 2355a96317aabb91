//! Message timestamps: ISO 8601 / RFC 3339 date-times in UTC, made from a Unix time the caller
//! reads from its own clock (this crate reads none).

use std::fmt;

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
    /// precision, e.g. `Timestamp::from_unix_millis(0)` is `1970-01-01T00:00:00.000Z`.
    pub fn from_unix_millis(millis: u64) -> Self {
        let days = millis / 86_400_000;
        let ms_of_day = millis % 86_400_000;
        let (year, month, day) = civil_from_days(days);
        let (hour, minute) = (ms_of_day / 3_600_000, ms_of_day / 60_000 % 60);
        let (second, ms) = (ms_of_day / 1000 % 60, ms_of_day % 1000);
        Self(format!("{year:04}-{month:02}-{day:02}T{hour:02}:{minute:02}:{second:02}.{ms:03}Z"))
    }

    /// Checks an RFC 3339 date-time (`T` or `t` between date and time, an optional fraction,
    /// `Z` or a `±hh:mm` offset) and keeps it as written.
    pub fn parse(text: &str) -> Result<Self, TimestampError> {
        if is_rfc3339(text.as_bytes()) {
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

/// Year, month (1–12) and day (1–31) of a count of days since 1970-01-01, after Howard
/// Hinnant's `civil_from_days` (proleptic Gregorian calendar, eras of 400 years).
fn civil_from_days(days: u64) -> (u64, u64, u64) {
    let z = days + 719_468;
    let era = z / 146_097;
    let doe = z % 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + u64::from(month <= 2);
    (year, month, day)
}

fn is_rfc3339(b: &[u8]) -> bool {
    let digits = |range: std::ops::Range<usize>| -> Option<u32> {
        let part = b.get(range)?;
        part.iter()
            .all(u8::is_ascii_digit)
            .then(|| part.iter().fold(0, |acc, &d| acc * 10 + u32::from(d - b'0')))
    };
    let (Some(year), Some(month), Some(day)) = (digits(0..4), digits(5..7), digits(8..10)) else {
        return false;
    };
    let (Some(hour), Some(minute), Some(second)) = (digits(11..13), digits(14..16), digits(17..19))
    else {
        return false;
    };
    let separators = b[4] == b'-' && b[7] == b'-' && matches!(b[10], b'T' | b't');
    let separators = separators && b[13] == b':' && b[16] == b':';
    let leap = year % 4 == 0 && (year % 100 != 0 || year % 400 == 0);
    let month_days = [31, if leap { 29 } else { 28 }, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31];
    let date_ok = (1..=12).contains(&month) && day >= 1 && day <= month_days[month as usize - 1];
    // Second 60 is a leap second, which RFC 3339 allows.
    let time_ok = hour < 24 && minute < 60 && second <= 60;
    if !(separators && date_ok && time_ok) {
        return false;
    }
    let mut rest = &b[19..];
    if let [b'.', tail @ ..] = rest {
        let fraction = tail.iter().take_while(|c| c.is_ascii_digit()).count();
        if fraction == 0 {
            return false;
        }
        rest = &tail[fraction..];
    }
    match rest {
        [b'Z' | b'z'] => true,
        [b'+' | b'-', h1, h2, b':', m1, m2] => {
            let all_digits = [h1, h2, m1, m2].iter().all(|c| c.is_ascii_digit());
            all_digits && (h1 - b'0') * 10 + (h2 - b'0') < 24 && (m1 - b'0') * 10 + (m2 - b'0') < 60
        }
        _ => false,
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
