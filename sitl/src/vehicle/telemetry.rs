//! Telemetry: the messages the autopilot streams or sends on request, built from the
//! aircraft state, and the streams that send them at their rates in simulated time.

#![allow(deprecated)]

use super::*;

/// One periodic message. Intervals are in microseconds of simulated time; a message is due
/// at the first step at or after `next_us`, so any rate averages out exactly while each
/// message goes out on a 10 ms step boundary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Stream {
    pub(super) id: u32,
    /// The rate it has without a SET_MESSAGE_INTERVAL (None: not streamed).
    pub(super) default_us: Option<i64>,
    pub(super) interval_us: Option<i64>,
    pub(super) next_us: i64,
}

/// The streams and their rates at start (ids: HEARTBEAT, SYS_STATUS, SYSTEM_TIME,
/// MISSION_CURRENT, EXTENDED_SYS_STATE at 1 Hz; GLOBAL_POSITION_INT, ATTITUDE, VFR_HUD, GPS_RAW_INT,
/// LOCAL_POSITION_NED at 10 Hz), in the order they are sent.
pub(super) const DEFAULT_STREAMS: [(u32, i64); 10] = [
    (0, 1_000_000),
    (1, 1_000_000),
    (2, 1_000_000),
    (42, 1_000_000),
    (245, 1_000_000),
    (33, 100_000),
    (30, 100_000),
    (74, 100_000),
    (24, 100_000),
    (32, 100_000),
];

/// Simulated microseconds per physics step.
/// The ArduPlane release whose MAVLink behaviour the simulator follows: 4.7.0, official.
pub(super) const ARDUPLANE_VERSION: u32 = 0x0407_00FF;

pub(super) const STEP_US: i64 = 10_000;

/// Kinematics shared by the position and attitude telemetry of one stream tick.
pub(super) struct Kinematics {
    pub(super) geo: Geodetic,
    /// Inertial velocity, north/east/down (m/s).
    pub(super) v: V3,
    pub(super) ground_speed: f64,
    /// Course over ground, degrees in [0, 360).
    pub(super) course_deg: f64,
    /// Roll, pitch, yaw (rad).
    pub(super) euler: (f64, f64, f64),
}

impl Vehicle {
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
    pub(super) fn stream_clock_us(&self) -> i64 {
        (self.steps.saturating_sub(1) as i64).saturating_mul(STEP_US)
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL: `interval` us, 0 for the default rate, -1 to stop.
    /// Faster than the 100 Hz physics is flown at 100 Hz. The heartbeat cannot be stopped
    /// (it is how peers know the vehicle is there).
    pub(super) fn set_message_interval(&mut self, id: f64, interval: f64) -> MavResult {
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
    pub(super) fn message_interval(&self, id: u16) -> MavMessage {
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

    /// HEARTBEAT as ArduPlane 4.7 fills it: the mode in `custom_mode`, and base flags that say
    /// what a generic ground station can read from them (manual input always, stabilised in
    /// the assisted modes, guided in the modes that fly to a goal), armed since it is flying.
    pub(super) fn heartbeat(&self) -> MavMessage {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
            | MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
        match self.mode {
            mode::MANUAL => {}
            mode::CRUISE => base |= MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED,
            _ => {
                base |= MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
                    | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED
            }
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

    /// EXTENDED_SYS_STATE: always in the air (the simulator starts airborne), no VTOL. Clients
    /// such as MAVSDK take `in_air` from it.
    pub(super) fn extended_sys_state(&self) -> MavMessage {
        MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
            vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state: MavLandedState::MAV_LANDED_STATE_IN_AIR,
        })
    }

    pub(super) fn sys_status(&self) -> MavMessage {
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

    /// ArduPilot's WIND: the steady wind (an estimate that does not follow the gusts), the
    /// direction it comes from.
    pub(super) fn wind_estimate(&self) -> MavMessage {
        let w = self.aircraft.wind.steady_ned;
        let from = (-w.y).atan2(-w.x).to_degrees().rem_euclid(360.0);
        MavMessage::WIND(WIND_DATA {
            direction: from as f32,
            speed: (w.x * w.x + w.y * w.y).sqrt() as f32,
            speed_z: -w.z as f32,
        })
    }

    pub(super) fn has_fix(&self) -> bool {
        self.aircraft.t >= self.gps_fix_at
    }

    pub(super) fn system_time(&self) -> MavMessage {
        MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            time_unix_usec: if self.has_fix() {
                self.epoch_us + (self.aircraft.t * 1e6) as u64
            } else {
                0
            },
            time_boot_ms: self.boot_ms(),
        })
    }

    /// The current item, 0 once the mission it pointed into is replaced by a shorter one.
    fn current_seq(&self) -> u16 {
        if (self.current as usize) < self.missions.items(Kind::Mission).len() {
            self.current
        } else {
            0
        }
    }

    pub(super) fn mission_current(&self) -> MavMessage {
        let total = self.missions.items(Kind::Mission).len() as u16;
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: self.current_seq(),
            total,
            mission_state: if total == 0 {
                MissionState::MISSION_STATE_NO_MISSION
            } else {
                MissionState::MISSION_STATE_NOT_STARTED
            },
            mission_mode: 0,
            mission_id: self.missions.id(Kind::Mission),
            fence_id: self.missions.id(Kind::Fence),
            rally_points_id: self.missions.id(Kind::Rally),
        })
    }

