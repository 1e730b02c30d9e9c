//! What the demo hears on the team link, as a silent peer every daemon counts among its
//! peers (it receives each message a daemon sends to all of them): frames and bytes by sender,
//! and the coordination functions and decisions of every round, reassembled from their
//! chunks, for the report's table and its coordination-function figure.
//!
//! Pure: datagrams in, counts and messages kept.

use std::collections::BTreeMap;

use cotiming_core::cf::Piece;
use cotiming_core::cm::Decision;
use cotiming_core::team::wire::{self, Assembly, Vote};
use cotiming_mav::dialect::cotiming::MavMessage;
use cotiming_mav::frame::frames;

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
    /// By transmitting system id (a forwarder's frames count as its own).
    pub traffic: BTreeMap<u8, Traffic>,
    /// Frames that were not MAVLink of the dialect (counted, never fatal).
    pub unreadable: u64,
    /// Functions by (mission, round, sender), reassembled as the daemons do.
    functions: BTreeMap<(u32, u32, u8), wire::Function>,
    assemblies: BTreeMap<(u32, u32, u8), Assembly>,
    /// The votes heard in heartbeats, by (mission, round), by voter.
    pub votes: BTreeMap<(u32, u32), BTreeMap<u8, Vote>>,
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
                    let k = (c.team_mission, c.round, c.sender);
                    if self.functions.contains_key(&k) {
                        continue;
                    }
                    if let Ok(Some(func)) = wire::assemble(&mut self.assemblies, k, &c) {
                        self.functions.insert(k, func);
                    }
                }
                Ok(MavMessage::COOP_PEER(p)) => {
                    if let Some(v) = Vote::from_wire(
                        p.vote_status,
                        p.vote_digest,
                        p.vote_ts_unix_usec,
                        p.vote_cost,
                    ) {
                        self.votes
                            .entry((p.team_mission, p.round))
                            .or_default()
                            .insert(f.sysid, v);
                    }
                }
                Ok(_) => {}
                Err(_) => self.unreadable += 1,
            }
        }
    }

    /// `sender`'s function of a round, if every chunk of it was heard.
    pub fn function(&self, mission: u32, round: u32, sender: u8) -> Option<Function> {
        let f = self.functions.get(&(mission, round, sender))?;
        Some(Function {
            t0_unix: f.t0(),
            delta: f64::from(f.delta),
            tau: f64::from(f.tau),
            flags: f.flags,
            pieces: f.pieces_f64(),
        })
    }

    /// The round's decision computed here from the functions as heard (every member's of its
    /// view, all with one view), with whether every vote heard on it is this decision, digest,
    /// Ts and cost bit for bit: the team's agreement checked from the wire.
    pub fn decision(&self, mission: u32, round: u32) -> Option<(Decision, bool)> {
        let first = self
            .functions
            .range((mission, round, 0)..=(mission, round, u8::MAX))
            .next()?
            .1;
        let view = first.view;
        let fs: Vec<&wire::Function> = view
            .iter()
            .map(|id| self.functions.get(&(mission, round, id)))
            .collect::<Option<Vec<_>>>()?;
        if fs.iter().any(|f| f.view != view) {
            return None;
        }
        let outcome = wire::decide(&fs);
        let vote = Vote::of(wire::digest(mission, round, &view, &fs), &outcome);
        let votes_match = self
            .votes
            .get(&(mission, round))
            .is_some_and(|v| !v.is_empty() && v.values().all(|x| *x == vote));
        outcome.ok().map(|d| (d, votes_match))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cotiming_mav::frame::encode;

    /// A 14-piece function in two chunks, sent out of order with a broken frame:
    /// reassembled whole, traffic counted by sender, the broken frame only counted; the
    /// decision computed from it matches the vote heard.
    #[test]
    fn functions_are_reassembled_and_traffic_counted() {
        use cotiming_core::team::Members;
        let mut link = TeamLink::default();
        let pieces: Vec<Piece> = (0..14)
            .map(|p| Piece {
                theta_min: 100.0 + p as f64,
                theta_max: 101.0 + p as f64,
                a: 0.5,
                b: p as f64,
            })
            .collect();
        let f = wire::Function::new(
            2,
            5,
            9,
            2,
            Members::one(2),
            1_700_000_000_500_000,
            0,
            40.0,
            0.0,
            0,
            &pieces,
        );
        let c = f.chunks();
        let (c0, c1) = (
            encode(2, 191, 0, &MavMessage::COOP_FUNCTION(c[0].clone())),
            encode(2, 191, 1, &MavMessage::COOP_FUNCTION(c[1].clone())),
        );
        link.on_datagram(&c1);
        assert!(link.function(9, 2, 2).is_none(), "a chunk is missing");
        let fs = [&f];
        let outcome = wire::decide(&fs);
        let vote = Vote::of(wire::digest(9, 2, &Members::one(2), &fs), &outcome);
        let p = MavMessage::COOP_PEER(cotiming_mav::dialect::cotiming::COOP_PEER_DATA {
            team_mission: 9,
            round: 2,
            vote_status: vote.status(),
            vote_digest: vote.digest,
            vote_ts_unix_usec: vote.ts_us,
            vote_cost: f32::from_bits(vote.cost_bits),
            ..Default::default()
        });
        let mut both = c0.clone();
        both.extend(encode(3, 191, 0, &p));
        link.on_datagram(&both);
        let mut broken = c0.clone();
        let n = broken.len();
        broken[n - 1] ^= 0xff;
        link.on_datagram(&broken);
        let g = link.function(9, 2, 2).unwrap();
        assert_eq!(g.pieces.len(), 14);
        assert_eq!(g.pieces[13].theta_min, 113.0);
        assert_eq!(g.pieces[13].b, 13.0);
        assert!((g.t0_unix - 1_700_000_000.5).abs() < 1e-6);
        assert_eq!(link.traffic[&2].frames, 2);
        assert_eq!(link.traffic[&2].bytes, (c0.len() + c1.len()) as u64);
        assert_eq!(link.traffic[&3].frames, 1);
        let (d, matches) = link.decision(9, 2).unwrap();
        assert!(matches, "the vote heard is the decision");
        assert_eq!(d, outcome.unwrap());
        assert_eq!(link.unreadable, 1);
    }
}
