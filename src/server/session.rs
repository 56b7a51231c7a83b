//! A session: a runner on its own OS thread that owns a `sim::World`, driven by a closed set of
//! commands over a channel, publishing its latest encoded frames through `watch` cells (a slow
//! viewer skips frames; the solver never waits for one and no queue grows).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use tokio::sync::{broadcast, oneshot, watch};
use utoipa::ToSchema;

use super::backend::{Backend, GpuAccess};
use super::frames::{ChannelScratch, Frames, Fresh};
use super::interrupts::Interrupts;
use super::metrics::Metrics;
use super::session_error::SessionError;
use super::session_views::{RecordingView, ReplayView};
use super::settle::SettleWatch;
use pbf_record::{FrameIn, Recorder, RecorderStatus};
use pbf_sim::{Interrupted, Limits, Scene, SimParams, Simulation, StepStats, WorldStatus};

/// Whether a session computes or plays a recording back.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SessionKind {
    /// A simulation stepped by its runner.
    #[default]
    Live,
    /// A recording played back (`POST /api/v1/replays`).
    Replay,
}

/// How fast a session steps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Pace {
    /// Simulated time follows wall time; a solver that cannot keep up runs flat out and
    /// reports its lag.
    #[default]
    Realtime,
    /// As fast as it computes.
    Max,
}

/// Where a session is in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SessionState {
    /// Stepping.
    Running,
    /// Not stepping until resumed (or stepped by hand).
    Paused,
    /// The step limit was reached.
    Finished,
    /// The world diverged; `reason` says why.
    Failed,
}

/// How a session runs: pace, publication and limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct RunOptions {
    /// Realtime or max.
    pub pace: Pace,
    /// Publish a frame every this many steps (at least 1).
    #[schema(minimum = 1, maximum = 1000)]
    pub publish_every: u32,
    /// Stop (finished) after this many steps; none by default.
    pub max_steps: Option<u64>,
    /// Start again from the scene's first state (with the parameters in force) once the
    /// motion has died down: the rms speed under 2 % of sqrt(g x spacing) for 3 simulated
    /// seconds (`settle`). Not while a recording runs. Default false; on for the demo
    /// sessions unless `--demo-loop false`.
    #[serde(default)]
    pub loop_when_settled: bool,
}

/// What GET shows of a session; the runner updates it after every step.
#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct Snapshot {
    /// Session id.
    pub id: String,
    /// Life state.
    pub state: SessionState,
    /// Why it failed, when it did.
    pub reason: Option<String>,
    /// Steps taken.
    pub step: u64,
    /// Simulated time, s.
    pub time: f64,
    /// Particles now.
    pub particles: usize,
    /// The scene's name.
    pub scene: String,
    /// The parameters in force.
    #[schema(schema_with = super::schemas::sim_params)]
    pub params: SimParams,
    /// How it runs.
    pub options: RunOptions,
    /// Statistics of the last step.
    #[schema(value_type = super::schemas::sim::StepStats)]
    pub stats: StepStats,
    /// Steps per second over the last second of wall time.
    pub steps_per_s: f64,
    /// Seconds the simulation is behind wall time (realtime pace; 0 otherwise).
    pub lag_s: f64,
    /// Connected viewers.
    pub viewers: usize,
    /// Live or replay.
    pub kind: SessionKind,
    /// The solver that steps it: `cpu`, or `gpu` (asked for at creation; replays: `cpu`).
    pub backend: Backend,
    /// The session's recording, in progress or the last one (live sessions; null when none).
    pub recording: Option<RecordingView>,
    /// Where the replay is: its recording, position, range, speed and loop (replays only).
    pub replay: Option<ReplayView>,
    /// The step batch in progress (`POST /step` answers 202 while it goes on); null when none.
    pub batch: Option<BatchProgress>,
    /// Times the session has started again by itself after settling (`loop_when_settled`).
    pub restarts: u64,
}

