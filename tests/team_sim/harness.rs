//! A whole team in one process, in simulated time: the SITL's vehicles (the library, the same
//! code `cotiming-sitl` runs) and one daemon core ([`Node`]) per UAV, stepped together at the
//! simulator's 100 Hz, every message through its MAVLink frame. The autopilot links are
//! direct, or drop frames both ways on a seeded schedule ([`Sim::set_autopilot_loss`]); the
//! team link is an in-memory network that drops, delays and duplicates on a seeded schedule. Planning jobs run at once and their results arrive 20 ms of simulated time later.
//! The daemons' wall clock is the simulated clock (speedup 1), so the team's timers (3 s of
//! silence, 0.2 s re-sends) keep their real meaning. No sockets, no wall clock: exact and
//! repeatable.

#![allow(dead_code)]

#[path = "actions.rs"]
mod actions;

use std::net::SocketAddr;

use cotiming::daemon::config::DaemonConfig;
use cotiming::daemon::guidance::pilot::Progress;
use cotiming::daemon::node::{Effect, Node};
use cotiming::daemon::planning::{Candidates, PlanningError};
use cotiming::offline::scenario::Scenario;
use cotiming_core::geom::V2;
use cotiming_core::time::WallTime;
use cotiming_mav::dialect::cotiming::*;
use cotiming_mav::frame::{self, Frame};
use cotiming_mav::geodesy::{Geodetic, LocalFrame};
use cotiming_sitl::airframe::Airframe;
use cotiming_sitl::autopilot::Design;
use cotiming_sitl::mission::Peer;
use cotiming_sitl::sim::DT;
use cotiming_sitl::vehicle::{Dest, Reply, Start, Vehicle};
use cotiming_sitl::wind::Wind;
use mavlink_core::{Message as _, MessageData};

pub const ORIGIN: [f64; 3] = [40.2338, -111.6585, 1387.0];
pub const EPOCH_US: u64 = 1_800_000_000_000_000;
const GCS: Peer = Peer {
    sysid: 255,
    compid: 190,
};

/// The paper's missions, as bundled.
pub fn scenario(name: &str) -> Scenario {
    let text = match name {
        "simultaneous" => include_str!("../../configs/scenarios/simultaneous.toml"),
        "tight" => include_str!("../../configs/scenarios/tight.toml"),
        _ => include_str!("../../configs/scenarios/loose.toml"),
    };
    match Scenario::parse(text, name) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    }
}

/// Seeded xorshift64*.
struct Rng(u64);
impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The team link: loss, duplication and delay per datagram.
pub struct Net {
    rng: Rng,
    pub loss: f64,
    pub dup: f64,
    pub max_delay: f64,
    queue: Vec<(f64, u64, usize, SocketAddr, Vec<u8>)>,
    seq: u64,
    /// Team links that carry nothing: (to, from) by index (a one-way link, a relay-only pair).
    pub cut: std::collections::BTreeSet<(usize, usize)>,
}

impl Net {
    pub fn new(seed: u64, loss: f64, dup: f64, max_delay: f64) -> Net {
        Net {
            rng: Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1),
            loss,
            dup,
            max_delay,
            queue: Vec::new(),
            seq: 0,
            cut: std::collections::BTreeSet::new(),
        }
    }
}

/// What one UAV's daemon said and sent, as a ground station and the test see it.
#[derive(Default)]
pub struct Seen {
    pub texts: Vec<(f64, String)>,
    /// COMMAND_ACKs the daemon sent to the GCS: (time, command, result).
    pub acks: Vec<(f64, MavCmd, MavResult)>,
    pub status: Option<COOP_STATUS_DATA>,
    pub team_frames: u64,
    pub team_bytes: u64,
    /// Every team frame sent: (time, message id, datagrams).
    pub team_sent: Vec<(f64, u32, usize)>,
    /// Team frames sent to an address that is no teammate's.
    pub to_strangers: u64,
    /// When each guidance setpoint (COMMAND_INT GUIDED_CHANGE_HEADING) went to the autopilot.
    pub setpoints: Vec<f64>,
    /// Truth: the closest approach to the target (distance m, vehicle unix s).
    pub closest: (f64, f64),
    prev: Option<(f64, V2, V2)>,
}

