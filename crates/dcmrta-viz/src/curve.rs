//! Learning curves: a CSV log as one small line chart per series, sharing the x axis.
//!
//! The format is the trainer's log (and any similar CSV): a header row, then one row per
//! point; the **first column is the x axis** (e.g. `iteration`), **every other column is a
//! series** (e.g. `mean_ttd`, `loss`, `entropy`). A cell may be empty where a series has no value
//! at that point (an evaluation every tenth iteration, say). Series of different scales get a
//! panel each, so a loss and a TTD are both readable.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::palette::{self, Rgb};
use crate::{VizError, draw_err, render_png, render_svg};

/// A parsed log: the x axis's name and each series with its points.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// Name of the first column.
    pub x_label: String,
    /// `(name, points)` for every other column, in column order; points are `(x, y)`.
    pub series: Vec<(String, Vec<(f64, f64)>)>,
}

/// Reads a curve from CSV text; `source` names it in error messages.
pub fn parse_curve_csv(text: &str, source: &str) -> Result<Curve, VizError> {
    let bad = |line: usize, message: String| VizError::Input(format!("{source}:{line}: {message}"));
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err(VizError::Empty(format!("{source} is empty")));
    };
    let names: Vec<String> = header.split(',').map(|h| h.trim().to_string()).collect();
    if names.len() < 2 {
        return Err(bad(
            1,
            "expected a header with an x column and at least one series, e.g. iteration,mean_ttd"
                .into(),
        ));
    }
    let mut series: Vec<(String, Vec<(f64, f64)>)> =
        names[1..].iter().map(|n| (n.clone(), Vec::new())).collect();
    for (i, line) in lines {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != names.len() {
            return Err(bad(
                i + 1,
                format!("expected {} cells, found {}", names.len(), cells.len()),
            ));
        }
        let number = |column: usize| -> Result<Option<f64>, VizError> {
            let cell = cells[column];
            if cell.is_empty() {
                return Ok(None);
            }
            match cell.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(Some(v)),
                _ => Err(bad(
                    i + 1,
                    format!("column '{}': '{cell}' is not a finite number", names[column]),
                )),
            }
        };
        let Some(x) = number(0)? else {
            return Err(bad(i + 1, format!("the x column '{}' is empty", names[0])));
        };
        for (s, points) in series.iter_mut().enumerate() {
            if let Some(y) = number(s + 1)? {
                points.1.push((x, y));
            }
        }
    }
    if series.iter().all(|(_, p)| p.is_empty()) {
        return Err(VizError::Empty(format!("{source} has no data rows")));
    }
    Ok(Curve { x_label: names[0].clone(), series })
}

const PANEL_HEIGHT: u32 = 220;
const WIDTH: u32 = 900;

fn size(curve: &Curve) -> (u32, u32) {
    (WIDTH, 40 + PANEL_HEIGHT * curve.series.len() as u32)
}

fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
}

/// `(lo, hi)` padded by 5%, or a unit range around a constant.
fn padded(values: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let lo = values.clone().fold(f64::INFINITY, f64::min);
    let hi = values.fold(f64::NEG_INFINITY, f64::max);
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

fn paint<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    curve: &Curve,
    title: &str,
) -> Result<(), VizError> {
    let ink = rgb(palette::INK);
    root.fill(&WHITE).map_err(draw_err)?;
    root.draw(&Text::new(title.to_string(), (16, 12), ("sans-serif", 17).into_font().color(&ink)))
        .map_err(draw_err)?;
    let body = root.margin(40, 0, 0, 0);
    let panels = body.split_evenly((curve.series.len(), 1));
    let (x_lo, x_hi) = padded(
        curve
            .series
            .iter()
            .flat_map(|(_, p)| p.iter().map(|q| q.0))
            .collect::<Vec<_>>()
            .into_iter(),
    );
    for (i, ((name, points), panel)) in curve.series.iter().zip(panels).enumerate() {
        let (y_lo, y_hi) = padded(points.iter().map(|p| p.1));
        let last = i + 1 == curve.series.len();
        let mut chart = ChartBuilder::on(&panel)
            .margin_left(10)
            .margin_right(24)
            .margin_top(8)
            .x_label_area_size(if last { 40 } else { 18 })
            .y_label_area_size(80)
            .build_cartesian_2d(x_lo..x_hi, y_lo..y_hi)
            .map_err(draw_err)?;
        let mut mesh = chart.configure_mesh();
        mesh.y_desc(name.as_str())
            .label_style(("sans-serif", 12).into_font().color(&ink))
            .axis_desc_style(("sans-serif", 14).into_font().color(&ink))
            .bold_line_style(RGBColor(225, 225, 225))
            .light_line_style(RGBColor(245, 245, 245))
            .y_labels(5)
            .x_labels(10);
        if last {
            mesh.x_desc(curve.x_label.as_str());
        }
        mesh.draw().map_err(draw_err)?;
        let colour = rgb(palette::SERIES[i % palette::SERIES.len()]);
        chart
            .draw_series(LineSeries::new(points.iter().copied(), colour.stroke_width(2)))
            .map_err(draw_err)?;
        if points.len() == 1 {
            chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 3, colour.filled())))
                .map_err(draw_err)?;
        }
    }
    Ok(())
}

/// `curve` as an SVG document titled `title`.
pub fn curve_plot_svg(curve: &Curve, title: &str) -> Result<String, VizError> {
    render_svg(size(curve), |root| paint(root, curve, title))
}

/// `curve` as a PNG file's bytes, titled `title`.
pub fn curve_plot_png(curve: &Curve, title: &str) -> Result<Vec<u8>, VizError> {
    render_png(size(curve), |root| paint(root, curve, title))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_series_and_gaps() {
        let c = parse_curve_csv(
            "iteration,mean_ttd,loss\n0,14.2,0.9\n10,,0.5\n20,12.5,0.4\n",
            "log.csv",
        )
        .unwrap();
        assert_eq!(c.x_label, "iteration");
        assert_eq!(c.series[0], ("mean_ttd".to_string(), vec![(0.0, 14.2), (20.0, 12.5)]));
        assert_eq!(c.series[1].1.len(), 3);
    }

    #[test]
    fn errors_name_the_line() {
        let check = |text: &str, expected: &str| {
            assert_eq!(
                parse_curve_csv(text, "log.csv").unwrap_err().to_string(),
                expected,
                "{text}"
            );
        };
        check("", "nothing to draw: log.csv is empty");
        check(
            "iteration\n1\n",
            "bad input: log.csv:1: expected a header with an x column and at least one series, e.g. iteration,mean_ttd",
        );
        check("i,a\n1,2\n3\n", "bad input: log.csv:3: expected 2 cells, found 1");
        check("i,a\n1,x\n", "bad input: log.csv:2: column 'a': 'x' is not a finite number");
        check("i,a\n1,NaN\n", "bad input: log.csv:2: column 'a': 'NaN' is not a finite number");
        check("i,a\n,2\n", "bad input: log.csv:2: the x column 'i' is empty");
        check("i,a\n", "nothing to draw: log.csv has no data rows");
    }

    #[test]
    fn draws_svg_and_png() {
        let c = parse_curve_csv(
            "iteration,mean_ttd,loss\n0,14.2,0.9\n10,13.1,0.5\n20,12.5,0.4\n",
            "log.csv",
        )
        .unwrap();
        let svg = curve_plot_svg(&c, "training").unwrap();
        assert!(svg.contains("mean_ttd") && svg.contains("loss") && svg.contains("iteration"));
        assert!(svg.contains("<polyline"), "line series drawn");
        let png = curve_plot_png(&c, "training").unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }
}
