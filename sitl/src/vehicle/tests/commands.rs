//! Commands as ArduPlane takes them: GUIDED's heading and speed, its accept and deny rules,
//! unknown command ids, DO_REPOSITION and the minimum ground speed.

use super::*;

#[test]
fn heading_command_is_flown() {
    let mut v = vehicle();
    let out = send(
        &mut v,
        &cmd_int(
            MavCmd::MAV_CMD_GUIDED_CHANGE_HEADING,
            MavFrame::MAV_FRAME_GLOBAL,
            [0.0, 90.0, 5.0, 0.0],
            0.0,
        ),
    );
    assert_eq!(result(&out), Some(MavResult::MAV_RESULT_ACCEPTED));
    v.run(30.0);
    let course = v.aircraft.measurement().course.to_degrees();
    assert!((course - 90.0).abs() < 1.0, "course {course}");
    // param3 set the bank limit: atan(5 / g) is 27 degrees.
    assert!((v.aircraft.autopilot.roll_limit().to_degrees() - 27.0).abs() < 0.1);
}

#[test]
fn arduplane_accept_and_deny_rules() {
    let mut v = vehicle();
    use MavCmd::*;
    use MavResult::*;
    let g = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT;
    let cases = [
        (
            MAV_CMD_GUIDED_CHANGE_HEADING,
            [0.0, 360.0, 1.0, 0.0],
            0.0,
            MAV_RESULT_DENIED,
        ),
        (
            MAV_CMD_GUIDED_CHANGE_HEADING,
            [0.0, -1.0, 1.0, 0.0],
            0.0,
            MAV_RESULT_DENIED,
        ),
        (
            MAV_CMD_GUIDED_CHANGE_HEADING,
            [5.0, 10.0, 1.0, 0.0],
            0.0,
            MAV_RESULT_DENIED,
        ),
        (
            MAV_CMD_GUIDED_CHANGE_HEADING,
            [0.0, f32::NAN, 1.0, 0.0],
            0.0,
            MAV_RESULT_DENIED,
        ),
        (
            MAV_CMD_GUIDED_CHANGE_SPEED,
            [1.0, 25.0, 0.0, 0.0],
            0.0,
            MAV_RESULT_DENIED,
        ),
        (
            MAV_CMD_GUIDED_CHANGE_SPEED,
            [0.0, 50.0, 0.0, 0.0],
            0.0,
            MAV_RESULT_FAILED,
        ),
        (
            MAV_CMD_GUIDED_CHANGE_SPEED,
            [0.0, 28.0, 0.0, 0.0],
            0.0,
            MAV_RESULT_ACCEPTED,
        ),
        (
            MAV_CMD_GUIDED_CHANGE_ALTITUDE,
            [0.0; 4],
            0.0,
            MAV_RESULT_DENIED,
        ),
        (
            MAV_CMD_GUIDED_CHANGE_ALTITUDE,
            [0.0; 4],
            -1.0,
            MAV_RESULT_DENIED,
        ),
        (
            MAV_CMD_GUIDED_CHANGE_ALTITUDE,
            [0.0; 4],
            150.0,
            MAV_RESULT_ACCEPTED,
        ),
        (
            MAV_CMD_DO_SET_MODE,
            [0.0, 15.0, 0.0, 0.0],
            0.0,
            MAV_RESULT_DENIED,
        ),
        (
            MAV_CMD_DO_SET_MODE,
            [1.0, 10.0, 0.0, 0.0],
            0.0,
            MAV_RESULT_FAILED,
        ),
        (
            MAV_CMD_DO_SET_MODE,
            [1.0, 15.0, 0.0, 0.0],
            0.0,
            MAV_RESULT_ACCEPTED,
        ),
        (
            MAV_CMD_DO_CHANGE_SPEED,
            [0.0, 22.0, -1.0, 0.0],
            0.0,
            MAV_RESULT_ACCEPTED,
        ),
        (
            MAV_CMD_DO_CHANGE_SPEED,
            [0.0, 90.0, -1.0, 0.0],
            0.0,
            MAV_RESULT_FAILED,
        ),
        (MAV_CMD_NAV_LAND, [0.0; 4], 0.0, MAV_RESULT_UNSUPPORTED),
    ];
    for (cmd, p, z, want) in cases {
        let out = send(&mut v, &cmd_int(cmd, g, p, z));
        assert_eq!(result(&out), Some(want), "{cmd:?} {p:?} {z}");
    }
    // 22 m/s EAS, flown as true airspeed at the vehicle's 1,500 m.
    assert_eq!(v.eas_cmd, 22.0);
    v.step();
    let tas = 22.0 / cotiming_mav::atmosphere::eas_per_tas(1500.0);
    assert!((v.aircraft.commands.airspeed - tas).abs() < 1e-6);
    // Relative altitude 150 m above home (at the origin's height): 150 m above the origin.
    assert!((v.aircraft.commands.altitude - 150.0).abs() < 1e-6);
    // A frame the altitude command does not take.
    let out = send(
        &mut v,
        &cmd_int(
            MAV_CMD_GUIDED_CHANGE_ALTITUDE,
            MavFrame::MAV_FRAME_LOCAL_NED,
            [0.0; 4],
            50.0,
        ),
    );
    assert_eq!(result(&out), Some(MAV_RESULT_DENIED));
    // Out of GUIDED, the guided commands fail.
    send(
        &mut v,
        &cmd_int(MAV_CMD_DO_SET_MODE, g, [1.0, 7.0, 0.0, 0.0], 0.0),
    );
    assert_eq!(v.mode(), mode::CRUISE);
    let out = send(
        &mut v,
        &cmd_int(MAV_CMD_GUIDED_CHANGE_HEADING, g, [0.0, 10.0, 1.0, 0.0], 0.0),
    );
    assert_eq!(result(&out), Some(MAV_RESULT_FAILED));
    // COMMAND_LONG works too.
    send(
        &mut v,
        &cmd_int(MAV_CMD_DO_SET_MODE, g, [1.0, 15.0, 0.0, 0.0], 0.0),
    );
    let long = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: 0.0,
        param2: 26.0,
        command: MAV_CMD_GUIDED_CHANGE_SPEED,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    assert_eq!(result(&send(&mut v, &long)), Some(MAV_RESULT_ACCEPTED));
}

