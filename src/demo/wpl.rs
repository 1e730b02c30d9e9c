//! Waypoint files in the QGroundControl plain-text format (`QGC WPL 110`, as MAVProxy's
//! `wp save` and `fence save` write them): one item per line, tab or space separated,
//! `seq current frame command p1 p2 p3 p4 x y z autocontinue`, `x`/`y` in degrees for global
//! frames. The demo uploads the bundled team's mission and fence from them by the mission
//! protocol, as a ground station would.
//!
//! Pure: text in, items or an error naming `file:line` out.

use num_traits::FromPrimitive;

use cotiming_mav::dialect::cotiming::{MISSION_ITEM_INT_DATA, MavCmd, MavFrame, MavMissionType};

/// A line of a waypoint file that cannot be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {why}")]
pub struct WplError {
    pub file: String,
    pub line: usize,
    pub why: String,
}

/// Frames whose `x`/`y` are latitude/longitude (sent as degrees x 1e7 in MISSION_ITEM_INT).
/// The `_INT` frames are deprecated but still found in files written by older tools.
#[allow(deprecated)]
fn is_global(frame: MavFrame) -> bool {
    matches!(
        frame,
        MavFrame::MAV_FRAME_GLOBAL
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT
            | MavFrame::MAV_FRAME_GLOBAL_INT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
    )
}

