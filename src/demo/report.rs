//! The demo's report from what the ground station saw: per mission a table (agreed and
//! achieved arrivals, errors, path length and exposure, team-link traffic), the figures (map
//! with the Voronoi graph, candidates, plans and tracks; range to target; coordination
//! functions), GeoJSON of threats, routes and tracks, and the whole as JSON and one
//! self-contained HTML page.
//!
//! Pure: the flown missions in, documents out (the shell writes them).

use serde::Serialize;
use serde_json::{Value, json};

use super::ground::{Member, closest_approach};
use super::teamlink::TeamLink;
use crate::daemon::planning::world::World;
use crate::figures::{self, CfPanel, FigureError, MapUav, RangeSeries};
use cotiming_core::geom::V2;
use cotiming_mav::geodesy::{Geodetic, LocalFrame};

/// How far an achieved arrival may be from the agreed one (s): the README's claim, which the
/// end-to-end test holds the report to.
pub const ARRIVAL_TOLERANCE_S: f64 = 1.0;
/// Closest approach to the target that counts as reaching it (m).
pub const REACH_M: f64 = 30.0;

/// One mission as flown, with everything the report needs.
pub struct Flown<'a> {
    pub name: &'a str,
    pub frame: LocalFrame,
    /// Each UAV's world as its daemon builds it from the uploaded items.
    pub worlds: Vec<World>,
    pub vehicles: &'a [Member],
    pub link: &'a TeamLink,
    /// Each daemon's last plan as it wrote it (GeoJSON), if it did.
    pub plans: Vec<Option<Value>>,
    pub delta: Vec<f64>,
    pub tau: Vec<f64>,
    /// Wall time of the flight (s): start to the last arrival.
    pub wall_s: f64,
    /// Why the run ended early, if it did.
    pub failure: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct UavReport {
    pub id: u8,
    pub delta_s: f64,
    pub tau_s: f64,
    /// Its window, seconds after Ts.
    pub window_s: [f64; 2],
    /// The agreed arrival, seconds after Ts; inside the window by the decision (1 ms).
    pub agreed_s: Option<f64>,
    pub agreed_in_window: bool,
    /// The arrival measured from the telemetry (closest approach to the target), after Ts.
    pub achieved_s: Option<f64>,
    pub error_s: Option<f64>,
    pub closest_m: Option<f64>,
    /// The daemon's own measure of its arrival error (COOP_STATUS).
    pub daemon_error_s: Option<f64>,
    pub arrived: bool,
    pub length_m: Option<f64>,
    pub exposure: Option<f64>,
    pub cost: Option<f64>,
    pub path_index: Option<u8>,
    pub candidates: Option<u8>,
    pub plans: Option<u16>,
    pub team_frames: u64,
    pub team_bytes: u64,
    pub messages: Vec<String>,
    pub ok: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct MissionReport {
    pub name: String,
    pub ok: bool,
    pub failure: Option<String>,
    pub team_mission: Option<u32>,
    pub round: Option<u32>,
    pub ts_unix_s: Option<f64>,
    pub decision_cost: Option<f64>,
    /// The decision recomputed from the functions heard on the team link equals every vote
    /// heard on it (digest, Ts, cost): the agreement checked from the wire.
    pub votes_match: Option<bool>,
    pub wall_s: f64,
    pub team_frames: u64,
    pub team_bytes: u64,
    pub uavs: Vec<UavReport>,
}

/// The mission's report and its figures (`map.svg`, `range.svg`, `cf.svg`) and GeoJSON.
pub struct Built {
    pub report: MissionReport,
    pub figures: Vec<(&'static str, String)>,
    pub geojson: String,
}

fn to_local(frame: &LocalFrame, c: &Value) -> Option<V2> {
    let lon = c.get(0)?.as_f64()?;
    let lat = c.get(1)?.as_f64()?;
    let g = Geodetic::new(lat, lon, frame.origin().alt_m).ok()?;
    let n = frame.to_ned(&g);
    Some(V2::new(n[0], n[1]))
}

/// The line strings of a daemon's plan document of one `kind`, in the local frame, with
/// their properties.
fn lines(frame: &LocalFrame, doc: Option<&Value>, kind: &str) -> Vec<(Vec<V2>, Value)> {
    let Some(fs) = doc
        .and_then(|d| d.get("features"))
        .and_then(Value::as_array)
    else {
        return Vec::new();
    };
    fs.iter()
        .filter(|f| f.pointer("/properties/kind").and_then(Value::as_str) == Some(kind))
        .filter_map(|f| {
            let cs = f.pointer("/geometry/coordinates")?.as_array()?;
            let pts = cs.iter().filter_map(|c| to_local(frame, c)).collect();
            Some((pts, f.get("properties").cloned().unwrap_or(Value::Null)))
        })
        .collect()
}

/// The offset of a UAV's unix clock from its boot clock (s), from its status.
fn unix_minus_boot(v: &Member) -> Option<f64> {
    let s = v.status.as_ref()?;
    (s.arrival_unix_usec > 0)
        .then(|| s.arrival_unix_usec as f64 * 1e-6 - f64::from(s.arrival_boot_ms) * 1e-3)
}

pub fn build(f: &Flown) -> Result<Built, FigureError> {
    let status = |i: usize| f.vehicles.get(i).and_then(|v| v.status.as_ref());
    let s1 = status(0).filter(|s| s.round > 0);
    let ts = s1.map(|s| s.ts_unix_usec as f64 * 1e-6);
    let (mission, round) = (s1.map(|s| s.team_mission), s1.map(|s| s.round));
    let checked = mission.zip(round).and_then(|(m, r)| f.link.decision(m, r));
    let decision = checked.as_ref().map(|(d, _)| d);
    let mut uavs = Vec::new();
    for (i, v) in f.vehicles.iter().enumerate() {
        let s = v.status.as_ref();
        let (delta, tau) = (f.delta[i], f.tau[i]);
        let target = f.worlds[i].target.pos;
        let offset = unix_minus_boot(v);
        let agreed_unix = s
            .filter(|s| s.arrival_unix_usec > 0)
            .map(|s| s.arrival_unix_usec as f64 * 1e-6);
        let agreed_s = agreed_unix.zip(ts).map(|(a, t)| a - t);
        let closest = closest_approach(&v.track, target);
        let achieved_s = closest
            .zip(offset)
            .zip(ts)
            .map(|(((_, t), o), ts)| t + o - ts);
        let error_s = achieved_s.zip(agreed_s).map(|(a, b)| a - b);
        let arrived = s.is_some_and(|s| {
            s.state == cotiming_mav::dialect::cotiming::CoopState::COOP_STATE_ARRIVED
        });
        let agreed_in_window =
            agreed_s.is_some_and(|a| a >= delta - 1e-3 && a <= delta + tau + 1e-3);
        let closest_m = closest.map(|c| c.0);
        let traffic = f
            .link
            .traffic
            .get(&v.setup.sysid)
            .copied()
            .unwrap_or_default();
        let exposure = f.plans[i]
            .as_ref()
            .and_then(|d| lines(&f.frame, Some(d), "trajectory").into_iter().next())
            .and_then(|(_, p)| p.get("exposure").and_then(Value::as_f64));
        let ok = arrived
            && agreed_in_window
            && error_s.is_some_and(|e| e.abs() <= ARRIVAL_TOLERANCE_S)
            && closest_m.is_some_and(|d| d <= REACH_M);
        uavs.push(UavReport {
            id: v.setup.sysid,
            delta_s: delta,
            tau_s: tau,
            window_s: [delta, delta + tau],
            agreed_s,
            agreed_in_window,
            achieved_s,
            error_s,
            closest_m,
            daemon_error_s: s
                .map(|s| f64::from(s.arrival_error))
                .filter(|e| e.is_finite()),
            arrived,
            length_m: s.map(|s| f64::from(s.length)),
            exposure,
            cost: s.map(|s| f64::from(s.cost)),
            path_index: s.map(|s| s.path_index),
            candidates: s.map(|s| s.candidates),
            plans: s.map(|s| s.plan_id),
            team_frames: traffic.frames,
            team_bytes: traffic.bytes,
            messages: v
                .texts
                .iter()
                .map(|(t, m)| format!("{t:.1} s: {m}"))
                .collect(),
            ok,
        });
    }
    let report = MissionReport {
        name: f.name.to_string(),
        ok: f.failure.is_none()
            && !uavs.is_empty()
            && uavs.iter().all(|u| u.ok)
            && checked.as_ref().is_none_or(|(_, m)| *m),
        failure: f.failure.clone(),
        team_mission: mission,
        round,
        ts_unix_s: ts,
        decision_cost: decision.map(|d| d.cost),
        votes_match: checked.as_ref().map(|(_, ok)| *ok),
        wall_s: f.wall_s,
        team_frames: uavs.iter().map(|u| u.team_frames).sum(),
        team_bytes: uavs.iter().map(|u| u.team_bytes).sum(),
        uavs,
    };
    let figures = draw(f, ts, mission.zip(round), decision)?;
    Ok(Built {
        geojson: geojson(f),
        figures,
        report,
    })
}

/// The three figures, on a time axis from the earliest plan's time zero.
fn draw(
    f: &Flown,
    ts: Option<f64>,
    round: Option<(u32, u32)>,
    decision: Option<&cotiming_core::cm::Decision>,
) -> Result<Vec<(&'static str, String)>, FigureError> {
    let offsets: Vec<Option<f64>> = f.vehicles.iter().map(unix_minus_boot).collect();
    // Time zero of the figures (unix s): the earliest plan start of the flown round.
    let t_ref = f
        .vehicles
        .iter()
        .filter_map(|v| v.status.as_ref().filter(|s| s.t0_unix_usec > 0))
        .map(|s| s.t0_unix_usec as f64 * 1e-6)
        .fold(f64::INFINITY, f64::min);
    let t_ref = if t_ref.is_finite() { t_ref } else { 0.0 };
    let title = |what: &str| format!("{} (flown on cotiming-sitl): {what}", f.name);
    let mut map = Vec::new();
    let mut series = Vec::new();
    let mut panels = Vec::new();
    for (i, v) in f.vehicles.iter().enumerate() {
        let doc = f.plans[i].as_ref();
        let planned = lines(&f.frame, doc, "trajectory").into_iter().next();
        let candidates: Vec<Vec<V2>> = lines(&f.frame, doc, "candidate")
            .into_iter()
            .map(|c| c.0)
            .collect();
        let s = v.status.as_ref();
        let target = f.worlds[i].target.pos;
        let start = planned
            .as_ref()
            .and_then(|p| p.0.first().copied())
            .or_else(|| v.track.first().map(|x| x.pos))
            .unwrap_or(target);
        let agreed = s.map(|s| s.arrival_unix_usec as f64 * 1e-6 - t_ref);
        map.push(MapUav {
            id: u32::from(v.setup.sysid),
            candidates,
            planned: planned.map(|p| p.0).unwrap_or_default(),
            flown: v.track.iter().map(|x| x.pos).collect(),
            start,
            target,
            label: format!(
                "UAV {}: path {} of {}, {:.0} m, agreed arrival {:.1} s",
                v.setup.sysid,
                s.map_or(0, |s| s.path_index) + 1,
                s.map_or(0, |s| s.candidates),
                s.map_or(f64::NAN, |s| f64::from(s.length)),
                agreed.unwrap_or(f64::NAN)
            ),
        });
        if let Some(o) = offsets[i] {
            series.push(RangeSeries {
                id: u32::from(v.setup.sysid),
                samples: v
                    .track
                    .iter()
                    .map(|x| (x.t + o - t_ref, (x.pos - target).norm()))
                    .filter(|p| p.0 >= -5.0)
                    .collect(),
                agreed_arrival: agreed.unwrap_or(f64::NAN),
            });
        }
        let function = round.and_then(|(m, r)| f.link.function(m, r, v.setup.sysid));
        if let (Some(func), Some(ts), Some(s)) = (function, ts, s) {
            let t0 = func.t0_unix - t_ref;
            let arrival = s.arrival_unix_usec as f64 * 1e-6 - t_ref;
            let cost = decision
                .and_then(|d| d.members.iter().find(|a| a.id == u32::from(v.setup.sysid)))
                .and_then(|a| func.pieces.get(a.piece))
                .map_or(f64::from(s.cost), |p| p.cost(arrival - t0));
            let w0 = ts - t_ref + func.delta;
            panels.push(CfPanel {
                id: u32::from(v.setup.sysid),
                pieces: func.pieces,
                t0,
                window: (w0, w0 + func.tau),
                chosen: (arrival, cost),
            });
        }
    }
    let area = f
        .worlds
        .first()
        .and_then(|w| w.area)
        .unwrap_or_else(|| cotiming_core::geom::Rect {
            min: V2::new(0.0, 0.0),
            max: V2::new(5000.0, 5000.0),
        });
    let threats = f
        .worlds
        .first()
        .map(|w| w.threats.clone())
        .unwrap_or_default();
    let ts_fig = ts.map_or(f64::NAN, |t| t - t_ref);
    Ok(vec![
        (
            "map.svg",
            figures::map_svg(
                area,
                &threats,
                &map,
                &title("threats, Voronoi graph, candidates, plans and tracks"),
            )?,
        ),
        (
            "range.svg",
            figures::range_svg(&series, &title("range to target, agreed arrivals dashed"))?,
        ),
        (
            "cf.svg",
            figures::cf_svg(
                &panels,
                ts_fig,
                &title("coordination functions, Ts and the chosen points"),
            )?,
        ),
    ])
}

/// Threats (keep-out polygons), each UAV's chosen route and flown track, and the targets, as
/// one GeoJSON feature collection (RFC 7946), for QGIS or geojson.io.
fn geojson(f: &Flown) -> String {
    let ll = |p: V2| {
        let g = f.frame.to_geodetic([p.x, p.y, 0.0]);
        json!([g.lon_deg, g.lat_deg])
    };
    let mut features = Vec::new();
    if let Some(w) = f.worlds.first() {
        for (k, &(c, r)) in w.keep_out.iter().enumerate() {
            let ring: Vec<Value> = (0..=36)
                .map(|j| {
                    let a = f64::from(j) * std::f64::consts::TAU / 36.0;
                    ll(c + V2::new(a.cos(), a.sin()) * r)
                })
                .collect();
            features.push(json!({"type": "Feature", "geometry": {"type": "Polygon",
                "coordinates": [ring]}, "properties": {"kind": "threat", "index": k, "radius_m": r}}));
        }
    }
    for (i, v) in f.vehicles.iter().enumerate() {
        let id = v.setup.sysid;
        let route = lines(&f.frame, f.plans[i].as_ref(), "route")
            .into_iter()
            .next();
        if let Some((pts, _)) = route {
            features.push(json!({"type": "Feature", "geometry": {"type": "LineString",
                "coordinates": pts.iter().map(|&p| ll(p)).collect::<Vec<_>>()},
                "properties": {"kind": "route", "uav": id}}));
        }
        let track: Vec<Value> = v.track.iter().map(|x| ll(x.pos)).collect();
        if track.len() > 1 {
            features.push(json!({"type": "Feature", "geometry": {"type": "LineString",
                "coordinates": track}, "properties": {"kind": "track", "uav": id}}));
        }
        features.push(json!({"type": "Feature", "geometry": {"type": "Point",
            "coordinates": ll(f.worlds[i].target.pos)}, "properties": {"kind": "target", "uav": id}}));
    }
    json!({"type": "FeatureCollection", "features": features}).to_string()
}

fn opt(x: Option<f64>, digits: usize) -> String {
    x.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// The mission's table as text, one row per UAV (what the demo prints at the end).
pub fn table(r: &MissionReport) -> String {
    let mut out = format!(
        "{}: {}{}\n  UAV  window (s after Ts)  agreed   achieved   error  closest  length   exposure    cost  team frames/bytes\n",
        r.name,
        if r.ok {
            "every UAV arrived on time"
        } else {
            "NOT every UAV arrived on time"
        },
        r.failure
            .as_ref()
            .map_or(String::new(), |w| format!(" ({w})")),
    );
    for u in &r.uavs {
        out.push_str(&format!(
            "  {:>3}  {:>7.1} - {:<7.1}    {:>7}  {:>8}  {:>6}  {:>5} m  {:>5} m  {:>9}  {:>6}  {}/{}\n",
            u.id,
            u.window_s[0],
            u.window_s[1],
            opt(u.agreed_s, 2),
            opt(u.achieved_s, 2),
            u.error_s.map_or("-".into(), |e| format!("{e:+.2}")),
            opt(u.closest_m, 1),
            opt(u.length_m, 0),
            u.exposure.map_or("-".into(), |e| format!("{e:.3e}")),
            opt(u.cost, 3),
            u.team_frames,
            u.team_bytes,
        ));
    }
    out
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The self-contained report page: every mission's table and its figures inline.
pub fn html(reports: &[(MissionReport, Vec<(&'static str, String)>)], header: &str) -> String {
    let mut body = String::new();
    for (r, figs) in reports {
        body.push_str(&format!(
            "<section id=\"{n}\"><h2>{n}: {verdict}</h2>\n",
            n = esc(&r.name),
            verdict = if r.ok {
                "every UAV arrived on time"
            } else {
                "<span class=bad>not every UAV arrived on time</span>"
            }
        ));
        if let Some(w) = &r.failure {
            body.push_str(&format!("<p class=bad>{}</p>\n", esc(w)));
        }
        body.push_str(&format!(
            "<p>Team mission {}, round {}, team cost {} ({}); flown in {:.1} s of wall time; the team link carried {} frames, {} bytes (as a peer hears them).</p>\n",
            r.team_mission.map_or("-".into(), |m| m.to_string()),
            r.round.map_or("-".into(), |m| m.to_string()),
            opt(r.decision_cost, 4),
            match r.votes_match {
                Some(true) => "every vote heard is the decision recomputed from the wire",
                Some(false) => "<span class=bad>a vote heard differs from the decision recomputed from the wire</span>",
                None => "not recomputed: a function was not heard whole",
            },
            r.wall_s,
            r.team_frames,
            r.team_bytes
        ));
        body.push_str("<table><tr><th>UAV</th><th>window (s after Ts)</th><th>agreed (s after Ts)</th><th>achieved</th><th>error (s)</th><th>closest approach (m)</th><th>daemon's error (s)</th><th>path length (m)</th><th>exposure</th><th>cost</th><th>path</th><th>team frames</th><th>team bytes</th></tr>\n");
        for u in &r.uavs {
            body.push_str(&format!(
                "<tr class=\"{}\"><td>{}</td><td>{:.1} - {:.1}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{} of {}</td><td>{}</td><td>{}</td></tr>\n",
                if u.ok { "ok" } else { "bad" },
                u.id, u.window_s[0], u.window_s[1], opt(u.agreed_s, 2), opt(u.achieved_s, 2),
                u.error_s.map_or("-".into(), |e| format!("{e:+.2}")), opt(u.closest_m, 1),
                u.daemon_error_s.map_or("-".into(), |e| format!("{e:+.2}")), opt(u.length_m, 0),
                u.exposure.map_or("-".into(), |e| format!("{e:.3e}")), opt(u.cost, 3),
                u.path_index.map_or(0, |p| p + 1), u.candidates.unwrap_or(0), u.team_frames, u.team_bytes
            ));
        }
        body.push_str("</table>\n");
        for (name, svg) in figs {
            body.push_str(&format!(
                "<figure><a href=\"{m}/{name}\">{svg}</a></figure>\n",
                m = esc(&r.name)
            ));
        }
        let msgs: Vec<String> = r
            .uavs
            .iter()
            .flat_map(|u| {
                u.messages
                    .iter()
                    .map(move |m| format!("UAV {}: {}", u.id, esc(m)))
            })
            .collect();
        body.push_str(&format!(
            "<details><summary>Daemons' messages ({})</summary><pre>{}</pre></details></section>\n",
            msgs.len(),
            msgs.join("\n")
        ));
    }
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>cotiming demo report</title>\n<style>\nbody{{font-family:sans-serif;max-width:960px;margin:1em auto;padding:0 1em;color:#222}}\ntable{{border-collapse:collapse;font-size:0.85em;margin:0.5em 0}}\ntd,th{{border:1px solid #bbb;padding:2px 6px;text-align:right}}\ntr.bad td{{background:#fdd}}\n.bad{{color:#b00}}\nfigure{{margin:0.5em 0}}\nfigure svg{{max-width:100%;height:auto}}\n</style></head><body>\n<h1>cotiming demo: the paper's missions flown</h1>\n{header}\n{body}</body></html>\n"
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::demo::ground::{Fix, Ground};
    use crate::figures::xml_elements;
    use cotiming_mav::dialect::cotiming::{COOP_STATUS_DATA, CoopState};

    /// Two UAVs of the bundled tight mission made up by hand: UAV 1 passes its target at the
    /// agreed time, UAV 2 two seconds late. The report says exactly that, in the JSON data, the
    /// table and the page, and draws three well-formed figures.
    #[test]
    fn a_late_uav_is_reported_late() {
        let p = crate::demo::prepare("tight", crate::demo::SCENARIOS[1].1).unwrap();
        let mut g = Ground::new(p.frame, p.setups[..2].to_vec());
        let ts_unix = 1_800_000_000.0;
        let boot_to_unix = ts_unix - 100.0; // Ts is at boot 100 s
        for (i, v) in g.vehicles.iter_mut().enumerate() {
            let agreed_boot = 100.0 + p.delta[i];
            let passes = agreed_boot + 2.0 * i as f64;
            let target = p.worlds[i].target.pos;
            // Flying north at 20 m/s, passing 1 m east of the target at `passes`.
            v.track = (0..200)
                .map(|k| {
                    let t = passes - 50.0 + 0.5 * f64::from(k);
                    Fix {
                        t,
                        pos: target + V2::new(20.0 * (t - passes), 1.0),
                        alt: 100.0,
                        vel: V2::new(20.0, 0.0),
                    }
                })
                .collect();
            v.status = Some(COOP_STATUS_DATA {
                t0_unix_usec: ((boot_to_unix + 10.0) * 1e6) as u64,
                arrival_unix_usec: ((agreed_boot + boot_to_unix) * 1e6) as u64,
                arrival_boot_ms: (agreed_boot * 1e3) as u32,
                ts_unix_usec: (ts_unix * 1e6) as u64,
                state: CoopState::COOP_STATE_ARRIVED,
                length: 5000.0,
                round: 1,
                team_mission: 1,
                ..Default::default()
            });
            v.texts.push((1.0, "a <message> & more".into()));
        }
        let link = TeamLink::default();
        let flown = Flown {
            name: "tight",
            frame: p.frame,
            worlds: p.worlds[..2].to_vec(),
            vehicles: &g.vehicles,
            link: &link,
            plans: vec![None, None],
            delta: p.delta[..2].to_vec(),
            tau: p.tau[..2].to_vec(),
            wall_s: 3.0,
            failure: None,
        };
        let b = build(&flown).unwrap();
        let r = &b.report;
        assert!(!r.ok);
        let (u1, u2) = (&r.uavs[0], &r.uavs[1]);
        assert!(u1.ok && !u2.ok);
        assert!(u1.agreed_in_window && u2.agreed_in_window);
        assert!(
            (u1.agreed_s.unwrap() - 0.0).abs() < 1e-3,
            "{:?}",
            u1.agreed_s
        );
        assert!((u2.agreed_s.unwrap() - 40.0).abs() < 1e-3);
        assert!(u1.error_s.unwrap().abs() < 1e-3, "{:?}", u1.error_s);
        assert!((u2.error_s.unwrap() - 2.0).abs() < 1e-3, "{:?}", u2.error_s);
        assert!((u1.closest_m.unwrap() - 1.0).abs() < 1e-6);
        let text = table(r);
        assert!(
            text.starts_with("tight: NOT every UAV arrived on time"),
            "{text}"
        );
        assert!(text.contains("+2.00"), "{text}");
        let page = html(&[(r.clone(), b.figures.clone())], "<p>header</p>");
        assert!(page.contains("<tr class=\"bad\"><td>2</td>"));
        assert!(page.contains("a &lt;message&gt; &amp; more") && !page.contains("<message>"));
        assert_eq!(page.matches("<svg").count(), 3);
        let names: Vec<&str> = b.figures.iter().map(|f| f.0).collect();
        assert_eq!(names, ["map.svg", "range.svg", "cf.svg"]);
        for (name, svg) in &b.figures {
            assert_eq!(
                xml_elements(svg).first().map(String::as_str),
                Some("svg"),
                "{name}"
            );
        }
        let geo: Value = serde_json::from_str(&b.geojson).unwrap();
        let kinds: Vec<&str> = geo["features"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["properties"]["kind"].as_str().unwrap())
            .collect();
        assert_eq!(kinds.iter().filter(|k| **k == "threat").count(), 33);
        assert_eq!(kinds.iter().filter(|k| **k == "track").count(), 2);
    }
}
