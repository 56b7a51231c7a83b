//! A session's latest encoded frames, one `watch` cell per stream variant: the position
//! encoding (f32, q16) times the channel (none, speed, stretch), and the `foxglove.PointCloud`
//! the Foxglove endpoint sends (the recordings' encoding). A frame is encoded once per variant
//! somebody watches, and only when somebody does; a slow viewer skips frames.

use axum::body::Bytes;
use tokio::sync::watch;

use super::frame_buffers::FrameBuffers;
use pbf_proto::{Channel, Encoding};
use pbf_sim::conformation::stretch;
use pbf_sim::Simulation;

/// How many variants there are: 2 encodings x (no channel, speed, stretch), then the cloud.
pub(crate) const VARIANTS: usize = 7;

/// The cloud's place in [`Fresh`].
const CLOUD: usize = 6;

/// A frame as a `foxglove.PointCloud` (x, y, z, and speed when known), with its simulated
/// time: the Foxglove endpoint's `/sessions/{id}/particles` message.
#[derive(Clone, Debug, Default)]
pub struct CloudFrame {
    /// Simulated time, ns (the message's timestamp).
    pub time_ns: u64,
    /// The protobuf message; empty before the first frame.
    pub bytes: Bytes,
}

/// Which variants have the frame shown (cleared for a new frame).
pub(crate) type Fresh = [bool; VARIANTS];

/// The channels' values of the frame being published, computed once per frame.
#[derive(Default)]
pub(crate) struct ChannelScratch {
    speeds: Vec<f32>,
    stretch: Vec<f32>,
}

/// The latest frame of each stream variant, and as a point cloud.
pub struct Frames {
    cells: [watch::Sender<Bytes>; 6],
    cloud: watch::Sender<CloudFrame>,
    /// The buffers frames are encoded into, back from the frames nobody holds any more.
    buffers: FrameBuffers,
}

/// Every channel choice, in cell order.
const CHANNELS: [Option<Channel>; 3] = [None, Some(Channel::Speed), Some(Channel::Stretch)];

impl Frames {
    pub(crate) fn new() -> Self {
        Self {
            cells: std::array::from_fn(|_| watch::channel(Bytes::new()).0),
            cloud: watch::channel(CloudFrame::default()).0,
            buffers: FrameBuffers::default(),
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

    /// A receiver of the latest frames as point clouds.
    pub fn subscribe_cloud(&self) -> watch::Receiver<CloudFrame> {
        self.cloud.subscribe()
    }

    /// Whether the cloud is watched and lacks the frame.
    fn cloud_wanted(&self, fresh: &Fresh) -> bool {
        !fresh[CLOUD] && self.cloud.receiver_count() > 0
    }

    /// Whether some variant with this channel is watched and lacks the frame (the cloud
    /// counts for the speed, which it carries).
    fn wanted(&self, channel: Option<Channel>, fresh: &Fresh) -> bool {
        let stream = Encoding::ALL.into_iter().any(|encoding| {
            let index = Self::index(encoding, channel);
            !fresh[index] && self.cells[index].receiver_count() > 0
        });
        stream || (channel == Some(Channel::Speed) && self.cloud_wanted(fresh))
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
                let len = pbf_proto::frame_len(positions.len(), encoding, values.is_some());
                let mut bytes = self.buffers.take(len);
                pbf_proto::encode_into(&mut bytes, step, time, positions, values, encoding);
                cell.send_replace(self.buffers.share(bytes));
                fresh[index] = true;
            }
        }
        if self.cloud_wanted(fresh) {
            let time_ns = pbf_record::writer::time_ns(time);
            // x, y, z and speed as f32, and the message's few fields.
            let mut bytes = self.buffers.take(positions.len() * 16 + 256);
            pbf_record::pointcloud::encode(&mut bytes, time_ns, positions, speeds);
            self.cloud.send_replace(CloudFrame {
                time_ns,
                bytes: self.buffers.share(bytes),
            });
            fresh[CLOUD] = true;
        }
    }

    /// Encodes the world once per variant somebody watches that has not had it yet (`fresh`,
    /// all false for a new step), and publishes it. Speeds and stretches are computed once,
    /// and only when a variant of theirs is watched. A world without conformation tensors (a
    /// Newtonian fluid) has a stretch of 0 everywhere.
    pub(crate) fn publish(
        &self,
        world: &dyn Simulation,
        scratch: &mut ChannelScratch,
        fresh: &mut Fresh,
    ) {
        // The speed's `wanted` counts the cloud, which carries speeds.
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
