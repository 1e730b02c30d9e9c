//! One simulated autopilot as a MAVLink node: the aircraft, its modes, commands, parameters,
//! mission store and telemetry streams, behaving as ArduPlane does where a ground station
//! would notice (mode numbers, HEARTBEAT, COMMAND_ACK rules, seq 0 as home).
//!
//! Pure: frames in, messages out. Flight and streams run on simulated time; the mission
//! protocol's timers on the wall clock the caller passes (so uploads work at any speedup).

// The legacy messages and *_INT frames marked deprecated are still what ground stations send.
#![allow(deprecated)]

use cotiming::dialect::cotiming::*;
use cotiming::geodesy::{Geodetic, LocalFrame};
use cotiming::mavframe::Frame;

use crate::airframe::Airframe;
use crate::autopilot::Design;
use crate::mission::{Home, Kind, MissionServer, Peer};
use crate::model::{State, V3};
use crate::sim::{Aircraft, DT};
use crate::trim::TrimError;
use crate::wind::Wind;

/// Our component id: the autopilot.
pub const COMPID: u8 = 1;

/// ArduPlane mode numbers.
pub mod mode {
    pub const MANUAL: u32 = 0;
    pub const CRUISE: u32 = 7;
    pub const AUTO: u32 = 10;
    pub const RTL: u32 = 11;
    pub const LOITER: u32 = 12;
    pub const GUIDED: u32 = 15;
}

/// Where a vehicle starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Start {
    pub north: f64,
    pub east: f64,
    /// Above the origin (m).
    pub altitude: f64,
    pub heading: f64,
    pub airspeed: f64,
}

/// A message to one peer, or to every peer of the link.
#[derive(Debug, Clone, PartialEq)]
pub enum Dest {
    To(Peer),
    All,
}

type Msgs = Vec<(Dest, MavMessage)>;

/// What the autopilot sends: a message, or the COMMAND_ACK for a command id the dialect has no
/// name for (which the typed message cannot carry; `mavframe::encode_unknown_command_ack`).
// Replies live for an instant between handling and sending; boxing the message would only add
// an allocation per message.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    Msg(MavMessage),
    UnknownCommand { command: u16, to: Peer },
}

pub type Out = Vec<(Dest, Reply)>;

fn wrap(v: Msgs) -> Out {
    v.into_iter().map(|(d, m)| (d, Reply::Msg(m))).collect()
}

/// Parameters a ground station may read and set.
#[derive(Debug, Clone, PartialEq)]
struct Params {
    values: Vec<(&'static str, f32)>,
}

const PARAMS: [(&str, f32); 8] = [
    ("SYSID_THISMAV", 1.0),
    ("ARSPD_FBW_MIN", 15.0),
    ("ARSPD_FBW_MAX", 35.0),
    ("TRIM_ARSPD_CM", 2500.0),
    ("ROLL_LIMIT_DEG", 30.0),
    ("PTCH_LIM_MAX_DEG", 30.0),
    ("WP_LOITER_RAD", 60.0),
    ("SIM_SPEEDUP", 1.0),
];

impl Params {
    fn get(&self, name: &str) -> Option<f32> {
        self.values.iter().find(|(n, _)| *n == name).map(|p| p.1)
    }
    fn index(&self, name: &str) -> Option<usize> {
        self.values.iter().position(|(n, _)| *n == name)
    }
}

pub struct Vehicle {
    pub sysid: u8,
    pub aircraft: Aircraft,
    frame: LocalFrame,
    home: Geodetic,
    mode: u32,
    pub missions: MissionServer,
    params: Params,
    /// UNIX time (us) at simulated time 0.
    epoch_us: u64,
    /// Simulated time of the GPS fix: before it SYSTEM_TIME has no unix time (0) and
    /// GPS_RAW_INT no fix, as on ArduPilot.
    pub gps_fix_at: f64,
    /// LOITER and RTL: the circle flown (north, east of its centre, m).
    loiter: Option<(f64, f64)>,
    /// The airspeed held, as equivalent airspeed (what airspeed commands and VFR_HUD speak, as
    /// on ArduPilot); the model flies its true airspeed at the altitude's ISA density.
    eas_cmd: f64,
    /// Physics steps taken: the streams' clock, exact in integers.
    steps: u64,
    streams: Vec<Stream>,
    /// Messages a ground station asked for, sent after the COMMAND_ACK.
    pending: Vec<MavMessage>,
    status_id: u16,
}

/// One periodic message. Intervals are in microseconds of simulated time; a message is due
/// at the first step at or after `next_us`, so any rate averages out exactly while each
/// message goes out on a 10 ms step boundary.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stream {
    id: u32,
    /// The rate it has without a SET_MESSAGE_INTERVAL (None: not streamed).
    default_us: Option<i64>,
    interval_us: Option<i64>,
    next_us: i64,
}

