//! The whole daemon as one pure state machine: datagrams from the autopilot link and the team
//! link, finished planning jobs and the passing of (wall) time go in; datagrams to send,
//! planning jobs to run and files to write come out ([`Effect`]). The tokio shell
//! (`daemon::run`) and the deterministic team simulation in the tests drive the same `Node`.
//!
//! Inside, each frame goes to the machines [`route`](crate::daemon::route) names: the link
//! watch ([`heartbeat`](crate::daemon::autopilot::heartbeat)), the mission and fence
//! ([`stores`](crate::daemon::autopilot::stores)), the parameter server, the telemetry and the
//! flight with its team. What a machine asks of another (the flight asking for the stores to be
//! read again, new stores for the flight, a parameter changed) goes through one queue, drained
//! in one loop ([`Node::drain`]) in the order the asks were made, depth first, so one input's
//! effects come out in the order its causes happened.

use cotiming_core::time::WallTime;
use std::collections::VecDeque;
use std::net::SocketAddr;

use crate::daemon::COMPONENT;
use crate::daemon::autopilot::endpoint::Gate;
use crate::daemon::autopilot::heartbeat::{self, BootWatch, LinkEvent, LinkWatch};
use crate::daemon::autopilot::param_server::{ParamOut, ParamServer};
use crate::daemon::autopilot::stores::{StoreOut, StoreSync};
use crate::daemon::autopilot::streams::Streams;
use crate::daemon::autopilot::telemetry::{ClockGuard, TelemetryState, Verdict};
use crate::daemon::config::DaemonConfig;
use crate::daemon::flight::resume::Resume;
use crate::daemon::flight::{Flight, FlightConfig, Out, PlanJob};
use crate::daemon::params::CoopParams;
use crate::daemon::planning::{Candidates, PlanningError};
use crate::daemon::route::{self, Machine};
use crate::daemon::texts::{self, Notices, Repeats};
use cotiming_core::team::Dest;
use cotiming_mav::dialect::cotiming::*;
use cotiming_mav::frame::{self, Frame};
use cotiming_mav::geodesy::LocalFrame;
use cotiming_mav::signing::{Check, Signing};

/// Which of the daemon's files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    Params,
    State,
    GeoJson,
}

/// What the shell must do.
#[derive(Debug, Clone)]
pub enum Effect {
    /// A datagram for the autopilot.
    Autopilot(Vec<u8>),
    /// A datagram for teammates at these addresses.
    Team(Vec<SocketAddr>, Vec<u8>),
    /// Run this planning job and hand its result to [`Node::on_planned`].
    Plan(Box<PlanJob>),
    /// Replace a file's contents (atomically).
    Write(FileKind, String),
}

/// Nothing taken from the autopilot this long after the start (or since last said): said.
pub const SILENT_AUTOPILOT_S: f64 = 10.0;

/// A machine's output, waiting in the node's queue to be carried out.
#[derive(Debug)]
enum Work {
    Flight(Out),
    Stores(StoreOut),
    Params(ParamOut),
}

impl From<Out> for Work {
    fn from(o: Out) -> Work {
        Work::Flight(o)
    }
}

impl From<StoreOut> for Work {
    fn from(o: StoreOut) -> Work {
        Work::Stores(o)
    }
}

impl From<ParamOut> for Work {
    fn from(o: ParamOut) -> Work {
        Work::Params(o)
    }
}

fn work<W: Into<Work>>(outs: Vec<W>) -> Vec<Work> {
    outs.into_iter().map(Into::into).collect()
}

