//! The figures as SVG: the learning curves, rollouts in the paper's four-panel figure layout,
//! the map of the recovered region; and `training.csv`.

use crate::Error;
use crate::evaluate::RegionMap;
use crate::evaluate::runner::TracePoint;
use crate::train::record::TrialRecord;
use plotters::prelude::*;

/// `training.csv`: `trial,length,mean_abs_v,mean_std,loss,restarted`.
pub fn training_csv(history: &[TrialRecord]) -> Result<Vec<u8>, Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for h in history {
        w.serialize(h)?;
    }
    w.into_inner().map_err(|e| Error::Csv(e.into_error().into()))
}

fn plot_err<E: std::fmt::Display>(e: E) -> Error {
    Error::Plot(e.to_string())
}

/// The learning curve (episode length per trial) as SVG: each trial faint, its moving average
/// bold, the paper's success length (`success_steps`) as a dashed line; restarts of the network
/// marked by red vertical lines, the gate's validations (survivors) as green points on the
/// right-hand axis with the number it needs (`gate_needed`) dashed.
pub fn learning_curve_svg(
    history: &[TrialRecord],
    success_steps: u32,
    gate_needed: Option<u32>,
) -> Result<String, Error> {
    let top = history.iter().map(|h| h.length).max().unwrap_or(0).max(success_steps) as f64 * 1.05;
    let curve = Curve {
        y_desc: "episode length (steps)",
        label: "episode length",
        gate_desc: "gate survivors",
        target: Some((success_steps as f64, "success")),
        gate_needed,
    };
    curve_svg(history, &curve, &|h| h.length as f64, 0.0..top)
}

/// The swing-up's learning curve (the return of each training episode) as SVG, the gate's
/// validations (successful swing-ups) as green points on the right-hand axis with the number
/// it needs (`gate_needed`) dashed.
pub fn return_curve_svg(history: &[TrialRecord], gate_needed: Option<u32>) -> Result<String, Error> {
    let (lo, hi) = history.iter().fold((0.0f64, 1.0f64), |(lo, hi), h| (lo.min(h.ret), hi.max(h.ret)));
    let pad = 0.05 * (hi - lo);
    let curve = Curve {
        y_desc: "episode return",
        label: "episode return",
        gate_desc: "gate swing-ups",
        target: None,
        gate_needed,
    };
    curve_svg(history, &curve, &|h| h.ret, lo - pad..hi + pad)
}