/// The streams and their rates at start (ids: HEARTBEAT, SYS_STATUS, SYSTEM_TIME,
/// MISSION_CURRENT at 1 Hz; GLOBAL_POSITION_INT, ATTITUDE, VFR_HUD, GPS_RAW_INT,
/// LOCAL_POSITION_NED at 10 Hz), in the order they are sent.
const DEFAULT_STREAMS: [(u32, i64); 9] = [
    (0, 1_000_000),
    (1, 1_000_000),
    (2, 1_000_000),
    (42, 1_000_000),
    (33, 100_000),
    (30, 100_000),
    (74, 100_000),
    (24, 100_000),
    (32, 100_000),
];

/// Simulated microseconds per physics step.
const STEP_US: i64 = 10_000;

/// Kinematics shared by the position and attitude telemetry of one stream tick.
struct Kinematics {
    geo: Geodetic,
    /// Inertial velocity, north/east/down (m/s).
    v: V3,
    ground_speed: f64,
    /// Course over ground, degrees in [0, 360).
    course_deg: f64,
    /// Roll, pitch, yaw (rad).
    euler: (f64, f64, f64),
}

fn e7(deg: f64) -> i32 {
    (deg * 1e7).round() as i32
}

fn text(severity: MavSeverity, s: &str) -> MavMessage {
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity,
        text: s.into(),
        id: 0,
        chunk_seq: 0,
    })
}

