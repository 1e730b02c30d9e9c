use super::*;
use crate::dialect::cotiming::{HEARTBEAT_DATA, MavMessage};
use crate::frame;
use mavlink_core::MessageData;

const EPOCH: f64 = 1_800_000_000.0;

fn key(b: u8) -> Key {
    Key::from_bytes([b; 32])
}

fn beat(sysid: u8, seq: u8) -> Vec<u8> {
    frame::encode(
        sysid,
        191,
        seq,
        &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
    )
}

#[test]
fn a_signed_frame_is_still_a_frame_and_passes_the_check_once() {
    let mut tx = Signing::new(key(7), 3, EPOCH);
    let mut rx = Signing::new(key(7), 0, EPOCH);
    let signed = tx.sign(1.0, &beat(2, 0));
    let frames = frame::frames(&signed);
    assert!(matches!(frames.as_slice(), [Ok(f)] if f.sysid == 2 && f.msgid == HEARTBEAT_DATA::ID));
    assert_eq!(signed.len(), beat(2, 0).len() + 13);
    assert_eq!(rx.check(1.0, &signed), Check::Good);
    // The same bytes again: a replay.
    assert_eq!(rx.check(1.1, &signed), Check::Replayed);
    assert_eq!(rx.accepted, 1);
    assert_eq!(rx.rejected.replayed, 1);
}

#[test]
fn timestamps_are_wall_time_since_2015_and_never_go_back() {
    let mut tx = Signing::new(key(1), 0, EPOCH);
    let a = tx.sign(5.0, &beat(1, 0));
    let ts = |f: &[u8]| {
        let n = f.len();
        let mut b = [0u8; 8];
        b[..6].copy_from_slice(&f[n - 12..n - 6]);
        u64::from_le_bytes(b)
    };
    let expect = ((EPOCH + 5.0 - SIGNING_EPOCH_UNIX_S) * 1e5) as u64;
    assert!(ts(&a).abs_diff(expect) <= 1, "{} vs {expect}", ts(&a));
    // Two frames in the same 10 us, and a clock that steps back: still increasing.
    let b = tx.sign(5.0, &beat(1, 1));
    let c = tx.sign(2.0, &beat(1, 2));
    assert!(ts(&b) > ts(&a) && ts(&c) > ts(&b));
}

#[test]
fn every_kind_of_bad_frame_is_rejected_and_counted() {
    let mut tx = Signing::new(key(7), 0, EPOCH);
    let mut rx = Signing::new(key(7), 0, EPOCH);
    // Unsigned MAVLink 2.
    assert_eq!(rx.check(1.0, &beat(2, 0)), Check::Unsigned);
    // MAVLink 1 cannot be signed.
    let v1 = [0xFE, 9, 0, 2, 191, 0, 0, 0, 0, 0, 0, 0, 0, 0, 3, 0, 0];
    assert_eq!(rx.check(1.0, &v1), Check::Unsigned);
    // Signed with another key.
    let mut other = Signing::new(key(8), 0, EPOCH);
    assert_eq!(
        rx.check(1.0, &other.sign(1.0, &beat(2, 0))),
        Check::BadSignature
    );
    // Signed with the key, then changed (the payload's last byte; the CRC would catch it
    // on the wire, so the CRC is fixed too, as an attacker without the key would).
    let mut f = tx.sign(1.0, &beat(2, 0));
    let len = f[1] as usize;
    f[9 + len] ^= 1;
    let crc = mavlink_core::calculate_crc(&f[1..10 + len], MavMessage::extra_crc(0));
    f[10 + len..12 + len].copy_from_slice(&crc.to_le_bytes());
    assert_eq!(rx.check(1.0, &f), Check::BadSignature);
    // A signature cut short.
    let f = tx.sign(1.0, &beat(2, 1));
    assert_eq!(rx.check(1.0, &f[..f.len() - 1]), Check::Unsigned);
    // More than a second older than the stream's newest: a replay, even if never seen.
    let old = tx.sign(1.0, &beat(2, 2));
    let new = tx.sign(2.5, &beat(2, 3));
    assert_eq!(rx.check(2.5, &new), Check::Good);
    assert_eq!(rx.check(2.5, &old), Check::Replayed);
    assert_eq!(
        rx.rejected,
        Rejected {
            unsigned: 3,
            bad_signature: 2,
            replayed: 1,
            stale: 0
        }
    );
    assert_eq!(rx.accepted, 1);
}

#[test]
fn a_capture_replayed_after_a_restart_is_stale() {
    let mut tx = Signing::new(key(7), 0, EPOCH);
    let captured = tx.sign(0.0, &beat(2, 0));
    // A fresh receiver (a restarted daemon) two minutes later: no stream to compare with,
    // but its clock is ahead by more than a minute.
    let mut rx = Signing::new(key(7), 0, EPOCH);
    assert_eq!(rx.check(120.0, &captured), Check::Stale);
    // Within the minute it is taken (the spec's allowance for clocks that disagree).
    let mut rx = Signing::new(key(7), 0, EPOCH);
    assert_eq!(rx.check(59.0, &captured), Check::Good);
}