/// Where a step batch is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, ToSchema)]
pub struct BatchProgress {
    /// Steps the batch was asked for.
    pub count: u64,
    /// Steps it has left.
    pub steps_left: u64,
}

/// How long `POST /step` waits for its batch before it answers 202 and lets the batch go on,
/// its progress in the session's `batch`.
pub const BATCH_REPLY_AFTER: Duration = Duration::from_secs(2);

/// A step batch in progress on a runner.
struct Batch {
    count: u64,
    left: u64,
    /// Who waits for it, until it ends or [`BATCH_REPLY_AFTER`] has passed.
    reply: Option<Reply>,
    started: Instant,
}

/// A change the stream tells every viewer about.
#[derive(Clone, Debug)]
pub enum Event {
    /// New state.
    State(SessionState, Option<String>),
    /// New parameters.
    Params(SimParams),
}

/// The commands a runner obeys.
pub(crate) enum Command {
    SetParams(SimParams, Reply),
    Pause(Reply),
    Resume(Reply),
    Step(u64, Reply),
    /// Rebuild at step 0 (from this scene and these params, or the session's own), within
    /// these limits (the room the manager found for it).
    Reset(Option<(Scene, SimParams)>, Limits, Reply),
    SetOptions(RunOptions, Reply),
    StartRecording(Box<Recorder>, Reply),
    StopRecording(Reply),
    Seek(SeekTo, Reply),
    SetReplay {
        speed: Option<f64>,
        looping: Option<bool>,
        reply: Reply,
    },
    /// A copy of the frame shown now (a surface mesh is made of it, off the runner).
    Positions(oneshot::Sender<FrameCopy>),
    Shutdown,
}

/// The particles a session shows now, copied for work off its runner thread.
pub(crate) struct FrameCopy {
    /// The step shown.
    pub step: u64,
    /// Its simulated time, s.
    pub time: f64,
    /// The positions, m (none before a replay's first frame).
    pub positions: Vec<glam::Vec3A>,
    /// The parameters in force.
    pub params: SimParams,
}

/// Where a replay seeks to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum SeekTo {
    /// The first frame at or after this step.
    Step(u64),
    /// The first frame at or after this simulated time, s.
    Time(f64),
}

/// Where a runner answers a command: the session after it, or why it refused.
pub(crate) type Reply = oneshot::Sender<Result<Snapshot, SessionError>>;

/// The recording status a session shows: the recorder's, in progress or the last one.
pub(crate) type RecordingCell = Arc<Mutex<Option<Arc<Mutex<RecorderStatus>>>>>;

/// The async side's handle on a session.
pub struct Session {
    /// Session id.
    pub id: String,
    /// The latest snapshot.
    pub snapshot: Arc<Mutex<Snapshot>>,
    /// The latest frames.
    pub frames: Arc<Frames>,
    /// State and parameter changes.
    pub events: broadcast::Sender<Event>,
    /// The container, for the stream's hello.
    pub scene: Arc<Mutex<Scene>>,
    /// Connected viewers.
    pub viewers: Arc<AtomicUsize>,
    /// Turns true when the session is deleted: its viewers close.
    pub deleted: watch::Sender<bool>,
    /// Live or replay.
    pub kind: SessionKind,
    pub(crate) recording: RecordingCell,
    pub(crate) replay: Option<Arc<Mutex<ReplayView>>>,
    /// The runner's inbox: send through [`Session::send`], which also interrupts the step.
    pub(crate) commands: mpsc::Sender<Command>,
    /// Raised with every command, so that a long step is undone and the command served now.
    pub(crate) interrupts: Interrupts,
    pub(crate) thread: Mutex<Option<JoinHandle<()>>>,
    /// The most particles the session can hold (its blocks plus its emitters' caps): what it
    /// counts against `--max-total-particles`, since an emitter grows it later. 0 for replays.
    /// The runner sets it when a reset replaces the world; the manager raises it beforehand.
    pub(crate) reserved: Arc<AtomicUsize>,
}

