//! One simulated autopilot as a MAVLink node: the aircraft, its modes, commands, parameters,
//! mission store and telemetry streams, behaving as ArduPlane does where a ground station
//! would notice (mode numbers, HEARTBEAT, COMMAND_ACK rules, seq 0 as home).
//!
//! Pure: frames in, messages out. Flight and streams run on simulated time; the mission
//! protocol's timers on the wall clock the caller passes (so uploads work at any speedup).

// The legacy messages and *_INT frames marked deprecated are still what ground stations send.
#![allow(deprecated)]

use cotiming_mav::dialect::cotiming::*;
use cotiming_mav::frame::Frame;
use cotiming_mav::geodesy::{Geodetic, LocalFrame};

use crate::airframe::Airframe;
use crate::autopilot::Design;
use crate::mission::{Home, Kind, MissionServer, Peer};
use crate::model::{State, V3};
use crate::sim::{Aircraft, DT};
use crate::trim::TrimError;
use crate::wind::Wind;

mod commands;
mod params;
mod signing;
mod telemetry;

use params::Params;
use telemetry::{DEFAULT_STREAMS, Stream};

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

/// A circle to fly: its centre (north, east, m) and radius (None: WP_LOITER_RAD).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Orbit {
    centre: (f64, f64),
    radius: Option<f64>,
}

impl Orbit {
    fn at(north: f64, east: f64) -> Orbit {
        Orbit {
            centre: (north, east),
            radius: None,
        }
    }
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
/// name for (which the typed message cannot carry; `frame::encode_unknown_command_ack`).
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

#[derive(Clone)]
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
    /// LOITER, RTL and DO_REPOSITION: the circle flown.
    loiter: Option<Orbit>,
    /// DO_CHANGE_SPEED type 1: the least ground speed (m/s; 0 none), as ArduPlane's
    /// MIN_GROUNDSPEED (which ArduPlane makes good proportionally; here exactly, from the wind
    /// triangle on the commanded course).
    min_groundspeed: f64,
    /// The current mission item (MISSION_SET_CURRENT).
    current: u16,
    /// The airspeed held, as equivalent airspeed (what airspeed commands and VFR_HUD speak, as
    /// on ArduPilot); the model flies its true airspeed at the altitude's ISA density.
    eas_cmd: f64,
    /// Physics steps taken: the streams' clock, exact in integers.
    steps: u64,
    streams: Vec<Stream>,
    /// Messages a ground station asked for, sent after the COMMAND_ACK.
    pending: Vec<MavMessage>,
    status_id: u16,
    /// MAVLink 2 signing, when the vehicle has a key (as ArduPilot with one in its storage).
    signing: Option<cotiming_mav::signing::Signing>,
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
        let params = Params::new(sysid, &aircraft.airframe.limits, start.airspeed, speedup);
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
            min_groundspeed: 0.0,
            current: 0,
            eas_cmd: start.airspeed
                * cotiming_mav::atmosphere::eas_per_tas(origin.alt_m + start.altitude),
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
            signing: None,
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
        cotiming_mav::atmosphere::eas_per_tas(self.frame.origin().alt_m - self.aircraft.state.pos.z)
    }

    /// One physics step.
    pub fn step(&mut self) {
        if let Some(c) = self.loiter {
            self.orbit(c);
        }
        let mut eas = self.eas_cmd;
        if self.min_groundspeed > 0.0 {
            // The airspeed that makes good the least ground speed along the course in the
            // steady wind (the autopilot's wind estimate), if more than the one held.
            let w = self.aircraft.wind.steady_ned;
            let c = self.aircraft.commands.course;
            let (gn, ge) = (
                self.min_groundspeed * c.cos(),
                self.min_groundspeed * c.sin(),
            );
            let tas = ((gn - w.x).powi(2) + (ge - w.y).powi(2)).sqrt();
            let (_, hi) = self.airspeed_limits();
            eas = eas.max((tas * self.eas_per_tas()).min(hi));
        }
        self.aircraft.commands.airspeed = eas / self.eas_per_tas();
        self.aircraft.step();
        self.steps += 1;
    }

    /// LOITER, RTL and reposition guidance: the course of a vector field that converges on the
    /// circle round `c` (clockwise, as ArduPlane's positive loiter radius), with the circle's
    /// turn rate fed forward once near it (Beard & McLain, ch. 10); from afar it flies straight
    /// at the centre. The radius is the orbit's own or WP_LOITER_RAD, or the tightest circle
    /// the bank limit holds at this speed with a 20% margin if that is wider.
    fn orbit(&mut self, c: Orbit) {
        let s = &self.aircraft.state;
        let (dn, de) = (s.pos.x - c.centre.0, s.pos.y - c.centre.1);
        let d = (dn * dn + de * de).sqrt();
        let v = s.vel_ned();
        let vg = (v.x * v.x + v.y * v.y).sqrt().max(1.0);
        let g = self.aircraft.airframe.mass.gravity;
        let bank = self.aircraft.autopilot.roll_limit().max(0.1);
        let tightest = 1.2 * vg * vg / (g * bank.tan());
        let rho = c
            .radius
            .unwrap_or(self.params.get("WP_LOITER_RAD").unwrap_or(60.0) as f64)
            .max(tightest);
        let phi = de.atan2(dn);
        let k = 2.0;
        let course = phi + std::f64::consts::FRAC_PI_2 + (k * (d - rho) / rho).atan();
        self.aircraft.commands.course = cotiming_mav::geodesy::wrap_pi(course);
        self.aircraft.commands.course_rate = if (d - rho).abs() < 0.5 * rho {
            vg / rho
        } else {
            0.0
        };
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

    /// No GPS fix (so no unix time) for the first `seconds` of simulated time.
    pub fn gps_fix_after(&mut self, seconds: f64) {
        self.gps_fix_at = if seconds.is_finite() {
            seconds.max(0.0)
        } else {
            0.0
        };
    }

    /// Sets the unix time at boot (us): the vehicle's clock steps to a new time from the next
    /// SYSTEM_TIME on, as an autopilot's clock does when GPS time corrects the one it booted
    /// with.
    pub fn set_epoch_us(&mut self, epoch_us: u64) {
        self.epoch_us = epoch_us;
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
                let mut p = [
                    c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
                ]
                .map(|x| x as f64);
                if c.command == MavCmd::MAV_CMD_DO_REPOSITION {
                    // Degrees in COMMAND_LONG, degE7 in COMMAND_INT.
                    p[4] *= 1e7;
                    p[5] *= 1e7;
                }
                self.command(from, c.command, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT, p)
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
            // The legacy SET_MODE with the custom-mode flag: no answer but the heartbeat, as
            // on ArduPilot.
            MavMessage::SET_MODE(m)
                if m.base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) =>
            {
                self.set_mode(m.custom_mode);
                vec![]
            }
            MavMessage::MISSION_SET_CURRENT(m) => {
                // ArduPilot answers with MISSION_CURRENT, or not at all for a bad seq.
                self.set_current(m.seq as f64);
                vec![]
            }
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
            MavMessage::SETUP_SIGNING(_) => self.setup_signing(from),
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
mod tests;
