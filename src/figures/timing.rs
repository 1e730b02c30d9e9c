//! The timing figures: range to target against time (the paper's fig. 12) and the
//! coordination functions with the team's decision (fig. 13). Times are seconds from the
//! mission's start (the plan's `t0`), so the offline plan and a flown mission read alike.

use plotters::element::DashedPathElement;
use plotters::prelude::*;

use super::{FigureError, err, legend, uav_colour};
use cotiming_core::cf::Piece;

/// One UAV's range to its target over time.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeSeries {
    /// System id, for the legend.
    pub id: u32,
    /// `(t, range)`: seconds from the start, metres to the target; in time order.
    pub samples: Vec<(f64, f64)>,
    /// The agreed arrival (s from the start), marked on the time axis.
    pub agreed_arrival: f64,
}

/// One UAV's coordination function and what the team chose for it.
#[derive(Debug, Clone, PartialEq)]
pub struct CfPanel {
    pub id: u32,
    /// Its pieces, `phi(theta) = a theta + b / theta` over `[theta_min, theta_max]`.
    pub pieces: Vec<Piece>,
    /// Its time zero on the figure's axis (s): piece times are from there (each UAV of a
    /// flown mission plans from its own moment).
    pub t0: f64,
    /// Its arrival window (s from the start): `[Ts + delta, Ts + delta + tau]`.
    pub window: (f64, f64),
    /// The chosen arrival time and its cost.
    pub chosen: (f64, f64),
}

/// Points drawn along each coordination-function piece.
const PIECE_POINTS: usize = 64;

const WIDTH: u32 = 900;

/// Range to target against time for every UAV, each UAV's agreed arrival a dashed vertical
/// line in its colour. An empty series list draws empty axes.
pub fn range_svg(series: &[RangeSeries], title: &str) -> Result<String, FigureError> {
    let t_max = series
        .iter()
        .flat_map(|s| s.samples.iter().map(|p| p.0).chain([s.agreed_arrival]))
        .filter(|t| t.is_finite())
        .fold(1.0f64, f64::max);
    let r_max = series
        .iter()
        .flat_map(|s| s.samples.iter().map(|p| p.1))
        .filter(|r| r.is_finite())
        .fold(1.0f64, f64::max);
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (WIDTH, 500)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(64)
            .build_cartesian_2d(0.0..t_max * 1.03, 0.0..r_max * 1.05)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("time from the start (s)")
            .y_desc("range to target (m)")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .draw()
            .map_err(err)?;
        for (i, s) in series.iter().enumerate() {
            let colour = uav_colour(i);
            chart
                .draw_series(std::iter::once(PathElement::new(
                    s.samples.clone(),
                    colour.stroke_width(2),
                )))
                .map_err(err)?
                .label(format!(
                    "UAV {}: agreed arrival {:.1} s",
                    s.id, s.agreed_arrival
                ))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2))
                });
            chart
                .draw_series(std::iter::once(DashedPathElement::new(
                    vec![(s.agreed_arrival, 0.0), (s.agreed_arrival, r_max * 1.05)],
                    6,
                    4,
                    colour.stroke_width(1),
                )))
                .map_err(err)?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        root.present().map_err(err)?;
    }
    Ok(out)
}

/// Every UAV's coordination function, one panel each, on a shared time axis: its pieces (thin
/// curves), its window (a band), the team's `Ts` (dashed, black) and the chosen point (a dot).
pub fn cf_svg(panels: &[CfPanel], ts: f64, title: &str) -> Result<String, FigureError> {
    let finite = |x: &f64| x.is_finite();
    let times = panels.iter().flat_map(|p| {
        p.pieces
            .iter()
            .flat_map(|q| [p.t0 + q.theta_min, p.t0 + q.theta_max])
            .chain([p.window.0, p.window.1, p.chosen.0])
    });
    let (t_lo, t_hi) = times
        .chain([ts])
        .filter(finite)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
            (lo.min(t), hi.max(t))
        });
    let (t_lo, t_hi) = if t_lo < t_hi {
        let pad = 0.04 * (t_hi - t_lo);
        ((t_lo - pad).max(0.0), t_hi + pad)
    } else {
        (0.0, 1.0)
    };
    let rows = panels.len().max(1);
    let height = 60 + 220 * rows as u32;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root.titled(title, ("sans-serif", 18)).map_err(err)?;
        for (i, (area, p)) in root.split_evenly((rows, 1)).iter().zip(panels).enumerate() {
            let colour = uav_colour(i);
            let costs: Vec<f64> = p
                .pieces
                .iter()
                .flat_map(|q| curve(q, 0.0).into_iter().map(|(_, c)| c))
                .chain([p.chosen.1])
                .filter(finite)
                .collect();
            let c_lo = costs.iter().copied().fold(f64::INFINITY, f64::min);
            let c_hi = costs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let (c_lo, c_hi) = if c_lo < c_hi {
                let pad = 0.08 * (c_hi - c_lo);
                (c_lo - pad, c_hi + pad)
            } else if c_lo.is_finite() {
                (c_lo - 1.0, c_lo + 1.0)
            } else {
                (0.0, 1.0)
            };
            let mut chart = ChartBuilder::on(area)
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(64)
                .build_cartesian_2d(t_lo..t_hi, c_lo..c_hi)
                .map_err(err)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc("arrival, s from the start")
                .y_desc(format!("UAV {}: cost", p.id))
                .x_label_formatter(&|v| format!("{v:.0}"))
                .y_label_formatter(&|v| format!("{v:.1}"))
                .draw()
                .map_err(err)?;
            let (w0, w1) = p.window;
            if w0.is_finite() && w1.is_finite() {
                // A zero-width window (a tight sequence) still shows as a thin band.
                let half = (0.002 * (t_hi - t_lo)).max(0.5 * (w1 - w0));
                let mid = 0.5 * (w0 + w1);
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(mid - half, c_lo), (mid + half, c_hi)],
                        colour.mix(0.15).filled(),
                    )))
                    .map_err(err)?
                    .label(format!("window {w0:.1}-{w1:.1} s"))
                    .legend(move |(x, y)| {
                        Rectangle::new([(x, y - 5), (x + 16, y + 5)], colour.mix(0.15).filled())
                    });
            }
            for q in &p.pieces {
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        curve(q, p.t0),
                        colour.mix(0.6).stroke_width(1),
                    )))
                    .map_err(err)?;
            }
            chart
                .draw_series(std::iter::once(DashedPathElement::new(
                    vec![(ts, c_lo), (ts, c_hi)],
                    6,
                    4,
                    BLACK.stroke_width(1),
                )))
                .map_err(err)?
                .label(format!("Ts {ts:.1} s"))
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK));
            let (t, c) = p.chosen;
            chart
                .draw_series(std::iter::once(Circle::new((t, c), 5, colour.filled())))
                .map_err(err)?
                .label(format!("chosen: {t:.1} s, cost {c:.2}"))
                .legend(move |(x, y)| Circle::new((x + 8, y), 4, colour.filled()));
            legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
        root.present().map_err(err)?;
    }
    Ok(out)
}

