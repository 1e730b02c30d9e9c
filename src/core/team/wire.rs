//! The team messages as they travel: coordination functions quantised to the wire's f32 and
//! split into chunks, their reassembly, the decision message and the digest that proves two
//! members decided on the same functions.
//!
//! Every member, the sender included, decides from [`Function`]s as decoded from the wire, so
//! rounding can never make two members disagree. The rounding of a piece's arrival range is
//! inward (`theta_min` up, `theta_max` down), so every arrival a decoded piece offers is one
//! the smoother can really fly.
//!
//! Pure: no IO.

use sha2::{Digest as _, Sha256};

use crate::cf::{CoordinationFunction, Piece};
use crate::cm::{self, CmError, Decision, Member};
use cotiming_mav::dialect::cotiming::{
    COOP_FUNCTION_DATA, COOP_THREAT_DATA, CoopFunctionFlags, CoopVoteStatus,
};

use super::Members;

/// Pieces per COOP_FUNCTION frame (233 bytes of payload at most).
pub const PIECES_PER_CHUNK: usize = 10;
/// Circles per COOP_THREAT frame.
pub const CIRCLES_PER_CHUNK: usize = 16;
/// Most pieces one function may have (the count is one byte).
pub const MAX_PIECES: usize = 255;
/// No mission is longer than this (s, about 28 h): a function's arrivals and times beyond it
/// are not a planner's.
pub const MAX_HORIZON_S: f64 = 1e5;

/// A piece as on the wire: `theta_min`, `theta_max`, `a`, `b`.
pub type WirePiece = [f32; 4];

/// A coordination function exactly as it travels on the team link.
#[derive(Debug, Clone, PartialEq)]
pub struct Function {
    pub sender: u8,
    /// The sender daemon's run.
    pub incarnation: u32,
    pub mission: u32,
    pub round: u32,
    /// Members the sender counts in the round.
    pub view: Members,
    /// Time zero of the pieces on the vehicle clock (unix us).
    pub t0_us: u64,
    /// Earliest Ts the sender accepts (unix us; 0 for none).
    pub ts_min_us: u64,
    pub delta: f32,
    pub tau: f32,
    pub flags: u8,
    pub pieces: Vec<WirePiece>,
}

/// The smallest f32 not below `x` (x finite).
fn f32_up(x: f64) -> f32 {
    let y = x as f32;
    if (y as f64) < x { next_up(y) } else { y }
}

/// The largest f32 not above `x` (x finite).
fn f32_down(x: f64) -> f32 {
    let y = x as f32;
    if (y as f64) > x { next_down(y) } else { y }
}

fn next_up(y: f32) -> f32 {
    if y.is_nan() || y == f32::INFINITY {
        return y;
    }
    if y == 0.0 {
        return f32::from_bits(1);
    }
    let b = y.to_bits();
    f32::from_bits(if y > 0.0 { b + 1 } else { b - 1 })
}

fn next_down(y: f32) -> f32 {
    -next_up(-y)
}

/// A piece rounded for the wire: its arrival range inward (so the decoded piece offers only
/// arrivals the path can be flown at), its coefficients to nearest. A range narrower than one
/// f32 step becomes the single arrival nearest its start.
pub fn quantise(p: &Piece) -> WirePiece {
    let (mut lo, mut hi) = (f32_up(p.theta_min), f32_down(p.theta_max));
    if lo > hi {
        lo = p.theta_min as f32;
        hi = lo;
    }
    [lo, hi, p.a as f32, p.b as f32]
}

