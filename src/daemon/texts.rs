//! What the daemon says to the ground station: STATUSTEXT (through the autopilot, which routes
//! it on) and the log, for every text alike.
//!
//! - Long texts go out in MAVLink 2 chunks of 50 bytes with one id ([`statustext`]).
//! - Repeated texts are held back ([`Repeats`]): a ground station flooding a command
//!   (MISSION_START 1,000 times a second, a refused PARAM_SET) would otherwise get a
//!   STATUSTEXT and a log line for each, a flood out for a flood in. The first of a kind is said
//!   at once; the same text again within [`REPEAT_WINDOW_S`] is counted, not said, and the count
//!   is said when the window ends, so nothing is lost but the copies.
//! - Notices from before the autopilot link was up (a corrupt state file at start) are logged
//!   at once and said by STATUSTEXT when the link comes up, and again [`NOTICE_REPEATS`] times
//!   [`NOTICE_EVERY_S`] apart for a ground station that connects later ([`Notices`]).
//!
//! Pure: wall time in, the messages to send out.

use cotiming_core::time::WallTime;
use std::collections::BTreeMap;

use cotiming_mav::dialect::cotiming::{MavMessage, MavSeverity, STATUSTEXT_DATA};

/// The same text is said at most once in this long (wall s).
pub const REPEAT_WINDOW_S: f64 = 5.0;
/// Most distinct texts tracked at once: a flood of ever-new texts cannot grow memory without
/// bound (past it, texts are said without the check).
const MAX_TRACKED: usize = 64;

#[derive(Debug, Clone, Default)]
struct Seen {
    since: WallTime,
    held: u64,
}

#[derive(Debug, Clone, Default)]
pub struct Repeats {
    seen: BTreeMap<(u8, String), Seen>,
    /// Copies held back in all, for the status and tests.
    pub held_total: u64,
}

impl Repeats {
    /// Whether to say `text` now (false: a copy within the window, counted).
    pub fn admit(&mut self, now: WallTime, severity: MavSeverity, text: &str) -> bool {
        let key = (severity as u8, text.to_string());
        if let Some(s) = self.seen.get_mut(&key) {
            if now - s.since < REPEAT_WINDOW_S {
                s.held += 1;
                self.held_total += 1;
                return false;
            }
        }
        if self.seen.len() >= MAX_TRACKED && !self.seen.contains_key(&key) {
            return true;
        }
        self.seen.insert(
            key,
            Seen {
                since: now,
                held: 0,
            },
        );
        true
    }

    /// Time passing: for each text whose window ended with copies held, what to say instead
    /// of them.
    pub fn tick(&mut self, now: WallTime) -> Vec<(MavSeverity, String)> {
        let mut out = Vec::new();
        self.seen.retain(|(sev, text), s| {
            if now - s.since < REPEAT_WINDOW_S {
                return true;
            }
            if s.held > 0 {
                let severity = severity_of(*sev);
                out.push((
                    severity,
                    format!("{text} (repeated {}x in {REPEAT_WINDOW_S:.0} s)", s.held),
                ));
            }
            false
        });
        out
    }
}

/// A notice from the start is said again this often...
pub const NOTICE_EVERY_S: f64 = 10.0;
/// ...this many times after the first.
pub const NOTICE_REPEATS: u32 = 3;

/// STATUSTEXT messages for `text`, split into 50-byte chunks (MAVLink 2 chunk ids when long).
pub fn statustext(severity: MavSeverity, text: &str, id: u16) -> Vec<MavMessage> {
    let bytes = text.as_bytes();
    let chunks: Vec<&[u8]> = bytes.chunks(50).collect();
    let many = chunks.len() > 1;
    chunks
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let mut t = [0u8; 50];
            t[..c.len()].copy_from_slice(c);
            MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity,
                text: t.into(),
                id: if many { id } else { 0 },
                chunk_seq: i as u8,
            })
        })
        .collect()
}

/// A text in the log at its severity.
pub fn log(severity: MavSeverity, text: &str) {
    match severity {
        MavSeverity::MAV_SEVERITY_EMERGENCY
        | MavSeverity::MAV_SEVERITY_ALERT
        | MavSeverity::MAV_SEVERITY_CRITICAL
        | MavSeverity::MAV_SEVERITY_ERROR => tracing::error!("{text}"),
        MavSeverity::MAV_SEVERITY_WARNING => tracing::warn!("{text}"),
        _ => tracing::info!("{text}"),
    }
}

