//! The agreement on a perfect in-memory network, for the offline `cotiming plan`.

use super::*;
use crate::time::WallTime;

/// Runs the agreement of `offers` (one per member, system ids ascending or not) on a perfect
/// in-memory network, every message through its MAVLink frame: the decision the daemons
/// would reach from these functions. Used by `cotiming plan`.
pub fn agree_offline(offers: &[(u8, Offer)]) -> Result<Agreement, CmError> {
    let mask = offers.iter().fold(0, |m, (id, _)| m | bit(*id));
    let mut teams: Vec<Team> = offers.iter().map(|(id, _)| Team::new(*id, mask)).collect();
    for t in &mut teams {
        t.set_ready(true);
    }
    let mut queue: std::collections::VecDeque<(usize, Vec<Event>)> = Default::default();
    for (i, t) in teams.iter_mut().enumerate() {
        let mut ev = Vec::new();
        t.tick(WallTime(0.0), &mut ev);
        queue.push_back((i, ev));
    }
    let mut result: Vec<Option<Result<Agreement, CmError>>> = vec![None; teams.len()];
    let mut started = false;
    let mut steps = 0;
    loop {
        let Some((i, events)) = queue.pop_front() else {
            if started {
                break;
            }
            started = true;
            let mut ev = Vec::new();
            teams[0].start_mission(WallTime(0.0), &mut ev);
            queue.push_back((0, ev));
            continue;
        };
        steps += 1;
        if steps > 1_000_000 {
            break;
        }
        for e in events {
            match e {
                Event::Send(dest, msg) => {
                    let from = teams[i].me;
                    let bytes = cotiming_mav::frame::encode(from, 191, 0, &msg);
                    let Some(Ok(frame)) = cotiming_mav::frame::frames(&bytes).into_iter().next()
                    else {
                        continue;
                    };
                    let Ok(back) = frame.parse() else { continue };
                    for (j, t) in teams.iter_mut().enumerate() {
                        let to_j = match dest {
                            Dest::All => j != i,
                            Dest::Member(id) => t.me == id,
                        };
                        if to_j {
                            let mut ev = Vec::new();
                            t.receive(WallTime(0.0), from, &back, &mut ev);
                            queue.push_back((j, ev));
                        }
                    }
                }
                Event::NeedFunction { mission, round } => {
                    let offer = &offers[i].1;
                    let mut ev = Vec::new();
                    teams[i].publish(WallTime(0.0), mission, round, offer, &mut ev);
                    queue.push_back((i, ev));
                }
                Event::Agreed(a) => result[i] = Some(Ok(a)),
                Event::Failed { error, .. } => result[i] = Some(Err(error)),
                _ => {}
            }
        }
    }
    match result.into_iter().next().flatten() {
        Some(r) => r,
        None => Err(CmError::Empty),
    }
}
