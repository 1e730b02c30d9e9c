//! The flight machine with stepped time and synthetic inputs: telemetry made up along the
//! reference (or off it), stores built from items, planning jobs run at once.

use super::*;
use crate::daemon::config::Airframe;
use cotiming_core::geom::unit;
use cotiming_mav::frame::{encode, frames};
use cotiming_mav::geodesy::Geodetic;

const T0: VehicleTime = VehicleTime(1_800_000_000.0);

fn frame() -> LocalFrame {
    LocalFrame::new(Geodetic::new(40.2338, -111.6585, 1387.0).unwrap())
}

fn flight(params: &[(&str, f32)]) -> Flight {
    let mut p = CoopParams::default();
    // "COOP_TEAM" here is the roster as the mask it once was (bit i-1 for id i).
    let mut roster = Members::one(1);
    for (k, v) in params {
        if *k == "COOP_TEAM" {
            let m = *v as u32;
            roster = (1..=32u8).filter(|i| m & (1 << (i - 1)) != 0).collect();
            continue;
        }
        p.set(k, *v).unwrap();
    }
    Flight::new(
        FlightConfig {
            system_id: 1,
            roster,
            incarnation: 1,
            airframe: Airframe {
                airspeed_min: 15.0,
                airspeed_max: 35.0,
                roll_limit: 30f64.to_radians(),
            },
            frame: frame(),
            geojson: true,
        },
        p,
        None,
    )
}

#[allow(deprecated)]
fn item(seq: u16, command: MavCmd, p1: f32, at: V2, z: f32) -> MISSION_ITEM_INT_DATA {
    let g = frame().to_geodetic([at.x, at.y, 0.0]);
    MISSION_ITEM_INT_DATA {
        seq,
        command,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        param1: p1,
        x: (g.lat_deg * 1e7).round() as i32,
        y: (g.lon_deg * 1e7).round() as i32,
        z,
        ..Default::default()
    }
}

/// A target 2 km north-east, three threats with 60 m keep-outs.
fn stores() -> Arc<Stores> {
    let wp = MavCmd::MAV_CMD_NAV_WAYPOINT;
    let circle = MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION;
    Arc::new(Stores {
        mission: vec![
            item(0, wp, 0.0, V2::zeros(), 0.0),
            item(1, wp, 0.0, V2::new(2000.0, 1500.0), 100.0),
        ],
        fence: vec![
            item(0, circle, 60.0, V2::new(600.0, 900.0), 0.0),
            item(1, circle, 60.0, V2::new(1300.0, 700.0), 0.0),
            item(2, circle, 60.0, V2::new(1000.0, 1500.0), 0.0),
        ],
        mission_id: 1,
        fence_id: 1,
        skip_home: true,
        polled: false,
    })
}

fn tel(t: VehicleTime, pos: V2, heading: f64, absolute: bool) -> Telemetry {
    Telemetry {
        m: Measured {
            t,
            pos,
            vel: unit(heading) * 25.0,
            yaw: heading,
            airspeed: 25.0,
        },
        boot_ms: ((t - T0) * 1e3) as u32,
        clock_offset: if absolute { T0.secs() } else { 0.0 },
        absolute,
        mode: Some(GUIDED),
        eas_per_tas: 1.0,
        wind: None,
    }
}

fn start_frame() -> Frame {
    let m = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_MISSION_START,
        target_system: 1,
        target_component: 191,
        ..Default::default()
    });
    frames(&encode(255, 190, 0, &m)).remove(0).unwrap()
}

fn start(f: &mut Flight, now: WallTime) -> Vec<Out> {
    let fr = start_frame();
    let msg = fr.parse().ok();
    f.on_command(now, &fr, msg.as_ref())
}

fn ack_of(out: &[Out]) -> Option<MavResult> {
    out.iter().find_map(|o| match o {
        Out::Autopilot(MavMessage::COMMAND_ACK(a))
            if a.command == MavCmd::MAV_CMD_MISSION_START =>
        {
            Some(a.result)
        }
        _ => None,
    })
}

