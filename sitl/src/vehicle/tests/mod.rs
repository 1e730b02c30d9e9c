use super::params::PARAMS;
use super::*;
use cotiming_mav::frame::{encode, frames};

mod commands;

const GCS: Peer = Peer {
    sysid: 255,
    compid: 190,
};

fn vehicle() -> Vehicle {
    Vehicle::new(
        1,
        Airframe::aerosonde(),
        Geodetic::new(40.0, -111.0, 1400.0).unwrap(),
        Start {
            north: 0.0,
            east: 0.0,
            altitude: 100.0,
            heading: 0.0,
            airspeed: 25.0,
        },
        Wind::calm(),
        &Design::default(),
        1_700_000_000_000_000,
        1.0,
    )
    .unwrap()
}

fn frame(m: &MavMessage) -> Frame {
    frames(&encode(GCS.sysid, GCS.compid, 0, m))
        .remove(0)
        .unwrap()
}

fn cmd_int(command: MavCmd, frame_: MavFrame, p: [f32; 4], z: f32) -> MavMessage {
    MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        z,
        command,
        target_system: 1,
        target_component: 1,
        frame: frame_,
        ..Default::default()
    })
}

fn result(out: &Out) -> Option<MavResult> {
    out.iter().find_map(|(_, r)| match r {
        Reply::Msg(MavMessage::COMMAND_ACK(a)) => Some(a.result),
        _ => None,
    })
}

fn send(v: &mut Vehicle, m: &MavMessage) -> Out {
    v.handle(GCS, &frame(m), 0.0)
}

