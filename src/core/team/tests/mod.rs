//! The agreement machine on an injected broadcast medium that drops (per receiver), delays,
//! duplicates and reorders, with links cut one way, and injected time: every member reaches
//! the same decision whatever the delivery order, never from an incomplete set, equal to the
//! brute-force optimum of the functions on the wire; members dropped and re-admitted
//! converge again.

use super::wire::Function;
use super::*;
use cotiming_mav::dialect::cotiming::{COOP_PEER_DATA, CoopPeerState};
use cotiming_mav::frame::{encode, frames};
use proptest::prelude::*;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

mod hostile;
mod network;
mod scale;

/// A seeded broadcast medium: each datagram reaches each receiver or not at random (and
/// never over a cut link), late by up to `max_delay`, sometimes twice.
pub(super) struct Net {
    rng: u64,
    pub loss: f64,
    dup: f64,
    max_delay: f64,
    /// (delivery time in ns, sequence) -> (to, from, message)
    queue: BinaryHeap<Reverse<(u64, u64, usize)>>,
    items: BTreeMap<u64, (usize, u8, MavMessage)>,
    seq: u64,
    /// Links that carry nothing: (to, from) by index.
    pub cut: BTreeSet<(usize, usize)>,
    pub sent: Vec<u64>,
    pub bytes: Vec<u64>,
}

impl Net {
    pub fn new(seed: u64, loss: f64, dup: f64, max_delay: f64) -> Net {
        Net {
            rng: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
            loss,
            dup,
            max_delay,
            queue: BinaryHeap::new(),
            items: BTreeMap::new(),
            seq: 0,
            cut: BTreeSet::new(),
            sent: Vec::new(),
            bytes: Vec::new(),
        }
    }

