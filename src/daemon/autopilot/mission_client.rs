//! Downloading a mission or fence from the autopilot as the MAVLink mission protocol's client:
//! MISSION_REQUEST_LIST, MISSION_COUNT, then MISSION_REQUEST_INT for each item in turn, and a
//! MISSION_ACK at the end, 5 retries each.
//!
//! Timeouts follow the link's round trip (RFC 6298's estimator, timed only on requests answered
//! at the first try): an item waits the estimate plus four deviations, no less than 50 ms and
//! no more than the spec's 250 ms, for three tries, then doubling up to 250 ms (loss, not a
//! slow peer, is what a timeout usually means here); [`ITEM_RETRIES`] retries per item, the
//! spec's [`RETRIES`] for the list. The list request waits twice
//! that, doubling up to the spec's 1.5 s. Before any round trip is timed: 250 ms, and for the
//! list 0.25 s, 0.5 s, 1 s, 1.5 s. A stop-and-wait download loses a timeout per lost datagram: at 20%
//! loss each way a third of the requests go unanswered, and with fixed spec timeouts a
//! download of the paper's fence took up to 15.7 s.
//!
//! A download that fails part way keeps what it has ([`Partial`]); the next one resumes after
//! the last item held when the autopilot reports the same list (same count and the same
//! non-zero opaque id). Without ids (ArduPilot reports 0) a partial list cannot be told from a
//! new one of the same length, so it starts again from item 0.
//!
//! Pure: wall time is an argument and messages go out as return values.

use cotiming_core::time::WallTime;
use cotiming_mav::dialect::cotiming::{
    MISSION_ACK_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA,
    MavMessage, MavMissionResult, MavMissionType,
};

/// The list request's timeouts, try by try (the last repeats).
pub const LIST_TIMEOUTS_S: [f64; 4] = [0.25, 0.5, 1.0, SPEC_TIMEOUT_S];
/// The mission protocol's default timeout for a reply to a list-level message (wall s).
pub const SPEC_TIMEOUT_S: f64 = 1.5;
pub const ITEM_TIMEOUT_S: f64 = 0.25;
pub const RETRIES: u32 = 5;
/// An item is asked for this many times more before the download fails: a lost request costs
/// only a timeout of about the round trip, so more tries are cheap, and on a link losing 40%
/// each way six tries still fail one item in 15.
pub const ITEM_RETRIES: u32 = 10;

/// A finished download.
#[derive(Debug, Clone, PartialEq)]
pub struct Download {
    pub kind: MavMissionType,
    pub items: Vec<MISSION_ITEM_INT_DATA>,
    /// The store's opaque id from MISSION_COUNT (0 if the autopilot gives none).
    pub opaque_id: u32,
}

/// What a failed download had: resumed by the next download of the same list.
#[derive(Debug, Clone, PartialEq)]
pub struct Partial {
    pub kind: MavMissionType,
    pub count: u16,
    pub opaque_id: u32,
    pub items: Vec<MISSION_ITEM_INT_DATA>,
}

/// The shortest item timeout (wall s), whatever the round trip.
pub const MIN_ITEM_TIMEOUT_S: f64 = 0.05;

/// The link's round trip as requests see it (RFC 6298): the smoothed estimate and its mean
/// deviation, carried from one download to the next.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Rtt {
    srtt: Option<f64>,
    var: f64,
}

impl Rtt {
    pub fn sample(&mut self, r: f64) {
        let r = r.max(0.0);
        match self.srtt {
            None => {
                self.srtt = Some(r);
                self.var = r / 2.0;
            }
            Some(s) => {
                self.var = 0.75 * self.var + 0.25 * (s - r).abs();
                self.srtt = Some(0.875 * s + 0.125 * r);
            }
        }
    }

    /// The smoothed round trip, once one was timed.
    pub fn srtt(&self) -> Option<f64> {
        self.srtt
    }

    /// An item's timeout at retry `tries`.
    pub fn item_timeout(&self, tries: u32) -> f64 {
        match self.srtt {
            None => ITEM_TIMEOUT_S,
            Some(s) => {
                let base = (s + 4.0 * self.var).clamp(MIN_ITEM_TIMEOUT_S, ITEM_TIMEOUT_S);
                (base * f64::from(1u32 << tries.saturating_sub(2).min(8))).min(ITEM_TIMEOUT_S)
            }
        }
    }