/// LOITER circles where it was entered, RTL flies home and circles there, each on a
/// circle the bank limit can hold; both answer as ArduPlane does.
#[test]
fn loiter_and_rtl_fly_circles() {
    let g = MavFrame::MAV_FRAME_GLOBAL;
    let mut v = vehicle();
    v.run(5.0);
    let entry = v.aircraft.state.pos;
    let out = send(
        &mut v,
        &cmd_int(MavCmd::MAV_CMD_DO_SET_MODE, g, [1.0, 12.0, 0.0, 0.0], 0.0),
    );
    assert_eq!(result(&out), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(v.mode(), mode::LOITER);
    // Guided setpoints are refused outside GUIDED.
    let out = send(
        &mut v,
        &cmd_int(
            MavCmd::MAV_CMD_GUIDED_CHANGE_HEADING,
            g,
            [0.0, 90.0, 1.0, 0.0],
            0.0,
        ),
    );
    assert_eq!(result(&out), Some(MavResult::MAV_RESULT_FAILED));
    v.run(120.0);
    // At 25 m/s and 30 degrees the tightest circle is 110 m: flown at 1.2 x, 132 m.
    let mut r = Vec::new();
    for _ in 0..60 {
        v.run(1.0);
        let p = v.aircraft.state.pos;
        r.push(((p.x - entry.x).powi(2) + (p.y - entry.y).powi(2)).sqrt());
    }
    let (lo, hi) = r
        .iter()
        .fold((f64::MAX, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    eprintln!("LOITER: {lo:.0} .. {hi:.0} m from where it was entered");
    assert!(lo > 110.0 && hi < 160.0, "{lo} {hi}");
    // RTL: home is at the start (0, 0).
    let mut w = vehicle();
    w.run(60.0);
    let out = send(
        &mut w,
        &cmd_int(MavCmd::MAV_CMD_DO_SET_MODE, g, [1.0, 11.0, 0.0, 0.0], 0.0),
    );
    assert_eq!(result(&out), Some(MavResult::MAV_RESULT_ACCEPTED));
    w.run(240.0);
    let p = w.aircraft.state.pos;
    let d = (p.x * p.x + p.y * p.y).sqrt();
    assert!(d < 160.0, "RTL: {d:.0} m from home");
    assert_eq!(w.mode(), mode::RTL);
}

#[test]
fn streams_run_at_their_rates_in_simulated_time() {
    let mut v = vehicle();
    let mut counts = std::collections::BTreeMap::<&str, usize>::new();
    // Steps 1..999 cover t in (0, 10): streams due at 0, 0.1, ... 9.9 and 0, 1, ... 9.
    for _ in 0..999 {
        v.step();
        for m in v.streams() {
            *counts
                .entry(mavlink_core::Message::message_name(&m))
                .or_default() += 1;
        }
    }
    // Ten simulated seconds: 10 of each 1 Hz stream, 100 of each 10 Hz stream.
    for n in ["HEARTBEAT", "SYS_STATUS", "SYSTEM_TIME", "MISSION_CURRENT"] {
        assert_eq!(counts[n], 10, "{n}");
    }
    for n in [
        "GLOBAL_POSITION_INT",
        "ATTITUDE",
        "VFR_HUD",
        "GPS_RAW_INT",
        "LOCAL_POSITION_NED",
    ] {
        assert_eq!(counts[n], 100, "{n}");
    }
}

fn interval(v: &mut Vehicle, id: f32, us: f32) -> Option<MavResult> {
    let m = cmd_int(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        MavFrame::MAV_FRAME_GLOBAL,
        [id, us, 0.0, 0.0],
        0.0,
    );
    result(&send(v, &m))
}

fn count(v: &mut Vehicle, steps: usize) -> std::collections::BTreeMap<&'static str, usize> {
    let mut counts = std::collections::BTreeMap::new();
    for _ in 0..steps {
        v.step();
        for m in v.streams() {
            *counts
                .entry(mavlink_core::Message::message_name(&m))
                .or_default() += 1;
        }
    }
    counts
}

#[test]
fn message_intervals_can_be_set_reset_and_read() {
    use MavResult::*;
    let mut v = vehicle();
    count(&mut v, 1);
    // 50 Hz position, attitude off, home position at 2 Hz (not a default stream).
    assert_eq!(interval(&mut v, 33.0, 20_000.0), Some(MAV_RESULT_ACCEPTED));
    assert_eq!(interval(&mut v, 30.0, -1.0), Some(MAV_RESULT_ACCEPTED));
    assert_eq!(
        interval(&mut v, 242.0, 500_000.0),
        Some(MAV_RESULT_ACCEPTED)
    );
    // 30 Hz does not divide the 100 Hz step: the average rate is still right.
    assert_eq!(interval(&mut v, 74.0, 33_333.0), Some(MAV_RESULT_ACCEPTED));
    // A new rate starts with a message at once, so ten seconds hold one extra.
    let c = count(&mut v, 1000);
    assert!((500..=501).contains(&c["GLOBAL_POSITION_INT"]), "{c:?}");
    assert!(!c.contains_key("ATTITUDE"));
    assert!((20..=21).contains(&c["HOME_POSITION"]), "{c:?}");
    assert!((299..=301).contains(&c["VFR_HUD"]), "{c:?}");
    assert_eq!(c["GPS_RAW_INT"], 100);
    assert_eq!(c["HEARTBEAT"], 10);
    // Faster than the physics is every step.
    assert_eq!(interval(&mut v, 32.0, 1.0), Some(MAV_RESULT_ACCEPTED));
    assert_eq!(count(&mut v, 100)["LOCAL_POSITION_NED"], 100);
    // 0 restores the default: 10 Hz for a default stream, off for the others.
    for id in [33.0, 30.0, 242.0, 32.0, 74.0] {
        assert_eq!(interval(&mut v, id, 0.0), Some(MAV_RESULT_ACCEPTED));
    }
    let c = count(&mut v, 1000);
    assert!((100..=101).contains(&c["GLOBAL_POSITION_INT"]), "{c:?}");
    assert!((100..=101).contains(&c["ATTITUDE"]), "{c:?}");
    assert!(!c.contains_key("HOME_POSITION"));
    // Refusals: the heartbeat cannot be stopped, bad numbers, messages it cannot send.
    assert_eq!(interval(&mut v, 0.0, -1.0), Some(MAV_RESULT_DENIED));
    assert_eq!(interval(&mut v, f32::NAN, 1e5), Some(MAV_RESULT_DENIED));
    assert_eq!(
        interval(&mut v, 33.0, f32::INFINITY),
        Some(MAV_RESULT_DENIED)
    );
    assert_eq!(interval(&mut v, 33.0, -5.0), Some(MAV_RESULT_DENIED));
    assert_eq!(interval(&mut v, 33.5, 1e5), Some(MAV_RESULT_DENIED));
    assert_eq!(interval(&mut v, 9999.0, 1e5), Some(MAV_RESULT_FAILED));
    // GET answers with MESSAGE_INTERVAL after the ACK.
    interval(&mut v, 30.0, -1.0);
    for (id, want) in [(33.0, 100_000), (30.0, -1), (242.0, -1), (9999.0, 0)] {
        let m = cmd_int(
            MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
            MavFrame::MAV_FRAME_GLOBAL,
            [id, 0.0, 0.0, 0.0],
            0.0,
        );
        assert_eq!(result(&send(&mut v, &m)), Some(MAV_RESULT_ACCEPTED));
        match &v.streams()[0] {
            MavMessage::MESSAGE_INTERVAL(mi) => {
                assert_eq!((mi.message_id as f32, mi.interval_us), (id, want))
            }
            other => panic!("{other:?}"),
        }
    }
}

#[test]
fn requested_messages_follow_their_ack() {
    let mut v = vehicle();
    let out = send(
        &mut v,
        &cmd_int(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            MavFrame::MAV_FRAME_GLOBAL,
            [148.0, 0.0, 0.0, 0.0],
            0.0,
        ),
    );
    assert_eq!(result(&out), Some(MavResult::MAV_RESULT_ACCEPTED));
    let next = v.streams();
    assert!(matches!(&next[0], MavMessage::AUTOPILOT_VERSION(a)
        if a.capabilities.contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE)));
    let out = send(
        &mut v,
        &cmd_int(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            MavFrame::MAV_FRAME_GLOBAL,
            [300.0, 0.0, 0.0, 0.0],
            0.0,
        ),
    );
    assert_eq!(result(&out), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert!(matches!(&v.streams()[0], MavMessage::PROTOCOL_VERSION(p) if p.version == 200));
    let out = send(
        &mut v,
        &cmd_int(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            MavFrame::MAV_FRAME_GLOBAL,
            [9999.0, 0.0, 0.0, 0.0],
            0.0,
        ),
    );
    assert_eq!(result(&out), Some(MavResult::MAV_RESULT_FAILED));
}

#[test]
fn parameters_refuse_bad_values_and_echo_the_old_one() {
    let mut v = vehicle();
    let set = |name: &str, value: f32| {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    };
    let value = |out: &Out| {
        out.iter().find_map(|(_, r)| match r {
            Reply::Msg(MavMessage::PARAM_VALUE(p)) => Some(p.param_value),
            _ => None,
        })
    };
    // An integer parameter keeps the integer (as AP_Param::set_float), typed INT16.
    let out = send(&mut v, &set("AIRSPEED_MAX", 32.6));
    assert_eq!(value(&out), Some(32.0));
    let kind = out.iter().find_map(|(_, r)| match r {
        Reply::Msg(MavMessage::PARAM_VALUE(p)) => Some(p.param_type),
        _ => None,
    });
    assert_eq!(kind, Some(MavParamType::MAV_PARAM_TYPE_INT16));
    assert_eq!(
        value(&send(&mut v, &set("AIRSPEED_MAX", 31.999_99))),
        Some(32.0)
    );
    let out = send(&mut v, &set("AIRSPEED_MAX", f32::NAN));
    assert_eq!(value(&out), Some(32.0));
    assert!(
        out.iter()
            .any(|(_, r)| matches!(r, Reply::Msg(MavMessage::STATUSTEXT(_))))
    );
    assert_eq!(value(&send(&mut v, &set("SYSID_THISMAV", 9.0))), Some(1.0));
    // Degenerate values a hostile client might send are refused, not flown.
    let roll = value(&send(&mut v, &set("ROLL_LIMIT_DEG", 30.0)));
    assert_eq!(value(&send(&mut v, &set("ROLL_LIMIT_DEG", 1e-45))), roll);
    assert_eq!(
        value(&send(&mut v, &set("WP_LOITER_RAD", 1e30))),
        Some(60.0)
    );
    let list = send(
        &mut v,
        &MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
        }),
    );
    assert_eq!(list.len(), PARAMS.len());
}

