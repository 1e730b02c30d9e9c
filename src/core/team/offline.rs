//! The agreement on a perfect in-memory network, for the offline `cotiming plan`.

use super::*;
use crate::time::WallTime;

/// Runs the agreement of `offers` (one per member, system ids ascending or not) on a perfect
/// in-memory broadcast network in simulated time, every message through its MAVLink frame:
/// the decision the daemons would reach from these functions. Used by `cotiming plan`.
pub fn agree_offline(offers: &[(u8, Offer)]) -> Result<Agreement, CmError> {
    let roster: Members = offers.iter().map(|(id, _)| *id).collect();
    let mut teams: Vec<Team> = offers
        .iter()
        .map(|(id, _)| Team::new(*id, roster, *id as u32))
        .collect();
    for t in &mut teams {
        t.set_ready(true);
    }
    let mut result: Vec<Option<Result<Agreement, CmError>>> = vec![None; teams.len()];
    let mut pending: Vec<(usize, Vec<Event>)> = Vec::new();
    let dt = 0.01;
    for step in 0..60_000u32 {
        let now = WallTime(step as f64 * dt);
        if step == 30 {
            // Every member heard by then: the mission starts.
            let mut ev = Vec::new();
            teams[0].start_mission(now, &mut ev);
            pending.push((0, ev));
        }
        for (i, t) in teams.iter_mut().enumerate() {
            let mut ev = Vec::new();
            t.tick(now, &mut ev);
            pending.push((i, ev));
        }
        while let Some((i, events)) = pending.pop() {
            for e in events {
                match e {
                    Event::Send(_, msg) => {
                        let from = teams[i].me;
                        let bytes = cotiming_mav::frame::encode(from, 191, 0, &msg);
                        let Some(Ok(frame)) =
                            cotiming_mav::frame::frames(&bytes).into_iter().next()
                        else {
                            continue;
                        };
                        let Ok(back) = frame.parse() else { continue };
                        for (j, t) in teams.iter_mut().enumerate() {
                            if j != i {
                                let mut ev = Vec::new();
                                t.receive(now, from, &back, &mut ev);
                                pending.push((j, ev));
                            }
                        }
                    }
                    Event::NeedFunction { mission, round } => {
                        let offer = &offers[i].1;
                        let mut ev = Vec::new();
                        teams[i].publish(now, mission, round, offer, &mut ev);
                        pending.push((i, ev));
                    }
                    Event::Agreed(a) => result[i] = Some(Ok(a)),
                    Event::Failed { error, .. } => result[i] = Some(Err(error)),
                    _ => {}
                }
            }
        }
        if result.iter().all(Option::is_some) {
            break;
        }
    }
    match result.into_iter().next().flatten() {
        Some(r) => r,
        None => Err(CmError::Empty),
    }
}
