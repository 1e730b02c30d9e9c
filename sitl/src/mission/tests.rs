use super::*;
use cotiming_mav::dialect::cotiming::*;

const MISSION: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;
const GCS: Peer = Peer {
    sysid: 255,
    compid: 190,
};
const OTHER: Peer = Peer {
    sysid: 1,
    compid: 191,
};
const HOME: Home = Home {
    lat_e7: 401000000,
    lon_e7: -1110000000,
    alt_m: 1400.0,
};

fn count(kind: MavMissionType, n: u16) -> MavMessage {
    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        target_system: 1,
        target_component: 1,
        count: n,
        mission_type: kind,
        opaque_id: 0,
    })
}

fn circle(seq: u16, radius: f32) -> MavMessage {
    MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        param1: radius,
        x: 401010000 + seq as i32 * 1000,
        y: -1110020000,
        seq,
        command: MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
        target_system: 1,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_GLOBAL_INT,
        mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        ..Default::default()
    })
}

fn waypoint(seq: u16) -> MavMessage {
    MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        x: 401000000 + seq as i32 * 500,
        y: -1110000000,
        z: 100.0,
        seq,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        target_system: 1,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mission_type: MISSION,
        autocontinue: 1,
        ..Default::default()
    })
}

fn ack_of(out: &Out) -> Option<MavMissionResult> {
    out.iter().find_map(|(_, m)| match m {
        MavMessage::MISSION_ACK(a) => Some(a.mavtype),
        _ => None,
    })
}

fn requested(out: &Out) -> Option<u16> {
    out.iter().find_map(|(_, m)| match m {
        MavMessage::MISSION_REQUEST_INT(r) => Some(r.seq),
        _ => None,
    })
}

#[test]
fn upload_download_and_clear_a_fence() {
    let mut s = MissionServer::new(1, 1);
    let out = s.handle(
        GCS,
        &count(MavMissionType::MAV_MISSION_TYPE_FENCE, 3),
        0.0,
        HOME,
    );
    assert_eq!(requested(&out), Some(0));
    for seq in 0..3 {
        let out = s.handle(GCS, &circle(seq, 150.0), 0.01 * seq as f64, HOME);
        if seq < 2 {
            assert_eq!(requested(&out), Some(seq + 1));
        } else {
            assert_eq!(ack_of(&out), Some(MavMissionResult::MAV_MISSION_ACCEPTED));
        }
    }
    assert_eq!(s.items(Kind::Fence).len(), 3);
    let id = s.id(Kind::Fence);
    assert_ne!(id, 0);
    // Download.
    let out = s.handle(
        GCS,
        &MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        }),
        1.0,
        HOME,
    );
    assert!(matches!(&out[0].1, MavMessage::MISSION_COUNT(c) if c.count == 3 && c.opaque_id == id));
    let out = s.handle(
        GCS,
        &MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            target_system: 1,
            target_component: 1,
            seq: 2,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        }),
        1.0,
        HOME,
    );
    assert!(
        matches!(&out[0].1, MavMessage::MISSION_ITEM_INT(i) if i.seq == 2 && i.param1 == 150.0)
    );
    // Clear: empty, new id.
    let out = s.handle(
        GCS,
        &MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        }),
        2.0,
        HOME,
    );
    assert_eq!(ack_of(&out), Some(MavMissionResult::MAV_MISSION_ACCEPTED));
    assert!(s.items(Kind::Fence).is_empty() && s.id(Kind::Fence) != id);
}

