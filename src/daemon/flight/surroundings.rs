//! What the flight knows of the world it flies in: the autopilot's mission and fence as last
//! downloaded (and whether they are the autopilot's now), the world built from them, and the
//! pop-up threats teammates reported, planned around from then on. A change in a mission
//! starts a new round (threat reports at most every [`THREAT_ROUND_GAP_S`]).

use super::*;

/// Teammates' pop-up threats kept (for as long as the daemon runs): each is planned around,
/// so without a bound a teammate gone wrong (or a forger on an unsigned team) could grow the
/// world, and every plan's time, without end. The paper's field has 33 threats.
pub const MAX_REPORTED_THREATS: usize = 256;

/// Without a fence area, a reported threat this far (m) beyond the target is ignored.
pub const FAR_THREAT_M: f64 = 50_000.0;

#[derive(Debug, Clone, Default)]
pub(super) struct Surroundings {
    /// The autopilot's stores as last downloaded.
    pub stores: Option<Arc<Stores>>,
    /// They are the ones the autopilot holds now.
    pub in_sync: bool,
    /// The world from the stores alone...
    pub own: Option<World>,
    /// ...teammates' reported threats (centre, keep-out radius)...
    pub reported: Vec<(V2, f64)>,
    /// ...and both: what the flight plans in.
    pub world: Option<World>,
}

impl Flight {
    /// The world from the stores and parameters, with teammates' reported threats; a problem
    /// is said, and the last good world (and plan) stays. `true` when the world changed.
    pub(super) fn rebuild_world(&mut self, out: &mut Vec<Out>) -> bool {
        if let Some(s) = self.known.stores.clone() {
            match world::build(
                &self.cfg.frame,
                &s.mission,
                &s.fence,
                s.skip_home,
                self.params.get(params::ACC_RAD),
            ) {
                Ok(w) => {
                    for note in &w.ignored {
                        tracing::info!("{note}");
                    }
                    self.known.own = Some(w);
                }
                Err(world::WorldError::NoTarget) if s.mission.is_empty() => {
                    tracing::info!("no mission on the autopilot yet");
                }
                Err(e) => {
                    let keep = if self.pilot.flown().is_some() {
                        "; keeping the current plan"
                    } else {
                        ""
                    };
                    self.say(
                        out,
                        MavSeverity::MAV_SEVERITY_ERROR,
                        format!("mission/fence rejected: {e}{keep}"),
                    );
                }
            }
        }
        let Some(mut w) = self.known.own.clone() else {
            return false;
        };
        for &(c, r) in &self.known.reported {
            let known = w
                .keep_out
                .iter()
                .any(|&(k, kr)| (k - c).norm() < 1.0 && (kr - r).abs() < 1.0);
            let at_target = (c - w.target.pos).norm() <= r;
            if !known && !at_target {
                w.threats.push(c);
                w.keep_out.push((c, r));
            }
        }
        let changed = self.known.world.as_ref() != Some(&w);
        self.known.world = Some(w);
        self.update_ready();
        changed
    }

    /// New stores from the autopilot. In a mission, new exclusion circles are reported to the
    /// team, and a changed world starts a new round.
    pub fn on_stores(&mut self, now: WallTime, stores: Arc<Stores>) -> Vec<Out> {
        let mut out = Vec::new();
        let before: Vec<(V2, f64)> = self
            .known
            .own
            .as_ref()
            .map_or(Vec::new(), |w| w.keep_out.clone());
        self.known.stores = Some(stores.clone());
        let changed = self.rebuild_world(&mut out);
        if changed && self.in_mission() {
            let popped = self.new_circles(&stores, &before);
            if !popped.is_empty() {
                let n = popped.len();
                let mut ev = Vec::new();
                self.team.report_threats(now, &popped, &mut ev);
                self.handle(now, ev, &mut out);
                if !self.team.solo() {
                    tracing::info!("reported {n} new threat(s) to the team");
                }
            }
            if self.phase.arrived() {
                // This UAV's part is flown: a new mission is flown when it is started, not
                // because it was uploaded (teammates still flying re-agree on what was
                // reported to them, with this UAV's arrival fixed).
                self.say(
                    &mut out,
                    MavSeverity::MAV_SEVERITY_INFO,
                    "mission or fence changed after the arrival: MISSION_START flies it".into(),
                );
            } else {
                self.say(
                    &mut out,
                    MavSeverity::MAV_SEVERITY_INFO,
                    "mission or fence changed: re-agreeing".into(),
                );
                // The round starts once the stores are in step with the autopilot (at once
                // when they are already), so it plans against what the autopilot holds.
                if self.known.in_sync {
                    self.new_round(now, &mut out);
                } else {
                    self.rounds.when_synced = true;
                }
            }
        }
        self.try_resume(now, &mut out);
        out
    }

    /// Exclusion circles of `stores` that were not among the keep-outs `before`.
    fn new_circles(&self, stores: &Stores, before: &[(V2, f64)]) -> Vec<Circle> {
        let mut v = Vec::new();
        for it in &stores.fence {
            if it.command != MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION {
                continue;
            }
            let Ok(c) = world::local(&self.cfg.frame, it.x, it.y) else {
                continue;
            };
            let r = it.param1 as f64;
            if !before
                .iter()
                .any(|&(k, kr)| (k - c).norm() < 1.0 && (kr - r).abs() < 1.0)
            {
                v.push(Circle {
                    lat_e7: it.x,
                    lon_e7: it.y,
                    radius: it.param1,
                });
            }
        }
        v
    }