impl Session {
    /// Builds the world (validated) on `backend` and starts its runner thread, running or
    /// `paused`.
    #[allow(clippy::too_many_arguments)]
    pub fn start(
        id: String,
        scene: Scene,
        params: SimParams,
        options: RunOptions,
        limits: Limits,
        metrics: Arc<Metrics>,
        paused: bool,
        backend: Backend,
        gpu: GpuAccess,
    ) -> Result<Arc<Session>, SessionError> {
        let world = gpu.build(backend, scene.clone(), params.clone(), &limits)?;
        let reserved = scene.max_particle_count(params.particle_spacing);
        let state = if paused {
            SessionState::Paused
        } else {
            SessionState::Running
        };
        let snapshot = Arc::new(Mutex::new(Snapshot {
            id: id.clone(),
            state,
            reason: None,
            step: 0,
            time: 0.0,
            particles: world.particle_count(),
            scene: scene.name.clone(),
            params,
            options,
            stats: world.stats().clone(),
            steps_per_s: 0.0,
            lag_s: 0.0,
            viewers: 0,
            kind: SessionKind::Live,
            backend,
            recording: None,
            replay: None,
            batch: None,
            restarts: 0,
        }));
        let recording: RecordingCell = Arc::new(Mutex::new(None));
        let (commands, inbox) = mpsc::channel();
        let frames = Arc::new(Frames::new());
        let (events, _) = broadcast::channel(64);
        let viewers = Arc::new(AtomicUsize::new(0));
        let interrupts = Interrupts::default();
        let reserved = Arc::new(AtomicUsize::new(reserved));
        let runner = Runner {
            interrupts: interrupts.clone(),
            reserved: reserved.clone(),
            world,
            backend,
            gpu,
            limits,
            options,
            state,
            snapshot: snapshot.clone(),
            frames: frames.clone(),
            events: events.clone(),
            scene: scene.clone(),
            scratch: ChannelScratch::default(),
            fresh: Fresh::default(),
            metrics,
            recorder: None,
            recording: recording.clone(),
            batch: None,
            settle: SettleWatch::default(),
            restarts: 0,
        };
        let thread = std::thread::Builder::new()
            .name(format!("session-{id}"))
            .spawn(move || runner.run(inbox))
            .map_err(|source| SessionError::Unavailable {
                thread: "runner",
                source,
            })?;
        Ok(Arc::new(Session {
            id,
            commands,
            interrupts,
            snapshot,
            frames,
            events,
            scene: Arc::new(Mutex::new(scene)),
            viewers,
            deleted: watch::channel(false).0,
            kind: SessionKind::Live,
            recording,
            replay: None,
            thread: Mutex::new(Some(thread)),
            reserved,
        }))
    }

    /// The latest snapshot, with the viewer count, the recording and the replay.
    pub fn snapshot(&self) -> Snapshot {
        let mut s = lock(&self.snapshot).clone();
        self.decorate(&mut s);
        s
    }

    pub(crate) fn decorate(&self, s: &mut Snapshot) {
        s.viewers = self.viewers.load(Ordering::Relaxed);
        s.kind = self.kind;
        s.recording = lock(&self.recording)
            .as_ref()
            .map(|cell| RecordingView::from(&*lock(cell)));
        s.replay = self.replay.as_ref().map(|cell| lock(cell).clone());
    }

    /// The name of the file this session records into now, if it records.
    pub fn recording_now(&self) -> Option<String> {
        let cell = lock(&self.recording).clone()?;
        let status = lock(&cell);
        (status.state == pbf_record::RecorderState::Recording).then(|| status.name.clone())
    }

    /// Sends a command and waits for the runner's answer.
    pub(crate) async fn ask(
        &self,
        make: impl FnOnce(Reply) -> Command,
    ) -> Result<Snapshot, SessionError> {
        let (reply, answer) = oneshot::channel();
        self.send(make(reply))?;
        let mut snapshot = answer.await.map_err(|_| SessionError::Stopped)??;
        self.decorate(&mut snapshot);
        Ok(snapshot)
    }