#[test]
fn unknown_command_ids_get_unsupported() {
    let mut v = vehicle();
    let mut bytes = encode(
        255,
        190,
        0,
        &cmd_int(
            MavCmd::MAV_CMD_DO_SET_MODE,
            MavFrame::MAV_FRAME_GLOBAL,
            [0.0; 4],
            0.0,
        ),
    );
    let len = bytes[1] as usize;
    bytes[10 + 28..10 + 30].copy_from_slice(&45999u16.to_le_bytes());
    let crc = mavlink_core::calculate_crc(
        &bytes[1..10 + len],
        <MavMessage as mavlink_core::Message>::extra_crc(75),
    );
    bytes[10 + len..12 + len].copy_from_slice(&crc.to_le_bytes());
    let f = frames(&bytes).remove(0).unwrap();
    let out = v.handle(GCS, &f, 0.0);
    assert_eq!(
        out,
        vec![(
            Dest::To(GCS),
            Reply::UnknownCommand {
                command: 45999,
                to: GCS
            }
        )]
    );
}

#[test]
fn reposition_flies_to_the_point_and_circles_it() {
    let mut v = vehicle();
    let out = send(
        &mut v,
        &cmd_int(
            MavCmd::MAV_CMD_DO_SET_MODE,
            MavFrame::MAV_FRAME_GLOBAL,
            [1.0, 12.0, 0.0, 0.0],
            0.0,
        ),
    );
    assert_eq!(result(&out), Some(MavResult::MAV_RESULT_ACCEPTED));
    // 1.5 km east of the origin, 150 m up.
    let frame = LocalFrame::new(Geodetic::new(40.0, -111.0, 1400.0).unwrap());
    let target = frame.to_geodetic([0.0, 1500.0, 0.0]);
    let repos = |flags: f32, radius: f32| {
        MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            param1: -1.0,
            param2: flags,
            param3: radius,
            x: (target.lat_deg * 1e7).round() as i32,
            y: (target.lon_deg * 1e7).round() as i32,
            z: 150.0,
            command: MavCmd::MAV_CMD_DO_REPOSITION,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            ..Default::default()
        })
    };
    assert_eq!(
        result(&send(&mut v, &repos(0.0, 0.0))),
        Some(MavResult::MAV_RESULT_FAILED)
    );
    assert_eq!(v.mode(), mode::LOITER);
    assert_eq!(
        result(&send(&mut v, &repos(1.0, 200.0))),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert_eq!(v.mode(), mode::GUIDED);
    v.run(240.0);
    let p = v.aircraft.state.pos;
    let d = (p.x * p.x + (p.y - 1500.0) * (p.y - 1500.0)).sqrt();
    assert!(
        (d - 200.0).abs() < 40.0,
        "circling at {d:.0} m from the point"
    );
    assert!((-p.z - 150.0).abs() < 10.0, "at {:.0} m", -p.z);
    // A course command ends the circle.
    let out = send(
        &mut v,
        &cmd_int(
            MavCmd::MAV_CMD_GUIDED_CHANGE_HEADING,
            MavFrame::MAV_FRAME_GLOBAL,
            [0.0, 0.0, 3.0, 0.0],
            0.0,
        ),
    );
    assert_eq!(result(&out), Some(MavResult::MAV_RESULT_ACCEPTED));
    v.run(60.0);
    let course = v.aircraft.measurement().course;
    assert!(
        cotiming_mav::geodesy::wrap_pi(course).abs() < 0.1,
        "course {course}"
    );
}