/// A piece's curve, sampled evenly over its time range and placed `t0` along the figure's time
/// axis (nothing for an empty or non-finite one).
fn curve(q: &Piece, t0: f64) -> Vec<(f64, f64)> {
    if !(q.theta_min.is_finite() && q.theta_max.is_finite() && q.theta_min <= q.theta_max) {
        return Vec::new();
    }
    (0..=PIECE_POINTS)
        .map(|k| {
            let t = q.theta_min + (q.theta_max - q.theta_min) * k as f64 / PIECE_POINTS as f64;
            (t0 + t, q.cost(t))
        })
        .filter(|p| p.1.is_finite())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::xml_elements;

    fn piece(theta_min: f64, theta_max: f64, a: f64, b: f64) -> Piece {
        Piece {
            theta_min,
            theta_max,
            a,
            b,
        }
    }

    /// Fixed data: two UAVs' ranges. Well-formed SVG, a line per UAV and per agreed arrival,
    /// the legend's text.
    #[test]
    fn the_range_figure_is_valid_svg_with_every_element() {
        let series = vec![
            RangeSeries {
                id: 1,
                samples: (0..=100)
                    .map(|k| (k as f64, 3000.0 - 30.0 * k as f64))
                    .collect(),
                agreed_arrival: 100.0,
            },
            RangeSeries {
                id: 2,
                samples: (0..=120)
                    .map(|k| (k as f64, 3600.0 - 30.0 * k as f64))
                    .collect(),
                agreed_arrival: 120.0,
            },
        ];
        let svg = range_svg(&series, "range").unwrap();
        let names = xml_elements(&svg);
        assert_eq!(names.first().map(String::as_str), Some("svg"));
        assert!(names.iter().filter(|n| n.as_str() == "polyline").count() >= 4);
        assert!(svg.contains("UAV 1: agreed arrival 100.0 s"));
        assert!(svg.contains("UAV 2: agreed arrival 120.0 s"));
        assert!(svg.contains("range to target (m)"));
        // Nothing to draw is still a figure.
        assert_eq!(xml_elements(&range_svg(&[], "none").unwrap())[0], "svg");
    }

    /// Fixed data: three UAVs of two pieces each, one window of zero width (a tight sequence),
    /// one piece empty and one with NaN times (drawn without them, not an error).
    #[test]
    fn the_coordination_figure_is_valid_svg_with_every_element() {
        let panels = vec![
            CfPanel {
                t0: 0.0,
                id: 1,
                pieces: vec![
                    piece(200.0, 330.0, 0.05, 2000.0),
                    piece(210.0, 350.0, 0.06, 1800.0),
                ],
                window: (240.0, 240.0),
                chosen: (240.0, 20.33),
            },
            CfPanel {
                t0: 0.0,
                id: 2,
                pieces: vec![
                    piece(220.0, 360.0, 0.05, 2300.0),
                    piece(300.0, 200.0, 0.0, 0.0),
                ],
                window: (280.0, 300.0),
                chosen: (280.0, 22.2),
            },
            CfPanel {
                t0: 0.0,
                id: 3,
                pieces: vec![piece(f64::NAN, 400.0, 0.05, 2600.0)],
                window: (330.0, 360.0),
                chosen: (f64::NAN, f64::NAN),
            },
        ];
        let svg = cf_svg(&panels, 240.0, "coordination functions").unwrap();
        let names = xml_elements(&svg);
        assert_eq!(names.first().map(String::as_str), Some("svg"));
        for id in 1..=3 {
            assert!(svg.contains(&format!("UAV {id}: cost")), "UAV {id}");
        }
        assert!(svg.contains("chosen: 240.0 s, cost 20.33"));
        assert!(svg.contains("window 280.0-300.0 s"));
        assert!(svg.contains("Ts 240.0 s"));
        assert!(names.iter().filter(|n| n.as_str() == "rect").count() >= 3);
        assert!(
            curve(&panels[1].pieces[1], 0.0).is_empty()
                && curve(&panels[2].pieces[0], 0.0).is_empty()
        );
        assert_eq!(curve(&panels[0].pieces[0], 0.0).len(), PIECE_POINTS + 1);
    }
}
