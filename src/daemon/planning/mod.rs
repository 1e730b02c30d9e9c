//! One UAV's plan in the paper's three steps, so that a team member can publish its
//! coordination function before the team's decision exists:
//!
//! 1. [`candidates`]: the WPP against the fence's threats and keep-outs from the state the
//!    plan starts in, giving the candidate paths whose pieces are the coordination function;
//! 2. the timing decision: the team's agreement ([`cotiming_core::team`]) on the published functions;
//! 3. [`smooth`]: the assigned path smoothed (DTS) for the assigned arrival, checked against
//!    the keep-outs.
//!
//! The offline `cotiming plan` runs the same steps (`cotiming::offline::plan`). Pure: the vehicle's
//! state and time are arguments.

pub mod geojson;
pub mod world;

use crate::daemon::guidance::tracker::Measured;
use crate::daemon::params::{self, CoopParams};
use crate::daemon::planning::world::World;
use cotiming_core::cf::{CostWeights, Piece};
use cotiming_core::cm::CmError;
use cotiming_core::dts::{DtsError, Path};
use cotiming_core::geom::{Rect, V2};
use cotiming_core::team::{self, Members, Offer};
use cotiming_core::time::VehicleTime;
use cotiming_core::wpp::{self, Candidate, Planner, SearchParams, Uav, WppError};

/// Step 1's result: the candidate paths from one start state.
#[derive(Debug, Clone)]
pub struct Candidates {
    /// The state the paths start from (its time is the plan's time zero).
    pub start: Measured,
    /// Turn-rate limit the paths were planned with (rad/s).
    pub turn_rate: f64,
    /// In cost order: the pieces of the coordination function.
    pub candidates: Vec<Candidate>,
    /// Walks the search examined, and whether it stopped at its cap before proving these the
    /// best (then they may not be; said, as `cotiming plan` says it).
    pub walks: usize,
    pub truncated: bool,
    /// Keep-out zones (indices into the world's) the paths are allowed through because the
    /// aircraft cannot keep out of them from `start` ([`candidates`]); said, never silent.
    pub waived: Vec<Waived>,
    /// The operating area the paths were planned in (the fence's inclusion box, or one drawn
    /// round the threats and both ends): the smoothed path is checked inside it before flight.
    pub area: Rect,
}

/// A keep-out zone the aircraft cannot keep out of from where the plan starts: it is inside
/// it, or the zone is so close ahead that every turn it can make runs into it (a pop-up
/// threat). The plan then goes through it by the least exposed way rather than keep flying the
/// old plan, which goes through it too.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waived {
    pub index: usize,
    /// Distance from the start to the zone's edge (m; 0 inside it).
    pub edge: f64,
    /// The radius the paths still keep out of (m), before the margin: the most the entry
    /// turns allow, less a little and less the margin, or less when no path keeps that.
    pub kept: f64,
}

impl Candidates {
    /// The coordination function's pieces, exact.
    pub fn pieces(&self) -> Vec<Piece> {
        self.candidates.iter().map(|c| c.piece).collect()
    }
}

#[derive(Debug, Clone)]
pub struct Plan {
    /// Time zero of the path (absolute, s): it starts at `path.sample(0)` then.
    pub t0: VehicleTime,
    pub arrival: VehicleTime,
    /// The team's coordination variable (first window opening) the plan was agreed with.
    pub ts: VehicleTime,
    pub speed: f64,
    pub length: f64,
    pub cost: f64,
    /// Chosen candidate, in cost order.
    pub piece: usize,
    pub candidates: Vec<Candidate>,
    /// The chosen route as a polyline for display: its entry turn in 5-degree steps, then its
    /// waypoints.
    pub waypoints: Vec<V2>,
    pub path: Path,
    /// The team mission, round and members it was agreed in.
    pub mission: u32,
    pub round: u32,
    pub members: Members,
}