/// A team datagram as a listener captured it: (time, from, to, bytes).
pub type Tapped = (f64, usize, usize, Vec<u8>);

pub struct Sim {
    pub vehicles: Vec<Vehicle>,
    pub nodes: Vec<Option<Node>>,
    pub cfgs: Vec<DaemonConfig>,
    pub seen: Vec<Seen>,
    pub net: Net,
    /// Simulated time (s) since the start; the vehicles' clocks are EPOCH_US + this.
    pub t: f64,
    jobs: Vec<(f64, usize, u64, Result<Candidates, PlanningError>)>,
    pub target: V2,
    pub frame: LocalFrame,
    steps: u64,
    /// Last state file text written by each daemon (for restarts).
    pub state_files: Vec<String>,
    pub params_files: Vec<String>,
    /// The autopilot links' loss (each frame, each way) and what it dropped.
    ap_loss: f64,
    ap_rng: Rng,
    /// Autopilot links cut off entirely (every frame lost both ways), by vehicle.
    ap_cut: Vec<bool>,
    pub ap_dropped: u64,
    /// When on, every team datagram sent is kept here: (time, from, to, bytes), as a
    /// listener on the network would capture them.
    pub tap: Option<Vec<Tapped>>,
    /// Simulated seconds per daemon wall second (the SITL's --speedup): the team's timers
    /// (silence, function waits, re-sends) run on the daemon's wall clock.
    pub speedup: f64,
    /// How each vehicle was made (start, wind), to make it again.
    made: Vec<(Start, Wind)>,
    /// Each vehicle's unix time at its boot (us).
    epochs: Vec<u64>,
    /// The key of the signed autopilot links, when signed: the vehicles sign with it and so
    /// does the ground station whose frames the autopilots route to their daemons.
    ap_key: Option<[u8; 32]>,
    gcs_signing: Option<cotiming_mav::signing::Signing>,
}

/// Vehicle `i`'s MAVLink endpoint (0-based), as its daemon's `autopilot` names it.
fn ap_addr(i: usize) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], 14_560 + 10 * i as u16))
}

fn addr(i: usize) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], 14_601 + i as u16))
}

/// The daemon configuration of UAV `i` (0-based) in a team of `n`.
pub fn daemon_config(i: usize, n: usize, params: &[(&str, f64)]) -> DaemonConfig {
    let peers: Vec<String> = (0..n)
        .filter(|&j| j != i)
        .map(|j| format!("\"{}\"", addr(j)))
        .collect();
    let mut text = format!(
        "system_id = {}\nautopilot = \"127.0.0.1:{}\"\norigin = [{}, {}, {}]\n[team]\nmembers = \"1-{n}\"\ninsecure = true\nbind = \"{}\"\npeers = [{}]\n[params]\n",
        i + 1,
        14_560 + 10 * i,
        ORIGIN[0],
        ORIGIN[1],
        ORIGIN[2],
        addr(i),
        peers.join(", ")
    );
    for (k, v) in params {
        text.push_str(&format!("{k} = {v:?}\n"));
    }
    match DaemonConfig::parse(
        &text,
        "sim.toml",
        Some(std::path::Path::new("/nonexistent")),
    ) {
        Ok(c) => c,
        Err(e) => panic!("{e}"),
    }
}

/// Vehicle `i` (0-based): an Aerosonde at `start` in `wind`, booted at unix `epoch_us`.
fn vehicle(i: usize, origin: Geodetic, start: Start, wind: Wind, epoch_us: u64) -> Vehicle {
    match Vehicle::new(
        i as u8 + 1,
        Airframe::aerosonde(),
        origin,
        start,
        wind,
        &Design::default(),
        epoch_us,
        1.0,
    ) {
        Ok(v) => v,
        Err(e) => panic!("{e}"),
    }
}

