//! One UAV's plan from where it is now: WPP against the fence's threats and keep-outs, its
//! coordination function made at the current time, the timing decision (alone: the CM over
//! itself; later the team's), and the chosen path smoothed at its speed.
//!
//! Pure: the vehicle's measured state and time are arguments.

use crate::cf::{CoordinationFunction, CostWeights, Piece};
use crate::cm::{self, CmError, Member};
use crate::daemon::params::{self, CoopParams};
use crate::daemon::tracker::Measured;
use crate::daemon::world::World;
use crate::dts::{DtsError, Path};
use crate::geom::V2;
use crate::plan::area_around;
use crate::wpp::{Candidate, Planner, SearchParams, Vehicle, WppError};

/// How many paths a re-plan looks at when the usual k cannot make its arrival time.
const WIDE_K: usize = 30;

/// What the arrival time must be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Goal {
    /// The cheapest arrival no earlier than `earliest` (absolute, s): a new mission.
    Best { earliest: f64 },
    /// Exactly this arrival (absolute, s): a re-plan keeps the time the mission was given.
    Arrive(f64),
}

#[derive(Debug, Clone)]
pub struct Plan {
    /// When it was made (absolute, s): the path's time zero.
    pub t0: f64,
    pub arrival: f64,
    /// The coordination variable (team window opening).
    pub ts: f64,
    pub speed: f64,
    pub length: f64,
    pub cost: f64,
    /// Chosen candidate, in cost order.
    pub piece: usize,
    pub candidates: Vec<Candidate>,
    /// The waypoint route of the chosen path.
    pub waypoints: Vec<V2>,
    pub path: Path,
    /// `Some(x)`: the goal could not be met and this plan arrives `x` s after it (negative:
    /// before) at the nearest time the aircraft can make.
    pub off_goal: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("path planner: {0}")]
    Wpp(#[from] WppError),
    #[error("timing: {0}")]
    Cm(#[from] CmError),
    #[error("smoother: {0}")]
    Smooth(#[from] DtsError),
    #[error("the smoothed path enters keep-out zone {0}")]
    EntersKeepOut(usize),
}

/// The vehicle as the path planner sees it, from the parameters and the measurement.
pub fn vehicle(world: &World, p: &CoopParams, at: &Measured) -> Vehicle {
    Vehicle {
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

/// Plans from the measured state `at` (its time is the plan's t0).
pub fn plan(
    world: &World,
    p: &CoopParams,
    sysid: u8,
    at: &Measured,
    goal: Goal,
) -> Result<Plan, PlanError> {
    let veh = vehicle(world, p, at);
    let pts = world.threats.iter().copied().chain([veh.start, veh.target]);
    let area = world
        .area
        .unwrap_or_else(|| area_around(pts, veh.entry_radius()));
    let mut planner = Planner::new(&world.threats, area)?;
    planner.set_keep_out(world.keep_out.clone())?;
    let search = SearchParams {
        k: p.get(params::K) as usize,
        weights: weights(p),
        search_speed: None,
    };
    let mut candidates = planner.plan(&veh, &search)?.0;
    let t0 = at.t;
    // A fixed arrival time that none of the cheapest k paths can make: look further down the
    // cost order (a re-plan keeping the team's time matters more than the k-th cheapest).
    if let Goal::Arrive(t) = goal {
        let makes = |cs: &[Candidate]| cs.iter().any(|c| c.piece.contains(t - t0));
        if !makes(&candidates) && search.k < WIDE_K {
            let wide = SearchParams {
                k: WIDE_K,
                ..search
            };
            let more = planner.plan(&veh, &wide)?.0;
            if makes(&more) {
                candidates = more;
            }
        }
    }
    let pieces: Vec<Piece> = candidates.iter().map(|c| c.piece).collect();
    let (piece, theta, ts, cost, off_goal) = match goal {
        Goal::Best { earliest } => {
            let lo = earliest - t0;
            let kept: Vec<(usize, Piece)> = pieces
                .iter()
                .enumerate()
                .filter(|(_, q)| q.theta_max >= lo)
                .map(|(i, q)| {
                    (
                        i,
                        Piece {
                            theta_min: q.theta_min.max(lo),
                            ..*q
                        },
                    )
                })
                .collect();
            if kept.is_empty() {
                let (i, q) = latest(&pieces);
                (
                    i,
                    q.theta_max,
                    t0 + q.theta_max - p.get(params::DELTA),
                    q.cost(q.theta_max),
                    Some(q.theta_max - lo),
                )
            } else {
                let cf = CoordinationFunction::new(kept.iter().map(|k| k.1).collect())
                    .map_err(|_| WppError::NoPath)?;
                let d = cm::solve(&[Member {
                    id: sysid as u32,
                    t0,
                    delta: p.get(params::DELTA),
                    tau: p.get(params::TAU),
                    cf,
                }])?;
                let a = d.members[0];
                (kept[a.piece].0, a.theta, d.ts, a.cost, None)
            }
        }
        Goal::Arrive(t) => {
            let want = t - t0;
            let best = pieces
                .iter()
                .enumerate()
                .filter(|(_, q)| q.contains(want))
                .min_by(|a, b| a.1.cost(want).total_cmp(&b.1.cost(want)));
            match best {
                Some((i, q)) => (i, want, t - p.get(params::DELTA), q.cost(want), None),
                None => {
                    // The nearest time any path can make.
                    let (i, th) = pieces
                        .iter()
                        .enumerate()
                        .map(|(i, q)| (i, want.clamp(q.theta_min, q.theta_max)))
                        .min_by(|a, b| (a.1 - want).abs().total_cmp(&(b.1 - want).abs()))
                        .ok_or(WppError::NoPath)?;
                    let q = pieces[i];
                    (
                        i,
                        th,
                        t0 + th - p.get(params::DELTA),
                        q.cost(th),
                        Some(th - want),
                    )
                }
            }
        }
    };
    let c = &candidates[piece];
    let speed = (c.length / theta).clamp(c.v_lo, c.v_hi);
    let path = c.route.smooth(speed, veh.turn_rate)?;
    if let Some(i) = first_entered(&path, &world.keep_out) {
        return Err(PlanError::EntersKeepOut(i));
    }
    Ok(Plan {
        t0,
        arrival: t0 + path.duration(),
        ts,
        speed,
        length: c.length,
        cost,
        piece,
        waypoints: c.route.waypoints().to_vec(),
        candidates,
        path,
        off_goal,
    })
}

fn latest(pieces: &[Piece]) -> (usize, Piece) {
    let mut best = (0, pieces[0]);
    for (i, q) in pieces.iter().enumerate() {
        if q.theta_max > best.1.theta_max {
            best = (i, *q);
        }
    }
    best
}

/// Where a re-plan of the flown `plan` should start: the state on it at `t_from` (absolute) or,
/// if a manoeuvre is in progress then, where the next straight begins, so that the new plan
/// starts on a leg with the aircraft heading along it (a start inside a turn, next to a
/// waypoint, leaves the planner no flyable entry). `None` when no straight of at least
/// `min_straight` metres is left, or the flown path up to the splice enters a keep-out disc.
pub fn splice(
    plan: &Plan,
    t_from: f64,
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
        let dir = crate::geom::unit(r.heading);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::world::Target;
    use crate::dialect::cotiming::MavFrame;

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
            area: Some(crate::geom::Rect {
                min: V2::new(-400.0, -400.0),
                max: V2::new(2900.0, 2800.0),
            }),
            ignored: Vec::new(),
        }
    }

    fn at(pos: V2, heading: f64, t: f64) -> Measured {
        Measured {
            t,
            pos,
            vel: crate::geom::unit(heading) * 25.0,
            yaw: heading,
            airspeed: 25.0,
        }
    }

    #[test]
    fn plans_through_the_field_and_keeps_the_time_on_a_replan() {
        let w = field();
        let mut p = CoopParams::default();
        p.set("COOP_KAPPA", 0.9).unwrap();
        let first = plan(
            &w,
            &p,
            1,
            &at(V2::zeros(), 0.0, 1000.0),
            Goal::Best { earliest: 0.0 },
        )
        .unwrap();
        assert!(first.off_goal.is_none());
        assert!(first_entered(&first.path, &w.keep_out).is_none());
        eprintln!(
            "field plan: {:.0} m at {:.1} m/s, {:.1} s, route {:?}",
            first.length,
            first.speed,
            first.path.duration(),
            first.candidates[first.piece]
                .route
                .waypoints()
                .iter()
                .map(|p| (p.x.round(), p.y.round()))
                .collect::<Vec<_>>()
        );
        // Half-way along, re-planned to the same arrival time from the next straight.
        let from = splice(
            &first,
            first.t0 + 0.5 * first.path.duration(),
            100.0,
            &w.keep_out,
        )
        .unwrap();
        assert!(from.t >= first.t0 + 0.5 * first.path.duration());
        let again = plan(&w, &p, 1, &from, Goal::Arrive(first.arrival)).unwrap();
        assert!(again.off_goal.is_none());
        assert!((again.arrival - first.arrival).abs() < 1e-6);
        assert!((again.path.sample(0.0).pos - from.pos).norm() < 1e-9);
        // Same inputs, same bits: every UAV re-evaluating this one gets the same answer.
        let twice = plan(&w, &p, 1, &from, Goal::Arrive(first.arrival)).unwrap();
        assert_eq!(twice.arrival.to_bits(), again.arrival.to_bits());
        assert_eq!(twice.speed.to_bits(), again.speed.to_bits());
        assert_eq!(twice.path.prims(), again.path.prims());
        // A pop-up keep-out on the path ahead: the re-plan avoids it, on time from half-way;
        // from 30% along, the only ways round it are long, and the plan says how late it is.
        let mut popped = w.clone();
        let ahead = first.path.sample(0.6 * first.path.duration()).pos;
        popped.threats.push(ahead);
        popped.keep_out.push((ahead, 120.0));
        for (at_frac, on_time) in [(0.5, true), (0.3, false)] {
            let t = first.t0 + at_frac * first.path.duration();
            let s = splice(&first, t, 100.0, &popped.keep_out).unwrap();
            let around = plan(&popped, &p, 1, &s, Goal::Arrive(first.arrival)).unwrap();
            assert!(first_entered(&around.path, &popped.keep_out).is_none());
            assert_eq!(around.off_goal.is_none(), on_time, "{:?}", around.off_goal);
            eprintln!(
                "pop-up re-plan from {:.0}% along: {:+.1} s from the mission time",
                100.0 * at_frac,
                around.arrival - first.arrival
            );
        }
        // An arrival time nobody can make: flown at the nearest, and said.
        let late = plan(&w, &p, 1, &from, Goal::Arrive(first.arrival + 1e4)).unwrap();
        assert!(late.off_goal.unwrap() < -1000.0);
    }
}