    /// A copy of the particles the session shows now, from its runner (which answers between
    /// steps, so the copy is one whole step).
    pub(crate) async fn frame_copy(&self) -> Result<FrameCopy, SessionError> {
        let (reply, answer) = oneshot::channel();
        self.send(Command::Positions(reply))?;
        answer.await.map_err(|_| SessionError::Stopped)
    }

    /// Hands the runner a command, interrupting the step in progress (which is undone and
    /// taken again after the command), so that no command waits for a long step.
    pub(crate) fn send(&self, command: Command) -> Result<(), SessionError> {
        self.commands
            .send(command)
            .map_err(|_| SessionError::Stopped)?;
        self.interrupts.command_sent();
        Ok(())
    }

    /// Stops the runner and waits for its thread, off the async workers: what deleting a
    /// session and the server's shutdown do. Viewers get a close frame; the recording, if
    /// any, is finished. A runner that panicked is logged; there is nobody left to answer.
    pub async fn stop(self: Arc<Self>) {
        if let Err(e) = tokio::task::spawn_blocking(move || self.stop_and_join()).await {
            tracing::error!("stopping a session failed: {e}");
        }
    }

    /// Stops the runner and waits for its thread (blocking: call off the async workers, or
    /// use [`Session::stop`]). The step in progress is interrupted, so this takes one
    /// iteration of it and the recording's finish.
    pub fn stop_and_join(&self) {
        self.deleted.send_replace(true);
        let _ = self.commands.send(Command::Shutdown);
        self.interrupts.stop();
        if let Some(thread) = lock(&self.thread).take() {
            let _ = thread.join();
        }
    }
}

pub(crate) fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // A poisoned lock only means a panic elsewhere; the data is still the last snapshot.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

struct Runner {
    world: Box<dyn Simulation>,
    /// The solver the world steps on, and the GPU it takes (a reset rebuilds on the same).
    backend: Backend,
    gpu: GpuAccess,
    /// What the session's handle raises to interrupt a step.
    interrupts: Interrupts,
    /// The session's particle reservation (`Session::reserved`).
    reserved: Arc<AtomicUsize>,
    limits: Limits,
    options: RunOptions,
    state: SessionState,
    snapshot: Arc<Mutex<Snapshot>>,
    frames: Arc<Frames>,
    events: broadcast::Sender<Event>,
    scene: Scene,
    scratch: ChannelScratch,
    /// Per frame variant: the current step was published to it. A variant first watched while
    /// the session is idle (paused, finished) is published on the next idle tick.
    fresh: Fresh,
    metrics: Arc<Metrics>,
    recorder: Option<Recorder>,
    recording: RecordingCell,
    /// A step batch in progress (`POST /step`). It is stepped one step per turn of the loop,
    /// so commands are served between its steps.
    batch: Option<Batch>,
    /// Watches for the motion to die down (`loop_when_settled`).
    settle: SettleWatch,
    /// Times the world started again after settling.
    restarts: u64,
}

/// How often an idle runner looks for viewers of a variant it has not published yet.
const IDLE_PUBLISH_EVERY: Duration = Duration::from_millis(100);

impl Runner {
    /// Publishes the current step to every watched variant.
    fn publish_step(&mut self) {
        self.fresh = Fresh::default();
        self.frames
            .publish(self.world.as_ref(), &mut self.scratch, &mut self.fresh);
    }