/// The words and lines of a learning curve.
struct Curve {
    y_desc: &'static str,
    label: &'static str,
    gate_desc: &'static str,
    /// A horizontal line on the main axis and its name.
    target: Option<(f64, &'static str)>,
    /// The validations' pass mark on the right-hand axis.
    gate_needed: Option<u32>,
}

/// Most points one line of a figure draws: a longer line is thinned to each bucket's first,
/// lowest and highest points (peaks survive), which keeps a figure of a long run to tens of
/// kilobytes.
const MAX_POINTS: usize = 900;

/// `pts` thinned to about [`MAX_POINTS`]: per bucket the first, the lowest and the highest
/// point by `y`, in order.
fn thin<P: Copy>(pts: &[P], y: impl Fn(&P) -> f64) -> Vec<P> {
    if pts.len() <= MAX_POINTS {
        return pts.to_vec();
    }
    let bucket = pts.len().div_ceil(MAX_POINTS / 3);
    let mut out = Vec::with_capacity(MAX_POINTS + 3);
    for chunk in pts.chunks(bucket) {
        let (mut lo, mut hi) = (0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if y(p) < y(&chunk[lo]) {
                lo = i;
            }
            if y(p) > y(&chunk[hi]) {
                hi = i;
            }
        }
        let mut idx = [0, lo.min(hi), lo.max(hi)];
        idx.sort_unstable();
        let mut last = usize::MAX;
        for i in idx {
            if i != last {
                out.push(chunk[i]);
                last = i;
            }
        }
    }
    if let Some(p) = pts.last() {
        out.push(*p);
    }
    out
}

/// A tick label with `digits` decimals, never `-0`.
fn tick(v: f64, digits: usize) -> String {
    let s = format!("{v:.digits$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

/// The decimals that tell ticks apart over a span.
fn digits_for(span: f64) -> usize {
    match span {
        s if s >= 20.0 => 0,
        s if s >= 2.0 => 1,
        s if s >= 0.2 => 2,
        _ => 3,
    }
}

/// The centred moving average of `v` over `w` points (fewer at the ends).
fn moving_average(v: &[f64], w: usize) -> Vec<f64> {
    let half = w / 2;
    let mut prefix = Vec::with_capacity(v.len() + 1);
    prefix.push(0.0);
    for x in v {
        prefix.push(prefix.last().copied().unwrap_or(0.0) + x);
    }
    (0..v.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(half), (i + half + 1).min(v.len()));
            (prefix[b] - prefix[a]) / (b - a) as f64
        })
        .collect()
}

/// A learning curve of `y` per trial over `range`, with restarts and the gate's validations.
fn curve_svg(
    history: &[TrialRecord],
    curve: &Curve,
    y: &dyn Fn(&TrialRecord) -> f64,
    range: std::ops::Range<f64>,
) -> Result<String, Error> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 450)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let n = history.len().max(2) as f64;
        let (bottom, top) = (range.start, range.end);
        let has_gate = history.iter().any(|h| h.gate.is_some());
        let gates = history.iter().filter_map(|h| h.gate).max().unwrap_or(0).max(1) as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption("Learning curve", ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .right_y_label_area_size(if has_gate { 60 } else { 0 })
            .build_cartesian_2d(1.0..n, range)
            .map_err(plot_err)?
            .set_secondary_coord(1.0..n, 0.0..gates * 1.05);
        let y_digits = digits_for(top - bottom);
        chart
            .configure_mesh()
            .x_desc("trial")
            .y_desc(curve.y_desc)
            .x_labels(10)
            .y_labels(8)
            .x_label_formatter(&|v| tick(*v, 0))
            .y_label_formatter(&|v| tick(*v, y_digits))
            .draw()
            .map_err(plot_err)?;
        if has_gate {
            chart
                .configure_secondary_axes()
                .y_desc(curve.gate_desc)
                .y_labels((gates as usize + 1).min(6))
                .y_label_formatter(&|v| tick(*v, 0))
                .draw()
                .map_err(plot_err)?;
        }
        for h in history.iter().filter(|h| h.restarted) {
            let t = h.trial as f64;
            chart.draw_series(LineSeries::new([(t, bottom), (t, top)], RED.mix(0.6))).map_err(plot_err)?;
        }
        let raw: Vec<(f64, f64)> = history.iter().map(|h| (h.trial as f64, y(h))).collect();
        let faint = BLUE.mix(0.25);
        chart
            .draw_series(LineSeries::new(thin(&raw, |p| p.1), faint))
            .map_err(plot_err)?
            .label(curve.label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], faint));
        let w = (history.len() / 50).clamp(5, 500);
        if history.len() > w {
            let ys: Vec<f64> = raw.iter().map(|p| p.1).collect();
            let avg: Vec<(f64, f64)> = raw.iter().zip(moving_average(&ys, w)).map(|(p, a)| (p.0, a)).collect();
            chart
                .draw_series(LineSeries::new(thin(&avg, |p| p.1), BLUE.stroke_width(2)))
                .map_err(plot_err)?
                .label(format!("moving average of {w} trials"))
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
        }
        if let Some((level, name)) = curve.target {
            chart
                .draw_series(DashedLineSeries::new([(1.0, level), (n, level)], 6, 4, BLACK.into()))
                .map_err(plot_err)?
                .label(format!("{name}: {level:.0}"))
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
        }
        if let (true, Some(need)) = (has_gate, curve.gate_needed) {
            let need = need as f64;
            chart
                .draw_secondary_series(DashedLineSeries::new([(1.0, need), (n, need)], 6, 4, GREEN.into()))
                .map_err(plot_err)?
                .label(format!("gate passes at {need:.0}"))
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREEN));
        }
        if has_gate {
            chart
                .draw_secondary_series(
                    history
                        .iter()
                        .filter_map(|h| h.gate.map(|g| Circle::new((h.trial as f64, g as f64), 3, GREEN.filled()))),
                )
                .map_err(plot_err)?
                .label(curve.gate_desc)
                .legend(|(x, y)| Circle::new((x + 10, y), 3, GREEN.filled()));
        }
        if history.iter().any(|h| h.restarted) {
            chart
                .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
                .map_err(plot_err)?
                .label("restart")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(plot_err)?;
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

/// The paper's figure layout: position (mm), velocity (mm/s), angle from upright (deg; unwrapped,
/// shifted by whole turns so that the upright a trace ends at reads 0) and voltage (V) over
/// time, one row per trace (e.g. unperturbed, and with a tap 10 s in), every row on the same
/// axes; each line thinned to at most about 900 points (each bucket keeps its extremes).
pub fn rollout_svg(rows: &[(&str, &[TracePoint])]) -> Result<String, Error> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1600, 330 * rows.len().max(1) as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let cells = root.split_evenly((rows.len().max(1), 4));
        type Getter = fn(&TracePoint) -> f64;
        let panels: [(&str, Getter); 4] = [
            ("position (mm)", |p| p.x_mm),
            ("velocity (mm/s)", |p| p.x_dot_mm_s),
            ("angle from upright (deg)", |p| p.alpha_deg),
            ("voltage (V)", |p| p.volts),
        ];
        // The angle unwrapped, shifted by whole turns so that the upright an episode ends at
        // reads 0 (a swing-up that came up through a full turn reads 0, not 360).
        let lines: Vec<Vec<Vec<(f64, f64)>>> = rows
            .iter()
            .map(|(_, tr)| {
                let turns = tr.last().map_or(0.0, |p| (p.alpha_deg / 360.0).round() * 360.0);
                panels
                    .iter()
                    .enumerate()
                    .map(|(c, (_, get))| {
                        let shift = if c == 2 { turns } else { 0.0 };
                        tr.iter().map(|p| (p.t, get(p) - shift)).collect()
                    })
                    .collect()
            })
            .collect();
        // One time axis and one range per panel across the rows, so that rows (controllers,
        // or a run with and without a tap) compare at a glance.
        let t_end = rows.iter().filter_map(|(_, tr)| tr.last().map(|p| p.t)).fold(1e-3, f64::max);
        let ranges: Vec<(f64, f64)> = (0..panels.len())
            .map(|c| {
                let (lo, hi) = lines
                    .iter()
                    .flat_map(|row| row[c].iter().map(|p| p.1))
                    .filter(|v| v.is_finite())
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
                let (lo, hi) = if lo.is_finite() && hi > lo { (lo, hi) } else { (-1.0, 1.0) };
                let pad = 0.05 * (hi - lo);
                (lo - pad, hi + pad)
            })
            .collect();
        let t_digits = digits_for(t_end);
        for (r, (title, _)) in rows.iter().enumerate() {
            for (c, (name, _)) in panels.iter().enumerate() {
                let (lo, hi) = ranges[c];
                let digits = digits_for(hi - lo);
                let mut chart = ChartBuilder::on(&cells[r * 4 + c])
                    .caption(format!("{title}: {name}"), ("sans-serif", 15))
                    .margin(10)
                    .x_label_area_size(30)
                    .y_label_area_size(55)
                    .build_cartesian_2d(0.0..t_end, lo..hi)
                    .map_err(plot_err)?;
                chart
                    .configure_mesh()
                    .x_desc("t (s)")
                    .x_label_formatter(&|v| tick(*v, t_digits))
                    .y_label_formatter(&|v| tick(*v, digits))
                    .draw()
                    .map_err(plot_err)?;
                chart.draw_series(LineSeries::new(thin(&lines[r][c], |p| p.1), &RED)).map_err(plot_err)?;
            }
        }
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

/// The recovered region as maps, one panel per named row: initial angle (deg) across, initial
/// rate (rad/s) up; green where the start balanced for the whole episode, red where it fell.
pub fn region_svg(rows: &[(&str, &RegionMap)]) -> Result<String, Error> {
    let grids: Vec<(&str, RegionGrid<'_>)> = rows
        .iter()
        .map(|(name, m)| {
            let grid = RegionGrid {
                x: &m.alpha0_deg,
                y: &m.alpha_dot0_rad_s,
                recovered: &m.recovered,
                x_desc: "initial angle (deg)",
                y_desc: "initial rate (rad/s)",
                y_decimals: 1,
            };
            (*name, grid)
        })
        .collect();
    grid_svg(&grids)
}

/// A recovered region over a grid of two initial conditions, for [`grid_svg`]:
/// `recovered[row][col]` is the start (`x[col]`, `y[row]`).
#[derive(Debug, Clone, Copy)]
pub struct RegionGrid<'a> {
    /// The columns' values.
    pub x: &'a [f64],
    /// The rows' values.
    pub y: &'a [f64],
    /// Which starts balanced for the whole episode, by row then column.
    pub recovered: &'a [Vec<bool>],
    /// The horizontal axis's label.
    pub x_desc: &'a str,
    /// The vertical axis's label.
    pub y_desc: &'a str,
    /// Decimals of the vertical axis's ticks.
    pub y_decimals: usize,
}

/// Recovered regions as maps, a panel per controller (green: balanced, red: fell); the single
/// pendulum's ([`region_svg`]) and the double pendulum's (both links' initial angles) alike.
pub fn grid_svg(rows: &[(&str, RegionGrid<'_>)]) -> Result<String, Error> {
    let mut svg = String::new();
    {
        let n = rows.len().max(1);
        let root = SVGBackend::with_string(&mut svg, (420 * n as u32, 400)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        for (panel, (name, map)) in root.split_evenly((1, n)).iter().zip(rows) {
            let half = |v: &[f64]| {
                let step = if v.len() > 1 { (v[1] - v[0]).abs() } else { 1.0 };
                let (lo, hi) = (v.first().copied().unwrap_or(0.0), v.last().copied().unwrap_or(0.0));
                (lo - step / 2.0, hi + step / 2.0, step / 2.0)
            };
            let (a0, a1, ha) = half(map.x);
            let (r0, r1, hr) = half(map.y);
            let mut chart = ChartBuilder::on(panel)
                .caption(format!("recovered region: {name}"), ("sans-serif", 15))
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(45)
                .build_cartesian_2d(a0..a1, r0..r1)
                .map_err(plot_err)?;
            let yd = map.y_decimals;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(map.x_desc)
                .y_desc(map.y_desc)
                .x_labels(7)
                .y_labels(7)
                .x_label_formatter(&|v| tick(*v, 0))
                .y_label_formatter(&|v| tick(*v, yd))
                .draw()
                .map_err(plot_err)?;
            const KEPT: RGBColor = RGBColor(60, 170, 90);
            const FELL: RGBColor = RGBColor(210, 70, 60);
            let cells = map.y.iter().zip(map.recovered).flat_map(|(&r, row)| {
                map.x.iter().zip(row).map(move |(&a, &ok)| {
                    let c = if ok { KEPT } else { FELL };
                    Rectangle::new([(a - ha, r - hr), (a + ha, r + hr)], c.filled())
                })
            });
            chart.draw_series(cells).map_err(plot_err)?;
            for (name, c) in [("balanced the whole episode", KEPT), ("fell", FELL)] {
                chart
                    .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())
                    .map_err(plot_err)?
                    .label(name)
                    .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], c.filled()));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

/// The identification's figure: measured (black) against simulated (red) over the fit's
/// windows, `rows` of `[t, x, x_sim, alpha, alpha_sim]`; cart in mm, pendulum in degrees from
/// hanging. At most 4000 points per line are drawn (evenly thinned).
pub fn identify_svg(rows: &[[f64; 5]]) -> Result<String, Error> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1400, 700)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let cells = root.split_evenly((2, 1));
        let every = rows.len().div_ceil(4000).max(1);
        let thin: Vec<&[f64; 5]> = rows.iter().step_by(every).collect();
        let t_end = rows.last().map(|r| r[0]).unwrap_or(1.0).max(1e-3);
        let hang = |a: f64| (a - std::f64::consts::PI).to_degrees();
        type Get = fn(&[f64; 5]) -> (f64, f64);
        let panels: [(&str, Get); 2] = [
            ("cart position (mm): measured (black), simulated (red)", |r| (1e3 * r[1], 1e3 * r[2])),
            ("pendulum from hanging (deg): measured (black), simulated (red)", |r| (r[3], r[4])),
        ];
        for (i, (name, get)) in panels.iter().enumerate() {
            let conv = |v: f64| if i == 1 { hang(v) } else { v };
            let vals: Vec<(f64, f64, f64)> = thin
                .iter()
                .map(|r| {
                    let (m, s) = get(r);
                    (r[0], conv(m), conv(s))
                })
                .collect();
            let (lo, hi) = vals
                .iter()
                .flat_map(|v| [v.1, v.2])
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
            let (lo, hi) = if lo.is_finite() && hi > lo { (lo, hi) } else { (-1.0, 1.0) };
            let pad = 0.05 * (hi - lo);
            let mut chart = ChartBuilder::on(&cells[i])
                .caption(*name, ("sans-serif", 16))
                .margin(10)
                .x_label_area_size(30)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
                .map_err(plot_err)?;
            chart.configure_mesh().x_desc("t (s)").draw().map_err(plot_err)?;
            chart.draw_series(LineSeries::new(vals.iter().map(|v| (v.0, v.1)), &BLACK)).map_err(plot_err)?;
            chart.draw_series(LineSeries::new(vals.iter().map(|v| (v.0, v.2)), &RED)).map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}
