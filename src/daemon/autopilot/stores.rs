//! Keeping the mission and the fence in step with the autopilot, one download at a time
//! ([`crate::daemon::autopilot::mission_client`] runs each), a failed one retried after 2 s. The stores
//! are published once both are in; "in sync" says the stores held are the ones the autopilot
//! has now (MISSION_START waits for it).
//!
//! Two ways to notice a change, per store:
//! - **ids**: where the autopilot fills MISSION_CURRENT's `mission_id` / `fence_id` (the
//!   project's SITL, PX4), a store is downloaded again whenever its id changes;
//! - **polling**: where they are 0 (ArduPilot), the store is downloaded again on request (the
//!   flight asks at MISSION_START), when MISSION_CURRENT's `total` changes (the mission), and
//!   periodically: the fence every [`FENCE_POLL_S`] in a mission (a pop-up threat must be in the
//!   plan within 3 s), but never more than [`POLL_ITEMS_PER_S`] items a second (a bound on the
//!   link's bytes), and both every [`IDLE_POLL_S`] otherwise. A store that reads back the same
//!   is not published again; its id is a digest of its items.
//!
//! Pure: wall time is an argument; messages to send and the stores come out.

use cotiming_core::time::WallTime;
use std::sync::Arc;

use crate::daemon::autopilot::mission_client::{Downloader, Event, Partial, Rtt};
use cotiming_mav::dialect::cotiming::{
    MISSION_ITEM_INT_DATA, MavAutopilot, MavMessage, MavMissionType,
};
use cotiming_mav::frame::Frame;
use mavlink_core::Message as _;

use MavMissionType::{MAV_MISSION_TYPE_FENCE as FENCE, MAV_MISSION_TYPE_MISSION as MISSION};

/// A failed download is tried again after this long (wall s).
pub const RETRY_S: f64 = 2.0;
/// Polled, the fence is read again this often in a mission (wall s)...
pub const FENCE_POLL_S: f64 = 2.0;
/// ...and no faster than this many items a second on average (a fence of 37 items, the paper
/// field, costs about 2.4 kB each 2 s; one of 200, each 10 s).
pub const POLL_ITEMS_PER_S: f64 = 20.0;
/// Polled, both stores are read again this often outside a mission (wall s).
pub const IDLE_POLL_S: f64 = 10.0;

/// The autopilot's mission and fence as last downloaded.
#[derive(Debug, Clone, PartialEq)]
pub struct Stores {
    pub mission: Vec<MISSION_ITEM_INT_DATA>,
    pub fence: Vec<MISSION_ITEM_INT_DATA>,
    /// The autopilot's opaque ids, or (polled) digests of the items.
    pub mission_id: u32,
    pub fence_id: u32,
    /// The autopilot is ArduPilot: seq 0 of the mission is home.
    pub skip_home: bool,
    /// The stores are polled (the autopilot gives no ids): the flight asks for a fresh read at
    /// MISSION_START.
    pub polled: bool,
}

// Outputs live for an instant between handling and sending (see ParamOut).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum StoreOut {
    Send(MavMessage),
    /// New stores (different from the last published).
    Stores(Arc<Stores>),
    /// Whether the stores held are those the autopilot has.
    InSync(bool),
}

fn idx(k: MavMissionType) -> usize {
    usize::from(k == FENCE)
}

/// A digest of a store's items (never 0), standing in for an opaque id.
fn digest(items: &[MISSION_ITEM_INT_DATA]) -> u32 {
    use sha2::Digest as _;
    let mut h = sha2::Sha256::new();
    for it in items {
        h.update(it.seq.to_le_bytes());
        h.update((it.command as u32).to_le_bytes());
        h.update([it.frame as u8]);
        for p in [it.param1, it.param2, it.param3, it.param4, it.z] {
            h.update(p.to_le_bytes());
        }
        h.update(it.x.to_le_bytes());
        h.update(it.y.to_le_bytes());
    }
    let d = h.finalize();
    u32::from_le_bytes([d[0], d[1], d[2], d[3]]).max(1)
}

