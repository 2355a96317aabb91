//! A comparison table as grouped bars: one group per table line (layout row and robot count),
//! one bar per policy (mean total TTD), 95% CI whiskers, and above each group the candidate's
//! % improvement over each other policy (paired per seed, mean ± 95% CI).

use dcmrta_sim::table::Table;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::palette::{self, Rgb};
use crate::{VizError, draw_err, render_png, render_svg};

fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
}

/// An improvement whose CI lies above zero.
const BETTER: Rgb = (0, 115, 40);
/// An improvement whose CI lies below zero.
const WORSE: Rgb = (180, 20, 20);

fn size(table: &Table) -> (u32, u32) {
    let groups = table.lines.len() as u32;
    // Wide enough for the bars and for the widest improvement label (about 7 px a character
    // at 13 px).
    let label = (0..table.lines.len())
        .flat_map(|l| labels(table, l))
        .map(|(text, _)| text.chars().count() as u32)
        .max()
        .unwrap_or(0);
    let per_group = (34 * table.spec.policies.len().max(2) as u32 + 24).max(7 * label + 14);
    ((groups * per_group + 140).clamp(900, 6000), 640)
}

fn check(table: &Table) -> Result<(), VizError> {
    if table.lines.is_empty() || table.spec.policies.is_empty() {
        return Err(VizError::Empty("the table has no lines or no policies".into()));
    }
    if table.lines.iter().any(|l| l.ttd.len() != table.spec.policies.len()) {
        return Err(VizError::Draw("a table line has a different number of policies".into()));
    }
    Ok(())
}

/// The improvement labels of one line, bottom to top, with their colours.
fn labels(table: &Table, line: usize) -> Vec<(String, Rgb)> {
    let others = table.spec.policies.len() - 1;
    table.lines[line]
        .improvement
        .iter()
        .enumerate()
        .filter_map(|(p, s)| s.map(|s| (p, s)))
        .map(|(p, s)| {
            let ci = s.ci95.map_or(String::new(), |c| format!(" ± {c:.1}"));
            let text = if others == 1 {
                format!("{:+.1}{ci} %", s.mean)
            } else {
                format!("vs {}: {:+.1}{ci} %", table.spec.policies[p].to_uppercase(), s.mean)
            };
            let colour = match s.ci95 {
                Some(c) if s.mean - c > 0.0 => BETTER,
                Some(c) if s.mean + c < 0.0 => WORSE,
                _ => palette::INK,
            };
            (text, colour)
        })
        .collect()
}

