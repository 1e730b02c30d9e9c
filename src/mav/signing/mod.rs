//! MAVLink 2 message signing (<https://mavlink.io/en/guide/message_signing.html>) as a pure
//! state machine: frames are signed and checked with time passed in, and every rejection is
//! counted by its reason so a ground station can be told.
//!
//! The SHA-256/48 signature itself is `mavlink-core`'s; what lives here is the rest of the
//! spec: a 48-bit timestamp in 10 us units since 2015-01-01 that never goes backwards, one
//! stream per (link id, system, component) whose timestamps must grow (a replayed frame
//! repeats one), a new stream more than a minute behind the local clock refused (a capture
//! replayed after a restart), and on a signed link no unsigned frame at all: with a key
//! configured there is no fall back to unsigned, ever.
//!
//! One deliberate difference from the spec's strict ordering: UDP reorders datagrams, and a
//! frame overtaken by a newer one of its stream is not a replay. So, as IPsec's anti-replay
//! window does, the last [`REPLAY_WINDOW`] timestamps of each stream are remembered, and a
//! frame older than the newest is taken if it is at most [`REORDER_MAX`] older and not among
//! them (counted as reordered); anything older, or seen, is a replay.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use mavlink_core::{MAVLinkV2MessageRaw, Message as _};

/// 2015-01-01T00:00:00Z, the signing timestamp's epoch (unix s).
const SIGNING_EPOCH_UNIX_S: f64 = 1_420_070_400.0;
/// A new stream this far (10 us units: one minute) behind the local timestamp is refused.
const NEW_STREAM_MAX_AGE: u64 = 60 * 100_000;
/// Timestamps remembered per stream, to tell a reordered frame from a replayed one.
pub const REPLAY_WINDOW: usize = 64;
/// A frame this much (10 us units: 1 s) older than its stream's newest is a replay, seen or not.
pub const REORDER_MAX: u64 = 100_000;
const SIGNED: u8 = 0x01;
/// A key file is 64 hex digits and a line end: anything much longer is not one.
const KEY_FILE_MAX: u64 = 128;
const SIGNATURE_LEN: usize = 13;

/// A 32-byte secret key. Never printed: `Debug` says only that it is one.
#[derive(Clone, PartialEq, Eq)]
pub struct Key([u8; 32]);

impl std::fmt::Debug for Key {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Key(<secret>)")
    }
}

/// Why a key file was not a key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    #[error("cannot read the signing key {path}: {why} (a new one: `cotiming keygen FILE`)")]
    Unreadable { path: String, why: String },
    #[error(
        "the signing key {path} can be read by others (mode {mode:o}): chmod 600 it and use a new key"
    )]
    Permissions { path: String, mode: u32 },
    #[error(
        "the signing key {path} is not 64 hex digits (32 bytes) on one line: {why} (make one with `openssl rand -hex 32`)"
    )]
    Malformed { path: String, why: String },
}

impl Key {
    pub fn from_bytes(bytes: [u8; 32]) -> Key {
        Key(bytes)
    }

    /// The key in a file: 64 hex digits, optionally followed by a newline; the file must not
    /// be readable or writable by group or others (as ssh insists for its keys).
    pub fn load(path: &Path) -> Result<Key, KeyError> {
        let shown = path.display().to_string();
        let unreadable = |e: std::io::Error| KeyError::Unreadable {
            path: shown.clone(),
            why: e.to_string(),
        };
        let meta = std::fs::metadata(path).map_err(unreadable)?;
        // A device or a pipe (/dev/zero, say) would be read for ever.
        if !meta.is_file() || meta.len() > KEY_FILE_MAX {
            return Err(KeyError::Malformed {
                path: shown,
                why: format!("not a file of at most {KEY_FILE_MAX} bytes"),
            });
        }
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = meta.permissions().mode() & 0o777;
            if mode & 0o077 != 0 {
                return Err(KeyError::Permissions { path: shown, mode });
            }
        }
        #[cfg(not(unix))]
        let _ = meta;
        let mut text = Vec::new();
        std::fs::File::open(path)
            .and_then(|f| {
                std::io::Read::read_to_end(&mut std::io::Read::take(f, KEY_FILE_MAX + 1), &mut text)
            })
            .map_err(unreadable)?;
        Key::parse(&text).map_err(|why| KeyError::Malformed { path: shown, why })
    }

    /// 64 hex digits and at most one trailing newline (nothing else: a key with a comment or
    /// a second line is more likely a wrong file than a key).
    pub fn parse(text: &[u8]) -> Result<Key, String> {
        let body = text
            .strip_suffix(b"\n")
            .map(|b| b.strip_suffix(b"\r").unwrap_or(b))
            .unwrap_or(text);
        if body.len() != 64 {
            return Err(format!("{} characters", body.len()));
        }
        let mut key = [0u8; 32];
        for (k, pair) in key.iter_mut().zip(body.chunks(2)) {
            let digit = |c: u8| (c as char).to_digit(16);
            match (digit(pair[0]), digit(pair[1])) {
                (Some(h), Some(l)) => *k = (h * 16 + l) as u8,
                _ => return Err("a character that is not a hex digit".into()),
            }
        }
        Ok(Key(key))
    }
}

