//! Resource bounds over a long flight, in simulated time: the in-process team (three daemons
//! and their SITL vehicles) flies mission after mission between two targets of the paper's
//! battle area, and the heap the process holds is measured after each one by a counting
//! allocator. What a daemon keeps must not grow with the missions it has flown.
//!
//! `cargo test --release --test long_run -- --nocapture` flies 5 missions (about 25 minutes
//! simulated); `-- --ignored` flies 10 simulated hours.

#[path = "team_sim/harness.rs"]
mod harness;
#[path = "team_sim/missions.rs"]
mod missions;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use cotiming_core::geom::V2;
use harness::*;
use missions::*;

/// The system allocator, counting the bytes live.
struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's contract is passed on to the system allocator unchanged.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            LIVE.fetch_add(layout.size(), Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as for `alloc`.
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: as for `alloc`.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
            LIVE.fetch_add(new_size, Ordering::Relaxed);
        }
        p
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// How much the heap may grow from the second mission's end to the last one's: what a
/// daemon keeps per mission flown would show here (a COOP function is ~2 kB, a plan ~50 kB).
const GROWTH_MAX_BYTES: usize = 64 * 1024;

/// The second target: the south-west of the battle area, so that missions alternate across
/// the whole field.
const HOME_TARGET: [f64; 2] = [500.0, 1000.0];

/// Forgets what the test itself recorded (texts, acks, setpoints), so that only what the
/// daemons and vehicles keep is measured; and the closest approach, for the next target.
fn forget_records(sim: &mut Sim) {
    for s in &mut sim.seen {
        s.texts = Vec::new();
        s.acks = Vec::new();
        s.team_sent = Vec::new();
        s.setpoints = Vec::new();
        s.closest = (f64::INFINITY, 0.0);
    }
}

/// Flies missions back and forth until `missions` are flown or `hours` of simulated time
/// have passed; returns the heap live after each mission (simulated s, bytes).
fn fly_missions(missions: usize, hours: f64) -> Vec<(f64, usize)> {
    let wall = Instant::now();
    let sc = scenario("simultaneous");
    let targets = [
        sc.uavs[0].vehicle.target,
        V2::new(HOME_TARGET[0], HOME_TARGET[1]),
    ];
    let mut sim = Sim::new(
        &sc,
        &paper_common(&sc),
        &timing_params(&sc),
        Net::new(23, 0.05, 0.02, 0.02),
    );
    sim.upload_mission(targets[0]);
    // The paper's radar sites, less those the loiter after an arrival would circle into, in
    // an area 1.5 km wider on every side (ArduPlane's LOITER circles where the aircraft is,
    // past the target), so that each mission starts inside the area and out of every
    // keep-out.
    let threats: Vec<(V2, f64)> = sc
        .threats
        .iter()
        .filter(|&&h| targets.iter().all(|&t| (h - t).norm() > 900.0))
        .map(|&h| (h, KEEP_OUT_M))
        .collect();
    let fence = sim.fence_items(
        (V2::new(-1500.0, -1500.0), V2::new(6500.0, 6500.0)),
        &threats,
    );
    for i in 0..sc.uavs.len() {
        sim.upload_fence(i, &fence);
    }
    wait_ready(&mut sim);
    let mut live = Vec::new();
    let mut k = 0;
    while k < missions && sim.t < hours * 3600.0 {
        let target = targets[k % 2];
        if k > 0 {
            sim.upload_mission(target);
            let seen = sim.run_until(30.0, |s| {
                s.nodes.iter().flatten().all(|n| {
                    n.flight()
                        .world()
                        .is_some_and(|w| (w.target.pos - target).norm() < 1.0)
                })
            });
            assert!(seen, "mission {k}: new target not read\n{}", sim.texts());
        }
        let label = format!("mission {k}");
        start_and_agree(&mut sim, &label);
        let flown = fly_to_the_end(&mut sim, &sc, &label);
        let worst = flown.errors.iter().fold(0.0f64, |m, e| m.max(e.abs()));
        forget_records(&mut sim);
        let bytes = LIVE.load(Ordering::Relaxed);
        println!(
            "mission {k} to ({:.0}, {:.0}) ended at {:.2} h simulated: worst arrival error {worst:.2} s, heap {:.1} kB, {:.0} s of wall time",
            target.x,
            target.y,
            sim.t / 3600.0,
            bytes as f64 / 1024.0,
            wall.elapsed().as_secs_f64()
        );
        live.push((sim.t, bytes));
        k += 1;
    }
    let wall = wall.elapsed().as_secs_f64();
    println!(
        "{k} missions, {:.2} h simulated in {wall:.0} s of wall time ({:.0}x real time, 3 daemons and 3 vehicles on one core)",
        sim.t / 3600.0,
        sim.t / wall
    );
    live
}

fn assert_bounded(live: &[(f64, usize)]) {
    assert!(live.len() >= 3, "too few missions to compare: {live:?}");
    let (t0, b0) = live[1];
    let (t1, b1) = live[live.len() - 1];
    let peak = live.iter().map(|l| l.1).max().unwrap_or(0);
    let growth = b1 as i64 - b0 as i64;
    println!(
        "heap after mission 1: {:.1} kB; after the last ({:.2} h later): {:.1} kB ({:+.1} kB); highest {:.1} kB",
        b0 as f64 / 1024.0,
        (t1 - t0) / 3600.0,
        b1 as f64 / 1024.0,
        growth as f64 / 1024.0,
        peak as f64 / 1024.0
    );
    assert!(
        growth < GROWTH_MAX_BYTES as i64,
        "the heap grew {growth} B over {} missions: {live:?}",
        live.len() - 2
    );
}

#[test]
fn the_heap_does_not_grow_with_the_missions_flown() {
    assert_bounded(&fly_missions(5, f64::INFINITY));
}

#[test]
#[ignore = "10 simulated hours, several minutes of wall time: cargo test --release --test long_run -- --ignored --nocapture"]
fn ten_hours_of_missions_keep_the_heap_bounded() {
    assert_bounded(&fly_missions(usize::MAX, 10.0));
}
