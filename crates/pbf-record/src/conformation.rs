//! The `/conformation` message: each particle's conformation tensor, for recordings of the
//! viscoelastic model (`rheology: "conformation"`, or a scene block of a viscoelastic material).
//!
//! A `foxglove.PointCloud` like `/particles` ([`super::pointcloud`]), with the same points in
//! the same order, and after `x`, `y`, `z` the float32 fields [`FIELDS`]: `stretch` (tr c - 3,
//! what the viewer colours by), then the tensor's six components. The positions are repeated so
//! that Foxglove's 3D panel can show the cloud by itself, coloured by `stretch` or any
//! component; a stride of 40 bytes against the particles' 16.
//!
//! The recorder writes it only while the world carries tensors, just before the step's
//! `/particles` message and at its log time, so a reader meets a frame's tensors before its
//! positions (a replay applies them to that frame).
//!
//! ```
//! use glam::Vec3A;
//! use pbf_record::conformation::{decode, encode};
//!
//! let mut bytes = Vec::new();
//! let tensors = [[1.5, 1.0, 1.0, 0.25, 0.0, 0.0]];
//! encode(&mut bytes, 2_000_000, &[Vec3A::new(1.0, 2.0, 3.0)], &tensors);
//! let cloud = decode(&bytes).unwrap();
//! assert_eq!(cloud.tensors, tensors);
//! assert_eq!(cloud.stretch, [0.5]);
//! ```

use glam::Vec3A;
use pbf_sim::conformation::{stretch, Conformation};

use super::error::RecordError;
use super::pointcloud;
use super::CONFORMATION_TOPIC;

/// The float32 fields after `x`, `y`, `z`, in order: the stretch tr(c) - 3, then c's
/// components xx, yy, zz, xy, xz, yz (dimensionless).
pub const FIELDS: [&str; 7] = ["stretch", "c_xx", "c_yy", "c_zz", "c_xy", "c_xz", "c_yz"];

/// A decoded `/conformation` message.
#[derive(Clone, Debug, PartialEq)]
pub struct ConformationCloud {
    /// The timestamp, ns.
    pub timestamp_ns: u64,
    /// Point positions, m (those of the step's `/particles`).
    pub positions: Vec<Vec3A>,
    /// Each point's tr(c) - 3, as recorded.
    pub stretch: Vec<f32>,
    /// Each point's tensor (xx, yy, zz, xy, xz, yz).
    pub tensors: Vec<Conformation>,
}

/// Writes one `/conformation` message into `out` (cleared first): the points `positions` with
/// their `tensors` (one per position) and each one's stretch.
///
/// # Panics
/// If `tensors` does not hold one tensor per position.
pub fn encode(out: &mut Vec<u8>, timestamp_ns: u64, positions: &[Vec3A], tensors: &[Conformation]) {
    assert_eq!(
        tensors.len(),
        positions.len(),
        "the conformation message needs one tensor per point"
    );
    // Column by column: the point cloud interleaves them into its points.
    let mut columns: Vec<Vec<f32>> = vec![Vec::with_capacity(tensors.len()); FIELDS.len()];
    for c in tensors {
        columns[0].push(stretch(c));
        for (column, value) in columns[1..].iter_mut().zip(c) {
            column.push(*value);
        }
    }
    let named: Vec<(&str, &[f32])> = FIELDS
        .iter()
        .zip(&columns)
        .map(|(name, values)| (*name, &values[..]))
        .collect();
    pointcloud::encode_columns(out, timestamp_ns, positions, &named);
}

/// Decodes a `/conformation` message. Any bytes give a cloud or [`RecordError::Malformed`]
/// (the point cloud's checks); a cloud that lacks one of [`FIELDS`] is malformed.
pub fn decode(bytes: &[u8]) -> Result<ConformationCloud, RecordError> {
    let cloud = pointcloud::decode_columns(bytes, &FIELDS, CONFORMATION_TOPIC)?;
    let mut columns = Vec::with_capacity(FIELDS.len());
    for (name, column) in FIELDS.iter().zip(cloud.columns) {
        columns.push(column.ok_or_else(|| RecordError::Malformed {
            topic: CONFORMATION_TOPIC,
            why: format!("the {name} field is missing"),
        })?);
    }
    let tensors = (0..cloud.positions.len())
        .map(|i| std::array::from_fn(|k| columns[1 + k][i]))
        .collect();
    Ok(ConformationCloud {
        timestamp_ns: cloud.timestamp_ns,
        positions: cloud.positions,
        stretch: std::mem::take(&mut columns[0]),
        tensors,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tensors_round_trip_and_the_particles_decoder_reads_the_positions() {
        let positions: Vec<Vec3A> = (0..50).map(|i| Vec3A::splat(i as f32 * 0.01)).collect();
        let tensors: Vec<Conformation> = (0..50)
            .map(|i| {
                let s = i as f32 * 0.1;
                [1.0 + s, 1.0, 1.0 - 0.5 * s, s, -s, 0.25 * s]
            })
            .collect();
        let mut bytes = Vec::new();
        encode(&mut bytes, 7, &positions, &tensors);
        let cloud = decode(&bytes).unwrap();
        assert_eq!(cloud.positions, positions);
        assert_eq!(cloud.tensors, tensors);
        for (s, c) in cloud.stretch.iter().zip(&tensors) {
            assert_eq!(*s, stretch(c));
        }
        // A reader that knows only point clouds sees the points.
        assert_eq!(pointcloud::decode(&bytes).unwrap().positions, positions);
    }

    #[test]
    fn a_particles_cloud_is_not_a_conformation_one() {
        let mut bytes = Vec::new();
        pointcloud::encode(&mut bytes, 0, &[Vec3A::ZERO], Some(&[1.0]));
        let error = decode(&bytes).unwrap_err().to_string();
        assert!(error.contains("stretch"), "{error}");
        assert!(decode(b"garbage").is_err());
    }
}
