//! The mission in flight as kept in the state file, to resume after a restart: the plan being
//! flown, exactly (its path primitives), and the agreement it came from, so a restarted daemon
//! tracks the same reference as if it had never stopped.

use crate::daemon::autopilot::stores::Stores;
use crate::daemon::planning::Plan;
use cotiming_core::geom::V2;
use cotiming_core::team::Members;
use cotiming_core::time::VehicleTime;

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Resume {
    pub plan_id: u16,
    pub mission_id: u32,
    pub fence_id: u32,
    /// The team mission and round the plan was agreed in, and its members.
    #[serde(default)]
    pub team_mission: u32,
    #[serde(default)]
    pub round: u32,
    #[serde(default)]
    pub members: Members,
    pub t0: VehicleTime,
    pub ts: VehicleTime,
    pub speed: f64,
    pub turn_rate: f64,
    pub length: f64,
    pub cost: f64,
    pub piece: usize,
    /// Earliest Ts the mission allows (absolute s), if any.
    #[serde(default)]
    pub ts_min: Option<VehicleTime>,
    /// Path primitives: start north, start east, heading, length, curvature.
    pub prims: Vec<[f64; 5]>,
    pub waypoints: Vec<[f64; 2]>,
}

impl Resume {
    pub fn of(
        plan_id: u16,
        stores: Option<&Stores>,
        p: &Plan,
        ts_min: Option<VehicleTime>,
    ) -> Resume {
        Resume {
            plan_id,
            mission_id: stores.map_or(0, |s| s.mission_id),
            fence_id: stores.map_or(0, |s| s.fence_id),
            team_mission: p.mission,
            round: p.round,
            members: p.members,
            t0: p.t0,
            ts: p.ts,
            speed: p.speed,
            turn_rate: p.path.turn_rate(),
            length: p.length,
            cost: p.cost,
            piece: p.piece,
            ts_min,
            prims: p
                .path
                .prims()
                .iter()
                .map(|q| [q.start.x, q.start.y, q.heading, q.length, q.curvature])
                .collect(),
            waypoints: p.waypoints.iter().map(|w| [w.x, w.y]).collect(),
        }
    }

    /// The plan again, checked (a damaged file gives an error, not a wild path).
    pub fn plan(&self) -> Result<Plan, cotiming_core::dts::DtsError> {
        let prims = self
            .prims
            .iter()
            .map(|q| cotiming_core::dts::Prim {
                start: V2::new(q[0], q[1]),
                heading: q[2],
                length: q[3],
                curvature: q[4],
            })
            .collect();
        let path = cotiming_core::dts::Path::from_prims(prims, self.speed, self.turn_rate)?;
        Ok(Plan {
            t0: self.t0,
            arrival: self.t0 + path.duration(),
            ts: self.ts,
            speed: self.speed,
            length: self.length,
            cost: self.cost,
            piece: self.piece,
            candidates: Vec::new(),
            waypoints: self.waypoints.iter().map(|w| V2::new(w[0], w[1])).collect(),
            path,
            mission: self.team_mission,
            round: self.round,
            members: self.members,
        })
    }

    /// The state file's text: JSON keeps every f64 exactly.
    pub fn to_text(r: Option<&Resume>) -> String {
        r.and_then(|r| serde_json::to_string(r).ok())
            .unwrap_or_else(|| "{}".to_string())
    }

    /// The state file read back; `None` for an empty or unreadable one.
    pub fn from_text(text: &str) -> Option<Resume> {
        Resume::parse(text).ok().flatten()
    }

    /// The state file read back: `Ok(None)` when no mission was in flight (empty, or `{}` as
    /// [`Resume::to_text`] writes it), and an error saying why for a file that is neither,
    /// which the daemon must say rather than start as if there had been no mission.
    pub fn parse(text: &str) -> Result<Option<Resume>, String> {
        let t = text.trim();
        if t.is_empty() || t == "{}" {
            return Ok(None);
        }
        serde_json::from_str(t).map(Some).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::guidance::tracker::Measured;
    use crate::daemon::params::CoopParams;
    use crate::daemon::planning;

    fn a_plan() -> Plan {
        let w = crate::daemon::planning::world::tests::world();
        let m = Measured {
            t: VehicleTime(1.8e9),
            pos: V2::zeros(),
            vel: V2::new(25.0, 0.0),
            yaw: 0.0,
            airspeed: 25.0,
        };
        match planning::plan_alone(&w, &CoopParams::default(), 1, &m, None) {
            Ok(p) => p,
            Err(e) => panic!("{e}"),
        }
    }

    /// The state file gives back the very path that was flown (JSON keeps f64 exactly), and a
    /// damaged one is an error, not a path.
    #[test]
    fn the_resume_state_round_trips_and_refuses_damage() {
        let p = a_plan();
        let r = Resume::of(3, None, &p, Some(VehicleTime(1.8e9 + 5.0)));
        let back = Resume::from_text(&Resume::to_text(Some(&r))).unwrap();
        assert_eq!(back, r);
        let q = back.plan().unwrap();
        assert_eq!(q.arrival, p.arrival);
        assert_eq!(
            (q.mission, q.round, q.members),
            (p.mission, p.round, p.members)
        );
        for k in 0..50 {
            let t = p.path.duration() * k as f64 / 49.0;
            assert_eq!(q.path.sample(t).pos, p.path.sample(t).pos);
        }
        let mut bad = r.clone();
        bad.prims[1][0] += 5.0; // no longer joins
        assert!(bad.plan().is_err());
        let mut bad = r.clone();
        bad.prims[0][4] = 1.0; // a 1 m radius turn
        assert!(bad.plan().is_err());
        let mut bad = r;
        bad.speed = f64::NAN;
        assert!(bad.plan().is_err());
        assert!(Resume::from_text("{}").is_none());
        assert!(Resume::from_text("garbage").is_none());
        assert_eq!(Resume::parse(""), Ok(None));
        assert_eq!(Resume::parse(" {}\n"), Ok(None));
        let text = Resume::to_text(Some(&back));
        for bad in ["garbage", &text[..text.len() / 2], "{\"plan\": 3}"] {
            assert!(Resume::parse(bad).is_err(), "{bad:.40}");
        }
    }
}
