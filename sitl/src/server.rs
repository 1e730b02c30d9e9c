//! The simulator's IO shell: one UDP endpoint per vehicle, serving any number of peers at once
//! and routing between them as an autopilot does, all vehicles on one simulated clock.
//!
//! Routing, per frame heard at a vehicle's endpoint (its sender is remembered where heard):
//! addressed to this autopilot (component 1, or 0 for any) it is handled; to another component
//! of this system (the companion's 191, say) it goes to the peer where that component was
//! heard; to another system, to where that system was heard; broadcasts and messages without
//! a target go to every other peer (and broadcasts are handled too). Replies go back to the
//! asker; streams to every peer.
//!
//! The loop never spins: at a finite speedup it sleeps until the next simulation step is due
//! (at most a millisecond, so datagrams are answered promptly); at `max` it runs batches of
//! steps between socket polls.

use std::io::ErrorKind;
use std::net::{IpAddr, SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use cotiming_mav::dialect::cotiming::MavMessage;
use cotiming_mav::frame::{self, Frame};
use mavlink_core::Message;

use crate::mission::Peer;
use crate::sim::DT;
use crate::vehicle::{COMPID, Dest, Out, Reply, Vehicle};

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speedup {
    /// Simulated time runs this many times the wall clock.
    Factor(f64),
    /// As fast as the CPU allows.
    Max,
}

impl std::str::FromStr for Speedup {
    type Err = String;
    fn from_str(s: &str) -> Result<Speedup, String> {
        if s.eq_ignore_ascii_case("max") {
            return Ok(Speedup::Max);
        }
        match s.parse::<f64>() {
            Ok(x) if x.is_finite() && x > 0.0 && x <= 1e6 => Ok(Speedup::Factor(x)),
            _ => Err(format!(
                "speedup must be a positive number or \"max\", not {s:?}"
            )),
        }
    }
}

#[derive(Debug, Clone)]
struct PeerEntry {
    addr: SocketAddr,
    last: Instant,
    ids: Vec<(u8, u8)>,
}

/// One vehicle's endpoint and the peers heard on it.
struct Link {
    socket: UdpSocket,
    peers: Vec<PeerEntry>,
    seq: u8,
}

/// Peers silent this long are forgotten.
const PEER_TIMEOUT: Duration = Duration::from_secs(30);

impl Link {
    fn learn(&mut self, addr: SocketAddr, sysid: u8, compid: u8, now: Instant) {
        let entry = match self.peers.iter_mut().position(|p| p.addr == addr) {
            Some(i) => &mut self.peers[i],
            None => {
                tracing::info!(%addr, sysid, compid, "new peer");
                self.peers.push(PeerEntry {
                    addr,
                    last: now,
                    ids: Vec::new(),
                });
                let n = self.peers.len() - 1;
                &mut self.peers[n]
            }
        };
        entry.last = now;
        if !entry.ids.contains(&(sysid, compid)) {
            entry.ids.push((sysid, compid));
        }
    }

    /// Addresses where `sysid` (and `compid`, if given) was heard.
    fn addrs_of(&self, sysid: u8, compid: Option<u8>) -> Vec<SocketAddr> {
        self.peers
            .iter()
            .filter(|p| {
                p.ids
                    .iter()
                    .any(|&(s, c)| s == sysid && compid.is_none_or(|want| want == c))
            })
            .map(|p| p.addr)
            .collect()
    }

    fn send(&self, bytes: &[u8], to: SocketAddr) {
        if let Err(e) = self.socket.send_to(bytes, to) {
            tracing::debug!(%to, error = %e, "send failed");
        }
    }

    fn send_all(&self, bytes: &[u8], except: Option<SocketAddr>) {
        for p in &self.peers {
            if Some(p.addr) != except {
                self.send(bytes, p.addr);
            }
        }
    }

    fn encode(&mut self, sysid: u8, reply: &Reply) -> Vec<u8> {
        self.seq = self.seq.wrapping_add(1);
        match reply {
            Reply::Msg(m) => frame::encode(sysid, COMPID, self.seq, m),
            Reply::UnknownCommand { command, to } => frame::encode_unknown_command_ack(
                sysid,
                COMPID,
                self.seq,
                *command,
                3, // MAV_RESULT_UNSUPPORTED
                (to.sysid, to.compid),
            ),
        }
    }
}

pub struct Server {
    vehicles: Vec<Vehicle>,
    links: Vec<Link>,
    speedup: Speedup,
    started: Instant,
    behind_warned: Option<Instant>,
}

impl Server {
    /// Binds vehicle i's endpoint at `bind:(base_port + 10 (i - 1))`, or every one at a port
    /// of the system's choosing when `base_port` is 0 (see [`Server::local_addr`]).
    pub fn new(
        vehicles: Vec<Vehicle>,
        bind: IpAddr,
        base_port: u16,
        speedup: Speedup,
    ) -> std::io::Result<Server> {
        let mut links = Vec::with_capacity(vehicles.len());
        for (i, v) in vehicles.iter().enumerate() {
            let port = match base_port {
                0 => 0,
                b => {
                    let port = b as u32 + 10 * i as u32;
                    u16::try_from(port)
                        .map_err(|_| std::io::Error::other(format!("port {port} out of range")))?
                }
            };
            let socket = UdpSocket::bind((bind, port))
                .map_err(|e| std::io::Error::new(e.kind(), format!("udp {bind}:{port}: {e}")))?;
            socket.set_nonblocking(true)?;
            let at = socket.local_addr()?;
            tracing::info!(sysid = v.sysid, "vehicle {} on udp {at}", v.sysid);
            links.push(Link {
                socket,
                peers: Vec::new(),
                seq: 0,
            });
        }
        Ok(Server {
            vehicles,
            links,
            speedup,
            started: Instant::now(),
            behind_warned: None,
        })
    }

    /// How many vehicles it serves.
    pub fn vehicles(&self) -> usize {
        self.vehicles.len()
    }

    /// Vehicle `i`'s system id.
    pub fn sysid(&self, i: usize) -> u8 {
        self.vehicles[i].sysid
    }

    /// The local address of vehicle `i`'s endpoint.
    pub fn local_addr(&self, i: usize) -> Option<SocketAddr> {
        self.links.get(i).and_then(|l| l.socket.local_addr().ok())
    }

    fn wall(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// Runs until the process is stopped.
    pub fn run(&mut self) -> ! {
        let mut buf = vec![0u8; 65_536];
        loop {
            self.poll(&mut buf);
            let wall = self.wall();
            for i in 0..self.vehicles.len() {
                let out = self.vehicles[i].tick(wall);
                self.deliver(i, out, None);
            }
            self.advance();
            self.expire();
        }
    }

    /// Steps the simulation as far as the clock allows, sending streams as they fall due.
    fn advance(&mut self) {
        let Some(t0) = self.vehicles.first().map(|v| v.t()) else {
            std::thread::sleep(Duration::from_millis(10));
            return;
        };
        let (target, max_steps) = match self.speedup {
            Speedup::Max => (f64::INFINITY, 20usize),
            Speedup::Factor(x) => (self.wall() * x, 5_000usize),
        };
        let mut t = t0;
        let mut steps = 0;
        while t + DT <= target + 1e-9 && steps < max_steps {
            for i in 0..self.vehicles.len() {
                self.vehicles[i].step();
                let msgs = self.vehicles[i].streams();
                let sysid = self.vehicles[i].sysid;
                let link = &mut self.links[i];
                for m in msgs {
                    let bytes = self.vehicles[i].seal(link.encode(sysid, &Reply::Msg(m)));
                    link.send_all(&bytes, None);
                }
            }
            t += DT;
            steps += 1;
        }
        if let Speedup::Factor(x) = self.speedup {
            if steps == max_steps {
                let now = Instant::now();
                if self
                    .behind_warned
                    .is_none_or(|w| now - w > Duration::from_secs(10))
                {
                    tracing::warn!("cannot keep up with speedup {x}: simulated time lags");
                    self.behind_warned = Some(now);
                }
            }
            // Sleep until the next step is due, but at most 1 ms so datagrams get answers.
            let due = (t + DT) / x - self.wall();
            if due > 0.0 {
                std::thread::sleep(Duration::from_secs_f64(due.min(0.001)));
            }
        }
    }

    fn poll(&mut self, buf: &mut [u8]) {
        for i in 0..self.links.len() {
            loop {
                let (n, from) = match self.links[i].socket.recv_from(buf) {
                    Ok(x) => x,
                    Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                    Err(e) => {
                        // e.g. an ICMP port-unreachable from a peer that went away.
                        tracing::debug!(error = %e, "receive failed");
                        break;
                    }
                };
                let datagram = buf[..n].to_vec();
                self.datagram(i, &datagram, from);
            }
        }
    }

    fn datagram(&mut self, i: usize, datagram: &[u8], from: SocketAddr) {
        let now = Instant::now();
        for f in frame::frames(datagram) {
            match f {
                // On a signed vehicle, a frame without a good signature is dropped before it
                // is learned from or routed on, as ArduPilot drops it.
                Ok(f) if self.vehicles[i].admit(&f) => {
                    self.links[i].learn(from, f.sysid, f.compid, now);
                    self.route(i, &f, from);
                }
                Ok(f) => {
                    tracing::debug!(%from, msgid = f.msgid, "frame not signed with the key: dropped")
                }
                Err(e) => tracing::debug!(%from, error = %e, "bad frame"),
            }
        }
    }

    fn route(&mut self, i: usize, f: &Frame, from: SocketAddr) {
        let sysid = self.vehicles[i].sysid;
        let parsed = f.parse().ok();
        let target = match &parsed {
            Some(m) => m
                .target_system_id()
                .map(|s| (s, m.target_component_id().unwrap_or(0))),
            None => f.raw_target(),
        };
        let peer = Peer {
            sysid: f.sysid,
            compid: f.compid,
        };
        // Where it goes besides this vehicle: `None` is every other peer.
        let (local, forward): (bool, Option<Vec<SocketAddr>>) = match target {
            // Telemetry, heartbeats, status texts: everyone else hears them.
            None => (false, None),
            Some((0, _)) => (true, None),
            Some((s, c)) if s == sysid => match c {
                0 => (true, None),
                COMPID => (true, Some(vec![])),
                c => (false, Some(self.links[i].addrs_of(s, Some(c)))),
            },
            Some((s, _)) => (false, Some(self.links[i].addrs_of(s, None))),
        };
        match forward {
            None => self.links[i].send_all(&f.bytes, Some(from)),
            Some(addrs) => {
                for a in addrs.into_iter().filter(|&a| a != from) {
                    self.links[i].send(&f.bytes, a);
                }
            }
        }
        if local {
            let wall = self.wall();
            let out = self.vehicles[i].handle_parsed(peer, f, parsed.as_ref(), wall);
            self.deliver(i, out, Some(from));
        }
    }

    /// Sends replies: to a peer where it was heard (or back where the request came from).
    fn deliver(&mut self, i: usize, out: Out, asker: Option<SocketAddr>) {
        let sysid = self.vehicles[i].sysid;
        for (dest, reply) in out {
            let bytes = self.vehicles[i].seal(self.links[i].encode(sysid, &reply));
            match dest {
                Dest::All => self.links[i].send_all(&bytes, None),
                Dest::To(p) => {
                    let mut addrs = self.links[i].addrs_of(p.sysid, Some(p.compid));
                    if addrs.is_empty() {
                        addrs.extend(asker);
                    }
                    for a in addrs {
                        self.links[i].send(&bytes, a);
                    }
                }
            }
        }
    }

    fn expire(&mut self) {
        let now = Instant::now();
        for l in &mut self.links {
            l.peers.retain(|p| {
                let keep = now.duration_since(p.last) < PEER_TIMEOUT;
                if !keep {
                    tracing::info!(addr = %p.addr, "peer silent, forgotten");
                }
                keep
            });
        }
    }
}

/// Headless run of `seconds` of simulated time for all vehicles, streams built and encoded
/// but not sent; returns the real-time factor (simulated seconds per wall second).
pub fn bench(vehicles: &mut [Vehicle], seconds: f64) -> f64 {
    let start = Instant::now();
    let steps = (seconds / DT).round() as u64;
    let mut bytes = 0usize;
    let mut seq = 0u8;
    for _ in 0..steps {
        for v in vehicles.iter_mut() {
            v.step();
            for m in v.streams() {
                seq = seq.wrapping_add(1);
                bytes += frame::encode(v.sysid, COMPID, seq, &m).len();
            }
        }
    }
    std::hint::black_box(bytes);
    seconds / start.elapsed().as_secs_f64()
}

/// The message name, for logs.
pub fn name(m: &MavMessage) -> &'static str {
    m.message_name()
}
