//! Recording names: what a client may call a file in the data directory.
//!
//! A name is the file name, `<stem>.mcap`. The stem is 1 to [`MAX_STEM_LEN`] characters of
//! ASCII letters, digits, `_`, `-` and `.`, starting with a letter or a digit, so it can never
//! be a path (`/`, `\`), climb out of the data directory (`..`), hide (`.name`) or look like a
//! flag (`-name`). `.mcap` is added when missing.

use std::time::{SystemTime, UNIX_EPOCH};

use super::error::RecordError;

/// The file extension of every recording.
pub const EXTENSION: &str = ".mcap";
/// The longest stem (the name without `.mcap`), characters.
pub const MAX_STEM_LEN: usize = 100;

/// The file name for `name`: validated, with `.mcap` added when it lacks it.
///
/// ```
/// use pbf_record::names::file_name;
///
/// assert_eq!(file_name("honey-1").unwrap(), "honey-1.mcap");
/// assert_eq!(file_name("run.2.mcap").unwrap(), "run.2.mcap");
/// assert!(file_name("../etc/passwd").is_err());
/// assert!(file_name(".hidden").is_err());
/// ```
pub fn file_name(name: &str) -> Result<String, RecordError> {
    let stem = name.strip_suffix(EXTENSION).unwrap_or(name);
    let refuse = |why: &str| RecordError::InvalidName {
        name: name.to_string(),
        why: why.to_string(),
    };
    if stem.is_empty() {
        return Err(refuse("it is empty"));
    }
    if stem.len() > MAX_STEM_LEN {
        return Err(refuse(&format!(
            "it is longer than {MAX_STEM_LEN} characters"
        )));
    }
    if !stem
        .chars()
        .next()
        .is_some_and(|c| c.is_ascii_alphanumeric())
    {
        return Err(refuse("it must start with a letter or a digit"));
    }
    if let Some(bad) = stem
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.')))
    {
        return Err(refuse(&format!(
            "{bad:?} is not allowed: use ASCII letters, digits, '_', '-' and '.'"
        )));
    }
    if stem.contains("..") {
        return Err(refuse("'..' is not allowed"));
    }
    Ok(format!("{stem}{EXTENSION}"))
}

/// A name for a recording nobody named: `<session>-<UTC date>T<time>Z.mcap`, made unique
/// against `taken` with a `-2`, `-3`, ... suffix.
pub fn generated(session: &str, now: SystemTime, taken: impl Fn(&str) -> bool) -> String {
    let stamp = utc_stamp(now)
        .replace([':', '-'], "")
        .trim_end_matches('Z')
        .to_string();
    let base: String = format!("{session}-{stamp}Z")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '_' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect();
    let mut candidate = format!("{base}{EXTENSION}");
    let mut n = 2;
    while taken(&candidate) {
        candidate = format!("{base}-{n}{EXTENSION}");
        n += 1;
    }
    candidate
}

/// `time` as RFC 3339 UTC with seconds: `2026-12-13T21:55:00Z`.
///
/// ```
/// use std::time::{Duration, UNIX_EPOCH};
/// use pbf_record::names::utc_stamp;
///
/// assert_eq!(utc_stamp(UNIX_EPOCH + Duration::from_secs(86_400 + 61)), "1970-01-02T00:01:01Z");
/// ```
pub fn utc_stamp(time: SystemTime) -> String {
    let secs = time
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn traversal_and_odd_names_are_refused() {
        for bad in [
            "", ".mcap", "../x", "a/b", "a\\b", "..", "a..b", ".x", "-x", "a b", "é", "a\0b",
        ] {
            assert!(file_name(bad).is_err(), "{bad:?} was accepted");
        }
        assert!(file_name(&"a".repeat(MAX_STEM_LEN + 1)).is_err());
        assert_eq!(file_name(&"a".repeat(MAX_STEM_LEN)).unwrap().len(), 105);
    }

    #[test]
    fn generated_names_are_valid_and_unique() {
        let now = UNIX_EPOCH + Duration::from_secs(1_800_000_000);
        let first = generated("s1", now, |_| false);
        assert_eq!(first, "s1-20270115T080000Z.mcap");
        assert!(file_name(&first).is_ok());
        let second = generated("s1", now, |n| n == first);
        assert_eq!(second, "s1-20270115T080000Z-2.mcap");
    }

    #[test]
    fn stamps_are_rfc3339() {
        assert_eq!(utc_stamp(UNIX_EPOCH), "1970-01-01T00:00:00Z");
        assert_eq!(
            utc_stamp(UNIX_EPOCH + Duration::from_secs(951_782_400)),
            "2000-02-29T00:00:00Z"
        );
    }
}
