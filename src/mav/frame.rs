//! MAVLink framing for datagrams: every frame in a UDP payload, version 1 or 2, checked by its
//! CRC; encoding as MAVLink 2.
//!
//! Typed parsing rejects a frame whose enum fields hold values the dialect does not know (an
//! unknown command id, say), and such a frame must still be answered with an error code rather
//! than dropped. So a frame is kept raw until parsed, and the few messages that need an answer
//! either way (commands, mission items) have raw accessors for the fields the answer needs.

use mavlink_core::{MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message, MessageData};

// MISSION_ITEM is deprecated, but ground stations still send it (and are answered).
#[allow(deprecated)]
use crate::dialect::cotiming::MISSION_ITEM_DATA;
use crate::dialect::cotiming::{
    COMMAND_ACK_DATA, COMMAND_INT_DATA, COMMAND_LONG_DATA, MISSION_ITEM_INT_DATA, MavMessage,
};

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
const SIGNED: u8 = 0x01;

/// One MAVLink frame from a datagram.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub version: MavlinkVersion,
    pub seq: u8,
    pub sysid: u8,
    pub compid: u8,
    pub msgid: u32,
    /// The payload, zero-extended to 255 bytes (MAVLink 2 truncates trailing zeros).
    payload: [u8; 255],
    pub len: u8,
    /// The frame as received, for forwarding unchanged.
    pub bytes: Vec<u8>,
}

/// Why bytes were not a frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("frame cut short")]
    Truncated,
    #[error("bad checksum on message {0}")]
    Checksum(u32),
    #[error("message id {0} is not in the dialect")]
    UnknownMessage(u32),
}

impl Frame {
    pub fn payload(&self) -> &[u8] {
        &self.payload
    }

    /// The MAVLink 2 signature (link id, timestamp, signature: 13 bytes) of a signed frame, as
    /// received, for the signing check a link will make.
    pub fn signature(&self) -> Option<&[u8]> {
        let signed = self.version == MavlinkVersion::V2
            && self.bytes.len() > 2
            && self.bytes[2] & SIGNED != 0
            && self.bytes.len() >= 13;
        signed.then(|| &self.bytes[self.bytes.len() - 13..])
    }

    /// The message, if every field is valid in the dialect.
    pub fn parse(&self) -> Result<MavMessage, mavlink_core::error::ParserError> {
        MavMessage::parse(self.version, self.msgid, &self.payload)
    }

    fn f32_at(&self, off: usize) -> f32 {
        f32::from_le_bytes([
            self.payload[off],
            self.payload[off + 1],
            self.payload[off + 2],
            self.payload[off + 3],
        ])
    }
    fn i32_at(&self, off: usize) -> i32 {
        i32::from_le_bytes([
            self.payload[off],
            self.payload[off + 1],
            self.payload[off + 2],
            self.payload[off + 3],
        ])
    }
    fn u16_at(&self, off: usize) -> u16 {
        u16::from_le_bytes([self.payload[off], self.payload[off + 1]])
    }

    fn is_command(&self) -> bool {
        matches!(self.msgid, COMMAND_INT_DATA::ID | COMMAND_LONG_DATA::ID)
    }

    #[allow(deprecated)]
    fn is_mission_item(&self) -> bool {
        matches!(
            self.msgid,
            MISSION_ITEM_DATA::ID | MISSION_ITEM_INT_DATA::ID
        )
    }

    /// COMMAND_LONG or COMMAND_INT read raw: (command, target system, target component).
    pub fn raw_command(&self) -> Option<(u16, u8, u8)> {
        self.is_command().then(|| {
            (
                self.u16_at(layout::COMMAND),
                self.payload[layout::COMMAND_TARGET],
                self.payload[layout::COMMAND_TARGET + 1],
            )
        })
    }

    /// The seven parameters of a raw COMMAND_LONG (p1..p7) or COMMAND_INT (p1..p4, x, y, z as
    /// stored: x and y are integers there).
    pub fn raw_command_params(&self) -> Option<[f64; 7]> {
        match self.msgid {
            COMMAND_LONG_DATA::ID => Some(std::array::from_fn(|i| self.f32_at(4 * i) as f64)),
            COMMAND_INT_DATA::ID => Some([
                self.f32_at(0) as f64,
                self.f32_at(4) as f64,
                self.f32_at(8) as f64,
                self.f32_at(12) as f64,
                self.i32_at(layout::COMMAND_INT_X) as f64,
                self.i32_at(layout::COMMAND_INT_X + 4) as f64,
                self.f32_at(layout::COMMAND_INT_X + 8) as f64,
            ]),
            _ => None,
        }
    }

