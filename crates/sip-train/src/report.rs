//! What a run directory holds beside the policy, as bytes: `training.csv` and the SVG plots
//! (the learning curve, and rollouts in the paper's four-panel figure layout). Writing them is
//! [`crate::output`]'s job.

use crate::Error;
use crate::evaluate::runner::TracePoint;
use crate::train::vpg::TrialRecord;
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

/// The learning curve (episode length per trial) as SVG.
pub fn learning_curve_svg(history: &[TrialRecord], success_steps: u32) -> Result<String, Error> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 450)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let n = history.len().max(2) as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption("Learning curve", ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(1.0..n, 0.0..(success_steps as f64 * 1.05))
            .map_err(plot_err)?;
        chart.configure_mesh().x_desc("trial").y_desc("episode length (steps)").draw().map_err(plot_err)?;
        chart
            .draw_series(LineSeries::new(history.iter().map(|h| (h.trial as f64, h.length as f64)), &BLUE))
            .map_err(plot_err)?;
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

/// The paper's figure layout: position (mm), velocity (mm/s), angle (deg) and voltage (V) over
/// time, one row per trace (e.g. unperturbed, and with a tap 10 s in).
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
            ("angle (deg)", |p| p.alpha_deg),
            ("voltage (V)", |p| p.volts),
        ];
        for (r, (title, tr)) in rows.iter().enumerate() {
            let t_end = tr.last().map(|p| p.t).unwrap_or(1.0).max(1e-3);
            for (c, (name, get)) in panels.iter().enumerate() {
                let (lo, hi) =
                    tr.iter().map(get).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
                let (lo, hi) = if lo.is_finite() && hi > lo { (lo, hi) } else { (-1.0, 1.0) };
                let pad = 0.05 * (hi - lo);
                let mut chart = ChartBuilder::on(&cells[r * 4 + c])
                    .caption(format!("{title}: {name}"), ("sans-serif", 15))
                    .margin(10)
                    .x_label_area_size(30)
                    .y_label_area_size(50)
                    .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
                    .map_err(plot_err)?;
                chart.configure_mesh().x_desc("t (s)").draw().map_err(plot_err)?;
                chart.draw_series(LineSeries::new(tr.iter().map(|p| (p.t, get(p))), &RED)).map_err(plot_err)?;
            }
        }
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}