impl Function {
    /// The function of `pieces` (exact) as it will be decoded.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        sender: u8,
        incarnation: u32,
        mission: u32,
        round: u32,
        view: Members,
        t0_us: u64,
        ts_min_us: u64,
        delta: f32,
        tau: f32,
        flags: u8,
        pieces: &[Piece],
    ) -> Function {
        Function {
            sender,
            incarnation,
            mission,
            round,
            view,
            t0_us,
            ts_min_us,
            delta,
            tau,
            flags,
            pieces: pieces.iter().take(MAX_PIECES).map(quantise).collect(),
        }
    }

    /// Time zero as the CM uses it (unix s).
    pub fn t0(&self) -> f64 {
        self.t0_us as f64 * 1e-6
    }

    /// The pieces as the planner's type, widened to f64 exactly.
    pub fn pieces_f64(&self) -> Vec<Piece> {
        self.pieces
            .iter()
            .map(|p| Piece {
                theta_min: p[0] as f64,
                theta_max: p[1] as f64,
                a: p[2] as f64,
                b: p[3] as f64,
            })
            .collect()
    }

    /// The CM's view of this member; an error when the pieces are not a valid function (a
    /// teammate's bug or a damaged message): every member reaches the same verdict.
    pub fn member(&self) -> Result<Member, CmError> {
        let bad = |why| CmError::BadMember {
            id: self.sender as u32,
            why,
        };
        if !(self.delta.is_finite() && self.tau.is_finite() && self.tau >= 0.0) {
            return Err(bad("delta and tau must be finite, tau >= 0"));
        }
        let cf = CoordinationFunction::new(self.pieces_f64())
            .map_err(|_| bad("its coordination function has an invalid piece"))?;
        Ok(Member {
            id: self.sender as u32,
            t0: self.t0(),
            delta: self.delta as f64,
            tau: self.tau as f64,
            cf,
        })
    }

    /// It takes no part in the round (COOP_FUNCTION_ABSTAIN).
    pub fn abstains(&self) -> bool {
        self.flags & CoopFunctionFlags::COOP_FUNCTION_ABSTAIN.bits() != 0
    }

    /// Whether a function just received can be a real one, checked before it enters a round:
    /// a valid function (as [`Function::member`] checks) whose times are within
    /// [`MAX_HORIZON_S`] of each other and, when the vehicle clock is known, of now (unix s).
    /// What no planner produces (NaN, negative or absurd times) is refused at reception, so a
    /// damaged or forged function never displaces the real one, and is said for what it is,
    /// not as "timing cannot be met".
    pub fn plausible(&self, vehicle_now: Option<f64>) -> Result<(), CmError> {
        let bad = |why| CmError::BadMember {
            id: self.sender as u32,
            why,
        };
        self.member()?;
        let h = MAX_HORIZON_S as f32;
        if self.delta.abs() > h || self.tau > h {
            return Err(bad("delta or tau is beyond any mission's length"));
        }
        if self.pieces.iter().any(|p| p[0] > h || p[1] > h) {
            return Err(bad("an arrival is beyond any mission's length"));
        }
        if let Some(now) = vehicle_now
            && (self.t0() - now).abs() > MAX_HORIZON_S
        {
            return Err(bad("its time zero is nowhere near this UAV's clock"));
        }
        if self.ts_min_us != 0 && (self.ts_min_us as f64 * 1e-6 - self.t0()).abs() > MAX_HORIZON_S {
            return Err(bad("its earliest Ts is nowhere near its time zero"));
        }
        Ok(())
    }

    /// The frames that carry it (at least one, also for an empty function).
    pub fn chunks(&self) -> Vec<COOP_FUNCTION_DATA> {
        let n = self.pieces.len();
        let chunks = n.div_ceil(PIECES_PER_CHUNK).max(1);
        (0..chunks)
            .map(|k| {
                let mut m = COOP_FUNCTION_DATA {
                    t0_unix_usec: self.t0_us,
                    ts_min_unix_usec: self.ts_min_us,
                    team_mission: self.mission,
                    round: self.round,
                    incarnation: self.incarnation,
                    sender: self.sender,
                    view: self.view.bytes(),
                    delta: self.delta,
                    tau: self.tau,
                    count: n as u8,
                    chunk: k as u8,
                    chunks: chunks as u8,
                    flags: CoopFunctionFlags::from_bits_truncate(self.flags),
                    ..Default::default()
                };
                for (j, p) in self
                    .pieces
                    .iter()
                    .skip(k * PIECES_PER_CHUNK)
                    .take(PIECES_PER_CHUNK)
                    .enumerate()
                {
                    m.theta_min[j] = p[0];
                    m.theta_max[j] = p[1];
                    m.a[j] = p[2];
                    m.b[j] = p[3];
                }
                m
            })
            .collect()
    }
}

