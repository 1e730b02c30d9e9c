//! Keeping the mission and the fence in step with the autopilot: downloaded at start, after a
//! link loss, and whenever MISSION_CURRENT's `mission_id` / `fence_id` change, one download
//! at a time ([`crate::daemon::mission_client`] runs each), a failed one retried after 2 s.
//! The stores are published once both are in; "in sync" says the stores held are the ones
//! the autopilot reports now (MISSION_START is refused until they are).
//!
//! Pure: wall time is an argument; messages to send and the stores come out.

use std::sync::Arc;

use crate::daemon::mission_client::{Downloader, Event};
use crate::dialect::cotiming::{MISSION_ITEM_INT_DATA, MavAutopilot, MavMessage, MavMissionType};
use crate::mavframe::Frame;
use mavlink_core::Message as _;

use MavMissionType::{MAV_MISSION_TYPE_FENCE as FENCE, MAV_MISSION_TYPE_MISSION as MISSION};

/// A failed download is tried again after this long (wall s).
pub const RETRY_S: f64 = 2.0;

/// The autopilot's mission and fence as last downloaded.
#[derive(Debug, Clone, PartialEq)]
pub struct Stores {
    pub mission: Vec<MISSION_ITEM_INT_DATA>,
    pub fence: Vec<MISSION_ITEM_INT_DATA>,
    pub mission_id: u32,
    pub fence_id: u32,
    /// The autopilot is ArduPilot: seq 0 of the mission is home.
    pub skip_home: bool,
}

// Outputs live for an instant between handling and sending (see ParamOut).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum SyncOut {
    Send(MavMessage),
    /// New stores (different from the last published).
    Stores(Arc<Stores>),
    /// Whether the stores held are those the autopilot reports.
    InSync(bool),
}

fn idx(k: MavMissionType) -> usize {
    usize::from(k == FENCE)
}

#[derive(Debug, Clone)]
pub struct Sync {
    /// The autopilot (system, component 1) and this daemon (system, component).
    autopilot: (u8, u8),
    me: (u8, u8),
    /// Per kind (mission, fence): the id of the store as downloaded and its items.
    have: [Option<(u32, Vec<MISSION_ITEM_INT_DATA>)>; 2],
    /// The ids last reported by MISSION_CURRENT.
    reported: [Option<u32>; 2],
    active: Option<(Downloader, u32)>,
    retry_at: [f64; 2],
    skip_home: bool,
    link_up: bool,
    published: Option<Arc<Stores>>,
    in_sync: bool,
}

impl Sync {
    pub fn new(system_id: u8, component: u8) -> Sync {
        Sync {
            autopilot: (system_id, 1),
            me: (system_id, component),
            have: [None, None],
            reported: [None, None],
            active: None,
            retry_at: [0.0; 2],
            skip_home: true,
            link_up: false,
            published: None,
            in_sync: false,
        }
    }

    pub fn in_sync(&self) -> bool {
        self.in_sync
    }

    /// The link came up or was lost; after a loss the stores may have changed unseen, so they
    /// are downloaded again once it is back.
    pub fn on_link(&mut self, now: f64, up: bool) -> Vec<SyncOut> {
        self.link_up = up;
        if up {
            self.have = [None, None];
        }
        let mut out = Vec::new();
        self.advance(now, &mut out);
        out
    }