pub struct Node {
    system_id: u8,
    /// Which datagrams on the autopilot link are the autopilot's.
    gate: Gate,
    foreign: u64,
    watch: LinkWatch,
    sync: StoreSync,
    streams: Streams,
    params: ParamServer,
    telemetry: TelemetryState,
    clock: ClockGuard,
    flight: Flight,
    peers: Vec<SocketAddr>,
    team_link: bool,
    /// The team link is unsigned (`insecure = true`): said at start and every minute.
    insecure: bool,
    insecure_said: WallTime,
    ap_seq: u8,
    team_seq: u8,
    /// The latest wall time handed in.
    now: WallTime,
    text_id: u16,
    repeats: Repeats,
    /// Said before the autopilot link was up: STATUSTEXT once it is, and again later.
    notices: Notices,
    /// When the autopilot link was declared lost, while it is.
    lost_at: Option<WallTime>,
    bad_frames: u64,
    has_geojson: bool,
    /// MAVLink 2 signing of the team link, when a key is configured.
    team_signing: Option<Signing>,
    /// MAVLink 2 signing of the autopilot link, when a key is configured: every frame to the
    /// autopilot signed, every frame from its link (its own, a ground station's it routes)
    /// checked before anything else looks at it.
    ap_signing: Option<Signing>,
    boot: BootWatch,
    /// The autopilot link's endpoint, for what is said about it.
    ap_endpoint: String,
    /// Whether a frame of the autopilot's was ever taken, and when its silence was last said.
    heard_autopilot: bool,
    silence_said: WallTime,
}

/// How often an unsigned team link is said (wall s).
pub const INSECURE_SAY_S: f64 = 60.0;

impl Node {
    /// The daemon of `cfg` with its parameters (defaults and file applied) and the state file's
    /// mission, if one was in flight.
    /// `incarnation` is this run's random number (it tells two daemons with one system id
    /// apart on the team link).
    pub fn new(
        cfg: &DaemonConfig,
        params: CoopParams,
        resume: Option<Resume>,
        incarnation: u32,
    ) -> Node {
        let frame = LocalFrame::new(cfg.origin);
        let flight = Flight::new(
            FlightConfig {
                system_id: cfg.system_id,
                roster: cfg.roster(),
                incarnation,
                airframe: cfg.airframe.clone(),
                frame,
                geojson: cfg.geojson.is_some(),
            },
            params,
            resume,
        );
        Node {
            system_id: cfg.system_id,
            gate: Gate::of(&cfg.autopilot),
            foreign: 0,
            watch: LinkWatch::default(),
            sync: StoreSync::new(cfg.system_id, COMPONENT),
            streams: Streams::new(cfg.system_id),
            params: ParamServer::new(cfg.system_id, params),
            telemetry: TelemetryState::new(frame),
            clock: ClockGuard::default(),
            flight,
            peers: cfg.team.as_ref().map_or(Vec::new(), |t| t.peers.clone()),
            team_link: cfg.team.is_some(),
            insecure: cfg.team.as_ref().is_some_and(|t| t.signing.is_none()),
            insecure_said: WallTime::NEG_INFINITY,
            ap_seq: 0,
            team_seq: 0,
            now: WallTime(0.0),
            text_id: 0,
            repeats: Repeats::default(),
            notices: Notices::default(),
            lost_at: None,
            bad_frames: 0,
            has_geojson: cfg.geojson.is_some(),
            team_signing: cfg
                .team
                .as_ref()
                .and_then(|t| t.signing.as_ref())
                .map(|s| Signing::new(s.key.clone(), s.link_id, 0.0).named("team link")),
            ap_signing: cfg
                .autopilot_signing
                .as_ref()
                .map(|s| Signing::new(s.key.clone(), s.link_id, 0.0).named("autopilot link")),
            boot: BootWatch::default(),
            ap_endpoint: cfg.autopilot.to_string(),
            heard_autopilot: false,
            silence_said: WallTime(0.0),
        }
    }

