//! What the evaluation's reports say, as a person reads them: the tables of `sip eval` (the
//! balance's and the swing-up's), the comparison of several controllers, and the one-line
//! verdicts.

use crate::evaluate::{Scenario, ScenarioReport};

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// The report as a Markdown table.
pub fn table(reports: &[ScenarioReport]) -> String {
    let mut s = String::from(
        "| scenario | episodes | survival | mean survival (s) | max abs alpha (deg) | RMS x (mm) | RMS V | max V | saturated | settle after tap (s) | region |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|\n",
    );
    for r in reports {
        let region = r.region.as_ref().map_or("-".into(), |g| {
            format!("alpha0 {:.1} deg, alpha_dot0 {:.2} rad/s", g.max_alpha0_deg, g.max_alpha_dot0_rad_s)
        });
        s += &format!(
            "| {} | {} | {:.0} % | {:.1} | {:.2} | {:.1} | {:.2} | {:.2} | {:.1} % | {} | {} |\n",
            r.scenario,
            r.episodes,
            100.0 * r.survival_rate,
            r.mean_survival_s,
            r.max_abs_alpha_deg,
            1e3 * r.rms_x_m,
            r.rms_volts,
            r.max_abs_volts,
            100.0 * r.saturated_fraction,
            fmt_opt(r.settle_s, 2),
            region
        );
    }
    s
}

/// The swing-up table: success (within 10 deg of upright for the last 3 s, on the track), time to
/// upright, the cart's largest excursion, voltage.
pub fn swing_table(reports: &[ScenarioReport]) -> String {
    let mut s = String::from(
        "| scenario | episodes | success | time to upright, median / max (s) | max abs x (mm) | RMS V | saturated |\n|---|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in reports {
        let Some(u) = &r.swingup else { continue };
        s += &format!(
            "| {} | {} | {:.0} % | {} / {} | {:.0} | {:.2} | {:.1} % |\n",
            r.scenario,
            r.episodes,
            100.0 * u.success_rate,
            fmt_opt(u.median_time_to_upright_s, 2),
            fmt_opt(u.max_time_to_upright_s, 2),
            1e3 * u.max_abs_x_m,
            r.rms_volts,
            100.0 * r.saturated_fraction
        );
    }
    s
}

/// The swing-up verdict: the scenarios where fewer than all episodes succeeded.
pub fn swing_verdict(reports: &[ScenarioReport]) -> String {
    let below: Vec<String> = reports
        .iter()
        .filter_map(|r| r.swingup.map(|u| (r, u)))
        .filter(|(_, u)| u.success_rate < 1.0)
        .map(|(r, u)| format!("{} {:.0} %", r.scenario, 100.0 * u.success_rate))
        .collect();
    // The documented target: 95 % on the nominal plant and on plants within +-10 %.
    let short: Vec<String> = reports
        .iter()
        .filter(|r| r.scenario == "nominal" || r.scenario == "plants")
        .filter_map(|r| r.swingup.map(|u| (r, u)))
        .filter(|(_, u)| u.success_rate < SWING_UP_TARGET)
        .map(|(r, u)| format!("{} {:.0} %", r.scenario, 100.0 * u.success_rate))
        .collect();
    if below.is_empty() {
        "verdict: swings up and balances in every episode of every scenario".into()
    } else if short.is_empty() {
        format!(
            "verdict: meets the swing-up target (at least {:.0} % on nominal and plants); below 100 %: {}",
            100.0 * SWING_UP_TARGET,
            below.join(", ")
        )
    } else {
        format!(
            "verdict: below the swing-up target of {:.0} % ({}); below 100 %: {}",
            100.0 * SWING_UP_TARGET,
            short.join(", "),
            below.join(", ")
        )
    }
}

/// The swing-up's target: the share of held-out starts on the nominal plant and on plants within
/// +-10 % that must swing up and balance.
pub const SWING_UP_TARGET: f64 = 0.95;

/// The share of episodes every episode scenario must survive for the verdict "fit for the rig".
pub const FIT_SURVIVAL: f64 = 0.99;

