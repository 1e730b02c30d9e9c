//! The autopilot link's heartbeat and watch: the daemon's own HEARTBEAT once a second, and
//! the link up at the autopilot's first heartbeat, and declared lost after [`LINK_TIMEOUT_S`]
//! without a frame from it. Any frame keeps it up, not only heartbeats: on a link losing 40% of
//! its datagrams, three heartbeats in a row are lost every 16 s or so, and each false "link
//! lost" used to restart the downloads.
//!
//! Pure: wall time is an argument.

use cotiming_core::time::WallTime;
use cotiming_mav::dialect::cotiming::{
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
    last_seen: Option<WallTime>,
    up: bool,
    next_beat: WallTime,
}

impl LinkWatch {
    pub fn up(&self) -> bool {
        self.up
    }

    /// A heartbeat from the autopilot.
    pub fn heard(&mut self, now: WallTime) -> Option<LinkEvent> {
        self.last_seen = Some(now);
        if self.up {
            return None;
        }
        self.up = true;
        Some(LinkEvent::Up)
    }

    /// Another frame from the autopilot: the link, once up, is alive.
    pub fn alive(&mut self, now: WallTime) {
        if self.up {
            self.last_seen = Some(now);
        }
    }

    /// Time passing: whether our heartbeat is due, and a lost link.
    pub fn tick(&mut self, now: WallTime) -> (bool, Option<LinkEvent>) {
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

/// Boot time going back by more than this (ms) is a restart, not jitter.
pub const RESTART_BACK_MS: u32 = 2_000;

/// Notices an autopilot that restarted under the daemon (a SITL started again, a flight
/// controller rebooted, too fast for the link to be declared lost): its boot time in
/// SYSTEM_TIME goes back, and stays back on the next report (a single frame going back, a
/// forged or damaged one, is not believed). Pure: wall time is an argument.
#[derive(Debug, Clone, Default)]
pub struct BootWatch {
    last: Option<u32>,
    /// A boot time that went back, waiting for a second report to agree: (boot ms, wall s).
    candidate: Option<(u32, WallTime)>,
}

impl BootWatch {
    /// The boot time of a SYSTEM_TIME received at `now`: `Some((before_ms, after_ms))` once a
    /// restart is certain.
    pub fn on_boot_ms(&mut self, now: WallTime, ms: u32) -> Option<(u32, u32)> {
        let Some(last) = self.last else {
            self.last = Some(ms);
            return None;
        };
        if ms.saturating_add(RESTART_BACK_MS) >= last {
            self.candidate = None;
            self.last = Some(last.max(ms));
            return None;
        }
        match self.candidate {
            // Advanced since the first report at up to 100x the wall clock (a fast SITL).
            Some((c, at)) if ms >= c && ((ms - c) as f64) <= (now - at).max(0.0) * 1e5 + 2e3 => {
                self.candidate = None;
                self.last = Some(ms);
                Some((last, ms))
            }
            _ => {
                self.candidate = Some((ms, now));
                None
            }
        }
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
                events.extend(w.heard(WallTime(t)).map(|e| (t, e)));
            }
            let (beat, ev) = w.tick(WallTime(t));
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
        w.alive(WallTime(0.0));
        assert_eq!(w.tick(WallTime(0.1)).1, None);
        assert!(!w.up(), "only a heartbeat brings the link up");
        assert_eq!(w.heard(WallTime(1.0)), Some(LinkEvent::Up));
        // Heartbeats lost for 9 s, positions still coming: the link stays up.
        for k in 0..90 {
            let t = 1.0 + f64::from(k) * 0.1;
            w.alive(WallTime(t));
            assert_eq!(w.tick(WallTime(t)).1, None, "at {t}");
        }
        // Then silence: lost 3 s after the last frame.
        assert_eq!(w.tick(WallTime(11.85)).1, None);
        assert_eq!(w.tick(WallTime(12.95)).1, Some(LinkEvent::Lost));
    }

    #[test]
    fn a_restart_is_boot_time_going_back_and_staying_back() {
        let mut w = BootWatch::default();
        assert_eq!(w.on_boot_ms(WallTime(0.0), 300_000), None);
        assert_eq!(w.on_boot_ms(WallTime(1.0), 301_000), None);
        // Jitter, and a single frame far back (forged or damaged): nothing.
        assert_eq!(w.on_boot_ms(WallTime(2.0), 300_500), None);
        assert_eq!(w.on_boot_ms(WallTime(2.1), 1_000), None);
        assert_eq!(w.on_boot_ms(WallTime(3.0), 303_000), None);
        // Restarted: back, and the next report agrees.
        assert_eq!(w.on_boot_ms(WallTime(10.0), 500), None);
        assert_eq!(w.on_boot_ms(WallTime(11.0), 1_500), Some((303_000, 1_500)));
        assert_eq!(w.on_boot_ms(WallTime(12.0), 2_500), None);
        // The same at 20x (a fast SITL): boot time runs ahead of the wall clock.
        let mut w = BootWatch::default();
        w.on_boot_ms(WallTime(0.0), 600_000);
        assert_eq!(w.on_boot_ms(WallTime(1.0), 100), None);
        assert_eq!(w.on_boot_ms(WallTime(1.1), 2_100), Some((600_000, 2_100)));
    }
}