fn item(
    seq: u16,
    command: MavCmd,
    frame: MavFrame,
    p1: f32,
    lat_lon: (f64, f64),
    z: f32,
) -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        seq,
        command,
        frame,
        param1: p1,
        x: (lat_lon.0 * 1e7).round() as i32,
        y: (lat_lon.1 * 1e7).round() as i32,
        z,
        autocontinue: 1,
        ..Default::default()
    }
}

impl Sim {
    /// The vehicles at the scenario's starts (100 m, 25 m/s, in GUIDED holding their course) with
    /// their daemons; `params[i]` are UAV i's COOP_* values on top of `common`.
    pub fn new(
        sc: &Scenario,
        common: &[(&str, f64)],
        params: &[Vec<(&str, f64)>],
        net: Net,
    ) -> Sim {
        Sim::new_in_wind(sc, common, params, net, |_| Wind::calm())
    }

    /// [`Sim::new`] with each vehicle's wind (`wind(i)` for vehicle `i`).
    pub fn new_in_wind(
        sc: &Scenario,
        common: &[(&str, f64)],
        params: &[Vec<(&str, f64)>],
        net: Net,
        wind: impl Fn(usize) -> Wind,
    ) -> Sim {
        let n = sc.uavs.len();
        let origin = match Geodetic::new(ORIGIN[0], ORIGIN[1], ORIGIN[2]) {
            Ok(g) => g,
            Err(e) => panic!("{e}"),
        };
        let frame = LocalFrame::new(origin);
        let mut vehicles = Vec::new();
        let mut nodes = Vec::new();
        let mut cfgs = Vec::new();
        let mut made = Vec::new();
        for (i, u) in sc.uavs.iter().enumerate() {
            let start = Start {
                north: u.vehicle.start.x,
                east: u.vehicle.start.y,
                altitude: 100.0,
                heading: u.vehicle.heading,
                airspeed: 25.0,
            };
            let w = wind(i);
            vehicles.push(vehicle(i, origin, start, w.clone(), EPOCH_US));
            made.push((start, w));
            let mut p: Vec<(&str, f64)> = common.to_vec();
            p.extend(params.get(i).cloned().unwrap_or_default());
            let cfg = daemon_config(i, n, &p);
            let mut node = Node::new(&cfg, cfg.params, None, 1000 + i as u32);
            node.set_unix_epoch(EPOCH_US as f64 * 1e-6);
            nodes.push(Some(node));
            cfgs.push(cfg);
        }
        Sim {
            vehicles,
            nodes,
            cfgs,
            seen: (0..n)
                .map(|_| Seen {
                    closest: (f64::INFINITY, 0.0),
                    ..Seen::default()
                })
                .collect(),
            net,
            t: 0.0,
            jobs: Vec::new(),
            target: sc.uavs[0].vehicle.target,
            frame,
            steps: 0,
            state_files: vec![String::new(); n],
            params_files: vec![String::new(); n],
            ap_loss: 0.0,
            ap_cut: vec![false; made.len()],
            ap_rng: Rng(0x5DEE_CE66_D1CE_4E5B),
            ap_dropped: 0,
            tap: None,
            speedup: 1.0,
            epochs: vec![EPOCH_US; made.len()],
            made,
            ap_key: None,
            gcs_signing: None,
        }
    }

    /// A datagram on UAV `to`'s team socket now, from `from` (an attacker, a replay).
    pub fn deliver_team(&mut self, to: usize, from: SocketAddr, bytes: &[u8]) {
        let t = self.t;
        if let Some(node) = &mut self.nodes[to] {
            let fx = node.on_team(WallTime(t / self.speedup), from, bytes);
            self.effects(to, fx);
        }
    }