/// The cart's largest RMS position for the verdict "fit for the rig", m: the default training
/// gate's criterion (`gate.max_rms_x_m`), judged on the `rig` scenario (the rig's
/// imperfections, as the gate's validations have them), or on `nominal` when `rig` did not run.
pub const FIT_RMS_X_M: f64 = 0.04;

/// The one-line verdict on a controller: the criteria of the training gate, on held-out
/// episodes. Fit for the rig when it survives at least 99 % of the episodes of every scenario
/// of the verdict ([`Scenario::in_verdict`]; `region`, `full` and `family` are reported beside
/// it) and keeps the cart within [`FIT_RMS_X_M`] RMS on `rig` (or `nominal`).
pub fn verdict(reports: &[ScenarioReport]) -> String {
    let judged = |r: &&ScenarioReport| {
        r.region.is_none() && r.episodes > 0 && Scenario::from_name(&r.scenario).is_none_or(|s| s.in_verdict())
    };
    let episodic: Vec<&ScenarioReport> = reports.iter().filter(judged).collect();
    let Some(worst) = episodic.iter().min_by(|a, b| a.survival_rate.total_cmp(&b.survival_rate)) else {
        return "verdict: no scenario of the verdict ran".into();
    };
    let below: Vec<String> = episodic
        .iter()
        .filter(|r| r.survival_rate < FIT_SURVIVAL)
        .map(|r| format!("{} {:.0} %", r.scenario, 100.0 * r.survival_rate))
        .collect();
    let rms =
        episodic.iter().find(|r| r.scenario == "rig").or_else(|| episodic.iter().find(|r| r.scenario == "nominal"));
    let wanders = rms.filter(|r| r.rms_x_m > FIT_RMS_X_M);
    if below.is_empty() && wanders.is_none() {
        let rms_part = rms.map_or(String::new(), |r| format!("; cart {:.1} mm RMS on {}", 1e3 * r.rms_x_m, r.scenario));
        format!(
            "verdict: fit for the rig (at least {:.0} % survival in every scenario; worst {} at {:.1} %{rms_part})",
            100.0 * FIT_SURVIVAL,
            worst.scenario,
            100.0 * worst.survival_rate
        )
    } else {
        let mut why = Vec::new();
        if !below.is_empty() {
            why.push(format!("below {:.0} % survival: {}", 100.0 * FIT_SURVIVAL, below.join(", ")));
        }
        if let Some(r) = wanders {
            why.push(format!(
                "the cart wanders {:.1} mm RMS on {} (the gate's limit: {:.0} mm)",
                1e3 * r.rms_x_m,
                r.scenario,
                1e3 * FIT_RMS_X_M
            ));
        }
        format!("verdict: not fit for the rig ({})", why.join("; "))
    }
}

/// The controllers side by side, one row per controller: per scenario the success (the share
/// of episodes that survived; for a swing-up, that swung up and balanced: staying on the track
/// is not a swing-up), then the figures that tell controllers apart (RMS cart position, RMS
/// voltage, the share of saturated commands).
pub fn comparison(rows: &[(String, Vec<ScenarioReport>)], scenarios: &[Scenario]) -> String {
    let mut s = String::from("| controller |");
    for sc in scenarios {
        s.push_str(&format!(" {}: success / RMS x (mm) / RMS V / saturated |", sc.name()));
    }
    s.push_str("\n|---|");
    for _ in scenarios {
        s.push_str("---:|");
    }
    s.push('\n');
    for (label, reports) in rows {
        s.push_str(&format!("| {label} |"));
        for r in reports {
            let success = r.swingup.map_or(r.survival_rate, |u| u.success_rate);
            if r.region.is_some() {
                s.push_str(&format!(" {:.0} % |", 100.0 * success));
            } else {
                s.push_str(&format!(
                    " {:.0} % / {:.1} / {:.2} / {:.1} % |",
                    100.0 * success,
                    1e3 * r.rms_x_m,
                    r.rms_volts,
                    100.0 * r.saturated_fraction
                ));
            }
        }
        s.push('\n');
    }
    s
}