#[derive(Debug, Clone)]
pub struct StoreSync {
    /// The autopilot (system, component 1) and this daemon (system, component).
    autopilot: (u8, u8),
    me: (u8, u8),
    /// Per kind (mission, fence): the id of the store as downloaded and its items.
    have: [Option<(u32, Vec<MISSION_ITEM_INT_DATA>)>; 2],
    /// The ids last reported by MISSION_CURRENT (0: none, poll).
    reported: [Option<u32>; 2],
    /// The download in progress: its downloader, the id reported when it began, and the
    /// refresh generation it answers.
    active: Option<(Downloader, u32, u64)>,
    retry_at: [WallTime; 2],
    /// What each store's last failed download had, resumed by the next.
    partial: [Option<Partial>; 2],
    /// The autopilot link's round trip, as the downloads time it.
    rtt: Rtt,
    /// Polling: when each store is read again, refresh requests (generation asked, answered).
    poll_at: [WallTime; 2],
    asked: [u64; 2],
    answered: [u64; 2],
    /// MISSION_CURRENT's `total` when the mission was last read.
    total: Option<u16>,
    total_seen: Option<u16>,
    /// In a mission: the fence is polled fast.
    fast: bool,
    skip_home: bool,
    link_up: bool,
    published: Option<Arc<Stores>>,
    in_sync: bool,
}

impl StoreSync {
    pub fn new(system_id: u8, component: u8) -> StoreSync {
        StoreSync {
            autopilot: (system_id, 1),
            me: (system_id, component),
            have: [None, None],
            reported: [None, None],
            active: None,
            retry_at: [WallTime(0.0); 2],
            partial: [None, None],
            rtt: Rtt::default(),
            poll_at: [WallTime(0.0); 2],
            asked: [0; 2],
            answered: [0; 2],
            total: None,
            total_seen: None,
            fast: false,
            skip_home: true,
            link_up: false,
            published: None,
            in_sync: false,
        }
    }

    pub fn in_sync(&self) -> bool {
        self.in_sync
    }

    /// Whether store `i` is polled (the autopilot reports no id for it).
    fn polled(&self, i: usize) -> bool {
        self.reported[i] == Some(0)
    }

    /// The link came up or was lost. After a loss the stores may have changed unseen: the
    /// stores held stay (they are the last known good ones, and a download in progress goes
    /// on), with ids MISSION_CURRENT says whether they are still current, and polled ones are
    /// read again before they count as in sync.
    pub fn on_link(&mut self, now: WallTime, up: bool) -> Vec<StoreOut> {
        self.link_up = up;
        if up {
            for i in 0..2 {
                if self.polled(i) && self.have[i].is_some() {
                    self.asked[i] += 1;
                }
            }
            // The ids reported before the loss may be stale: the next MISSION_CURRENT tells.
            self.reported = [None, None];
        }
        let mut out = Vec::new();
        self.advance(now, &mut out);
        out
    }

    /// Asks for both stores to be read again now (polled stores; with ids they are known to be
    /// current). Until they are, the stores are not in sync.
    ///
    /// The answer is always an InSync(true) once they are: also when nothing needed reading
    /// (the autopilot began reporting ids since the stores were published as polled, as the
    /// SITL does once a first upload gives its lists ids), which a start waiting on the
    /// refresh would otherwise wait for in vain.
    pub fn refresh(&mut self, now: WallTime) -> Vec<StoreOut> {
        let mut asked = false;
        for i in 0..2 {
            if self.polled(i) {
                self.asked[i] += 1;
                asked = true;
            }
        }
        let mut out = Vec::new();
        self.advance(now, &mut out);
        if !asked && self.in_sync && !out.contains(&StoreOut::InSync(true)) {
            out.push(StoreOut::InSync(true));
        }
        out
    }

    /// In a mission the fence is polled fast (a pop-up threat must be planned round promptly).
    pub fn set_fast(&mut self, now: WallTime, fast: bool) {
        if fast && !self.fast {
            self.poll_at[1] = self.poll_at[1].min(now + FENCE_POLL_S);
        }
        self.fast = fast;
    }

