//! A replay: a recording played back as a session, on its own OS thread.
//!
//! The replay runner owns an open [`Recording`] and a cursor of its messages. It publishes
//! each `/particles` frame through the same `Frames` cells as a live runner when its
//! simulated time is due on the wall clock (scaled by the speed), with the stretch of the
//! frame's `/conformation` message when the recording has one, applies `/stats` and
//! `/params` as they come (statistics and `params` messages for the viewers), and obeys the
//! same commands: pause, resume, step (frames), reset (back to the first frame), seek, speed
//! and loop. Viewers cannot tell it from a live session but by `kind`.

use std::path::Path;
use std::sync::atomic::AtomicUsize;
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use glam::Vec3A;
use tokio::sync::{broadcast, watch};

use super::backend::Backend;
use super::frames::{Frames, Fresh};
use super::session::{
    lock, transition, Command, Event, FrameCopy, Pace, Rate, Reply, RunOptions, SeekTo, Session,
    SessionKind, SessionState, Snapshot,
};
use super::session_error::SessionError;
use super::session_views::ReplayView;
use pbf_record::reader::{Messages, RawMessage, Topic};
use pbf_record::{Entry, Recording};
use pbf_sim::{SimParams, StepStats};

/// How a replay starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReplayOptions {
    /// Playback speed, x simulated time, [0.1, 10].
    pub speed: f64,
    /// Start again at the end.
    pub looping: bool,
    /// Start paused on the first frame.
    pub paused: bool,
}

/// Opens `path` and starts its replay session `id` (call off the async workers: opening an
/// unfinished file reads all of it).
pub fn start(
    id: String,
    name: &str,
    path: &Path,
    options: ReplayOptions,
) -> Result<Arc<Session>, SessionError> {
    let recording = Recording::open(path)?;
    if recording.frames == 0 {
        return Err(pbf_record::RecordError::NotARecording {
            path: name.to_string(),
            why: "it holds no frame".into(),
        }
        .into());
    }
    let meta = recording.meta.clone();
    let view = Arc::new(Mutex::new(ReplayView {
        recording: name.to_string(),
        speed: options.speed,
        looping: options.looping,
        start_time: recording.first_time_ns as f64 * 1e-9,
        end_time: recording.last_time_ns as f64 * 1e-9,
        duration_s: recording.duration_s(),
        first_step: recording.first_step,
        last_step: recording.last_step,
        frames: recording.frames,
        every: meta.every,
        indexed: recording.finished(),
    }));
    let snapshot = Arc::new(Mutex::new(Snapshot {
        id: id.clone(),
        state: SessionState::Paused,
        reason: None,
        step: recording.first_step,
        time: recording.first_time_ns as f64 * 1e-9,
        particles: 0,
        scene: meta.scene.name.clone(),
        params: meta.params.clone(),
        options: RunOptions {
            pace: Pace::Realtime,
            publish_every: meta.every.max(1),
            max_steps: None,
            loop_when_settled: false,
        },
        stats: StepStats::default(),
        steps_per_s: 0.0,
        lag_s: 0.0,
        viewers: 0,
        kind: SessionKind::Replay,
        backend: Backend::Cpu,
        recording: None,
        replay: None,
        batch: None,
        restarts: 0,
    }));
    let (commands, inbox) = mpsc::channel();
    let frames = Arc::new(Frames::new());
    let (events, _) = broadcast::channel(64);
    let mut runner = ReplayRunner {
        recording,
        cursor: None,
        pending: None,
        deferred: Vec::new(),
        state: SessionState::Paused,
        speed: options.speed,
        looping: options.looping,
        snapshot: snapshot.clone(),
        view: view.clone(),
        frames: frames.clone(),
        events: events.clone(),
        params: meta.params.clone(),
        shown_time_ns: 0,
        base: (Instant::now(), 0),
        rate: Rate::default(),
        shown: None,
        stretch: None,
        fresh: Fresh::default(),
    };
    // The first frame is there before anybody asks.
    runner.seek_ns(runner.recording.first_time_ns)?;
    if !options.paused {
        runner.state = SessionState::Running;
        lock(&runner.snapshot).state = SessionState::Running;
    }
    let thread = std::thread::Builder::new()
        .name(format!("replay-{id}"))
        .spawn(move || runner.run(inbox))
        .map_err(|source| SessionError::Unavailable {
            thread: "replay",
            source,
        })?;
    Ok(Arc::new(Session {
        id,
        commands,
        // A replay's steps are short (a frame read): nothing to interrupt.
        interrupts: Default::default(),
        snapshot,
        frames,
        events,
        scene: Arc::new(Mutex::new(meta.scene)),
        viewers: Arc::new(AtomicUsize::new(0)),
        deleted: watch::channel(false).0,
        kind: SessionKind::Replay,
        recording: Arc::new(Mutex::new(None)),
        replay: Some(view),
        thread: Mutex::new(Some(thread)),
        reserved: Arc::new(AtomicUsize::new(0)),
    }))
}

