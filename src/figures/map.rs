//! The map of a planned scenario (`cotiming plan --svg`). Map axes are east (x) and north (y)
//! in metres, one metre the same length on both, so turns look like the circles they are.

use plotters::prelude::*;

use super::{FigureError, err, legend, uav_colour};
use crate::offline::plan::TeamPlan;
use cotiming_core::geom::{Rect, V2};
use cotiming_core::wpp::Planner;

/// Seconds between the points drawn along a smoothed path (its arcs are sampled exactly).
const PATH_STEP_S: f64 = 1.0;

/// Width of the map figure in pixels; the height follows the area's aspect.
const MAP_WIDTH: u32 = 900;

/// A point of the local frame on the map: (east, north).
fn en(p: V2) -> (f64, f64) {
    (p.y, p.x)
}

/// One UAV on the map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapUav {
    /// System id, for the legend.
    pub id: u32,
    /// Its candidate routes (waypoint polylines), drawn thin.
    pub candidates: Vec<Vec<V2>>,
    /// The chosen path as smoothed (sampled densely enough to show its arcs), drawn thick.
    pub planned: Vec<V2>,
    /// The track flown, if it flew (drawn thin and dark over the plan).
    pub flown: Vec<V2>,
    pub start: V2,
    pub target: V2,
    /// The legend's text for its path.
    pub label: String,
}

/// The picture of a scenario: the operating area, the threats and the Voronoi graph of the
/// threat field clipped to the area (as the planner builds it before joining starts and
/// targets), each UAV's candidate routes (thin), its chosen path as smoothed (thick) and the
/// track it flew (thin, dark), starts and targets marked. `title` heads it.
pub fn map_svg(
    area: Rect,
    threats: &[V2],
    uavs: &[MapUav],
    title: &str,
) -> Result<String, FigureError> {
    // The Voronoi graph; a field the planner refuses is drawn without it.
    let graph: Vec<(V2, V2)> = match Planner::new(threats, area) {
        Ok(p) => {
            let g = p.graph();
            let v = g.vertices();
            g.edges()
                .iter()
                .map(|&[a, b]| (v[a as usize], v[b as usize]))
                .collect()
        }
        Err(_) => Vec::new(),
    };
    let (w, h) = map_size(area);
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(area.min.y..area.max.y, area.min.x..area.max.x)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("east (m)")
            .y_desc("north (m)")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .draw()
            .map_err(err)?;
        let grey = RGBColor(190, 190, 190);
        chart
            .draw_series(
                graph
                    .iter()
                    .map(|&(a, b)| PathElement::new(vec![en(a), en(b)], grey.stroke_width(1))),
            )
            .map_err(err)?
            .label("Voronoi graph")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], grey));
        let red = RGBColor(200, 30, 30);
        chart
            .draw_series(threats.iter().map(|&t| Circle::new(en(t), 3, red.filled())))
            .map_err(err)?
            .label("threat")
            .legend(move |(x, y)| Circle::new((x + 8, y), 3, red.filled()));
        // Every candidate first, so that the chosen paths are drawn over all of them.
        for (i, u) in uavs.iter().enumerate() {
            let thin = uav_colour(i).mix(0.35).stroke_width(1);
            for c in &u.candidates {
                let pts: Vec<(f64, f64)> = c.iter().map(|&p| en(p)).collect();
                chart
                    .draw_series(std::iter::once(PathElement::new(pts, thin)))
                    .map_err(err)?;
            }
        }
        let n = uavs.len();
        for (i, u) in uavs.iter().enumerate() {
            let colour = uav_colour(i);
            // Narrower for each later UAV, so paths the team shares show every colour.
            let width = 2 + 2 * (n - 1 - i).min(4) as u32;
            let planned: Vec<(f64, f64)> = u.planned.iter().map(|&p| en(p)).collect();
            chart
                .draw_series(std::iter::once(PathElement::new(
                    planned,
                    colour.stroke_width(width),
                )))
                .map_err(err)?
                .label(u.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(3))
                });
            chart
                .draw_series([
                    Circle::new(en(u.start), 5, colour.filled()).into_dyn(),
                    Cross::new(en(u.target), 6, colour.stroke_width(2)).into_dyn(),
                ])
                .map_err(err)?;
        }
        let dark = RGBColor(40, 40, 40);
        if uavs.iter().any(|u| u.flown.len() > 1) {
            for u in uavs {
                let flown: Vec<(f64, f64)> = u.flown.iter().map(|&p| en(p)).collect();
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        flown,
                        dark.stroke_width(1),
                    )))
                    .map_err(err)?;
            }
            chart
                .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
                .map_err(err)?
                .label("flown (telemetry)")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], dark));
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        root.present().map_err(err)?;
    }
    Ok(out)
}

