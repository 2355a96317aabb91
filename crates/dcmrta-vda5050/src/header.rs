//! Header ids: the spec counts the messages of each topic, one more with each message sent.

/// The header ids of one topic of one vehicle: 0, 1, 2, ... Keep one per (vehicle, topic) the
/// adapter publishes on; a counter only counts, it does not know the topic.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HeaderCounter {
    next: u32,
}

impl HeaderCounter {
    /// A counter whose first id is 0.
    pub const fn new() -> Self {
        Self { next: 0 }
    }

    /// A counter whose first id is `first`, e.g. to go on after a restart from the last id sent
    /// plus one.
    pub const fn starting_at(first: u32) -> Self {
        Self { next: first }
    }

    /// The id of the next message, counted as sent. After `u32::MAX` (the spec's `uint32`) it
    /// wraps to 0.
    pub fn next_id(&mut self) -> u32 {
        let id = self.next;
        self.next = self.next.wrapping_add(1);
        id
    }

    /// The id the next message will get, without counting it.
    pub const fn peek(&self) -> u32 {
        self.next
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_increase_by_one_per_message_and_wrap() {
        let mut counter = HeaderCounter::new();
        let ids: Vec<u32> = (0..4).map(|_| counter.next_id()).collect();
        assert_eq!(ids, [0, 1, 2, 3]);
        assert_eq!(counter.peek(), 4);

        let mut counter = HeaderCounter::starting_at(u32::MAX);
        assert_eq!((counter.next_id(), counter.next_id()), (u32::MAX, 0));
    }

    #[test]
    fn counters_of_different_topics_are_independent() {
        let (mut order, mut instant) = (HeaderCounter::new(), HeaderCounter::default());
        assert_eq!((order.next_id(), order.next_id()), (0, 1));
        assert_eq!(instant.next_id(), 0);
    }
}