    pub fn on_in_sync(&mut self, now: WallTime, in_sync: bool) -> Vec<Out> {
        self.known.in_sync = in_sync;
        self.update_ready();
        let mut out = Vec::new();
        if in_sync && std::mem::take(&mut self.rounds.when_synced) && self.in_mission() {
            self.new_round(now, &mut out);
        }
        if in_sync {
            if let Some(c) = self.take_start_command() {
                self.mission_start_now(now, c.asked_by, &mut out);
            }
        }
        self.try_resume(now, &mut out);
        out
    }

    /// A teammate's pop-up threats: planned around from now on; in a mission, a new round.
    pub(super) fn on_threats(
        &mut self,
        now: WallTime,
        from: u8,
        circles: &[Circle],
        out: &mut Vec<Out>,
    ) {
        let mut added = 0;
        let mut refused = 0;
        for c in circles {
            let Ok(p) = world::local(&self.cfg.frame, c.lat_e7, c.lon_e7) else {
                continue;
            };
            let r = c.radius as f64;
            if !(r.is_finite() && (0.0..cotiming_mav::fence::MAX_KEEP_OUT_RADIUS_M).contains(&r)) {
                self.say(
                    out,
                    MavSeverity::MAV_SEVERITY_WARNING,
                    format!("UAV {from} reports a threat of radius {r:.0} m: ignored"),
                );
                continue;
            }
            if let Some(far) = self.far_from_the_area(p, r) {
                self.say(
                    out,
                    MavSeverity::MAV_SEVERITY_WARNING,
                    format!(
                        "UAV {from} reports a threat {:.1} km outside the operating area: ignored",
                        far / 1000.0
                    ),
                );
                continue;
            }
            if self
                .known
                .reported
                .iter()
                .any(|&(q, qr)| (q - p).norm() < 1.0 && (qr - r).abs() < 1.0)
            {
                continue;
            }
            if self.known.reported.len() >= MAX_REPORTED_THREATS {
                refused += 1;
                continue;
            }
            self.known.reported.push((p, r));
            added += 1;
        }
        if refused > 0 {
            self.say(
                out,
                MavSeverity::MAV_SEVERITY_WARNING,
                format!(
                    "UAV {from} reports {refused} more threat(s) than the {MAX_REPORTED_THREATS} kept from teammates: ignored"
                ),
            );
        }
        if added > 0 && self.rebuild_world(out) && self.in_mission() {
            let due = self.rounds.threat_round_at + THREAT_ROUND_GAP_S;
            // Without telemetry, or with a clock gone back, the gap cannot be measured.
            let t = self.now_v().filter(|&t| t >= self.rounds.threat_round_at);
            let Some(t) = t.filter(|&t| t < due) else {
                self.say(
                    out,
                    MavSeverity::MAV_SEVERITY_INFO,
                    format!("UAV {from} reports {added} pop-up threat(s): re-agreeing"),
                );
                self.new_round(now, out);
                self.rounds.threat_round_at = self.now_v().unwrap_or(VehicleTime::NEG_INFINITY);
                return;
            };
            if self.rounds.threat_round_due.is_none() {
                self.rounds.threat_round_due = Some(due);
                self.say(
                    out,
                    MavSeverity::MAV_SEVERITY_NOTICE,
                    format!(
                        "UAV {from} reports {added} pop-up threat(s) {:.1} s after the last round for threats: re-agreeing in {:.1} s, around all reported by then",
                        t - self.rounds.threat_round_at,
                        due - t
                    ),
                );
            }
        }
    }

    /// A round for threats reported since the last one, once [`THREAT_ROUND_GAP_S`] has passed.
    pub(super) fn threat_round_if_due(
        &mut self,
        now: WallTime,
        t: VehicleTime,
        out: &mut Vec<Out>,
    ) {
        if self
            .rounds
            .threat_round_due
            .is_some_and(|due| t >= due || t < self.rounds.threat_round_at)
        {
            self.rounds.threat_round_due = None;
            if self.in_mission() {
                self.new_round(now, out);
                self.rounds.threat_round_at = t;
            }
        }
    }

    /// How far a threat disc lies outside where this UAV can fly (the fence's area, or
    /// [`FAR_THREAT_M`] around the target without one), if it does: such a report cannot change
    /// a path, and re-agreeing on it would let one bad report move the whole team.
    fn far_from_the_area(&self, p: V2, r: f64) -> Option<f64> {
        let own = self.known.own.as_ref()?;
        let gap = match own.area {
            Some(a) => {
                let dx = (a.min.x - p.x).max(p.x - a.max.x).max(0.0);
                let dy = (a.min.y - p.y).max(p.y - a.max.y).max(0.0);
                dx.hypot(dy) - r
            }
            None => (p - own.target.pos).norm() - r - FAR_THREAT_M,
        };
        (gap > 0.0).then_some(gap)
    }
}
