//! Which of the daemon's machines takes which frame. The rules, as ArduPilot's
//! `MAVLink_routing` states its own (a frame is handled here when it is for this component or
//! for everyone, and by what its message is):
//!
//! **The autopilot link** carries the autopilot's own frames (system = this UAV's, component 1)
//! and those it routes to us from ground stations and other components.
//!
//! | frame | from | machine |
//! |---|---|---|
//! | any | the autopilot | the link watch: a HEARTBEAT brings the link up, any frame keeps it up |
//! | HEARTBEAT | the autopilot | telemetry (the mode), stores (which autopilot: ArduPilot's mission starts with home) |
//! | SYSTEM_TIME | the autopilot | the boot watch (a restart), telemetry (the clock) |
//! | GLOBAL_POSITION_INT, ATTITUDE, VFR_HUD, WIND | the autopilot | telemetry |
//! | MISSION_CURRENT, MISSION_COUNT, MISSION_ITEM_INT, MISSION_ACK | the autopilot | stores (the download in progress; one that does not parse still answers its item) |
//! | COMMAND_ACK for this component | the autopilot | streams (SET_MESSAGE_INTERVAL), else the flight (its commands) |
//! | PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET | anyone | the parameter server (which checks the target) |
//! | COMMAND_LONG, COMMAND_INT for this component | anyone | the flight's commands (an id the dialect does not know is answered UNSUPPORTED) |
//!
//! Anything else is not for the daemon and is dropped. Which datagrams are the autopilot's at
//! all is decided before this, by the endpoint gate and the link's signing.
//!
//! **The team link** carries teammates' frames only: every frame that passes the link's
//! signing goes to the team machine, which counts any frame as its sender heard and acts on
//! HEARTBEAT and the COOP_* messages.
//!
//! Pure: a frame's header and message in, a set of machines out.

use cotiming_mav::dialect::cotiming::*;
use cotiming_mav::frame::Frame;
use mavlink_core::MessageData;

use crate::daemon::COMPONENT;

/// The autopilot's component id (MAV_COMP_ID_AUTOPILOT1).
pub const AUTOPILOT_COMPONENT: u8 = 1;

/// One of the daemon's machines, in the order a frame visits them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Machine {
    /// The autopilot link's watch.
    LinkWatch = 0,
    /// The autopilot's boot time (a restart).
    BootWatch,
    /// The vehicle state.
    Telemetry,
    /// The mission and fence kept in step.
    Stores,
    /// The answer to a stream request.
    Streams,
    /// The answer to one of the flight's commands.
    FlightAck,
    /// The parameter protocol.
    Params,
    /// A command for the daemon.
    Command,
}

const MACHINES: [Machine; 8] = [
    Machine::LinkWatch,
    Machine::BootWatch,
    Machine::Telemetry,
    Machine::Stores,
    Machine::Streams,
    Machine::FlightAck,
    Machine::Params,
    Machine::Command,
];

/// The machines a frame goes to.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Route(u8);

impl Route {
    pub const NONE: Route = Route(0);

    fn of(machines: &[Machine]) -> Route {
        Route(machines.iter().fold(0, |b, &m| b | 1 << m as u8))
    }

    pub fn contains(self, m: Machine) -> bool {
        self.0 & 1 << m as u8 != 0
    }

    /// The machines, in the order the frame visits them.
    pub fn machines(self) -> impl Iterator<Item = Machine> {
        MACHINES.into_iter().filter(move |&m| self.contains(m))
    }
}

impl std::ops::BitOr for Route {
    type Output = Route;
    fn bitor(self, r: Route) -> Route {
        Route(self.0 | r.0)
    }
}

/// Whether `frame` is the autopilot's of system `me`.
pub fn from_autopilot(me: u8, frame: &Frame) -> bool {
    frame.sysid == me && frame.compid == AUTOPILOT_COMPONENT
}

/// Whether `frame` is the autopilot's HEARTBEAT (what links a UDP endpoint that learns its
/// peer).
pub fn is_autopilot_heartbeat(me: u8, frame: &Frame) -> bool {
    frame.msgid == HEARTBEAT_DATA::ID && from_autopilot(me, frame)
}

