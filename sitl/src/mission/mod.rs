//! The mission protocol server of one vehicle: store of record for its mission, fence and
//! rally points (<https://mavlink.io/en/services/mission.html>).
//!
//! Pure: messages in, messages out, time passed in. The time is the *wall* clock of the link
//! (protocol timeouts are about the peer's responsiveness, not about simulated flight), so an
//! upload behaves the same at any simulation speedup.
//!
//! * Upload: MISSION_COUNT, then MISSION_REQUEST_INT for each item in turn, re-requested after
//!   250 ms up to 5 times; items out of order re-request the one expected; the first invalid
//!   item ends the upload with its MISSION_ACK error code and the old plan stays; only a
//!   complete, valid list replaces it, atomically, under a new opaque id.
//! * Download: MISSION_REQUEST_LIST, MISSION_COUNT (with the opaque id), MISSION_REQUEST_INT or
//!   the legacy MISSION_REQUEST per item.
//! * MISSION_CLEAR_ALL empties a list (a new id too).
//! * As on ArduPilot, item 0 of the mission is home: whatever is uploaded there, it reads back
//!   as the current home.

// Ground stations still send the legacy MISSION_ITEM and the *_INT frames that common.xml now
// marks deprecated (pymavlink's waypoint loader produces MISSION_ITEM): they must be accepted.
#![allow(deprecated)]

use cotiming_mav::dialect::cotiming::{
    MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_ITEM_DATA, MISSION_ITEM_INT_DATA,
    MISSION_REQUEST_INT_DATA, MavCmd, MavFrame, MavMessage, MavMissionResult, MavMissionType,
};
use cotiming_mav::fence::{MAX_INCLUSION_RADIUS_M, MAX_KEEP_OUT_RADIUS_M};

/// Item timeout and retries (the MAVLink mission protocol's defaults).
pub const ITEM_TIMEOUT: f64 = 0.25;
pub const RETRIES: u8 = 5;

/// Most items a list may hold.
pub const CAPACITY: [u16; 3] = [700, 100, 50];

/// Which list.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Mission = 0,
    Fence = 1,
    Rally = 2,
}

impl Kind {
    pub fn of(t: MavMissionType) -> Option<Kind> {
        match t {
            MavMissionType::MAV_MISSION_TYPE_MISSION => Some(Kind::Mission),
            MavMissionType::MAV_MISSION_TYPE_FENCE => Some(Kind::Fence),
            MavMissionType::MAV_MISSION_TYPE_RALLY => Some(Kind::Rally),
            _ => None,
        }
    }
    pub fn of_raw(t: u8) -> Option<Kind> {
        match t {
            0 => Some(Kind::Mission),
            1 => Some(Kind::Fence),
            2 => Some(Kind::Rally),
            _ => None,
        }
    }
    pub fn mav(self) -> MavMissionType {
        match self {
            Kind::Mission => MavMissionType::MAV_MISSION_TYPE_MISSION,
            Kind::Fence => MavMissionType::MAV_MISSION_TYPE_FENCE,
            Kind::Rally => MavMissionType::MAV_MISSION_TYPE_RALLY,
        }
    }
}

/// A peer on the link: whom to answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Peer {
    pub sysid: u8,
    pub compid: u8,
}

/// One stored item, as MISSION_ITEM_INT carries it (x, y in degrees * 1e7 for global frames).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Item {
    pub frame: MavFrame,
    pub command: MavCmd,
    pub current: u8,
    pub autocontinue: u8,
    pub params: [f32; 4],
    pub x: i32,
    pub y: i32,
    pub z: f32,
}

#[derive(Debug, Clone, PartialEq, Default)]
struct Store {
    items: Vec<Item>,
    id: u32,
}

#[derive(Debug, Clone, PartialEq)]
struct Upload {
    peer: Peer,
    count: u16,
    received: Vec<Item>,
    last_request: f64,
    retries: u8,
}

/// How the last upload of a list ended: the item that ended it and the answer given. The
/// uploader repeats that item when the answer is lost, and gets the same answer again (without
/// it, a lost final MISSION_ACK makes a complete upload look failed to the ground station).
#[derive(Debug, Clone, PartialEq)]
struct Ended {
    peer: Peer,
    seq: u16,
    ack: MavMessage,
}

