//! The data directory: which recordings it holds, and what each one is.
//!
//! Every `*.mcap` file with a valid name ([`super::names`]) is a recording. Describing one
//! reads its summary when it is finished (a few seeks) and scans it when it is not, so the
//! server describes the files it is writing itself from its recorders instead (`skip`).

use std::fs;
use std::path::{Path, PathBuf};

use super::bounded::{corrupt, guarded};
use super::error::RecordError;
use super::names;
use super::reader::Recording;
use super::recover::{recover, RecoverReport};

/// One recording as the listing shows it.
#[derive(Clone, Debug, PartialEq)]
pub struct Listed {
    /// The file name (`<stem>.mcap`).
    pub name: String,
    /// Size, bytes.
    pub size: u64,
    /// Whether it is finished (summary and index written).
    pub finished: bool,
    /// Frames in it.
    pub frames: u64,
    /// Simulated seconds from the first frame to the last.
    pub duration_s: f64,
    /// The session it recorded.
    pub session: Option<String>,
    /// Wall-clock start, RFC 3339 UTC.
    pub started: Option<String>,
    /// Step of the first frame.
    pub first_step: Option<u64>,
    /// Step of the last frame.
    pub last_step: Option<u64>,
    /// Why it cannot be read, when it cannot.
    pub error: Option<String>,
}

impl Listed {
    /// The listing of an open recording.
    pub fn of(name: &str, recording: &Recording) -> Listed {
        Listed {
            name: name.to_string(),
            size: recording.size,
            finished: recording.finished(),
            frames: recording.frames,
            duration_s: recording.duration_s(),
            session: Some(recording.meta.session.clone()),
            started: Some(recording.meta.started.clone()),
            first_step: (recording.frames > 0).then_some(recording.first_step),
            last_step: (recording.frames > 0).then_some(recording.last_step),
            error: None,
        }
    }
}

/// The path of recording `name` in `dir`, validated; [`RecordError::NotFound`] when no such
/// file exists.
pub fn path_of(dir: &Path, name: &str) -> Result<PathBuf, RecordError> {
    let file = names::file_name(name)?;
    let path = dir.join(&file);
    if path.is_file() {
        Ok(path)
    } else {
        Err(RecordError::NotFound(file))
    }
}

/// Describes recording `name` in `dir`.
pub fn describe(dir: &Path, name: &str) -> Result<Listed, RecordError> {
    let path = path_of(dir, name)?;
    let file = names::file_name(name)?;
    Ok(describe_path(&file, &path))
}

/// Opens `path`, a panic (there should be none: [`super::bounded`]) turned into an error, so
/// one bad file never takes the listing or the start-up recovery down.
fn open_guarded(path: &Path) -> Result<Recording, RecordError> {
    guarded(|| Recording::open(path)).unwrap_or_else(|panic| Err(corrupt(path, panic)))
}

fn describe_path(name: &str, path: &Path) -> Listed {
    match open_guarded(path) {
        Ok(recording) => Listed::of(name, &recording),
        Err(e) => Listed {
            name: name.to_string(),
            size: fs::metadata(path).map(|m| m.len()).unwrap_or(0),
            finished: false,
            frames: 0,
            duration_s: 0.0,
            session: None,
            started: None,
            first_step: None,
            last_step: None,
            error: Some(e.to_string()),
        },
    }
}

/// The names of the recordings in `dir`, sorted; none when `dir` does not exist.
pub fn names_in(dir: &Path) -> Result<Vec<String>, RecordError> {
    let entries = match fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(RecordError::io(dir, e)),
    };
    let mut found: Vec<String> = entries
        .filter_map(|e| e.ok())
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.ends_with(names::EXTENSION) && names::file_name(n).is_ok_and(|f| &f == n))
        .collect();
    found.sort();
    Ok(found)
}

/// Every recording in `dir`, sorted by name; those for which `skip` is true are left out
/// (the caller describes them). A file that cannot be read is listed with its `error`, whatever
/// it holds.
pub fn list(dir: &Path, skip: impl Fn(&str) -> bool) -> Result<Vec<Listed>, RecordError> {
    Ok(names_in(dir)?
        .into_iter()
        .filter(|n| !skip(n))
        .map(|n| describe_path(&n, &dir.join(&n)))
        .collect())
}

/// Removes recording `name` from `dir`.
pub fn delete(dir: &Path, name: &str) -> Result<(), RecordError> {
    let path = path_of(dir, name)?;
    fs::remove_file(&path).map_err(|e| RecordError::io(&path, e))
}

/// Recovers every unfinished recording in `dir` in place: each is rewritten into a hidden
/// temporary file, which then replaces it (a rename, so a crash during recovery leaves the
/// original). Finished recordings are not in the result; files that cannot be read (not
/// recordings, damaged) are left alone and are in it with their error. Returns what was done
/// per file; nothing in a file's content can make it fail or panic.
pub fn recover_unfinished(dir: &Path) -> Vec<(String, Result<RecoverReport, RecordError>)> {
    let mut done = Vec::new();
    for name in names_in(dir).unwrap_or_default() {
        let path = dir.join(&name);
        match open_guarded(&path) {
            Ok(r) if !r.finished() => {}
            Ok(_) => continue,
            Err(e) => {
                done.push((name, Err(e)));
                continue;
            }
        }
        let temporary = dir.join(format!(".{name}.recovering"));
        let _ = fs::remove_file(&temporary);
        let outcome = recover(&path, &temporary).and_then(|report| {
            fs::rename(&temporary, &path).map_err(|e| RecordError::io(&path, e))?;
            Ok(report)
        });
        if outcome.is_err() {
            let _ = fs::remove_file(&temporary);
        }
        done.push((name, outcome));
    }
    done
}
