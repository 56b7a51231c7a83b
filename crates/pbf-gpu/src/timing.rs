//! Stage times from the GPU's own clock: a timestamp at the start of each stage's first pass
//! and the end of its last, per sub-step, read back with the frame. Where the adapter has no
//! timestamp queries the stage times stay 0 and the step's wall time is all there is.

use pbf_sim::StageTimes;

/// The stages timed, in [`StageTimes`]' order. The velocity update and the post passes are
/// one stage with two timed spans (before and after the viscosity solve).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Stage {
    Prediction = 0,
    NeighbourSearch = 1,
    ConstraintSolve = 2,
    Viscosity = 3,
    VelocityAndPost = 4,
    /// The post passes after the solve, counted as [`Stage::VelocityAndPost`].
    Post = 5,
}

const STAGES: u32 = 6;
/// Sub-steps a step may have (`SimParams::substeps` is at most 64).
const MAX_SUBSTEPS: u32 = 64;
const QUERIES: u32 = 2 * STAGES * MAX_SUBSTEPS;

/// A world's timestamp queries and their readback.
pub(crate) struct Timing {
    queries: wgpu::QuerySet,
    resolved: wgpu::Buffer,
    readback: wgpu::Buffer,
    /// Nanoseconds per timestamp tick.
    period_ns: f64,
}

impl Timing {
    /// The queries, where `device` has timestamp queries.
    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> Option<Self> {
        if !device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            return None;
        }
        let bytes = u64::from(QUERIES) * 8;
        let buffer = |label, usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: bytes,
                usage,
                mapped_at_creation: false,
            })
        };
        Some(Self {
            queries: device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("stage times"),
                ty: wgpu::QueryType::Timestamp,
                count: QUERIES,
            }),
            resolved: buffer(
                "stage times",
                wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            ),
            readback: buffer(
                "stage times readback",
                wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            ),
            period_ns: f64::from(queue.get_timestamp_period()),
        })
    }

    /// The timestamps of one pass of `stage` in sub-step `substep`: the start when it is the
    /// stage's first pass, the end when it is its last.
    pub fn writes(
        &self,
        substep: u32,
        stage: Stage,
        first: bool,
        last: bool,
    ) -> Option<wgpu::ComputePassTimestampWrites<'_>> {
        if !first && !last {
            return None;
        }
        let base = 2 * (substep * STAGES + stage as u32);
        Some(wgpu::ComputePassTimestampWrites {
            query_set: &self.queries,
            beginning_of_pass_write_index: first.then_some(base),
            end_of_pass_write_index: last.then_some(base + 1),
        })
    }

    /// Resolves the step's queries into the readback buffer.
    pub fn record_resolve(&self, encoder: &mut wgpu::CommandEncoder, substeps: u32) {
        let count = 2 * STAGES * substeps.min(MAX_SUBSTEPS);
        encoder.resolve_query_set(&self.queries, 0..count, &self.resolved, 0);
        encoder.copy_buffer_to_buffer(&self.resolved, 0, &self.readback, 0, u64::from(count) * 8);
    }

    /// Asks for the readback buffer to be mapped (the caller polls the device).
    pub fn map(&self) {
        self.readback
            .slice(..)
            .map_async(wgpu::MapMode::Read, |_| {});
    }

    /// Lets the mapped readback go unread (a step that is stepped again).
    pub fn discard(&self) {
        self.readback.unmap();
    }

    /// The stage times of the step just read back, ms, summed over the sub-steps `substeps`
    /// (those it recorded: none before an emitter's first particles); the viscosity's only
    /// where the step solved it (its queries are not written otherwise).
    pub fn read(&self, substeps: std::ops::Range<u32>, viscous: bool) -> StageTimes {
        let mut times = [0.0f64; STAGES as usize];
        if let Ok(view) = self.readback.slice(..).get_mapped_range() {
            let ticks: &[u64] = bytemuck::cast_slice(&view);
            for substep in substeps.start..substeps.end.min(MAX_SUBSTEPS) {
                for (stage, time) in times.iter_mut().enumerate() {
                    if stage == Stage::Viscosity as usize && !viscous {
                        continue;
                    }
                    let base = 2 * (substep * STAGES + stage as u32) as usize;
                    let elapsed = ticks[base + 1].saturating_sub(ticks[base]);
                    *time += elapsed as f64 * self.period_ns * 1e-6;
                }
            }
        }
        self.readback.unmap();
        StageTimes {
            prediction: times[Stage::Prediction as usize],
            neighbour_search: times[Stage::NeighbourSearch as usize],
            constraint_solve: times[Stage::ConstraintSolve as usize],
            viscosity: times[Stage::Viscosity as usize],
            velocity_and_post: times[Stage::VelocityAndPost as usize] + times[Stage::Post as usize],
        }
    }
}
