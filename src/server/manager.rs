//! The session manager: sessions by id, and the limits on how many and how large.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, RwLock};

use tokio::sync::watch;

use super::backend::{Backend, GpuAccess};
use super::config::ServerLimits;
use super::error::ApiError;
use super::metrics::Metrics;
use super::replay_runner::{self, ReplayOptions};
use super::session::{Command, RunOptions, Session, SessionKind, Snapshot};
use super::session_error::SessionError;
use pbf_sim::{Limits, Scene, SimParams};

/// Every live session, with the limits that bound them.
pub struct SessionManager {
    sessions: RwLock<BTreeMap<String, Arc<Session>>>,
    next_id: AtomicU64,
    /// The configured limits.
    pub limits: ServerLimits,
    /// The server's counters, handed to every runner.
    pub metrics: Arc<Metrics>,
    /// Replays being opened (counted against `max_replays` before they are in the table, so
    /// that concurrent requests cannot all pass the check).
    replays_opening: AtomicUsize,
    /// Counts the changes of the table (a session added or removed), for whoever lists the
    /// sessions as they come and go (the Foxglove endpoint's channels).
    changes: watch::Sender<u64>,
    /// The GPU sessions may step on (`--gpu`), or why there is none.
    gpu: GpuAccess,
}

impl SessionManager {
    /// An empty manager; GPU sessions step on `gpu`.
    pub fn new(limits: ServerLimits, gpu: GpuAccess) -> Self {
        Self {
            sessions: RwLock::new(BTreeMap::new()),
            next_id: AtomicU64::new(1),
            limits,
            metrics: Arc::new(Metrics::default()),
            replays_opening: AtomicUsize::new(0),
            changes: watch::channel(0).0,
            gpu,
        }
    }

    /// A receiver that sees a new value whenever a session is added or removed.
    pub fn watch_changes(&self) -> watch::Receiver<u64> {
        self.changes.subscribe()
    }

    fn changed(&self) {
        self.changes.send_modify(|n| *n += 1);
    }

    /// The particles left of `max_total_particles` once the live sessions other than
    /// `except` have what they reserved (what each can grow to), and the per-session cap.
    fn room(&self, sessions: &BTreeMap<String, Arc<Session>>, except: Option<&str>) -> usize {
        let in_use: usize = sessions
            .values()
            .filter(|s| s.kind == SessionKind::Live && Some(s.id.as_str()) != except)
            .map(|s| s.reserved.load(Ordering::SeqCst))
            .fold(0, usize::saturating_add);
        let room = self.limits.max_total_particles.saturating_sub(in_use);
        self.limits.max_particles_per_session.min(room)
    }

    /// Starts a session, or refuses it with 429 when a limit would be passed.
    pub fn create(
        &self,
        scene: Scene,
        params: SimParams,
        options: RunOptions,
    ) -> Result<Arc<Session>, ApiError> {
        self.create_with(scene, params, options, Backend::Cpu, false)
    }

    /// As [`SessionManager::create`], on `backend`; `paused` starts it paused at step 0 (a
    /// session that records from its first step starts its recording, then resumes).
    pub fn create_with(
        &self,
        scene: Scene,
        params: SimParams,
        options: RunOptions,
        backend: Backend,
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
        // What the session may grow to counts (an emitter pours later), not what it holds.
        let cap = self.room(&sessions, None);
        let id = format!("s{}", self.next_id.fetch_add(1, Ordering::Relaxed));
        let session = Session::start(
            id.clone(),
            scene,
            params,
            options,
            Limits { max_particles: cap },
            self.metrics.clone(),
            paused,
            backend,
            self.gpu.clone(),
        )?;
        sessions.insert(id, session.clone());
        drop(sessions);
        self.changed();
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
        {
            // Checked and counted under the table's lock: replays being opened count too.
            let sessions = self.sessions.write().unwrap_or_else(|p| p.into_inner());
            let replays = sessions
                .values()
                .filter(|s| s.kind == SessionKind::Replay)
                .count()
                + self.replays_opening.load(Ordering::SeqCst);
            if replays >= self.limits.max_replays {
                return Err(ApiError::limit(format!(
                    "{} replays are running, the limit (--max-replays)",
                    self.limits.max_replays
                ))
                .with_field("replays"));
            }
            self.replays_opening.fetch_add(1, Ordering::SeqCst);
        }
        let id = format!("s{}", self.next_id.fetch_add(1, Ordering::Relaxed));
        // Opening may read the whole file: not under the table's lock.
        let started = replay_runner::start(id.clone(), name, path, options);
        let mut sessions = self.sessions.write().unwrap_or_else(|p| p.into_inner());
        self.replays_opening.fetch_sub(1, Ordering::SeqCst);
        let session = started?;
        sessions.insert(id, session.clone());
        drop(sessions);
        self.changed();
        Ok(session)
    }

    /// Resets a live session, from its own scene or `replacement`, within the particles left
    /// for it. The reservation is raised to cover the replacement under the table's lock (so
    /// a concurrent create cannot take those particles), and the runner sets it exactly once
    /// the world is replaced; the table is not locked while the runner rebuilds. Waits for the
    /// runner: call off the async workers.
    pub fn reset(
        &self,
        session: &Session,
        replacement: Option<(Scene, SimParams)>,
    ) -> Result<Snapshot, ApiError> {
        if let Some((scene, params)) = &replacement {
            // Refused here rather than by the runner, so a bad replacement raises nothing.
            params.validate()?;
            scene.validate(params)?;
        }
        let limits = if session.kind == SessionKind::Live {
            let sessions = self.sessions.write().unwrap_or_else(|p| p.into_inner());
            let room = self.room(&sessions, Some(&session.id));
            let wanted = replacement
                .as_ref()
                .map(|(scene, params)| scene.max_particle_count(params.particle_spacing));
            if let Some(wanted) = wanted.filter(|&w| w <= room) {
                // One that does not fit is refused by the runner (429) and raises nothing.
                session.reserved.fetch_max(wanted, Ordering::SeqCst);
            }
            Limits {
                max_particles: room,
            }
        } else {
            Limits::default()
        };
        let (reply, answer) = tokio::sync::oneshot::channel();
        session.send(Command::Reset(replacement, limits, reply))?;
        let mut snapshot = answer
            .blocking_recv()
            .map_err(|_| SessionError::Stopped)??;
        session.decorate(&mut snapshot);
        Ok(snapshot)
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
        let removed = self
            .sessions
            .write()
            .unwrap_or_else(|p| p.into_inner())
            .remove(id)
            .ok_or_else(|| ApiError::no_session(id))?;
        self.changed();
        Ok(removed)
    }

    /// Removes every session (shutdown).
    pub fn drain(&self) -> Vec<Arc<Session>> {
        let mut sessions = self.sessions.write().unwrap_or_else(|p| p.into_inner());
        let drained = std::mem::take(&mut *sessions).into_values().collect();
        drop(sessions);
        self.changed();
        drained
    }
}
