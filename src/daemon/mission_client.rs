//! Downloading a mission or fence from the autopilot as the MAVLink mission protocol's client:
//! MISSION_REQUEST_LIST, MISSION_COUNT, then MISSION_REQUEST_INT for each item in turn, and a
//! MISSION_ACK at the end. Timeouts and retries are the spec's defaults (1500 ms for the list,
//! 250 ms per item, 5 retries each).
//!
//! Pure: wall time is an argument and messages go out as return values.

use crate::dialect::cotiming::{
    MISSION_ACK_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA,
    MavMessage, MavMissionResult, MavMissionType,
};

pub const LIST_TIMEOUT_S: f64 = 1.5;
pub const ITEM_TIMEOUT_S: f64 = 0.25;
pub const RETRIES: u32 = 5;

/// A finished download.
#[derive(Debug, Clone, PartialEq)]
pub struct Download {
    pub kind: MavMissionType,
    pub items: Vec<MISSION_ITEM_INT_DATA>,
    /// The store's opaque id from MISSION_COUNT (0 if the autopilot gives none).
    pub opaque_id: u32,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Send(Box<MavMessage>),
    Done(Download),
    Failed(String),
}

#[derive(Debug, Clone, PartialEq)]
enum State {
    WaitCount,
    WaitItem(u16),
    Finished,
}

/// One download in progress.
#[derive(Debug, Clone)]
pub struct Downloader {
    kind: MavMissionType,
    target: (u8, u8),
    state: State,
    deadline: f64,
    tries: u32,
    count: u16,
    opaque_id: u32,
    items: Vec<MISSION_ITEM_INT_DATA>,
}

impl Downloader {
    /// Starts downloading `kind` from the autopilot `target` (system, component).
    pub fn start(kind: MavMissionType, target: (u8, u8), now: f64) -> (Downloader, Event) {
        let d = Downloader {
            kind,
            target,
            state: State::WaitCount,
            deadline: now + LIST_TIMEOUT_S,
            tries: 0,
            count: 0,
            opaque_id: 0,
            items: Vec::new(),
        };
        let m = d.request_list();
        (d, Event::Send(Box::new(m)))
    }

    pub fn kind(&self) -> MavMissionType {
        self.kind
    }

    pub fn finished(&self) -> bool {
        self.state == State::Finished
    }

