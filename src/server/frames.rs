//! A session's latest encoded frames, one `watch` cell per stream variant: the position
//! encoding (f32, q16) times the channel (none, speed, stretch). A frame is encoded once per
//! variant somebody watches, and only when somebody does; a slow viewer skips frames.

use axum::body::Bytes;
use tokio::sync::watch;

use pbf_proto::{Channel, Encoding};
use pbf_sim::conformation::stretch;
use pbf_sim::World;

/// How many stream variants there are: 2 encodings x (no channel, speed, stretch).
pub(crate) const VARIANTS: usize = 6;

/// Which variants have the frame shown (cleared for a new frame).
pub(crate) type Fresh = [bool; VARIANTS];

/// The channels' values of the frame being published, computed once per frame.
#[derive(Default)]
pub(crate) struct ChannelScratch {
    speeds: Vec<f32>,
    stretch: Vec<f32>,
}

/// The latest frame of each stream variant.
pub struct Frames {
    cells: [watch::Sender<Bytes>; VARIANTS],
}

/// Every channel choice, in cell order.
const CHANNELS: [Option<Channel>; 3] = [None, Some(Channel::Speed), Some(Channel::Stretch)];

impl Frames {
    pub(crate) fn new() -> Self {
        Self {
            cells: std::array::from_fn(|_| watch::channel(Bytes::new()).0),
        }
    }

    fn index(encoding: Encoding, channel: Option<Channel>) -> usize {
        let e = match encoding {
            Encoding::F32 => 0,
            Encoding::Q16 => 3,
        };
        e + match channel {
            None => 0,
            Some(Channel::Speed) => 1,
            Some(Channel::Stretch) => 2,
        }
    }

    /// A receiver of the latest frames of that variant.
    pub fn subscribe(
        &self,
        encoding: Encoding,
        channel: Option<Channel>,
    ) -> watch::Receiver<Bytes> {
        self.cells[Self::index(encoding, channel)].subscribe()
    }

    /// Whether some variant with this channel is watched and lacks the frame.
    fn wanted(&self, channel: Option<Channel>, fresh: &Fresh) -> bool {
        Encoding::ALL.into_iter().any(|encoding| {
            let index = Self::index(encoding, channel);
            !fresh[index] && self.cells[index].receiver_count() > 0
        })
    }

    /// Encodes a frame for every variant somebody watches that has not had it yet (`fresh`,
    /// cleared for a new frame), and publishes it. A replay calls it again while it waits, so
    /// a viewer who joins a paused replay gets the frame shown. A channel without values (a
    /// recording without speeds, or without tensors) gets frames without it.
    pub(crate) fn publish_cloud(
        &self,
        fresh: &mut Fresh,
        step: u64,
        time: f64,
        positions: &[glam::Vec3A],
        speeds: Option<&[f32]>,
        stretch: Option<&[f32]>,
    ) {
        for encoding in Encoding::ALL {
            for channel in CHANNELS {
                let index = Self::index(encoding, channel);
                let cell = &self.cells[index];
                if fresh[index] || cell.receiver_count() == 0 {
                    continue;
                }
                let values = match channel {
                    None => None,
                    Some(Channel::Speed) => speeds.map(|v| (Channel::Speed, v)),
                    Some(Channel::Stretch) => stretch.map(|v| (Channel::Stretch, v)),
                };
                let bytes = pbf_proto::frame::encode(step, time, positions, values, encoding);
                cell.send_replace(Bytes::from(bytes));
                fresh[index] = true;
            }
        }
    }

    /// Encodes the world once per variant somebody watches that has not had it yet (`fresh`,
    /// all false for a new step), and publishes it. Speeds and stretches are computed once,
    /// and only when a variant of theirs is watched. A world without conformation tensors (a
    /// Newtonian fluid) has a stretch of 0 everywhere.
    pub(crate) fn publish(&self, world: &World, scratch: &mut ChannelScratch, fresh: &mut Fresh) {
        if !CHANNELS.into_iter().any(|c| self.wanted(c, fresh)) {
            return;
        }
        let speed_wanted = self.wanted(Some(Channel::Speed), fresh);
        if speed_wanted {
            scratch.speeds.clear();
            scratch
                .speeds
                .extend(world.velocities().iter().map(|v| v.length()));
        }
        let stretch_wanted = self.wanted(Some(Channel::Stretch), fresh);
        if stretch_wanted {
            scratch.stretch.clear();
            scratch
                .stretch
                .extend(world.conformations().iter().map(stretch));
            // One value per particle whatever the world holds: none is an unstretched 0.
            scratch.stretch.resize(world.positions().len(), 0.0);
        }
        self.publish_cloud(
            fresh,
            world.step_count(),
            world.time(),
            world.positions(),
            speed_wanted.then_some(&scratch.speeds[..]),
            stretch_wanted.then_some(&scratch.stretch[..]),
        );
    }
}
