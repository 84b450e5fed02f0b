//! The fit report: the paper's Table 1 for every axis and the per-axis figures, as Markdown,
//! CSV or JSON.

use std::fmt::Write;

use gyrocal::fit::{AxisFigures, Fit, PAPER_TABLE1, PlateauStats, TableRow};
use gyrocal::plan::BodyAxis;
use serde_json::json;

use crate::ReportFormat;

pub fn render(
    format: ReportFormat,
    source: &str,
    fit: &Fit,
    stats: &[PlateauStats],
    table: &[TableRow],
    figures: &[AxisFigures],
) -> String {
    match format {
        // The certificate's body is the Markdown report (certificate::page renders it).
        ReportFormat::Md | ReportFormat::Html => markdown(source, fit, stats, table, figures),
        ReportFormat::Csv => {
            let mut s = String::from(
                "axis,input_dps,before_dps,after_dps,before_error_dps,after_error_dps\n",
            );
            for r in table {
                let _ = writeln!(
                    s,
                    "{},{},{},{},{},{}",
                    r.axis.name(),
                    r.input_dps,
                    r.before_dps,
                    r.after_dps,
                    r.before_error(),
                    r.after_error()
                );
            }
            s
        }
        ReportFormat::Json => {
            let rows: Vec<_> = table
                .iter()
                .map(|r| json!({"axis": r.axis.name(), "input": r.input_dps, "before": r.before_dps, "after": r.after_dps, "before_error": r.before_error(), "after_error": r.after_error()}))
                .collect();
            let figs: Vec<_> = figures.iter().map(figure_json).collect();
            let mut s = serde_json::to_string_pretty(
                &json!({"source": source, "table1": rows, "figures": figs}),
            )
            .unwrap_or_default();
            s.push('\n');
            s
        }
    }
}

fn figure_json(f: &AxisFigures) -> serde_json::Value {
    json!({
        "axis": f.axis.name(),
        "scale": f.scale,
        "nonlinearity_ppm": f.nonlinearity_ppm,
        "asymmetry_ppm": f.asymmetry_ppm,
        "misalignment_mrad": f.misalignment_mrad.iter().map(|(a, v)| json!({"towards": a.name(), "mrad": v})).collect::<Vec<_>>(),
        "bias": f.bias,
        "bias_dps": f.bias_dps,
    })
}

fn markdown(
    source: &str,
    fit: &Fit,
    stats: &[PlateauStats],
    table: &[TableRow],
    figures: &[AxisFigures],
) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Gyro calibration report\n\nInput: `{source}`, {} plateaus.\n",
        stats.len()
    );
    let _ = writeln!(
        s,
        "## Model w_g = M w_b + w_0 (standard errors in brackets)\n"
    );
    let _ = writeln!(
        s,
        "| sensor | M[.,x] | M[.,y] | M[.,z] | w_0 |\n|---|---|---|---|---|"
    );
    for r in 0..3 {
        let _ = writeln!(
            s,
            "| {} | {:.6} ({:.1e}) | {:.6} ({:.1e}) | {:.6} ({:.1e}) | {:.4} ({:.1e}) |",
            ["x", "y", "z"][r],
            fit.matrix[(r, 0)],
            fit.se_matrix[(r, 0)],
            fit.matrix[(r, 1)],
            fit.se_matrix[(r, 1)],
            fit.matrix[(r, 2)],
            fit.se_matrix[(r, 2)],
            fit.bias[r],
            fit.se_bias[r]
        );
    }
    let _ = writeln!(
        s,
        "\nFit RMS per sensor axis: {:.4e}, {:.4e}, {:.4e}; reduced chi-square {:.2}, {:.2}, {:.2}.\n",
        fit.rms[0], fit.rms[1], fit.rms[2], fit.chi2_red[0], fit.chi2_red[1], fit.chi2_red[2]
    );
    for a in [BodyAxis::X, BodyAxis::Y, BodyAxis::Z] {
        let rows: Vec<&TableRow> = table.iter().filter(|r| r.axis == a).collect();
        if rows.is_empty() {
            continue;
        }
        let paper = |input: f64| {
            PAPER_TABLE1
                .iter()
                .find(|p| p.0 == input)
                .filter(|_| a == BodyAxis::Z)
        };
        let with_paper = rows.iter().all(|r| paper(r.input_dps).is_some());
        let _ = writeln!(s, "## Table 1, {} axis (deg/s)\n", a.name());
        if with_paper {
            let _ = writeln!(
                s,
                "Beside it, the paper's own Table 1 (Cao & Zhang, Z axis).\n"
            );
            let _ = writeln!(
                s,
                "| input | before | after | before error | after error | paper before | paper after | paper before error | paper after error |\n|---|---|---|---|---|---|---|---|---|"
            );
        } else {
            let _ = writeln!(
                s,
                "| input | before | after | before error | after error |\n|---|---|---|---|---|"
            );
        }
        for r in rows {
            let _ = write!(
                s,
                "| {} | {:.4} | {:.4} | {:.4} | {:.4} |",
                r.input_dps,
                r.before_dps,
                r.after_dps,
                r.before_error(),
                r.after_error()
            );
            if let (true, Some(p)) = (with_paper, paper(r.input_dps)) {
                let _ = write!(
                    s,
                    " {:.4} | {:.4} | {:.4} | {:.4} |",
                    p.1,
                    p.2,
                    p.1 - p.0,
                    p.2 - p.0
                );
            }
            s.push('\n');
        }
        let worst_before = table
            .iter()
            .filter(|r| r.axis == a)
            .map(|r| r.before_error().abs())
            .fold(0.0, f64::max);
        let worst_after = table
            .iter()
            .filter(|r| r.axis == a)
            .map(|r| r.after_error().abs())
            .fold(0.0, f64::max);
        let _ = writeln!(
            s,
            "\nLargest error on {}: before {worst_before:.4}, after {worst_after:.4} deg/s.\n",
            a.name()
        );
    }
    let _ = writeln!(s, "## Per-axis figures\n");
    let _ = writeln!(
        s,
        "| axis | scale (units per deg/s) | nonlinearity (ppm FS) | asymmetry (ppm) | misalignment (mrad) | bias (units) | bias (deg/s) |\n|---|---|---|---|---|---|---|"
    );
    for f in figures {
        let asym = f
            .asymmetry_ppm
            .map_or("-".to_string(), |v| format!("{v:.1}"));
        let mis = f
            .misalignment_mrad
            .iter()
            .map(|(b, v)| format!("{v:.3} to {}", b.name()))
            .collect::<Vec<_>>()
            .join(", ");
        let _ = writeln!(
            s,
            "| {} | {:.6} | {:.1} | {asym} | {mis} | {:.4} | {:.4} |",
            f.axis.name(),
            f.scale,
            f.nonlinearity_ppm,
            f.bias,
            f.bias_dps
        );
    }
    s
}