    /// A frame from the autopilot (the caller checks the sender); `msg` is its parsed form.
    pub fn on_frame(&mut self, now: f64, frame: &Frame, msg: Option<&MavMessage>) -> Vec<SyncOut> {
        let mut events = Vec::new();
        match msg {
            Some(MavMessage::HEARTBEAT(h)) => {
                self.skip_home = h.autopilot == MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA;
            }
            Some(MavMessage::MISSION_CURRENT(c)) => {
                self.reported = [Some(c.mission_id), Some(c.fence_id)];
            }
            Some(m) => {
                if let Some((d, _)) = &mut self.active {
                    let targeted = m.target_system_id() == Some(self.me.0)
                        && m.target_component_id() == Some(self.me.1);
                    if targeted {
                        events = d.on_message(now, m);
                    }
                }
            }
            None => {
                if let (Some((d, _)), Some((seq, cmd, _)), Some(t)) = (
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
    pub fn tick(&mut self, now: f64) -> Vec<SyncOut> {
        let events = match &mut self.active {
            Some((d, _)) => d.on_tick(now),
            None => Vec::new(),
        };
        let mut out = Vec::new();
        self.apply(now, events, &mut out);
        self.advance(now, &mut out);
        out
    }

    fn apply(&mut self, now: f64, events: Vec<Event>, out: &mut Vec<SyncOut>) {
        for e in events {
            match e {
                Event::Send(m) => out.push(SyncOut::Send(*m)),
                Event::Done(dl) => {
                    let want = self.active.as_ref().map_or(0, |a| a.1);
                    let id = if dl.opaque_id != 0 {
                        dl.opaque_id
                    } else {
                        want
                    };
                    tracing::info!(
                        "downloaded {:?}: {} items (id {id})",
                        dl.kind,
                        dl.items.len()
                    );
                    self.have[idx(dl.kind)] = Some((id, dl.items));
                    self.active = None;
                    if let [Some((mid, m)), Some((fid, fe))] = &self.have {
                        let s = Stores {
                            mission: m.clone(),
                            fence: fe.clone(),
                            mission_id: *mid,
                            fence_id: *fid,
                            skip_home: self.skip_home,
                        };
                        if self.published.as_deref() != Some(&s) {
                            let s = Arc::new(s);
                            self.published = Some(s.clone());
                            out.push(SyncOut::Stores(s));
                        }
                    }
                }
                Event::Failed(why) => {
                    tracing::warn!("download failed: {why}; retrying in {RETRY_S} s");
                    if let Some((d, _)) = &self.active {
                        self.retry_at[idx(d.kind())] = now + RETRY_S;
                    }
                    self.active = None;
                }
            }
        }
    }

    /// Updates "in sync" and starts the next download needed: never downloaded, or the
    /// reported id changed.
    fn advance(&mut self, now: f64, out: &mut Vec<SyncOut>) {
        let synced = self.active.is_none()
            && self
                .have
                .iter()
                .zip(self.reported)
                .all(|(h, r)| matches!((h, r), (Some((id, _)), Some(r)) if *id == r));
        if synced != self.in_sync {
            self.in_sync = synced;
            out.push(SyncOut::InSync(synced));
        }
        if self.active.is_some() || !self.link_up {
            return;
        }
        for kind in [MISSION, FENCE] {
            let i = idx(kind);
            let stale = match (&self.have[i], self.reported[i]) {
                (None, Some(_)) => true,
                (Some((id, _)), Some(r)) => *id != r,
                _ => false,
            };
            if stale && now >= self.retry_at[i] {
                let (d, first) = Downloader::start(kind, self.autopilot, now);
                self.active = Some((d, self.reported[i].unwrap_or(0)));
                if let Event::Send(m) = first {
                    out.push(SyncOut::Send(*m));
                }
                if self.in_sync {
                    self.in_sync = false;
                    out.push(SyncOut::InSync(false));
                }
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dialect::cotiming::*;
    use crate::mavframe::{encode, frames};

    fn frame(m: &MavMessage) -> Frame {
        frames(&encode(1, 1, 0, m)).remove(0).unwrap()
    }

    fn current(mission_id: u32, fence_id: u32) -> MavMessage {
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            mission_id,
            fence_id,
            ..Default::default()
        })
    }

    /// An autopilot that answers every request at once from its stores.
    fn serve(
        s: &mut Sync,
        now: f64,
        out: Vec<SyncOut>,
        stores: &[Vec<MISSION_ITEM_INT_DATA>; 2],
        ids: [u32; 2],
    ) -> Vec<SyncOut> {
        let mut all = Vec::new();
        let mut todo = out;
        while !todo.is_empty() {
            let mut next = Vec::new();
            for o in todo {
                let reply = match &o {
                    SyncOut::Send(MavMessage::MISSION_REQUEST_LIST(r)) => {
                        let i = idx(r.mission_type);
                        Some(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                            count: stores[i].len() as u16,
                            target_system: 1,
                            target_component: 191,
                            mission_type: r.mission_type,
                            opaque_id: ids[i],
                        }))
                    }
                    SyncOut::Send(MavMessage::MISSION_REQUEST_INT(r)) => {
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

    fn item(seq: u16, kind: MavMissionType) -> MISSION_ITEM_INT_DATA {
        MISSION_ITEM_INT_DATA {
            seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            mission_type: kind,
            ..Default::default()
        }
    }

    #[test]
    fn downloads_both_stores_then_again_when_an_id_changes_or_the_link_returns() {
        let mut s = Sync::new(1, 191);
        let stores = [
            vec![item(0, MISSION), item(1, MISSION)],
            vec![item(0, FENCE)],
        ];
        assert!(s.on_link(0.0, true).is_empty(), "nothing reported yet");
        let out = s.on_frame(0.1, &frame(&current(5, 9)), Some(&current(5, 9)));
        let all = serve(&mut s, 0.1, out, &stores, [5, 9]);
        let published: Vec<&Arc<Stores>> = all
            .iter()
            .filter_map(|o| match o {
                SyncOut::Stores(s) => Some(s),
                _ => None,
            })
            .collect();
        assert_eq!(published.len(), 1);
        assert_eq!((published[0].mission_id, published[0].fence_id), (5, 9));
        assert_eq!(published[0].mission.len(), 2);
        assert!(s.in_sync());
        // The fence changes on the autopilot: out of sync until downloaded again.
        let out = s.on_frame(1.0, &frame(&current(5, 10)), Some(&current(5, 10)));
        assert!(out.contains(&SyncOut::InSync(false)));
        let stores2 = [stores[0].clone(), vec![item(0, FENCE), item(1, FENCE)]];
        let all = serve(&mut s, 1.0, out, &stores2, [5, 10]);
        assert!(
            all.iter()
                .any(|o| matches!(o, SyncOut::Stores(st) if st.fence.len() == 2))
        );
        assert!(s.in_sync());
        // After a link loss, everything again (the stores may have changed unseen); the same
        // stores are not published twice.
        s.on_link(2.0, false);
        let out = s.on_link(3.0, true);
        let all = serve(&mut s, 3.0, out, &stores2, [5, 10]);
        assert!(
            all.iter()
                .any(|o| matches!(o, SyncOut::Send(MavMessage::MISSION_REQUEST_LIST(_))))
        );
        assert!(!all.iter().any(|o| matches!(o, SyncOut::Stores(_))));
        assert!(s.in_sync());
    }

    #[test]
    fn a_silent_autopilot_fails_the_download_and_it_is_retried() {
        let mut s = Sync::new(1, 191);
        s.on_link(0.0, true);
        let out = s.on_frame(0.0, &frame(&current(1, 1)), Some(&current(1, 1)));
        assert!(matches!(
            out[0],
            SyncOut::Send(MavMessage::MISSION_REQUEST_LIST(_))
        ));
        let mut lists = 1;
        let mut t = 0.0;
        while t < 20.0 {
            t += 0.05;
            lists += s
                .tick(t)
                .iter()
                .filter(|o| matches!(o, SyncOut::Send(MavMessage::MISSION_REQUEST_LIST(_))))
                .count();
        }
        // 6 tries of 1.5 s, a 2 s pause, 6 more, ...: more than one download was started.
        assert!(lists > 6, "{lists}");
        assert!(!s.in_sync());
    }
}