    fn run(mut self, inbox: mpsc::Receiver<Command>) {
        let mut clock = Clock::new(self.world.time());
        let mut rate = Rate::default();
        self.publish_step();
        loop {
            // Before the inbox is looked at (`interrupts`): what it shows needs no interruption.
            self.interrupts.clear_waiting();
            let stepping = self.state == SessionState::Running;
            // Take every waiting command; block only when there is nothing to step.
            let next = if self.batch.is_some() {
                // A batch steps as fast as it computes, a command between any two steps.
                inbox
                    .try_recv()
                    .map_err(|e| e == mpsc::TryRecvError::Disconnected)
            } else if stepping {
                match self.options.pace {
                    Pace::Max => inbox
                        .try_recv()
                        .map_err(|e| e == mpsc::TryRecvError::Disconnected),
                    Pace::Realtime => {
                        let wait = clock.until_due(self.world.time());
                        inbox
                            .recv_timeout(wait)
                            .map_err(|e| e == mpsc::RecvTimeoutError::Disconnected)
                    }
                }
            } else {
                // Idle: wake now and then so that a viewer who opens a paused session gets its
                // frame in the variant it asked for (frames are encoded only for variants
                // somebody watches).
                match inbox.recv_timeout(IDLE_PUBLISH_EVERY) {
                    Err(mpsc::RecvTimeoutError::Timeout) => {
                        self.frames.publish(
                            self.world.as_ref(),
                            &mut self.scratch,
                            &mut self.fresh,
                        );
                        continue;
                    }
                    other => other.map_err(|_| true),
                }
            };
            match next {
                Ok(Command::Shutdown) | Err(true) => {
                    // Deletion and shutdown finish the file: summary and index.
                    self.stop_recording();
                    return;
                }
                Ok(command) => {
                    self.obey(command, &mut clock);
                    continue;
                }
                Err(false) => {}
            }
            if self.batch.is_some() {
                self.step_batch();
                continue;
            }
            if self.state != SessionState::Running {
                continue;
            }
            let Some(stats) = self.try_step(None) else {
                continue;
            };
            self.record_if_due();
            self.metrics.observe_step(stats.stage_ms.total());
            rate.tick();
            if let WorldStatus::Diverged { reason, .. } = &stats.status {
                self.set_state(SessionState::Failed, Some(reason.clone()));
            } else if self
                .options
                .max_steps
                .is_some_and(|max| self.world.step_count() >= max)
            {
                self.set_state(SessionState::Finished, None);
            }
            let step = self.world.step_count();
            if step.is_multiple_of(u64::from(self.options.publish_every.max(1))) {
                self.publish_step();
            }
            if self.settled() {
                self.restart_settled(&mut clock);
            }
            let lag = match self.options.pace {
                Pace::Realtime => clock.lag(self.world.time()),
                Pace::Max => 0.0,
            };
            self.update_snapshot(rate.per_second(), lag);
        }
    }

    /// Takes a step, unless a command arrives, the session stops or `deadline` passes while it
    /// computes: then the step is undone and `None` returned, and the loop serves the command
    /// and takes the step again. A command never waits for a whole step, so a client that
    /// sends them faster than a step takes holds the session at that step until it stops.
    fn try_step(&mut self, deadline: Option<Instant>) -> Option<StepStats> {
        let interrupts = &self.interrupts;
        let interrupted = || interrupts.asked() || deadline.is_some_and(|d| Instant::now() >= d);
        match self.world.step_unless(&interrupted) {
            Ok(stats) => Some(stats.clone()),
            Err(Interrupted) => {
                self.metrics.steps_undone.fetch_add(1, Ordering::Relaxed);
                None
            }
        }
    }

    /// Whether the world, stepping on its own, has settled and should start again: the
    /// option is on, nothing records it, and the watch has seen it still long enough.
    fn settled(&mut self) -> bool {
        if !self.options.loop_when_settled
            || self.state != SessionState::Running
            || self.recorder.is_some()
        {
            self.settle.clear();
            return false;
        }
        self.settle.observe(self.world.stats(), self.world.params())
    }

    /// Starts the world again from the scene's first state with the parameters in force. The
    /// scene is the one the session holds (its particles are already reserved), so this
    /// cannot fail on the limits; a build error only leaves the world as it is.
    fn restart_settled(&mut self, clock: &mut Clock) {
        self.settle.clear();
        match self.gpu.build(
            self.backend,
            self.scene.clone(),
            self.world.params().clone(),
            &self.limits,
        ) {
            Ok(world) => {
                self.world = world;
                self.restarts += 1;
                *clock = Clock::new(0.0);
                self.publish_step();
                tracing::debug!(restarts = self.restarts, "a settled session started again");
            }
            Err(e) => tracing::warn!("a settled session could not start again: {e}"),
        }
    }