    /// Target (system, component) of a message whose typed form did not parse, where the raw
    /// layout is known (commands, mission items); `None` otherwise.
    pub fn raw_target(&self) -> Option<(u8, u8)> {
        let at = if self.is_command() {
            layout::COMMAND_TARGET
        } else if self.is_mission_item() {
            layout::ITEM_TARGET
        } else {
            return None;
        };
        Some((self.payload[at], self.payload[at + 1]))
    }

    /// MISSION_ITEM or MISSION_ITEM_INT read raw: (seq, command, mission type).
    pub fn raw_mission_item(&self) -> Option<(u16, u16, u8)> {
        self.is_mission_item().then(|| {
            (
                self.u16_at(layout::ITEM_SEQ),
                self.u16_at(layout::ITEM_SEQ + 2),
                self.payload[layout::ITEM_MISSION_TYPE],
            )
        })
    }
}

/// Where the fields the raw accessors read sit in their payloads. MAVLink orders a message's
/// fields by size (largest first, extensions last), which puts them at the same offsets in
/// COMMAND_LONG and COMMAND_INT (seven 4-byte params or p1-4, x, y, z, then the command), and
/// in MISSION_ITEM and MISSION_ITEM_INT. A test reads each back from a frame the generated
/// encoder wrote, so an offset out of step with the dialect fails there.
mod layout {
    /// COMMAND_LONG / COMMAND_INT: `command` (u16) after seven 4-byte fields...
    pub const COMMAND: usize = 28;
    /// ...then `target_system`, `target_component`.
    pub const COMMAND_TARGET: usize = 30;
    /// COMMAND_INT's `x`, `y` (i32) and `z` (f32) after `param1`..`param4`.
    pub const COMMAND_INT_X: usize = 16;
    /// MISSION_ITEM(_INT): `seq`, `command` (u16 each) after seven 4-byte fields...
    pub const ITEM_SEQ: usize = 28;
    /// ...then `target_system`, `target_component`, `frame`, `current`, `autocontinue`...
    pub const ITEM_TARGET: usize = 32;
    /// ...and the extension `mission_type`.
    pub const ITEM_MISSION_TYPE: usize = 37;
}

/// Every frame found in `buf`, with errors for corrupt ones; bytes between frames are skipped.
pub fn frames(buf: &[u8]) -> Vec<Result<Frame, FrameError>> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < buf.len() {
        // Bytes before the payload (start marker included) and the shortest possible frame.
        let (v2, header, shortest) = match buf[i] {
            STX_V2 => (true, 10, 12),
            STX_V1 => (false, 6, 8),
            _ => {
                i += 1;
                continue;
            }
        };
        if buf.len() < i + shortest {
            out.push(Err(FrameError::Truncated));
            break;
        }
        let len = buf[i + 1] as usize;
        let signature = if v2 && buf[i + 2] & SIGNED != 0 {
            13
        } else {
            0
        };
        let total = header + len + 2 + signature;
        if buf.len() < i + total {
            out.push(Err(FrameError::Truncated));
            break;
        }
        let b = &buf[i..i + total];
        let (version, seq, sysid, compid, msgid) = if v2 {
            let id = b[7] as u32 | (b[8] as u32) << 8 | (b[9] as u32) << 16;
            (MavlinkVersion::V2, b[4], b[5], b[6], id)
        } else {
            (MavlinkVersion::V1, b[2], b[3], b[4], b[5] as u32)
        };
        let end = header + len;
        let crc = u16::from_le_bytes([b[end], b[end + 1]]);
        match check(&b[1..end], crc, msgid) {
            Ok(()) => {
                let mut payload = [0u8; 255];
                payload[..len].copy_from_slice(&b[header..end]);
                out.push(Ok(Frame {
                    version,
                    seq,
                    sysid,
                    compid,
                    msgid,
                    payload,
                    len: len as u8,
                    bytes: b.to_vec(),
                }));
                i += total;
            }
            Err(e) => {
                out.push(Err(e));
                i += 1;
            }
        }
    }
    out
}

/// Frames out of a byte stream (TCP, a serial port), where a frame may arrive in pieces and
/// bytes may be lost: complete frames come out as their bytes, and what cannot be a frame is
/// skipped (counted), a byte at a time until the next start marker that checks out.
#[derive(Debug, Default)]
pub struct Reassembler {
    buf: Vec<u8>,
    /// Bytes skipped so far (noise, lost sync, frames of unknown messages).
    pub skipped: u64,
}

/// More than this in the buffer without a frame is noise: dropped.
const STREAM_BUFFER_MAX: usize = 1 << 16;