#[test]
fn a_bad_item_keeps_the_old_plan() {
    let mut s = MissionServer::new(1, 1);
    s.handle(
        GCS,
        &count(MavMissionType::MAV_MISSION_TYPE_FENCE, 1),
        0.0,
        HOME,
    );
    s.handle(GCS, &circle(0, 100.0), 0.0, HOME);
    let id = s.id(Kind::Fence);
    s.handle(
        GCS,
        &count(MavMissionType::MAV_MISSION_TYPE_FENCE, 2),
        1.0,
        HOME,
    );
    s.handle(GCS, &circle(0, 120.0), 1.0, HOME);
    let out = s.handle(GCS, &circle(1, -5.0), 1.0, HOME);
    assert_eq!(
        ack_of(&out),
        Some(MavMissionResult::MAV_MISSION_INVALID_PARAM1)
    );
    assert_eq!(s.items(Kind::Fence).len(), 1);
    assert_eq!(s.items(Kind::Fence)[0].params[0], 100.0);
    assert_eq!(s.id(Kind::Fence), id);
    // A waypoint in a fence list is unsupported.
    s.handle(
        GCS,
        &count(MavMissionType::MAV_MISSION_TYPE_FENCE, 1),
        2.0,
        HOME,
    );
    let mut wp = waypoint(0);
    if let MavMessage::MISSION_ITEM_INT(w) = &mut wp {
        w.mission_type = MavMissionType::MAV_MISSION_TYPE_FENCE;
    }
    assert_eq!(
        ack_of(&s.handle(GCS, &wp, 2.0, HOME)),
        Some(MavMissionResult::MAV_MISSION_UNSUPPORTED)
    );
    // An unknown command id (from the raw frame) too.
    s.handle(GCS, &count(MISSION, 2), 3.0, HOME);
    let out = s.unknown_item(GCS, 0, 0);
    assert_eq!(
        ack_of(&out),
        Some(MavMissionResult::MAV_MISSION_UNSUPPORTED)
    );
    assert!(!s.busy(Kind::Mission));
}

#[test]
fn absurd_circle_radii_are_refused_as_the_daemon_would() {
    for (radius, ok) in [
        (1e30, false),
        (1e5, false),
        (f32::NAN, false),
        (99_999.0, true),
    ] {
        let mut s = MissionServer::new(1, 1);
        s.handle(
            GCS,
            &count(MavMissionType::MAV_MISSION_TYPE_FENCE, 1),
            0.0,
            HOME,
        );
        let out = s.handle(GCS, &circle(0, radius), 0.0, HOME);
        let want = if ok {
            MavMissionResult::MAV_MISSION_ACCEPTED
        } else {
            MavMissionResult::MAV_MISSION_INVALID_PARAM1
        };
        assert_eq!(ack_of(&out), Some(want), "radius {radius}");
        assert_eq!(s.items(Kind::Fence).len(), usize::from(ok));
    }
}

#[test]
fn a_repeated_last_item_gets_its_answer_again() {
    let mut s = MissionServer::new(1, 1);
    let fence = MavMissionType::MAV_MISSION_TYPE_FENCE;
    s.handle(GCS, &count(fence, 2), 0.0, HOME);
    s.handle(GCS, &circle(0, 100.0), 0.0, HOME);
    let first = s.handle(GCS, &circle(1, 100.0), 0.0, HOME);
    assert_eq!(ack_of(&first), Some(MavMissionResult::MAV_MISSION_ACCEPTED));
    let id = s.id(Kind::Fence);
    // The ACK was lost: the ground station sends the last item again, and again.
    for t in [0.3, 0.6] {
        let again = s.handle(GCS, &circle(1, 100.0), t, HOME);
        assert_eq!(again, first, "the same answer, same id");
    }
    assert_eq!((s.id(Kind::Fence), s.accepted, s.acks_repeated), (id, 1, 2));
    // An earlier item, another peer or another list gets nothing.
    assert!(s.handle(GCS, &circle(0, 100.0), 0.7, HOME).is_empty());
    let other = Peer {
        sysid: 200,
        compid: 1,
    };
    assert!(s.handle(other, &circle(1, 100.0), 0.7, HOME).is_empty());
    assert!(s.handle(GCS, &waypoint(1), 0.7, HOME).is_empty());
    // A refusal is repeated too (it ended the upload at item 0).
    s.handle(GCS, &count(fence, 2), 1.0, HOME);
    let no = s.handle(GCS, &circle(0, -1.0), 1.0, HOME);
    assert_eq!(
        ack_of(&no),
        Some(MavMissionResult::MAV_MISSION_INVALID_PARAM1)
    );
    assert_eq!(s.handle(GCS, &circle(0, -1.0), 1.3, HOME), no);
    // A new upload forgets the old ending.
    s.handle(GCS, &count(fence, 3), 2.0, HOME);
    assert_eq!(
        requested(&s.handle(GCS, &circle(0, 1.0), 2.0, HOME)),
        Some(1)
    );
    s.handle(GCS, &circle(1, 1.0), 2.0, HOME);
    let done = s.handle(GCS, &circle(2, 1.0), 2.0, HOME);
    assert_eq!(ack_of(&done), Some(MavMissionResult::MAV_MISSION_ACCEPTED));
    let clear = MISSION_CLEAR_ALL_DATA {
        mission_type: fence,
        ..Default::default()
    };
    s.handle(GCS, &MavMessage::MISSION_CLEAR_ALL(clear), 2.1, HOME);
    assert!(
        s.handle(GCS, &circle(2, 1.0), 2.2, HOME).is_empty(),
        "cleared since"
    );
}