struct ReplayRunner {
    recording: Recording,
    cursor: Option<Messages>,
    /// The next frame to show.
    pending: Option<RawMessage>,
    /// Messages logged after the frame shown, applied with the next one.
    deferred: Vec<RawMessage>,
    state: SessionState,
    speed: f64,
    looping: bool,
    snapshot: Arc<Mutex<Snapshot>>,
    view: Arc<Mutex<ReplayView>>,
    frames: Arc<Frames>,
    events: broadcast::Sender<Event>,
    params: SimParams,
    shown_time_ns: u64,
    /// Wall instant and log time (ns) that line up: frame t is due at base.0 + (t - base.1) / speed.
    base: (Instant, u64),
    rate: Rate,
    /// The frame shown.
    shown: Option<Shown>,
    /// The stretch of the `/conformation` message read last, with its step: it precedes its
    /// frame, which takes it.
    stretch: Option<(u64, Vec<f32>)>,
    /// Which stream variants have the frame shown.
    fresh: Fresh,
}

/// The frame a replay shows.
struct Shown {
    step: u64,
    /// Simulated time, s.
    time: f64,
    /// Positions, m.
    positions: Vec<Vec3A>,
    /// Speeds, m/s, when recorded.
    speeds: Option<Vec<f32>>,
    /// tr(c) - 3 per particle, when the recording has the frame's tensors.
    stretch: Option<Vec<f32>>,
}

/// How often a waiting replay looks for viewers who joined and lack the frame shown.
const REFRESH: Duration = Duration::from_millis(50);

impl ReplayRunner {
    fn run(mut self, inbox: mpsc::Receiver<Command>) {
        self.rebase();
        loop {
            let running = self.state == SessionState::Running;
            let wait = match (&self.pending, running) {
                (Some(frame), true) => self.until_due(frame.log_time).min(REFRESH),
                (None, true) => Duration::ZERO,
                (_, false) => REFRESH,
            };
            match inbox.recv_timeout(wait) {
                Ok(Command::Shutdown) | Err(mpsc::RecvTimeoutError::Disconnected) => return,
                Ok(command) => self.obey(command),
                Err(mpsc::RecvTimeoutError::Timeout) if running => match &self.pending {
                    None => self.at_end(),
                    Some(frame) if self.until_due(frame.log_time).is_zero() => {
                        if let Err(e) = self.advance() {
                            self.set_state(SessionState::Failed, Some(e.to_string()));
                        }
                    }
                    Some(_) => {}
                },
                Err(mpsc::RecvTimeoutError::Timeout) => {}
            }
            self.refresh();
        }
    }

    /// Publishes the frame shown to the variants that lack it (viewers who just joined).
    fn refresh(&mut self) {
        if let Some(shown) = &self.shown {
            self.frames.publish_cloud(
                &mut self.fresh,
                shown.step,
                shown.time,
                &shown.positions,
                shown.speeds.as_deref(),
                shown.stretch.as_deref(),
            );
        }
    }

    fn until_due(&self, log_time: u64) -> Duration {
        let simulated = log_time.saturating_sub(self.base.1) as f64 * 1e-9;
        let due = self.base.0 + Duration::from_secs_f64(simulated / self.speed);
        due.saturating_duration_since(Instant::now())
    }

    fn rebase(&mut self) {
        self.base = (Instant::now(), self.shown_time_ns);
    }

    fn at_end(&mut self) {
        if self.looping {
            let first = self.recording.first_time_ns;
            if let Err(e) = self.seek_ns(first) {
                self.set_state(SessionState::Failed, Some(e.to_string()));
            }
            self.rebase();
        } else {
            self.set_state(SessionState::Finished, None);
        }
    }

    fn set_state(&mut self, state: SessionState, reason: Option<String>) {
        if self.state != state {
            self.state = state;
            let mut s = lock(&self.snapshot);
            s.state = state;
            s.reason = reason.clone();
            drop(s);
            let _ = self.events.send(Event::State(state, reason));
        }
    }