/// Home, for item 0 of the mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Home {
    pub lat_e7: i32,
    pub lon_e7: i32,
    pub alt_m: f32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct MissionServer {
    sysid: u8,
    compid: u8,
    stores: [Store; 3],
    uploads: [Option<Upload>; 3],
    ended: [Option<Ended>; 3],
    next_id: u32,
    /// Final acknowledgements sent again for a repeated last item, for tests.
    pub acks_repeated: u32,
    /// Total accepted uploads, for status and tests.
    pub accepted: u32,
    /// Report the lists' opaque ids (MISSION_COUNT, MISSION_ACK); off, they read 0 as on
    /// ArduPilot.
    pub report_ids: bool,
}

/// Messages to send, each to a peer.
pub type Out = Vec<(Peer, MavMessage)>;

fn global(frame: MavFrame) -> bool {
    matches!(
        frame,
        MavFrame::MAV_FRAME_GLOBAL
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_INT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
    )
}

/// Whether `cmd` belongs in a list of `kind`, and why not.
fn check_item(kind: Kind, item: &Item) -> Result<(), MavMissionResult> {
    use MavCmd::*;
    use MavMissionResult::*;
    let nav = |c: MavCmd| {
        matches!(
            c,
            MAV_CMD_NAV_WAYPOINT
                | MAV_CMD_NAV_LOITER_UNLIM
                | MAV_CMD_NAV_LOITER_TURNS
                | MAV_CMD_NAV_LOITER_TIME
                | MAV_CMD_NAV_RETURN_TO_LAUNCH
                | MAV_CMD_NAV_LAND
                | MAV_CMD_NAV_TAKEOFF
                | MAV_CMD_NAV_LOITER_TO_ALT
                | MAV_CMD_NAV_DELAY
                | MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT
        )
    };
    let do_cmd = |c: MavCmd| {
        matches!(
            c,
            MAV_CMD_DO_JUMP
                | MAV_CMD_DO_CHANGE_SPEED
                | MAV_CMD_DO_SET_HOME
                | MAV_CMD_DO_LAND_START
                | MAV_CMD_CONDITION_DELAY
                | MAV_CMD_CONDITION_DISTANCE
                | MAV_CMD_DO_SET_RELAY
                | MAV_CMD_DO_SET_SERVO
                | MAV_CMD_DO_FENCE_ENABLE
                | MAV_CMD_DO_SET_ROI_LOCATION
                | MAV_CMD_DO_SET_ROI_NONE
        )
    };
    let allowed = match kind {
        Kind::Mission => nav(item.command) || do_cmd(item.command),
        Kind::Fence => matches!(
            item.command,
            MAV_CMD_NAV_FENCE_RETURN_POINT
                | MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
                | MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
                | MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
                | MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
        ),
        Kind::Rally => item.command == MAV_CMD_NAV_RALLY_POINT,
    };
    if !allowed {
        return Err(MAV_MISSION_UNSUPPORTED);
    }
    let positional =
        kind != Kind::Mission || nav(item.command) && item.command != MAV_CMD_NAV_RETURN_TO_LAUNCH;
    if positional {
        if !global(item.frame) {
            return Err(MAV_MISSION_UNSUPPORTED_FRAME);
        }
        if !(-900_000_000..=900_000_000).contains(&item.x) {
            return Err(MAV_MISSION_INVALID_PARAM5_X);
        }
        if !(-1_800_000_000..=1_800_000_000).contains(&item.y) {
            return Err(MAV_MISSION_INVALID_PARAM6_Y);
        }
        if !item.z.is_finite() {
            return Err(MAV_MISSION_INVALID_PARAM7);
        }
    }
    if kind == Kind::Fence {
        let p1 = item.params[0];
        let bad = match item.command {
            // The daemon's bounds (a radius of 1e30 is a mistake, not a threat).
            MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION => {
                !(p1 > 0.0 && (p1 as f64) < MAX_INCLUSION_RADIUS_M)
            }
            MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION => {
                !(p1 > 0.0 && (p1 as f64) < MAX_KEEP_OUT_RADIUS_M)
            }
            MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
            | MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION => {
                !(p1 >= 3.0 && p1.is_finite() && p1.fract() == 0.0)
            }
            _ => false,
        };
        if bad {
            return Err(MAV_MISSION_INVALID_PARAM1);
        }
    }
    Ok(())
}