/// Collects the chunks of one sender's function for one round.
#[derive(Debug, Clone, PartialEq)]
pub struct Assembly {
    first: COOP_FUNCTION_DATA,
    have: Vec<Option<COOP_FUNCTION_DATA>>,
}

/// Why a chunk was not taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChunkError {
    #[error("chunk {chunk} of {chunks} for {count} pieces is not consistent")]
    Malformed { chunk: u8, chunks: u8, count: u8 },
    #[error("chunk {0} does not match the other chunks of the function")]
    Mismatch(u8),
}

fn header_matches(a: &COOP_FUNCTION_DATA, b: &COOP_FUNCTION_DATA) -> bool {
    a.t0_unix_usec == b.t0_unix_usec
        && a.ts_min_unix_usec == b.ts_min_unix_usec
        && a.team_mission == b.team_mission
        && a.round == b.round
        && a.sender == b.sender
        && a.incarnation == b.incarnation
        && a.view == b.view
        && a.delta.to_bits() == b.delta.to_bits()
        && a.tau.to_bits() == b.tau.to_bits()
        && a.count == b.count
        && a.chunks == b.chunks
        && a.flags == b.flags
}

fn chunk_ok(m: &COOP_FUNCTION_DATA) -> bool {
    let want = (m.count as usize).div_ceil(PIECES_PER_CHUNK).max(1);
    m.chunks as usize == want && m.chunk < m.chunks
}

/// Files chunk `m` into the assembly at `key` (begun by it if there is none): the whole
/// function once its last chunk is in (the assembly is then gone). A chunk that does not fit
/// drops the assembly, so the next chunk begins it again (another incarnation's, say).
pub fn assemble<K: Ord>(
    assemblies: &mut std::collections::BTreeMap<K, Assembly>,
    key: K,
    m: &COOP_FUNCTION_DATA,
) -> Result<Option<Function>, ChunkError> {
    if let Some(a) = assemblies.get_mut(&key) {
        let done = a.add(m).map(|_| a.function());
        if !matches!(done, Ok(None)) {
            assemblies.remove(&key);
        }
        return done;
    }
    let a = Assembly::new(m)?;
    let f = a.function();
    if f.is_none() {
        assemblies.insert(key, a);
    }
    Ok(f)
}

impl Assembly {
    pub fn new(first: &COOP_FUNCTION_DATA) -> Result<Assembly, ChunkError> {
        if !chunk_ok(first) {
            return Err(ChunkError::Malformed {
                chunk: first.chunk,
                chunks: first.chunks,
                count: first.count,
            });
        }
        let mut a = Assembly {
            first: first.clone(),
            have: vec![None; first.chunks as usize],
        };
        a.have[first.chunk as usize] = Some(first.clone());
        Ok(a)
    }

    /// Adds a chunk (a duplicate is harmless).
    pub fn add(&mut self, m: &COOP_FUNCTION_DATA) -> Result<(), ChunkError> {
        if !header_matches(&self.first, m) || !chunk_ok(m) {
            return Err(ChunkError::Mismatch(m.chunk));
        }
        self.have[m.chunk as usize] = Some(m.clone());
        Ok(())
    }