/// The picture of a planned scenario ([`map_svg`] of its plan: nothing flown yet).
pub fn plan_svg(threats: &[V2], plan: &TeamPlan, title: &str) -> Result<String, FigureError> {
    let uavs: Vec<MapUav> = plan
        .uavs
        .iter()
        .map(|u| {
            let n = (u.path.duration() / PATH_STEP_S).ceil().max(1.0) as usize;
            MapUav {
                id: u32::from(u.spec.id),
                candidates: u
                    .candidates
                    .iter()
                    .map(|c| c.route.waypoints().to_vec())
                    .collect(),
                planned: (0..=n)
                    .map(|k| u.path.sample(u.path.duration() * k as f64 / n as f64).pos)
                    .collect(),
                flown: Vec::new(),
                start: u.spec.vehicle.start,
                target: u.spec.vehicle.target,
                label: format!(
                    "UAV {}: candidate {} at {:.1} m/s, arrives {:.1} s",
                    u.spec.id,
                    u.assignment.piece + 1,
                    u.speed,
                    u.assignment.arrival
                ),
            }
        })
        .collect();
    map_svg(plan.area, threats, &uavs, title)
}

/// Pixel size of a map of `area`: [`MAP_WIDTH`] wide, as tall as the area's aspect needs
/// (clamped so a long, thin area stays legible), plus the axes' margins.
fn map_size(area: Rect) -> (u32, u32) {
    let east = (area.max.y - area.min.y).max(1.0);
    let north = (area.max.x - area.min.x).max(1.0);
    let plot_w = f64::from(MAP_WIDTH - 80);
    let plot_h = (plot_w * north / east).clamp(200.0, 2000.0);
    (MAP_WIDTH, plot_h as u32 + 80)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::xml_elements;
    use crate::offline::plan::plan_team;
    use crate::offline::scenario::Scenario;

    /// The bundled simultaneous mission drawn: well-formed SVG whose root is `svg`, with a
    /// polyline for every graph edge, candidate and chosen path, a circle for every threat and
    /// start, and the legend's text.
    #[test]
    fn the_plan_figure_is_valid_svg_with_every_element() {
        let file = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/configs/scenarios/simultaneous.toml"
        );
        let sc = Scenario::load(std::path::Path::new(file)).unwrap();
        let plan = plan_team(&sc).unwrap();
        let svg = plan_svg(&sc.threats, &plan, "simultaneous").unwrap();
        let names = xml_elements(&svg);
        assert_eq!(names.first().map(String::as_str), Some("svg"));
        let count = |n: &str| names.iter().filter(|x| x.as_str() == n).count();
        let edges = Planner::new(&sc.threats, plan.area)
            .unwrap()
            .graph()
            .edges()
            .len();
        let candidates: usize = plan.uavs.iter().map(|u| u.candidates.len()).sum();
        let polylines = count("polyline");
        // Graph edges, candidates and chosen paths, the crosses' strokes and the legend's
        // swatches are all polylines.
        assert!(
            polylines >= edges + candidates + plan.uavs.len(),
            "{polylines} polylines for {edges} edges, {candidates} candidates"
        );
        assert!(count("circle") >= sc.threats.len() + plan.uavs.len());
        for u in &plan.uavs {
            assert!(svg.contains(&format!("UAV {}: candidate", u.spec.id)));
        }
        assert!(svg.contains("Voronoi graph") && svg.contains("east (m)"));
    }

    /// A flown map from plain data: the flown tracks are drawn (one polyline each) and named
    /// in the legend; a UAV with nothing flown and no candidates still draws.
    #[test]
    fn a_flown_map_draws_the_tracks() {
        let area = Rect {
            min: V2::new(0.0, 0.0),
            max: V2::new(1000.0, 2000.0),
        };
        let threats = [
            V2::new(300.0, 500.0),
            V2::new(700.0, 1500.0),
            V2::new(500.0, 1000.0),
        ];
        let line = |a: V2, b: V2| {
            (0..=10)
                .map(|k| a + (b - a) * (f64::from(k) / 10.0))
                .collect::<Vec<V2>>()
        };
        let uav = |id: u32, flown: Vec<V2>| MapUav {
            id,
            candidates: vec![vec![V2::new(100.0, 100.0), V2::new(900.0, 1900.0)]],
            planned: line(V2::new(100.0, 100.0), V2::new(900.0, 1900.0)),
            flown,
            start: V2::new(100.0, 100.0),
            target: V2::new(900.0, 1900.0),
            label: format!("UAV {id}: flown"),
        };
        let svg = map_svg(
            area,
            &threats,
            &[
                uav(1, line(V2::new(90.0, 100.0), V2::new(900.0, 1910.0))),
                uav(2, Vec::new()),
            ],
            "flown",
        )
        .unwrap();
        assert!(svg.contains("flown (telemetry)") && svg.contains("UAV 2: flown"));
        let names = xml_elements(&svg);
        assert_eq!(names.first().map(String::as_str), Some("svg"));
        let bare = map_svg(area, &threats, &[uav(1, Vec::new())], "planned").unwrap();
        assert!(!bare.contains("flown (telemetry)"));
        assert!(
            names.iter().filter(|n| *n == "polyline").count()
                > xml_elements(&bare)
                    .iter()
                    .filter(|n| *n == "polyline")
                    .count()
        );
    }

    /// Map sizes follow the area's aspect, within bounds.
    #[test]
    fn maps_keep_the_aspect_within_bounds() {
        let r = |n: f64, e: f64| Rect {
            min: V2::new(0.0, 0.0),
            max: V2::new(n, e),
        };
        assert_eq!(map_size(r(5000.0, 5000.0)), (900, 900));
        assert_eq!(map_size(r(1.0, 5000.0)), (900, 280));
        assert_eq!(map_size(r(1e6, 1.0)), (900, 2080));
    }
}