    fn effects(&mut self, i: usize, fx: Vec<Effect>) {
        let mut work = vec![(i, fx)];
        while let Some((i, fx)) = work.pop() {
            for e in fx {
                match e {
                    Effect::Autopilot(bytes) => {
                        for f in frame::frames(&bytes).into_iter().flatten() {
                            if f.raw_command().is_some_and(|c| {
                                f.msgid == COMMAND_INT_DATA::ID
                                    && c.0 == MavCmd::MAV_CMD_GUIDED_CHANGE_HEADING as u16
                            }) {
                                self.seen[i].setpoints.push(self.t);
                            }
                            if self.ap_lost(i) || !self.vehicles[i].admit(&f) {
                                continue;
                            }
                            let mut replies = self.route_to_vehicle(i, &f);
                            replies.retain(|_| !self.ap_lost(i));
                            if !replies.is_empty() {
                                let t = self.t;
                                if let Some(n) = &mut self.nodes[i] {
                                    let mut all = Vec::new();
                                    for r in replies {
                                        all.extend(n.on_autopilot(
                                            WallTime(t / self.speedup),
                                            Some(ap_addr(i)),
                                            &r,
                                        ));
                                    }
                                    work.push((i, all));
                                }
                            }
                        }
                    }
                    Effect::Team(addrs, bytes) => {
                        if let Some(Ok(f)) = frame::frames(&bytes).into_iter().next() {
                            self.seen[i].team_sent.push((self.t, f.msgid, addrs.len()));
                        }
                        self.seen[i].team_frames += addrs.len() as u64;
                        self.seen[i].team_bytes += (addrs.len() * bytes.len()) as u64;
                        for a in addrs {
                            match (0..self.nodes.len()).find(|&j| addr(j) == a) {
                                Some(j) => self.send_team(i, j, &bytes),
                                // Not a teammate's socket (an attacker's): gone.
                                None => self.seen[i].to_strangers += 1,
                            }
                        }
                    }
                    Effect::Plan(job) => {
                        let r = job.run();
                        self.jobs.push((self.t + 0.02, i, job.id, r));
                    }
                    Effect::Write(kind, text) => match kind {
                        cotiming::daemon::node::FileKind::State => self.state_files[i] = text,
                        cotiming::daemon::node::FileKind::Params => self.params_files[i] = text,
                        cotiming::daemon::node::FileKind::GeoJson => {}
                    },
                }
            }
        }
    }

    fn send_team(&mut self, from: usize, to: usize, bytes: &[u8]) {
        if let Some(tap) = &mut self.tap {
            tap.push((self.t, from, to, bytes.to_vec()));
        }
        let net = &mut self.net;
        if net.cut.contains(&(to, from)) {
            return;
        }
        let copies = if net.rng.uniform() < net.dup { 2 } else { 1 };
        for _ in 0..copies {
            if net.rng.uniform() < net.loss {
                continue;
            }
            let at = self.t + net.max_delay * net.rng.uniform();
            net.seq += 1;
            net.queue
                .push((at, net.seq, to, addr(from), bytes.to_vec()));
        }
    }