/// The least and most airspeed (EAS, m/s) flying `path` at its ground speed takes in `wind`
/// (m/s, the way it blows), sampled once a second along it. Coordination functions are built
/// in still air (the paper's model), so a plan the airframe cannot fly in this wind must be
/// said when it is flown, not found out as lateness.
pub fn airspeeds_needed(path: &Path, wind: V2, eas_per_tas: f64) -> (f64, f64) {
    let d = path.duration();
    let n = if d.is_finite() {
        (d.ceil() as usize).clamp(1, 100_000)
    } else {
        1
    };
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for k in 0..=n {
        let r = path.sample(d * k as f64 / n as f64);
        let eas = (cotiming_core::geom::unit(r.heading) * r.speed - wind).norm() * eas_per_tas;
        lo = lo.min(eas);
        hi = hi.max(eas);
    }
    (lo, hi)
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanningError {
    #[error("path planner: {0}")]
    Wpp(#[from] WppError),
    #[error("timing: {0}")]
    Cm(#[from] CmError),
    #[error("smoother: {0}")]
    Smooth(#[from] DtsError),
    #[error("the smoothed path enters keep-out zone {0}")]
    EntersKeepOut(usize),
    #[error("the smoothed path leaves the operating area in its part {0}")]
    LeavesArea(usize),
    #[error("the decision assigns path {0}, which is not a candidate")]
    NoSuchPiece(usize),
}

/// The vehicle as the path planner sees it, from the parameters and the measurement.
pub fn vehicle(world: &World, p: &CoopParams, at: &Measured) -> Uav {
    Uav {
        start: at.pos,
        heading: at.course(),
        target: world.target.pos,
        v_min: p.get(params::V_MIN),
        v_max: p.get(params::V_MAX),
        turn_rate: p.get(params::TURN_RATE).to_radians(),
    }
}

pub fn weights(p: &CoopParams) -> CostWeights {
    CostWeights {
        kappa: p.get(params::KAPPA),
        c_threat: p.get(params::C_THREAT),
        c_fuel: p.get(params::C_FUEL),
    }
}

/// Most keep-out zones waived for one start, nearest first, one more per failed search.
const MAX_WAIVED: usize = 3;

/// Step 1: the candidate paths from the state `at` (its time is the plan's t0).
///
/// When no path can keep out of the keep-outs from `at` (the start is inside one, or every
/// turn from its heading runs into one), the zones within two entry-turn diameters of the
/// start are shrunk, one more at a time, nearest first, until paths are found: each to what
/// turning at once at the entry radius keeps clear of its centre (then to half that, then to
/// nothing). A re-plan after a pop-up threat appears just ahead then turns away across the
/// zone's edge instead of keeping the old plan, which may cross its middle. The shrunk zones
/// are in the result, to be said.
pub fn candidates(
    world: &World,
    p: &CoopParams,
    at: &Measured,
) -> Result<Candidates, PlanningError> {
    let veh = vehicle(world, p, at);
    let pts = world.threats.iter().copied().chain([veh.start, veh.target]);
    let area = world
        .area
        .unwrap_or_else(|| wpp::area_around(pts, veh.entry_radius()));
    let room = wpp::EDGE_ROOM * veh.entry_radius();
    // One planner for every try: its graph and exact edge exposures do not depend on the
    // keep-outs.
    let mut planner = Planner::with_margin(&world.threats, area, p.get(params::MARGIN), room)?;
    let mut attempt = |waived: &[Waived]| search(&mut planner, world, p, at, &veh, waived);
    let first = attempt(&[]);
    let trapped = match &first {
        Err(PlanningError::Wpp(WppError::InsideKeepOut { what, .. })) => *what == "start",
        // (A best speed of zero or more: legs too short, not a turn into a keep-out.)
        Err(PlanningError::Wpp(WppError::NoFlyablePath { best, .. })) => *best < 0.0,
        _ => false,
    };
    if !trapped {
        return first;
    }
    let r_turn = veh.entry_radius();
    let mut near: Vec<Waived> = world
        .keep_out
        .iter()
        .enumerate()
        .map(|(index, &(h, r))| Waived {
            index,
            edge: ((veh.start - h).norm() - r).max(0.0),
            // (The planner adds the margin back.)
            kept: (turn_clearance(&veh, h) - p.get(params::MARGIN)).clamp(0.0, r),
        })
        .filter(|w| w.edge < 4.0 * r_turn)
        .collect();
    near.sort_by(|a, b| a.edge.total_cmp(&b.edge).then(a.index.cmp(&b.index)));
    near.truncate(MAX_WAIVED);
    for n in 1..=near.len() {
        for scale in [1.0, 0.5, 0.0] {
            let mut w = near[..n].to_vec();
            for x in &mut w {
                x.kept *= scale;
            }
            if let Ok(c) = attempt(&w) {
                return Ok(c);
            }
        }
    }
    first
}

/// How far from `centre` turning at once, at the entry radius, to the better side keeps the
/// aircraft (m, may be negative), less 2% so that a path can also reach its next waypoint.
fn turn_clearance(veh: &Uav, centre: V2) -> f64 {
    let r = veh.entry_radius();
    let left = cotiming_core::geom::unit(veh.heading - std::f64::consts::FRAC_PI_2);
    [1.0, -1.0]
        .into_iter()
        .map(|side| ((veh.start - left * (side * r)) - centre).norm() - r)
        .fold(f64::NEG_INFINITY, f64::max)
        * 0.98
}

/// One try of [`candidates`], with the keep-outs in `waived` shrunk.
fn search(
    planner: &mut Planner,
    world: &World,
    p: &CoopParams,
    at: &Measured,
    veh: &Uav,
    waived: &[Waived],
) -> Result<Candidates, PlanningError> {
    planner.set_keep_out(kept(&world.keep_out, waived))?;
    let search = SearchParams {
        k: p.get(params::K) as usize,
        weights: weights(p),
        search_speed: None,
    };
    let (candidates, stats) = planner.plan(veh, &search)?;
    Ok(Candidates {
        start: *at,
        turn_rate: veh.turn_rate,
        candidates,
        walks: stats.walks_enumerated,
        truncated: stats.truncated,
        waived: waived.to_vec(),
        area: planner.area(),
    })
}

/// The keep-outs with the waived ones shrunk (the indices stay).
fn kept(keep_out: &[(V2, f64)], waived: &[Waived]) -> Vec<(V2, f64)> {
    keep_out
        .iter()
        .enumerate()
        .map(|(i, &(h, r))| match waived.iter().find(|w| w.index == i) {
            Some(w) => (h, w.kept),
            None => (h, r),
        })
        .collect()
}

/// What this member publishes for a round from its candidates: `t0_us` is the start state's
/// time rounded to the wire's microseconds.
pub fn offer(c: &Candidates, p: &CoopParams, ts_min: Option<VehicleTime>) -> Offer {
    Offer::new(
        &c.pieces(),
        c.start.t,
        ts_min,
        p.values[params::DELTA],
        p.values[params::TAU],
    )
}

/// Step 3: candidate `piece` smoothed to arrive `theta` after `t0` (the function's time
/// zero as decoded from the wire), checked against the keep-outs before it is flown.
#[allow(clippy::too_many_arguments)]
pub fn smooth(
    c: &Candidates,
    piece: usize,
    theta: f64,
    t0: VehicleTime,
    ts: VehicleTime,
    cost: f64,
    keep_out: &[(V2, f64)],
    agreed: (u32, u32, Members),
) -> Result<Plan, PlanningError> {
    let cand = c
        .candidates
        .get(piece)
        .ok_or(PlanningError::NoSuchPiece(piece))?;
    let (speed, path) = cand.smooth_for(theta, c.turn_rate)?;
    if let Some(i) = first_entered(&path, &kept(keep_out, &c.waived)) {
        return Err(PlanningError::EntersKeepOut(i));
    }
    if let Some(i) = first_outside(&path, &c.area) {
        return Err(PlanningError::LeavesArea(i));
    }
    Ok(Plan {
        t0,
        arrival: t0 + path.duration(),
        ts,
        speed,
        length: cand.length,
        cost,
        piece,
        waypoints: cand.route.outline(),
        candidates: c.candidates.clone(),
        path,
        mission: agreed.0,
        round: agreed.1,
        members: agreed.2,
    })
}

/// The three steps for one UAV on its own, at the cheapest arrival with `Ts >= ts_min`: the
/// same agreement a team of one makes (tests, benches, tools).
pub fn plan_alone(
    world: &World,
    p: &CoopParams,
    sysid: u8,
    at: &Measured,
    ts_min: Option<VehicleTime>,
) -> Result<Plan, PlanningError> {
    let c = candidates(world, p, at)?;
    let a = team::agree_offline(&[(sysid, offer(&c, p, ts_min))])?;
    let mine = a
        .assignment(sysid)
        .copied()
        .ok_or(PlanningError::Cm(CmError::Empty))?;
    let t0 = a.function(sysid).map_or(c.start.t, |f| VehicleTime(f.t0()));
    smooth(
        &c,
        mine.piece,
        mine.theta,
        t0,
        VehicleTime(a.decision.ts),
        mine.cost,
        &world.keep_out,
        (a.mission, a.round, a.members),
    )
}

/// A straight along the measured course at the measured ground speed from `at`, for
/// `seconds`: what the aircraft holds while its team agrees, so that where it will be when the
/// plan starts is known (the plan starts on it).
pub fn hold(at: &Measured, seconds: f64, turn_rate: f64) -> Result<Plan, DtsError> {
    let speed = at.vel.norm().max(1.0);
    let heading = at.course();
    let prim = cotiming_core::dts::Prim {
        start: at.pos,
        heading,
        length: speed * seconds,
        curvature: 0.0,
    };
    let path = Path::from_prims(vec![prim], speed, turn_rate)?;
    Ok(Plan {
        t0: at.t,
        arrival: at.t + path.duration(),
        ts: VehicleTime(0.0),
        speed,
        length: path.length(),
        cost: 0.0,
        piece: 0,
        candidates: Vec::new(),
        waypoints: vec![at.pos, path.sample(path.duration()).pos],
        path,
        mission: 0,
        round: 0,
        members: Members::EMPTY,
    })
}

/// Where a re-plan of the flown `plan` should start: the state on it at `t_from` (absolute) or,
/// if a manoeuvre is in progress then, where the next straight begins, so that the new plan
/// starts on a leg with the aircraft heading along it (a start inside a turn, next to a
/// waypoint, leaves the planner no flyable entry). `None` when no straight of at least
/// `min_straight` metres is left, or the flown path up to the splice enters a keep-out disc.
pub fn splice(
    plan: &Plan,
    t_from: VehicleTime,
    min_straight: f64,
    keep_out: &[(V2, f64)],
) -> Option<Measured> {
    let v = plan.speed;
    let tau_from = (t_from - plan.t0).max(0.0);
    let mut s0 = 0.0;
    for prim in plan.path.prims() {
        let (start, end) = (s0, s0 + prim.length);
        s0 = end;
        if prim.curvature != 0.0 || end <= tau_from * v {
            continue;
        }
        let s = start.max(tau_from * v);
        if end - s < min_straight {
            continue;
        }
        // The path flown until the splice must be clear of the (new) keep-outs.
        let k = ((s - tau_from * v) / 1.0).ceil().max(1.0) as usize;
        for i in 0..=k {
            let r = plan
                .path
                .sample(tau_from + (s / v - tau_from) * i as f64 / k as f64);
            if keep_out.iter().any(|&(h, rad)| (r.pos - h).norm() < rad) {
                return None;
            }
        }
        let r = plan.path.sample(s / v);
        let dir = cotiming_core::geom::unit(r.heading);
        return Some(Measured {
            t: plan.t0 + s / v,
            pos: r.pos,
            vel: dir * v,
            yaw: r.heading,
            airspeed: v,
        });
    }
    None
}

/// The state on `plan` at `t` (absolute), wherever that is (inside a turn too); `None` past
/// its end.
pub fn state_at(plan: &Plan, t: VehicleTime) -> Option<Measured> {
    let tau = t - plan.t0;
    if !(0.0..=plan.path.duration()).contains(&tau) {
        return None;
    }
    let r = plan.path.sample(tau);
    Some(Measured {
        t,
        pos: r.pos,
        vel: cotiming_core::geom::unit(r.heading) * plan.speed,
        yaw: r.heading,
        airspeed: plan.speed,
    })
}

/// The first keep-out disc the path enters after `from` seconds on it, and when (s on the path);
/// checked every metre.
pub fn entered_after(path: &Path, from: f64, keep_out: &[(V2, f64)]) -> Option<(usize, f64)> {
    let v = path.speed();
    let end = path.duration();
    let n = ((end - from).max(0.0) * v).ceil() as usize;
    for k in 0..=n {
        let t = (from + k as f64 / v).min(end);
        let q = path.sample(t).pos;
        if let Some(i) = keep_out.iter().position(|&(h, r)| (q - h).norm() < r) {
            return Some((i, t));
        }
    }
    None
}

/// The first keep-out disc the path enters, checked every metre along its exact arcs (the
/// planner already proved it does not; this is the last line before flying it).
pub fn first_entered(path: &Path, keep_out: &[(V2, f64)]) -> Option<usize> {
    for prim in path.prims() {
        let n = (prim.length.ceil() as usize).max(1);
        for k in 0..=n {
            let q = prim.at(prim.length * k as f64 / n as f64);
            if let Some(i) = keep_out.iter().position(|&(h, r)| (q - h).norm() < r) {
                return Some(i);
            }
        }
    }
    None
}

/// The first part (primitive) of the path that leaves `area`, by its exact extent (the
/// planner already proved none does; this is the last line before flying it).
pub fn first_outside(path: &Path, area: &Rect) -> Option<usize> {
    let inside = area.grow(1e-6);
    path.prims().iter().position(|p| {
        let b = p.bounds();
        !(inside.contains(b.min) && inside.contains(b.max))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::planning::world::Target;
    use cotiming_mav::dialect::cotiming::MavFrame;

    /// The field of the scripted tests: ten threats with 80 m keep-outs between a start at the
    /// origin flying north and a target 2.1 km north and east.
    pub fn field() -> World {
        let threats = [
            (500.0, 300.0),
            (400.0, 1200.0),
            (900.0, 700.0),
            (1300.0, 150.0),
            (1200.0, 1500.0),
            (700.0, 2000.0),
            (1700.0, 1000.0),
            (1550.0, 2400.0),
            (2200.0, 500.0),
            (2500.0, 1500.0),
        ];
        World {
            target: Target {
                seq: 1,
                pos: V2::new(2100.0, 2100.0),
                alt: 100.0,
                alt_frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                radius: 30.0,
            },
            threats: threats.iter().map(|&(n, e)| V2::new(n, e)).collect(),
            keep_out: threats
                .iter()
                .map(|&(n, e)| (V2::new(n, e), 80.0))
                .collect(),
            area: Some(cotiming_core::geom::Rect {
                min: V2::new(-400.0, -400.0),
                max: V2::new(2900.0, 2800.0),
            }),
            ignored: Vec::new(),
        }
    }

    fn at(pos: V2, heading: f64, t: f64) -> Measured {
        Measured {
            t: VehicleTime(t),
            pos,
            vel: cotiming_core::geom::unit(heading) * 25.0,
            yaw: heading,
            airspeed: 25.0,
        }
    }

    #[test]
    fn plans_through_the_field_in_three_steps() {
        let w = field();
        let mut p = CoopParams::default();
        p.set("COOP_KAPPA", 0.9).unwrap();
        let start = at(V2::zeros(), 0.0, 1000.0);
        let first = plan_alone(&w, &p, 1, &start, None).unwrap();
        assert!(first_entered(&first.path, &w.keep_out).is_none());
        assert!((first.path.sample(0.0).pos - start.pos).norm() < 1e-9);
        // The plan's time zero is the start's, to the wire's microsecond.
        assert!((first.t0 - VehicleTime(1000.0)).abs() < 1e-6);
        assert_eq!(first.ts, first.arrival);
        eprintln!(
            "field plan: {:.0} m at {:.1} m/s, {:.1} s, route {:?}",
            first.length,
            first.speed,
            first.path.duration(),
            first
                .waypoints
                .iter()
                .map(|p| (p.x.round(), p.y.round()))
                .collect::<Vec<_>>()
        );
        // COOP_DELTA shifts Ts, not the arrival: Ts = arrival - DELTA.
        let mut q = p;
        q.set("COOP_DELTA", 40.0).unwrap();
        let late = plan_alone(&w, &q, 1, &start, None).unwrap();
        assert!((late.arrival - first.arrival).abs() < 1e-6);
        assert!((late.ts - (late.arrival - 40.0)).abs() < 1e-6);
        // COOP_TS_MIN bounds Ts (not the arrival): with DELTA 40, Ts at least 5 s later than the
        // optimum puts the arrival at least 45 s after it.
        let ts_min = late.ts + 5.0;
        let bounded = plan_alone(&w, &q, 1, &start, Some(ts_min)).unwrap();
        assert!(bounded.ts >= ts_min - 1e-6, "Ts {}", bounded.ts);
        assert!(bounded.arrival >= ts_min + 40.0 - 1e-6);
        // Re-planned half-way from the flown path: starts exactly there.
        let from = splice(
            &first,
            first.t0 + 0.5 * first.path.duration(),
            100.0,
            &w.keep_out,
        )
        .unwrap();
        let again = plan_alone(&w, &p, 1, &from, None).unwrap();
        assert!((again.path.sample(0.0).pos - from.pos).norm() < 1e-9);
        // Same inputs, same bits: every UAV re-evaluating this one gets the same answer.
        let twice = plan_alone(&w, &p, 1, &from, None).unwrap();
        assert_eq!(
            twice.arrival.secs().to_bits(),
            again.arrival.secs().to_bits()
        );
        assert_eq!(twice.speed.to_bits(), again.speed.to_bits());
        assert_eq!(twice.path.prims(), again.path.prims());
        // A pop-up keep-out on the path ahead: the re-plan avoids it.
        let mut popped = w.clone();
        // 700 m down the path from the re-plan point: room for the entry turn (radius
        // v_max / c, 200 m here) before it.
        let ahead = first
            .path
            .sample(0.5 * first.path.duration() + 700.0 / first.speed)
            .pos;
        popped.threats.push(ahead);
        popped.keep_out.push((ahead, 120.0));
        let s = splice(
            &first,
            first.t0 + 0.5 * first.path.duration(),
            100.0,
            &popped.keep_out,
        )
        .unwrap();
        let around = plan_alone(&popped, &p, 1, &s, None).unwrap();
        assert!(first_entered(&around.path, &popped.keep_out).is_none());
        assert!(candidates(&popped, &p, &s).unwrap().waived.is_empty());
        // One that pops up around the re-plan point: the paths leave it, keeping what the
        // entry turns allow from its centre, and say which zone they waive.
        let mut inside = w.clone();
        inside.threats.push(s.pos + V2::new(30.0, 0.0));
        inside.keep_out.push((s.pos + V2::new(30.0, 0.0), 120.0));
        let c = candidates(&inside, &p, &s).unwrap();
        let k = inside.keep_out.len() - 1;
        assert_eq!(c.waived.len(), 1, "{:?}", c.waived);
        assert_eq!((c.waived[0].index, c.waived[0].edge), (k, 0.0));
        assert!(c.waived[0].kept < 30.0, "{:?}", c.waived);
        let out = plan_alone(&inside, &p, 1, &s, None).unwrap();
        assert_eq!(first_entered(&out.path, &inside.keep_out), Some(k));
        let mut shrunk = inside.keep_out.clone();
        shrunk[k].1 = c.waived[0].kept;
        assert!(first_entered(&out.path, &shrunk).is_none());
        // Step 3 refuses a piece that is not a candidate.
        let c = candidates(&w, &p, &start).unwrap();
        assert_eq!(
            smooth(
                &c,
                99,
                100.0,
                VehicleTime(0.0),
                VehicleTime(0.0),
                0.0,
                &[],
                (0, 0, Members::EMPTY)
            )
            .unwrap_err(),
            PlanningError::NoSuchPiece(99)
        );
    }

    /// North then east at 24 m/s over ground in 5 m/s blowing east: 24.5 m/s of air on the
    /// first leg, 19 on the second, and within 24 +- 5 through the smoothed turn (which may
    /// swing past north first).
    #[test]
    fn the_airspeeds_a_path_needs_in_wind() {
        let route = cotiming_core::dts::Route::new(&[
            V2::new(0.0, 0.0),
            V2::new(3000.0, 0.0),
            V2::new(3000.0, 3000.0),
        ])
        .unwrap();
        let path = route.smooth(24.0, 8f64.to_radians()).unwrap();
        let (lo, hi) = airspeeds_needed(&path, V2::new(0.0, 5.0), 1.0);
        assert!((lo - 19.0).abs() < 0.01, "{lo}");
        assert!(hi >= 24.0f64.hypot(5.0) - 0.01 && hi <= 29.0, "{hi}");
        // Still air: the ground speed; at altitude EAS is less than TAS.
        let (lo, hi) = airspeeds_needed(&path, V2::zeros(), 0.9);
        assert!(
            (lo - 21.6).abs() < 1e-9 && (hi - 21.6).abs() < 1e-9,
            "{lo} {hi}"
        );
    }
}