    /// Hands the frame to the recorder when this step is a recorded one. Waits while the
    /// writer's channel is full (a slow disk slows the solver; no frame is dropped). A writer
    /// that has failed is finished and let go; the session goes on.
    fn record_if_due(&mut self) {
        let Some(recorder) = &self.recorder else {
            return;
        };
        if !self
            .world
            .step_count()
            .is_multiple_of(u64::from(recorder.every()))
        {
            return;
        }
        self.record_now();
    }

    fn record_now(&mut self) {
        let Some(recorder) = &self.recorder else {
            return;
        };
        let frame = FrameIn::of_world(self.world.as_ref(), recorder.wants_speed());
        if recorder.record(frame).is_err() {
            self.stop_recording();
        }
    }

    fn stop_recording(&mut self) {
        if let Some(recorder) = self.recorder.take() {
            // Joins the writer: queued frames are written, then the summary and the index.
            let _ = recorder.finish();
        }
    }

    fn update_snapshot(&self, steps_per_s: f64, lag_s: f64) {
        let mut s = lock(&self.snapshot);
        s.state = self.state;
        s.step = self.world.step_count();
        s.time = self.world.time();
        s.particles = self.world.particle_count();
        s.scene = self.scene.name.clone();
        s.params = self.world.params().clone();
        s.stats = self.world.stats().clone();
        s.steps_per_s = steps_per_s;
        s.lag_s = lag_s;
        s.options = self.options;
        s.restarts = self.restarts;
        s.batch = self.batch.as_ref().map(|b| BatchProgress {
            count: b.count,
            steps_left: b.left,
        });
    }

    fn set_state(&mut self, state: SessionState, reason: Option<String>) {
        if matches!(state, SessionState::Finished | SessionState::Failed) {
            // Nothing more will be stepped: finish the file now, so it can be replayed.
            self.stop_recording();
        }
        if self.state != state {
            self.state = state;
            lock(&self.snapshot).reason = reason.clone();
            let _ = self.events.send(Event::State(state, reason));
        }
    }

    /// One step of the batch in progress; at its last step, or when the world diverges, the
    /// batch ends, and its request is answered then or after [`BATCH_REPLY_AFTER`],
    /// whichever comes first. Frames are published as the session's `publish_every` says,
    /// so viewers watch the batch's progress.
    fn step_batch(&mut self) {
        // A request still waiting is answered at BATCH_REPLY_AFTER, in the middle of a long
        // step if need be (the step is undone and taken again).
        let deadline = self
            .batch
            .as_ref()
            .filter(|b| b.reply.is_some())
            .map(|b| b.started + BATCH_REPLY_AFTER);
        let Some(stats) = self.try_step(deadline) else {
            self.answer_batch_if_due();
            return;
        };
        self.metrics.observe_step(stats.stage_ms.total());
        self.record_if_due();
        if let Some(batch) = &mut self.batch {
            batch.left = batch.left.saturating_sub(1);
        }
        let diverged = !matches!(self.world.status(), WorldStatus::Running);
        if let WorldStatus::Diverged { reason, .. } = self.world.status().clone() {
            self.set_state(SessionState::Failed, Some(reason));
        }
        let done = diverged || self.batch.as_ref().is_some_and(|b| b.left == 0);
        if done
            || self
                .world
                .step_count()
                .is_multiple_of(u64::from(self.options.publish_every.max(1)))
        {
            self.publish_step();
        }
        self.update_snapshot(0.0, 0.0);
        if done {
            self.end_batch();
        } else {
            self.answer_batch_if_due();
        }
    }