/// Where a frame from the autopilot link goes, for the daemon of system `me` (`msg`: the
/// frame parsed, when every field is valid in the dialect).
pub fn autopilot_link(me: u8, frame: &Frame, msg: Option<&MavMessage>) -> Route {
    use Machine::*;
    let parsed = msg.is_some();
    let mut route = Route::NONE;
    if from_autopilot(me, frame) {
        route = route
            | Route::of(&[LinkWatch])
            | match frame.msgid {
                HEARTBEAT_DATA::ID if parsed => Route::of(&[Telemetry, Stores]),
                HEARTBEAT_DATA::ID => Route::of(&[Stores]),
                SYSTEM_TIME_DATA::ID if parsed => Route::of(&[BootWatch, Telemetry]),
                GLOBAL_POSITION_INT_DATA::ID
                | ATTITUDE_DATA::ID
                | VFR_HUD_DATA::ID
                | WIND_DATA::ID
                    if parsed =>
                {
                    Route::of(&[Telemetry])
                }
                MISSION_CURRENT_DATA::ID
                | MISSION_COUNT_DATA::ID
                | MISSION_ITEM_INT_DATA::ID
                | MISSION_ACK_DATA::ID => Route::of(&[Stores]),
                COMMAND_ACK_DATA::ID => match msg {
                    Some(MavMessage::COMMAND_ACK(a))
                        if (a.target_system, a.target_component) == (me, COMPONENT) =>
                    {
                        if a.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL {
                            Route::of(&[Streams])
                        } else {
                            Route::of(&[FlightAck])
                        }
                    }
                    _ => Route::NONE,
                },
                _ => Route::NONE,
            };
    }
    route
        | match frame.msgid {
            PARAM_REQUEST_LIST_DATA::ID | PARAM_REQUEST_READ_DATA::ID | PARAM_SET_DATA::ID
                if parsed =>
            {
                Route::of(&[Params])
            }
            COMMAND_LONG_DATA::ID | COMMAND_INT_DATA::ID
                if frame.raw_target() == Some((me, COMPONENT)) =>
            {
                Route::of(&[Command])
            }
            _ => Route::NONE,
        }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Machine::*;
    use cotiming_mav::frame::{encode, encode_raw, frames};

    const ME: u8 = 3;

    fn route(sysid: u8, compid: u8, m: &MavMessage) -> Vec<Machine> {
        let f = frames(&encode(sysid, compid, 0, m)).remove(0).unwrap();
        let msg = f.parse().ok();
        autopilot_link(ME, &f, msg.as_ref()).machines().collect()
    }

    fn ack(command: MavCmd, to: (u8, u8)) -> MavMessage {
        MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command,
            result: MavResult::MAV_RESULT_ACCEPTED,
            target_system: to.0,
            target_component: to.1,
            ..Default::default()
        })
    }

    #[test]
    fn the_autopilots_frames_go_to_their_machines_in_order() {
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        assert_eq!(route(ME, 1, &hb), [LinkWatch, Telemetry, Stores]);
        let st = MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA::default());
        assert_eq!(route(ME, 1, &st), [LinkWatch, BootWatch, Telemetry]);
        let pos = MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA::default());
        assert_eq!(route(ME, 1, &pos), [LinkWatch, Telemetry]);
        let cur = MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA::default());
        assert_eq!(route(ME, 1, &cur), [LinkWatch, Stores]);
        let text = MavMessage::STATUSTEXT(STATUSTEXT_DATA::default());
        assert_eq!(route(ME, 1, &text), [LinkWatch]);
        let interval = ack(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, (ME, COMPONENT));
        assert_eq!(route(ME, 1, &interval), [LinkWatch, Streams]);
        let mode = ack(MavCmd::MAV_CMD_DO_SET_MODE, (ME, COMPONENT));
        assert_eq!(route(ME, 1, &mode), [LinkWatch, FlightAck]);
        let theirs = ack(MavCmd::MAV_CMD_DO_SET_MODE, (255, 190));
        assert_eq!(route(ME, 1, &theirs), [LinkWatch]);
    }

    #[test]
    fn others_reach_only_the_parameters_and_the_commands_for_us() {
        let pos = MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA::default());
        // Another system's telemetry, or another component of ours: not the vehicle's state.
        assert!(route(ME + 1, 1, &pos).is_empty());
        assert!(route(ME, 190, &pos).is_empty());
        let list = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA::default());
        assert_eq!(route(255, 190, &list), [Params]);
        let start = |target_component| {
            MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                command: MavCmd::MAV_CMD_MISSION_START,
                target_system: ME,
                target_component,
                ..Default::default()
            })
        };
        assert_eq!(route(255, 190, &start(COMPONENT)), [Command]);
        assert!(route(255, 190, &start(1)).is_empty());
    }

    #[test]
    fn frames_that_do_not_parse_reach_only_who_answers_them() {
        // A command id the dialect has no name for: still answered (UNSUPPORTED).
        let mut payload = [0u8; 33];
        payload[28..30].copy_from_slice(&43999u16.to_le_bytes());
        payload[30] = ME;
        payload[31] = COMPONENT;
        let b = encode_raw(255, 190, 0, COMMAND_LONG_DATA::ID, &payload);
        let f = frames(&b).remove(0).unwrap();
        assert!(f.parse().is_err());
        assert_eq!(
            autopilot_link(ME, &f, None).machines().collect::<Vec<_>>(),
            [Command]
        );
        // A mission item with an unknown command: the download answers it.
        let mut item = [0u8; 38];
        item[30..32].copy_from_slice(&43999u16.to_le_bytes());
        let b = encode_raw(ME, 1, 0, MISSION_ITEM_INT_DATA::ID, &item);
        let f = frames(&b).remove(0).unwrap();
        assert!(f.parse().is_err());
        assert_eq!(
            autopilot_link(ME, &f, None).machines().collect::<Vec<_>>(),
            [LinkWatch, Stores]
        );
    }
}
