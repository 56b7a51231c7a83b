//! [`Frame`]: the particles after a step as the host holds them, each array read back from
//! the GPU on its first use.
//!
//! Why an array at a time: what asks for the particles rarely wants all of them. The
//! viewer's stream in its default colour wants positions alone (16 bytes a particle as the
//! GPU keeps them); speeds add the velocities; a recording adds the ids and, where the
//! conformation model runs, the tensors. Reading every array for each shown frame was 56
//! bytes a particle (88 with tensors): at 4M particles, 224 MB over PCIe a frame where the
//! stream needs 64 MB.
//!
//! Each array is read into the memory of the last one of its kind ([`Frame::keep_in`] hands
//! it to [`Arrays`] at the next step, which the next read writes again): a new array each
//! frame is memory the system maps afresh page by page, as the server's frame buffers found
//! for the encoded frames (ARCHITECTURE.md, "Frame buffers").

use std::cell::OnceCell;

use glam::Vec3A;
use pbf_sim::conformation::Conformation;

/// The particles after a step, in the GPU's order, each array empty until read (or set from
/// a CPU world's arrays at upload).
#[derive(Default)]
pub(crate) struct Frame {
    pub position: OnceCell<Vec<Vec3A>>,
    pub velocity: OnceCell<Vec<Vec3A>>,
    pub id: OnceCell<Vec<u32>>,
    /// One per particle, or empty before the first step.
    pub density: OnceCell<Vec<f32>>,
    /// One per particle, or empty where no particle follows the conformation model, as on
    /// the CPU.
    pub conformation: OnceCell<Vec<Conformation>>,
}

/// The particle arrays on the host: a CPU world's to upload, or the latest array of each
/// kind read back, kept for a readback that fails (the next step then reports the GPU's
/// failure).
#[derive(Default)]
pub(crate) struct Arrays {
    pub position: Vec<Vec3A>,
    pub velocity: Vec<Vec3A>,
    pub id: Vec<u32>,
    pub density: Vec<f32>,
    pub conformation: Vec<Conformation>,
}

impl Frame {
    /// A frame whose arrays are all on the host already.
    pub fn of(arrays: Arrays) -> Self {
        Self {
            position: OnceCell::from(arrays.position),
            velocity: OnceCell::from(arrays.velocity),
            id: OnceCell::from(arrays.id),
            density: OnceCell::from(arrays.density),
            conformation: OnceCell::from(arrays.conformation),
        }
    }

    /// Whether no array has been read or set yet.
    pub fn is_unread(&self) -> bool {
        self.position.get().is_none()
            && self.velocity.get().is_none()
            && self.id.get().is_none()
            && self.density.get().is_none()
            && self.conformation.get().is_none()
    }

    /// Moves the arrays that were read into `last`, over the ones it held.
    pub fn keep_in(self, last: &mut Arrays) {
        fn keep<T>(cell: OnceCell<Vec<T>>, into: &mut Vec<T>) {
            if let Some(values) = cell.into_inner() {
                *into = values;
            }
        }
        keep(self.position, &mut last.position);
        keep(self.velocity, &mut last.velocity);
        keep(self.id, &mut last.id);
        keep(self.density, &mut last.density);
        keep(self.conformation, &mut last.conformation);
    }
}

/// `last` fitted to `count` values: cut, or filled out with defaults, so that a failed
/// readback still gives arrays as long as the positions (what reads them zips them).
pub(crate) fn fitted<T: Clone + Default>(last: &[T], count: usize) -> Vec<T> {
    let mut values = last[..last.len().min(count)].to_vec();
    values.resize(count, T::default());
    values
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kept_arrays_replace_only_what_was_read() {
        let mut last = Arrays {
            position: vec![Vec3A::ONE],
            id: vec![7],
            ..Arrays::default()
        };
        let frame = Frame::default();
        frame.id.set(vec![1, 2]).unwrap();
        assert!(!frame.is_unread());
        frame.keep_in(&mut last);
        assert_eq!(last.position, vec![Vec3A::ONE]);
        assert_eq!(last.id, vec![1, 2]);
        assert!(Frame::default().is_unread());
    }

    #[test]
    fn a_fallback_is_as_long_as_the_world() {
        assert_eq!(fitted(&[1u32, 2, 3], 2), vec![1, 2]);
        assert_eq!(fitted(&[1u32], 3), vec![1, 0, 0]);
        assert!(fitted::<u32>(&[], 0).is_empty());
    }
}