    fn next_message(&mut self) -> Result<Option<RawMessage>, SessionError> {
        let Some(cursor) = self.cursor.as_mut() else {
            return Ok(None);
        };
        match cursor.next() {
            None => Ok(None),
            Some(Ok(m)) => Ok(Some(m)),
            Some(Err(e)) => Err(e.into()),
        }
    }

    /// Reads up to the next frame: messages of the frame shown apply now, later ones with
    /// the next frame.
    fn read_ahead(&mut self) -> Result<(), SessionError> {
        self.pending = None;
        while let Some(message) = self.next_message()? {
            match message.topic {
                Topic::Particles => {
                    self.pending = Some(message);
                    break;
                }
                Topic::Other => {}
                _ if message.log_time <= self.shown_time_ns => self.apply(&message),
                _ => self.deferred.push(message),
            }
        }
        Ok(())
    }

    fn apply(&mut self, message: &RawMessage) {
        match message.decode() {
            Ok(Entry::Stats(value)) => {
                if let Ok(stats) = serde_json::from_value::<StepStats>(value) {
                    lock(&self.snapshot).stats = stats;
                }
            }
            Ok(Entry::Params(params)) if *params != self.params => {
                self.params = (*params).clone();
                lock(&self.snapshot).params = self.params.clone();
                let _ = self.events.send(Event::Params(*params));
            }
            Ok(Entry::Conformation { step, cloud }) => self.stretch = Some((step, cloud.stretch)),
            _ => {}
        }
    }

    /// Shows the pending frame and reads ahead to the next.
    fn advance(&mut self) -> Result<(), SessionError> {
        let Some(frame) = self.pending.take() else {
            return Ok(());
        };
        for message in std::mem::take(&mut self.deferred) {
            self.apply(&message);
        }
        self.show(&frame)?;
        self.read_ahead()
    }

    fn show(&mut self, frame: &RawMessage) -> Result<(), SessionError> {
        let Entry::Frame {
            step,
            time_ns,
            cloud,
        } = frame.decode().map_err(SessionError::from)?
        else {
            return Ok(());
        };
        let time = time_ns as f64 * 1e-9;
        let particles = cloud.positions.len();
        // The tensors read just before, when they are this frame's.
        let stretch = self
            .stretch
            .take()
            .filter(|(of, values)| *of == step && values.len() == particles)
            .map(|(_, values)| values);
        self.shown = Some(Shown {
            step,
            time,
            positions: cloud.positions,
            speeds: cloud.speeds,
            stretch,
        });
        self.fresh = Fresh::default();
        self.refresh();
        self.shown_time_ns = time_ns;
        self.rate.tick();
        let mut s = lock(&self.snapshot);
        s.step = step;
        s.time = time;
        s.particles = particles;
        s.steps_per_s = self.rate.per_second() * f64::from(s.options.publish_every);
        Ok(())
    }

    /// Lands on the first frame at or after `time_ns` and shows it.
    fn seek_ns(&mut self, time_ns: u64) -> Result<(), SessionError> {
        self.cursor = Some(
            self.recording
                .messages_from(time_ns)
                .map_err(SessionError::from)?,
        );
        self.deferred.clear();
        self.stretch = None;
        // The parameters in force there: the last change logged before, or the initial ones.
        let in_force = self
            .recording
            .params_at(time_ns)
            .map_err(SessionError::from)?
            .unwrap_or_else(|| self.recording.meta.params.clone());
        if in_force != self.params {
            self.params = in_force.clone();
            lock(&self.snapshot).params = in_force.clone();
            let _ = self.events.send(Event::Params(in_force));
        }
        self.pending = None;
        while let Some(message) = self.next_message()? {
            if message.topic == Topic::Particles {
                self.pending = Some(message);
                break;
            }
            self.apply(&message);
        }
        if self.pending.is_none() {
            return Err(out_of_recording(
                "time",
                time_ns as f64 * 1e-9,
                &self.recording,
            ));
        }
        self.advance()?;
        self.rebase();
        Ok(())
    }