    /// The whole function, once every chunk is in.
    pub fn function(&self) -> Option<Function> {
        let n = self.first.count as usize;
        let mut pieces = Vec::with_capacity(n);
        for (k, c) in self.have.iter().enumerate() {
            let c = c.as_ref()?;
            let here = (n - k * PIECES_PER_CHUNK).min(PIECES_PER_CHUNK);
            for j in 0..here {
                pieces.push([c.theta_min[j], c.theta_max[j], c.a[j], c.b[j]]);
            }
        }
        let f = &self.first;
        Some(Function {
            sender: f.sender,
            incarnation: f.incarnation,
            mission: f.team_mission,
            round: f.round,
            view: Members::from_bytes(f.view),
            t0_us: f.t0_unix_usec,
            ts_min_us: f.ts_min_unix_usec,
            delta: f.delta,
            tau: f.tau,
            flags: f.flags.bits(),
            pieces,
        })
    }
}

/// First 16 bytes of SHA-256 over the round and its functions (in ascending sender id), each
/// as on the wire, little-endian: mission u32, round u32, members as their 32 bytes; then per
/// function:
/// sender u8, t0 u64, ts_min u64, delta f32, tau f32, flags u8, count u8 and each piece's
/// theta_min, theta_max, a, b as f32.
pub fn digest(mission: u32, round: u32, members: &Members, functions: &[&Function]) -> [u8; 16] {
    let mut h = Sha256::new();
    h.update(mission.to_le_bytes());
    h.update(round.to_le_bytes());
    h.update(members.bytes());
    let mut fs: Vec<&&Function> = functions.iter().collect();
    fs.sort_by_key(|f| f.sender);
    for f in fs {
        h.update([f.sender]);
        h.update(f.t0_us.to_le_bytes());
        h.update(f.ts_min_us.to_le_bytes());
        h.update(f.delta.to_le_bytes());
        h.update(f.tau.to_le_bytes());
        h.update([f.flags, f.pieces.len() as u8]);
        for p in &f.pieces {
            for x in p {
                h.update(x.to_le_bytes());
            }
        }
    }
    let full = h.finalize();
    let mut out = [0u8; 16];
    out.copy_from_slice(&full[..16]);
    out
}

/// The team decision on a complete set of functions: every member computes this from the
/// same wire values and gets the same bits. The earliest Ts any member accepts bounds Ts.
/// Abstentions (COOP_FUNCTION_ABSTAIN) take no part: the decision is on the others.
pub fn decide(functions: &[&Function]) -> Result<Decision, CmError> {
    let functions: Vec<&Function> = functions
        .iter()
        .copied()
        .filter(|f| !f.abstains())
        .collect();
    let members = functions
        .iter()
        .map(|f| f.member())
        .collect::<Result<Vec<_>, _>>()?;
    let ts_min = functions
        .iter()
        .map(|f| f.ts_min_us)
        .max()
        .filter(|&us| us > 0)
        .map(|us| us as f64 * 1e-6);
    cm::solve_bounded(&members, ts_min)
}

/// A member's vote on a round, as COOP_PEER carries it: equal votes mean equal decisions,
/// Ts and cost compared bit for bit as well as the digest of the functions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Vote {
    pub digest: [u8; 16],
    /// Ts (unix us), 0 when infeasible.
    pub ts_us: u64,
    /// F(Ts) as f32 bits.
    pub cost_bits: u32,
    pub feasible: bool,
}

impl Vote {
    pub fn of(digest: [u8; 16], outcome: &Result<Decision, CmError>) -> Vote {
        match outcome {
            Ok(d) => Vote {
                digest,
                ts_us: (d.ts * 1e6).round().max(0.0) as u64,
                cost_bits: (d.cost as f32).to_bits(),
                feasible: true,
            },
            Err(_) => Vote {
                digest,
                ts_us: 0,
                cost_bits: 0,
                feasible: false,
            },
        }
    }

    pub fn status(&self) -> CoopVoteStatus {
        if self.feasible {
            CoopVoteStatus::COOP_VOTE_OK
        } else {
            CoopVoteStatus::COOP_VOTE_INFEASIBLE
        }
    }

    /// From a heartbeat's fields (None: no vote).
    pub fn from_wire(
        status: CoopVoteStatus,
        digest: [u8; 16],
        ts_us: u64,
        cost: f32,
    ) -> Option<Vote> {
        match status {
            CoopVoteStatus::COOP_VOTE_NONE => None,
            s => Some(Vote {
                digest,
                ts_us,
                cost_bits: cost.to_bits(),
                feasible: s == CoopVoteStatus::COOP_VOTE_OK,
            }),
        }
    }
}