fn paint<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, table: &Table) -> Result<(), VizError> {
    let spec = &table.spec;
    let ink = rgb(palette::INK);
    let policies = spec.policies.len();
    let cand = spec.policies[spec.candidate].to_uppercase();
    root.fill(&WHITE).map_err(draw_err)?;

    // Title, what the rows ran with, and the legend.
    let mut navs: Vec<&str> =
        spec.rows.iter().filter(|r| r.label != "Direct").map(|r| r.nav.as_str()).collect();
    navs.dedup();
    let direct = spec.rows.iter().any(|r| r.label == "Direct");
    let nav = match (navs.is_empty(), direct) {
        (true, _) => "direct".to_string(),
        (false, true) => format!("{} (Direct row: direct)", navs.join(", ")),
        (false, false) => navs.join(", "),
    };
    let title = format!(
        "Total travel delay for {} tasks (queue {}), mean ± 95% CI over {} seed{} · navigation {nav}",
        spec.tasks,
        spec.queue,
        spec.seeds.len(),
        if spec.seeds.len() == 1 { "" } else { "s" }
    );
    root.draw(&Text::new(title, (16, 12), ("sans-serif", 17).into_font().color(&ink)))
        .map_err(draw_err)?;
    let mut x = 16;
    let font = ("sans-serif", 14).into_font().color(&ink);
    for (p, name) in spec.policies.iter().enumerate() {
        let c = rgb(palette::SERIES[p % palette::SERIES.len()]);
        root.draw(&Rectangle::new([(x, 42), (x + 14, 56)], c.filled())).map_err(draw_err)?;
        let label = name.to_uppercase();
        root.draw(&Text::new(
            label.clone(),
            (x + 20, 49),
            font.pos(Pos::new(HPos::Left, VPos::Center)),
        ))
        .map_err(draw_err)?;
        let (w, _) = root.estimate_text_size(&label, &font).map_err(draw_err)?;
        x += 20 + w as i32 + 24;
    }
    if policies > 1 {
        let others: Vec<String> = spec
            .policies
            .iter()
            .enumerate()
            .filter(|&(p, _)| p != spec.candidate)
            .map(|(_, n)| n.to_uppercase())
            .collect();
        let note = format!(
            "labels: % improvement of {cand} over {} (paired per seed, mean ± 95% CI; green/red: CI above/below 0)",
            others.join(", ")
        );
        root.draw(&Text::new(note, (x + 8, 49), font.pos(Pos::new(HPos::Left, VPos::Center))))
            .map_err(draw_err)?;
    }

    let plot_area = root.margin(70, 0, 0, 0);
    let groups = table.lines.len();
    let label_rows = if policies > 2 { policies - 1 } else { 1 };
    let top = table
        .lines
        .iter()
        .flat_map(|l| l.ttd.iter().map(|s| s.mean + s.ci95.unwrap_or(0.0)))
        .fold(0.0f64, f64::max);
    let top = if top > 0.0 && top.is_finite() { top } else { 1.0 };
    let y_max = top * (1.08 + 0.06 * label_rows as f64);
    let mut chart = ChartBuilder::on(&plot_area)
        .margin_left(10)
        .margin_right(20)
        .margin_top(6)
        .x_label_area_size(52)
        .y_label_area_size(72)
        .build_cartesian_2d(0f64..groups as f64, 0f64..y_max)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .y_labels(8)
        .y_desc("total TTD (s)")
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style(("sans-serif", 13).into_font().color(&ink))
        .axis_desc_style(("sans-serif", 14).into_font().color(&ink))
        .bold_line_style(RGBColor(225, 225, 225))
        .light_line_style(RGBColor(245, 245, 245))
        .draw()
        .map_err(draw_err)?;

    let slot = 0.8 / policies as f64;
    for (g, line) in table.lines.iter().enumerate() {
        let g0 = g as f64 + 0.1;
        // A faint separator between layout rows.
        if g > 0 && table.lines[g - 1].label != line.label {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(g as f64, 0.0), (g as f64, y_max)],
                    RGBColor(200, 200, 200).stroke_width(1),
                )))
                .map_err(draw_err)?;
        }
        let mut group_top = 0.0f64;
        for (p, s) in line.ttd.iter().enumerate() {
            let colour = rgb(palette::SERIES[p % palette::SERIES.len()]);
            let (x0, x1) =
                (g0 + p as f64 * slot + 0.06 * slot, g0 + (p + 1) as f64 * slot - 0.06 * slot);
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x0, 0.0), (x1, s.mean)],
                    colour.filled(),
                )))
                .map_err(draw_err)?;
            group_top = group_top.max(s.mean);
            if let Some(ci) = s.ci95 {
                let xc = (x0 + x1) / 2.0;
                let (lo, hi) = ((s.mean - ci).max(0.0), s.mean + ci);
                let cap = (x1 - x0) * 0.25;
                let style = ink.stroke_width(2);
                chart
                    .draw_series([
                        PathElement::new(vec![(xc, lo), (xc, hi)], style),
                        PathElement::new(vec![(xc - cap, lo), (xc + cap, lo)], style),
                        PathElement::new(vec![(xc - cap, hi), (xc + cap, hi)], style),
                    ])
                    .map_err(draw_err)?;
                group_top = group_top.max(hi);
            }
        }
        let centre = g as f64 + 0.5;
        for (i, (text, colour)) in labels(table, g).into_iter().enumerate() {
            let style = ("sans-serif", 13)
                .into_font()
                .color(&rgb(colour))
                .pos(Pos::new(HPos::Center, VPos::Bottom));
            let element = EmptyElement::at((centre, group_top))
                + Text::new(text, (0, -6 - 17 * i as i32), style);
            chart.draw_series(std::iter::once(element)).map_err(draw_err)?;
        }
        // Group label under the axis: layout row, then robot count.
        let (px, py) = chart.backend_coord(&(centre, 0.0));
        let centred = |size| {
            ("sans-serif", size).into_font().color(&ink).pos(Pos::new(HPos::Center, VPos::Top))
        };
        root.draw(&Text::new(line.label.clone(), (px, py + 8), centred(15))).map_err(draw_err)?;
        root.draw(&Text::new(format!("{} robots", line.robots), (px, py + 27), centred(12)))
            .map_err(draw_err)?;
    }
    Ok(())
}

