//! Teams to 100 members on a lossy broadcast medium: agreement times, traffic per member and
//! false drop-outs. The targets are the issue's; `table` prints the note's figures
//! (`cargo test --release -p cotiming-core --lib team::tests::scale::table -- --ignored --nocapture`).

use super::*;

struct Run {
    time: Option<f64>,
    frames: f64,
    bytes: f64,
}

/// `n` members at `loss`: from the start to every member agreeing on one round.
fn run(n: usize, loss: f64, seed: u64) -> Run {
    let mut sim = Sim::new(offers(n), Net::new(seed, loss, 0.0, 0.005));
    sim.run_until(1.5);
    let f0: u64 = sim.net.sent.iter().sum();
    let b0: u64 = sim.net.bytes.iter().sum();
    sim.start(0);
    let time = sim.until_agreed(20.0);
    let f1: u64 = sim.net.sent.iter().sum();
    let b1: u64 = sim.net.bytes.iter().sum();
    Run {
        time,
        frames: (f1 - f0) as f64 / n as f64,
        bytes: (b1 - b0) as f64 / n as f64,
    }
}

/// False drop-outs a minute after agreement, and the share of time some member was without
/// the team's agreement (its view not the whole team, or its last agreement not the common one).
fn dropouts(n: usize, loss: f64, seed: u64, minutes: f64) -> (f64, f64) {
    let mut sim = Sim::new(offers(n), Net::new(seed, loss, 0.0, 0.005));
    sim.run_until(1.5);
    sim.start(0);
    sim.until_agreed(20.0).expect("agreed");
    let all = Members::range(1, n as u8);
    let (mut drops, mut without, mut steps) = (0usize, 0usize, 0usize);
    let end = sim.t + 60.0 * minutes;
    let mut views: Vec<Members> = sim.teams.iter().map(Team::view).collect();
    while sim.t < end {
        sim.step(0.01);
        steps += 1;
        let mut bad = false;
        for (i, t) in sim.teams.iter().enumerate() {
            let v = t.view();
            drops += views[i].minus(&v).len();
            views[i] = v;
            bad |= v != all || !t.settled();
        }
        without += bad as usize;
    }
    (
        drops as f64 / minutes / n as f64,
        without as f64 / steps as f64,
    )
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

#[test]
fn a_hundred_members_lossless_agree_within_two_seconds_with_o_n_traffic() {
    let r = run(100, 0.0, 1);
    let t = r.time.expect("agreed");
    eprintln!(
        "100 members lossless: {t:.2} s, {:.1} frames, {:.0} B per member",
        r.frames, r.bytes
    );
    assert!(t <= 2.0, "{t}");
    // O(N) with broadcast: a handful of frames per member, not N acknowledgements each.
    assert!(r.frames < 40.0, "{} frames per member", r.frames);
}

#[test]
fn fifty_members_at_30_percent_loss() {
    let mut times: Vec<f64> = (0..10)
        .map(|s| run(50, 0.3, 100 + s).time.expect("agreed"))
        .collect();
    let (med, p90) = (pct(&mut times, 0.5), pct(&mut times, 0.9));
    eprintln!("50 members, 30% loss: median {med:.2} s, p90 {p90:.2} s");
    assert!(med <= 2.0 && p90 <= 5.0, "median {med}, p90 {p90}");
    let (drops, without) = dropouts(50, 0.3, 7, 0.5);
    eprintln!(
        "50 members, 30% loss: {drops:.3} false drop-outs a minute, {:.2}% without agreement",
        100.0 * without
    );
    assert!(drops < 0.1, "{drops}");
    assert!(without < 0.01, "{without}");
}

#[test]
#[ignore = "the note's table: minutes of simulation"]
fn table() {
    eprintln!(
        "| N | loss | median s | p90 s | worst s | frames/member | bytes/member | false drop-outs/min |"
    );
    eprintln!("|---|---|---|---|---|---|---|---|");
    for n in [3usize, 10, 25, 50, 100] {
        for loss in [0.0, 0.1, 0.3] {
            let runs: Vec<Run> = (0..20).map(|s| run(n, loss, 1000 + s)).collect();
            let failed = runs.iter().filter(|r| r.time.is_none()).count();
            let mut t: Vec<f64> = runs.iter().filter_map(|r| r.time).collect();
            let fr = runs.iter().map(|r| r.frames).sum::<f64>() / runs.len() as f64;
            let by = runs.iter().map(|r| r.bytes).sum::<f64>() / runs.len() as f64;
            let (drops, _) = dropouts(n, loss, 5, 1.0);
            let worst = t.iter().cloned().fold(0.0, f64::max);
            eprintln!(
                "| {n} | {:.0}% | {:.2} | {:.2} | {:.2}{} | {fr:.1} | {by:.0} | {drops:.3} |",
                100.0 * loss,
                pct(&mut t, 0.5),
                pct(&mut t, 0.9),
                worst,
                if failed > 0 {
                    format!(" ({failed} of 20 not in 20 s)")
                } else {
                    String::new()
                },
            );
        }
    }
}