#[test]
fn position_is_geodetic_through_the_origin() {
    let mut v = vehicle();
    v.run(10.0);
    let g = v.position();
    let frame = LocalFrame::new(Geodetic::new(40.0, -111.0, 1400.0).unwrap());
    let ned = frame.to_ned(&g);
    let p = v.aircraft.state.pos;
    assert!(
        (ned[0] - p.x).abs() < 1e-6 && (ned[1] - p.y).abs() < 1e-6 && (ned[2] - p.z).abs() < 1e-6
    );
    assert!(p.x > 240.0, "flew north {}", p.x);
    if let MavMessage::GLOBAL_POSITION_INT(gp) = v.global_position_int(&v.kinematics()) {
        assert!(
            (gp.relative_alt - 100_000).abs() < 500,
            "{}",
            gp.relative_alt
        );
    }
}

fn cmd_long(command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    })
}

/// MISSION_SET_CURRENT is answered with MISSION_CURRENT (MAVSDK waits for it), a seq outside
/// the mission changes nothing; the command form is ACCEPTED or FAILED.
#[test]
fn mission_set_current_is_answered_with_mission_current() {
    let mut v = vehicle();
    let set = |seq: u16| {
        MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
            seq,
            target_system: 1,
            target_component: 1,
        })
    };
    // No mission: nothing becomes current, and the command fails.
    send(&mut v, &set(1));
    assert!(
        v.streams()
            .iter()
            .all(|m| !matches!(m, MavMessage::MISSION_CURRENT(c) if c.seq == 1))
    );
    let out = send(
        &mut v,
        &cmd_long(
            MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(result(&out), Some(MavResult::MAV_RESULT_FAILED));
    // Three items (home and two waypoints).
    let items = [0, 1, 2].map(|i| crate::mission::Item {
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        current: 0,
        autocontinue: 1,
        params: [0.0; 4],
        x: 400_000_000 + i * 1000,
        y: -1_110_000_000,
        z: 100.0,
    });
    v.missions.store(Kind::Mission, items.to_vec());
    send(&mut v, &set(2));
    let current: Vec<_> = v
        .streams()
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::MISSION_CURRENT(c) => Some((c.seq, c.total)),
            _ => None,
        })
        .collect();
    assert_eq!(current.first(), Some(&(2, 3)), "{current:?}");
    let out = send(
        &mut v,
        &cmd_long(
            MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(result(&out), Some(MavResult::MAV_RESULT_ACCEPTED));
}

/// The messages clients read to know what the vehicle is: EXTENDED_SYS_STATE in the air,
/// AUTOPILOT_VERSION as ArduPlane 4.7.0, the heartbeat's base flags as ArduPlane's.
#[test]
fn identity_messages_are_arduplanes() {
    let mut v = vehicle();
    let out = send(
        &mut v,
        &cmd_long(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [245.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(result(&out), Some(MavResult::MAV_RESULT_ACCEPTED));
    let m = v.streams().remove(0);
    assert!(
        matches!(&m, MavMessage::EXTENDED_SYS_STATE(e)
            if e.landed_state == MavLandedState::MAV_LANDED_STATE_IN_AIR),
        "{m:?}"
    );
    // Streamed at 1 Hz without asking.
    let n = count(&mut v, 1000);
    assert_eq!(n.get("EXTENDED_SYS_STATE"), n.get("HEARTBEAT"), "{n:?}");
    assert!(n.get("HEARTBEAT").is_some_and(|&k| k >= 9), "{n:?}");
    let MavMessage::AUTOPILOT_VERSION(a) = v.autopilot_version() else {
        panic!()
    };
    assert_eq!(a.flight_sw_version >> 8, 0x04_07_00);
    assert_eq!(&a.flight_custom_version, b"cotiming");
    let MavMessage::HEARTBEAT(h) = v.heartbeat() else {
        panic!()
    };
    use MavModeFlag as F;
    assert_eq!(
        h.base_mode,
        F::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | F::MAV_MODE_FLAG_SAFETY_ARMED
            | F::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            | F::MAV_MODE_FLAG_STABILIZE_ENABLED
            | F::MAV_MODE_FLAG_GUIDED_ENABLED
    );
}

/// The legacy SET_MODE as ArduPilot clients send it (base mode 1, the custom-mode flag)
/// changes the mode.
#[test]
fn set_mode_message_with_the_custom_flag_changes_mode() {
    let mut v = vehicle();
    let m = MavMessage::SET_MODE(SET_MODE_DATA {
        custom_mode: mode::LOITER,
        target_system: 1,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    });
    send(&mut v, &m);
    assert_eq!(v.mode(), mode::LOITER);
}

/// DO_REPOSITION flies to the point in GUIDED and circles it (from LOITER only with the
/// change-mode flag), as ArduPlane; a heading command afterwards takes over.
#[test]
fn a_signed_vehicle_signs_everything_and_takes_only_signed_frames() {
    use cotiming_mav::signing::{Check, Key, Signing};
    let key = Key::from_bytes([0x5a; 32]);
    let epoch = 1_700_000_000.0;
    let mut v = vehicle();
    let ping = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: 0,
        target_system: 1,
        target_component: 1,
        param_id: "".into(),
    });
    let unsigned = frame(&ping);
    assert!(v.admit(&unsigned), "no key: everything is taken");
    let plain = encode(1, 1, 0, &ping);
    assert_eq!(v.seal(plain.clone()), plain, "no key: nothing is signed");

    v.set_signing_key(Some(key.clone()));
    let mut gcs = Signing::new(key, 7, epoch);
    let signed = |gcs: &mut Signing, m: &MavMessage| {
        frames(&gcs.sign(0.0, &encode(GCS.sysid, GCS.compid, 0, m)))
            .remove(0)
            .unwrap()
    };
    assert!(!v.admit(&unsigned), "unsigned: dropped");
    let mut other = Signing::new(Key::from_bytes([0x5b; 32]), 7, epoch);
    assert!(!v.admit(&signed(&mut other, &ping)), "another key: dropped");
    let good = signed(&mut gcs, &ping);
    assert!(v.admit(&good));
    assert!(!v.admit(&good), "the same frame again: a replay, dropped");
    let radio = MavMessage::RADIO_STATUS(RADIO_STATUS_DATA::default());
    assert!(
        v.admit(&frame(&radio)),
        "RADIO_STATUS unsigned, as ArduPilot"
    );
    let r = v.signing().unwrap().rejected;
    assert_eq!((r.unsigned, r.bad_signature, r.replayed), (2, 1, 1));

    // What it sends is signed with the key: the ground station's check takes it.
    v.step();
    let out = v.streams();
    assert!(!out.is_empty());
    for m in out {
        let bytes = v.seal(encode(1, 1, 0, &m));
        assert_eq!(gcs.check(0.0, &bytes), Check::Good, "{m:?}");
    }

    // The key cannot be changed in flight, as ArduPilot refuses SETUP_SIGNING when armed.
    let setup = MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
        initial_timestamp: 0,
        target_system: 1,
        target_component: 1,
        secret_key: [0; 32],
    });
    let out = v.handle(GCS, &signed(&mut gcs, &setup), 0.0);
    let said = out.iter().any(|(_, r)| {
        matches!(r, Reply::Msg(MavMessage::STATUSTEXT(s))
            if s.text.to_str().unwrap_or("").contains("Won't setup signing when armed"))
    });
    assert!(said, "{out:?}");
    assert!(!v.admit(&unsigned), "still signed");
}