    /// A frame from daemon `i` to its autopilot: handled as the SITL's router would; the
    /// vehicle's replies for the daemon come back (encoded), others are what the GCS sees.
    fn route_to_vehicle(&mut self, i: usize, f: &Frame) -> Vec<Vec<u8>> {
        let v = &mut self.vehicles[i];
        let parsed = f.parse().ok();
        let target = match &parsed {
            Some(m) => m
                .target_system_id()
                .map(|s| (s, m.target_component_id().unwrap_or(0))),
            None => f.raw_target(),
        };
        let local =
            matches!(target, Some((s, c)) if (s == v.sysid || s == 0) && (c == 1 || c == 0));
        if target.is_none() {
            // Broadcasts from the daemon (STATUSTEXT, COOP_STATUS, ...): the GCS sees them.
            match &parsed {
                Some(MavMessage::STATUSTEXT(s)) => {
                    let text = s
                        .text
                        .to_str()
                        .unwrap_or("")
                        .trim_end_matches('\0')
                        .to_string();
                    let seen = &mut self.seen[i];
                    if s.id != 0 && s.chunk_seq > 0 {
                        if let Some(last) = seen.texts.last_mut() {
                            last.1.push_str(&text);
                        }
                    } else {
                        seen.texts.push((self.t, text));
                    }
                }
                Some(MavMessage::COOP_STATUS(s)) => self.seen[i].status = Some(s.clone()),
                _ => {}
            }
        }
        if let (Some(MavMessage::COMMAND_ACK(a)), Some((255, _))) = (&parsed, target) {
            self.seen[i].acks.push((self.t, a.command, a.result));
        }
        if !local {
            return Vec::new();
        }
        let me = Peer {
            sysid: f.sysid,
            compid: f.compid,
        };
        let out = v.handle_parsed(me, f, parsed.as_ref(), self.t);
        let sysid = v.sysid;
        out.into_iter()
            .filter(|(d, _)| matches!(d, Dest::All) || matches!(d, Dest::To(p) if *p == me))
            .map(|(_, r)| {
                v.seal(match r {
                    Reply::Msg(m) => frame::encode(sysid, 1, 0, &m),
                    Reply::UnknownCommand { command, to } => frame::encode_unknown_command_ack(
                        sysid,
                        1,
                        0,
                        command,
                        3,
                        (to.sysid, to.compid),
                    ),
                })
            })
            .collect()
    }

    /// One simulation step of 10 ms.
    pub fn step(&mut self) {
        self.steps += 1;
        self.t = self.steps as f64 * DT;
        let t = self.t;
        for i in 0..self.vehicles.len() {
            self.vehicles[i].step();
            let mut msgs = self.vehicles[i].streams();
            msgs.retain(|_| !self.ap_lost(i));
            let sysid = self.vehicles[i].sysid;
            let v = &mut self.vehicles[i];
            let sent: Vec<Vec<u8>> = msgs
                .iter()
                .map(|m| v.seal(frame::encode(sysid, 1, 0, m)))
                .collect();
            self.track_truth(i);
            if let Some(n) = &mut self.nodes[i] {
                let mut fx = Vec::new();
                for bytes in sent {
                    fx.extend(n.on_autopilot(WallTime(t / self.speedup), Some(ap_addr(i)), &bytes));
                }
                self.effects(i, fx);
            }
        }
        // The team link.
        self.net
            .queue
            .sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let n = self.net.queue.partition_point(|q| q.0 <= t);
        let due: Vec<_> = self.net.queue.drain(..n).collect();
        for (_, _, to, from, bytes) in due {
            if let Some(node) = &mut self.nodes[to] {
                let fx = node.on_team(WallTime(t / self.speedup), from, &bytes);
                self.effects(to, fx);
            }
        }
        // Planning results.
        let mut k = 0;
        while k < self.jobs.len() {
            if self.jobs[k].0 <= t {
                let (_, i, id, r) = self.jobs.remove(k);
                if let Some(node) = &mut self.nodes[i] {
                    let fx = node.on_planned(WallTime(t / self.speedup), id, r);
                    self.effects(i, fx);
                }
            } else {
                k += 1;
            }
        }
        if self.steps % 5 == 0 {
            for i in 0..self.vehicles.len() {
                let out = self.vehicles[i].tick(t);
                let sysid = self.vehicles[i].sysid;
                let v = &mut self.vehicles[i];
                let mut replies: Vec<Vec<u8>> = out
                    .into_iter()
                    .filter_map(|(d, r)| match (d, r) {
                        (Dest::To(p), Reply::Msg(m)) if p.compid == 191 => {
                            Some(v.seal(frame::encode(sysid, 1, 0, &m)))
                        }
                        _ => None,
                    })
                    .collect();
                replies.retain(|_| !self.ap_lost(i));
                if let Some(node) = &mut self.nodes[i] {
                    let mut fx = node.tick(WallTime(t / self.speedup));
                    for r in replies {
                        fx.extend(node.on_autopilot(
                            WallTime(t / self.speedup),
                            Some(ap_addr(i)),
                            &r,
                        ));
                    }
                    self.effects(i, fx);
                }
            }
        }
    }

