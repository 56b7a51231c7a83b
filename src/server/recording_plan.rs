//! Recording orchestration that handlers share, below them: the checked plan of a recording
//! (`POST /sessions` with `record` and `POST /sessions/{id}/recording` both start one), starting
//! it on a session, and where a recording of the data directory is.
//!
//! File work (creating the file) runs off the async workers (`spawn_blocking`); the recorder's
//! writer is a thread of its own.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::SystemTime;

use serde::Deserialize;
use utoipa::ToSchema;

use super::config::ServerConfig;
use super::error::ApiError;
use super::session::{lock, Command, Session, SessionKind, Snapshot};
use pbf_record::{catalog, names, RecordOptions, Recorder};

/// The largest `every` of a recording: one frame per this many steps.
pub const MAX_EVERY: u32 = 1000;

/// `POST /sessions/{id}/recording` body, and `record` of `POST /sessions`.
#[derive(Clone, Debug, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StartRecording {
    /// File name in the data directory (`.mcap` is added): ASCII letters, digits, `_`, `-`,
    /// `.`, starting with a letter or digit, at most 100 characters. Default
    /// `<session>-<UTC time>.mcap`. An existing name is refused (409 `name_taken`).
    #[serde(default)]
    pub name: Option<String>,
    /// One frame every this many steps, [1, 1000]. Default 1.
    #[serde(default)]
    #[schema(minimum = 1, maximum = 1000, default = 1)]
    pub every: Option<u32>,
    /// Add each particle's speed to the cloud (for colouring). Default true.
    #[serde(default)]
    pub speed: Option<bool>,
}

/// The validated file name and options of a recording request, checked before anything
/// starts (so `POST /sessions` with a bad `record` creates no session).
pub(crate) struct RecordingPlan {
    name: Option<String>,
    options: RecordOptions,
}

impl RecordingPlan {
    /// Checks a recording request against the configuration: `every` within [1,
    /// [`MAX_EVERY`]], a valid file name that is not taken yet.
    pub(crate) fn check(config: &ServerConfig, body: &StartRecording) -> Result<Self, ApiError> {
        let every = body.every.unwrap_or(1);
        if !(1..=MAX_EVERY).contains(&every) {
            return Err(ApiError::out_of_range("every", every, "[1, 1000]"));
        }
        let name = body.name.as_deref().map(names::file_name).transpose()?;
        if let Some(name) = &name {
            if config.data_dir.join(name).exists() {
                return Err(pbf_record::RecordError::Exists(name.clone()).into());
            }
        }
        Ok(RecordingPlan {
            name,
            options: RecordOptions {
                every,
                speed: body.speed.unwrap_or(true),
                max_bytes: config.limits.max_recording_bytes,
                ..RecordOptions::default()
            },
        })
    }
}

/// Starts recording `session` as planned; the session's snapshot after it.
pub(crate) async fn start_on(
    config: &ServerConfig,
    session: &Arc<Session>,
    plan: RecordingPlan,
) -> Result<Snapshot, ApiError> {
    if session.kind == SessionKind::Replay {
        return Err(ApiError::conflict(
            "a replay cannot be recorded: its file is the recording",
        ));
    }
    if session.recording_now().is_some() {
        return Err(ApiError::conflict(
            "the session records already: DELETE its recording first",
        ));
    }
    let dir = config.data_dir.clone();
    let snapshot = session.snapshot();
    let scene = lock(&session.scene).clone();
    let start = pbf_record::RecordingStart {
        session: session.id.clone(),
        scene,
        params: snapshot.params,
        started: SystemTime::now(),
    };
    let id = session.id.clone();
    let (recorder, path) = tokio::task::spawn_blocking(move || {
        std::fs::create_dir_all(&dir).map_err(|e| pbf_record::RecordError::io(&dir, e))?;
        let name = match plan.name {
            Some(name) => name,
            None => names::generated(&id, start.started, |n| dir.join(n).exists()),
        };
        let path = dir.join(&name);
        match Recorder::create(&path, &name, start, plan.options) {
            Ok(recorder) => Ok((recorder, path)),
            // Someone else's file: never touched.
            Err(e @ pbf_record::RecordError::Exists(_)) => Err(e),
            Err(e) => {
                // Created, then the first write failed (a full disk): the empty file would
                // hold the name and make the retry a 409.
                let _ = std::fs::remove_file(&path);
                Err(e)
            }
        }
    })
    .await??;
    match session
        .ask(|reply| Command::StartRecording(Box::new(recorder), reply))
        .await
    {
        Ok(snapshot) => Ok(snapshot),
        Err(e) => {
            // Refused (a concurrent start won): the empty file it made goes.
            let _ = tokio::task::spawn_blocking(move || std::fs::remove_file(path)).await;
            Err(e.into())
        }
    }
}

/// The file name and path of recording `name` in the data directory: a valid name of a plain
/// file there, or the error to answer (422 `invalid_name`, 404 `not_found`).
pub(crate) fn recording_path(
    config: &ServerConfig,
    name: &str,
) -> Result<(String, PathBuf), ApiError> {
    let file = names::file_name(name)?;
    let path = catalog::path_of(&config.data_dir, &file)?;
    // A link could point anywhere on the server's disk: only plain files of the data
    // directory are recordings.
    let plain = std::fs::symlink_metadata(&path).is_ok_and(|m| m.file_type().is_file());
    if !plain {
        return Err(pbf_record::RecordError::NotFound(file).into());
    }
    Ok((file, path))
}