#[test]
fn out_of_order_items_are_re_requested_and_timeouts_retried() {
    let mut s = MissionServer::new(1, 1);
    s.handle(GCS, &count(MISSION, 3), 0.0, HOME);
    s.handle(GCS, &waypoint(0), 0.0, HOME);
    assert_eq!(requested(&s.handle(GCS, &waypoint(2), 0.01, HOME)), Some(1));
    assert!(
        s.handle(GCS, &waypoint(0), 0.02, HOME).is_empty(),
        "a repeat needs no answer"
    );
    // Silence: re-requested every 250 ms, five times, then cancelled.
    let mut t = 0.01;
    for _ in 0..5 {
        t += ITEM_TIMEOUT + 0.001;
        assert_eq!(requested(&s.tick(t)), Some(1));
    }
    t += ITEM_TIMEOUT + 0.001;
    assert_eq!(
        ack_of(&s.tick(t)),
        Some(MavMissionResult::MAV_MISSION_OPERATION_CANCELLED)
    );
    assert!(!s.busy(Kind::Mission) && s.items(Kind::Mission).is_empty());
}

#[test]
fn another_peer_is_refused_while_one_uploads() {
    let mut s = MissionServer::new(1, 1);
    s.handle(GCS, &count(MISSION, 2), 0.0, HOME);
    let out = s.handle(OTHER, &count(MISSION, 2), 0.0, HOME);
    assert_eq!(ack_of(&out), Some(MavMissionResult::MAV_MISSION_DENIED));
    // Its items are ignored; the first peer finishes.
    assert!(s.handle(OTHER, &waypoint(0), 0.0, HOME).is_empty());
    s.handle(GCS, &waypoint(0), 0.0, HOME);
    let out = s.handle(GCS, &waypoint(1), 0.0, HOME);
    assert_eq!(ack_of(&out), Some(MavMissionResult::MAV_MISSION_ACCEPTED));
}

#[test]
fn item_zero_reads_back_as_home_and_capacity_is_enforced() {
    let mut s = MissionServer::new(1, 1);
    s.handle(GCS, &count(MISSION, 2), 0.0, HOME);
    s.handle(GCS, &waypoint(0), 0.0, HOME);
    s.handle(GCS, &waypoint(1), 0.0, HOME);
    let out = s.handle(
        GCS,
        &MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            target_system: 1,
            target_component: 1,
            seq: 0,
            mission_type: MISSION,
        }),
        1.0,
        HOME,
    );
    assert!(
        matches!(&out[0].1, MavMessage::MISSION_ITEM_INT(i) if i.x == HOME.lat_e7 && i.z == 1400.0)
    );
    let out = s.handle(
        GCS,
        &count(MavMissionType::MAV_MISSION_TYPE_RALLY, 51),
        1.0,
        HOME,
    );
    assert_eq!(ack_of(&out), Some(MavMissionResult::MAV_MISSION_NO_SPACE));
    let out = s.handle(
        GCS,
        &MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            target_system: 1,
            target_component: 1,
            seq: 9,
            mission_type: MISSION,
        }),
        1.0,
        HOME,
    );
    assert_eq!(
        ack_of(&out),
        Some(MavMissionResult::MAV_MISSION_INVALID_SEQUENCE)
    );
}

#[test]
fn polygon_vertex_counts_must_agree() {
    let mut s = MissionServer::new(1, 1);
    let vertex = |seq: u16, n: f32| {
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: n,
            x: 401000000 + seq as i32 * 1000,
            y: -1110000000 + (seq as i32 % 2) * 1000,
            seq,
            command: MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            frame: MavFrame::MAV_FRAME_GLOBAL_INT,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            ..Default::default()
        })
    };
    s.handle(
        GCS,
        &count(MavMissionType::MAV_MISSION_TYPE_FENCE, 3),
        0.0,
        HOME,
    );
    s.handle(GCS, &vertex(0, 4.0), 0.0, HOME);
    s.handle(GCS, &vertex(1, 4.0), 0.0, HOME);
    let out = s.handle(GCS, &vertex(2, 4.0), 0.0, HOME);
    assert_eq!(
        ack_of(&out),
        Some(MavMissionResult::MAV_MISSION_INVALID_PARAM1)
    );
    assert!(s.items(Kind::Fence).is_empty());
}
