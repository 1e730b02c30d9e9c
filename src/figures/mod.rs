//! Figures as SVG, drawn with plotters: the equivalents of the paper's figures.
//! - [`plan_svg`] (`map.rs`): the threat field with its Voronoi graph, every UAV's candidate
//!   paths and its chosen, smoothed path (figs. 7, 11, 14 and 15); `cotiming plan --svg`.
//! - [`range_svg`] (`timing.rs`): range to target against time with the agreed arrivals
//!   (fig. 12).
//! - [`cf_svg`] (`timing.rs`): every UAV's coordination function with the team's `Ts`, the
//!   windows and the chosen points (fig. 13).
//!
//! Each takes plain data, so the offline plan and a flown mission draw the same figures, and a
//! unit test draws each from fixed data.

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

mod map;
mod timing;

pub use map::{MapUav, map_svg, plan_svg};
pub use timing::{CfPanel, RangeSeries, cf_svg, range_svg};

/// The figures of an offline plan, by file name: the map (`map.svg`, [`plan_svg`]), the planned
/// range to target of every UAV against time (`range.svg`, sampled every second from the exact
/// arcs), and the coordination functions with the team's decision (`cf.svg`). Times are from the
/// plan's start (`t0 = 0`); `title` heads each.
pub fn plan_figures(
    threats: &[cotiming_core::geom::V2],
    plan: &crate::offline::plan::TeamPlan,
    title: &str,
) -> Result<Vec<(&'static str, String)>, FigureError> {
    let ts = plan.decision.ts;
    let series: Vec<RangeSeries> = plan
        .uavs
        .iter()
        .map(|u| {
            let d = u.path.duration();
            let n = d.ceil().max(1.0) as usize;
            RangeSeries {
                id: u32::from(u.spec.id),
                samples: (0..=n)
                    .map(|k| {
                        let t = d * k as f64 / n as f64;
                        (t, (u.path.sample(t).pos - u.spec.vehicle.target).norm())
                    })
                    .collect(),
                agreed_arrival: u.assignment.arrival,
            }
        })
        .collect();
    let panels: Vec<CfPanel> = plan
        .uavs
        .iter()
        .enumerate()
        .map(|(i, u)| {
            let delta = plan.timing.delta.get(i).copied().unwrap_or(f64::NAN);
            let tau = plan.timing.tau.get(i).copied().unwrap_or(f64::NAN);
            CfPanel {
                id: u32::from(u.spec.id),
                pieces: u.candidates.iter().map(|c| c.piece).collect(),
                t0: 0.0,
                window: (ts + delta, ts + delta + tau),
                chosen: (u.assignment.arrival, u.assignment.cost),
            }
        })
        .collect();
    Ok(vec![
        ("map.svg", plan_svg(threats, plan, title)?),
        (
            "range.svg",
            range_svg(&series, &format!("{title}: range to target, as planned"))?,
        ),
        (
            "cf.svg",
            cf_svg(&panels, ts, &format!("{title}: coordination functions"))?,
        ),
    ])
}

/// The legend every figure draws: its series' labels in a light box at `at`.
pub(crate) fn legend<'a, 'b: 'a>(
    chart: &mut ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    at: SeriesLabelPosition,
) -> Result<(), FigureError> {
    chart
        .configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)
}

/// A figure could not be drawn (plotters' own error, as text: it names what failed).
#[derive(Debug, thiserror::Error)]
#[error("drawing the figure: {0}")]
pub struct FigureError(String);

pub(crate) fn err<E: std::fmt::Display>(e: E) -> FigureError {
    FigureError(e.to_string())
}

/// One colour per UAV, in `[[uav]]` order (cycled past eight): distinguishable in print and by
/// most colour-blind readers (Okabe-Ito).
const UAV_COLOURS: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(230, 159, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(213, 94, 0),
    RGBColor(240, 228, 66),
    RGBColor(0, 0, 0),
];

/// The colour of the UAV at `index` in the plan.
pub fn uav_colour(index: usize) -> RGBColor {
    UAV_COLOURS[index % UAV_COLOURS.len()]
}

/// The element names of an SVG document, in order; panics where it is not well-formed XML.
#[cfg(test)]
pub(crate) fn xml_elements(svg: &str) -> Vec<String> {
    let mut r = quick_xml::Reader::from_str(svg);
    let mut names = Vec::new();
    loop {
        match r.read_event() {
            Ok(quick_xml::events::Event::Start(e)) | Ok(quick_xml::events::Event::Empty(e)) => {
                names.push(String::from_utf8_lossy(e.name().as_ref()).into_owned())
            }
            Ok(quick_xml::events::Event::Eof) => return names,
            Ok(_) => {}
            Err(e) => panic!("not well-formed XML at {}: {e}", r.buffer_position()),
        }
    }
}
