//! What the demo hears on the team link, as a silent peer every daemon counts among its
//! peers (it receives each message a daemon sends to all of them): frames and bytes by sender,
//! and the coordination functions and decisions of every round, reassembled from their
//! chunks, for the report's table and its coordination-function figure.
//!
//! Pure: datagrams in, counts and messages kept.

use std::collections::BTreeMap;

use cotiming_core::cf::Piece;
use cotiming_mav::dialect::cotiming::{COOP_DECISION_DATA, COOP_FUNCTION_DATA, MavMessage};
use cotiming_mav::frame::frames;

/// Pieces per COOP_FUNCTION chunk (the message's arrays).
const CHUNK: usize = 12;

/// One sender's traffic.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Traffic {
    pub frames: u64,
    pub bytes: u64,
}

/// A coordination function as published in one round.
#[derive(Debug, Clone, PartialEq)]
pub struct Function {
    /// Its time zero on the vehicle clock (unix s): piece times are seconds after it.
    pub t0_unix: f64,
    pub delta: f64,
    pub tau: f64,
    pub flags: u8,
    pub pieces: Vec<Piece>,
}

#[derive(Debug, Default)]
pub struct TeamLink {
    /// By sender system id.
    pub traffic: BTreeMap<u8, Traffic>,
    /// Frames that were not MAVLink of the dialect (counted, never fatal).
    pub unreadable: u64,
    chunks: BTreeMap<(u32, u32, u8), BTreeMap<u8, COOP_FUNCTION_DATA>>,
    /// The first decision heard for each (mission, round), with its sender.
    pub decisions: BTreeMap<(u32, u32), (u8, COOP_DECISION_DATA)>,
}

impl TeamLink {
    pub fn on_datagram(&mut self, datagram: &[u8]) {
        for f in frames(datagram) {
            let Ok(f) = f else {
                self.unreadable += 1;
                continue;
            };
            let t = self.traffic.entry(f.sysid).or_default();
            t.frames += 1;
            t.bytes += f.bytes.len() as u64;
            match f.parse() {
                Ok(MavMessage::COOP_FUNCTION(c)) => {
                    self.chunks
                        .entry((c.team_mission, c.round, f.sysid))
                        .or_default()
                        .insert(c.chunk, c);
                }
                Ok(MavMessage::COOP_DECISION(d)) => {
                    self.decisions
                        .entry((d.team_mission, d.round))
                        .or_insert((f.sysid, d));
                }
                Ok(_) => {}
                Err(_) => self.unreadable += 1,
            }
        }
    }

    /// `sender`'s function of a round, if every chunk of it was heard.
    pub fn function(&self, mission: u32, round: u32, sender: u8) -> Option<Function> {
        let cs = self.chunks.get(&(mission, round, sender))?;
        let first = cs.values().next()?;
        let count = usize::from(first.count);
        let mut pieces = Vec::with_capacity(count);
        for k in 0..first.chunks {
            let c = cs.get(&k)?;
            let here = count.saturating_sub(CHUNK * usize::from(k)).min(CHUNK);
            pieces.extend((0..here).map(|j| Piece {
                theta_min: f64::from(c.theta_min[j]),
                theta_max: f64::from(c.theta_max[j]),
                a: f64::from(c.a[j]),
                b: f64::from(c.b[j]),
            }));
        }
        Some(Function {
            t0_unix: first.t0_unix_usec as f64 * 1e-6,
            delta: f64::from(first.delta),
            tau: f64::from(first.tau),
            flags: first.flags.bits(),
            pieces,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cotiming_mav::dialect::cotiming::CoopFunctionFlags;
    use cotiming_mav::frame::encode;

    /// A 14-piece function in two chunks, sent out of order with a decision and a broken
    /// frame: reassembled whole, traffic counted by sender, the broken frame only counted.
    #[test]
    fn functions_are_reassembled_and_traffic_counted() {
        let mut link = TeamLink::default();
        let chunk = |k: u8| {
            let mut c = COOP_FUNCTION_DATA {
                t0_unix_usec: 1_700_000_000_500_000,
                team_mission: 9,
                round: 2,
                delta: 40.0,
                tau: 0.0,
                count: 14,
                chunk: k,
                chunks: 2,
                flags: CoopFunctionFlags::empty(),
                ..Default::default()
            };
            for j in 0..12 {
                let p = 12 * usize::from(k) + j;
                c.theta_min[j] = 100.0 + p as f32;
                c.theta_max[j] = 101.0 + p as f32;
                c.a[j] = 0.5;
                c.b[j] = p as f32;
            }
            encode(2, 191, k, &MavMessage::COOP_FUNCTION(c))
        };
        let (c0, c1) = (chunk(0), chunk(1));
        link.on_datagram(&c1);
        assert!(link.function(9, 2, 2).is_none(), "a chunk is missing");
        let mut both = c0.clone();
        let d = MavMessage::COOP_DECISION(COOP_DECISION_DATA {
            team_mission: 9,
            round: 2,
            ..Default::default()
        });
        both.extend(encode(3, 191, 0, &d));
        link.on_datagram(&both);
        let mut broken = c0.clone();
        let n = broken.len();
        broken[n - 1] ^= 0xff;
        link.on_datagram(&broken);
        let f = link.function(9, 2, 2).unwrap();
        assert_eq!(f.pieces.len(), 14);
        assert_eq!(f.pieces[13].theta_min, 113.0);
        assert_eq!(f.pieces[13].b, 13.0);
        assert!((f.t0_unix - 1_700_000_000.5).abs() < 1e-6);
        assert_eq!(link.traffic[&2].frames, 2);
        assert_eq!(link.traffic[&2].bytes, (c0.len() + c1.len()) as u64);
        assert_eq!(link.traffic[&3].frames, 1);
        assert_eq!(link.decisions[&(9, 2)].0, 3);
        assert_eq!(link.unreadable, 1);
    }
}
