//! `dcmrta plot curve`: a learning-curve log as a picture.

use dcmrta_viz::{curve_plot_png, curve_plot_svg, parse_curve_csv};

use crate::args::{PlotArgs, PlotWhat};
use crate::error::CliError;

pub fn run(a: &PlotArgs) -> Result<(), CliError> {
    let PlotWhat::Curve(c) = &a.what;
    let extension = c.out.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    if !matches!(extension.as_deref(), Some("svg" | "png")) {
        return Err(CliError::Usage(format!(
            "--out {}: the picture's name must end in .svg or .png",
            c.out.display()
        )));
    }
    let text = std::fs::read_to_string(&c.log).map_err(CliError::io(&c.log))?;
    let name = c.log.display().to_string();
    let curve = parse_curve_csv(&text, &name).map_err(|e| CliError::Usage(e.to_string()))?;
    let title = c.title.clone().unwrap_or_else(|| format!("learning curve: {name}"));
    let bytes = if extension.as_deref() == Some("svg") {
        curve_plot_svg(&curve, &title).map(String::into_bytes)
    } else {
        curve_plot_png(&curve, &title)
    }
    .map_err(|e| CliError::Usage(e.to_string()))?;
    std::fs::write(&c.out, bytes).map_err(CliError::io(&c.out))?;
    eprintln!("plot: {} ({} series)", c.out.display(), curve.series.len());
    Ok(())
}