    /// A frame from the autopilot (the caller checks the sender); `msg` is its parsed form.
    pub fn on_frame(
        &mut self,
        now: WallTime,
        frame: &Frame,
        msg: Option<&MavMessage>,
    ) -> Vec<StoreOut> {
        let mut events = Vec::new();
        match msg {
            Some(MavMessage::HEARTBEAT(h)) => {
                self.skip_home = h.autopilot == MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA;
            }
            Some(MavMessage::MISSION_CURRENT(c)) => {
                self.reported = [Some(c.mission_id), Some(c.fence_id)];
                self.total_seen = Some(c.total);
            }
            Some(m) => {
                if let Some((d, _, _)) = &mut self.active {
                    let targeted = m.target_system_id() == Some(self.me.0)
                        && m.target_component_id() == Some(self.me.1);
                    if targeted {
                        events = d.on_message(now, m);
                    }
                }
            }
            None => {
                if let (Some((d, _, _)), Some((seq, cmd, _)), Some(t)) = (
                    &mut self.active,
                    frame.raw_mission_item(),
                    frame.raw_target(),
                ) {
                    if t == self.me {
                        events = d.on_unreadable_item(seq, cmd);
                    }
                }
            }
        }
        let mut out = Vec::new();
        self.apply(now, events, &mut out);
        self.advance(now, &mut out);
        out
    }

    /// Time passing: the download's timeouts, and the next download when one is due.
    pub fn tick(&mut self, now: WallTime) -> Vec<StoreOut> {
        let events = match &mut self.active {
            Some((d, _, _)) => d.on_tick(now),
            None => Vec::new(),
        };
        let mut out = Vec::new();
        self.apply(now, events, &mut out);
        self.advance(now, &mut out);
        out
    }

    fn poll_period(&self, i: usize) -> f64 {
        let n = self.have[i].as_ref().map_or(0, |h| h.1.len()) as f64;
        let base = if i == 1 && self.fast {
            FENCE_POLL_S
        } else {
            IDLE_POLL_S
        };
        base.max(n / POLL_ITEMS_PER_S)
    }

    fn apply(&mut self, now: WallTime, events: Vec<Event>, out: &mut Vec<StoreOut>) {
        if let (Some((d, _, _)), false) = (&self.active, events.is_empty()) {
            self.rtt = d.rtt();
        }
        for e in events {
            match e {
                Event::Send(m) => out.push(StoreOut::Send(*m)),
                Event::Done(dl) => {
                    let (want, generation) = self.active.as_ref().map_or((0, 0), |a| (a.1, a.2));
                    if let Some(r) = self.active.as_ref().map(|a| a.0.resumed).filter(|r| *r > 0) {
                        tracing::info!("{:?} download resumed after item {}", dl.kind, r - 1);
                    }
                    let i = idx(dl.kind);
                    let id = if dl.opaque_id != 0 {
                        dl.opaque_id
                    } else if want != 0 {
                        want
                    } else {
                        digest(&dl.items)
                    };
                    tracing::debug!(
                        "downloaded {:?}: {} items (id {id})",
                        dl.kind,
                        dl.items.len()
                    );
                    if i == 0 {
                        self.total = self.total_seen;
                    }
                    self.answered[i] = self.answered[i].max(generation);
                    self.poll_at[i] = now + self.poll_period(i);
                    let changed = self.have[i].as_ref().is_none_or(|h| h.1 != dl.items);
                    if changed {
                        tracing::info!(
                            "downloaded {:?}: {} items (id {id})",
                            dl.kind,
                            dl.items.len()
                        );
                    }
                    self.have[i] = Some((id, dl.items));
                    self.active = None;
                    if let [Some((mid, m)), Some((fid, fe))] = &self.have {
                        let s = Stores {
                            mission: m.clone(),
                            fence: fe.clone(),
                            mission_id: *mid,
                            fence_id: *fid,
                            skip_home: self.skip_home,
                            polled: self.polled(0) || self.polled(1),
                        };
                        if self.published.as_deref() != Some(&s) {
                            let s = Arc::new(s);
                            self.published = Some(s.clone());
                            out.push(StoreOut::Stores(s));
                        }
                    }
                }
                Event::Failed(why) => {
                    if let Some((d, _, _)) = &mut self.active {
                        let i = idx(d.kind());
                        self.retry_at[i] = now + RETRY_S;
                        self.partial[i] = d.take_partial();
                        let held = self.partial[i].as_ref().map_or(0, |p| p.items.len());
                        tracing::warn!(
                            "download failed: {why}; retrying in {RETRY_S} s (resuming after the {held} items held if the list is the same)"
                        );
                    }
                    self.active = None;
                }
            }
        }
    }