impl Reassembler {
    /// Appends `bytes`; the complete frames now in the buffer (each its own bytes).
    pub fn push(&mut self, bytes: &[u8]) -> Vec<Vec<u8>> {
        self.buf.extend_from_slice(bytes);
        let mut out = Vec::new();
        let mut i = 0;
        while i < self.buf.len() {
            let (header, v2) = match self.buf[i] {
                STX_V2 => (10, true),
                STX_V1 => (6, false),
                _ => {
                    i += 1;
                    self.skipped += 1;
                    continue;
                }
            };
            if self.buf.len() < i + header {
                break;
            }
            let len = self.buf[i + 1] as usize;
            let signature = if v2 && self.buf[i + 2] & SIGNED != 0 {
                13
            } else {
                0
            };
            let total = header + len + 2 + signature;
            if self.buf.len() < i + total {
                break;
            }
            let candidate = &self.buf[i..i + total];
            if matches!(frames(candidate).first(), Some(Ok(_))) {
                out.push(candidate.to_vec());
                i += total;
            } else {
                i += 1;
                self.skipped += 1;
            }
        }
        self.buf.drain(..i);
        if self.buf.len() > STREAM_BUFFER_MAX {
            self.skipped += self.buf.len() as u64;
            self.buf.clear();
        }
        out
    }
}

fn check(body: &[u8], crc: u16, msgid: u32) -> Result<(), FrameError> {
    if MavMessage::default_message_from_id(msgid).is_none() {
        return Err(FrameError::UnknownMessage(msgid));
    }
    let extra = MavMessage::extra_crc(msgid);
    if mavlink_core::calculate_crc(body, extra) == crc {
        Ok(())
    } else {
        Err(FrameError::Checksum(msgid))
    }
}

/// One message as a MAVLink 2 frame.
pub fn encode(sysid: u8, compid: u8, seq: u8, msg: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(
        MavHeader {
            system_id: sysid as u32,
            component_id: compid,
            sequence: seq,
        },
        msg,
    );
    raw.raw_bytes().to_vec()
}

/// COMMAND_ACK for a command id the dialect has no name for (the typed message cannot hold
/// it): built from the wire layout (command u16, result u8, then the extensions progress u8,
/// result_param2 i32, target_system u8, target_component u8).
pub fn encode_unknown_command_ack(
    sysid: u8,
    compid: u8,
    seq: u8,
    command: u16,
    result: u8,
    target: (u8, u8),
) -> Vec<u8> {
    let mut payload = [0u8; 10];
    payload[0..2].copy_from_slice(&command.to_le_bytes());
    payload[2] = result;
    payload[8] = target.0;
    payload[9] = target.1;
    encode_raw(sysid, compid, seq, COMMAND_ACK_DATA::ID, &payload)
}