    fn request_list(&self) -> MavMessage {
        MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: self.target.0,
            target_component: self.target.1,
            mission_type: self.kind,
        })
    }

    fn request(&self, seq: u16) -> MavMessage {
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: self.target.0,
            target_component: self.target.1,
            mission_type: self.kind,
        })
    }

    fn ack(&self, result: MavMissionResult) -> MavMessage {
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: self.target.0,
            target_component: self.target.1,
            mavtype: result,
            mission_type: self.kind,
            opaque_id: 0,
        })
    }

    fn finish(&mut self) -> Vec<Event> {
        self.state = State::Finished;
        vec![
            Event::Send(Box::new(self.ack(MavMissionResult::MAV_MISSION_ACCEPTED))),
            Event::Done(Download {
                kind: self.kind,
                items: std::mem::take(&mut self.items),
                opaque_id: self.opaque_id,
            }),
        ]
    }

    /// A message from the autopilot (the caller filters by sender and by target = us).
    pub fn on_message(&mut self, now: f64, msg: &MavMessage) -> Vec<Event> {
        match (&self.state, msg) {
            (State::WaitCount, MavMessage::MISSION_COUNT(c)) if c.mission_type == self.kind => {
                self.count = c.count;
                self.opaque_id = c.opaque_id;
                self.tries = 0;
                if c.count == 0 {
                    return self.finish();
                }
                self.state = State::WaitItem(0);
                self.deadline = now + ITEM_TIMEOUT_S;
                vec![Event::Send(Box::new(self.request(0)))]
            }
            (State::WaitItem(seq), MavMessage::MISSION_ITEM_INT(it))
                if it.mission_type == self.kind && it.seq == *seq =>
            {
                self.items.push(it.clone());
                self.tries = 0;
                let next = seq + 1;
                if next == self.count {
                    return self.finish();
                }
                self.state = State::WaitItem(next);
                self.deadline = now + ITEM_TIMEOUT_S;
                vec![Event::Send(Box::new(self.request(next)))]
            }
            (State::WaitCount | State::WaitItem(_), MavMessage::MISSION_ACK(a))
                if a.mission_type == self.kind
                    && a.mavtype != MavMissionResult::MAV_MISSION_ACCEPTED =>
            {
                self.state = State::Finished;
                vec![Event::Failed(format!(
                    "the autopilot refused the {:?} download: {:?}",
                    self.kind, a.mavtype
                ))]
            }
            _ => Vec::new(),
        }
    }

    /// An item whose command the dialect does not know (its typed form did not parse): the
    /// download cannot be trusted, so it fails with the item named.
    pub fn on_unreadable_item(&mut self, seq: u16, command: u16) -> Vec<Event> {
        if self.state == State::WaitItem(seq) {
            self.state = State::Finished;
            let m = self.ack(MavMissionResult::MAV_MISSION_UNSUPPORTED);
            return vec![
                Event::Send(Box::new(m)),
                Event::Failed(format!("item {seq} has unknown command {command}")),
            ];
        }
        Vec::new()
    }

    /// Time passing: a request is repeated after its timeout, and the download fails after
    /// `RETRIES` repeats.
    pub fn on_tick(&mut self, now: f64) -> Vec<Event> {
        if self.state == State::Finished || now < self.deadline {
            return Vec::new();
        }
        if self.tries >= RETRIES {
            self.state = State::Finished;
            return vec![Event::Failed(format!(
                "{:?} download timed out ({} tries)",
                self.kind,
                RETRIES + 1
            ))];
        }
        self.tries += 1;
        match self.state {
            State::WaitCount => {
                self.deadline = now + LIST_TIMEOUT_S;
                vec![Event::Send(Box::new(self.request_list()))]
            }
            State::WaitItem(seq) => {
                self.deadline = now + ITEM_TIMEOUT_S;
                vec![Event::Send(Box::new(self.request(seq)))]
            }
            State::Finished => Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dialect::cotiming::{MISSION_COUNT_DATA, MavCmd};

    const FENCE: MavMissionType = MavMissionType::MAV_MISSION_TYPE_FENCE;

    fn count(n: u16) -> MavMessage {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: n,
            target_system: 1,
            target_component: 191,
            mission_type: FENCE,
            opaque_id: 77,
        })
    }

    fn item(seq: u16) -> MavMessage {
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            seq,
            command: MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
            mission_type: FENCE,
            ..Default::default()
        })
    }

    fn requested(ev: &[Event]) -> Option<u16> {
        ev.iter().find_map(|e| match e {
            Event::Send(m) => match &**m {
                MavMessage::MISSION_REQUEST_INT(r) => Some(r.seq),
                _ => None,
            },
            _ => None,
        })
    }

    #[test]
    fn downloads_in_order_retries_lost_items_and_acks() {
        let (mut d, first) = Downloader::start(FENCE, (1, 1), 0.0);
        assert!(
            matches!(first, Event::Send(m) if matches!(*m, MavMessage::MISSION_REQUEST_LIST(_)))
        );
        // The list request is lost once: repeated after 1.5 s, not before.
        assert!(d.on_tick(1.4).is_empty());
        assert!(matches!(
            &d.on_tick(1.5)[..],
            [Event::Send(m)] if matches!(**m, MavMessage::MISSION_REQUEST_LIST(_))
        ));
        assert_eq!(requested(&d.on_message(1.6, &count(3))), Some(0));
        assert_eq!(requested(&d.on_message(1.7, &item(0))), Some(1));
        // A duplicate or out-of-order item is ignored; item 1 is re-requested after 250 ms.
        assert!(d.on_message(1.71, &item(0)).is_empty());
        assert!(d.on_message(1.72, &item(2)).is_empty());
        assert_eq!(requested(&d.on_tick(1.95)), Some(1));
        assert_eq!(requested(&d.on_message(2.0, &item(1))), Some(2));
        let end = d.on_message(2.1, &item(2));
        assert!(
            matches!(&end[0], Event::Send(m) if matches!(&**m, MavMessage::MISSION_ACK(a)
            if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED))
        );
        match &end[1] {
            Event::Done(dl) => {
                assert_eq!(dl.items.len(), 3);
                assert_eq!(dl.opaque_id, 77);
                assert!(
                    dl.items
                        .iter()
                        .enumerate()
                        .all(|(i, it)| it.seq == i as u16)
                );
            }
            e => panic!("{e:?}"),
        }
        assert!(d.finished());
    }

    #[test]
    fn gives_up_after_the_retries() {
        let (mut d, _) = Downloader::start(FENCE, (1, 1), 0.0);
        d.on_message(0.0, &count(2));
        let mut sent = 0;
        let mut failed = false;
        let mut t = 0.0;
        while t < 10.0 && !failed {
            t += 0.01;
            for e in d.on_tick(t) {
                match e {
                    Event::Send(_) => sent += 1,
                    Event::Failed(_) => failed = true,
                    Event::Done(_) => panic!(),
                }
            }
        }
        assert!(failed);
        assert_eq!(sent, RETRIES as usize);
        assert!((t - 6.0 * ITEM_TIMEOUT_S).abs() < 0.02, "{t}");
    }

    #[test]
    fn an_empty_store_and_a_refusal() {
        let (mut d, _) = Downloader::start(FENCE, (1, 1), 0.0);
        let ev = d.on_message(0.1, &count(0));
        assert!(matches!(&ev[1], Event::Done(dl) if dl.items.is_empty()));
        let (mut d, _) = Downloader::start(FENCE, (1, 1), 0.0);
        let ev = d.on_message(
            0.1,
            &MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                mavtype: MavMissionResult::MAV_MISSION_ERROR,
                mission_type: FENCE,
                ..Default::default()
            }),
        );
        assert!(matches!(&ev[..], [Event::Failed(_)]));
    }
}
