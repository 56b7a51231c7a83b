//! Small numbers for sessions, stable for the server's life: the Foxglove endpoint names its
//! channels by number, and ws-protocol lets a channel that comes back with the same topic and
//! schema keep its id (clients cache schemas by it).

use std::collections::HashMap;
use std::sync::Mutex;

/// Two channel ids per session id, handed out in order and never reused.
#[derive(Default)]
pub struct ChannelIds {
    ids: Mutex<HashMap<String, u32>>,
}

impl ChannelIds {
    /// The first of session `id`'s two channel ids (odd: 1, 3, 5, ...); the second is the
    /// next one. The same id always gets the same numbers.
    pub fn first_of(&self, id: &str) -> u32 {
        let mut ids = self.ids.lock().unwrap_or_else(|p| p.into_inner());
        let next = 1 + 2 * ids.len() as u32;
        *ids.entry(id.to_string()).or_insert(next)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_stable_and_distinct() {
        let ids = ChannelIds::default();
        assert_eq!(ids.first_of("s1"), 1);
        assert_eq!(ids.first_of("s2"), 3);
        assert_eq!(ids.first_of("s1"), 1);
    }
}