/// DO_CHANGE_SPEED type 1 is a least ground speed, as ArduPlane's: into a 10 m/s headwind
/// at 18 m/s airspeed the ground speed rises to the 15 m/s asked. Accepted outside GUIDED.
#[test]
fn ground_speed_request_is_a_minimum_ground_speed() {
    let mut v = Vehicle::new(
        1,
        Airframe::aerosonde(),
        Geodetic::new(40.0, -111.0, 1400.0).unwrap(),
        Start {
            north: 0.0,
            east: 0.0,
            altitude: 100.0,
            heading: 0.0,
            airspeed: 18.0,
        },
        Wind::new(crate::model::V3::new(-10.0, 0.0, 0.0), None, 0),
        &Design::default(),
        1_700_000_000_000_000,
        1.0,
    )
    .unwrap();
    let speed = |kind: f32, s: f32| {
        cmd_long(
            MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            [kind, s, -1.0, 0.0, 0.0, 0.0, 0.0],
        )
    };
    assert_eq!(
        result(&send(&mut v, &speed(0.0, 18.0))),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    v.run(30.0);
    let gs = |v: &Vehicle| {
        let u = v.aircraft.state.vel_ned();
        (u.x * u.x + u.y * u.y).sqrt()
    };
    assert!(gs(&v) < 10.0, "ground speed {:.1}", gs(&v));
    assert_eq!(
        result(&send(&mut v, &speed(1.0, 15.0))),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    v.run(60.0);
    assert!((gs(&v) - 15.0).abs() < 1.5, "ground speed {:.1}", gs(&v));
    send(
        &mut v,
        &cmd_int(
            MavCmd::MAV_CMD_DO_SET_MODE,
            MavFrame::MAV_FRAME_GLOBAL,
            [1.0, 12.0, 0.0, 0.0],
            0.0,
        ),
    );
    assert_eq!(
        result(&send(&mut v, &speed(1.0, 0.0))),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert_eq!(
        result(&send(&mut v, &speed(1.0, f32::NAN))),
        Some(MavResult::MAV_RESULT_FAILED)
    );
}