/// One notice from before the autopilot link was up.
#[derive(Debug, Clone)]
struct Notice {
    severity: MavSeverity,
    text: String,
    /// How many times it was said by STATUSTEXT.
    said: u32,
    /// When it is said again (wall s).
    next_at: WallTime,
}

/// The notices still to be said again.
#[derive(Debug, Clone, Default)]
pub struct Notices(Vec<Notice>);

impl Notices {
    /// Logged now, said by STATUSTEXT when the autopilot link comes up.
    pub fn push(&mut self, severity: MavSeverity, text: String) {
        log(severity, &text);
        self.0.push(Notice {
            severity,
            text,
            said: 0,
            next_at: WallTime::INFINITY,
        });
    }

    /// The notices due now (all of them when the link comes up), not logged again.
    pub fn due(&mut self, now: WallTime, link_up: bool) -> Vec<(MavSeverity, String)> {
        let mut due = Vec::new();
        for n in &mut self.0 {
            if (link_up && n.said == 0) || now >= n.next_at {
                n.said += 1;
                n.next_at = now + NOTICE_EVERY_S;
                due.push((n.severity, n.text.clone()));
            }
        }
        self.0.retain(|n| n.said <= NOTICE_REPEATS);
        due
    }
}

fn severity_of(v: u8) -> MavSeverity {
    use MavSeverity::*;
    [
        MAV_SEVERITY_EMERGENCY,
        MAV_SEVERITY_ALERT,
        MAV_SEVERITY_CRITICAL,
        MAV_SEVERITY_ERROR,
        MAV_SEVERITY_WARNING,
        MAV_SEVERITY_NOTICE,
        MAV_SEVERITY_INFO,
        MAV_SEVERITY_DEBUG,
    ]
    .get(v as usize)
    .copied()
    .unwrap_or(MAV_SEVERITY_INFO)
}

#[cfg(test)]
mod tests {
    use super::*;
    use MavSeverity::*;

    #[test]
    fn a_flood_of_one_text_is_said_once_then_counted() {
        let mut r = Repeats::default();
        let said = (0..5000)
            .filter(|k| {
                r.admit(
                    WallTime(*k as f64 * 0.001),
                    MAV_SEVERITY_INFO,
                    "already in progress",
                )
            })
            .count();
        assert_eq!(said, 1);
        // Another text, or the same at another severity, is not held back by it.
        assert!(r.admit(WallTime(4.9), MAV_SEVERITY_WARNING, "already in progress"));
        assert!(r.admit(WallTime(4.9), MAV_SEVERITY_INFO, "something else"));
        assert!(r.tick(WallTime(4.99)).is_empty(), "window still open");
        let summary = r.tick(WallTime(5.0));
        assert_eq!(summary.len(), 1);
        assert_eq!(summary[0].0, MAV_SEVERITY_INFO);
        assert_eq!(summary[0].1, "already in progress (repeated 4999x in 5 s)");
        assert_eq!(r.held_total, 4999);
        // The window over, the text is said again at once.
        assert!(r.admit(WallTime(5.1), MAV_SEVERITY_INFO, "already in progress"));
    }

    #[test]
    fn ever_new_texts_do_not_grow_memory() {
        let mut r = Repeats::default();
        for k in 0..10_000 {
            assert!(r.admit(WallTime(0.0), MAV_SEVERITY_INFO, &format!("text {k}")));
        }
        assert!(r.seen.len() <= MAX_TRACKED);
        assert!(r.tick(WallTime(10.0)).is_empty());
        assert!(r.seen.is_empty());
    }

    #[test]
    fn long_statustext_is_chunked() {
        let text = "x".repeat(120);
        let m = statustext(MavSeverity::MAV_SEVERITY_INFO, &text, 7);
        assert_eq!(m.len(), 3);
        for (i, msg) in m.iter().enumerate() {
            match msg {
                MavMessage::STATUSTEXT(s) => {
                    assert_eq!((s.id, s.chunk_seq as usize), (7, i));
                }
                _ => panic!(),
            }
        }
        assert_eq!(
            statustext(MavSeverity::MAV_SEVERITY_INFO, "short", 7).len(),
            1
        );
    }

    #[test]
    fn severities_round_trip() {
        for s in [
            MAV_SEVERITY_EMERGENCY,
            MAV_SEVERITY_WARNING,
            MAV_SEVERITY_DEBUG,
        ] {
            assert_eq!(severity_of(s as u8), s);
        }
    }
}
