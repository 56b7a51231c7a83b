//! The session manager: sessions by id, and the limits on how many and how large.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, RwLock};

use super::config::ServerLimits;
use super::error::ApiError;
use super::metrics::Metrics;
use super::session::{RunOptions, Session};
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
        let mut sessions = self.sessions.write().unwrap_or_else(|p| p.into_inner());
        if sessions.len() >= self.limits.max_sessions {
            return Err(ApiError::limit(format!(
                "{} sessions are running, the limit (--max-sessions)",
                self.limits.max_sessions
            ))
            .with_field("sessions"));
        }
        let in_use: usize = sessions.values().map(|s| s.snapshot().particles).sum();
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
        )?;
        sessions.insert(id, session.clone());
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