/// What the check made of a received frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Check {
    /// Signed with the key, newer than the stream's last frame.
    Good,
    /// Not signed (or MAVLink 1, which cannot be).
    Unsigned,
    /// Signed, but not with this key (or changed on the way).
    BadSignature,
    /// A timestamp the stream has seen already or passed: a replay.
    Replayed,
    /// A new stream more than a minute behind the local clock: an old capture.
    Stale,
}

/// Frames rejected, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Rejected {
    pub unsigned: u64,
    pub bad_signature: u64,
    pub replayed: u64,
    pub stale: u64,
}

impl Rejected {
    pub fn total(&self) -> u64 {
        self.unsigned + self.bad_signature + self.replayed + self.stale
    }
}

/// How often the rejections are reported, at most (s).
pub const REPORT_EVERY_S: f64 = 10.0;

/// One signed link: its key, its link id, its own timestamp and the streams heard on it.
#[derive(Debug, Clone)]
pub struct Signing {
    /// What the reports call the link ("team link", "autopilot link").
    name: &'static str,
    key: Key,
    link_id: u8,
    /// Unix time (s) of `now == 0`: the node's clock is seconds since start.
    epoch_unix: f64,
    /// The last timestamp used or accepted (local time, in the spec's sense).
    timestamp: u64,
    /// Per stream, its last [`REPLAY_WINDOW`] timestamps.
    streams: BTreeMap<(u8, u8, u8), BTreeSet<u64>>,
    pub accepted: u64,
    /// Of those accepted, frames that came after a newer one of their stream (UDP reorder).
    pub reordered: u64,
    pub rejected: Rejected,
    reported: Rejected,
    reported_at: f64,
}

impl Signing {
    /// Signing with `key` as link `link_id`, the node's `now` being `epoch_unix + now` in
    /// unix seconds; reports call it "link" until [`Signing::named`].
    pub fn new(key: Key, link_id: u8, epoch_unix: f64) -> Signing {
        Signing {
            name: "link",
            key,
            link_id,
            epoch_unix,
            timestamp: 0,
            streams: BTreeMap::new(),
            accepted: 0,
            reordered: 0,
            rejected: Rejected::default(),
            reported: Rejected::default(),
            reported_at: f64::NEG_INFINITY,
        }
    }

    /// The link's name in the reports.
    pub fn named(mut self, name: &'static str) -> Signing {
        self.name = name;
        self
    }

    pub fn set_epoch(&mut self, epoch_unix: f64) {
        self.epoch_unix = epoch_unix;
    }

    /// The wall clock as a signing timestamp (0 before 2015, or for a clock that is not one).
    fn clock(&self, now: f64) -> u64 {
        let t = (self.epoch_unix + now - SIGNING_EPOCH_UNIX_S) * 1e5;
        if t.is_finite() && t > 0.0 {
            (t as u64).min((1 << 48) - 1)
        } else {
            0
        }
    }