    /// Answers the batch's request (202: it goes on) once [`BATCH_REPLY_AFTER`] has passed.
    fn answer_batch_if_due(&mut self) {
        if let Some(batch) = self
            .batch
            .as_mut()
            .filter(|b| b.started.elapsed() >= BATCH_REPLY_AFTER)
        {
            if let Some(reply) = batch.reply.take() {
                self.update_snapshot(0.0, 0.0);
                let _ = reply.send(Ok(lock(&self.snapshot).clone()));
            }
        }
    }

    /// Ends the batch in progress, if any, answering its request if it still waits.
    fn end_batch(&mut self) {
        if let Some(batch) = self.batch.take() {
            self.update_snapshot(0.0, 0.0);
            if let Some(reply) = batch.reply {
                let _ = reply.send(Ok(lock(&self.snapshot).clone()));
            }
        }
    }

    fn obey(&mut self, command: Command, clock: &mut Clock) {
        let (reply, outcome) = match command {
            Command::Positions(reply) => {
                let _ = reply.send(FrameCopy {
                    step: self.world.step_count(),
                    time: self.world.time(),
                    positions: self.world.positions().to_vec(),
                    params: self.world.params().clone(),
                });
                return;
            }
            Command::SetParams(params, reply) => {
                let outcome = self
                    .world
                    .set_params(params.clone())
                    .map_err(SessionError::from);
                if outcome.is_ok() {
                    if let Some(recorder) = &self.recorder {
                        if recorder.params(self.world.time(), &params).is_err() {
                            self.stop_recording();
                        }
                    }
                    let _ = self.events.send(Event::Params(params));
                }
                (reply, outcome)
            }
            Command::Pause(reply) => {
                let outcome = match self.state {
                    SessionState::Running => {
                        self.set_state(SessionState::Paused, None);
                        Ok(())
                    }
                    other => Err(transition("pause", other)),
                };
                (reply, outcome)
            }
            Command::Resume(reply) => {
                let outcome = match self.state {
                    SessionState::Paused => {
                        self.end_batch();
                        *clock = Clock::new(self.world.time());
                        self.set_state(SessionState::Running, None);
                        Ok(())
                    }
                    other => Err(transition("resume", other)),
                };
                (reply, outcome)
            }
            Command::Step(count, reply) => {
                let outcome = match (self.state, &self.batch) {
                    (SessionState::Paused, None) => {
                        // Exactly `count` steps, one per turn of the loop (commands are
                        // served between them); the reply waits for the last, or for
                        // BATCH_REPLY_AFTER.
                        self.batch = Some(Batch {
                            count,
                            left: count,
                            reply: Some(reply),
                            started: Instant::now(),
                        });
                        return;
                    }
                    (SessionState::Paused, Some(Batch { left, .. })) => Err(SessionError::refused(format!(
                        "a step batch is running ({left} steps left): wait for it, or resume, \
                         reset or delete the session to end it"
                    ))),
                    (other, _) => Err(transition("step", other)),
                };
                (reply, outcome)
            }
            Command::Reset(replacement, limits, reply) => {
                self.end_batch();
                let (scene, params) = replacement
                    .unwrap_or_else(|| (self.scene.clone(), self.world.params().clone()));
                let outcome = match self.gpu.build(self.backend, scene.clone(), params.clone(), &limits)
                {
                    Ok(world) => {
                        // What the manager raised the reservation to beforehand, exactly.
                        self.reserved.store(
                            scene.max_particle_count(params.particle_spacing),
                            Ordering::SeqCst,
                        );
                        self.limits = limits;
                        // Time starts again at 0: the recording ends here, finished.
                        self.stop_recording();
                        self.world = world;
                        self.scene = scene;
                        // Time starts again at 0: what the watch saw is of another run.
                        self.settle.clear();
                        *clock = Clock::new(0.0);
                        if matches!(self.state, SessionState::Finished | SessionState::Failed) {
                            self.set_state(SessionState::Running, None);
                        }
                        let _ = self.events.send(Event::Params(params));
                        self.publish_step();
                        Ok(())
                    }
                    Err(e) => {
                        // The world stays: so does its reservation (undoing the manager's raise).
                        self.reserved.store(
                            self.scene
                                .max_particle_count(self.world.params().particle_spacing),
                            Ordering::SeqCst,
                        );
                        Err(e)
                    }
                };
                (reply, outcome)
            }
            Command::SetOptions(options, reply) => {
                if options.pace != self.options.pace {
                    // Realtime pacing counts from now, not from when the session last ran
                    // realtime (which would make it race to catch up).
                    *clock = Clock::new(self.world.time());
                }
                self.options = options;
                if options
                    .max_steps
                    .is_some_and(|max| self.world.step_count() >= max)
                    && self.state == SessionState::Running
                {
                    self.set_state(SessionState::Finished, None);
                }
                (reply, Ok(()))
            }
            Command::StartRecording(recorder, reply) => {
                let outcome = if self.recorder.is_some() {
                    Err(SessionError::refused(
                        "the session records already: DELETE its recording first",
                    ))
                } else {
                    *lock(&self.recording) = Some(recorder.status_cell());
                    let params_ok = recorder.params(self.world.time(), self.world.params());
                    self.recorder = Some(*recorder);
                    if params_ok.is_ok() {
                        // The current state is the recording's first frame.
                        self.record_now();
                    } else {
                        self.stop_recording();
                    }
                    Ok(())
                };
                (reply, outcome)
            }
            Command::StopRecording(reply) => {
                let outcome = if self.recorder.is_some() {
                    self.stop_recording();
                    Ok(())
                } else {
                    Err(SessionError::refused("the session is not recording"))
                };
                (reply, outcome)
            }
            Command::Seek(_, reply) | Command::SetReplay { reply, .. } => (
                reply,
                Err(SessionError::refused(
                    "seek, speed and loop are for replays (POST /api/v1/replays); this session is live",
                )),
            ),
            Command::Shutdown => return,
        };
        self.update_snapshot(0.0, 0.0);
        let snapshot = lock(&self.snapshot).clone();
        let _ = reply.send(outcome.map(|()| snapshot));
    }
}

