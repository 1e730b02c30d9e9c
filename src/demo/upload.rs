//! Uploading a mission or fence to an autopilot as the mission protocol's client (a ground
//! station's side): MISSION_COUNT, then the item the autopilot asks for with each
//! MISSION_REQUEST_INT (or the legacy MISSION_REQUEST), until its MISSION_ACK. The autopilot
//! drives the transfer and repeats its own requests; the client repeats MISSION_COUNT when
//! nothing comes back (the spec's 1500 ms, 5 retries), which restarts a transfer whose ACK was
//! lost.
//!
//! Pure: wall time is an argument and messages go out as return values (the house style of
//! `daemon::mission_client`, the download side).

use crate::daemon::autopilot::mission_client::{RETRIES, SPEC_TIMEOUT_S};
use cotiming_mav::dialect::cotiming::{
    MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MavMessage, MavMissionResult, MavMissionType,
};

#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Send(Box<MavMessage>),
    Done,
    Failed(String),
}

/// One upload in progress.
#[derive(Debug, Clone)]
pub struct Uploader {
    kind: MavMissionType,
    target: (u8, u8),
    items: Vec<MISSION_ITEM_INT_DATA>,
    deadline: f64,
    tries: u32,
    finished: bool,
}

impl Uploader {
    /// Starts uploading `items` as the store `kind` of `target` (system, component).
    pub fn start(
        kind: MavMissionType,
        target: (u8, u8),
        items: Vec<MISSION_ITEM_INT_DATA>,
        now: f64,
    ) -> (Uploader, Event) {
        let items = items
            .into_iter()
            .enumerate()
            .map(|(k, it)| MISSION_ITEM_INT_DATA {
                seq: k as u16,
                target_system: target.0,
                target_component: target.1,
                mission_type: kind,
                ..it
            })
            .collect();
        let u = Uploader {
            kind,
            target,
            items,
            deadline: now + SPEC_TIMEOUT_S,
            tries: 0,
            finished: false,
        };
        let m = u.count();
        (u, Event::Send(Box::new(m)))
    }

    pub fn finished(&self) -> bool {
        self.finished
    }

