//! Where the flight is in a mission, as one enum whose variants own their data:
//!
//! ```text
//!            MISSION_START (stores polled: read again first)       a round begins
//!   Idle ─────────────────────────────> Starting ──> Agreeing <──────────────── Flying
//!    ^  ^  state file's mission ──────────^   │        │   agreed, or failed    ^  │
//!    │  │                                     │        └────────────────────────┘  │
//!    │  └── paused (mode changed by someone else), "mission not started" ──────────┤
//!    │                                                                    arrived   v
//!    └───────────────────────── (a teammate's mission joined: Agreeing) ───── Ending
//! ```
//!
//! - **Idle**: no mission; the autopilot flies its own mode. `paused` when someone else took
//!   the vehicle out of GUIDED in the last one (said in COOP_STATUS).
//! - **Starting**: a mission about to begin: the state file's mission, resumed once the world,
//!   the stores and the telemetry are back, or a MISSION_START answered IN_PROGRESS while an
//!   autopilot without store ids has its mission and fence read again. It keeps the phase it
//!   came from (`before`), to go back to when the start fails; what happens meanwhile (a
//!   teammate's mission joined, a pause) changes that phase, and the start stays pending.
//! - **Agreeing**: in the mission with a round under way: the aircraft holds its course (the
//!   first round) or flies the last plan until the team agrees.
//! - **Flying**: in the mission, the last round settled: on the agreed plan (or, after a round
//!   that failed, the last plan or the hold, until the retry).
//! - **Ending**: arrived (or missed): the end action (COOP_END's mode, asked until seen), and
//!   this member's arrival fixed in its teammates' later rounds.
//!
//! The hold-or-plan the aircraft follows is the pilot's ([`crate::daemon::guidance::pilot`]),
//! not repeated here.

use crate::daemon::flight::resume::Resume;
use cotiming_core::time::{VehicleTime, WallTime};

/// The mission as this member flies it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mission {
    /// Ts no earlier than this (vehicle s): COOP_TS_MIN after the start.
    pub ts_min: Option<VehicleTime>,
    /// The autopilot restarted: hold and re-agree from the first position report of the new
    /// boot.
    pub replan_on_fix: bool,
}

/// A MISSION_START answered IN_PROGRESS while the stores are read again.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartCommand {
    /// Who asked (system, component): the final answer goes there.
    pub asked_by: (u8, u8),
    /// When (wall s).
    pub since: WallTime,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Starting {
    /// The state file's mission, resumed once the world, stores and telemetry are back.
    pub resume: Option<Resume>,
    pub command: Option<StartCommand>,
    /// The phase to go back to if the start fails (Idle, or Ending when arrived), or that
    /// events changed it to meanwhile.
    pub before: Phase,
}

/// The end-of-mission mode asked for and not yet seen in the heartbeat.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndAction {
    pub mode: u32,
    pub name: &'static str,
    /// Times asked.
    pub tries: u32,
    /// Asked again then (vehicle s).
    pub next_at: VehicleTime,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Ending {
    pub mission: Mission,
    pub action: Option<EndAction>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    Idle { paused: bool },
    Starting(Box<Starting>),
    Agreeing(Mission),
    Flying(Mission),
    Ending(Ending),
}

impl Phase {
    /// The phase the flight is in once a start in progress is set aside: the one it would go
    /// back to.
    pub fn settled(&self) -> &Phase {
        match self {
            Phase::Starting(s) => &s.before,
            p => p,
        }
    }

    /// The settled phase, to change: under a start in progress, the one it goes back to (the
    /// start stays pending).
    pub fn settled_mut(&mut self) -> &mut Phase {
        match self {
            Phase::Starting(s) => &mut s.before,
            p => p,
        }
    }

    /// In a team mission (agreeing, flying, or arrived: an arrived member's time is fixed in
    /// the team's later rounds).
    pub fn in_mission(&self) -> bool {
        matches!(
            self.settled(),
            Phase::Agreeing(_) | Phase::Flying(_) | Phase::Ending(_)
        )
    }

    /// In a mission and not arrived.
    pub fn underway(&self) -> bool {
        matches!(self.settled(), Phase::Agreeing(_) | Phase::Flying(_))
    }

    pub fn arrived(&self) -> bool {
        matches!(self.settled(), Phase::Ending(_))
    }

    pub fn paused(&self) -> bool {
        matches!(self.settled(), Phase::Idle { paused: true })
    }

    /// The mission flown, if in one.
    pub fn mission(&self) -> Option<&Mission> {
        match self.settled() {
            Phase::Agreeing(m) | Phase::Flying(m) => Some(m),
            Phase::Ending(e) => Some(&e.mission),
            _ => None,
        }
    }

    pub fn mission_mut(&mut self) -> Option<&mut Mission> {
        match self.settled_mut() {
            Phase::Agreeing(m) | Phase::Flying(m) => Some(m),
            Phase::Ending(e) => Some(&mut e.mission),
            _ => None,
        }
    }

    /// The start in progress, if any.
    pub fn starting(&self) -> Option<&Starting> {
        match self {
            Phase::Starting(s) => Some(s),
            _ => None,
        }
    }

    /// The end action in progress, if any.
    pub fn end_action(&self) -> Option<&EndAction> {
        match self.settled() {
            Phase::Ending(e) => e.action.as_ref(),
            _ => None,
        }
    }

    pub fn end_action_mut(&mut self) -> Option<&mut Option<EndAction>> {
        match self.settled_mut() {
            Phase::Ending(e) => Some(&mut e.action),
            _ => None,
        }
    }
}
