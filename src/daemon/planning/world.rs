//! What the daemon flies against, read from the autopilot's stores: the target (the mission's
//! last NAV_WAYPOINT) and the threats (the fence's CIRCLE_EXCLUSION items, whose radius is a hard
//! keep-out), in the local north/east frame of the configured geodetic origin.
//!
//! Pure: items in, a world or a clear error out.

use cotiming_core::geom::V2;
use cotiming_mav::dialect::cotiming::{MISSION_ITEM_INT_DATA, MavCmd, MavFrame};
use cotiming_mav::fence::{MAX_INCLUSION_RADIUS_M, MAX_KEEP_OUT_RADIUS_M};
use cotiming_mav::geodesy::{Geodetic, LocalFrame};

/// The mission's target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// Item sequence number in the mission.
    pub seq: u16,
    pub pos: V2,
    /// Altitude as the item gives it, and its frame (for GUIDED_CHANGE_ALTITUDE).
    pub alt: f64,
    pub alt_frame: MavFrame,
    /// Acceptance radius (m): the item's param2, or the COOP_ACC_RAD default.
    pub radius: f64,
}

/// Target and threats.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    pub target: Target,
    /// Threat sites (the WPP's Voronoi generators).
    pub threats: Vec<V2>,
    /// Keep-out discs `(centre, radius)`, one per threat.
    pub keep_out: Vec<(V2, f64)>,
    /// The operating area: the bounding box of the fence's inclusion zones (polygon vertices
    /// and circles), if it has any; paths never leave it.
    pub area: Option<cotiming_core::geom::Rect>,
    /// Items read but not used (other fence kinds, ...), to say so once.
    pub ignored: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    #[error("mission has no NAV_WAYPOINT to use as the target")]
    NoTarget,
    #[error("mission item {seq}: {why}")]
    BadMissionItem { seq: u16, why: String },
    #[error("fence item {seq}: {why}")]
    BadFenceItem { seq: u16, why: String },
    #[error("the target is outside the fence's inclusion zone")]
    TargetOutsideArea,
    #[error(
        "fence item {seq} encloses the target ({distance:.0} m from its centre, radius {radius:.0} m)"
    )]
    TargetInKeepOut {
        seq: u16,
        distance: f64,
        radius: f64,
    },
}

fn position(frame: &LocalFrame, it: &MISSION_ITEM_INT_DATA) -> Result<V2, String> {
    local(frame, it.x, it.y)
}

/// North, east (m) of a position in degE7 (as mission items and threat reports carry it), at
/// the origin's altitude; an error for (0, 0) or a point more than 1000 km away.
pub fn local(frame: &LocalFrame, lat_e7: i32, lon_e7: i32) -> Result<V2, String> {
    let (lat, lon) = (lat_e7 as f64 * 1e-7, lon_e7 as f64 * 1e-7);
    if lat_e7 == 0 && lon_e7 == 0 {
        return Err("has no position (latitude and longitude are 0)".into());
    }
    let g = Geodetic::new(lat, lon, frame.origin().alt_m).map_err(|e| e.to_string())?;
    let [n, e, _] = frame.to_ned(&g);
    if !(n.abs() < 1e6 && e.abs() < 1e6) {
        return Err(format!(
            "is {:.0} km from the origin",
            (n * n + e * e).sqrt() / 1e3
        ));
    }
    Ok(V2::new(n, e))
}

