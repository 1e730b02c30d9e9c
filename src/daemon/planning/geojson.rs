//! The planned trajectory as GeoJSON (RFC 7946: longitude, latitude), for a GCS or a report:
//! the smoothed path sampled every second, the waypoint route, every candidate route of the
//! coordination function (cost order, with its length and exposure), the target and the
//! keep-outs.

use serde_json::{Value, json};

use crate::daemon::planning::Plan;
use crate::daemon::planning::world::World;
use cotiming_core::geom::V2;
use cotiming_mav::geodesy::LocalFrame;

fn lonlat(frame: &LocalFrame, p: V2) -> Value {
    let g = frame.to_geodetic([p.x, p.y, 0.0]);
    json!([g.lon_deg, g.lat_deg])
}

pub fn plan_geojson(frame: &LocalFrame, plan: &Plan, plan_id: u16, world: &World) -> String {
    let path = &plan.path;
    let n = path.duration().ceil().max(1.0) as usize;
    let track: Vec<Value> = (0..=n)
        .map(|k| lonlat(frame, path.sample((k as f64).min(path.duration())).pos))
        .collect();
    let route: Vec<Value> = plan.waypoints.iter().map(|&p| lonlat(frame, p)).collect();
    let mut features = vec![
        json!({"type": "Feature", "geometry": {"type": "LineString", "coordinates": track},
            "properties": {"kind": "trajectory", "plan_id": plan_id, "t0_unix_s": plan.t0,
                "arrival_unix_s": plan.arrival, "ts_unix_s": plan.ts, "speed_mps": plan.speed,
                "length_m": plan.length, "cost": plan.cost, "path_index": plan.piece,
                "exposure": plan.candidates.get(plan.piece).map(|c| c.exposure),
                "team_mission": plan.mission, "round": plan.round}}),
        json!({"type": "Feature", "geometry": {"type": "LineString", "coordinates": route},
            "properties": {"kind": "route"}}),
        json!({"type": "Feature", "geometry": {"type": "Point",
            "coordinates": lonlat(frame, world.target.pos)},
            "properties": {"kind": "target", "acceptance_radius_m": world.target.radius}}),
    ];
    for (index, c) in plan.candidates.iter().enumerate() {
        let route: Vec<Value> = c
            .route
            .waypoints()
            .iter()
            .map(|&p| lonlat(frame, p))
            .collect();
        features.push(json!({"type": "Feature", "geometry": {"type": "LineString",
            "coordinates": route}, "properties": {"kind": "candidate", "index": index,
            "length_m": c.length, "exposure": c.exposure, "chosen": index == plan.piece}}));
    }
    for &(c, r) in &world.keep_out {
        let ring: Vec<Value> = (0..=36)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 36.0;
                lonlat(frame, c + V2::new(a.cos(), a.sin()) * r)
            })
            .collect();
        features.push(json!({"type": "Feature", "geometry": {"type": "Polygon",
            "coordinates": [ring]}, "properties": {"kind": "keep_out", "radius_m": r}}));
    }
    json!({"type": "FeatureCollection", "features": features}).to_string()
}
