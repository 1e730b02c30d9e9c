//! Partial networks: one-way links, relays, chains, lost commits. Each of these stalled the
//! team (or split its Ts) before the protocol forwarded what members hold.

use super::*;

/// Cuts the link so that member index `to` never hears `from`.
fn cut(sim: &mut Sim, to: usize, from: usize) {
    sim.net.cut.insert((to, from));
}

fn agrees_on_everyone(sim: &mut Sim, n: usize, limit: f64) -> f64 {
    let t = sim.until_agreed(limit).expect("the team agrees");
    sim.check_complete().unwrap();
    let a = sim.common().unwrap();
    assert_eq!(a.members, Members::range(1, n as u8), "everyone counted");
    t
}

/// One member that cannot hear one other (all else perfect), at 3, 10 and 24 members: the
/// team agrees with everyone, every member alike.
#[test]
fn one_one_way_link_does_not_stall_any_team_size() {
    for n in [3usize, 10, 24] {
        let mut sim = Sim::new(offers(n), Net::new(n as u64, 0.0, 0.0, 0.005));
        cut(&mut sim, 0, 1);
        sim.run_until(1.0);
        sim.start(0);
        let t = agrees_on_everyone(&mut sim, n, 10.0);
        eprintln!("one-way link, {n} members: agreed in {t:.2} s");
        assert!(t < 2.0, "{n} members: {t} s");
    }
}

/// A chain: each member hears only its neighbours, 10 members; and the brief's case, A hears
/// B, B hears C, C never hears A (nor A C).
#[test]
fn a_chain_and_a_relay_only_pair_agree() {
    let n = 10;
    let mut sim = Sim::new(offers(n), Net::new(7, 0.0, 0.0, 0.005));
    for i in 0..n {
        for j in 0..n {
            if i.abs_diff(j) > 1 {
                cut(&mut sim, i, j);
            }
        }
    }
    sim.run_until(2.0);
    sim.start(0);
    let t = agrees_on_everyone(&mut sim, n, 15.0);
    eprintln!("chain of {n}: agreed in {t:.2} s");
    let mut sim = Sim::new(offers(3), Net::new(8, 0.0, 0.0, 0.005));
    cut(&mut sim, 2, 0);
    cut(&mut sim, 0, 2);
    sim.run_until(1.0);
    sim.start(2);
    let t = agrees_on_everyone(&mut sim, 3, 10.0);
    eprintln!("relay-only pair: agreed in {t:.2} s");
}

/// One-way links both ways round a ring of 10 (each hears only the one before it) at 10%
/// loss: information goes round, the team agrees.
#[test]
fn a_one_way_ring_agrees() {
    let n = 10;
    let mut sim = Sim::new(offers(n), Net::new(9, 0.1, 0.0, 0.005));
    for i in 0..n {
        for j in 0..n {
            if j != (i + n - 1) % n {
                cut(&mut sim, i, j);
            }
        }
    }
    sim.run_until(3.0);
    sim.start(0);
    let t = agrees_on_everyone(&mut sim, n, 20.0);
    eprintln!("one-way ring of {n}: agreed in {t:.2} s");
}

/// A member cut off entirely (it hears nobody, nobody hears it) is dropped by every other
/// alike within the silence time, and re-admitted when back.
#[test]
fn an_unreachable_member_is_dropped_by_all_and_readmitted() {
    let n = 10;
    let mut sim = Sim::new(offers(n), Net::new(10, 0.0, 0.0, 0.005));
    sim.run_until(1.0);
    sim.start(0);
    agrees_on_everyone(&mut sim, n, 5.0);
    for j in 0..n {
        cut(&mut sim, 4, j);
        cut(&mut sim, j, 4);
    }
    sim.down[4] = true;
    let t = sim
        .until_agreed(SILENCE_S + 3.0)
        .expect("re-agreed without UAV 5");
    assert!(t < SILENCE_S + 2.0, "{t}");
    let a = sim.common().unwrap();
    assert!(!a.members.contains(5) && a.members.len() == n - 1);
    sim.net.cut.clear();
    sim.down[4] = false;
    agrees_on_everyone(&mut sim, n, 8.0);
}

/// The first send of a commit is lost for one member and the next round turns out
/// infeasible: no member keeps an older Ts. Every member flies the last agreement any member
/// committed, within a few heartbeats.
#[test]
fn a_lost_commit_then_an_infeasible_round_leaves_one_ts() {
    let n = 3;
    let mut sim = Sim::new(offers(n), Net::new(11, 0.0, 0.0, 0.005));
    sim.run_until(1.0);
    sim.start(0);
    agrees_on_everyone(&mut sim, n, 5.0);
    let first = sim.common().unwrap();
    // Round 2: member 3 votes, then hears nothing more until the others committed.
    let mut ev = Vec::new();
    sim.teams[0].new_round(WallTime(sim.t), &mut ev);
    sim.handle(0, ev);
    while sim.teams[2].r.own.is_none() || sim.teams[2].round() == first.round {
        sim.step(0.01);
    }
    cut(&mut sim, 2, 0);
    cut(&mut sim, 2, 1);
    sim.run_until(sim.t + 0.6);
    let second = sim.agreed[0].last().unwrap().clone();
    assert!(after(second.round, first.round));
    assert_eq!(
        sim.agreed[2].last().unwrap().round,
        first.round,
        "3 missed the commit"
    );
    // Round 3 at everyone is infeasible (ts_min beyond every window).
    sim.net.cut.clear();
    for o in &mut sim.offers {
        o.ts_min_us = 1_900_000_000_000_000;
    }
    let mut ev = Vec::new();
    sim.teams[0].new_round(WallTime(sim.t), &mut ev);
    sim.handle(0, ev);
    sim.run_until(sim.t + 2.0);
    for i in 0..n {
        assert!(
            !sim.failed[i].is_empty(),
            "member {} saw the infeasible round",
            i + 1
        );
        let a = sim.agreed[i].last().unwrap();
        assert_eq!(
            (a.round, a.digest, a.decision.ts.to_bits()),
            (second.round, second.digest, second.decision.ts.to_bits()),
            "member {} flies the last committed agreement",
            i + 1
        );
    }
}

/// A start heard by a teammate only through a relay begins at once: a member known only
/// second hand is not waited for as "not ready".
#[test]
fn a_start_through_a_relay_does_not_wait() {
    let mut sim = Sim::new(offers(3), Net::new(12, 0.0, 0.0, 0.005));
    cut(&mut sim, 2, 0);
    cut(&mut sim, 0, 2);
    sim.run_until(1.0);
    sim.start(0);
    let t = sim.until_agreed(5.0).expect("agreed");
    assert!(t < 0.5, "{t} s");
    assert_eq!(sim.common().unwrap().round, 1, "one round");
}
