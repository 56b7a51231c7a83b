//! An emitter while the world runs: when its next disc of particles is due, and how many it may
//! still create. Public so that another backend (the GPU's) emits exactly the CPU's discs and
//! holds its pipes exactly where the CPU does.

use glam::Vec3A;

use super::scene::Emitter;

/// How far an emitter has got: the part of its state a step changes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Progress {
    /// Simulated time the next disc is due, s.
    next_due: f32,
    /// Particles it may still create.
    remaining: usize,
}

/// The running state of one [`Emitter`].
#[derive(Clone, Debug)]
pub struct EmitterState {
    origin: Vec3A,
    direction: Vec3A,
    speed: f32,
    disc: Vec<Vec3A>,
    /// Seconds between two discs.
    interval: f32,
    /// Simulated time the next disc is due, s.
    next_due: f32,
    remaining: usize,
    /// Length of the pipe behind the opening, m (0: no pipe).
    tube_length: f32,
    /// Squared radius of the pipe's bore, m²: the nozzle's radius plus half a spacing.
    bore2: f32,
    /// Particle spacing, m.
    spacing: f32,
}

impl EmitterState {
    /// The state of `emitter` before it opens, for particles at `spacing` (m).
    pub fn new(emitter: &Emitter, spacing: f32) -> Self {
        let disc = emitter.disc_offsets(spacing);
        let rate = emitter.effective_rate(spacing).max(1e-6);
        Self {
            origin: Vec3A::from(emitter.position),
            direction: emitter.unit_direction(),
            speed: emitter.speed,
            interval: disc.len() as f32 / rate,
            disc,
            next_due: emitter.start_time,
            remaining: emitter.max_particles,
            tube_length: emitter.tube_length,
            bore2: (emitter.radius + 0.5 * spacing).powi(2),
            spacing,
        }
    }

    /// How far the emitter has got: what a step changes (saved and put back by a checkpoint).
    pub(crate) fn progress(&self) -> Progress {
        Progress {
            next_due: self.next_due,
            remaining: self.remaining,
        }
    }

    /// Puts the emitter back where [`EmitterState::progress`] saw it.
    pub(crate) fn restore(&mut self, progress: Progress) {
        self.next_due = progress.next_due;
        self.remaining = progress.remaining;
    }

    /// Particles it may still create.
    pub fn remaining(&self) -> usize {
        self.remaining
    }

    /// Where its pipe holds fluid in a sub-step of `dt` s, as [`EmitterState::holds`] tests
    /// it; `None` without a pipe.
    pub fn pipe(&self, dt: f32) -> Option<Pipe> {
        self.has_pipe().then(|| Pipe {
            opening: self.origin,
            direction: self.direction,
            reach: self.tube_length + self.speed * dt + self.spacing,
            bore2: self.bore2,
            velocity: self.velocity(),
        })
    }

    /// The velocity of the fluid leaving the nozzle, m/s.
    pub fn velocity(&self) -> Vec3A {
        self.direction * self.speed
    }

    /// True when this emitter has a pipe that holds its fluid.
    pub fn has_pipe(&self) -> bool {
        self.tube_length > 0.0
    }

    /// True when a particle at `x` is inside the pipe: upstream of the opening, within the
    /// pipe's length (plus the distance a disc due late in a sub-step of `dt` starts behind
    /// the entrance, and a spacing), and within the bore.
    pub fn holds(&self, x: Vec3A, dt: f32) -> bool {
        if !self.has_pipe() {
            return false;
        }
        self.pipe(dt).is_some_and(|pipe| pipe.holds(x))
    }

    /// Appends the discs due before `time + dt` to the particle arrays. Each disc starts where
    /// it would be at the start of the sub-step had it left the nozzle on time, so the stream's
    /// spacing does not depend on the sub-step length. A disc due later in the sub-step starts
    /// behind the opening (by at most `speed x dt`) and reaches it on time: when several discs
    /// are due in one sub-step (a fast, fine stream) they keep their spacing instead of all
    /// starting at the opening, where coincident particles would burst apart.
    #[allow(clippy::too_many_arguments)]
    pub fn emit(
        &mut self,
        time: f32,
        dt: f32,
        positions: &mut Vec<Vec3A>,
        velocities: &mut Vec<Vec3A>,
        ids: &mut Vec<u32>,
        next_id: &mut u32,
    ) {
        let velocity = self.direction * self.speed;
        while self.remaining > 0 && self.next_due < time + dt {
            // Negative for a disc due after `time`: it starts upstream of the opening.
            let travelled = (time - self.next_due) * self.speed;
            // Discs enter at the pipe's entrance (the opening when there is no pipe).
            let centre = self.origin + self.direction * (travelled - self.tube_length);
            for &offset in self.disc.iter().take(self.remaining) {
                positions.push(centre + offset);
                velocities.push(velocity);
                ids.push(*next_id);
                *next_id += 1;
            }
            self.remaining = self.remaining.saturating_sub(self.disc.len());
            self.next_due += self.interval;
        }
    }
}

/// The part of a pipe that holds fluid in one sub-step: particles upstream of the opening by
/// less than `reach`, within the bore, move at `velocity` whatever the forces on them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pipe {
    /// The centre of the opening, m.
    pub opening: Vec3A,
    /// The way the fluid leaves, a unit vector.
    pub direction: Vec3A,
    /// How far upstream of the opening fluid is held, m: the pipe's length, plus the distance
    /// a disc due late in the sub-step starts behind the entrance, plus a spacing.
    pub reach: f32,
    /// The squared radius of the bore, m²: the nozzle's radius plus half a spacing.
    pub bore2: f32,
    /// The velocity held fluid moves at, m/s.
    pub velocity: Vec3A,
}

impl Pipe {
    /// True when a particle at `x` (m) is held.
    pub fn holds(&self, x: Vec3A) -> bool {
        let offset = x - self.opening;
        let along = offset.dot(self.direction);
        along < 0.0
            && along >= -self.reach
            && (offset - self.direction * along).length_squared() <= self.bore2
    }
}