    /// `frame` (one unsigned MAVLink 2 frame, as `frame::encode` makes it) signed at `now`.
    /// Anything else comes back unchanged: the receiver will reject it, and say so.
    pub fn sign(&mut self, now: f64, frame: &[u8]) -> Vec<u8> {
        let len = frame.get(1).map_or(0, |&n| n as usize);
        if raw_v2(frame).is_none() || frame.len() != 12 + len || frame[2] & SIGNED != 0 {
            return frame.to_vec();
        }
        // The flags are inside the checksum: set the flag, then checksum again.
        let mut bytes = frame[..10 + len].to_vec();
        bytes[2] |= SIGNED;
        let msgid = u32::from_le_bytes([frame[7], frame[8], frame[9], 0]);
        let extra = crate::dialect::cotiming::MavMessage::extra_crc(msgid);
        let crc = mavlink_core::calculate_crc(&bytes[1..], extra);
        bytes.extend_from_slice(&crc.to_le_bytes());
        self.timestamp = (self.timestamp + 1).max(self.clock(now));
        bytes.push(self.link_id);
        bytes.extend_from_slice(&self.timestamp.to_le_bytes()[..6]);
        bytes.extend_from_slice(&[0; 6]);
        let Some(raw) = raw_v2(&bytes) else {
            return frame.to_vec();
        };
        let mut sig = [0u8; 6];
        raw.calculate_signature(&self.key.0, &mut sig);
        let n = bytes.len();
        bytes[n - 6..].copy_from_slice(&sig);
        bytes
    }

    /// Checks one received frame (its bytes as received, CRC already checked) and counts the
    /// result.
    pub fn check(&mut self, now: f64, frame: &[u8]) -> Check {
        let c = self.verdict(now, frame);
        match c {
            Check::Good => self.accepted += 1,
            Check::Unsigned => self.rejected.unsigned += 1,
            Check::BadSignature => self.rejected.bad_signature += 1,
            Check::Replayed => self.rejected.replayed += 1,
            Check::Stale => self.rejected.stale += 1,
        }
        c
    }

    fn verdict(&mut self, now: f64, frame: &[u8]) -> Check {
        let Some(raw) = raw_v2(frame) else {
            return Check::Unsigned;
        };
        if frame[2] & SIGNED == 0 || frame.len() != 12 + frame[1] as usize + SIGNATURE_LEN {
            return Check::Unsigned;
        }
        let mut sig = [0u8; 6];
        raw.calculate_signature(&self.key.0, &mut sig);
        if sig != raw.signature_value() {
            return Check::BadSignature;
        }
        let ts = raw.signature_timestamp();
        let stream = (raw.signature_link_id(), frame[5], frame[6]);
        let local = self.timestamp.max(self.clock(now));
        let seen = self.streams.entry(stream).or_default();
        match (seen.first(), seen.last()) {
            (None, _) if ts.saturating_add(NEW_STREAM_MAX_AGE) < local => {
                self.streams.remove(&stream);
                return Check::Stale;
            }
            (Some(&oldest), Some(&newest)) if ts <= newest => {
                let full = seen.len() >= REPLAY_WINDOW;
                if seen.contains(&ts) || (full && ts < oldest) || ts + REORDER_MAX < newest {
                    return Check::Replayed;
                }
                self.reordered += 1;
            }
            _ => {}
        }
        seen.insert(ts);
        if seen.len() > REPLAY_WINDOW {
            seen.pop_first();
        }
        self.timestamp = self.timestamp.max(ts);
        Check::Good
    }

    /// What was rejected since the last report, at most every [`REPORT_EVERY_S`]: a text for
    /// the ground station, with the totals since start.
    pub fn report(&mut self, now: f64) -> Option<String> {
        if now - self.reported_at < REPORT_EVERY_S || self.rejected == self.reported {
            return None;
        }
        let r = &self.rejected;
        let p = &self.reported;
        let new = r.total() - p.total();
        let parts: Vec<String> = [
            (r.unsigned - p.unsigned, "unsigned"),
            (r.bad_signature - p.bad_signature, "bad signature"),
            (r.replayed - p.replayed, "replayed"),
            (r.stale - p.stale, "stale"),
        ]
        .iter()
        .filter(|(n, _)| *n > 0)
        .map(|(n, why)| format!("{n} {why}"))
        .collect();
        let text = format!(
            "{}: {new} frame{} rejected ({}); {} rejected, {} accepted since start",
            self.name,
            if new == 1 { "" } else { "s" },
            parts.join(", "),
            r.total(),
            self.accepted
        );
        self.reported = self.rejected;
        self.reported_at = now;
        Some(text)
    }
}

/// The frame as the crate's raw MAVLink 2 message, if it is one that fits.
fn raw_v2(frame: &[u8]) -> Option<MAVLinkV2MessageRaw> {
    if frame.len() < 12 || frame[0] != 0xFD || frame.len() > 280 {
        return None;
    }
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.as_mut_slice()[..frame.len()].copy_from_slice(frame);
    Some(raw)
}

#[cfg(test)]
mod tests;
