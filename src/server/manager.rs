//! The session manager: sessions by id, and the limits on how many and how large.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, RwLock};

use super::config::ServerLimits;
use super::error::ApiError;
use super::metrics::Metrics;
use super::replay::{self, ReplayOptions};
use super::session::{RunOptions, Session, SessionKind};
use crate::sim::{Limits, Scene, SimParams};

/// Every live session, with the limits that bound them.
pub struct SessionManager {
    sessions: RwLock<BTreeMap<String, Arc<Session>>>,
    next_id: AtomicU64,
    /// The configured limits.
    pub limits: ServerLimits,
    /// The server's counters, handed to every runner.
    pub metrics: Arc<Metrics>,
}

impl SessionManager {
    /// An empty manager.
    pub fn new(limits: ServerLimits) -> Self {
        Self {
            sessions: RwLock::new(BTreeMap::new()),
            next_id: AtomicU64::new(1),
            limits,
            metrics: Arc::new(Metrics::default()),
        }
    }

    /// Starts a session, or refuses it with 429 when a limit would be passed.
    pub fn create(
        &self,
        scene: Scene,
        params: SimParams,
        options: RunOptions,
    ) -> Result<Arc<Session>, ApiError> {
        self.create_with(scene, params, options, false)
    }

    /// As [`SessionManager::create`]; `paused` starts it paused at step 0 (a session that
    /// records from its first step starts its recording, then resumes).
    pub fn create_with(
        &self,
        scene: Scene,
        params: SimParams,
        options: RunOptions,
        paused: bool,
    ) -> Result<Arc<Session>, ApiError> {
        let mut sessions = self.sessions.write().unwrap_or_else(|p| p.into_inner());
        let live = sessions
            .values()
            .filter(|s| s.kind == SessionKind::Live)
            .count();
        if live >= self.limits.max_sessions {
            return Err(ApiError::limit(format!(
                "{} sessions are running, the limit (--max-sessions)",
                self.limits.max_sessions
            ))
            .with_field("sessions"));
        }
        let in_use: usize = sessions
            .values()
            .filter(|s| s.kind == SessionKind::Live)
            .map(|s| s.snapshot().particles)
            .sum();
        let room = self.limits.max_total_particles.saturating_sub(in_use);
        let cap = self.limits.max_particles_per_session.min(room);
        let id = format!("s{}", self.next_id.fetch_add(1, Ordering::Relaxed));
        let session = Session::start(
            id.clone(),
            scene,
            params,
            options,
            Limits { max_particles: cap },
            self.metrics.clone(),
            paused,
        )?;
        sessions.insert(id, session.clone());
        Ok(session)
    }

    /// Starts a replay of recording `name` at `path`, or refuses it with 429 when
    /// `max_replays` replays run already. Opens the file: call off the async workers.
    pub fn create_replay(
        &self,
        name: &str,
        path: &std::path::Path,
        options: ReplayOptions,
    ) -> Result<Arc<Session>, ApiError> {
        let replays = self
            .all()
            .iter()
            .filter(|s| s.kind == SessionKind::Replay)
            .count();
        if replays >= self.limits.max_replays {
            return Err(ApiError::limit(format!(
                "{} replays are running, the limit (--max-replays)",
                self.limits.max_replays
            ))
            .with_field("replays"));
        }
        let id = format!("s{}", self.next_id.fetch_add(1, Ordering::Relaxed));
        // Opening may read the whole file: not under the table's lock.
        let session = replay::start(id.clone(), name, path, options)?;
        self.sessions
            .write()
            .unwrap_or_else(|p| p.into_inner())
            .insert(id, session.clone());
        Ok(session)
    }

    /// The session with that id.
    pub fn get(&self, id: &str) -> Result<Arc<Session>, ApiError> {
        self.sessions
            .read()
            .unwrap_or_else(|p| p.into_inner())
            .get(id)
            .cloned()
            .ok_or_else(|| ApiError::no_session(id))
    }

    /// Every session, by id.
    pub fn all(&self) -> Vec<Arc<Session>> {
        let sessions = self.sessions.read().unwrap_or_else(|p| p.into_inner());
        sessions.values().cloned().collect()
    }

    /// Removes a session from the table (its runner is stopped by the caller).
    pub fn remove(&self, id: &str) -> Result<Arc<Session>, ApiError> {
        self.sessions
            .write()
            .unwrap_or_else(|p| p.into_inner())
            .remove(id)
            .ok_or_else(|| ApiError::no_session(id))
    }

    /// Removes every session (shutdown).
    pub fn drain(&self) -> Vec<Arc<Session>> {
        let mut sessions = self.sessions.write().unwrap_or_else(|p| p.into_inner());
        std::mem::take(&mut *sessions).into_values().collect()
    }
}