    /// The kinematic quantities several telemetry messages share, computed once per
    /// stream tick: the geodetic conversion and the Euler angles are the expensive part
    /// of telemetry when a hundred vehicles run faster than real time.
    pub(super) fn kinematics(&self) -> Kinematics {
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

    pub(super) fn global_position_int(&self, k: &Kinematics) -> MavMessage {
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

    pub(super) fn attitude(&self, k: &Kinematics) -> MavMessage {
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

    pub(super) fn vfr_hud(&self, k: &Kinematics) -> MavMessage {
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

    pub(super) fn gps_raw_int(&self, k: &Kinematics) -> MavMessage {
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

    pub(super) fn local_position_ned(&self, k: &Kinematics) -> MavMessage {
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

    pub(super) fn home_position(&self) -> MavMessage {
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

    /// AUTOPILOT_VERSION as ArduPlane's: the ArduPlane version whose behaviour is simulated
    /// (4.7.0, the SITL the interop test flies) in `flight_sw_version`, since clients choose
    /// their ArduPilot workarounds by it; the simulator's own version in
    /// `middleware_sw_version` and its name in `flight_custom_version`.
    pub(super) fn autopilot_version(&self) -> MavMessage {
        use MavProtocolCapability as C;
        let own = |v: &str| v.parse::<u32>().unwrap_or(0).min(255);
        let mut parts = env!("CARGO_PKG_VERSION").split('.');
        let (major, minor, patch) = (
            own(parts.next().unwrap_or("0")),
            own(parts.next().unwrap_or("0")),
            own(parts.next().unwrap_or("0")),
        );
        MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
            capabilities: C::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                | C::MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | C::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                | C::MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
                | C::MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT,
            uid: 0xC071_0000 + self.sysid as u64,
            // major, minor, patch, FIRMWARE_VERSION_TYPE_OFFICIAL.
            flight_sw_version: ARDUPLANE_VERSION,
            middleware_sw_version: (major << 24) | (minor << 16) | (patch << 8) | 0xFF,
            flight_custom_version: *b"cotiming",
            vendor_id: 0,
            product_id: 0,
            ..Default::default()
        })
    }

    pub(super) fn protocol_version(&self) -> MavMessage {
        MavMessage::PROTOCOL_VERSION(PROTOCOL_VERSION_DATA {
            version: 200,
            min_version: 100,
            max_version: 200,
            spec_version_hash: [0; 8],
            library_version_hash: [0; 8],
        })
    }

    pub(super) fn message_by_id(&self, id: f64) -> Option<MavMessage> {
        if !(id.is_finite() && id >= 0.0 && id.fract() == 0.0 && id <= u32::MAX as f64) {
            return None;
        }
        self.message(id as u32, &mut None)
    }

    /// The message with this id as it would be sent now, the kinematics computed at most once
    /// for all the messages of a tick.
    pub(super) fn message(&self, id: u32, k: &mut Option<Kinematics>) -> Option<MavMessage> {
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
            (245, _) => self.extended_sys_state(),
            (148, _) => self.autopilot_version(),
            (242, _) => self.home_position(),
            (300, _) => self.protocol_version(),
            _ => return None,
        })
    }
}
