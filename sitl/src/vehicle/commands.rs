//! Commands: COMMAND_LONG/INT and streamed setpoints, accepted and refused as ArduPlane does.

#![allow(deprecated)]

use super::*;

impl Vehicle {
    /// Altitude above the origin for an altitude in `frame`.
    pub(super) fn local_altitude(&self, frame: MavFrame, z: f64) -> Option<f64> {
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

    pub(super) fn ack(to: Peer, command: MavCmd, result: MavResult) -> (Dest, MavMessage) {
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

    pub(super) fn command(
        &mut self,
        from: Peer,
        cmd: MavCmd,
        frame: MavFrame,
        p: [f64; 7],
    ) -> Msgs {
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
                                cotiming_mav::geodesy::wrap_pi(p[1].to_radians());
                            self.aircraft.commands.course_rate = 0.0;
                            self.loiter = None;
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
                } else if p[1].fract() == 0.0 && self.set_mode(p[1] as u32) {
                    MAV_RESULT_ACCEPTED
                } else {
                    MAV_RESULT_FAILED
                }
            }
            MAV_CMD_DO_REPOSITION => self.reposition(frame, p),
            MAV_CMD_DO_SET_MISSION_CURRENT => {
                if p[0].fract() == 0.0 && self.set_current(p[0]) {
                    MAV_RESULT_ACCEPTED
                } else {
                    MAV_RESULT_FAILED
                }
            }
            MAV_CMD_DO_CHANGE_SPEED => self.change_speed(p),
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
    pub(super) fn hold_current(&mut self) {
        let m = self.aircraft.measurement();
        let limit = self.aircraft.airframe.limits.roll_cmd_max_deg.to_radians();
        self.aircraft.autopilot.set_roll_limit(limit);
        self.aircraft.commands.course = m.course;
        self.aircraft.commands.course_rate = 0.0;
        self.aircraft.commands.altitude = m.altitude;
    }

    /// A streamed velocity + altitude setpoint (type mask 3555 and the like), in GUIDED.
    pub(super) fn position_target(&mut self, s: &SET_POSITION_TARGET_GLOBAL_INT_DATA) -> Msgs {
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
                self.loiter = None;
                self.eas_cmd = (speed * self.eas_per_tas()).clamp(lo, hi);
            }
        }
        out
    }

    /// A mode change (DO_SET_MODE or SET_MODE): GUIDED, CRUISE, LOITER (round where it is
    /// entered) and RTL (round home); false for a mode the simulator does not fly.
    pub(super) fn set_mode(&mut self, m: u32) -> bool {
        let name = match m {
            mode::GUIDED => "GUIDED",
            mode::CRUISE => "CRUISE",
            mode::LOITER => "LOITER",
            mode::RTL => "RTL",
            _ => return false,
        };
        if m != self.mode {
            self.mode = m;
            self.hold_current();
            let pos = self.aircraft.state.pos;
            self.loiter = match m {
                mode::LOITER => Some(Orbit::at(pos.x, pos.y)),
                mode::RTL => {
                    let h = self.frame.to_ned(&self.home);
                    Some(Orbit::at(h[0], h[1]))
                }
                _ => None,
            };
            self.pending.push(self.heartbeat());
            self.pending.push(text(
                MavSeverity::MAV_SEVERITY_INFO,
                &format!("Mode {name}"),
            ));
        }
        true
    }

    /// MAV_CMD_DO_REPOSITION as ArduPlane flies it: in GUIDED, or from any mode when param2
    /// asks for the change (MAV_DO_REPOSITION_FLAGS_CHANGE_MODE), fly to the point in GUIDED and
    /// circle it (radius param3 if positive, else WP_LOITER_RAD) at the altitude given. A
    /// latitude/longitude of 0/0 means here. Positions in degE7 (COMMAND_LONG's degrees are
    /// scaled on the way in).
    fn reposition(&mut self, frame: MavFrame, p: [f64; 7]) -> MavResult {
        use MavResult::*;
        let change_mode = p[1].is_finite() && (p[1] as i64) & 1 == 1;
        if !(change_mode || self.mode == mode::GUIDED) {
            return MAV_RESULT_FAILED;
        }
        let (lat, lon) = (p[4] / 1e7, p[5] / 1e7);
        if !(lat.is_finite() && lon.is_finite() && lat.abs() <= 90.0 && lon.abs() <= 180.0) {
            return MAV_RESULT_DENIED;
        }
        let Some(alt) = self.local_altitude(frame, p[6]).filter(|a| a.is_finite()) else {
            return MAV_RESULT_DENIED;
        };
        let here = self.aircraft.state.pos;
        let (n, e) = if lat == 0.0 && lon == 0.0 {
            (here.x, here.y)
        } else {
            let Ok(g) = Geodetic::new(lat, lon, self.frame.origin().alt_m + alt) else {
                return MAV_RESULT_DENIED;
            };
            let ned = self.frame.to_ned(&g);
            (ned[0], ned[1])
        };
        if !(n.is_finite() && e.is_finite()) {
            return MAV_RESULT_DENIED;
        }
        self.set_mode(mode::GUIDED);
        self.aircraft.commands.altitude = alt;
        let radius = (p[2].is_finite() && p[2] > 0.0).then_some(p[2]);
        self.loiter = Some(Orbit {
            centre: (n, e),
            radius,
        });
        MAV_RESULT_ACCEPTED
    }

    /// MISSION_SET_CURRENT / MAV_CMD_DO_SET_MISSION_CURRENT: a sequence number within the
    /// mission becomes current (false, and nothing changes, for one outside it).
    pub(super) fn set_current(&mut self, seq: f64) -> bool {
        let total = self.missions.items(Kind::Mission).len() as f64;
        if !(seq >= 0.0 && seq < total) {
            return false;
        }
        self.current = seq as u16;
        self.pending.push(self.mission_current());
        true
    }

    /// MAV_CMD_DO_CHANGE_SPEED in any mode, as ArduPlane: speed type 0 (or 2, 3) is the
    /// airspeed to hold (-2 cruise, outside AIRSPEED_MIN..MAX FAILED), type 1 a minimum ground
    /// speed (the airspeed demand rises to make it good, up to AIRSPEED_MAX; 0 clears it), -1
    /// no change; a throttle request is accepted and the airspeed loop keeps the throttle.
    fn change_speed(&mut self, p: [f64; 7]) -> MavResult {
        use MavResult::*;
        let (lo, hi) = self.airspeed_limits();
        let (kind, speed, throttle) = (p[0], p[1], p[2]);
        let throttle_ok = throttle > 0.0 && throttle <= 100.0;
        if !speed.is_finite() {
            return MAV_RESULT_FAILED;
        }
        if speed == -1.0 {
            return MAV_RESULT_ACCEPTED;
        }
        match kind as i64 {
            1 if kind.fract() == 0.0 => {
                if (0.0..=hi).contains(&speed) {
                    self.min_groundspeed = speed;
                    self.pending.push(text(
                        MavSeverity::MAV_SEVERITY_INFO,
                        &format!("Set groundspeed {}", speed as u32),
                    ));
                    MAV_RESULT_ACCEPTED
                } else {
                    MAV_RESULT_FAILED
                }
            }
            0 | 2 | 3 if kind.fract() == 0.0 => {
                if speed == -2.0 {
                    self.eas_cmd = self.params.get("AIRSPEED_CRUISE").unwrap_or(25.0) as f64;
                    MAV_RESULT_ACCEPTED
                } else if speed >= lo && speed <= hi {
                    self.eas_cmd = speed;
                    MAV_RESULT_ACCEPTED
                } else if throttle_ok {
                    MAV_RESULT_ACCEPTED
                } else {
                    MAV_RESULT_FAILED
                }
            }
            _ => MAV_RESULT_FAILED,
        }
    }
}