    fn track_truth(&mut self, i: usize) {
        let s = &self.vehicles[i].aircraft.state;
        let pos = V2::new(s.pos.x, s.pos.y);
        let v = s.vel_ned();
        let vel = V2::new(v.x, v.y);
        let now = self.epochs[i] as f64 * 1e-6 + self.vehicles[i].t();
        let seen = &mut self.seen[i];
        if let Some((pt, pp, pv)) = seen.prev {
            let e = pp - self.target;
            let vv = pv.dot(&pv);
            let dt = if vv > 0.0 {
                (-e.dot(&pv) / vv).clamp(0.0, now - pt)
            } else {
                0.0
            };
            let d = (e + pv * dt).norm();
            if d < seen.closest.0 {
                seen.closest = (d, pt + dt);
            }
        }
        seen.prev = Some((now, pos, vel));
    }

    pub fn run_for(&mut self, seconds: f64) {
        let end = self.t + seconds;
        while self.t < end - 1e-9 {
            self.step();
        }
    }

    /// Runs until `cond` holds or `seconds` pass; whether it held.
    pub fn run_until(&mut self, seconds: f64, mut cond: impl FnMut(&Sim) -> bool) -> bool {
        let end = self.t + seconds;
        while self.t < end {
            self.step();
            if self.steps % 10 == 0 && cond(self) {
                return true;
            }
        }
        cond(self)
    }

    pub fn node(&self, i: usize) -> &Node {
        match &self.nodes[i] {
            Some(n) => n,
            None => panic!("UAV {} is down", i + 1),
        }
    }

    /// Every live UAV has arrived (or missed).
    pub fn all_arrived(&self) -> bool {
        self.nodes.iter().flatten().all(|n| {
            matches!(
                n.flight().pilot().progress(),
                Progress::Arrived(_) | Progress::Missed { .. }
            )
        })
    }

    /// The daemons' texts, for failure messages.
    /// What UAV `i` said (STATUSTEXT) since `since` that contains `has`.
    pub fn said_since(&self, i: usize, since: f64, has: &str) -> Vec<String> {
        self.seen[i]
            .texts
            .iter()
            .filter(|(t, x)| *t >= since && x.contains(has))
            .map(|(_, x)| x.clone())
            .collect()
    }

    pub fn texts(&self) -> String {
        self.seen
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let t: Vec<String> = s
                    .texts
                    .iter()
                    .rev()
                    .take(12)
                    .rev()
                    .map(|(t, x)| format!("  {t:.1}: {x}"))
                    .collect();
                format!("UAV {}:\n{}", i + 1, t.join("\n"))
            })
            .collect::<Vec<_>>()
            .join("\n")
    }
}

fn frame_of(sysid: u8, compid: u8, m: &MavMessage) -> Frame {
    match frame::frames(&frame::encode(sysid, compid, 0, m))
        .into_iter()
        .next()
    {
        Some(Ok(f)) => f,
        _ => panic!("cannot frame {m:?}"),
    }
}

/// The parameters a scenario gives each UAV (its window).
pub fn timing_params(sc: &Scenario) -> Vec<Vec<(&'static str, f64)>> {
    (0..sc.uavs.len())
        .map(|i| {
            vec![
                ("COOP_DELTA", sc.timing.delta[i]),
                ("COOP_TAU", sc.timing.tau[i]),
            ]
        })
        .collect()
}

/// What the default parameters need for the paper's costs (the team is the configuration's
/// `[team] members`).
pub fn common_params(sc: &Scenario) -> Vec<(&'static str, f64)> {
    vec![
        ("COOP_KAPPA", sc.planner.weights.kappa),
        ("COOP_K", sc.planner.k_paths as f64),
    ]
}