/// The plateaus as the certificate lists them: each one's axis, rate, window and samples.
pub fn plateaus_md(
    stats: &[PlateauStats],
    windows: &[gyrocal::events::Window],
    trim_s: f64,
) -> String {
    let mut s = String::from(
        "\n## Plateaus\n\n| seg | axis | rate (deg/s) | window (s) | samples used |\n|---|---|---|---|---|\n",
    );
    for p in stats {
        let window = windows
            .iter()
            .find(|w| i64::from(w.seg) == p.seg)
            .map_or("-".to_string(), |w| format!("{:.2}", w.end_t - w.start_t));
        let _ = writeln!(
            s,
            "| {} | {} | {} | {window} | {} |",
            p.seg,
            p.axis.name(),
            p.rate_dps,
            p.count
        );
    }
    let _ = writeln!(
        s,
        "\nThe first {trim_s} s of each window is dropped (the table settling), the rest averaged."
    );
    s
}

/// gyro-allan's noise parameters (`gyrocal.noise.v1`), for the certificate.
#[derive(Debug, Clone)]
pub struct Noise {
    value: serde_json::Value,
}

impl Noise {
    pub fn load(path: &std::path::Path) -> gyrocal::Result<Noise> {
        let place = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| gyrocal::Error::io(&place, e).into_usage())?;
        let value: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| gyrocal::Error::usage(&place, format!("not JSON: {e}")))?;
        if value["kind"] != "gyrocal.noise.v1" {
            return Err(gyrocal::Error::usage(
                &place,
                "not gyro-allan's noise parameters (kind gyrocal.noise.v1; gyro-allan --params FILE)",
            ));
        }
        Ok(Noise { value })
    }

    pub fn markdown(&self) -> String {
        let v = &self.value;
        let unit = v["unit"].as_str().unwrap_or("?");
        let num =
            |x: &serde_json::Value| x.as_f64().map_or("-".to_string(), |x| format!("{x:.4e}"));
        let mut s = format!(
            "\n## Noise (gyro-allan)\n\nFrom `{}`: {} samples at {} s. N: angle random walk (the slope -1/2 line at tau = 1 s); B: bias instability (the Allan minimum / 0.664); K: rate random walk (the slope +1/2 line at tau = 3 s); IEEE Std 952 annex C.\n\n| axis | N ({unit}/sqrt(Hz)) | B ({unit}) | at tau (s) | K ({unit}/sqrt(s)) | one sample's scatter ({unit}) |\n|---|---|---|---|---|---|\n",
            v["source"].as_str().unwrap_or("?"),
            v["samples"],
            v["tau0_s"],
        );
        for axis in ["gx", "gy", "gz"] {
            let a = &v["axes"][axis];
            if a.is_null() {
                continue;
            }
            let _ = writeln!(
                s,
                "| {axis} | {} | {} | {} | {} | {} |",
                num(&a["angle_random_walk_per_rt_hz"]),
                num(&a["bias_instability"]),
                a["bias_instability_tau_s"]
                    .as_f64()
                    .map_or("-".into(), |t| format!("{t}")),
                num(&a["rate_random_walk_per_rt_s"]),
                num(&a["zero_bias_stability"]),
            );
        }
        s
    }
}
