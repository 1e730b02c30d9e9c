//! The autopilot link's heartbeat and watch: the daemon's own HEARTBEAT once a second, and
//! the link up at the autopilot's first heartbeat, and declared lost after [`LINK_TIMEOUT_S`]
//! without a frame from it. Any frame keeps it up, not only heartbeats: on a link losing 40% of
//! its datagrams, three heartbeats in a row are lost every 16 s or so, and each false "link
//! lost" used to restart the downloads.
//!
//! Pure: wall time is an argument.

use crate::dialect::cotiming::{
    HEARTBEAT_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState, MavType,
};

/// No autopilot heartbeat for this long (wall s): the link is lost.
pub const LINK_TIMEOUT_S: f64 = 3.0;
/// Our heartbeat period (wall s).
pub const PERIOD_S: f64 = 1.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkEvent {
    Up,
    Lost,
}

/// The daemon's HEARTBEAT: an onboard controller, not an autopilot (so ground stations do not
/// take it for the vehicle).
pub fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

#[derive(Debug, Clone, Default)]
pub struct LinkWatch {
    last_seen: Option<f64>,
    up: bool,
    next_beat: f64,
}

impl LinkWatch {
    pub fn up(&self) -> bool {
        self.up
    }

    /// A heartbeat from the autopilot.
    pub fn heard(&mut self, now: f64) -> Option<LinkEvent> {
        self.last_seen = Some(now);
        if self.up {
            return None;
        }
        self.up = true;
        Some(LinkEvent::Up)
    }

    /// Another frame from the autopilot: the link, once up, is alive.
    pub fn alive(&mut self, now: f64) {
        if self.up {
            self.last_seen = Some(now);
        }
    }

    /// Time passing: whether our heartbeat is due, and a lost link.
    pub fn tick(&mut self, now: f64) -> (bool, Option<LinkEvent>) {
        let beat = now >= self.next_beat;
        if beat {
            self.next_beat = now + PERIOD_S;
        }
        let alive = self.last_seen.is_some_and(|t| now - t < LINK_TIMEOUT_S);
        if self.up && !alive {
            self.up = false;
            return (beat, Some(LinkEvent::Lost));
        }
        (beat, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beats_once_a_second_and_watches_the_autopilot() {
        let mut w = LinkWatch::default();
        let mut beats = 0;
        let mut events = Vec::new();
        for k in 0..200u32 {
            let t = f64::from(k) * 0.05;
            // The autopilot beats once a second until 3 s, is silent until 8 s, then beats.
            if !(80..160).contains(&k) && k % 20 == 0 {
                events.extend(w.heard(t).map(|e| (t, e)));
            }
            let (beat, ev) = w.tick(t);
            beats += usize::from(beat);
            events.extend(ev.map(|e| (t, e)));
        }
        assert_eq!(beats, 10);
        assert_eq!(events.len(), 3, "{events:?}");
        assert_eq!(events[0], (0.0, LinkEvent::Up));
        // Last heard at 3 s: lost at 6 s, up at 8 s.
        assert_eq!(events[1].1, LinkEvent::Lost);
        assert!((events[1].0 - 6.0).abs() < 0.06, "{events:?}");
        assert_eq!(events[2].1, LinkEvent::Up);
        assert!((events[2].0 - 8.0).abs() < 0.06);
    }

    #[test]
    fn other_frames_keep_the_link_up_but_do_not_bring_it_up() {
        let mut w = LinkWatch::default();
        w.alive(0.0);
        assert_eq!(w.tick(0.1).1, None);
        assert!(!w.up(), "only a heartbeat brings the link up");
        assert_eq!(w.heard(1.0), Some(LinkEvent::Up));
        // Heartbeats lost for 9 s, positions still coming: the link stays up.
        for k in 0..90 {
            let t = 1.0 + f64::from(k) * 0.1;
            w.alive(t);
            assert_eq!(w.tick(t).1, None, "at {t}");
        }
        // Then silence: lost 3 s after the last frame.
        assert_eq!(w.tick(11.85).1, None);
        assert_eq!(w.tick(12.95).1, Some(LinkEvent::Lost));
    }
}
