//! When a session ran, in UTC: the start time a session file records, the date in its file
//! name and the date the progress table shows. Calendar arithmetic is jiff's.

use jiff::Timestamp;
use jiff::tz::TimeZone;
use std::path::{Path, PathBuf};

/// Seconds since 1970 now (`None` when the system clock is set before 1970).
#[must_use]
pub fn unix_now() -> Option<u64> {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).ok().map(|d| d.as_secs())
}

/// `unix_secs` in UTC with the `strftime` format `fmt`; `None` past the year 9999 (jiff's range).
fn utc(unix_secs: u64, fmt: &str) -> Option<String> {
    let t = Timestamp::from_second(i64::try_from(unix_secs).ok()?).ok()?;
    Some(t.to_zoned(TimeZone::UTC).strftime(fmt).to_string())
}

/// A date and minute in UTC, `YYYY-MM-DD HH:MM` (the progress table's `date`). A time past the
/// year 9999 is shown as its seconds since 1970.
#[must_use]
pub fn utc_minute(unix_secs: u64) -> String {
    utc(unix_secs, "%Y-%m-%d %H:%M").unwrap_or_else(|| format!("{unix_secs} s after 1970"))
}

/// A session file name in `dir`: `YYYY-MM-DD_HHMMSS_PSEUDONYM.session` (UTC, now; 1970-01-01
/// when the clock is before 1970), the pseudonym's characters other than ASCII letters, digits
/// and `-` replaced by `_`.
#[must_use]
pub fn session_path(dir: &Path, pseudonym: &str) -> PathBuf {
    let when = utc(unix_now().unwrap_or(0), "%Y-%m-%d_%H%M%S").unwrap_or_else(|| "9999-12-31_235959".into());
    let safe: String = pseudonym.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect();
    dir.join(format!("{when}_{safe}.session"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_dates_of_known_instants() {
        assert_eq!(utc_minute(0), "1970-01-01 00:00");
        // 2026-12-13 is day 20 800 since the epoch (worked: 56 years incl. 14 leap days = 20 454
        // days to 2026-01-01, plus 346 days to 13 December); 13:05:59 is 47 159 s into it.
        assert_eq!(utc_minute(20_800 * 86_400 + 47_159), "2026-12-13 13:05");
        // A leap day: 2000-02-29 is day 11 016.
        assert_eq!(utc_minute(11_016 * 86_400 + 86_399), "2000-02-29 23:59");
        assert_eq!(utc(11_016 * 86_400 + 3_723, "%Y-%m-%d_%H%M%S").as_deref(), Some("2000-02-29_010203"));
        assert_eq!(utc_minute(u64::MAX), format!("{} s after 1970", u64::MAX));
    }

    #[test]
    fn session_file_names_are_safe() {
        let p = session_path(Path::new("sessions"), "P 014/x");
        let name = p.file_name().and_then(|n| n.to_str()).expect("name");
        assert!(name.ends_with("_P_014_x.session"), "{name}");
        assert_eq!(name.len(), "YYYY-MM-DD_HHMMSS_P_014_x.session".len(), "{name}");
        assert!(p.starts_with("sessions"));
    }
}