    fn obey(&mut self, command: Command) {
        let (reply, outcome): (Reply, Result<(), SessionError>) = match command {
            Command::Positions(reply) => {
                let (step, time, positions) = match &self.shown {
                    Some(shown) => (shown.step, shown.time, shown.positions.clone()),
                    None => (0, 0.0, Vec::new()),
                };
                let _ = reply.send(FrameCopy {
                    step,
                    time,
                    positions,
                    params: self.params.clone(),
                });
                return;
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
                    SessionState::Paused => Ok(()),
                    // Like a player: play at the end starts again from the first frame.
                    SessionState::Finished => self.seek_ns(self.recording.first_time_ns),
                    other => Err(transition("resume", other)),
                };
                if outcome.is_ok() {
                    self.rebase();
                    self.set_state(SessionState::Running, None);
                }
                (reply, outcome)
            }
            Command::Step(count, reply) => {
                let outcome = match self.state {
                    SessionState::Paused => {
                        let mut outcome = Ok(());
                        for _ in 0..count {
                            if self.pending.is_none() {
                                break;
                            }
                            outcome = self.advance();
                            if outcome.is_err() {
                                break;
                            }
                        }
                        outcome
                    }
                    other => Err(transition("step", other)),
                };
                (reply, outcome)
            }
            Command::Reset(replacement, _, reply) => {
                let outcome = if replacement.is_some() {
                    Err(SessionError::refused(
                        "a replay plays its recorded scene and parameters; reset takes no body",
                    ))
                } else {
                    let first = self.recording.first_time_ns;
                    let outcome = self.seek_ns(first);
                    if outcome.is_ok() && self.state == SessionState::Finished {
                        self.set_state(SessionState::Paused, None);
                    }
                    outcome
                };
                (reply, outcome)
            }
            Command::Seek(target, reply) => {
                let outcome = self.seek(target);
                if outcome.is_ok() && self.state == SessionState::Finished {
                    self.set_state(SessionState::Paused, None);
                }
                (reply, outcome)
            }
            Command::SetReplay {
                speed,
                looping,
                reply,
            } => {
                if let Some(speed) = speed {
                    self.speed = speed;
                    self.rebase();
                }
                if let Some(looping) = looping {
                    self.looping = looping;
                }
                let mut view = lock(&self.view);
                view.speed = self.speed;
                view.looping = self.looping;
                (reply, Ok(()))
            }
            Command::SetParams(_, reply) => (
                reply,
                Err(SessionError::refused(
                    "a replay plays its recorded parameters; they cannot change",
                )),
            ),
            Command::StartRecording(_, reply) => (
                reply,
                Err(SessionError::refused(
                    "a replay cannot be recorded: its file is the recording",
                )),
            ),
            Command::StopRecording(reply) => (
                reply,
                Err(SessionError::refused("a replay is not recording")),
            ),
            Command::SetOptions(_, reply) => (
                reply,
                Err(SessionError::refused(
                    "a replay keeps its recorded pace: PATCH /api/v1/replays/{id} sets its speed",
                )),
            ),
            Command::Shutdown => return,
        };
        let snapshot = lock(&self.snapshot).clone();
        let _ = reply.send(outcome.map(|()| snapshot));
    }

    fn seek(&mut self, target: SeekTo) -> Result<(), SessionError> {
        let r = &self.recording;
        let time_ns = match target {
            SeekTo::Step(step) => {
                if step < r.first_step || step > r.last_step {
                    return Err(out_of_recording("step", step as f64, r));
                }
                match r.time_of_step(step).map_err(SessionError::from)? {
                    Some(t) => t,
                    None => return Err(out_of_recording("step", step as f64, r)),
                }
            }
            SeekTo::Time(time) => {
                let (start, end) = (r.first_time_ns as f64 * 1e-9, r.last_time_ns as f64 * 1e-9);
                // A tolerance of a nanosecond: times are stored in whole nanoseconds.
                if time < start - 1e-9 || time > end + 1e-9 {
                    return Err(out_of_recording("time", time, r));
                }
                pbf_record::writer::time_ns(time).clamp(r.first_time_ns, r.last_time_ns)
            }
        };
        self.seek_ns(time_ns)
    }
}

/// A seek to `value` of `field` (`step` or `time`, s) that the recording `r` does not reach.
fn out_of_recording(field: &'static str, value: f64, r: &Recording) -> SessionError {
    let allowed = match field {
        "step" => format!("[{}, {}]", r.first_step, r.last_step),
        _ => format!(
            "[{}, {}] s",
            r.first_time_ns as f64 * 1e-9,
            r.last_time_ns as f64 * 1e-9
        ),
    };
    SessionError::OutOfRecording {
        field,
        value,
        allowed,
    }
}