impl MissionServer {
    pub fn new(sysid: u8, compid: u8) -> MissionServer {
        MissionServer {
            sysid,
            compid,
            stores: Default::default(),
            uploads: Default::default(),
            ended: Default::default(),
            next_id: 1,
            acks_repeated: 0,
            accepted: 0,
            report_ids: true,
        }
    }

    pub fn items(&self, kind: Kind) -> &[Item] {
        &self.stores[kind as usize].items
    }

    /// The list's opaque id as reported: it changes on every accepted upload or clear, 0 before
    /// any or when ids are not reported.
    pub fn id(&self, kind: Kind) -> u32 {
        if self.report_ids {
            self.stores[kind as usize].id
        } else {
            0
        }
    }

    /// Stores a list as an accepted upload would (tests that need a list without the protocol).
    #[cfg(test)]
    pub fn store(&mut self, kind: Kind, items: Vec<Item>) {
        let id = self.new_id();
        self.stores[kind as usize] = Store { items, id };
    }

    pub fn busy(&self, kind: Kind) -> bool {
        self.uploads[kind as usize].is_some()
    }

    fn ack(&self, to: Peer, kind: Kind, result: MavMissionResult) -> (Peer, MavMessage) {
        (
            to,
            MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                target_system: to.sysid,
                target_component: to.compid,
                mavtype: result,
                mission_type: kind.mav(),
                opaque_id: self.id(kind),
            }),
        )
    }

    fn request(&self, to: Peer, kind: Kind, seq: u16) -> (Peer, MavMessage) {
        (
            to,
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                target_system: to.sysid,
                target_component: to.compid,
                seq,
                mission_type: kind.mav(),
            }),
        )
    }

    fn new_id(&mut self) -> u32 {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1).max(1);
        id
    }

    /// Handles a mission-protocol message addressed to this vehicle.
    pub fn handle(&mut self, from: Peer, msg: &MavMessage, now: f64, home: Home) -> Out {
        match msg {
            MavMessage::MISSION_COUNT(m) => self.count(from, m, now),
            MavMessage::MISSION_ITEM_INT(m) => {
                let item = Item {
                    frame: m.frame,
                    command: m.command,
                    current: m.current,
                    autocontinue: m.autocontinue,
                    params: [m.param1, m.param2, m.param3, m.param4],
                    x: m.x,
                    y: m.y,
                    z: m.z,
                };
                self.item(from, m.mission_type, m.seq, item, now)
            }
            MavMessage::MISSION_ITEM(m) => {
                // Legacy float item: global coordinates to the integer form.
                let (x, y) = if global(m.frame) {
                    (
                        (m.x as f64 * 1e7).round() as i32,
                        (m.y as f64 * 1e7).round() as i32,
                    )
                } else {
                    (m.x as i32, m.y as i32)
                };
                let finite = m.x.is_finite() && m.y.is_finite();
                let item = Item {
                    frame: m.frame,
                    command: m.command,
                    current: m.current,
                    autocontinue: m.autocontinue,
                    params: [m.param1, m.param2, m.param3, m.param4],
                    x: if finite { x } else { i32::MAX },
                    y: if finite { y } else { i32::MAX },
                    z: m.z,
                };
                self.item(from, m.mission_type, m.seq, item, now)
            }
            MavMessage::MISSION_REQUEST_LIST(m) => match Kind::of(m.mission_type) {
                Some(kind) => {
                    let s = &self.stores[kind as usize];
                    vec![(
                        from,
                        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                            target_system: from.sysid,
                            target_component: from.compid,
                            count: s.items.len() as u16,
                            mission_type: kind.mav(),
                            opaque_id: if self.report_ids { s.id } else { 0 },
                        }),
                    )]
                }
                None => vec![self.ack(
                    from,
                    Kind::Mission,
                    MavMissionResult::MAV_MISSION_UNSUPPORTED,
                )],
            },
            MavMessage::MISSION_REQUEST_INT(m) => {
                self.send_item(from, m.mission_type, m.seq, true, home)
            }
            MavMessage::MISSION_REQUEST(m) => {
                self.send_item(from, m.mission_type, m.seq, false, home)
            }
            MavMessage::MISSION_CLEAR_ALL(m) => {
                let kinds: Vec<Kind> = match m.mission_type {
                    MavMissionType::MAV_MISSION_TYPE_ALL => {
                        vec![Kind::Mission, Kind::Fence, Kind::Rally]
                    }
                    t => Kind::of(t).into_iter().collect(),
                };
                let Some(&first) = kinds.first() else {
                    return vec![self.ack(
                        from,
                        Kind::Mission,
                        MavMissionResult::MAV_MISSION_UNSUPPORTED,
                    )];
                };
                for k in &kinds {
                    let id = self.new_id();
                    self.stores[*k as usize] = Store { items: vec![], id };
                    self.uploads[*k as usize] = None;
                    self.ended[*k as usize] = None;
                }
                vec![self.ack(from, first, MavMissionResult::MAV_MISSION_ACCEPTED)]
            }
            // The end of a download, or a peer's reply: nothing to do.
            MavMessage::MISSION_ACK(_) => vec![],
            _ => vec![],
        }
    }

    /// A mission item whose command the dialect does not know (from the raw frame).
    pub fn unknown_item(&mut self, from: Peer, mission_type: u8, seq: u16) -> Out {
        let Some(kind) = Kind::of_raw(mission_type) else {
            return vec![self.ack(
                from,
                Kind::Mission,
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
            )];
        };
        match &self.uploads[kind as usize] {
            Some(u) if u.peer == from && seq == u.received.len() as u16 => {
                self.uploads[kind as usize] = None;
                vec![self.ack(from, kind, MavMissionResult::MAV_MISSION_UNSUPPORTED)]
            }
            _ => vec![],
        }
    }

    fn count(&mut self, from: Peer, m: &MISSION_COUNT_DATA, now: f64) -> Out {
        let Some(kind) = Kind::of(m.mission_type) else {
            return vec![self.ack(
                from,
                Kind::Mission,
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
            )];
        };
        if let Some(u) = &self.uploads[kind as usize] {
            if u.peer != from {
                return vec![self.ack(from, kind, MavMissionResult::MAV_MISSION_DENIED)];
            }
        }
        self.ended[kind as usize] = None;
        if m.count == 0 {
            let id = self.new_id();
            self.stores[kind as usize] = Store { items: vec![], id };
            self.uploads[kind as usize] = None;
            self.accepted += 1;
            return vec![self.ack(from, kind, MavMissionResult::MAV_MISSION_ACCEPTED)];
        }
        if m.count > CAPACITY[kind as usize] {
            self.uploads[kind as usize] = None;
            return vec![self.ack(from, kind, MavMissionResult::MAV_MISSION_NO_SPACE)];
        }
        self.uploads[kind as usize] = Some(Upload {
            peer: from,
            count: m.count,
            received: Vec::with_capacity(m.count as usize),
            last_request: now,
            retries: 0,
        });
        vec![self.request(from, kind, 0)]
    }

    fn item(&mut self, from: Peer, t: MavMissionType, seq: u16, item: Item, now: f64) -> Out {
        let Some(kind) = Kind::of(t) else {
            return vec![self.ack(
                from,
                Kind::Mission,
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
            )];
        };
        let Some(u) = self.uploads[kind as usize].as_mut() else {
            // Not uploading: the item that ended the last upload, repeated because its answer
            // was lost, gets that answer again; anything else is a stray or late item.
            if let Some(e) = &self.ended[kind as usize] {
                if e.peer == from && e.seq == seq {
                    self.acks_repeated += 1;
                    return vec![(from, e.ack.clone())];
                }
            }
            return vec![];
        };
        if u.peer != from {
            return vec![];
        }
        let expected = u.received.len() as u16;
        if seq != expected {
            // Out of order: ask again for the one expected (a repeat of an earlier one is a
            // retransmission crossing our request; it needs no answer).
            if seq > expected {
                u.last_request = now;
                return vec![self.request(from, kind, expected)];
            }
            return vec![];
        }
        if let Err(code) = check_item(kind, &item) {
            self.uploads[kind as usize] = None;
            return self.end(from, kind, seq, code);
        }
        u.received.push(item);
        u.last_request = now;
        u.retries = 0;
        if u.received.len() < u.count as usize {
            let next = u.received.len() as u16;
            return vec![self.request(from, kind, next)];
        }
        let Some(done) = self.uploads[kind as usize].take() else {
            return vec![];
        };
        if kind == Kind::Fence {
            if let Err(code) = check_polygons(&done.received) {
                return self.end(from, kind, seq, code);
            }
        }
        let id = self.new_id();
        self.stores[kind as usize] = Store {
            items: done.received,
            id,
        };
        self.accepted += 1;
        self.end(from, kind, seq, MavMissionResult::MAV_MISSION_ACCEPTED)
    }

    /// Ends an upload at item `seq` with `result`, remembered for a repeat of that item.
    fn end(&mut self, from: Peer, kind: Kind, seq: u16, result: MavMissionResult) -> Out {
        let (to, ack) = self.ack(from, kind, result);
        self.ended[kind as usize] = Some(Ended {
            peer: from,
            seq,
            ack: ack.clone(),
        });
        vec![(to, ack)]
    }

    fn send_item(&self, from: Peer, t: MavMissionType, seq: u16, int: bool, home: Home) -> Out {
        let Some(kind) = Kind::of(t) else {
            return vec![self.ack(
                from,
                Kind::Mission,
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
            )];
        };
        let items = &self.stores[kind as usize].items;
        let Some(&stored) = items.get(seq as usize) else {
            return vec![self.ack(from, kind, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE)];
        };
        let it = if kind == Kind::Mission && seq == 0 {
            Item {
                frame: MavFrame::MAV_FRAME_GLOBAL_INT,
                command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                current: 0,
                autocontinue: 1,
                params: [0.0; 4],
                x: home.lat_e7,
                y: home.lon_e7,
                z: home.alt_m,
            }
        } else {
            stored
        };
        let msg = if int {
            MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                param1: it.params[0],
                param2: it.params[1],
                param3: it.params[2],
                param4: it.params[3],
                x: it.x,
                y: it.y,
                z: it.z,
                seq,
                command: it.command,
                target_system: from.sysid,
                target_component: from.compid,
                frame: it.frame,
                current: it.current,
                autocontinue: it.autocontinue,
                mission_type: kind.mav(),
            })
        } else {
            let g = global(it.frame);
            MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
                param1: it.params[0],
                param2: it.params[1],
                param3: it.params[2],
                param4: it.params[3],
                x: if g {
                    (it.x as f64 * 1e-7) as f32
                } else {
                    it.x as f32
                },
                y: if g {
                    (it.y as f64 * 1e-7) as f32
                } else {
                    it.y as f32
                },
                z: it.z,
                seq,
                command: it.command,
                target_system: from.sysid,
                target_component: from.compid,
                frame: it.frame,
                current: it.current,
                autocontinue: it.autocontinue,
                mission_type: kind.mav(),
            })
        };
        vec![(from, msg)]
    }

    /// Re-requests overdue items; gives an upload up after its retries.
    pub fn tick(&mut self, now: f64) -> Out {
        let mut out = Vec::new();
        for k in [Kind::Mission, Kind::Fence, Kind::Rally] {
            let Some(u) = self.uploads[k as usize].as_mut() else {
                continue;
            };
            if now - u.last_request < ITEM_TIMEOUT {
                continue;
            }
            let peer = u.peer;
            if u.retries >= RETRIES {
                self.uploads[k as usize] = None;
                out.push(self.ack(peer, k, MavMissionResult::MAV_MISSION_OPERATION_CANCELLED));
            } else {
                u.retries += 1;
                u.last_request = now;
                let seq = u.received.len() as u16;
                out.push(self.request(peer, k, seq));
            }
        }
        out
    }

    /// The component that answers.
    pub fn source(&self) -> (u8, u8) {
        (self.sysid, self.compid)
    }
}

/// Polygon fences are runs of vertices whose count (param1) they all agree on.
fn check_polygons(items: &[Item]) -> Result<(), MavMissionResult> {
    use MavCmd::*;
    let mut i = 0;
    while i < items.len() {
        let c = items[i].command;
        if matches!(
            c,
            MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION | MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        ) {
            let n = items[i].params[0] as usize;
            let run = &items[i..(i + n).min(items.len())];
            if run.len() != n
                || run
                    .iter()
                    .any(|it| it.command != c || it.params[0] as usize != n)
            {
                return Err(MavMissionResult::MAV_MISSION_INVALID_PARAM1);
            }
            i += n;
        } else {
            i += 1;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