impl Vehicle {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        sysid: u8,
        airframe: Airframe,
        origin: Geodetic,
        start: Start,
        wind: Wind,
        design: &Design,
        epoch_us: u64,
        speedup: f32,
    ) -> Result<Vehicle, TrimError> {
        let state = State::level(
            start.north,
            start.east,
            start.altitude,
            start.heading,
            start.airspeed,
        );
        let aircraft = Aircraft::new(airframe, state, wind, design)?;
        let frame = LocalFrame::new(origin);
        let ground = frame.to_geodetic([start.north, start.east, 0.0]);
        let home = Geodetic {
            alt_m: origin.alt_m,
            ..ground
        };
        let mut params = Params {
            values: PARAMS.to_vec(),
        };
        params.values[0].1 = sysid as f32;
        params.values[7].1 = speedup;
        let lim = &aircraft.airframe.limits;
        params.values[1].1 = lim.airspeed_min as f32;
        params.values[2].1 = lim.airspeed_max as f32;
        params.values[3].1 = (start.airspeed * 100.0) as f32;
        params.values[4].1 = lim.roll_cmd_max_deg as f32;
        params.values[5].1 = lim.pitch_cmd_max_deg as f32;
        Ok(Vehicle {
            sysid,
            aircraft,
            frame,
            home,
            mode: mode::GUIDED,
            missions: MissionServer::new(sysid, COMPID),
            params,
            epoch_us,
            gps_fix_at: 0.0,
            loiter: None,
            eas_cmd: start.airspeed
                * cotiming::atmosphere::eas_per_tas(origin.alt_m + start.altitude),
            steps: 0,
            streams: DEFAULT_STREAMS
                .iter()
                .map(|&(id, us)| Stream {
                    id,
                    default_us: Some(us),
                    interval_us: Some(us),
                    next_us: 0,
                })
                .collect(),
            pending: Vec::new(),
            status_id: 0,
        })
    }

    pub fn mode(&self) -> u32 {
        self.mode
    }

    /// Simulated time (s).
    pub fn t(&self) -> f64 {
        self.aircraft.t
    }

    fn boot_ms(&self) -> u32 {
        (self.aircraft.t * 1000.0) as u32
    }

    fn home_item(&self) -> Home {
        Home {
            lat_e7: e7(self.home.lat_deg),
            lon_e7: e7(self.home.lon_deg),
            alt_m: self.home.alt_m as f32,
        }
    }

    /// Where the aircraft is, geodetic.
    pub fn position(&self) -> Geodetic {
        let p = self.aircraft.state.pos;
        self.frame.to_geodetic([p.x, p.y, p.z])
    }

    /// EAS per unit of TAS at the aircraft's altitude.
    fn eas_per_tas(&self) -> f64 {
        cotiming::atmosphere::eas_per_tas(self.frame.origin().alt_m - self.aircraft.state.pos.z)
    }

    /// One physics step.
    pub fn step(&mut self) {
        if let Some(c) = self.loiter {
            self.orbit(c);
        }
        self.aircraft.commands.airspeed = self.eas_cmd / self.eas_per_tas();
        self.aircraft.step();
        self.steps += 1;
    }

    /// LOITER and RTL guidance: the course of a vector field that converges on the circle
    /// round `c` (clockwise, as ArduPlane's positive loiter radius), with the circle's turn
    /// rate fed forward once near it (Beard & McLain, ch. 10). The radius is WP_LOITER_RAD, or
    /// the tightest circle the bank limit holds at this speed with a 20% margin if that is
    /// wider.
    fn orbit(&mut self, c: (f64, f64)) {
        let s = &self.aircraft.state;
        let (dn, de) = (s.pos.x - c.0, s.pos.y - c.1);
        let d = (dn * dn + de * de).sqrt();
        let v = s.vel_ned();
        let vg = (v.x * v.x + v.y * v.y).sqrt().max(1.0);
        let g = self.aircraft.airframe.mass.gravity;
        let bank = self.aircraft.autopilot.roll_limit().max(0.1);
        let tightest = 1.2 * vg * vg / (g * bank.tan());
        let rho = (self.params.get("WP_LOITER_RAD").unwrap_or(60.0) as f64).max(tightest);
        let phi = de.atan2(dn);
        let k = 2.0;
        let course = phi + std::f64::consts::FRAC_PI_2 + (k * (d - rho) / rho).atan();
        self.aircraft.commands.course = cotiming::geom::wrap_pi(course);
        self.aircraft.commands.course_rate = if (d - rho).abs() < 0.5 * rho {
            vg / rho
        } else {
            0.0
        };
    }

    /// Telemetry due now (the streams at their rates in simulated time), after the replies
    /// queued by requests.
    pub fn streams(&mut self) -> Vec<MavMessage> {
        let mut out = std::mem::take(&mut self.pending);
        let now = self.stream_clock_us();
        let mut k = None;
        for i in 0..self.streams.len() {
            let st = self.streams[i];
            let Some(every) = st.interval_us else {
                continue;
            };
            if now >= st.next_us {
                // Late by more than one interval (a rate change): restart from now.
                let next = st.next_us + every;
                self.streams[i].next_us = if next <= now { now + every } else { next };
                if let Some(m) = self.message(st.id, &mut k) {
                    if out.capacity() == out.len() {
                        out.reserve(self.streams.len() - i); // one allocation per tick
                    }
                    out.push(m);
                }
            }
        }
        out
    }

    /// The streams' clock (us): the step just taken counts from its start, so what fell due
    /// during it goes out now.
    fn stream_clock_us(&self) -> i64 {
        (self.steps.saturating_sub(1) as i64).saturating_mul(STEP_US)
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL: `interval` us, 0 for the default rate, -1 to stop.
    /// Faster than the 100 Hz physics is flown at 100 Hz. The heartbeat cannot be stopped
    /// (it is how peers know the vehicle is there).
    fn set_message_interval(&mut self, id: f64, interval: f64) -> MavResult {
        use MavResult::*;
        if !(id.is_finite() && id >= 0.0 && id.fract() == 0.0 && id < 65536.0) {
            return MAV_RESULT_DENIED;
        }
        if !(-1.0..=1e9).contains(&interval) {
            return MAV_RESULT_DENIED;
        }
        let id = id as u32;
        if self.message(id, &mut None).is_none() {
            return MAV_RESULT_FAILED;
        }
        if id == 0 && interval == -1.0 {
            return MAV_RESULT_DENIED;
        }
        let now = self.stream_clock_us();
        let i = match self.streams.iter().position(|st| st.id == id) {
            Some(i) => i,
            None => {
                self.streams.push(Stream {
                    id,
                    default_us: None,
                    interval_us: None,
                    next_us: now,
                });
                self.streams.len() - 1
            }
        };
        let st = &mut self.streams[i];
        st.interval_us = if interval == 0.0 {
            st.default_us
        } else if interval < 0.0 {
            None
        } else {
            Some((interval.round() as i64).max(STEP_US))
        };
        st.next_us = now;
        MAV_RESULT_ACCEPTED
    }

    /// MESSAGE_INTERVAL for MAV_CMD_GET_MESSAGE_INTERVAL: -1 when not streamed, 0 when the
    /// vehicle cannot send the message at all.
    fn message_interval(&self, id: u16) -> MavMessage {
        let interval_us = if self.message(id as u32, &mut None).is_none() {
            0
        } else {
            self.streams
                .iter()
                .find(|st| st.id == id as u32)
                .and_then(|st| st.interval_us)
                .map_or(-1, |us| us as i32)
        };
        MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
            interval_us,
            message_id: id,
        })
    }

    /// Wall-clock timers (mission protocol).
    pub fn tick(&mut self, wall: f64) -> Out {
        wrap(
            self.missions
                .tick(wall)
                .into_iter()
                .map(|(p, m)| (Dest::To(p), m))
                .collect(),
        )
    }

    fn heartbeat(&self) -> MavMessage {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
            | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
        if self.mode == mode::GUIDED || self.mode == mode::AUTO {
            base |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.mode,
            mavtype: MavType::MAV_TYPE_FIXED_WING,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: base,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn sys_status(&self) -> MavMessage {
        use MavSysStatusSensor as S;
        let sensors = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
            | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | S::MAV_SYS_STATUS_SENSOR_3D_MAG
            | S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | S::MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
            | S::MAV_SYS_STATUS_SENSOR_GPS
            | S::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | S::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | S::MAV_SYS_STATUS_SENSOR_YAW_POSITION
            | S::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
        // A stored fence is reported present; the simulator never acts on it (the companion
        // does), so it is never breached: healthy, as ground stations expect when all is well.
        let fence = S::MAV_SYS_STATUS_GEOFENCE;
        let present = if self.missions.items(Kind::Fence).is_empty() {
            sensors
        } else {
            sensors | fence
        };
        MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            onboard_control_sensors_present: present,
            onboard_control_sensors_enabled: sensors,
            onboard_control_sensors_health: sensors | fence,
            load: 100,
            voltage_battery: 44_400,
            current_battery: (self.aircraft.controls.throttle * 2000.0) as i16,
            battery_remaining: 90,
            onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
            onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
            onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
            ..Default::default()
        })
    }

    /// No GPS fix (so no unix time) for the first `seconds` of simulated time.
    pub fn gps_fix_after(&mut self, seconds: f64) {
        self.gps_fix_at = if seconds.is_finite() {
            seconds.max(0.0)
        } else {
            0.0
        };
    }

    /// ArduPilot's WIND: the steady wind (an estimate that does not follow the gusts), the
    /// direction it comes from.
    fn wind_estimate(&self) -> MavMessage {
        let w = self.aircraft.wind.steady_ned;
        let from = (-w.y).atan2(-w.x).to_degrees().rem_euclid(360.0);
        MavMessage::WIND(WIND_DATA {
            direction: from as f32,
            speed: (w.x * w.x + w.y * w.y).sqrt() as f32,
            speed_z: -w.z as f32,
        })
    }

    fn has_fix(&self) -> bool {
        self.aircraft.t >= self.gps_fix_at
    }

    fn system_time(&self) -> MavMessage {
        MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            time_unix_usec: if self.has_fix() {
                self.epoch_us + (self.aircraft.t * 1e6) as u64
            } else {
                0
            },
            time_boot_ms: self.boot_ms(),
        })
    }

    fn mission_current(&self) -> MavMessage {
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: 0,
            total: self.missions.items(Kind::Mission).len() as u16,
            mission_state: MissionState::MISSION_STATE_NOT_STARTED,
            mission_mode: 0,
            mission_id: self.missions.id(Kind::Mission),
            fence_id: self.missions.id(Kind::Fence),
            rally_points_id: self.missions.id(Kind::Rally),
        })
    }

    /// The kinematic quantities several telemetry messages share, computed once per
    /// stream tick: the geodetic conversion and the Euler angles are the expensive part
    /// of telemetry when a hundred vehicles run faster than real time.
    fn kinematics(&self) -> Kinematics {
        let v = self.aircraft.state.vel_ned();
        let (phi, theta, psi) = self.aircraft.state.euler();
        Kinematics {
            geo: self.position(),
            v,
            ground_speed: (v.x * v.x + v.y * v.y).sqrt(),
            course_deg: v.y.atan2(v.x).to_degrees().rem_euclid(360.0),
            euler: (phi, theta, psi),
        }
    }

    fn global_position_int(&self, k: &Kinematics) -> MavMessage {
        let (g, v, psi) = (&k.geo, k.v, k.euler.2);
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms: self.boot_ms(),
            lat: e7(g.lat_deg),
            lon: e7(g.lon_deg),
            alt: (g.alt_m * 1000.0).round() as i32,
            relative_alt: ((g.alt_m - self.home.alt_m) * 1000.0).round() as i32,
            vx: (v.x * 100.0).round() as i16,
            vy: (v.y * 100.0).round() as i16,
            vz: (v.z * 100.0).round() as i16,
            hdg: ((psi.to_degrees().rem_euclid(360.0) * 100.0).round() as u16) % 36000,
        })
    }

    fn attitude(&self, k: &Kinematics) -> MavMessage {
        let (phi, theta, psi) = k.euler;
        let w = self.aircraft.state.rates;
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: self.boot_ms(),
            roll: phi as f32,
            pitch: theta as f32,
            yaw: psi as f32,
            rollspeed: w.x as f32,
            pitchspeed: w.y as f32,
            yawspeed: w.z as f32,
        })
    }

    fn vfr_hud(&self, k: &Kinematics) -> MavMessage {
        let (g, v, gs, psi) = (&k.geo, k.v, k.ground_speed, k.euler.2);
        MavMessage::VFR_HUD(VFR_HUD_DATA {
            airspeed: (self.aircraft.loads.air.va * self.eas_per_tas()) as f32,
            groundspeed: gs as f32,
            alt: g.alt_m as f32,
            climb: -v.z as f32,
            heading: (psi.to_degrees().rem_euclid(360.0).round() as i16) % 360,
            throttle: (self.aircraft.controls.throttle * 100.0).round() as u16,
        })
    }

    fn gps_raw_int(&self, k: &Kinematics) -> MavMessage {
        let (g, gs, cog) = (&k.geo, k.ground_speed, k.course_deg);
        MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
            time_usec: self.epoch_us + (self.aircraft.t * 1e6) as u64,
            lat: e7(g.lat_deg),
            lon: e7(g.lon_deg),
            alt: (g.alt_m * 1000.0).round() as i32,
            eph: 80,
            epv: 120,
            vel: (gs * 100.0).round() as u16,
            cog: ((cog * 100.0).round() as u16) % 36000,
            fix_type: if self.has_fix() {
                GpsFixType::GPS_FIX_TYPE_3D_FIX
            } else {
                GpsFixType::GPS_FIX_TYPE_NO_FIX
            },
            satellites_visible: 14,
            alt_ellipsoid: (g.alt_m * 1000.0).round() as i32,
            h_acc: 500,
            v_acc: 800,
            vel_acc: 100,
            hdg_acc: 0,
            yaw: 0,
        })
    }

    fn local_position_ned(&self, k: &Kinematics) -> MavMessage {
        let (s, v) = (&self.aircraft.state, k.v);
        MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: self.boot_ms(),
            x: s.pos.x as f32,
            y: s.pos.y as f32,
            z: s.pos.z as f32,
            vx: v.x as f32,
            vy: v.y as f32,
            vz: v.z as f32,
        })
    }

    fn home_position(&self) -> MavMessage {
        let ned = self.frame.to_ned(&self.home);
        MavMessage::HOME_POSITION(HOME_POSITION_DATA {
            latitude: e7(self.home.lat_deg),
            longitude: e7(self.home.lon_deg),
            altitude: (self.home.alt_m * 1000.0).round() as i32,
            x: ned[0] as f32,
            y: ned[1] as f32,
            z: ned[2] as f32,
            q: [1.0, 0.0, 0.0, 0.0],
            approach_x: 0.0,
            approach_y: 0.0,
            approach_z: 0.0,
            time_usec: self.epoch_us + (self.aircraft.t * 1e6) as u64,
        })
    }

    fn autopilot_version(&self) -> MavMessage {
        use MavProtocolCapability as C;
        MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
            capabilities: C::MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | C::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                | C::MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
                | C::MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT,
            uid: 0xC071_0000 + self.sysid as u64,
            flight_sw_version: 0x0001_0000,
            vendor_id: 0,
            product_id: 0,
            ..Default::default()
        })
    }

    fn protocol_version(&self) -> MavMessage {
        MavMessage::PROTOCOL_VERSION(PROTOCOL_VERSION_DATA {
            version: 200,
            min_version: 100,
            max_version: 200,
            spec_version_hash: [0; 8],
            library_version_hash: [0; 8],
        })
    }

    fn param_value(&self, index: usize) -> Option<MavMessage> {
        let (name, value) = *self.params.values.get(index)?;
        Some(MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: value,
            param_count: self.params.values.len() as u16,
            param_index: index as u16,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }))
    }

    fn airspeed_limits(&self) -> (f64, f64) {
        let min = self.params.get("ARSPD_FBW_MIN").unwrap_or(15.0) as f64;
        let max = self.params.get("ARSPD_FBW_MAX").unwrap_or(35.0) as f64;
        (min, max)
    }

    /// Altitude above the origin for an altitude in `frame`.
    fn local_altitude(&self, frame: MavFrame, z: f64) -> Option<f64> {
        let origin = self.frame.origin().alt_m;
        match frame {
            MavFrame::MAV_FRAME_GLOBAL | MavFrame::MAV_FRAME_GLOBAL_INT => Some(z - origin),
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            // No terrain model: terrain-relative is relative to home.
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT => Some(z + self.home.alt_m - origin),
            _ => None,
        }
    }

    fn ack(to: Peer, command: MavCmd, result: MavResult) -> (Dest, MavMessage) {
        (
            Dest::To(to),
            MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command,
                result,
                progress: 0,
                result_param2: 0,
                target_system: to.sysid,
                target_component: to.compid,
            }),
        )
    }

    /// Handles a frame addressed to this autopilot (or broadcast).
    pub fn handle(&mut self, from: Peer, frame: &Frame, wall: f64) -> Out {
        self.handle_parsed(from, frame, frame.parse().ok().as_ref(), wall)
    }

    /// `handle` with the frame already parsed (`None`: it did not parse) by a caller that
    /// needed the message for routing.
    pub fn handle_parsed(
        &mut self,
        from: Peer,
        frame: &Frame,
        parsed: Option<&MavMessage>,
        wall: f64,
    ) -> Out {
        match parsed {
            Some(m) => wrap(self.handle_msg(from, m, wall)),
            None => self.handle_raw(from, frame),
        }
    }

    fn handle_msg(&mut self, from: Peer, msg: &MavMessage, wall: f64) -> Msgs {
        match msg {
            MavMessage::COMMAND_LONG(c) => {
                // As ArduPilot: a COMMAND_LONG is a COMMAND_INT in the relative-altitude frame.
                let p = [
                    c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
                ];
                self.command(
                    from,
                    c.command,
                    MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                    p.map(|x| x as f64),
                )
            }
            MavMessage::COMMAND_INT(c) => {
                let p = [
                    c.param1 as f64,
                    c.param2 as f64,
                    c.param3 as f64,
                    c.param4 as f64,
                    c.x as f64,
                    c.y as f64,
                    c.z as f64,
                ];
                self.command(from, c.command, c.frame, p)
            }
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(s) => self.position_target(s),
            MavMessage::PARAM_REQUEST_LIST(_) => (0..self.params.values.len())
                .filter_map(|i| self.param_value(i).map(|m| (Dest::To(from), m)))
                .collect(),
            MavMessage::PARAM_REQUEST_READ(r) => {
                let name = r
                    .param_id
                    .to_str()
                    .unwrap_or("")
                    .trim_end_matches('\0')
                    .to_string();
                let index = if r.param_index >= 0 {
                    Some(r.param_index as usize)
                } else {
                    self.params.index(&name)
                };
                index
                    .and_then(|i| self.param_value(i))
                    .map(|m| vec![(Dest::To(from), m)])
                    .unwrap_or_default()
            }
            MavMessage::PARAM_SET(p) => self.param_set(from, p),
            MavMessage::FILE_TRANSFER_PROTOCOL(f) => self.ftp_nak(from, f),
            MavMessage::MISSION_COUNT(_)
            | MavMessage::MISSION_ITEM_INT(_)
            | MavMessage::MISSION_ITEM(_)
            | MavMessage::MISSION_REQUEST_LIST(_)
            | MavMessage::MISSION_REQUEST_INT(_)
            | MavMessage::MISSION_REQUEST(_)
            | MavMessage::MISSION_CLEAR_ALL(_)
            | MavMessage::MISSION_ACK(_) => {
                let home = self.home_item();
                let before = [Kind::Mission, Kind::Fence, Kind::Rally].map(|k| self.missions.id(k));
                let mut out: Msgs = self
                    .missions
                    .handle(from, msg, wall, home)
                    .into_iter()
                    .map(|(p, m)| (Dest::To(p), m))
                    .collect();
                for (k, old) in [Kind::Mission, Kind::Fence, Kind::Rally]
                    .into_iter()
                    .zip(before)
                {
                    if self.missions.id(k) != old {
                        let what = ["Mission", "Fence", "Rally"][k as usize];
                        let n = self.missions.items(k).len();
                        out.push((
                            Dest::All,
                            text(
                                MavSeverity::MAV_SEVERITY_INFO,
                                &format!("{what} stored: {n} items"),
                            ),
                        ));
                        out.push((Dest::All, self.mission_current()));
                    }
                }
                out
            }
            _ => vec![],
        }
    }

    /// A frame that did not parse (unknown enum value): commands and mission items still get
    /// their error answer.
    fn handle_raw(&mut self, from: Peer, frame: &Frame) -> Out {
        if let Some((command, _, _)) = frame.raw_command() {
            return vec![(Dest::To(from), Reply::UnknownCommand { command, to: from })];
        }
        if let Some((seq, _, mission_type)) = frame.raw_mission_item() {
            let out = self.missions.unknown_item(from, mission_type, seq);
            return wrap(out.into_iter().map(|(p, m)| (Dest::To(p), m)).collect());
        }
        vec![]
    }

    fn command(&mut self, from: Peer, cmd: MavCmd, frame: MavFrame, p: [f64; 7]) -> Msgs {
        use MavCmd::*;
        use MavResult::*;
        let guided = self.mode == mode::GUIDED;
        let result = match cmd {
            MAV_CMD_GUIDED_CHANGE_SPEED => {
                let (lo, hi) = self.airspeed_limits();
                if !guided {
                    MAV_RESULT_FAILED
                } else if p[0] != 0.0 {
                    MAV_RESULT_DENIED
                } else if !(p[1] >= lo && p[1] <= hi) {
                    MAV_RESULT_FAILED
                } else {
                    self.eas_cmd = p[1];
                    MAV_RESULT_ACCEPTED
                }
            }
            MAV_CMD_GUIDED_CHANGE_ALTITUDE => {
                let z = p[6];
                if !guided {
                    MAV_RESULT_FAILED
                } else if !z.is_finite() || z == -1.0 || z == 0.0 {
                    MAV_RESULT_DENIED
                } else {
                    match self.local_altitude(frame, z) {
                        Some(alt) => {
                            self.aircraft.commands.altitude = alt;
                            MAV_RESULT_ACCEPTED
                        }
                        None => MAV_RESULT_DENIED,
                    }
                }
            }
            MAV_CMD_GUIDED_CHANGE_HEADING => {
                if !guided {
                    MAV_RESULT_FAILED
                } else if !(p[1] >= 0.0 && p[1] < 360.0) {
                    MAV_RESULT_DENIED
                } else {
                    match p[0] as i64 {
                        // Course over ground and vehicle heading: the autopilot holds course.
                        0 | 1 if p[0].fract() == 0.0 => {
                            let accel = if p[2].is_finite() {
                                p[2].max(0.05)
                            } else {
                                0.05
                            };
                            let g = self.aircraft.airframe.mass.gravity;
                            self.aircraft.autopilot.set_roll_limit((accel / g).atan());
                            self.aircraft.commands.course =
                                cotiming::geom::wrap_pi(p[1].to_radians());
                            self.aircraft.commands.course_rate = 0.0;
                            MAV_RESULT_ACCEPTED
                        }
                        2 if p[0].fract() == 0.0 => {
                            self.hold_current();
                            MAV_RESULT_ACCEPTED
                        }
                        _ => MAV_RESULT_DENIED,
                    }
                }
            }
            MAV_CMD_DO_SET_MODE => {
                let custom = (p[0] as u32) & 1 == 1;
                if !custom {
                    MAV_RESULT_DENIED
                } else {
                    match p[1] as u32 {
                        m @ (mode::GUIDED | mode::CRUISE | mode::LOITER | mode::RTL)
                            if p[1].fract() == 0.0 =>
                        {
                            if m != self.mode {
                                self.mode = m;
                                self.hold_current();
                                let pos = self.aircraft.state.pos;
                                self.loiter = match m {
                                    mode::LOITER => Some((pos.x, pos.y)),
                                    mode::RTL => {
                                        let h = self.frame.to_ned(&self.home);
                                        Some((h[0], h[1]))
                                    }
                                    _ => None,
                                };
                                self.pending.push(self.heartbeat());
                                let name = match m {
                                    mode::GUIDED => "GUIDED",
                                    mode::CRUISE => "CRUISE",
                                    mode::LOITER => "LOITER",
                                    _ => "RTL",
                                };
                                self.pending.push(text(
                                    MavSeverity::MAV_SEVERITY_INFO,
                                    &format!("Mode {name}"),
                                ));
                            }
                            MAV_RESULT_ACCEPTED
                        }
                        _ => MAV_RESULT_FAILED,
                    }
                }
            }
            MAV_CMD_DO_CHANGE_SPEED => {
                let (lo, hi) = self.airspeed_limits();
                if !(guided || self.mode == mode::AUTO) {
                    MAV_RESULT_FAILED
                } else if p[0] == 0.0 && p[1] == -2.0 {
                    let trim = self.params.get("TRIM_ARSPD_CM").unwrap_or(2500.0) as f64 / 100.0;
                    self.eas_cmd = trim;
                    MAV_RESULT_ACCEPTED
                } else if (p[0] == 0.0 || p[0] == 1.0) && p[1] >= lo && p[1] <= hi {
                    // Groundspeed requests are flown as airspeed (no wind compensation here).
                    self.eas_cmd = p[1];
                    MAV_RESULT_ACCEPTED
                } else if p[2] > 0.0 && p[2] <= 100.0 {
                    // A throttle request: accepted, the airspeed loop keeps flying the throttle.
                    MAV_RESULT_ACCEPTED
                } else {
                    MAV_RESULT_FAILED
                }
            }
            MAV_CMD_REQUEST_MESSAGE => match self.message_by_id(p[0]) {
                Some(m) => {
                    self.pending.push(m);
                    MAV_RESULT_ACCEPTED
                }
                None => MAV_RESULT_FAILED,
            },
            MAV_CMD_SET_MESSAGE_INTERVAL => self.set_message_interval(p[0], p[1]),
            MAV_CMD_GET_MESSAGE_INTERVAL => {
                if p[0].is_finite() && p[0] >= 0.0 && p[0].fract() == 0.0 && p[0] < 65536.0 {
                    self.pending.push(self.message_interval(p[0] as u16));
                    MAV_RESULT_ACCEPTED
                } else {
                    MAV_RESULT_DENIED
                }
            }
            MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                self.pending.push(self.autopilot_version());
                MAV_RESULT_ACCEPTED
            }
            MAV_CMD_REQUEST_PROTOCOL_VERSION => {
                self.pending.push(self.protocol_version());
                MAV_RESULT_ACCEPTED
            }
            MAV_CMD_GET_HOME_POSITION => {
                self.pending.push(self.home_position());
                MAV_RESULT_ACCEPTED
            }
            MAV_CMD_COMPONENT_ARM_DISARM => {
                // Airborne and armed: arming again is fine, disarming in flight is refused.
                if p[0] == 1.0 {
                    MAV_RESULT_ACCEPTED
                } else {
                    MAV_RESULT_DENIED
                }
            }
            _ => MAV_RESULT_UNSUPPORTED,
        };
        vec![Self::ack(from, cmd, result)]
    }

    /// Holds the current course and altitude (a mode change, or a heading command to clear).
    fn hold_current(&mut self) {
        let m = self.aircraft.measurement();
        let limit = self.aircraft.airframe.limits.roll_cmd_max_deg.to_radians();
        self.aircraft.autopilot.set_roll_limit(limit);
        self.aircraft.commands.course = m.course;
        self.aircraft.commands.course_rate = 0.0;
        self.aircraft.commands.altitude = m.altitude;
    }

    fn message_by_id(&self, id: f64) -> Option<MavMessage> {
        if !(id.is_finite() && id >= 0.0 && id.fract() == 0.0 && id <= u32::MAX as f64) {
            return None;
        }
        self.message(id as u32, &mut None)
    }

    /// The message with this id as it would be sent now, the kinematics computed at most once
    /// for all the messages of a tick.
    fn message(&self, id: u32, k: &mut Option<Kinematics>) -> Option<MavMessage> {
        if matches!(id, 24 | 30 | 32 | 33 | 74) && k.is_none() {
            *k = Some(self.kinematics());
        }
        let kin = k.as_ref();
        Some(match (id, kin) {
            (0, _) => self.heartbeat(),
            (1, _) => self.sys_status(),
            (2, _) => self.system_time(),
            (24, Some(k)) => self.gps_raw_int(k),
            (30, Some(k)) => self.attitude(k),
            (32, Some(k)) => self.local_position_ned(k),
            (33, Some(k)) => self.global_position_int(k),
            (42, _) => self.mission_current(),
            (74, Some(k)) => self.vfr_hud(k),
            (168, _) => self.wind_estimate(),
            (148, _) => self.autopilot_version(),
            (242, _) => self.home_position(),
            (300, _) => self.protocol_version(),
            _ => return None,
        })
    }

    /// A streamed velocity + altitude setpoint (type mask 3555 and the like), in GUIDED.
    fn position_target(&mut self, s: &SET_POSITION_TARGET_GLOBAL_INT_DATA) -> Msgs {
        if self.mode != mode::GUIDED {
            return vec![];
        }
        let m = s.type_mask;
        let mut out = vec![];
        if !m.contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE) {
            match self.local_altitude(s.coordinate_frame, s.alt as f64) {
                Some(alt) if alt.is_finite() => self.aircraft.commands.altitude = alt,
                _ => out.push((
                    Dest::All,
                    text(
                        MavSeverity::MAV_SEVERITY_WARNING,
                        "Invalid coord frame in SET_POSITION_TARGET_GLOBAL_INT",
                    ),
                )),
            }
        }
        let vel_used = !m.contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE)
            && !m.contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VY_IGNORE);
        if vel_used {
            let (vx, vy) = (s.vx as f64, s.vy as f64);
            let speed = (vx * vx + vy * vy).sqrt();
            if speed.is_finite() && speed > 0.5 {
                let (lo, hi) = self.airspeed_limits();
                self.aircraft.commands.course = vy.atan2(vx);
                self.eas_cmd = (speed * self.eas_per_tas()).clamp(lo, hi);
            }
        }
        out
    }

    fn param_set(&mut self, from: Peer, p: &PARAM_SET_DATA) -> Msgs {
        let name = p
            .param_id
            .to_str()
            .unwrap_or("")
            .trim_end_matches('\0')
            .to_string();
        let Some(i) = self.params.index(&name) else {
            return vec![(
                Dest::To(from),
                text(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("Unknown parameter {name}"),
                ),
            )];
        };
        let v = p.param_value;
        let (lo, hi) = self.airspeed_limits();
        let ok = v.is_finite()
            && match name.as_str() {
                "ARSPD_FBW_MIN" => v >= 5.0 && (v as f64) < hi,
                "ARSPD_FBW_MAX" => (v as f64) > lo && v <= 60.0,
                "TRIM_ARSPD_CM" => (v as f64) >= lo * 100.0 && (v as f64) <= hi * 100.0,
                "ROLL_LIMIT_DEG" => v > 0.0 && v <= 60.0,
                "PTCH_LIM_MAX_DEG" => v > 0.0 && v <= 45.0,
                "WP_LOITER_RAD" => v > 0.0 && v < 10_000.0,
                _ => false, // read-only
            };
        let mut out = vec![];
        if ok {
            self.params.values[i].1 = v;
        } else {
            out.push((
                Dest::To(from),
                text(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("Parameter {name} not set to {v}"),
                ),
            ));
        }
        if let Some(m) = self.param_value(i) {
            out.push((Dest::To(from), m));
        }
        out
    }

    /// MAVFTP is not offered: a NAK makes ground stations fall back to the parameter protocol
    /// at once instead of waiting out their FTP timeout.
    fn ftp_nak(&self, from: Peer, f: &FILE_TRANSFER_PROTOCOL_DATA) -> Msgs {
        let req = &f.payload;
        let mut payload = [0u8; 251];
        let seq = u16::from_le_bytes([req[0], req[1]]).wrapping_add(1);
        payload[0..2].copy_from_slice(&seq.to_le_bytes());
        payload[2] = req[2]; // session
        payload[3] = 129; // NAK
        payload[4] = 1; // size
        payload[5] = req[3]; // the request's opcode
        payload[12] = 10; // FileNotFound
        vec![(
            Dest::To(from),
            MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
                target_network: 0,
                target_system: from.sysid,
                target_component: from.compid,
                payload,
            }),
        )]
    }

    /// Runs the aircraft for `seconds` of simulated time, discarding telemetry (tests).
    pub fn run(&mut self, seconds: f64) {
        let n = (seconds / DT).round() as u64;
        for _ in 0..n {
            self.step();
        }
    }

    /// A STATUSTEXT from the autopilot.
    pub fn status(&mut self, severity: MavSeverity, s: &str) -> MavMessage {
        self.status_id = self.status_id.wrapping_add(1);
        text(severity, s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cotiming::mavframe::{encode, frames};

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
        let tas = 22.0 / cotiming::atmosphere::eas_per_tas(1500.0);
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
        assert_eq!(
            value(&send(&mut v, &set("ARSPD_FBW_MAX", 32.0))),
            Some(32.0)
        );
        let out = send(&mut v, &set("ARSPD_FBW_MAX", f32::NAN));
        assert_eq!(value(&out), Some(32.0));
        assert!(
            out.iter()
                .any(|(_, r)| matches!(r, Reply::Msg(MavMessage::STATUSTEXT(_))))
        );
        assert_eq!(value(&send(&mut v, &set("SYSID_THISMAV", 9.0))), Some(1.0));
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
            (ned[0] - p.x).abs() < 1e-6
                && (ned[1] - p.y).abs() < 1e-6
                && (ned[2] - p.z).abs() < 1e-6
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
}