    /// Whether store `i` must be read (again).
    fn due(&self, now: WallTime, i: usize) -> bool {
        match (&self.have[i], self.reported[i]) {
            (None, Some(_)) => true,
            (Some(_), Some(0)) => {
                now >= self.poll_at[i]
                    || self.asked[i] > self.answered[i]
                    || (i == 0 && self.total_seen != self.total)
            }
            (Some((id, _)), Some(r)) => *id != r,
            _ => false,
        }
    }

    /// Updates "in sync" and starts the next download needed.
    fn advance(&mut self, now: WallTime, out: &mut Vec<StoreOut>) {
        let current = |i: usize| match (&self.have[i], self.reported[i]) {
            (Some(_), Some(0)) => self.asked[i] <= self.answered[i],
            (Some((id, _)), Some(r)) => *id == r,
            _ => false,
        };
        let synced = self.active.is_none() && current(0) && current(1);
        if synced != self.in_sync {
            self.in_sync = synced;
            out.push(StoreOut::InSync(synced));
        }
        if self.active.is_some() || !self.link_up {
            return;
        }
        for kind in [MISSION, FENCE] {
            let i = idx(kind);
            if self.due(now, i) && now >= self.retry_at[i] {
                let partial = self.partial[i].take();
                let (d, first) = Downloader::resume(kind, self.autopilot, now, partial, self.rtt);
                let want = self.reported[i].unwrap_or(0);
                self.active = Some((d, want, self.asked[i]));
                if let Event::Send(m) = first {
                    out.push(StoreOut::Send(*m));
                }
                let ids_changed = self.reported[i] != Some(0);
                if self.in_sync && (ids_changed || self.asked[i] > self.answered[i]) {
                    self.in_sync = false;
                    out.push(StoreOut::InSync(false));
                }
                break;
            }
        }
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use cotiming_mav::dialect::cotiming::*;
    use cotiming_mav::frame::{encode, frames};

    pub fn frame(m: &MavMessage) -> Frame {
        frames(&encode(1, 1, 0, m)).remove(0).unwrap()
    }

    fn current(mission_id: u32, fence_id: u32) -> MavMessage {
        current_with_total(mission_id, fence_id, 0)
    }

    pub fn current_with_total(mission_id: u32, fence_id: u32, total: u16) -> MavMessage {
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            mission_id,
            fence_id,
            total,
            ..Default::default()
        })
    }

    /// An autopilot that answers every request at once from its stores.
    pub fn serve(
        s: &mut StoreSync,
        now: WallTime,
        out: Vec<StoreOut>,
        stores: &[Vec<MISSION_ITEM_INT_DATA>; 2],
        ids: [u32; 2],
    ) -> Vec<StoreOut> {
        let mut all = Vec::new();
        let mut todo = out;
        while !todo.is_empty() {
            let mut next = Vec::new();
            for o in todo {
                let reply = match &o {
                    StoreOut::Send(MavMessage::MISSION_REQUEST_LIST(r)) => {
                        let i = idx(r.mission_type);
                        Some(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                            count: stores[i].len() as u16,
                            target_system: 1,
                            target_component: 191,
                            mission_type: r.mission_type,
                            opaque_id: ids[i],
                        }))
                    }
                    StoreOut::Send(MavMessage::MISSION_REQUEST_INT(r)) => {
                        let i = idx(r.mission_type);
                        let mut it = stores[i][r.seq as usize].clone();
                        it.target_system = 1;
                        it.target_component = 191;
                        Some(MavMessage::MISSION_ITEM_INT(it))
                    }
                    _ => None,
                };
                all.push(o);
                if let Some(m) = reply {
                    next.extend(s.on_frame(now, &frame(&m), Some(&m)));
                }
            }
            todo = next;
        }
        all
    }

    pub fn item(seq: u16, kind: MavMissionType) -> MISSION_ITEM_INT_DATA {
        MISSION_ITEM_INT_DATA {
            seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            mission_type: kind,
            ..Default::default()
        }
    }

    #[test]
    fn downloads_both_stores_then_again_when_an_id_changes_or_the_link_returns() {
        let mut s = StoreSync::new(1, 191);
        let stores = [
            vec![item(0, MISSION), item(1, MISSION)],
            vec![item(0, FENCE)],
        ];
        assert!(
            s.on_link(WallTime(0.0), true).is_empty(),
            "nothing reported yet"
        );
        let out = s.on_frame(WallTime(0.1), &frame(&current(5, 9)), Some(&current(5, 9)));
        let all = serve(&mut s, WallTime(0.1), out, &stores, [5, 9]);
        let published: Vec<&Arc<Stores>> = all
            .iter()
            .filter_map(|o| match o {
                StoreOut::Stores(s) => Some(s),
                _ => None,
            })
            .collect();
        assert_eq!(published.len(), 1);
        assert_eq!((published[0].mission_id, published[0].fence_id), (5, 9));
        assert_eq!(published[0].mission.len(), 2);
        assert!(s.in_sync());
        // The fence changes on the autopilot: out of sync until downloaded again.
        let out = s.on_frame(
            WallTime(1.0),
            &frame(&current(5, 10)),
            Some(&current(5, 10)),
        );
        assert!(out.contains(&StoreOut::InSync(false)));
        let stores2 = [stores[0].clone(), vec![item(0, FENCE), item(1, FENCE)]];
        let all = serve(&mut s, WallTime(1.0), out, &stores2, [5, 10]);
        assert!(
            all.iter()
                .any(|o| matches!(o, StoreOut::Stores(st) if st.fence.len() == 2))
        );
        assert!(s.in_sync());
        // After a link loss the stores are kept, but not in sync until MISSION_CURRENT says
        // they are still the autopilot's: the same ids, nothing downloaded again...
        s.on_link(WallTime(2.0), false);
        let out = s.on_link(WallTime(3.0), true);
        assert_eq!(out, vec![StoreOut::InSync(false)]);
        let out = s.on_frame(
            WallTime(3.1),
            &frame(&current(5, 10)),
            Some(&current(5, 10)),
        );
        assert_eq!(out, vec![StoreOut::InSync(true)]);
        // ...a changed mission id: the mission only, published once.
        s.on_link(WallTime(4.0), false);
        s.on_link(WallTime(5.0), true);
        let stores3 = [vec![item(0, MISSION)], stores2[1].clone()];
        let out = s.on_frame(
            WallTime(5.1),
            &frame(&current(6, 10)),
            Some(&current(6, 10)),
        );
        let all = serve(&mut s, WallTime(5.1), out, &stores3, [6, 10]);
        let lists: Vec<MavMissionType> = all
            .iter()
            .filter_map(|o| match o {
                StoreOut::Send(MavMessage::MISSION_REQUEST_LIST(r)) => Some(r.mission_type),
                _ => None,
            })
            .collect();
        assert_eq!(lists, vec![MISSION]);
        assert_eq!(
            all.iter()
                .filter(|o| matches!(o, StoreOut::Stores(st) if st.mission.len() == 1))
                .count(),
            1
        );
        assert!(s.in_sync());
    }

    #[test]
    fn a_silent_autopilot_fails_the_download_and_it_is_retried() {
        let mut s = StoreSync::new(1, 191);
        s.on_link(WallTime(0.0), true);
        let out = s.on_frame(WallTime(0.0), &frame(&current(1, 1)), Some(&current(1, 1)));
        assert!(matches!(
            out[0],
            StoreOut::Send(MavMessage::MISSION_REQUEST_LIST(_))
        ));
        let mut lists = 1;
        let mut t = 0.0;
        while t < 20.0 {
            t += 0.05;
            lists += s
                .tick(WallTime(t))
                .iter()
                .filter(|o| matches!(o, StoreOut::Send(MavMessage::MISSION_REQUEST_LIST(_))))
                .count();
        }
        // 6 tries of 1.5 s, a 2 s pause, 6 more, ...: more than one download was started.
        assert!(lists > 6, "{lists}");
        assert!(!s.in_sync());
    }
}