    fn count(&self) -> MavMessage {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            target_system: self.target.0,
            target_component: self.target.1,
            count: self.items.len() as u16,
            mission_type: self.kind,
            opaque_id: 0,
        })
    }

    fn item(&mut self, now: f64, seq: u16) -> Vec<Event> {
        self.deadline = now + SPEC_TIMEOUT_S;
        self.tries = 0;
        match self.items.get(usize::from(seq)) {
            Some(it) => vec![Event::Send(Box::new(MavMessage::MISSION_ITEM_INT(
                it.clone(),
            )))],
            None => {
                self.finished = true;
                vec![Event::Failed(format!(
                    "the autopilot asked for {:?} item {seq} of {}",
                    self.kind,
                    self.items.len()
                ))]
            }
        }
    }

    /// A message from the autopilot (the caller filters by sender).
    pub fn on_message(&mut self, now: f64, msg: &MavMessage) -> Vec<Event> {
        if self.finished {
            return Vec::new();
        }
        match msg {
            MavMessage::MISSION_REQUEST_INT(r) if r.mission_type == self.kind => {
                self.item(now, r.seq)
            }
            // The legacy request, which older autopilots still send: answered the same way.
            #[allow(deprecated)]
            MavMessage::MISSION_REQUEST(r) if r.mission_type == self.kind => self.item(now, r.seq),
            MavMessage::MISSION_ACK(a) if a.mission_type == self.kind => {
                self.finished = true;
                if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED {
                    vec![Event::Done]
                } else {
                    vec![Event::Failed(format!(
                        "the autopilot refused the {:?} upload: {:?}",
                        self.kind, a.mavtype
                    ))]
                }
            }
            _ => Vec::new(),
        }
    }

    /// Time passing: MISSION_COUNT again after a silence, and failure after `RETRIES` of them.
    pub fn on_tick(&mut self, now: f64) -> Vec<Event> {
        if self.finished || now < self.deadline {
            return Vec::new();
        }
        if self.tries >= RETRIES {
            self.finished = true;
            return vec![Event::Failed(format!(
                "no answer to the {:?} upload after {} tries",
                self.kind,
                RETRIES + 1
            ))];
        }
        self.tries += 1;
        self.deadline = now + SPEC_TIMEOUT_S;
        vec![Event::Send(Box::new(self.count()))]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cotiming_mav::dialect::cotiming::{MISSION_ACK_DATA, MISSION_REQUEST_INT_DATA};

    const FENCE: MavMissionType = MavMissionType::MAV_MISSION_TYPE_FENCE;

    fn request(seq: u16) -> MavMessage {
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            mission_type: FENCE,
            ..Default::default()
        })
    }

    fn ack(r: MavMissionResult) -> MavMessage {
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            mavtype: r,
            mission_type: FENCE,
            ..Default::default()
        })
    }

    fn items(n: u16) -> Vec<MISSION_ITEM_INT_DATA> {
        (0..n)
            .map(|k| MISSION_ITEM_INT_DATA {
                x: i32::from(k),
                ..Default::default()
            })
            .collect()
    }

    /// The autopilot asks for each item (one twice, as after a lost item) and accepts.
    #[test]
    fn uploads_the_items_asked_for_and_ends_on_the_ack() {
        let (mut u, first) = Uploader::start(FENCE, (2, 1), items(3), 0.0);
        let Event::Send(m) = first else { panic!() };
        let MavMessage::MISSION_COUNT(c) = *m else {
            panic!()
        };
        assert_eq!((c.count, c.target_system, c.mission_type), (3, 2, FENCE));
        for seq in [0, 1, 1, 2] {
            let out = u.on_message(0.1, &request(seq));
            let [Event::Send(m)] = out.as_slice() else {
                panic!("{out:?}")
            };
            let MavMessage::MISSION_ITEM_INT(it) = m.as_ref() else {
                panic!()
            };
            assert_eq!(
                (it.seq, it.x, it.target_system, it.mission_type),
                (seq, i32::from(seq), 2, FENCE)
            );
        }
        // Another store's traffic is not ours.
        let other = MavMessage::MISSION_ACK(MISSION_ACK_DATA::default());
        assert!(u.on_message(0.2, &other).is_empty());
        assert_eq!(
            u.on_message(0.2, &ack(MavMissionResult::MAV_MISSION_ACCEPTED)),
            vec![Event::Done]
        );
        assert!(u.finished());
        assert!(u.on_tick(100.0).is_empty());
    }

    /// A refusal, a request past the end and silence all end the upload with the reason.
    #[test]
    fn refusals_bad_requests_and_silence_fail() {
        let (mut u, _) = Uploader::start(FENCE, (1, 1), items(2), 0.0);
        let out = u.on_message(0.1, &ack(MavMissionResult::MAV_MISSION_NO_SPACE));
        assert!(matches!(&out[..], [Event::Failed(w)] if w.contains("NO_SPACE")));

        let (mut u, _) = Uploader::start(FENCE, (1, 1), items(2), 0.0);
        let out = u.on_message(0.1, &request(5));
        assert!(matches!(&out[..], [Event::Failed(w)] if w.contains("item 5 of 2")));

        let (mut u, _) = Uploader::start(FENCE, (1, 1), items(2), 0.0);
        let mut counts = 0;
        let mut t = 0.0;
        loop {
            t += 0.5;
            match u.on_tick(t).as_slice() {
                [] => {}
                [Event::Send(m)] if matches!(m.as_ref(), MavMessage::MISSION_COUNT(_)) => {
                    counts += 1
                }
                [Event::Failed(w)] => {
                    assert!(w.contains("6 tries"), "{w}");
                    break;
                }
                other => panic!("{other:?}"),
            }
        }
        assert_eq!(counts, RETRIES);
        assert!((t - 1.5 * f64::from(RETRIES + 1)).abs() < 0.51, "{t}");
    }
}