    /// A daemon that has never heard its autopilot says so every [`SILENT_AUTOPILOT_S`] (a
    /// wrong address, an autopilot not running, or a signed autopilot dropping what this one
    /// sends, which on UDP it then never answers), instead of waiting without a word. Frames
    /// heard but refused for their signature are said by the signing's report instead.
    fn say_silence(&mut self, now: WallTime, fx: &mut Vec<Effect>) {
        let refused = self
            .ap_signing
            .as_ref()
            .is_some_and(|s| s.rejected.total() > 0);
        if self.heard_autopilot || refused || now - self.silence_said < SILENT_AUTOPILOT_S {
            return;
        }
        self.silence_said = now;
        let text = format!(
            "nothing heard from the autopilot (system {}, component 1) at {} in {:.0} s: is it running, and is that its address?{}",
            self.system_id,
            self.ap_endpoint,
            now,
            if self.ap_signing.is_some() {
                " With signing on, an autopilot without this key drops what this daemon sends, and may never answer"
            } else {
                ""
            }
        );
        self.say(MavSeverity::MAV_SEVERITY_WARNING, &text, fx);
    }

    /// The unix time (s) of `now == 0`, for the signing timestamps (which must be wall time
    /// for other implementations to take them).
    pub fn set_unix_epoch(&mut self, unix_s: f64) {
        for s in [&mut self.team_signing, &mut self.ap_signing]
            .into_iter()
            .flatten()
        {
            s.set_epoch(unix_s);
        }
    }

    /// The autopilot link's signing, when on: its counts of accepted and rejected frames.
    pub fn autopilot_signing(&self) -> Option<&Signing> {
        self.ap_signing.as_ref()
    }

    /// The team link's signing, when on: its counts of accepted and rejected frames.
    pub fn team_signing(&self) -> Option<&Signing> {
        self.team_signing.as_ref()
    }

    /// One message for the team link: framed, and signed when the link is.
    fn team_frame(&mut self, m: &MavMessage) -> Vec<u8> {
        self.team_seq = self.team_seq.wrapping_add(1);
        let bytes = frame::encode(self.system_id, COMPONENT, self.team_seq, m);
        match &mut self.team_signing {
            Some(s) => s.sign(self.now.secs(), &bytes),
            None => bytes,
        }
    }

    pub fn flight(&self) -> &Flight {
        &self.flight
    }

    pub fn system_id(&self) -> u8 {
        self.system_id
    }

    fn send_autopilot(&mut self, m: &MavMessage, fx: &mut Vec<Effect>) {
        self.ap_seq = self.ap_seq.wrapping_add(1);
        let bytes = frame::encode(self.system_id, COMPONENT, self.ap_seq, m);
        self.push_autopilot(bytes, fx);
    }

    /// A frame for the autopilot, signed when the link is.
    fn push_autopilot(&mut self, bytes: Vec<u8>, fx: &mut Vec<Effect>) {
        let bytes = match &mut self.ap_signing {
            Some(s) => s.sign(self.now.secs(), &bytes),
            None => bytes,
        };
        fx.push(Effect::Autopilot(bytes));
    }

    fn say(&mut self, severity: MavSeverity, text: &str, fx: &mut Vec<Effect>) {
        if !self.repeats.admit(self.now, severity, text) {
            return;
        }
        self.say_now(severity, text, fx);
    }

    fn say_now(&mut self, severity: MavSeverity, text: &str, fx: &mut Vec<Effect>) {
        texts::log(severity, text);
        self.send_text(severity, text, fx);
    }

    /// STATUSTEXT to the autopilot link (and on to the ground station), not logged.
    fn send_text(&mut self, severity: MavSeverity, text: &str, fx: &mut Vec<Effect>) {
        self.text_id = self.text_id.wrapping_add(1).max(1);
        for m in texts::statustext(severity, text, self.text_id) {
            self.send_autopilot(&m, fx);
        }
    }

    /// Stopping: what must still be written (a parameter set less than a second ago).
    pub fn shutdown(&mut self) -> Vec<Effect> {
        let mut fx = Vec::new();
        if let Some(text) = self.params.flush() {
            fx.push(Effect::Write(FileKind::Params, text));
        }
        fx
    }