fn texts(out: &[Out]) -> Vec<String> {
    out.iter()
        .filter_map(|o| match o {
            Out::Say(_, t) => Some(t.clone()),
            _ => None,
        })
        .collect()
}

fn jobs(out: &[Out]) -> Vec<PlanJob> {
    out.iter()
        .filter_map(|o| match o {
            Out::Plan(j) => Some((**j).clone()),
            _ => None,
        })
        .collect()
}

/// Runs every planning job at once (results back at `now`), until none is left.
fn settle(f: &mut Flight, now: WallTime, mut out: Vec<Out>) -> Vec<Out> {
    let mut all = Vec::new();
    loop {
        let js = jobs(&out);
        all.extend(out);
        if js.is_empty() {
            return all;
        }
        out = Vec::new();
        for j in js {
            out.extend(f.on_planned(now, j.id, j.run()));
        }
    }
}

fn ready(f: &mut Flight, t: VehicleTime, absolute: bool) {
    f.on_telemetry(WallTime(0.0), tel(t, V2::zeros(), 0.0, absolute));
    f.on_stores(WallTime(0.0), stores());
    f.on_in_sync(WallTime(0.0), true);
}

#[test]
fn mission_start_is_refused_until_ready_and_a_repeat_changes_nothing() {
    let mut f = flight(&[("COOP_TEAM", 3.0)]);
    assert_eq!(
        ack_of(&start(&mut f, WallTime(0.0))),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    );
    f.on_telemetry(WallTime(0.0), tel(T0, V2::zeros(), 0.0, false));
    let out = start(&mut f, WallTime(0.0));
    assert_eq!(
        ack_of(&out),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    );
    assert!(texts(&out)[0].contains("downloading"));
    f.on_stores(WallTime(0.0), stores());
    f.on_in_sync(WallTime(0.0), true);
    // A team needs an absolute clock: SYSTEM_TIME without unix time is refused, and said.
    let out = start(&mut f, WallTime(0.0));
    assert_eq!(ack_of(&out), Some(MavResult::MAV_RESULT_DENIED));
    assert!(
        texts(&out)[0].contains("no absolute clock"),
        "{:?}",
        texts(&out)
    );
    assert!(jobs(&out).is_empty());
    f.on_telemetry(WallTime(0.1), tel(T0 + 0.1, V2::zeros(), 0.0, true));
    let out = start(&mut f, WallTime(0.1));
    assert_eq!(ack_of(&out), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(jobs(&out).len(), 1, "planning starts");
    // Again (a ground station repeating a lost ACK): accepted, nothing re-planned.
    let again = start(&mut f, WallTime(0.2));
    assert_eq!(ack_of(&again), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert!(jobs(&again).is_empty());
    assert!(texts(&again)[0].contains("already in progress"));
}

#[test]
fn a_solo_mission_plans_agrees_and_flies_from_the_lead_point() {
    let mut f = flight(&[]);
    ready(&mut f, T0, true);
    let first_out = start(&mut f, WallTime(0.0));
    let out = settle(&mut f, WallTime(0.0), first_out);
    assert_eq!(ack_of(&out), Some(MavResult::MAV_RESULT_ACCEPTED));
    let t = texts(&out);
    assert!(t.iter().any(|x| x.starts_with("planned 1:")), "{t:?}");
    let plan = f.pilot().latest().unwrap().plan.clone();
    // The plan starts on the held straight, REPLAN_LEAD_S ahead, heading north at 25 m/s.
    assert!(
        (plan.t0 - (T0 + REPLAN_LEAD_S)).abs() < 1e-3,
        "{}",
        plan.t0 - T0
    );
    assert!((plan.path.sample(0.0).pos - V2::new(25.0 * REPLAN_LEAD_S, 0.0)).norm() < 0.1);
    assert_eq!(
        (plan.mission, plan.round, plan.members),
        (1, 1, Members::one(1))
    );
    // GUIDED, the altitude, then setpoints; the state file and the GeoJSON written.
    assert!(out.iter().any(|o| matches!(o, Out::Autopilot(MavMessage::COMMAND_LONG(c)) if c.command == MavCmd::MAV_CMD_DO_SET_MODE)));
    assert!(out.iter().any(|o| matches!(o, Out::Autopilot(MavMessage::COMMAND_INT(c)) if c.command == MavCmd::MAV_CMD_GUIDED_CHANGE_HEADING)));
    assert!(
        out.iter()
            .any(|o| matches!(o, Out::SaveState(s) if s.contains("\"round\":1")))
    );
    assert!(out.iter().any(|o| matches!(o, Out::SaveGeoJson(_))));
    assert!(
        !out.iter().any(|o| matches!(o, Out::Team(..))),
        "a team of one says nothing on the team link"
    );
    assert_eq!(f.state(), CoopState::COOP_STATE_FLYING);
}

/// COOP_TS_MIN bounds Ts, not the arrival; COOP_DELTA moves the window, not the time.
#[test]
fn ts_min_bounds_ts_and_delta_opens_the_window_later() {
    let mut f = flight(&[("COOP_TS_MIN", 270.0), ("COOP_DELTA", 40.0)]);
    ready(&mut f, T0, true);
    let first_out = start(&mut f, WallTime(0.0));
    settle(&mut f, WallTime(0.0), first_out);
    let plan = f.pilot().latest().unwrap().plan.clone();
    assert!(
        plan.ts >= T0 + 270.0 - 1e-6,
        "Ts {:.2} s after the start",
        plan.ts - T0
    );
    assert!((plan.arrival - (plan.ts + 40.0)).abs() < 1e-3);
    assert!(plan.arrival >= T0 + 310.0 - 1e-3);
}

/// A planning result that comes after its plan's start is not flown: the round is planned
/// again with more lead, and said.
#[test]
fn an_agreement_too_late_for_its_start_is_not_flown() {
    let mut f = flight(&[]);
    ready(&mut f, T0, true);
    let out = start(&mut f, WallTime(0.0));
    let j = jobs(&out).remove(0);
    // The vehicle's clock runs on 5 s before the result is in.
    f.on_telemetry(WallTime(0.0), tel(T0 + 5.0, V2::new(125.0, 0.0), 0.0, true));
    let out = f.on_planned(WallTime(0.0), j.id, j.run());
    let t = texts(&out);
    assert!(
        t.iter().any(|x| x.contains("re-agreeing with more lead")),
        "{t:?}"
    );
    assert!(!t.iter().any(|x| x.starts_with("planned")));
    let j2 = jobs(&out).remove(0);
    assert!(
        j2.start.t - (T0 + 5.0) >= 2.0 * REPLAN_LEAD_S - 1e-9,
        "lead {}",
        j2.start.t - T0 - 5.0
    );
    let first_out = f.on_planned(WallTime(0.0), j2.id, j2.run());
    let out = settle(&mut f, WallTime(0.0), first_out);
    assert!(texts(&out).iter().any(|x| x.starts_with("planned 1:")));
}

/// Telemetry along the reference, lagging by `lag` seconds.
fn along(f: &Flight, t: VehicleTime, lag: f64) -> Telemetry {
    let p = &f.pilot().latest().unwrap().plan;
    let r = p
        .path
        .sample((t - lag - p.t0).clamp(0.0, p.path.duration()));
    tel(t, r.pos, r.heading, true)
}

#[test]
fn falling_behind_beyond_the_speed_range_makes_the_team_re_agree() {
    let mut f = flight(&[]);
    ready(&mut f, T0, true);
    let first_out = start(&mut f, WallTime(0.0));
    settle(&mut f, WallTime(0.0), first_out);
    let plan = f.pilot().latest().unwrap().plan.clone();
    let t_start = plan.t0;
    // On time for 20 s: nothing happens.
    let mut t = t_start;
    while t < t_start + 20.0 {
        let out = f.on_telemetry(WallTime(0.0), along(&f, t, 0.0));
        assert!(jobs(&out).is_empty());
        t += 0.1;
    }
    // Then held up (a gale, say): the aircraft makes no progress. Once the rest of the path
    // could not be flown in time within the speed range, and for a few seconds, a new round
    // from where it really is.
    let stuck = along(&f, t, 0.0);
    let t_stuck = t;
    let mut new_job = None;
    while t < t_start + 300.0 && new_job.is_none() {
        let mut m = stuck;
        m.m.t = t;
        let out = f.on_telemetry(WallTime(0.0), m);
        if let Some(j) = jobs(&out).pop() {
            assert!(
                texts(&out).iter().any(|x| x.contains("behind the plan")),
                "{:?}",
                texts(&out)
            );
            new_job = Some((t, j));
        }
        t += 0.1;
    }
    let (when, j) = new_job.expect("re-agreed");
    // Not before it was really out of reach: the speed the rest would need was above
    // COOP_V_MAX (28) + 0.5 for BEHIND_FOR_S.
    let need = |t: VehicleTime| plan.speed + plan.speed * (t - t_stuck) / (plan.arrival - t);
    assert!(
        need(when - BEHIND_FOR_S + 0.2) > 28.5,
        "{}",
        need(when - BEHIND_FOR_S)
    );
    // ...and not long after (the tracker measures the error along the reference's heading,
    // which on a curved path is less than the distance along it).
    assert!(need(when - 60.0) < 28.5, "{}", need(when - 60.0));
    // The new plan starts from where the aircraft is, held straight ahead.
    assert!((j.start.pos - stuck.m.pos).norm() < 25.0 * (j.start.t - when) + 1.0);
}

/// A re-agreement whose planning fails (here: no path from the hold) leaves the UAV on the
/// last good plan, not on the hold and not out of the mission; it tries again later.
#[test]
fn a_failed_re_agreement_goes_back_to_the_last_good_plan() {
    let mut f = flight(&[]);
    ready(&mut f, T0, true);
    let first_out = start(&mut f, WallTime(0.0));
    settle(&mut f, WallTime(0.0), first_out);
    let plan = f.pilot().latest().unwrap().clone();
    assert!(!plan.hold);
    let mut t = plan.plan.t0;
    let stuck = along(&f, t + 20.0, 0.0);
    let mut job = None;
    while t < plan.plan.t0 + 300.0 && job.is_none() {
        let mut m = stuck;
        m.m.t = t + 20.0;
        job = jobs(&f.on_telemetry(WallTime(0.0), m)).pop();
        t += 0.1;
    }
    let j = job.expect("re-agreed");
    assert!(f.pilot().latest().unwrap().hold, "held for the round");
    let why = cotiming_core::wpp::WppError::BadParams("no walk can be flown (a test)");
    let out = f.on_planned(WallTime(0.0), j.id, Err(PlanningError::Wpp(why)));
    let said = texts(&out);
    assert!(
        said.iter()
            .any(|x| x.contains(&format!("back to plan {}", plan.id))),
        "{said:?}"
    );
    assert!(
        !said.iter().any(|x| x.contains("mission not started")),
        "{said:?}"
    );
    let now = f.pilot().latest().unwrap();
    assert!(!now.hold && now.id == plan.id && f.pilot().progress() == Progress::Flying);
    assert!(f.in_mission());
}

/// A path search that stopped at its walk cap is said (as `cotiming plan` notes it), and its
/// paths are still offered; a complete one is not mentioned.
#[test]
fn a_truncated_path_search_is_said() {
    for truncated in [false, true] {
        let mut f = flight(&[]);
        ready(&mut f, T0, true);
        let out = start(&mut f, WallTime(0.0));
        let j = jobs(&out).pop().expect("a planning job");
        let mut c = j.run().expect("paths");
        c.truncated = truncated;
        let said = texts(&f.on_planned(WallTime(0.0), j.id, Ok(c)));
        let warned = said.iter().any(|x| x.contains("stopped at its cap"));
        assert_eq!(warned, truncated, "{said:?}");
    }
}

#[test]
fn someone_else_changing_the_mode_pauses_the_mission_and_leaves_the_team() {
    let mut f = flight(&[]);
    ready(&mut f, T0, true);
    let first_out = start(&mut f, WallTime(0.0));
    settle(&mut f, WallTime(0.0), first_out);
    let t0 = f.pilot().latest().unwrap().plan.t0;
    for k in 0..20 {
        f.on_telemetry(WallTime(0.0), along(&f, t0 + 0.1 * k as f64, 0.0));
    }
    let mut m = along(&f, t0 + 2.0, 0.0);
    m.mode = Some(10); // AUTO
    let out = f.on_telemetry(WallTime(0.0), m);
    assert!(texts(&out).iter().any(|x| x.contains("mission paused")));
    assert_eq!(f.state(), CoopState::COOP_STATE_PAUSED);
    assert_eq!(f.team().mission(), 0);
    // Told again, it starts anew.
    let first_out = start(&mut f, WallTime(0.0));
    let out = settle(&mut f, WallTime(0.0), first_out);
    assert_eq!(ack_of(&out), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert!(
        texts(&out)
            .iter()
            .any(|x| x.starts_with("replanned") || x.starts_with("planned"))
    );
}

/// Started from LOITER (the vehicle was in GUIDED before, then an operator loitered it): a
/// report of LOITER already on its way when the daemon asks for GUIDED is not someone else
/// taking the vehicle back. Only leaving GUIDED after the vehicle reported it is.
#[test]
fn the_mode_reported_before_guided_took_effect_does_not_pause_the_mission() {
    let not_paused = |out: &[Out]| {
        let said = texts(out);
        assert!(
            !said.iter().any(|x| x.contains("mission paused")),
            "{said:?}"
        );
    };
    let mut f = flight(&[]);
    ready(&mut f, T0, true);
    let mut loiter = tel(T0 + 0.1, V2::zeros(), 0.0, true);
    loiter.mode = Some(12);
    f.on_telemetry(WallTime(0.0), loiter);
    // Holding while the plan is made, then flying it: LOITER still reported both times.
    let first_out = start(&mut f, WallTime(0.0));
    let mut late = tel(T0 + 0.2, V2::zeros(), 0.0, true);
    late.mode = Some(12);
    let out = f.on_telemetry(WallTime(0.0), late);
    not_paused(&out);
    settle(&mut f, WallTime(0.0), first_out);
    let t0 = f.pilot().latest().unwrap().plan.t0;
    let mut late = along(&f, t0, 0.0);
    late.mode = Some(12);
    let out = f.on_telemetry(WallTime(0.0), late);
    not_paused(&out);
    assert_eq!(f.state(), CoopState::COOP_STATE_FLYING);
    f.on_telemetry(WallTime(0.0), along(&f, t0 + 0.1, 0.0));
    let mut m = along(&f, t0 + 0.2, 0.0);
    m.mode = Some(12);
    let out = f.on_telemetry(WallTime(0.0), m);
    assert!(texts(&out).iter().any(|x| x.contains("mission paused")));
}

/// A fence change in flight re-plans around the new circle once the stores are in step.
#[test]
fn a_new_fence_circle_in_flight_starts_a_round_around_it() {
    let mut f = flight(&[]);
    ready(&mut f, T0, true);
    let first_out = start(&mut f, WallTime(0.0));
    settle(&mut f, WallTime(0.0), first_out);
    let plan = f.pilot().latest().unwrap().plan.clone();
    let mid = plan.path.sample(0.5 * plan.path.duration()).pos;
    for k in 0..50 {
        f.on_telemetry(WallTime(0.0), along(&f, plan.t0 + 0.1 * k as f64, 0.0));
    }
    let mut s = (*stores()).clone();
    s.fence.push(item(
        3,
        MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
        100.0,
        mid,
        0.0,
    ));
    s.fence_id = 2;
    f.on_in_sync(WallTime(0.0), false);
    let out = f.on_stores(WallTime(0.0), Arc::new(s));
    assert!(jobs(&out).is_empty(), "waits for the stores to be in step");
    let first_out = f.on_in_sync(WallTime(0.0), true);
    let out = settle(&mut f, WallTime(0.0), first_out);
    assert!(
        texts(&out).iter().any(|x| x.starts_with("replanned 2")),
        "{:?}",
        texts(&out)
    );
    let p = &f.pilot().latest().unwrap().plan;
    assert!(planning::first_entered(&p.path, &[(mid, 100.0)]).is_none());
    assert_eq!(p.round, 2);
}

/// A round while the aircraft is far from its plan (it flew its last course on through an
/// autopilot-link outage) plans from where the aircraft is, held straight ahead, and says so;
/// a splice onto the plan would start the new plan hundreds of metres from the aircraft. On
/// the plan, the same round splices as before.
#[test]
fn a_round_far_from_the_plan_plans_from_where_the_aircraft_is() {
    for off_plan in [false, true] {
        let mut f = flight(&[]);
        ready(&mut f, T0, true);
        let first_out = start(&mut f, WallTime(0.0));
        settle(&mut f, WallTime(0.0), first_out);
        let plan = f.pilot().latest().unwrap().plan.clone();
        let t = plan.t0 + 30.0;
        for k in 0..50 {
            f.on_telemetry(WallTime(0.0), along(&f, t - 5.0 + 0.1 * k as f64, 0.0));
        }
        let mut m = along(&f, t, 0.0);
        if off_plan {
            // 400 m to the right of the plan, on the same heading.
            let side = V2::new(-m.m.vel.y, m.m.vel.x).normalize() * -400.0;
            m.m.pos += side;
        }
        f.on_telemetry(WallTime(0.0), m);
        let mut s = (*stores()).clone();
        let far = V2::new(-3000.0, -3000.0);
        s.fence.push(item(
            3,
            MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
            50.0,
            far,
            0.0,
        ));
        s.fence_id = 2;
        f.on_in_sync(WallTime(0.0), false);
        f.on_stores(WallTime(0.0), Arc::new(s));
        let out = f.on_in_sync(WallTime(0.0), true);
        let said = texts(&out);
        let j = jobs(&out).pop().expect("a round");
        let from_here = said
            .iter()
            .any(|x| x.contains("m off plan 1") && x.contains("from where the aircraft is"));
        assert_eq!(from_here, off_plan, "{said:?}");
        let on_plan = planning::state_at(&plan, j.start.t).unwrap().pos;
        let ahead = m.m.pos + m.m.vel * (j.start.t - m.m.t);
        if off_plan {
            assert!(f.pilot().latest().unwrap().hold, "held for the round");
            assert!(
                (j.start.pos - ahead).norm() < 1.0,
                "{:?} vs {ahead:?}",
                j.start.pos
            );
        } else {
            assert!(
                (j.start.pos - on_plan).norm() < 1.0,
                "{:?} vs {on_plan:?}",
                j.start.pos
            );
        }
    }
}

/// The autopilot link back after an outage with the vehicle's clock gone back (a restarted
/// autopilot whose position reports are believed before its SYSTEM_TIME shows the restart):
/// the report that resets the clock is fresh telemetry, so the round plans from it. It used
/// to be taken as stale (the flag was only cleared by the next report), the round offered
/// no function and the mission ended ("mission not started").
#[test]
fn a_clock_reset_after_an_outage_plans_from_the_fresh_report() {
    let mut f = flight(&[]);
    ready(&mut f, T0, true);
    let first_out = start(&mut f, WallTime(0.0));
    settle(&mut f, WallTime(0.0), first_out);
    let plan = f.pilot().latest().unwrap().plan.clone();
    for k in 0..50 {
        f.on_telemetry(WallTime(0.0), along(&f, plan.t0 + 0.1 * k as f64, 0.0));
    }
    // The link is lost: no report for longer than TEL_STALE_S (wall).
    f.tick(WallTime(TEL_STALE_S + 1.0));
    let back = tel(plan.t0 - 20.0, V2::new(100.0, 100.0), 0.0, true);
    let out = f.on_clock_reset(WallTime(TEL_STALE_S + 1.5), back, -25.0);
    let said = texts(&out);
    assert!(
        !said.iter().any(|x| x.contains("no fresh telemetry")),
        "{said:?}"
    );
    let j = jobs(&out)
        .pop()
        .expect("a planning job from the fresh report");
    assert!((j.start.pos - back.m.pos).norm() < 25.0 * (j.start.t - back.m.t) + 1.0);
    let out = settle(
        &mut f,
        WallTime(TEL_STALE_S + 1.5),
        vec![Out::Plan(Box::new(j))],
    );
    let said = texts(&out);
    assert!(
        !said.iter().any(|x| x.contains("mission not started")),
        "{said:?}"
    );
    assert!(f.in_mission());
}

/// Without fresh telemetry (the autopilot link down) a round keeps the plan and its time
/// instead of planning from a stale state; telemetry back, rounds plan again.
#[test]
fn a_round_without_fresh_telemetry_keeps_the_plan_and_its_time() {
    let mut f = flight(&[]);
    ready(&mut f, T0, true);
    let first = start(&mut f, WallTime(0.0));
    settle(&mut f, WallTime(0.0), first);
    let plan = f.pilot().latest().unwrap().plan.clone();
    f.tick(WallTime(5.0));
    let mut p = CoopParams::default();
    p.set("COOP_KAPPA", 0.6).unwrap();
    let out = f.on_params(WallTime(5.0), p, params::KAPPA);
    assert!(jobs(&out).is_empty());
    assert!(
        texts(&out).iter().any(|t| t.contains("no fresh telemetry")),
        "{:?}",
        texts(&out)
    );
    assert_eq!(f.pilot().latest().unwrap().plan.arrival, plan.arrival);
    // Telemetry again: the next round plans.
    f.on_telemetry(WallTime(5.1), along(&f, plan.t0 + 1.0, 0.0));
    p.set("COOP_KAPPA", 0.7).unwrap();
    let out = f.on_params(WallTime(5.2), p, params::KAPPA);
    assert_eq!(jobs(&out).len(), 1);
}

/// Planning speeds: as set in calm air; narrowed so that every leg heading can be flown in the
/// wind (downwind at the slowest true airspeed, upwind at the fastest), with the airframe's EAS
/// limits turned into true airspeed at altitude; as set when the wind leaves nothing.
#[test]
fn planning_speeds_leave_room_for_the_wind() {
    let af = Airframe {
        airspeed_min: 15.0,
        airspeed_max: 35.0,
        roll_limit: 0.5,
    };
    let p = CoopParams::default(); // 20..28 m/s
    assert_eq!(planning_params(&p, &af, V2::zeros(), 1.0), p);
    let windy = planning_params(&p, &af, V2::new(3.0, 4.0), 1.0); // 5 m/s
    assert_eq!(windy.get(params::V_MIN), 15.0 + 5.0 + WIND_MARGIN);
    assert_eq!(windy.get(params::V_MAX), 35.0 - 5.0 - WIND_MARGIN);
    // At 1,487 m (EAS = 0.93 TAS), 15 EAS is 16.1 TAS: 23.6 m/s over the ground downwind.
    let high = planning_params(&p, &af, V2::new(3.0, 4.0), 0.93);
    assert!((high.get(params::V_MIN) - (15.0 / 0.93 + 5.0 + WIND_MARGIN)).abs() < 1e-5);
    let gale = planning_params(&p, &af, V2::new(0.0, 15.0), 1.0); // nothing left: as set
    assert_eq!(gale, p);
}