    fn uniform(&mut self) -> f64 {
        // xorshift64*
        self.rng ^= self.rng >> 12;
        self.rng ^= self.rng << 25;
        self.rng ^= self.rng >> 27;
        (self.rng.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// `msg` from member index `from` (system id `id`) to every other of `n`.
    fn broadcast(&mut self, now: f64, from: usize, id: u8, n: usize, msg: &MavMessage) {
        let bytes = encode(id, 191, 0, msg);
        if self.sent.len() < n {
            self.sent.resize(n, 0);
            self.bytes.resize(n, 0);
        }
        self.sent[from] += 1;
        self.bytes[from] += bytes.len() as u64;
        // Through the real framing once: what every receiver decodes.
        let Some(Ok(frame)) = frames(&bytes).into_iter().next() else {
            panic!("unframable")
        };
        let back = frame.parse().expect("parses");
        for to in 0..n {
            if to == from || self.cut.contains(&(to, from)) {
                continue;
            }
            let copies = if self.uniform() < self.dup { 2 } else { 1 };
            for _ in 0..copies {
                if self.uniform() < self.loss {
                    continue;
                }
                let at = ((now + self.max_delay * self.uniform()) * 1e9) as u64;
                self.seq += 1;
                self.queue.push(Reverse((at, self.seq, to)));
                self.items.insert(self.seq, (to, id, back.clone()));
            }
        }
    }

    /// Datagrams due by `now`, in delivery order.
    fn due(&mut self, now: f64) -> Vec<(usize, u8, MavMessage)> {
        let limit = (now * 1e9) as u64;
        let mut v = Vec::new();
        while let Some(Reverse((at, seq, _))) = self.queue.peek().copied() {
            if at > limit {
                break;
            }
            self.queue.pop();
            if let Some(item) = self.items.remove(&seq) {
                v.push(item);
            }
        }
        v
    }
}

pub(super) struct Sim {
    pub teams: Vec<Team>,
    pub offers: Vec<Offer>,
    /// Members that publish when asked (a member that never does blocks its rounds).
    pub answers: Vec<bool>,
    /// Members whose traffic is cut (killed).
    pub down: Vec<bool>,
    pub net: Net,
    pub t: f64,
    pub agreed: Vec<Vec<Agreement>>,
    pub failed: Vec<Vec<(u32, CmError)>>,
    pub notes: Vec<Vec<String>>,
    pub published: BTreeMap<(u8, u32, u32), Function>,
    pending_publish: Vec<(f64, usize, u32, u32)>,
    /// Frames injected: (at, to, from id, message).
    pub inject: Vec<(f64, usize, u8, MavMessage)>,
}

impl Sim {
    pub fn new(offers: Vec<Offer>, net: Net) -> Sim {
        let n = offers.len();
        let roster = Members::range(1, n as u8);
        let mut teams: Vec<Team> = (1..=n as u8)
            .map(|i| Team::new(i, roster, 1000 + i as u32))
            .collect();
        for t in &mut teams {
            t.set_ready(true);
        }
        Sim {
            teams,
            offers,
            answers: vec![true; n],
            down: vec![false; n],
            net,
            t: 0.0,
            agreed: vec![Vec::new(); n],
            failed: vec![Vec::new(); n],
            notes: vec![Vec::new(); n],
            published: BTreeMap::new(),
            pending_publish: Vec::new(),
            inject: Vec::new(),
        }
    }

    pub fn handle(&mut self, i: usize, events: Vec<Event>) {
        let n = self.teams.len();
        for e in events {
            match e {
                Event::Send(_, msg) => {
                    if self.down[i] {
                        continue;
                    }
                    if let MavMessage::COOP_FUNCTION(c) = &msg
                        && c.sender == self.teams[i].me()
                        && c.chunk == 0
                        && c.count <= PIECES as u8
                    {
                        // Recorded from the wire: what the member really published.
                        let mut a = Assembly::new(c).unwrap();
                        a.add(c).unwrap();
                        if let Some(f) = a.function() {
                            self.published
                                .entry((f.sender, f.mission, f.round))
                                .or_insert(f);
                        }
                    }
                    let id = self.teams[i].me();
                    self.net.broadcast(self.t, i, id, n, &msg);
                }
                Event::NeedFunction { mission, round } if self.answers[i] => {
                    // Planning takes a little while.
                    self.pending_publish
                        .push((self.t + 0.01, i, mission, round));
                }
                Event::Agreed(a) => self.agreed[i].push(a),
                Event::Failed { round, error, .. } => self.failed[i].push((round, error)),
                Event::Note(s) => self.notes[i].push(s),
                _ => {}
            }
        }
    }

    pub fn step(&mut self, dt: f64) {
        self.t += dt;
        let t = self.t;
        let due: Vec<(f64, usize, u32, u32)> = self
            .pending_publish
            .iter()
            .copied()
            .filter(|p| p.0 <= t)
            .collect();
        self.pending_publish.retain(|p| p.0 > t);
        for (_, i, m, r) in due {
            if self.down[i] {
                continue;
            }
            let mut ev = Vec::new();
            let offer = self.offers[i].clone();
            self.teams[i].publish(WallTime(t), m, r, &offer, &mut ev);
            self.handle(i, ev);
        }
        let inject: Vec<(f64, usize, u8, MavMessage)> =
            self.inject.iter().filter(|x| x.0 <= t).cloned().collect();
        self.inject.retain(|x| x.0 > t);
        for (_, to, from, msg) in inject {
            let mut ev = Vec::new();
            self.teams[to].receive(WallTime(t), from, &msg, &mut ev);
            self.handle(to, ev);
        }
        for (to, from, msg) in self.net.due(t) {
            if self.down[to] {
                continue;
            }
            let mut ev = Vec::new();
            self.teams[to].receive(WallTime(t), from, &msg, &mut ev);
            self.handle(to, ev);
        }
        if (self.t * 100.0).round() as u64 % 2 == 0 {
            for i in 0..self.teams.len() {
                if self.down[i] {
                    continue;
                }
                let mut ev = Vec::new();
                self.teams[i].tick(WallTime(t), &mut ev);
                self.handle(i, ev);
            }
        }
    }

    pub fn run_until(&mut self, end: f64) {
        while self.t < end {
            self.step(0.01);
        }
    }

    pub fn start(&mut self, i: usize) {
        let mut ev = Vec::new();
        self.teams[i].start_mission(WallTime(self.t), &mut ev);
        self.handle(i, ev);
    }

    /// Runs until every live member has agreed (more than `before[i]` agreements), up to
    /// `limit`; the time it took.
    pub fn until_agreed(&mut self, limit: f64) -> Option<f64> {
        let before: Vec<usize> = self.agreed.iter().map(Vec::len).collect();
        let t0 = self.t;
        while self.t < t0 + limit {
            self.step(0.01);
            let all =
                (0..self.teams.len()).all(|i| self.down[i] || self.agreed[i].len() > before[i]);
            if all && self.same_last() {
                return Some(self.t - t0);
            }
        }
        None
    }

    fn same_last(&self) -> bool {
        let mut last: Option<(u32, u32, [u8; 16])> = None;
        for (i, l) in self.agreed.iter().enumerate() {
            if self.down[i] {
                continue;
            }
            let Some(a) = l.last() else { return false };
            let k = (a.mission, a.round, a.digest);
            if last.is_some_and(|x| x != k) {
                return false;
            }
            last = Some(k);
        }
        true
    }

    /// Every agreement was made on the complete set of functions its members published.
    pub fn check_complete(&self) -> Result<(), TestCaseError> {
        for list in &self.agreed {
            for a in list {
                let got: Vec<u8> = a.functions.iter().map(|f| f.sender).collect();
                let want: Vec<u8> = a.members.iter().collect();
                prop_assert_eq!(got, want);
                for f in &a.functions {
                    if f.chunks().len() == 1 && !f.abstains() {
                        let p = self.published.get(&(f.sender, a.mission, a.round));
                        prop_assert_eq!(Some(f), p, "a function nobody published");
                    }
                    prop_assert_eq!(f.view, a.members);
                }
                let fs: Vec<&Function> = a.functions.iter().collect();
                prop_assert_eq!(a.digest, wire::digest(a.mission, a.round, &a.members, &fs));
            }
        }
        Ok(())
    }

    /// The last agreement of every live member, which must be one and the same.
    pub fn common(&self) -> Result<Agreement, TestCaseError> {
        let mut last: Option<&Agreement> = None;
        for (i, list) in self.agreed.iter().enumerate() {
            if self.down[i] {
                continue;
            }
            let a = list.last();
            prop_assert!(a.is_some(), "member {} never agreed", i + 1);
            let a = a.unwrap();
            if let Some(b) = last {
                prop_assert_eq!(
                    (a.mission, a.round, a.digest),
                    (b.mission, b.round, b.digest)
                );
                prop_assert_eq!(a.decision.ts.to_bits(), b.decision.ts.to_bits());
                prop_assert_eq!(&a.decision.members, &b.decision.members);
            }
            last = Some(a);
        }
        Ok(last.unwrap().clone())
    }
}

/// Functions of at most this many pieces are recorded as published from their one chunk.
const PIECES: usize = wire::PIECES_PER_CHUNK;

pub(super) fn offer_of(
    pieces: Vec<(f64, f64, f64, f64)>,
    delta: f32,
    tau: f32,
    t0_us: u64,
) -> Offer {
    Offer {
        t0_us,
        ts_min_us: 0,
        delta,
        tau,
        flags: 0,
        pieces: pieces
            .into_iter()
            .map(|(lo, w, a, b)| Piece {
                theta_min: lo,
                theta_max: lo + w,
                a,
                b,
            })
            .collect(),
    }
}

/// `n` members with ten pieces each, all feasible together.
pub(super) fn offers(n: usize) -> Vec<Offer> {
    (0..n)
        .map(|i| {
            let lo = 190.0 + (i % 7) as f64 * 3.0;
            let p = (0..10)
                .map(|k| (lo + 3.0 * k as f64, 40.0, 0.05, 3e4))
                .collect();
            offer_of(p, 0.0, 0.0, 1_800_000_000_000_000)
        })
        .collect()
}

fn arb_offers() -> impl Strategy<Value = Vec<Offer>> {
    let piece = (150.0..250.0f64, 5.0..120.0f64, 0.0..2.0f64, 0.0..4e4f64);
    let uav = (
        prop::collection::vec(piece, 1..20),
        0.0..40.0f32,
        0.0..30.0f32,
        0u64..20_000_000,
    );
    prop::collection::vec(uav, 2..5).prop_map(|uavs| {
        uavs.into_iter()
            .enumerate()
            .map(|(i, (ps, d, t, t0))| {
                let delta = if i == 0 { 0.0 } else { d.round() };
                offer_of(ps, delta, t.round(), 1_800_000_000_000_000 + t0)
            })
            .collect()
    })
}

/// Brute force over the decoded functions: the same optimum (to 1e-9 relative).
fn check_optimal(a: &Agreement) -> Result<(), TestCaseError> {
    // Times relative to the earliest t0, so the brute force's golden-section search is not
    // limited by the resolution of absolute unix times.
    let mut members: Vec<crate::cm::Member> = a
        .functions
        .iter()
        .filter(|f| !f.abstains())
        .map(|f| f.member().unwrap())
        .collect();
    let t_ref = members.iter().map(|m| m.t0).fold(f64::INFINITY, f64::min);
    for m in &mut members {
        m.t0 -= t_ref;
    }
    let (_, best) = crate::testkit::oracle::cm_brute_force(&members).expect("a feasible set");
    let got = a.decision.cost;
    prop_assert!(
        (got - best).abs() <= 1e-9 * best.abs().max(1.0),
        "cm {got} vs brute {best}"
    );
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// 30% loss, duplicates, delays up to 0.3 s: every member ends on the same decision, made
    /// from the complete set, and it is the brute-force optimum of those wire functions.
    #[test]
    fn same_decision_whatever_the_delivery(offers in arb_offers(), seed in 0u64..1_000_000,
                                           loss in 0.0..0.3f64, dup in 0.0..0.3f64) {
        let n = offers.len();
        let mut sim = Sim::new(offers, Net::new(seed, loss, dup, 0.3));
        sim.run_until(1.0);
        sim.start((seed % n as u64) as usize);
        sim.run_until(12.0);
        sim.check_complete()?;
        let feasible = sim.failed.iter().all(|f| f.is_empty());
        if feasible {
            let a = sim.common()?;
            prop_assert_eq!(a.members, Members::range(1, n as u8));
            check_optimal(&a)?;
        } else {
            // Infeasible: every member failed the same round, none agreed on it.
            for i in 0..n {
                prop_assert!(!sim.failed[i].is_empty(), "member {} did not fail", i + 1);
                prop_assert!(sim.agreed[i].is_empty(), "member {} agreed", i + 1);
            }
            let members: Vec<crate::cm::Member> = sim.published.values()
                .filter(|f| f.round == sim.failed[0][0].0)
                .map(|f| f.member().unwrap()).collect();
            prop_assert!(crate::testkit::oracle::cm_brute_force(&members).is_none());
        }
    }

    /// A member killed after the agreement: the rest re-agree without it within the silence
    /// time and a little more; brought back, it is re-admitted and everyone agrees again.
    #[test]
    fn drop_and_rejoin(offers in arb_offers(), seed in 0u64..1_000_000, loss in 0.0..0.2f64) {
        let n = offers.len();
        let mut sim = Sim::new(offers, Net::new(seed, loss, 0.05, 0.1));
        sim.run_until(1.0);
        sim.start(0);
        sim.run_until(8.0);
        let feasible = sim.failed.iter().all(|f| f.is_empty());
        prop_assume!(feasible);
        let first = sim.common()?;
        let k = n - 1;
        sim.down[k] = true;
        let killed = sim.t;
        sim.run_until(killed + SILENCE_S + 3.0);
        sim.check_complete()?;
        let without = sim.common()?;
        prop_assert!(after(without.round, first.round));
        prop_assert!(!without.members.contains(k as u8 + 1));
        sim.down[k] = false;
        sim.run_until(sim.t + 6.0);
        sim.check_complete()?;
        let back = sim.common()?;
        prop_assert_eq!(back.members, Members::range(1, n as u8));
        check_optimal(&back)?;
    }
}

/// A member that is alive but never publishes (its planner is stuck): nobody decides until it
/// is left out, then the rest agree without it, every member alike.
#[test]
fn a_member_that_never_publishes_is_left_out() {
    let mut sim = Sim::new(offers(3), Net::new(3, 0.0, 0.0, 0.01));
    sim.answers[2] = false;
    sim.run_until(1.0);
    sim.start(0);
    sim.run_until(1.0 + FUNCTION_WAIT_S - 0.2);
    assert!(
        sim.agreed.iter().all(|a| a.is_empty()),
        "no decision from an incomplete set"
    );
    sim.run_until(1.0 + FUNCTION_WAIT_S + 2.0);
    for i in 0..2 {
        let a = sim.agreed[i].last().expect("agreed without UAV 3");
        assert_eq!(a.members, Members::range(1, 2));
        assert!(
            sim.notes[i]
                .iter()
                .any(|n| n.contains("no function from UAV 3")),
            "{:?}",
            sim.notes[i]
        );
    }
    sim.check_complete().unwrap();
}

/// One member alone decides at once, with no network at all; a repeated start is idempotent.
#[test]
fn a_team_of_one() {
    let mut t = Team::new(5, Members::EMPTY, 1);
    t.set_ready(true);
    assert!(t.solo());
    let mut ev = Vec::new();
    assert!(t.start_mission(WallTime(0.0), &mut ev));
    assert!(ev.contains(&Event::NeedFunction {
        mission: 1,
        round: 1
    }));
    let offer = offer_of(vec![(100.0, 50.0, 0.01, 1e4)], 0.0, 0.0, 2_000_000);
    let mut ev = Vec::new();
    t.publish(WallTime(0.0), 1, 1, &offer, &mut ev);
    let a = ev
        .iter()
        .find_map(|e| match e {
            Event::Agreed(a) => Some(a.clone()),
            _ => None,
        })
        .expect("agreed");
    assert_eq!(a.members, Members::one(5));
    assert!(!ev.iter().any(|e| matches!(e, Event::Send(..))), "no link");
    // phi = 0.01 theta + 1e4 / theta is least at theta = 1000, past the range: its end.
    let mine = a.assignment(5).unwrap();
    assert_eq!(mine.theta, 150.0);
    assert_eq!(a.decision.ts, 2.0 + 150.0);
    let mut ev = Vec::new();
    assert!(!t.start_mission(WallTime(1.0), &mut ev));
    assert!(ev.is_empty());
}

#[test]
fn offline_agreement_matches_the_cm() {
    let offers = vec![
        (
            1,
            offer_of(
                vec![(100.0, 60.0, 0.5, 4e3), (130.0, 40.0, 0.1, 9e3)],
                0.0,
                0.0,
                0,
            ),
        ),
        (2, offer_of(vec![(120.0, 30.0, 0.3, 5e3)], 0.0, 0.0, 0)),
        (3, offer_of(vec![(90.0, 100.0, 0.2, 2e3)], 0.0, 0.0, 0)),
    ];
    let a = agree_offline(&offers).unwrap();
    assert_eq!(a.members, Members::range(1, 3));
    let fs: Vec<&Function> = a.functions.iter().collect();
    assert_eq!(a.decision, wire::decide(&fs).unwrap());
}

pub(super) fn peer(mission: u32, round: u32, state: CoopPeerState, inc: u32) -> MavMessage {
    MavMessage::COOP_PEER(COOP_PEER_DATA {
        team_mission: mission,
        round,
        state,
        incarnation: inc,
        ..Default::default()
    })
}

/// A start waits (at most START_WAIT_S) for a teammate heard but not ready yet, so it plans in
/// the first round instead of forcing a second.
#[test]
fn a_start_waits_briefly_for_teammates_not_ready_yet() {
    let two = Members::range(1, 2);
    let mut a = Team::new(1, two, 1);
    a.set_ready(true);
    let mut ev = Vec::new();
    a.receive(
        WallTime(0.0),
        2,
        &peer(0, 0, CoopPeerState::COOP_PEER_NOT_READY, 2),
        &mut ev,
    );
    let mut ev = Vec::new();
    a.start_mission(WallTime(0.0), &mut ev);
    assert!(!ev.iter().any(|e| matches!(e, Event::NeedFunction { .. })));
    assert!(
        ev.iter()
            .any(|e| matches!(e, Event::Note(n) if n.contains("waiting up to 2 s for UAVs 2")))
    );
    let mut ev = Vec::new();
    a.receive(
        WallTime(0.5),
        2,
        &peer(0, 0, CoopPeerState::COOP_PEER_READY, 2),
        &mut ev,
    );
    a.tick(WallTime(0.5), &mut ev);
    assert!(
        ev.contains(&Event::Round {
            mission: 1,
            round: 1,
            view: two
        }),
        "{ev:?}"
    );
    // Never ready: the round begins at the deadline (it abstains in it).
    let mut b = Team::new(1, two, 1);
    b.set_ready(true);
    b.receive(
        WallTime(0.0),
        2,
        &peer(0, 0, CoopPeerState::COOP_PEER_NOT_READY, 2),
        &mut Vec::new(),
    );
    b.start_mission(WallTime(0.0), &mut Vec::new());
    let mut ev = Vec::new();
    for t in [0.5, 1.0, 1.5] {
        b.receive(
            WallTime(t),
            2,
            &peer(0, 0, CoopPeerState::COOP_PEER_NOT_READY, 2),
            &mut ev,
        );
    }
    b.tick(WallTime(1.9), &mut ev);
    assert!(!ev.iter().any(|e| matches!(e, Event::Round { .. })));
    let mut ev = Vec::new();
    b.tick(WallTime(START_WAIT_S + 0.01), &mut ev);
    assert!(ev.iter().any(|e| matches!(
        e,
        Event::Round {
            mission: 1,
            round: 1,
            ..
        }
    )));
}

/// A member not ready abstains; the others agree without it, and when it becomes ready it
/// joins and the team re-agrees with it.
#[test]
fn a_member_not_ready_abstains_then_joins() {
    let mut sim = Sim::new(offers(3), Net::new(5, 0.0, 0.0, 0.01));
    sim.teams[2].set_ready(false);
    sim.run_until(1.0);
    sim.start(0);
    sim.run_until(1.0 + START_WAIT_S + 1.0);
    let a = sim.common().unwrap();
    assert_eq!(a.decision.members.len(), 2, "decided without the abstainer");
    assert!(a.function(3).unwrap().abstains());
    sim.teams[2].set_ready(true);
    sim.run_until(sim.t + 2.0);
    let b = sim.common().unwrap();
    assert_eq!(b.decision.members.len(), 3);
    sim.check_complete().unwrap();
}