    /// Carries out one machine's outputs (see [`Node::drain`]).
    fn carry<W: Into<Work>>(&mut self, outs: Vec<W>, fx: &mut Vec<Effect>) {
        self.drain(work(outs), fx);
    }

    /// Carries out the machines' outputs, in one loop: what one asks of another machine is
    /// handed to it, and that machine's outputs are carried out next, before the rest of the
    /// queue (depth first: the order the calls would have had).
    fn drain(&mut self, work: Vec<Work>, fx: &mut Vec<Effect>) {
        let mut queue: VecDeque<Work> = work.into();
        while let Some(w) = queue.pop_front() {
            let next = self.carry_out(w, fx);
            for w in next.into_iter().rev() {
                queue.push_front(w);
            }
        }
    }

    /// One output: an effect, or another machine's inputs (whose outputs are returned).
    fn carry_out(&mut self, w: Work, fx: &mut Vec<Effect>) -> Vec<Work> {
        let now = self.now;
        match w {
            Work::Flight(o) => match o {
                Out::Autopilot(m) => self.send_autopilot(&m, fx),
                Out::UnknownCommandAck { command, to } => {
                    self.ap_seq = self.ap_seq.wrapping_add(1);
                    let bytes = frame::encode_unknown_command_ack(
                        self.system_id,
                        COMPONENT,
                        self.ap_seq,
                        command,
                        MavResult::MAV_RESULT_UNSUPPORTED as u8,
                        to,
                    );
                    self.push_autopilot(bytes, fx);
                }
                Out::Team(dest, m) => self.send_team(dest, &m, fx),
                Out::Plan(job) => fx.push(Effect::Plan(job)),
                Out::Say(severity, text) => self.say(severity, &text, fx),
                Out::SaveState(text) => fx.push(Effect::Write(FileKind::State, text)),
                Out::SaveGeoJson(text) => {
                    if self.has_geojson {
                        fx.push(Effect::Write(FileKind::GeoJson, text));
                    }
                }
                Out::RefreshStores => {
                    return work(self.sync.refresh(now));
                }
                Out::InMission(b) => self.sync.set_fast(now, b),
            },
            Work::Stores(o) => match o {
                StoreOut::Send(m) => self.send_autopilot(&m, fx),
                StoreOut::Stores(s) => {
                    return work(self.flight.on_stores(now, s));
                }
                StoreOut::InSync(b) => {
                    return work(self.flight.on_in_sync(now, b));
                }
            },
            Work::Params(o) => match o {
                ParamOut::Send(m) => self.send_autopilot(&m, fx),
                ParamOut::Say(s, t) => self.say(s, &t, fx),
                ParamOut::Save(text) => fx.push(Effect::Write(FileKind::Params, text)),
                ParamOut::Changed(p, i) => {
                    return work(self.flight.on_params(now, p, i));
                }
            },
        }
        Vec::new()
    }

    /// A message for the team: to the configured peers (teammates' sockets, or a broadcast
    /// or multicast address) only, never to an address learned from a frame.
    fn send_team(&mut self, dest: Dest, m: &MavMessage, fx: &mut Vec<Effect>) {
        if !self.team_link {
            return;
        }
        let Dest::All = dest;
        let addrs = self.peers.clone();
        if addrs.is_empty() {
            return;
        }
        let bytes = self.team_frame(m);
        fx.push(Effect::Team(addrs, bytes));
    }

    /// An unsigned team link is said at WARN at start and every [`INSECURE_SAY_S`].
    fn say_insecure(&mut self, now: WallTime, fx: &mut Vec<Effect>) {
        if !self.insecure || now - self.insecure_said < INSECURE_SAY_S {
            return;
        }
        self.insecure_said = now;
        tracing::warn!(
            "team link UNSIGNED (insecure = true): anyone who reaches it can forge team frames"
        );
        // One STATUSTEXT (under 50 characters), so no ground station sees it in pieces.
        self.say(
            MavSeverity::MAV_SEVERITY_WARNING,
            "team link UNSIGNED (insecure = true)",
            fx,
        );
    }

