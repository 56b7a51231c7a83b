//! [`FrameBuffers`]: the buffers a session encodes its frames into, handed back when the last
//! viewer is done with a frame and written again for a later one.
//!
//! Why: a frame is encoded into one buffer and shared as `Bytes` by every viewer of its
//! variant, then dropped once the next frame replaced it and the last send finished. A new
//! buffer per frame is fine at a few thousand particles; at a million it is 12 MB (f32) that
//! the system maps afresh, page by page, each frame, and above the allocator's mmap threshold
//! (32 MB in glibc: a 4M-particle f32 frame is 48 MB) it is mapped and unmapped every time.
//! `cargo bench --bench solver -- encode_frame` on the 2-core VM this project is tested on
//! (medians of 15): 4M particles took 51.2 ms to encode into a new buffer per frame and
//! 11.6 ms into a kept one; 1M, 3.9 and 2.9 ms (ARCHITECTURE.md, "Frame buffers").

use std::sync::{Arc, Mutex, Weak};

use axum::body::Bytes;

/// The most spare buffers a session keeps. A buffer comes back only after it was in use, so
/// the spares never hold more than the session's frames once held at the same time; a few
/// cover every variant watched at once (each holds its latest frame while the next one is
/// encoded) without keeping a large count's buffers for ever.
pub(crate) const MAX_SPARE: usize = 4;

/// Bytes of spare capacity a buffer may have beyond twice the frame's before it is dropped
/// for a new one: after a session of 4M particles is reset to 8,000, its 48 MB buffers go.
const SLACK: usize = 1 << 20;

/// A session's spare frame buffers.
#[derive(Default)]
pub(crate) struct FrameBuffers {
    spare: Arc<Mutex<Vec<Vec<u8>>>>,
}

impl FrameBuffers {
    /// An empty buffer for a frame of about `bytes`: a spare one with its capacity kept, or
    /// a new one where there is none or the spare is far larger than the frame (more than
    /// twice its size and a MiB).
    pub(crate) fn take(&self, bytes: usize) -> Vec<u8> {
        match lock(&self.spare).pop() {
            Some(mut buffer) if buffer.capacity() <= bytes.saturating_mul(2) + SLACK => {
                buffer.clear();
                buffer
            }
            _ => Vec::with_capacity(bytes),
        }
    }

    /// `buffer` as shared bytes, without a copy; it comes back to the spares when the last
    /// clone is dropped (unless [`MAX_SPARE`] are spare already, or the session is gone).
    pub(crate) fn share(&self, buffer: Vec<u8>) -> Bytes {
        Bytes::from_owner(Lent {
            buffer,
            home: Arc::downgrade(&self.spare),
        })
    }

    /// How many spare buffers there are now.
    #[cfg(test)]
    fn spare_count(&self) -> usize {
        lock(&self.spare).len()
    }
}

/// A buffer lent to a frame's `Bytes`.
struct Lent {
    buffer: Vec<u8>,
    home: Weak<Mutex<Vec<Vec<u8>>>>,
}

impl AsRef<[u8]> for Lent {
    fn as_ref(&self) -> &[u8] {
        &self.buffer
    }
}

impl Drop for Lent {
    fn drop(&mut self) {
        let Some(home) = self.home.upgrade() else {
            return;
        };
        let mut spare = lock(&home);
        if spare.len() < MAX_SPARE {
            spare.push(std::mem::take(&mut self.buffer));
        }
    }
}

/// The spares, even after a panic elsewhere while they were locked (they hold no invariant
/// a panic could break).
fn lock(spare: &Mutex<Vec<Vec<u8>>>) -> std::sync::MutexGuard<'_, Vec<Vec<u8>>> {
    spare.lock().unwrap_or_else(|e| e.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_buffer_comes_back_when_its_last_clone_is_dropped_and_is_written_again() {
        let buffers = FrameBuffers::default();
        let mut buffer = buffers.take(1000);
        buffer.extend_from_slice(&[7; 1000]);
        let address = buffer.as_ptr();
        let frame = buffers.share(buffer);
        let viewer = frame.clone();
        assert_eq!(&viewer[..], &[7; 1000][..]);
        drop(frame);
        assert_eq!(buffers.spare_count(), 0, "a viewer still holds it");
        drop(viewer);
        assert_eq!(buffers.spare_count(), 1);
        let again = buffers.take(1000);
        assert!(again.is_empty() && again.capacity() >= 1000);
        assert_eq!(again.as_ptr(), address, "the same allocation");
    }

    #[test]
    fn a_spare_far_larger_than_the_frame_is_dropped_for_a_new_one() {
        let buffers = FrameBuffers::default();
        drop(buffers.share(Vec::with_capacity(4 * SLACK)));
        let small = buffers.take(1000);
        assert!(small.capacity() < SLACK, "{}", small.capacity());
        assert_eq!(buffers.spare_count(), 0);
    }

    #[test]
    fn the_spares_are_bounded_and_a_frame_may_outlive_its_session() {
        let buffers = FrameBuffers::default();
        let frames: Vec<Bytes> = (0..MAX_SPARE + 3)
            .map(|_| buffers.share(vec![1; 10]))
            .collect();
        drop(frames);
        assert_eq!(buffers.spare_count(), MAX_SPARE);
        let late = buffers.share(vec![2; 10]);
        drop(buffers);
        assert_eq!(&late[..], &[2; 10][..]);
        drop(late);
    }
}