#[test]
fn streams_are_per_link_system_and_component() {
    let mut rx = Signing::new(key(7), 0, EPOCH);
    let mut a = Signing::new(key(7), 1, EPOCH);
    let mut b = Signing::new(key(7), 2, EPOCH);
    // b's clock is behind a's by a second: its own stream, so not a replay.
    let fa = a.sign(10.0, &beat(2, 0));
    let fb = b.sign(9.0, &beat(2, 0));
    assert_eq!(rx.check(10.0, &fa), Check::Good);
    assert_eq!(rx.check(10.0, &fb), Check::Good);
    let fc = b.sign(9.0, &beat(3, 0));
    assert_eq!(rx.check(10.0, &fc), Check::Good);
}

#[test]
fn rejections_are_reported_at_most_every_ten_seconds_with_totals() {
    let mut rx = Signing::new(key(7), 0, EPOCH);
    assert_eq!(rx.report(0.0), None);
    for _ in 0..5 {
        rx.check(0.0, &beat(2, 0));
    }
    let text = rx.report(0.5).expect("a report");
    assert!(text.contains("5 frames rejected (5 unsigned)"), "{text}");
    rx.check(1.0, &beat(2, 0));
    assert_eq!(rx.report(5.0), None);
    let text = rx.report(10.5).expect("a report");
    assert!(
        text.contains("1 frame rejected (1 unsigned); 6 rejected"),
        "{text}"
    );
    assert_eq!(rx.report(30.0), None, "nothing new");
}

#[test]
fn keys_are_64_hex_digits_and_never_printed() {
    let hex = "00112233445566778899aabbccddeeff00112233445566778899AABBCCDDEEFF";
    let k = Key::parse(hex.as_bytes()).expect("a key");
    assert_eq!(Key::parse(format!("{hex}\n").as_bytes()), Ok(k.clone()));
    assert_eq!(Key::parse(format!("{hex}\r\n").as_bytes()), Ok(k.clone()));
    assert!(Key::parse(&hex.as_bytes()[..62]).is_err());
    assert!(Key::parse(format!("{hex}\n\n").as_bytes()).is_err());
    assert!(Key::parse(hex.replace('0', "g").as_bytes()).is_err());
    assert!(Key::parse(b"").is_err());
    assert_eq!(format!("{k:?}"), "Key(<secret>)");
}

#[cfg(unix)]
#[test]
fn a_key_file_others_can_read_is_refused() {
    use std::os::unix::fs::PermissionsExt;
    let dir = std::env::temp_dir().join(format!("cotiming-key-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join("team.key");
    std::fs::write(&path, "ab".repeat(32)).expect("write");
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).expect("chmod");
    assert!(matches!(
        Key::load(&path),
        Err(KeyError::Permissions { mode: 0o644, .. })
    ));
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    assert_eq!(Key::load(&path), Ok(Key::from_bytes([0xab; 32])));
    std::fs::write(&path, "not a key").expect("write");
    let e = Key::load(&path).expect_err("malformed");
    assert!(
        matches!(&e, KeyError::Malformed { .. }) && !e.to_string().contains("not a key"),
        "the error must not echo the file: {e}"
    );
    assert!(matches!(
        Key::load(Path::new("/dev/zero")),
        Err(KeyError::Malformed { .. })
    ));
    assert!(matches!(Key::load(&dir), Err(KeyError::Malformed { .. })));
    assert!(matches!(
        Key::load(&dir.join("missing.key")),
        Err(KeyError::Unreadable { .. })
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_reordered_frame_is_taken_once_and_a_window_of_timestamps_tells_replays() {
    let mut tx = Signing::new(key(7), 0, EPOCH);
    let mut rx = Signing::new(key(7), 0, EPOCH);
    let frames: Vec<Vec<u8>> = (0..200)
        .map(|k| tx.sign(k as f64 * 1e-3, &beat(2, k as u8)))
        .collect();
    // Pairs swapped, as UDP may deliver them: every frame taken.
    for pair in frames[..100].chunks(2) {
        assert_eq!(rx.check(0.1, &pair[1]), Check::Good);
        assert_eq!(rx.check(0.1, &pair[0]), Check::Good);
    }
    assert_eq!((rx.accepted, rx.reordered), (100, 50));
    // Each again, in any order: replays.
    for f in frames[..100].iter().rev() {
        assert_eq!(rx.check(0.2, f), Check::Replayed);
    }
    // Past the window: frames 100..199 in order, then 100 again (older than the 64 kept).
    for f in &frames[100..] {
        assert_eq!(rx.check(0.3, f), Check::Good);
    }
    assert_eq!(rx.check(0.3, &frames[100]), Check::Replayed);
    assert_eq!(rx.check(0.3, &frames[199]), Check::Replayed);
    assert_eq!(rx.rejected.replayed, 102);
}