    /// Something the ground station must hear about from before the link was up (a corrupt
    /// state file at start): logged now, said by STATUSTEXT when the autopilot link comes up.
    pub fn notice(&mut self, severity: MavSeverity, text: String) {
        self.notices.push(severity, text);
    }

    /// The notices due now (all of them when the link comes up).
    fn say_notices(&mut self, now: WallTime, link_up: bool, fx: &mut Vec<Effect>) {
        for (severity, text) in self.notices.due(now, link_up) {
            self.send_text(severity, &text, fx);
        }
    }

    /// The autopilot restarted (a SITL started again, a reboot quicker than the link timeout):
    /// it has forgotten the streams asked of it and may hold other lists, and its clock starts
    /// again. Said; the streams are asked again, the stores read again, the clock guard starts
    /// afresh (so the new boot is not a "jump"), and in a mission the team re-agrees.
    fn autopilot_restarted(
        &mut self,
        now: WallTime,
        before_ms: u32,
        after_ms: u32,
        fx: &mut Vec<Effect>,
    ) {
        self.say(
            MavSeverity::MAV_SEVERITY_WARNING,
            &format!(
                "autopilot restarted (boot time back from {:.1} s to {:.1} s): reading its mission and fence again{}",
                before_ms as f64 * 1e-3,
                after_ms as f64 * 1e-3,
                if self.flight.in_mission() {
                    "; re-agreeing from where the aircraft is"
                } else {
                    ""
                }
            ),
            fx,
        );
        self.clock = ClockGuard::default();
        for m in self.streams.on_link_up() {
            self.send_autopilot(&m, fx);
        }
        for up in [false, true] {
            let out = self.sync.on_link(now, up);
            self.carry(out, fx);
        }
        self.flight.on_autopilot_restart();
    }