/// The world from the downloaded mission and fence. `skip_home`: seq 0 of the mission is the
/// home position (ArduPilot), not a waypoint.
pub fn build(
    frame: &LocalFrame,
    mission: &[MISSION_ITEM_INT_DATA],
    fence: &[MISSION_ITEM_INT_DATA],
    skip_home: bool,
    default_radius: f64,
) -> Result<World, WorldError> {
    let first = usize::from(skip_home);
    let it = mission
        .iter()
        .skip(first)
        .rev()
        .find(|it| it.command == MavCmd::MAV_CMD_NAV_WAYPOINT)
        .ok_or(WorldError::NoTarget)?;
    let bad = |why: String| WorldError::BadMissionItem { seq: it.seq, why };
    let pos = position(frame, it).map_err(bad)?;
    #[allow(deprecated)] // the _INT frames are what mission items use on the wire
    let alt_frame = match it.frame {
        MavFrame::MAV_FRAME_GLOBAL | MavFrame::MAV_FRAME_GLOBAL_INT => MavFrame::MAV_FRAME_GLOBAL,
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT => {
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
        }
        f => return Err(bad(format!("frame {f:?} is not a global frame"))),
    };
    let alt = it.z as f64;
    if !(alt.is_finite() && alt > 0.0 && alt < 20_000.0) {
        return Err(bad(format!("altitude {alt} m is not a flying altitude")));
    }
    let p2 = it.param2 as f64;
    let radius = if p2.is_finite() && p2 > 0.0 {
        p2
    } else {
        default_radius
    };
    let target = Target {
        seq: it.seq,
        pos,
        alt,
        alt_frame,
        radius,
    };
    let mut threats = Vec::new();
    let mut keep_out = Vec::new();
    let mut ignored = Vec::new();
    let mut inclusion: Vec<V2> = Vec::new();
    for f in fence {
        let bad = |why: String| WorldError::BadFenceItem { seq: f.seq, why };
        match f.command {
            MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION => {}
            MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION => {
                inclusion.push(position(frame, f).map_err(bad)?);
                continue;
            }
            MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION => {
                let c = position(frame, f).map_err(bad)?;
                let r = f.param1 as f64;
                if !(r.is_finite() && r > 0.0 && r < MAX_INCLUSION_RADIUS_M) {
                    return Err(bad(format!("radius {r} m")));
                }
                inclusion.push(c - V2::new(r, r));
                inclusion.push(c + V2::new(r, r));
                continue;
            }
            c => {
                ignored.push(format!("fence item {} ({c:?}) is not used", f.seq));
                continue;
            }
        }
        let c = position(frame, f).map_err(bad)?;
        let r = f.param1 as f64;
        if !(0.0..MAX_KEEP_OUT_RADIUS_M).contains(&r) {
            return Err(bad(format!("radius {r} m")));
        }
        let distance = (c - pos).norm();
        if distance <= r {
            return Err(WorldError::TargetInKeepOut {
                seq: f.seq,
                distance,
                radius: r,
            });
        }
        threats.push(c);
        keep_out.push((c, r));
    }
    let area = cotiming_core::geom::Rect::bounding(inclusion.iter().copied());
    if let Some(a) = area {
        if !a.contains(pos) {
            return Err(WorldError::TargetOutsideArea);
        }
    }
    Ok(World {
        target,
        threats,
        keep_out,
        area,
        ignored,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A plain world for other modules' tests: a target 2 km north-east, three threats.
    pub fn world() -> World {
        let threats = [
            V2::new(600.0, 900.0),
            V2::new(1300.0, 700.0),
            V2::new(1000.0, 1500.0),
        ];
        World {
            target: Target {
                seq: 1,
                pos: V2::new(2000.0, 1500.0),
                alt: 100.0,
                alt_frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                radius: 30.0,
            },
            threats: threats.to_vec(),
            keep_out: threats.iter().map(|&h| (h, 60.0)).collect(),
            area: None,
            ignored: Vec::new(),
        }
    }

    fn frame() -> LocalFrame {
        LocalFrame::new(Geodetic::new(40.0, -111.0, 1400.0).unwrap())
    }

    #[allow(deprecated)] // mission items are sent in the _INT frames
    fn item(seq: u16, command: MavCmd, lat: f64, lon: f64, p1: f32) -> MISSION_ITEM_INT_DATA {
        MISSION_ITEM_INT_DATA {
            seq,
            command,
            x: (lat * 1e7).round() as i32,
            y: (lon * 1e7).round() as i32,
            z: 100.0,
            param1: p1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            ..Default::default()
        }
    }

    #[test]
    fn target_is_the_last_waypoint_after_home_and_circles_are_threats() {
        let f = frame();
        let wp = MavCmd::MAV_CMD_NAV_WAYPOINT;
        let mission = [
            item(0, wp, 40.0, -111.0, 0.0),
            item(1, wp, 40.01, -111.0, 0.0),
            item(2, MavCmd::MAV_CMD_DO_CHANGE_SPEED, 0.0, 0.0, 0.0),
            item(3, wp, 40.02, -110.99, 0.0),
        ];
        let circle = MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION;
        let fence = [
            item(0, circle, 40.01, -110.995, 150.0),
            item(1, MavCmd::MAV_CMD_NAV_FENCE_RETURN_POINT, 40.0, -111.0, 0.0),
        ];
        let w = build(&f, &mission, &fence, true, 30.0).unwrap();
        assert_eq!(w.target.seq, 3);
        // 0.02 deg of latitude at 40 N is 2221 m (WGS-84 meridian arc), to the metre.
        assert!((w.target.pos.x - 2221.0).abs() < 2.0, "{:?}", w.target.pos);
        assert_eq!(w.keep_out.len(), 1);
        assert_eq!(w.keep_out[0].1, 150.0);
        assert_eq!(w.ignored.len(), 1);
        // Only home: no target.
        assert_eq!(
            build(&f, &mission[..1], &[], true, 30.0),
            Err(WorldError::NoTarget)
        );
        // A circle round the target.
        let around = [item(0, circle, 40.02, -110.99, 100.0)];
        assert!(matches!(
            build(&f, &mission, &around, true, 30.0),
            Err(WorldError::TargetInKeepOut { seq: 0, .. })
        ));
        // NaN radius, NaN altitude.
        let nan = [item(0, circle, 40.01, -110.995, f32::NAN)];
        assert!(build(&f, &mission, &nan, true, 30.0).is_err());
        let mut m = mission;
        m[3].z = f32::NAN;
        assert!(matches!(
            build(&f, &m, &[], true, 30.0),
            Err(WorldError::BadMissionItem { seq: 3, .. })
        ));
    }
}