#[cfg(test)]
mod poll_tests {
    use super::tests::{current_with_total, frame, item, serve};
    use super::*;

    fn stores_of(all: &[StoreOut]) -> Vec<Arc<Stores>> {
        all.iter()
            .filter_map(|o| match o {
                StoreOut::Stores(s) => Some(s.clone()),
                _ => None,
            })
            .collect()
    }

    fn lists(all: &[StoreOut]) -> usize {
        all.iter()
            .filter(|o| matches!(o, StoreOut::Send(MavMessage::MISSION_REQUEST_LIST(_))))
            .count()
    }

    /// An autopilot without ids (ArduPilot): read at start, again on request (MISSION_START),
    /// when the mission's total changes, and, in a mission, the fence every 2 s; a store read
    /// back unchanged is not published again.
    #[test]
    fn without_ids_the_stores_are_polled() {
        let mut s = StoreSync::new(1, 191);
        let mut stores = [
            vec![item(0, MISSION), item(1, MISSION)],
            vec![item(0, FENCE)],
        ];
        s.on_link(WallTime(0.0), true);
        let cur = current_with_total(0, 0, 1);
        let out = s.on_frame(WallTime(0.0), &frame(&cur), Some(&cur));
        let all = serve(&mut s, WallTime(0.0), out, &stores, [0, 0]);
        let first = stores_of(&all);
        assert_eq!(first.len(), 1);
        assert!(first[0].polled && first[0].mission_id != 0 && first[0].fence_id != 0);
        assert!(s.in_sync());
        // MISSION_START asks for a fresh read: out of sync until both are in, nothing new.
        let out = s.refresh(WallTime(1.0));
        assert!(out.contains(&StoreOut::InSync(false)));
        let all = serve(&mut s, WallTime(1.0), out, &stores, [0, 0]);
        let out = s.tick(WallTime(1.0));
        let all2 = serve(&mut s, WallTime(1.0), out, &stores, [0, 0]);
        assert_eq!(lists(&all) + lists(&all2), 2);
        assert!(stores_of(&all).is_empty() && stores_of(&all2).is_empty());
        assert!(s.in_sync());
        // In a mission the fence is read every 2 s; a circle added shows at the next read.
        s.set_fast(WallTime(1.0), true);
        let out = s.tick(WallTime(2.0));
        assert_eq!(
            lists(&serve(&mut s, WallTime(2.0), out, &stores, [0, 0])),
            0
        );
        stores[1].push(item(1, FENCE));
        let out = s.tick(WallTime(3.1));
        let all = serve(&mut s, WallTime(3.1), out, &stores, [0, 0]);
        assert_eq!(lists(&all), 1);
        let got = stores_of(&all);
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].fence.len(), 2);
        assert_ne!(got[0].fence_id, first[0].fence_id);
        assert!(
            s.in_sync(),
            "a periodic read does not take the stores out of sync"
        );
        // A new mission: MISSION_CURRENT's total changes, the mission is read again.
        stores[0].push(item(2, MISSION));
        let cur = current_with_total(0, 0, 2);
        let out = s.on_frame(WallTime(3.5), &frame(&cur), Some(&cur));
        let all = serve(&mut s, WallTime(3.5), out, &stores, [0, 0]);
        assert_eq!(stores_of(&all)[0].mission.len(), 3);
    }

    #[test]
    fn a_refresh_with_nothing_to_read_still_answers_in_sync() {
        let mut s = StoreSync::new(1, 191);
        let stores = [vec![item(0, MISSION)], vec![item(0, FENCE)]];
        s.on_link(WallTime(0.0), true);
        // Published as polled (the autopilot reported no ids yet)...
        let cur = current_with_total(0, 0, 1);
        let out = s.on_frame(WallTime(0.1), &frame(&cur), Some(&cur));
        let all = serve(&mut s, WallTime(0.1), out, &stores, [0, 0]);
        assert!(
            all.iter()
                .any(|o| matches!(o, StoreOut::Stores(st) if st.polled))
        );
        // ...then ids appear: read again (new ids), in sync, no store polled now.
        let cur = current_with_total(5, 9, 1);
        let out = s.on_frame(WallTime(0.2), &frame(&cur), Some(&cur));
        serve(&mut s, WallTime(0.2), out, &stores, [5, 9]);
        assert!(s.in_sync());
        // A start's refresh: nothing to read, and the answer comes at once.
        assert_eq!(s.refresh(WallTime(0.3)), vec![StoreOut::InSync(true)]);
    }
}
