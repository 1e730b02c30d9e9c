//! The agreement machine against an injected network that drops, delays, duplicates and
//! reorders, with injected time: every member reaches the same decision whatever the delivery
//! order, never from an incomplete set, equal to the brute-force optimum of the functions on
//! the wire; members dropped and re-admitted converge again.

use super::wire::{Function, bit};
use super::*;
use cotiming_mav::frame::{encode, frames};
use proptest::prelude::*;

mod hostile;

/// A seeded network: each datagram is dropped, delayed and duplicated at random, so order is
/// not kept either.
struct Net {
    rng: u64,
    loss: f64,
    dup: f64,
    max_delay: f64,
    /// (delivery time, sequence, to, from, frame bytes)
    queue: Vec<(f64, u64, usize, u8, Vec<u8>)>,
    seq: u64,
    pub sent: u64,
    pub bytes: u64,
}

impl Net {
    fn new(seed: u64, loss: f64, dup: f64, max_delay: f64) -> Net {
        Net {
            rng: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
            loss,
            dup,
            max_delay,
            queue: Vec::new(),
            seq: 0,
            sent: 0,
            bytes: 0,
        }
    }

    fn uniform(&mut self) -> f64 {
        // xorshift64*
        self.rng ^= self.rng >> 12;
        self.rng ^= self.rng << 25;
        self.rng ^= self.rng >> 27;
        (self.rng.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn send(&mut self, now: f64, from: u8, to: usize, bytes: &[u8]) {
        self.sent += 1;
        self.bytes += bytes.len() as u64;
        let copies = if self.uniform() < self.dup { 2 } else { 1 };
        for _ in 0..copies {
            if self.uniform() < self.loss {
                continue;
            }
            let at = now + self.max_delay * self.uniform();
            self.seq += 1;
            self.queue.push((at, self.seq, to, from, bytes.to_vec()));
        }
    }

    /// Datagrams due by `now`, in delivery order.
    fn due(&mut self, now: f64) -> Vec<(usize, u8, Vec<u8>)> {
        self.queue
            .sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let n = self.queue.partition_point(|q| q.0 <= now);
        self.queue.drain(..n).map(|q| (q.2, q.3, q.4)).collect()
    }
}

struct Sim {
    teams: Vec<Team>,
    offers: Vec<Offer>,
    /// Members that publish when asked (a member that never does blocks its rounds).
    answers: Vec<bool>,
    /// Members whose traffic is cut (killed).
    down: Vec<bool>,
    net: Net,
    t: f64,
    agreed: Vec<Vec<Agreement>>,
    failed: Vec<Vec<(u32, CmError)>>,
    published: BTreeMap<(u8, u32, u32), Function>,
    pending_publish: Vec<(f64, usize, u32, u32)>,
}

impl Sim {
    fn new(offers: Vec<Offer>, net: Net) -> Sim {
        let n = offers.len();
        let mask = (1..=n as u8).fold(0, |m, i| m | bit(i));
        let mut teams: Vec<Team> = (1..=n as u8).map(|i| Team::new(i, mask)).collect();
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
            published: BTreeMap::new(),
            pending_publish: Vec::new(),
        }
    }

    fn handle(&mut self, i: usize, events: Vec<Event>) {
        let mut work = vec![(i, events)];
        while let Some((i, events)) = work.pop() {
            for e in events {
                match e {
                    Event::Send(dest, msg) => {
                        if self.down[i] {
                            continue;
                        }
                        let from = self.teams[i].me();
                        let bytes = encode(from, 191, 0, &msg);
                        for j in 0..self.teams.len() {
                            let to_j = match dest {
                                Dest::All => j != i,
                                Dest::Member(id) => self.teams[j].me() == id,
                            };
                            if to_j {
                                self.net.send(self.t, from, j, &bytes);
                            }
                        }
                    }
                    Event::NeedFunction { mission, round } if self.answers[i] => {
                        // Planning takes a little while.
                        self.pending_publish
                            .push((self.t + 0.01, i, mission, round));
                    }
                    Event::Agreed(a) => self.agreed[i].push(a),
                    Event::Failed { round, error, .. } => self.failed[i].push((round, error)),
                    _ => {}
                }
            }
            let _ = &mut work;
        }
    }

    fn run_until(&mut self, end: f64) {
        let dt = 0.01;
        while self.t < end {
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
                if let Some(Event::Send(_, MavMessage::COOP_FUNCTION(_))) = ev.first() {
                    let f = Function::new(
                        self.teams[i].me(),
                        m,
                        r,
                        self.teams[i].r.view,
                        offer.t0_us,
                        offer.ts_min_us,
                        offer.delta,
                        offer.tau,
                        offer.flags,
                        &offer.pieces,
                    );
                    self.published.insert((self.teams[i].me(), m, r), f);
                }
                self.handle(i, ev);
            }
            for (to, from, bytes) in self.net.due(t) {
                if self.down[to] {
                    continue;
                }
                for f in frames(&bytes).into_iter().flatten() {
                    if let Ok(msg) = f.parse() {
                        let mut ev = Vec::new();
                        self.teams[to].receive(WallTime(t), from, &msg, &mut ev);
                        self.handle(to, ev);
                    }
                }
            }
            if (self.t * 100.0).round() as u64 % 5 == 0 {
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
    }

    fn start(&mut self, i: usize) {
        let mut ev = Vec::new();
        self.teams[i].start_mission(WallTime(self.t), &mut ev);
        self.handle(i, ev);
    }

    /// Every agreement was made on the complete set of functions its members published.
    fn check_complete(&self) -> Result<(), TestCaseError> {
        for list in &self.agreed {
            for a in list {
                let got: Vec<u8> = a.functions.iter().map(|f| f.sender).collect();
                let want: Vec<u8> = wire::ids(a.members).collect();
                prop_assert_eq!(got, want);
                for f in &a.functions {
                    let p = self.published.get(&(f.sender, a.mission, a.round));
                    prop_assert_eq!(Some(f), p, "a function nobody published");
                    prop_assert_eq!(f.view, a.members);
                }
                let fs: Vec<&Function> = a.functions.iter().collect();
                prop_assert_eq!(a.digest, wire::digest(a.mission, a.round, a.members, &fs));
            }
        }
        Ok(())
    }

    /// The last agreement of every live member, which must be one and the same.
    fn common(&self) -> Result<Agreement, TestCaseError> {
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

fn offer_of(pieces: Vec<(f64, f64, f64, f64)>, delta: f32, tau: f32, t0_us: u64) -> Offer {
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
    let mut members: Vec<crate::cm::Member> =
        a.functions.iter().map(|f| f.member().unwrap()).collect();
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
    #![proptest_config(ProptestConfig::with_cases(48))]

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
            prop_assert_eq!(a.members, (1..=n as u8).fold(0, |m, i| m | bit(i)));
            check_optimal(&a)?;
        } else {
            // Infeasible: every member failed the same round, none agreed on it.
            for i in 0..n {
                prop_assert!(!sim.failed[i].is_empty(), "member {} did not fail", i + 1);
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
        let before: Vec<usize> = sim.agreed.iter().map(|l| l.len()).collect();
        sim.run_until(killed + SILENCE_S + 3.0);
        sim.check_complete()?;
        let without = sim.common()?;
        prop_assert!((without.mission, without.round) > (first.mission, first.round));
        prop_assert_eq!(without.members & bit(k as u8 + 1), 0);
        // How long: the first agreement after the kill at each live member.
        for (list, n) in sim.agreed.iter().zip(&before).take(k) {
            prop_assert!(list.len() > *n);
        }
        sim.down[k] = false;
        sim.run_until(sim.t + 6.0);
        sim.check_complete()?;
        let back = sim.common()?;
        prop_assert_eq!(back.members, (1..=n as u8).fold(0, |m, i| m | bit(i)));
        check_optimal(&back)?;
    }
}

/// A member that is alive but never publishes (its planner is stuck): nobody decides.
#[test]
fn no_decision_from_an_incomplete_set() {
    let p = vec![(100.0, 50.0, 0.1, 100.0)];
    let offers = vec![
        offer_of(p.clone(), 0.0, 0.0, 0),
        offer_of(p.clone(), 0.0, 0.0, 0),
        offer_of(p, 0.0, 0.0, 0),
    ];
    let mut sim = Sim::new(offers, Net::new(3, 0.0, 0.0, 0.01));
    sim.answers[2] = false;
    sim.run_until(1.0);
    sim.start(0);
    sim.run_until(10.0);
    assert!(sim.agreed.iter().all(|a| a.is_empty()));
    assert!(sim.failed.iter().all(|a| a.is_empty()));
}

/// One member alone decides at once, with no network at all; a repeated start is idempotent.
#[test]
fn a_team_of_one() {
    let mut t = Team::new(5, 0);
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
    assert_eq!(a.members, bit(5));
    // phi = 0.01 theta + 1e4 / theta is least at theta = 1000, past the range: its end.
    let mine = a.assignment(5).unwrap();
    assert_eq!(mine.theta, 150.0);
    assert_eq!(a.decision.ts, 2.0 + 150.0);
    let mut ev = Vec::new();
    assert!(!t.start_mission(WallTime(1.0), &mut ev));
    assert!(ev.is_empty());
}

/// Stale rounds are acknowledged and otherwise ignored; a higher round pulls a member up.
#[test]
fn stale_rounds_and_catching_up() {
    let mut a = Team::new(1, 0b11);
    a.set_ready(true);
    let mut ev = Vec::new();
    let peer = |mission, round, state| {
        MavMessage::COOP_PEER(COOP_PEER_DATA {
            team_mission: mission,
            round,
            agreed_round: 0,
            view: 0b11,
            state,
            time_unix_usec: 0,
        })
    };
    a.receive(
        WallTime(0.0),
        2,
        &peer(0, 0, CoopPeerState::COOP_PEER_READY),
        &mut ev,
    );
    a.tick(WallTime(0.0), &mut ev);
    assert_eq!(a.view(), 0b11);
    // UAV 2 is in mission 4, round 6: 1 joins it on hearing so.
    let mut ev = Vec::new();
    a.receive(
        WallTime(0.1),
        2,
        &peer(4, 6, CoopPeerState::COOP_PEER_ACTIVE),
        &mut ev,
    );
    assert!(ev.contains(&Event::Joined { mission: 4, by: 2 }));
    assert_eq!((a.mission(), a.round()), (4, 6));
    let f = |round: u32| {
        Function::new(
            2,
            4,
            round,
            0b11,
            0,
            0,
            0.0,
            0.0,
            0,
            &[Piece {
                theta_min: 100.0,
                theta_max: 120.0,
                a: 1.0,
                b: 0.0,
            }],
        )
        .chunks()
        .remove(0)
    };
    let mut ev = Vec::new();
    a.receive(WallTime(0.2), 2, &MavMessage::COOP_FUNCTION(f(6)), &mut ev);
    assert!(ev.contains(&Event::NeedFunction {
        mission: 4,
        round: 6
    }));
    let mut ev = Vec::new();
    a.receive(WallTime(0.3), 2, &MavMessage::COOP_FUNCTION(f(7)), &mut ev);
    assert!(ev.contains(&Event::NeedFunction {
        mission: 4,
        round: 7
    }));
    // Round 6 is stale now: acknowledged, nothing else.
    let mut ev = Vec::new();
    a.receive(WallTime(0.4), 2, &MavMessage::COOP_FUNCTION(f(6)), &mut ev);
    assert_eq!(ev.len(), 1);
    assert!(
        matches!(&ev[0], Event::Send(Dest::Member(2), MavMessage::COOP_ACK(k)) if k.number == 6)
    );
    assert_eq!(a.round(), 7);
}

/// Unacknowledged functions are re-sent every RESEND_S, to the members that have not
/// acknowledged them, and no longer once superseded.
#[test]
fn resent_until_acknowledged_or_superseded() {
    let mut a = Team::new(1, 0b111);
    a.set_ready(true);
    let peer = MavMessage::COOP_PEER(COOP_PEER_DATA {
        state: CoopPeerState::COOP_PEER_READY,
        ..Default::default()
    });
    let mut ev = Vec::new();
    a.receive(WallTime(0.0), 2, &peer, &mut ev);
    a.receive(WallTime(0.0), 3, &peer, &mut ev);
    a.tick(WallTime(0.0), &mut ev);
    let mut ev = Vec::new();
    a.start_mission(WallTime(0.0), &mut ev);
    let offer = offer_of(vec![(100.0, 50.0, 0.1, 100.0); 14], 0.0, 0.0, 0);
    let mut ev = Vec::new();
    a.publish(WallTime(0.0), 1, 1, &offer, &mut ev);
    let chunks = ev
        .iter()
        .filter(|e| matches!(e, Event::Send(Dest::All, MavMessage::COOP_FUNCTION(_))))
        .count();
    assert_eq!(chunks, 2);
    // UAV 2 acknowledges both chunks, UAV 3 only the first.
    for (from, chunk) in [(2, 0), (2, 1), (3, 0)] {
        let mut ev = Vec::new();
        a.receive(
            WallTime(0.05),
            from,
            &ack(CoopAckKind::COOP_ACK_FUNCTION, 1, 1, 1, chunk),
            &mut ev,
        );
        a.receive(WallTime(0.05), from, &peer, &mut ev);
    }
    let mut ev = Vec::new();
    a.tick(WallTime(0.25), &mut ev);
    let resent: Vec<(u8, u8)> = ev
        .iter()
        .filter_map(|e| match e {
            Event::Send(Dest::Member(id), MavMessage::COOP_FUNCTION(c)) => Some((*id, c.chunk)),
            _ => None,
        })
        .collect();
    assert_eq!(resent, vec![(3, 1)]);
    // A new round supersedes it.
    let mut ev = Vec::new();
    a.new_round(WallTime(0.3), &mut ev);
    let mut ev = Vec::new();
    a.receive(WallTime(0.4), 3, &peer, &mut ev);
    a.tick(WallTime(0.5), &mut ev);
    assert!(!ev.iter().any(|e| matches!(
        e,
        Event::Send(Dest::Member(_), MavMessage::COOP_FUNCTION(_))
    )));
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
    assert_eq!(a.members, 0b111);
    let fs: Vec<&Function> = a.functions.iter().collect();
    assert_eq!(a.decision, wire::decide(&fs).unwrap());
}

/// Figures for the note (`cargo test --release --lib team::tests::figures -- --nocapture`):
/// time from the start to the agreement and the team traffic, by loss rate.
#[test]
fn figures() {
    for loss in [0.0, 0.1, 0.3] {
        let mut times = Vec::new();
        let mut frames_per = Vec::new();
        for seed in 0..20u64 {
            let p = |lo: f64| {
                (0..10)
                    .map(|k| (lo + 3.0 * k as f64, 40.0, 0.05, 3e4))
                    .collect::<Vec<_>>()
            };
            let offers = vec![
                offer_of(p(200.0), 0.0, 0.0, 1_800_000_000_000_000),
                offer_of(p(210.0), 0.0, 0.0, 1_800_000_000_000_000),
                offer_of(p(190.0), 0.0, 0.0, 1_800_000_000_000_000),
            ];
            let mut sim = Sim::new(offers, Net::new(seed + 1, loss, 0.0, 0.005));
            sim.run_until(1.0);
            let (sent0, t0) = (sim.net.sent, sim.t);
            sim.start(0);
            let mut t_agree = None;
            while sim.t < 20.0 && t_agree.is_none() {
                sim.run_until(sim.t + 0.01);
                if sim.agreed.iter().all(|a| !a.is_empty()) {
                    t_agree = Some(sim.t - t0);
                }
            }
            let t = t_agree.expect("agreed");
            // Heartbeats excluded: 3 members x 2 peers x 4 Hz.
            let hb = (3.0 * 2.0 * t / PEER_PERIOD_S).floor() as u64;
            times.push(t);
            frames_per.push((sim.net.sent - sent0).saturating_sub(hb) as f64 / 3.0);
        }
        times.sort_by(f64::total_cmp);
        eprintln!(
            "loss {:>3.0}%: start to agreement median {:.3} s, worst {:.3} s; ~{:.1} frames per member",
            100.0 * loss,
            times[times.len() / 2],
            times[times.len() - 1],
            frames_per.iter().sum::<f64>() / frames_per.len() as f64
        );
    }
}

/// A start waits (at most START_WAIT_S) for a teammate heard but not ready yet, so it plans in
/// the first round instead of forcing a second.
#[test]
fn a_start_waits_briefly_for_teammates_not_ready_yet() {
    let peer = |state| {
        MavMessage::COOP_PEER(COOP_PEER_DATA {
            state,
            ..Default::default()
        })
    };
    let mut a = Team::new(1, 0b11);
    a.set_ready(true);
    let mut ev = Vec::new();
    a.receive(
        WallTime(0.0),
        2,
        &peer(CoopPeerState::COOP_PEER_NOT_READY),
        &mut ev,
    );
    let mut ev = Vec::new();
    a.start_mission(WallTime(0.0), &mut ev);
    assert!(!ev.iter().any(|e| matches!(e, Event::NeedFunction { .. })));
    let mut ev = Vec::new();
    a.receive(
        WallTime(0.5),
        2,
        &peer(CoopPeerState::COOP_PEER_READY),
        &mut ev,
    );
    assert!(ev.contains(&Event::Round {
        mission: 1,
        round: 1,
        view: 0b11
    }));
    // Never ready: the round begins without it at the deadline.
    let mut b = Team::new(1, 0b11);
    b.set_ready(true);
    b.receive(
        WallTime(0.0),
        2,
        &peer(CoopPeerState::COOP_PEER_NOT_READY),
        &mut Vec::new(),
    );
    b.start_mission(WallTime(0.0), &mut Vec::new());
    let mut ev = Vec::new();
    b.receive(
        WallTime(1.0),
        2,
        &peer(CoopPeerState::COOP_PEER_NOT_READY),
        &mut ev,
    );
    b.tick(WallTime(1.9), &mut ev);
    assert!(!ev.iter().any(|e| matches!(e, Event::Round { .. })));
    let mut ev = Vec::new();
    b.tick(WallTime(START_WAIT_S + 0.01), &mut ev);
    assert!(ev.contains(&Event::Round {
        mission: 1,
        round: 1,
        view: 0b01
    }));
}