/// A MAVLink 2 frame of message `msgid` around `payload` as given (trailing zeros dropped),
/// for payloads the typed messages cannot hold: enum values outside the dialect, as real
/// clients and hostile peers send them.
pub fn encode_raw(sysid: u8, compid: u8, seq: u8, msgid: u32, payload: &[u8]) -> Vec<u8> {
    let payload = &payload[..payload.len().min(255)];
    let mut n = payload.len();
    while n > 1 && payload[n - 1] == 0 {
        n -= 1; // MAVLink 2 drops trailing zero bytes
    }
    let id = msgid.to_le_bytes();
    let mut out = vec![
        STX_V2, n as u8, 0, 0, seq, sysid, compid, id[0], id[1], id[2],
    ];
    out.extend_from_slice(&payload[..n]);
    let crc = mavlink_core::calculate_crc(&out[1..10 + n], MavMessage::extra_crc(msgid));
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dialect::cotiming::*;

    fn cmd_long(command: MavCmd) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 1.5,
            param2: 270.0,
            param7: -3.0,
            command,
            target_system: 7,
            target_component: 191,
            ..Default::default()
        })
    }

    #[test]
    fn round_trip_with_extensions_and_several_frames_per_datagram() {
        let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            target_system: 1,
            target_component: 1,
            count: 3,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            opaque_id: 77,
        });
        let mut dgram = encode(255, 190, 9, &count);
        dgram.extend_from_slice(b"noise");
        dgram.extend(encode(
            1,
            1,
            10,
            &cmd_long(MavCmd::MAV_CMD_GUIDED_CHANGE_HEADING),
        ));
        let got = frames(&dgram);
        assert_eq!(got.len(), 2);
        let f = got[0].as_ref().unwrap();
        assert_eq!(
            (f.sysid, f.compid, f.seq, f.msgid),
            (255, 190, 9, MISSION_COUNT_DATA::ID)
        );
        assert_eq!(f.parse().unwrap(), count);
        let g = got[1].as_ref().unwrap();
        assert_eq!(g.raw_command(), Some((43002, 7, 191)));
        assert_eq!(g.raw_command_params().unwrap()[1], 270.0);
    }

    #[test]
    fn mavlink_1_frames_are_read_too() {
        let msg = cmd_long(MavCmd::MAV_CMD_DO_SET_MODE);
        let mut raw = mavlink_core::MAVLinkV1MessageRaw::new();
        raw.serialize_message(
            MavHeader {
                system_id: 255,
                component_id: 190,
                sequence: 42,
            },
            &msg,
        );
        let mut dgram = raw.raw_bytes().to_vec();
        dgram.extend(encode(3, 1, 7, &msg));
        let got: Vec<Frame> = frames(&dgram).into_iter().map(|f| f.unwrap()).collect();
        assert_eq!(got.len(), 2);
        assert_eq!(
            (got[0].version, got[0].seq, got[0].sysid, got[0].compid),
            (MavlinkVersion::V1, 42, 255, 190)
        );
        assert_eq!(
            (got[1].version, got[1].seq, got[1].sysid, got[1].compid),
            (MavlinkVersion::V2, 7, 3, 1)
        );
        for f in &got {
            assert_eq!(f.parse().unwrap(), msg);
        }
    }

    #[test]
    fn a_signed_frame_keeps_its_signature_bytes() {
        let mut b = encode(1, 191, 0, &cmd_long(MavCmd::MAV_CMD_DO_SET_MODE));
        assert!(frames(&b)[0].as_ref().unwrap().signature().is_none());
        // Mark it signed and append a (made-up) signature: the frame is kept whole.
        b[2] |= SIGNED;
        let len = b[1] as usize;
        let crc = mavlink_core::calculate_crc(&b[1..10 + len], MavMessage::extra_crc(76));
        b[10 + len..12 + len].copy_from_slice(&crc.to_le_bytes());
        b.extend_from_slice(&[7u8; 13]);
        let f = frames(&b).remove(0).unwrap();
        assert_eq!(f.signature(), Some(&[7u8; 13][..]));
        assert_eq!(f.bytes, b);
    }

    /// A stream cut anywhere, with noise between frames, gives back exactly the frames.
    #[test]
    fn a_stream_in_pieces_gives_back_its_frames() {
        let msgs: Vec<Vec<u8>> = (0..20u8)
            .map(|k| encode(1, 1, k, &cmd_long(MavCmd::MAV_CMD_DO_SET_MODE)))
            .collect();
        let mut stream = Vec::new();
        for (k, m) in msgs.iter().enumerate() {
            if k % 3 == 0 {
                stream.extend_from_slice(&[0x00, 0xFD, 0x42]); // noise with a false start
            }
            stream.extend_from_slice(m);
        }
        // A false start with a long length holds the frames after it until enough bytes have
        // come to reject it, as in any MAVLink parser: the stream goes on, so they come out.
        let more: Vec<Vec<u8>> = (20..30u8)
            .map(|k| encode(1, 1, k, &cmd_long(MavCmd::MAV_CMD_DO_SET_MODE)))
            .collect();
        for m in &more {
            stream.extend_from_slice(m);
        }
        for cut in [1usize, 2, 7, 13, 64, 1000] {
            let mut r = Reassembler::default();
            let mut got = Vec::new();
            for piece in stream.chunks(cut) {
                got.extend(r.push(piece));
            }
            assert_eq!(&got[..msgs.len()], &msgs[..], "pieces of {cut}");
            assert!(got.len() >= msgs.len() + more.len() - 3);
            assert!(r.skipped > 0);
        }
    }

    #[test]
    fn unknown_command_is_kept_raw() {
        // A command id the dialect does not know: typed parsing fails, the raw fields remain.
        let mut bytes = encode(1, 1, 0, &cmd_long(MavCmd::MAV_CMD_DO_SET_MODE));
        // Patch the command field to 43999 and fix the CRC.
        let len = bytes[1] as usize;
        let at = 10 + layout::COMMAND;
        bytes[at..at + 2].copy_from_slice(&43999u16.to_le_bytes());
        let crc = mavlink_core::calculate_crc(
            &bytes[1..10 + len],
            MavMessage::extra_crc(COMMAND_LONG_DATA::ID),
        );
        bytes[10 + len..12 + len].copy_from_slice(&crc.to_le_bytes());
        let f = frames(&bytes).remove(0).unwrap();
        assert!(f.parse().is_err());
        assert_eq!(f.raw_command(), Some((43999, 7, 191)));
    }

    #[test]
    fn corrupt_and_truncated_frames_are_errors_not_panics() {
        let mut b = encode(1, 1, 0, &cmd_long(MavCmd::MAV_CMD_DO_SET_MODE));
        let last = b.len() - 1;
        b[last] ^= 0xFF;
        assert!(matches!(
            frames(&b)[0],
            Err(FrameError::Checksum(COMMAND_LONG_DATA::ID))
        ));
        let b = encode(1, 1, 0, &cmd_long(MavCmd::MAV_CMD_DO_SET_MODE));
        assert!(matches!(
            frames(&b[..b.len() - 3])[0],
            Err(FrameError::Truncated)
        ));
        for n in 0..64u8 {
            // Arbitrary bytes never panic.
            let junk: Vec<u8> = (0..200)
                .map(|i| (i as u8).wrapping_mul(n).wrapping_add(0xFD))
                .collect();
            let _ = frames(&junk);
        }
    }

    #[test]
    fn unknown_command_ack_is_a_valid_frame() {
        let b = encode_unknown_command_ack(1, 1, 5, 43999, 3, (255, 190));
        let f = frames(&b).remove(0).unwrap();
        assert_eq!(
            (f.msgid, f.sysid, f.compid, f.seq),
            (COMMAND_ACK_DATA::ID, 1, 1, 5)
        );
        assert_eq!(&f.payload()[..3], &[0xDF, 0xAB, 3]);
        assert_eq!((f.payload()[8], f.payload()[9]), (255, 190));
        // A known command id encoded the same way parses as the typed ACK.
        let b = encode_unknown_command_ack(1, 1, 5, 176, 0, (255, 190));
        let m = frames(&b).remove(0).unwrap().parse().unwrap();
        assert!(
            matches!(m, MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_DO_SET_MODE
            && a.result == MavResult::MAV_RESULT_ACCEPTED && a.target_system == 255)
        );
    }

    #[test]
    fn mission_item_raw_fields() {
        let item = MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            seq: 4,
            command: MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            x: 401234567,
            ..Default::default()
        });
        let f = frames(&encode(255, 190, 0, &item)).remove(0).unwrap();
        assert_eq!(f.raw_mission_item(), Some((4, 5004, 1)));
        assert_eq!(f.parse().unwrap(), item);
    }

    /// The raw offsets against the generated encoder: every field they read, given a value no
    /// other field has, comes back from a frame it wrote.
    #[test]
    #[allow(deprecated)]
    fn raw_offsets_match_the_dialect() {
        let long = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 1.0,
            param2: 2.0,
            param3: 3.0,
            param4: 4.0,
            param5: 5.0,
            param6: 6.0,
            param7: 7.0,
            command: MavCmd::MAV_CMD_GUIDED_CHANGE_SPEED,
            target_system: 8,
            target_component: 9,
            confirmation: 10,
        });
        let int = MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            param1: 1.0,
            param2: 2.0,
            param3: 3.0,
            param4: 4.0,
            x: -5,
            y: 6,
            z: 7.0,
            command: MavCmd::MAV_CMD_GUIDED_CHANGE_ALTITUDE,
            target_system: 8,
            target_component: 9,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            current: 1,
            autocontinue: 1,
        });
        for (m, command, x) in [(long, 43000, 5.0), (int, 43001, -5.0)] {
            let f = frames(&encode(1, 1, 0, &m)).remove(0).unwrap();
            assert_eq!(f.raw_command(), Some((command, 8, 9)));
            assert_eq!(f.raw_target(), Some((8, 9)));
            assert_eq!(
                f.raw_command_params(),
                Some([1.0, 2.0, 3.0, 4.0, x, 6.0, 7.0])
            );
            assert_eq!(f.raw_mission_item(), None);
        }
        let int_item = MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            seq: 11,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 12,
            target_component: 13,
            frame: MavFrame::MAV_FRAME_GLOBAL_INT,
            current: 1,
            autocontinue: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_RALLY,
            ..Default::default()
        });
        let item = MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
            seq: 11,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 12,
            target_component: 13,
            frame: MavFrame::MAV_FRAME_GLOBAL,
            current: 1,
            autocontinue: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_RALLY,
            ..Default::default()
        });
        for m in [int_item, item] {
            let f = frames(&encode(1, 1, 0, &m)).remove(0).unwrap();
            assert_eq!(f.raw_mission_item(), Some((11, 16, 2)));
            assert_eq!(f.raw_target(), Some((12, 13)));
            assert_eq!(f.raw_command(), None);
        }
    }
}
