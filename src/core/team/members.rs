//! Sets of team members by system id (1-250), and the serial-number arithmetic of the team's
//! counters.
//!
//! A set is 256 bits, so it is the same 32 bytes in the configuration's roster, in every
//! message that names members (`view`, `have`, `voted` ... as `uint8_t[32]`, bit `id % 8` of
//! byte `id / 8`) and in the digest: no team size is capped below the system ids MAVLink has.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// The highest system id a team member may have (251-255 are ground stations and the
/// like by convention).
pub const MAX_ID: u8 = 250;

/// A set of member system ids.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct Members([u8; 32]);

impl Members {
    pub const EMPTY: Members = Members([0; 32]);

    /// The set of one member (empty for id 0 or above [`MAX_ID`]).
    pub fn one(id: u8) -> Members {
        let mut m = Members::EMPTY;
        m.insert(id);
        m
    }

    /// Members `lo..=hi`.
    pub fn range(lo: u8, hi: u8) -> Members {
        (lo..=hi).collect()
    }

    /// Inserts `id`; `false` (nothing inserted) for 0 or an id above [`MAX_ID`].
    pub fn insert(&mut self, id: u8) -> bool {
        if id == 0 || id > MAX_ID {
            return false;
        }
        self.0[id as usize / 8] |= 1 << (id % 8);
        true
    }

    pub fn remove(&mut self, id: u8) {
        self.0[id as usize / 8] &= !(1 << (id % 8));
    }

    pub fn contains(&self, id: u8) -> bool {
        id != 0 && id <= MAX_ID && self.0[id as usize / 8] & (1 << (id % 8)) != 0
    }

    pub fn is_empty(&self) -> bool {
        self.0.iter().all(|&b| b == 0)
    }

    pub fn len(&self) -> usize {
        self.0.iter().map(|b| b.count_ones() as usize).sum()
    }

    /// Ids ascending.
    pub fn iter(&self) -> impl Iterator<Item = u8> + '_ {
        (1..=MAX_ID).filter(move |&i| self.contains(i))
    }

    pub fn union(&self, o: &Members) -> Members {
        let mut m = *self;
        for (a, b) in m.0.iter_mut().zip(o.0) {
            *a |= b;
        }
        m
    }

    pub fn intersection(&self, o: &Members) -> Members {
        let mut m = *self;
        for (a, b) in m.0.iter_mut().zip(o.0) {
            *a &= b;
        }
        m
    }

    pub fn minus(&self, o: &Members) -> Members {
        let mut m = *self;
        for (a, b) in m.0.iter_mut().zip(o.0) {
            *a &= !b;
        }
        m
    }

    pub fn is_superset(&self, o: &Members) -> bool {
        o.minus(self).is_empty()
    }

    /// As on the wire.
    pub fn bytes(&self) -> [u8; 32] {
        self.0
    }

    /// From the wire: bits for 0 and ids above [`MAX_ID`] are dropped.
    pub fn from_bytes(b: [u8; 32]) -> Members {
        let mut m = Members(b);
        m.remove(0);
        for id in MAX_ID + 1..=255 {
            m.remove(id);
        }
        m
    }

    /// For messages: "1-3,7", or "none".
    pub fn list(&self) -> String {
        if self.is_empty() {
            return "none".into();
        }
        let mut parts = Vec::new();
        let ids: Vec<u8> = self.iter().collect();
        let mut k = 0;
        while k < ids.len() {
            let mut j = k;
            while j + 1 < ids.len() && ids[j + 1] == ids[j] + 1 {
                j += 1;
            }
            parts.push(match j - k {
                0 => ids[k].to_string(),
                1 => format!("{},{}", ids[k], ids[j]),
                _ => format!("{}-{}", ids[k], ids[j]),
            });
            k = j + 1;
        }
        parts.join(",")
    }
}

impl FromIterator<u8> for Members {
    fn from_iter<I: IntoIterator<Item = u8>>(it: I) -> Members {
        let mut m = Members::EMPTY;
        for id in it {
            m.insert(id);
        }
        m
    }
}

impl fmt::Debug for Members {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Members({})", self.list())
    }
}

impl fmt::Display for Members {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.list())
    }
}

/// Why a roster does not parse.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MembersError {
    #[error("'{0}' is not a system id or a range of them (like 7 or 1-3)")]
    Syntax(String),
    #[error("system id {0} is not a team member's: members are 1-{MAX_ID}")]
    OutOfRange(u32),
    #[error("range {0}-{1} runs backwards")]
    Backwards(u32, u32),
}

impl FromStr for Members {
    type Err = MembersError;