/// `action` (pause, resume, step) is not allowed in `state`: the refusal of a live runner and
/// of a replay runner alike.
pub(crate) fn transition(action: &str, state: SessionState) -> SessionError {
    SessionError::InvalidTransition(
        format!("cannot {action} a session that is {state:?}").to_lowercase(),
    )
}

/// Realtime pacing: when the next step is due on the wall clock.
struct Clock {
    started: Instant,
    simulated_at_start: f64,
}

impl Clock {
    fn new(simulated: f64) -> Self {
        Self {
            started: Instant::now(),
            simulated_at_start: simulated,
        }
    }

    /// How long to wait before simulated time `simulated` is due (zero when late).
    fn until_due(&self, simulated: f64) -> Duration {
        let due = simulated - self.simulated_at_start;
        Duration::from_secs_f64((due - self.started.elapsed().as_secs_f64()).max(0.0))
    }

    /// Seconds behind wall time.
    fn lag(&self, simulated: f64) -> f64 {
        (self.started.elapsed().as_secs_f64() - (simulated - self.simulated_at_start)).max(0.0)
    }
}

/// Steps per second over about the last second.
#[derive(Default)]
pub(crate) struct Rate {
    window_start: Option<Instant>,
    count: u32,
    last: f64,
}

impl Rate {
    pub(crate) fn tick(&mut self) {
        let now = Instant::now();
        let start = *self.window_start.get_or_insert(now);
        self.count += 1;
        let elapsed = now.duration_since(start).as_secs_f64();
        if elapsed >= 1.0 {
            self.last = f64::from(self.count) / elapsed;
            self.window_start = Some(now);
            self.count = 0;
        } else if self.last == 0.0 && elapsed > 0.0 {
            self.last = f64::from(self.count) / elapsed;
        }
    }

    pub(crate) fn per_second(&self) -> f64 {
        self.last
    }
}