/// `table` as an SVG document.
pub fn table_plot_svg(table: &Table) -> Result<String, VizError> {
    check(table)?;
    render_svg(size(table), |root| paint(root, table))
}

/// `table` as a PNG file's bytes.
pub fn table_plot_png(table: &Table) -> Result<Vec<u8>, VizError> {
    check(table)?;
    render_png(size(table), |root| paint(root, table))
}

#[cfg(test)]
mod tests {
    use super::*;
    use dcmrta_sim::table::{RowSpec, TableSpec, aggregate};

    fn table(policies: &[&str]) -> Table {
        let spec = TableSpec {
            rows: vec![
                RowSpec { label: "Direct".into(), layout: "direct".into(), nav: "direct".into() },
                RowSpec { label: "A".into(), layout: "A".into(), nav: "astar".into() },
            ],
            robots: vec![10, 100],
            policies: policies.iter().map(|p| p.to_string()).collect(),
            candidate: policies.len() - 1,
            seeds: vec![1, 2, 3],
            tasks: 50,
            queue: 10,
        };
        let results: Vec<_> = spec
            .jobs()
            .iter()
            .map(|j| {
                (
                    *j,
                    1000.0 + 100.0 * j.row as f64 - 40.0 * j.policy as f64
                        + 7.0 * j.seed as f64
                        + j.robots as f64,
                )
            })
            .collect();
        aggregate(&spec, &results).unwrap()
    }

    #[test]
    fn labels_show_improvement_with_ci_and_significance() {
        let t = table(&["mpdm", "rbts"]);
        let l = labels(&t, 0);
        assert_eq!(l.len(), 1);
        assert!(l[0].0.starts_with("+3.") && l[0].0.ends_with(" %"), "{l:?}");
        assert_eq!(l[0].1, BETTER);
        let t = table(&["random", "mpdm", "rbts"]);
        let l = labels(&t, 2);
        assert_eq!(l.len(), 2);
        assert!(l[0].0.starts_with("vs RANDOM: +"), "{l:?}");
    }

    #[test]
    fn svg_has_bars_whiskers_labels() {
        let t = table(&["mpdm", "rbts"]);
        let svg = table_plot_svg(&t).unwrap();
        assert!(svg.starts_with("<svg"));
        for text in
            ["MPDM", "RBTS", "Direct", "100 robots", "total TTD (s)", "% improvement of RBTS"]
        {
            assert!(svg.contains(text), "{text}");
        }
        let bars = svg.matches(&palette::hex(palette::SERIES[1]).to_uppercase()).count()
            + svg.matches(&palette::hex(palette::SERIES[1])).count();
        assert!(bars >= 4, "four RBTS bars and a legend swatch: {bars}");
    }

    #[test]
    fn png_decodes_with_bars_and_text() {
        let t = table(&["mpdm", "rbts"]);
        let png = table_plot_png(&t).unwrap();
        let mut reader = png::Decoder::new(std::io::Cursor::new(png)).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), size(&t));
        let count = |c: Rgb| buf.chunks(3).filter(|p| (p[0], p[1], p[2]) == c).count();
        assert!(count(palette::SERIES[0]) > 5_000 && count(palette::SERIES[1]) > 5_000);
        assert!(
            buf.chunks(3).filter(|p| p[0] < 90 && p[1] < 90 && p[2] < 90).count() > 1_000,
            "text and axes"
        );
        assert!(matches!(
            table_plot_png(&Table { spec: t.spec.clone(), lines: vec![] }),
            Err(VizError::Empty(_))
        ));
    }
}