    /// The list request's timeout at retry `tries`.
    pub fn list_timeout(&self, tries: u32) -> f64 {
        match self.srtt {
            None => LIST_TIMEOUTS_S[(tries as usize).min(LIST_TIMEOUTS_S.len() - 1)],
            Some(_) => {
                let base = 2.0 * self.item_timeout(0);
                (base * f64::from(1u32 << tries.min(8))).min(SPEC_TIMEOUT_S)
            }
        }
    }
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
    deadline: WallTime,
    tries: u32,
    /// When the request now awaited was first sent (timed if answered at the first try).
    sent_at: WallTime,
    rtt: Rtt,
    count: u16,
    opaque_id: u32,
    items: Vec<MISSION_ITEM_INT_DATA>,
    /// A failed download's items, resumed if the list is the same.
    resume: Option<Partial>,
    /// Items taken from a partial download, for the log and tests.
    pub resumed: u16,
}

impl Downloader {
    /// Starts downloading `kind` from the autopilot `target` (system, component).
    pub fn start(kind: MavMissionType, target: (u8, u8), now: WallTime) -> (Downloader, Event) {
        Downloader::resume(kind, target, now, None, Rtt::default())
    }

    /// As [`Downloader::start`], resuming `partial` if the autopilot's list is still that one.
    pub fn resume(
        kind: MavMissionType,
        target: (u8, u8),
        now: WallTime,
        partial: Option<Partial>,
        rtt: Rtt,
    ) -> (Downloader, Event) {
        let d = Downloader {
            kind,
            target,
            state: State::WaitCount,
            deadline: now + rtt.list_timeout(0),
            tries: 0,
            sent_at: now,
            rtt,
            count: 0,
            opaque_id: 0,
            items: Vec::new(),
            resume: partial.filter(|p| p.kind == kind && p.opaque_id != 0 && !p.items.is_empty()),
            resumed: 0,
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

    /// The round trip as this download measured it, for the next.
    pub fn rtt(&self) -> Rtt {
        self.rtt
    }

    /// A request answered: timed if it was not repeated (Karn), and the next one goes now.
    fn answered(&mut self, now: WallTime) {
        if self.tries == 0 {
            self.rtt.sample(now - self.sent_at);
        }
        self.tries = 0;
        self.sent_at = now;
        self.deadline = now + self.rtt.item_timeout(0);
    }

    /// What a failed download had, for the next to resume (None once done, or with nothing).
    pub fn take_partial(&mut self) -> Option<Partial> {
        if self.items.is_empty() {
            return None;
        }
        Some(Partial {
            kind: self.kind,
            count: self.count,
            opaque_id: self.opaque_id,
            items: std::mem::take(&mut self.items),
        })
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
    pub fn on_message(&mut self, now: WallTime, msg: &MavMessage) -> Vec<Event> {
        match (&self.state, msg) {
            (State::WaitCount, MavMessage::MISSION_COUNT(c)) if c.mission_type == self.kind => {
                self.count = c.count;
                self.opaque_id = c.opaque_id;
                self.answered(now);
                if c.count == 0 {
                    return self.finish();
                }
                if let Some(p) = self.resume.take() {
                    if p.opaque_id == c.opaque_id
                        && p.count == c.count
                        && p.items.len() < c.count as usize
                    {
                        self.resumed = p.items.len() as u16;
                        self.items = p.items;
                    }
                }
                let next = self.items.len() as u16;
                self.state = State::WaitItem(next);
                vec![Event::Send(Box::new(self.request(next)))]
            }
            (State::WaitItem(seq), MavMessage::MISSION_ITEM_INT(it))
                if it.mission_type == self.kind && it.seq == *seq =>
            {
                self.items.push(it.clone());
                let next = seq + 1;
                self.answered(now);
                if next == self.count {
                    return self.finish();
                }
                self.state = State::WaitItem(next);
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
    pub fn on_tick(&mut self, now: WallTime) -> Vec<Event> {
        if self.state == State::Finished || now < self.deadline {
            return Vec::new();
        }
        let most = if self.state == State::WaitCount {
            RETRIES
        } else {
            ITEM_RETRIES
        };
        if self.tries >= most {
            self.state = State::Finished;
            return vec![Event::Failed(format!(
                "{:?} download timed out ({} tries)",
                self.kind,
                most + 1
            ))];
        }
        self.tries += 1;
        match self.state {
            State::WaitCount => {
                self.deadline = now + self.rtt.list_timeout(self.tries);
                vec![Event::Send(Box::new(self.request_list()))]
            }
            State::WaitItem(seq) => {
                self.deadline = now + self.rtt.item_timeout(self.tries);
                vec![Event::Send(Box::new(self.request(seq)))]
            }
            State::Finished => Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cotiming_mav::dialect::cotiming::{MISSION_COUNT_DATA, MavCmd};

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
        let (mut d, first) = Downloader::start(FENCE, (1, 1), WallTime(0.0));
        assert!(
            matches!(first, Event::Send(m) if matches!(*m, MavMessage::MISSION_REQUEST_LIST(_)))
        );
        // The list request is lost twice: repeated after 0.25 s, then 0.5 s later, not before.
        let list = |ev: &[Event]| matches!(ev, [Event::Send(m)] if matches!(**m, MavMessage::MISSION_REQUEST_LIST(_)));
        assert!(d.on_tick(WallTime(0.24)).is_empty());
        assert!(list(&d.on_tick(WallTime(0.25))));
        assert!(d.on_tick(WallTime(0.74)).is_empty());
        assert!(list(&d.on_tick(WallTime(0.75))));
        assert_eq!(requested(&d.on_message(WallTime(1.6), &count(3))), Some(0));
        assert_eq!(requested(&d.on_message(WallTime(1.7), &item(0))), Some(1));
        // A duplicate or out-of-order item is ignored; item 1 is re-requested after 250 ms.
        assert!(d.on_message(WallTime(1.71), &item(0)).is_empty());
        assert!(d.on_message(WallTime(1.72), &item(2)).is_empty());
        assert_eq!(requested(&d.on_tick(WallTime(1.95))), Some(1));
        assert_eq!(requested(&d.on_message(WallTime(2.0), &item(1))), Some(2));
        let end = d.on_message(WallTime(2.1), &item(2));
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
        let (mut d, _) = Downloader::start(FENCE, (1, 1), WallTime(0.0));
        d.on_message(WallTime(0.0), &count(2));
        let mut sent = 0;
        let mut failed = false;
        let mut t = 0.0;
        while t < 10.0 && !failed {
            t += 0.01;
            for e in d.on_tick(WallTime(t)) {
                match e {
                    Event::Send(_) => sent += 1,
                    Event::Failed(_) => failed = true,
                    Event::Done(_) => panic!(),
                }
            }
        }
        assert!(failed);
        assert_eq!(sent, ITEM_RETRIES as usize);
        // The list answered at once: 50 ms three times, then doubling to 250 ms, 11 waits.
        assert!(
            (t - (0.15 + 0.1 + 0.2 + 6.0 * ITEM_TIMEOUT_S)).abs() < 0.02,
            "{t}"
        );
    }

    #[test]
    fn timeouts_follow_the_round_trip_within_the_spec() {
        let mut r = Rtt::default();
        assert_eq!(
            (r.item_timeout(0), r.list_timeout(0), r.list_timeout(9)),
            (0.25, 0.25, 1.5)
        );
        // A loopback link: the floor, doubling per retry up to the spec's 250 ms.
        r.sample(0.001);
        let items: Vec<f64> = (0..7).map(|k| r.item_timeout(k)).collect();
        assert!((items[2] - MIN_ITEM_TIMEOUT_S).abs() < 1e-12, "{items:?}");
        assert!(
            (items[3] - 2.0 * MIN_ITEM_TIMEOUT_S).abs() < 1e-12,
            "{items:?}"
        );
        assert_eq!(items[6], ITEM_TIMEOUT_S);
        assert!((r.list_timeout(0) - 0.1).abs() < 1e-12);
        assert_eq!(r.list_timeout(8), SPEC_TIMEOUT_S);
        // A slow radio (300 ms): never past the spec's timeouts.
        let mut slow = Rtt::default();
        for _ in 0..20 {
            slow.sample(0.3);
        }
        assert_eq!(slow.item_timeout(0), ITEM_TIMEOUT_S);
        assert_eq!(slow.list_timeout(0), 0.5);
        // Mid-range: the estimate plus four deviations.
        let mut mid = Rtt::default();
        for k in 0..50 {
            mid.sample(if k % 2 == 0 { 0.02 } else { 0.04 });
        }
        let t = mid.item_timeout(0);
        assert!(t > 0.06 && t < 0.12, "{t}");
    }

    #[test]
    fn an_empty_store_and_a_refusal() {
        let (mut d, _) = Downloader::start(FENCE, (1, 1), WallTime(0.0));
        let ev = d.on_message(WallTime(0.1), &count(0));
        assert!(matches!(&ev[1], Event::Done(dl) if dl.items.is_empty()));
        let (mut d, _) = Downloader::start(FENCE, (1, 1), WallTime(0.0));
        let ev = d.on_message(
            WallTime(0.1),
            &MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                mavtype: MavMissionResult::MAV_MISSION_ERROR,
                mission_type: FENCE,
                ..Default::default()
            }),
        );
        assert!(matches!(&ev[..], [Event::Failed(_)]));
    }

    #[test]
    fn list_requests_back_off_to_the_spec_timeout_and_give_up() {
        let (mut d, _) = Downloader::start(FENCE, (1, 1), WallTime(0.0));
        let mut at = Vec::new();
        let (mut t, mut k) = (0.0, 0u32);
        while !d.finished() && t < 20.0 {
            k += 1;
            t = f64::from(k) * 0.01;
            for e in d.on_tick(WallTime(t)) {
                if let Event::Send(_) = e {
                    at.push((t * 100.0).round() / 100.0);
                }
            }
        }
        assert_eq!(at, vec![0.25, 0.75, 1.75, 3.25, 4.75]);
        assert!((t - 6.25).abs() < 0.02, "gave up at {t}");
    }

    #[test]
    fn a_failed_download_resumes_the_same_list_and_restarts_a_new_one() {
        let (mut d, _) = Downloader::start(FENCE, (1, 1), WallTime(0.0));
        d.on_message(WallTime(0.0), &count(5));
        d.on_message(WallTime(0.0), &item(0));
        d.on_message(WallTime(0.0), &item(1));
        let mut t = 0.0;
        while !d.finished() {
            t += 0.05;
            d.on_tick(WallTime(t));
        }
        let partial = d.take_partial();
        assert_eq!(partial.as_ref().map(|p| p.items.len()), Some(2));
        // The same list (count 5, id 77): on from item 2.
        let (mut d, _) = Downloader::resume(
            FENCE,
            (1, 1),
            WallTime(10.0),
            partial.clone(),
            Rtt::default(),
        );
        assert_eq!(requested(&d.on_message(WallTime(10.0), &count(5))), Some(2));
        assert_eq!(d.resumed, 2);
        for seq in 2..4 {
            d.on_message(WallTime(10.0), &item(seq));
        }
        let end = d.on_message(WallTime(10.0), &item(4));
        assert!(matches!(&end[1], Event::Done(dl) if dl.items.len() == 5
            && dl.items.iter().enumerate().all(|(i, it)| it.seq == i as u16)));
        // Another list (a new id, or another count): from item 0.
        for c in [
            MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                opaque_id: 78,
                ..match count(5) {
                    MavMessage::MISSION_COUNT(c) => c,
                    _ => unreachable!(),
                }
            }),
            count(6),
        ] {
            let (mut d, _) = Downloader::resume(
                FENCE,
                (1, 1),
                WallTime(10.0),
                partial.clone(),
                Rtt::default(),
            );
            assert_eq!(requested(&d.on_message(WallTime(10.0), &c)), Some(0));
            assert_eq!(d.resumed, 0);
        }
        // Without ids nothing is resumed.
        let mut no_id = partial.unwrap();
        no_id.opaque_id = 0;
        let (mut d, _) =
            Downloader::resume(FENCE, (1, 1), WallTime(10.0), Some(no_id), Rtt::default());
        let zero = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: 5,
            mission_type: FENCE,
            ..Default::default()
        });
        assert_eq!(requested(&d.on_message(WallTime(10.0), &zero)), Some(0));
    }
}