/// An exclusion circle as reported: centre (degE7) and radius (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    pub lat_e7: i32,
    pub lon_e7: i32,
    pub radius: f32,
}

/// A threat report's frames.
pub fn threat_chunks(
    sender: u8,
    mission: u32,
    report: u32,
    circles: &[Circle],
) -> Vec<COOP_THREAT_DATA> {
    let circles = &circles[..circles.len().min(255)];
    let chunks = circles.len().div_ceil(CIRCLES_PER_CHUNK).max(1);
    (0..chunks)
        .map(|k| {
            let mut m = COOP_THREAT_DATA {
                team_mission: mission,
                report,
                sender,
                count: circles.len() as u8,
                chunk: k as u8,
                chunks: chunks as u8,
                ..Default::default()
            };
            for (j, c) in circles
                .iter()
                .skip(k * CIRCLES_PER_CHUNK)
                .take(CIRCLES_PER_CHUNK)
                .enumerate()
            {
                m.lat[j] = c.lat_e7;
                m.lon[j] = c.lon_e7;
                m.radius[j] = c.radius;
            }
            m
        })
        .collect()
}

/// The circles of one threat-report chunk (those this chunk carries).
pub fn threat_circles(m: &COOP_THREAT_DATA) -> Vec<Circle> {
    let n = m.count as usize;
    let start = m.chunk as usize * CIRCLES_PER_CHUNK;
    let here = n.saturating_sub(start).min(CIRCLES_PER_CHUNK);
    (0..here)
        .map(|j| Circle {
            lat_e7: m.lat[j],
            lon_e7: m.lon[j],
            radius: m.radius[j],
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use cotiming_mav::dialect::cotiming::MavMessage;
    use cotiming_mav::frame::{encode, frames};
    use proptest::prelude::*;

    fn piece(lo: f64, hi: f64, a: f64, b: f64) -> Piece {
        Piece {
            theta_min: lo,
            theta_max: hi,
            a,
            b,
        }
    }

    fn on_the_wire(f: &Function) -> Function {
        let mut asm: Option<Assembly> = None;
        for c in f.chunks() {
            let bytes = encode(f.sender, 191, 0, &MavMessage::COOP_FUNCTION(c));
            let frame = frames(&bytes).remove(0).unwrap();
            let MavMessage::COOP_FUNCTION(back) = frame.parse().unwrap() else {
                panic!()
            };
            match &mut asm {
                None => asm = Some(Assembly::new(&back).unwrap()),
                Some(a) => a.add(&back).unwrap(),
            }
        }
        asm.unwrap().function().unwrap()
    }

    proptest! {
        /// Decoded pieces never offer an arrival the exact piece does not: the range rounds
        /// inward (or to a single arrival when narrower than an f32 step).
        #[test]
        fn quantised_ranges_stay_inside(lo in 1e-3..5e4f64, w in 0.0..500.0f64, a in 0.0..10.0f64, b in 0.0..1e5f64) {
            let p = piece(lo, lo + w, a, b);
            let q = quantise(&p);
            prop_assert!(q[0] <= q[1]);
            if f32_up(lo) <= f32_down(lo + w) {
                prop_assert!(q[0] as f64 >= lo && q[1] as f64 <= lo + w, "{q:?} vs {p:?}");
            } else {
                prop_assert_eq!(q[0], q[1]);
                prop_assert_eq!(q[0], lo as f32);
            }
        }

        /// A function of any size goes through MAVLink frames and comes back identical.
        #[test]
        fn functions_round_trip_in_chunks(n in 0usize..40, seed in 0u64..1000) {
            let pieces: Vec<Piece> = (0..n).map(|i| {
                let lo = 100.0 + (seed as f64 * 0.37 + i as f64 * 13.1) % 300.0;
                piece(lo, lo + 10.0 + i as f64, 0.01 * i as f64, 3.0e3 + seed as f64)
            }).collect();
            let f = Function::new(3, 77, 7, 9, Members::range(1, 3), 1_800_000_000_123_456, 0, 40.0, 5.0, 0, &pieces);
            let back = on_the_wire(&f);
            prop_assert_eq!(&back, &f);
            prop_assert_eq!(f.chunks().len(), n.div_ceil(PIECES_PER_CHUNK).max(1));
        }
    }

    #[test]
    fn chunks_from_another_round_do_not_mix() {
        let pieces: Vec<Piece> = (0..20)
            .map(|i| piece(100.0 + i as f64, 200.0, 0.1, 1.0))
            .collect();
        let f = Function::new(
            2,
            1,
            1,
            4,
            Members::range(1, 2),
            5_000_000,
            0,
            0.0,
            0.0,
            0,
            &pieces,
        );
        let mut g = f.clone();
        g.round = 5;
        let mut asm = Assembly::new(&f.chunks()[0]).unwrap();
        assert!(asm.function().is_none());
        assert_eq!(asm.add(&g.chunks()[1]), Err(ChunkError::Mismatch(1)));
        asm.add(&f.chunks()[1]).unwrap();
        asm.add(&f.chunks()[1]).unwrap();
        assert_eq!(asm.function().unwrap(), f);
        let mut bad = f.chunks()[0].clone();
        bad.chunks = 5;
        assert!(Assembly::new(&bad).is_err());
    }

    #[test]
    fn the_digest_sees_every_bit_and_not_the_order() {
        let p = [piece(100.0, 150.0, 0.2, 300.0)];
        let m = Members::range(1, 2);
        let f1 = Function::new(1, 9, 1, 1, m, 1_000_000, 0, 0.0, 0.0, 0, &p);
        let f2 = Function::new(2, 9, 1, 1, m, 1_000_000, 0, 0.0, 0.0, 0, &p);
        let d = digest(1, 1, &m, &[&f1, &f2]);
        assert_eq!(d, digest(1, 1, &m, &[&f2, &f1]));
        assert_ne!(d, digest(1, 1, &Members::range(1, 3), &[&f1, &f2]));
        let mut g = f2.clone();
        g.pieces[0][3] = f32::from_bits(g.pieces[0][3].to_bits() + 1);
        assert_ne!(d, digest(1, 1, &m, &[&f1, &g]));
        assert_ne!(d, digest(1, 2, &m, &[&f1, &f2]));
    }

    #[test]
    fn a_bad_function_is_an_error_everyone_reaches() {
        let mut f = Function::new(
            4,
            9,
            1,
            1,
            Members::one(4),
            1_000_000,
            0,
            0.0,
            0.0,
            0,
            &[piece(10.0, 20.0, 1.0, 1.0)],
        );
        f.pieces[0][0] = f32::NAN;
        assert!(matches!(
            decide(&[&f]),
            Err(CmError::BadMember { id: 4, .. })
        ));
        f.pieces.clear();
        assert!(matches!(decide(&[&f]), Err(CmError::Infeasible { .. })));
    }

    #[test]
    fn abstentions_take_no_part() {
        let p = [piece(100.0, 150.0, 0.2, 300.0)];
        let m = Members::range(1, 2);
        let f1 = Function::new(1, 9, 1, 1, m, 1_000_000, 0, 0.0, 0.0, 0, &p);
        let abstain = CoopFunctionFlags::COOP_FUNCTION_ABSTAIN.bits();
        let f2 = Function::new(2, 9, 1, 1, m, 1_000_000, 0, 0.0, 0.0, abstain, &[]);
        let d = decide(&[&f1, &f2]).unwrap();
        assert_eq!(d.members.len(), 1);
        assert_eq!(d, decide(&[&f1]).unwrap());
        assert!(matches!(decide(&[&f2]), Err(CmError::Empty)));
    }
}