/// The items of a `QGC WPL 110` file, numbered in order, for the store `kind`. Items are
/// addressed to no one (`target_system` 0); the uploader fills the target in.
pub fn parse(
    text: &str,
    file: &str,
    kind: MavMissionType,
) -> Result<Vec<MISSION_ITEM_INT_DATA>, WplError> {
    let err = |line: usize, why: String| WplError {
        file: file.to_string(),
        line,
        why,
    };
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim()));
    match lines.next() {
        Some((_, "QGC WPL 110")) => {}
        Some((n, l)) => return Err(err(n, format!("expected \"QGC WPL 110\", found {l:?}"))),
        None => return Err(err(1, "empty file, expected \"QGC WPL 110\"".into())),
    }
    let mut items = Vec::new();
    for (n, l) in lines {
        if l.is_empty() {
            continue;
        }
        let f: Vec<&str> = l.split_whitespace().collect();
        if f.len() != 12 {
            return Err(err(n, format!("{} fields, expected 12", f.len())));
        }
        let int = |k: usize, what: &str| -> Result<u32, WplError> {
            f[k].parse::<u32>()
                .map_err(|_| err(n, format!("{what} {:?} is not a whole number", f[k])))
        };
        let num = |k: usize| -> Result<f64, WplError> {
            match f[k].parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(err(
                    n,
                    format!("field {} {:?} is not a finite number", k + 1, f[k]),
                )),
            }
        };
        let seq = int(0, "sequence number")?;
        if seq as usize != items.len() {
            return Err(err(
                n,
                format!("sequence number {seq}, expected {}", items.len()),
            ));
        }
        let frame = MavFrame::from_u32(int(2, "frame")?)
            .ok_or_else(|| err(n, format!("unknown frame {}", f[2])))?;
        let command = MavCmd::from_u32(int(3, "command")?)
            .ok_or_else(|| err(n, format!("unknown command {}", f[3])))?;
        let (x, y) = (num(8)?, num(9)?);
        let (x, y) = if is_global(frame) {
            if x.abs() > 90.0 || y.abs() > 180.0 {
                return Err(err(
                    n,
                    format!("latitude {x} or longitude {y} out of range"),
                ));
            }
            ((x * 1e7).round() as i32, (y * 1e7).round() as i32)
        } else {
            (x.round() as i32, y.round() as i32)
        };
        let flag = |k: usize, what: &str| -> Result<u8, WplError> {
            match int(k, what)? {
                v @ (0 | 1) => Ok(v as u8),
                v => Err(err(n, format!("{what} {v}, expected 0 or 1"))),
            }
        };
        items.push(MISSION_ITEM_INT_DATA {
            seq: seq as u16,
            current: flag(1, "current")?,
            frame,
            command,
            param1: num(4)? as f32,
            param2: num(5)? as f32,
            param3: num(6)? as f32,
            param4: num(7)? as f32,
            x,
            y,
            z: num(10)? as f32,
            autocontinue: flag(11, "autocontinue")?,
            mission_type: kind,
            ..Default::default()
        });
        if items.len() > usize::from(u16::MAX) {
            return Err(err(n, "more items than a mission can hold".into()));
        }
    }
    Ok(items)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MISSION: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;

    /// The bundled team files read as MAVProxy writes them: home and the target; the fence's
    /// inclusion polygon and its 33 threat circles.
    #[test]
    fn the_bundled_team_files_parse() {
        let m = parse(
            include_str!("../../configs/team/mission1.txt"),
            "mission1.txt",
            MISSION,
        )
        .unwrap();
        assert_eq!(m.len(), 2);
        assert_eq!(m[1].command, MavCmd::MAV_CMD_NAV_WAYPOINT);
        assert_eq!(m[1].x, 402_752_066);
        assert_eq!(m[1].y, -1_116_079_525);
        assert_eq!(m[1].z, 100.0);
        assert_eq!(m[1].param2, 30.0);
        let f = parse(
            include_str!("../../configs/team/fence.txt"),
            "fence.txt",
            MavMissionType::MAV_MISSION_TYPE_FENCE,
        )
        .unwrap();
        let circles = f
            .iter()
            .filter(|i| i.command == MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION)
            .count();
        assert_eq!((f.len(), circles), (37, 33));
        assert!(
            f.iter()
                .all(|i| i.mission_type == MavMissionType::MAV_MISSION_TYPE_FENCE)
        );
    }

    /// Every malformed line is refused with its line number, never parsed into something else.
    #[test]
    fn bad_lines_name_their_line() {
        let ok = "0\t1\t0\t16\t0\t0\t0\t0\t40.0\t-111.0\t100\t1";
        let cases = [
            ("QGC WPL 100\n", 1, "expected"),
            ("", 1, "empty"),
            ("QGC WPL 110\n0\t1\t0\t16\n", 2, "4 fields"),
            (
                "QGC WPL 110\n1\t1\t0\t16\t0\t0\t0\t0\t40\t-111\t100\t1\n",
                2,
                "sequence",
            ),
            (
                "QGC WPL 110\n0\t1\t0\t99999\t0\t0\t0\t0\t40\t-111\t100\t1\n",
                2,
                "unknown command",
            ),
            (
                "QGC WPL 110\n0\t1\t77\t16\t0\t0\t0\t0\t40\t-111\t100\t1\n",
                2,
                "unknown frame",
            ),
            (
                "QGC WPL 110\n0\t1\t0\t16\tnan\t0\t0\t0\t40\t-111\t100\t1\n",
                2,
                "finite",
            ),
            (
                "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t95\t-111\t100\t1\n",
                2,
                "out of range",
            ),
            (
                "QGC WPL 110\n0\t2\t0\t16\t0\t0\t0\t0\t40\t-111\t100\t1\n",
                2,
                "current 2",
            ),
            (
                "QGC WPL 110\n0\t-1\t0\t16\t0\t0\t0\t0\t40\t-111\t100\t1\n",
                2,
                "whole number",
            ),
        ];
        for (text, line, why) in cases {
            let e = parse(text, "f.txt", MISSION).unwrap_err();
            assert_eq!(e.line, line, "{text:?}: {e}");
            assert!(e.to_string().starts_with(&format!("f.txt:{line}: ")), "{e}");
            assert!(e.why.contains(why), "{text:?}: {e}");
        }
        let two = format!("QGC WPL 110\n{ok}\n\n{}\n", ok.replacen('0', "1", 1));
        assert_eq!(parse(&two, "f.txt", MISSION).unwrap().len(), 2);
    }
}