    /// "1-3,7" (spaces allowed); empty for none.
    fn from_str(s: &str) -> Result<Members, MembersError> {
        let mut m = Members::EMPTY;
        let id = |t: &str| -> Result<u32, MembersError> {
            let v: u32 = t
                .trim()
                .parse()
                .map_err(|_| MembersError::Syntax(t.trim().into()))?;
            if v == 0 || v > MAX_ID as u32 {
                return Err(MembersError::OutOfRange(v));
            }
            Ok(v)
        };
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            match part.split_once('-') {
                Some((a, b)) => {
                    let (a, b) = (id(a)?, id(b)?);
                    if a > b {
                        return Err(MembersError::Backwards(a, b));
                    }
                    for i in a..=b {
                        m.insert(i as u8);
                    }
                }
                None => {
                    m.insert(id(part)? as u8);
                }
            }
        }
        Ok(m)
    }
}

impl Serialize for Members {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

impl<'de> Deserialize<'de> for Members {
    /// A list of ids (`[1, 2, 3]`), a string of ids and ranges (`"1-3,7"`), or (as state
    /// files before teams passed 24 members wrote it) a bitmask with bit i-1 for id i.
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Members, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            List(Vec<u32>),
            Runs(String),
            Mask(u32),
        }
        use serde::de::Error;
        match Raw::deserialize(d)? {
            Raw::List(v) => {
                let mut m = Members::EMPTY;
                for id in v {
                    if id == 0 || id > MAX_ID as u32 {
                        return Err(D::Error::custom(MembersError::OutOfRange(id)));
                    }
                    m.insert(id as u8);
                }
                Ok(m)
            }
            Raw::Runs(s) => s.parse().map_err(D::Error::custom),
            Raw::Mask(mask) => Ok((1..=32u8).filter(|i| mask & (1 << (i - 1)) != 0).collect()),
        }
    }
}

/// RFC 1982 serial-number order of the team's u32 counters (missions, rounds): `a` is after
/// `b` when it is less than half the number space ahead, so counting on past 2^32 - 1 wraps
/// to 0 and 0 is after it.
pub fn after(a: u32, b: u32) -> bool {
    a != b && a.wrapping_sub(b) < 1 << 31
}

/// How far `a` is ahead of `b` in serial order (0 when not after it).
pub fn ahead(a: u32, b: u32) -> u32 {
    if after(a, b) { a.wrapping_sub(b) } else { 0 }
}

/// The next counter value, never 0 (0 means "none" on the wire).
pub fn next(a: u32) -> u32 {
    match a.wrapping_add(1) {
        0 => 1,
        n => n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sets_and_their_text() {
        let m: Members = "1-3, 7,9-10".parse().unwrap();
        assert_eq!(m.iter().collect::<Vec<_>>(), vec![1, 2, 3, 7, 9, 10]);
        assert_eq!(m.list(), "1-3,7,9,10");
        assert_eq!(m.len(), 6);
        assert_eq!(Members::range(1, 250).len(), 250);
        assert!("0".parse::<Members>().is_err());
        assert!("251".parse::<Members>().is_err());
        assert!("3-1".parse::<Members>().is_err());
        assert!("x".parse::<Members>().is_err());
        assert!("".parse::<Members>().unwrap().is_empty());
        let mut b = [0xFF; 32];
        b[0] = 0xFF;
        let w = Members::from_bytes(b);
        assert!(!w.contains(0) && w.contains(250) && w.len() == 250);
        assert_eq!(Members::from_bytes(m.bytes()), m);
        assert!(!Members::one(0).contains(0));
        assert!(Members::one(251).is_empty());
    }

    #[test]
    fn serde_forms() {
        #[derive(Deserialize, Serialize)]
        struct T {
            m: Members,
        }
        let t: T = toml::from_str("m = [1, 2, 200]").unwrap();
        assert_eq!(t.m.list(), "1,2,200");
        let t: T = toml::from_str("m = \"1-3\"").unwrap();
        assert_eq!(t.m.list(), "1-3");
        let t: T = toml::from_str("m = 7").unwrap();
        assert_eq!(t.m.list(), "1-3");
        assert!(toml::from_str::<T>("m = [0]").is_err());
        assert!(toml::from_str::<T>("m = [300]").is_err());
        assert_eq!(
            toml::to_string(&T {
                m: "4-5".parse().unwrap()
            })
            .unwrap()
            .trim(),
            "m = [4, 5]"
        );
    }

    #[test]
    fn serial_order_wraps() {
        assert!(after(1, 0));
        assert!(after(0, u32::MAX));
        assert!(!after(u32::MAX, 0));
        assert!(!after(5, 5));
        assert_eq!(ahead(3, u32::MAX - 1), 5);
        assert_eq!(ahead(3, 4), 0);
        assert_eq!(next(u32::MAX), 1);
    }
}