    fn link_event(&mut self, now: WallTime, e: LinkEvent, fx: &mut Vec<Effect>) {
        if e == LinkEvent::Up {
            self.say_notices(now, true, fx);
        }
        match (e, self.lost_at.take()) {
            (LinkEvent::Up, None) => tracing::info!("autopilot link up"),
            // Said over the link once it is back (the ground station hears it through the
            // autopilot), with how long it was gone: the autopilot flew the last setpoints.
            (LinkEvent::Up, Some(lost)) => self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!(
                    "autopilot link back after {:.1} s without a frame; tracking again",
                    now - lost + heartbeat::LINK_TIMEOUT_S
                ),
                fx,
            ),
            (LinkEvent::Lost, _) => {
                self.lost_at = Some(now);
                self.say(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!(
                        "autopilot link lost (no frame for {} s)",
                        heartbeat::LINK_TIMEOUT_S
                    ),
                    fx,
                );
            }
        }
        if e == LinkEvent::Lost {
            self.gate.unlink();
        } else {
            for m in self.streams.on_link_up() {
                self.send_autopilot(&m, fx);
            }
        }
        let out = self.sync.on_link(now, e == LinkEvent::Up);
        self.carry(out, fx);
    }

    /// Where to answer the autopilot on a UDP link (the udpin peer once linked).
    pub fn autopilot_peer(&self) -> Option<SocketAddr> {
        self.gate.peer()
    }

    /// A datagram (or, on a stream, a frame) from the autopilot link, sent from `from` (None
    /// on a stream). Only the autopilot's endpoint is listened to: a datagram from any other
    /// address is counted and dropped, whatever it claims to be. On a signed link a frame
    /// without a good signature is dropped (and counted) first, so it cannot claim to be the
    /// autopilot's heartbeat either.
    pub fn on_autopilot(
        &mut self,
        now: WallTime,
        from: Option<SocketAddr>,
        datagram: &[u8],
    ) -> Vec<Effect> {
        self.now = now;
        let mut fx = Vec::new();
        let mut frames = frame::frames(datagram);
        if let Some(s) = &mut self.ap_signing {
            // Counted, and reported by `tick`.
            frames.retain(|f| match f {
                Ok(f) => s.check(now.secs(), &f.bytes) == Check::Good,
                Err(_) => true,
            });
        }
        let heartbeat = frames
            .iter()
            .flatten()
            .any(|f| route::is_autopilot_heartbeat(self.system_id, f));
        let was = self.gate.peer();
        if !self.gate.admit(from, heartbeat) {
            self.foreign += 1;
            if self.foreign.is_power_of_two() {
                tracing::warn!(
                    "ignored {} datagram(s) on the autopilot link not from the autopilot's endpoint (latest from {})",
                    self.foreign,
                    from.map_or("?".into(), |a| a.to_string())
                );
            }
            return fx;
        }
        if was.is_none() {
            if let (Some(a), Gate::Learn(_)) = (self.gate.peer(), &self.gate) {
                tracing::info!("autopilot link: answering the autopilot at {a}");
            }
        }
        for f in frames {
            match f {
                Ok(frame) => self.on_frame(now, &frame, &mut fx),
                Err(e) => self.bad_frame(&e),
            }
        }
        fx
    }

    fn bad_frame(&mut self, e: &frame::FrameError) {
        self.bad_frames += 1;
        if self.bad_frames.is_power_of_two() {
            tracing::warn!("dropped a bad frame ({e}); {} so far", self.bad_frames);
        }
    }

    /// One frame of the autopilot link, to each machine [`route::autopilot_link`] names.
    fn on_frame(&mut self, now: WallTime, frame: &Frame, fx: &mut Vec<Effect>) {
        let msg = frame.parse().ok();
        let route = route::autopilot_link(self.system_id, frame, msg.as_ref());
        if route::from_autopilot(self.system_id, frame) {
            self.heard_autopilot = true;
        }
        for machine in route.machines() {
            match machine {
                Machine::LinkWatch => {
                    let event = match &msg {
                        Some(MavMessage::HEARTBEAT(_)) => self.watch.heard(now),
                        _ => {
                            self.watch.alive(now);
                            None
                        }
                    };
                    if let Some(e) = event {
                        self.link_event(now, e, fx);
                    }
                }
                Machine::BootWatch => {
                    if let Some(MavMessage::SYSTEM_TIME(st)) = &msg
                        && let Some((before, after)) = self.boot.on_boot_ms(now, st.time_boot_ms)
                    {
                        self.autopilot_restarted(now, before, after, fx);
                    }
                }
                Machine::Telemetry => {
                    if let Some(m) = &msg {
                        self.on_telemetry(now, m, fx);
                    }
                }
                Machine::Stores => {
                    let out = self.sync.on_frame(now, frame, msg.as_ref());
                    self.carry(out, fx);
                }
                Machine::Streams => {
                    if let Some(MavMessage::COMMAND_ACK(a)) = &msg
                        && let Some(text) = self.streams.on_ack(a)
                    {
                        tracing::info!("{text}");
                    }
                }
                Machine::FlightAck => {
                    if let Some(MavMessage::COMMAND_ACK(a)) = &msg {
                        let out = self.flight.on_ack(now, a);
                        self.carry(out, fx);
                    }
                }
                Machine::Params => {
                    if let Some(m) = &msg {
                        let out = self.params.on_message(now, m);
                        self.carry(out, fx);
                    }
                }
                Machine::Command => {
                    let out = self.flight.on_command(now, frame, msg.as_ref());
                    self.carry(out, fx);
                }
            }
        }
    }

    /// A telemetry message: a position report, once the clock guard takes its time, goes to
    /// the flight (and paces the stream requests).
    fn on_telemetry(&mut self, now: WallTime, m: &MavMessage, fx: &mut Vec<Effect>) {
        let Some(tel) = self.telemetry.on_message(m) else {
            return;
        };
        match self.clock.check(now, tel.m.t) {
            Verdict::Ok => {
                for r in self.streams.on_position(tel.m.t) {
                    self.send_autopilot(&r, fx);
                }
                let out = self.flight.on_telemetry(now, tel);
                self.carry(out, fx);
            }
            Verdict::Ignored { jump, first } => {
                if first {
                    let text = format!(
                        "vehicle clock jumped by {jump:+.1} s: position reports ignored until it is consistent"
                    );
                    self.say(MavSeverity::MAV_SEVERITY_WARNING, &text, fx);
                }
            }
            Verdict::Reset { jump } => {
                let out = self.flight.on_clock_reset(now, tel, jump);
                self.carry(out, fx);
            }
        }
    }

    /// A datagram from the team link, sent from `from` (which is never answered: replies go
    /// to the configured peers; signing checks the frame's own bytes).
    pub fn on_team(&mut self, now: WallTime, _from: SocketAddr, datagram: &[u8]) -> Vec<Effect> {
        self.now = now;
        let mut fx = Vec::new();
        for f in frame::frames(datagram) {
            match f {
                Ok(frame) => {
                    if let Some(s) = &mut self.team_signing
                        && s.check(now.secs(), &frame.bytes) != Check::Good
                    {
                        continue; // counted, and reported by `tick`
                    }
                    let Ok(msg) = frame.parse() else { continue };
                    let out = self.flight.on_team(now, frame.sysid, &msg);
                    self.carry(out, &mut fx);
                }
                Err(e) => self.bad_frame(&e),
            }
        }
        fx
    }

    /// A planning job finished.
    pub fn on_planned(
        &mut self,
        now: WallTime,
        id: u64,
        result: Result<Candidates, PlanningError>,
    ) -> Vec<Effect> {
        self.now = now;
        let mut fx = Vec::new();
        let out = self.flight.on_planned(now, id, result);
        self.carry(out, &mut fx);
        fx
    }

    /// Time passing (wall s); call at 20 Hz or faster.
    pub fn tick(&mut self, now: WallTime) -> Vec<Effect> {
        self.now = now;
        let mut fx = Vec::new();
        self.say_insecure(now, &mut fx);
        let (beat, ev) = self.watch.tick(now);
        if beat {
            self.send_autopilot(&heartbeat::heartbeat(), &mut fx);
            if self.team_link {
                let bytes = self.team_frame(&heartbeat::heartbeat());
                fx.push(Effect::Team(self.peers.clone(), bytes));
            }
        }
        if let Some(e) = ev {
            self.link_event(now, e, &mut fx);
        }
        let out = self.sync.tick(now);
        self.carry(out, &mut fx);
        let out = self.params.tick(now);
        self.carry(out, &mut fx);
        for (severity, text) in self.repeats.tick(now) {
            self.say_now(severity, &text, &mut fx);
        }
        self.say_notices(now, false, &mut fx);
        self.say_silence(now, &mut fx);
        if let Some(text) = self
            .team_signing
            .as_mut()
            .and_then(|s| s.report(now.secs()))
        {
            self.say(MavSeverity::MAV_SEVERITY_WARNING, &text, &mut fx);
        }
        if let Some(s) = &mut self.ap_signing
            && let Some(mut text) = s.report(now.secs())
        {
            if s.accepted == 0 {
                text.push_str(
                    ": nothing from the autopilot is signed with this key (set it there with SETUP_SIGNING)",
                );
            }
            self.say(MavSeverity::MAV_SEVERITY_WARNING, &text, &mut fx);
        }
        let out = self.flight.tick(now);
        self.carry(out, &mut fx);
        fx
    }
}
