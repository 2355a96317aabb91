//! Pictures of runs: self-contained HTML replays, single-frame snapshots and table plots.
//!
//! - [`replay_html`]: one HTML file (inline canvas and script, no network) that plays a run's
//!   [`Frame`](dcmrta_sim::Frame)s: the layout, robots coloured by phase with a line to their
//!   goal, the queue's unallocated pickups and drops, collisions flashed, a clock, play/pause,
//!   speed and a timeline. Long runs are subsampled so the file stays a few MB.
//! - [`snapshot_svg`] / [`snapshot_png`]: one frame as a picture (the paper's Fig. 3).
//! - [`table_plot_svg`] / [`table_plot_png`]: a [`Table`](dcmrta_sim::table::Table) as grouped
//!   bars with 95% CI whiskers and the candidate's % improvement.
//! - [`parse_curve_csv`] / [`curve_plot_svg`] / [`curve_plot_png`]: a learning-curve log as
//!   one line chart per series.
//!
//! Everything here is a pure function from values to a `String` or PNG bytes: no files, no
//! clock. Text in PNGs is drawn with DejaVu Sans, compiled in (`fonts/`, Bitstream Vera
//! licence), so pictures do not depend on the fonts of the machine that draws them; SVGs name
//! the `sans-serif` family and leave the font to the viewer.
//!
//! All pictures share one [`palette`], so a test can find robots and shelves by colour.

mod curve;
mod draw;
pub mod palette;
mod plot;
mod replay;
mod snapshot;
mod typeset;

pub use curve::{Curve, curve_plot_png, curve_plot_svg, parse_curve_csv};
pub use plot::{table_plot_png, table_plot_svg};
pub use replay::{ReplayOptions, ReplayRecorder, replay_html};
pub use snapshot::{SnapshotOptions, nearest_frame, snapshot_png, snapshot_svg};

use thiserror::Error;

/// Why a picture could not be made.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum VizError {
    /// There is nothing to draw (no frames, an empty table, ...).
    #[error("nothing to draw: {0}")]
    Empty(String),
    /// The drawing backend failed.
    #[error("drawing failed: {0}")]
    Draw(String),
    /// The input data is malformed (the message says where and why).
    #[error("bad input: {0}")]
    Input(String),
    /// The picture is larger than a bitmap may be.
    #[error("picture too large: {0}")]
    TooLarge(String),
}

/// DejaVu Sans (Book), the font every PNG's text is drawn with.
const FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");

/// Registers [`FONT`] with plotters as `sans-serif` (once per process). Plotters keeps fonts in
/// a process-wide table, so this is the one piece of shared state; it is idempotent.
fn ensure_font() -> Result<(), VizError> {
    use std::sync::OnceLock;
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        use plotters::style::{FontStyle, register_font};
        [FontStyle::Normal, FontStyle::Bold]
            .into_iter()
            .all(|style| register_font("sans-serif", style, FONT).is_ok())
    });
    if ok { Ok(()) } else { Err(VizError::Draw("the built-in font could not be loaded".into())) }
}

/// Turns a plotters drawing error into a [`VizError`].
fn draw_err<E: std::fmt::Debug>(e: E) -> VizError {
    VizError::Draw(format!("{e:?}"))
}

/// Encodes a packed RGB buffer as PNG.
fn encode_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>, VizError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::High);
    let mut writer = encoder.write_header().map_err(|e| VizError::Draw(format!("PNG: {e}")))?;
    writer.write_image_data(rgb).map_err(|e| VizError::Draw(format!("PNG: {e}")))?;
    writer.finish().map_err(|e| VizError::Draw(format!("PNG: {e}")))?;
    Ok(out)
}

/// Largest bitmap drawn, in pixels (about 200 MB of RGB).
const MAX_PIXELS: u64 = 64_000_000;

/// Draws with a plotters bitmap backend (its text typeset by [`typeset::Typeset`]) into a
/// fresh white RGB buffer and encodes it as PNG.
fn render_png(
    size: (u32, u32),
    draw: impl FnOnce(
        plotters::drawing::DrawingArea<
            typeset::Typeset<plotters::backend::BitMapBackend<'_>>,
            plotters::coord::Shift,
        >,
    ) -> Result<(), VizError>,
) -> Result<Vec<u8>, VizError> {
    use plotters::prelude::*;
    let (w, h) = size;
    if u64::from(w) * u64::from(h) > MAX_PIXELS || w == 0 || h == 0 {
        return Err(VizError::TooLarge(format!("{w}×{h} pixels")));
    }
    ensure_font()?;
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    {
        let backend = typeset::Typeset::new(BitMapBackend::with_buffer(&mut buf, (w, h)))
            .ok_or_else(|| VizError::Draw("the built-in font could not be loaded".into()))?;
        let root = backend.into_drawing_area();
        draw(root.clone())?;
        root.present().map_err(draw_err)?;
    }
    encode_png(&buf, w, h)
}

/// Draws with the plotters SVG backend and returns the document.
fn render_svg(
    size: (u32, u32),
    draw: impl FnOnce(
        plotters::drawing::DrawingArea<plotters::backend::SVGBackend<'_>, plotters::coord::Shift>,
    ) -> Result<(), VizError>,
) -> Result<String, VizError> {
    use plotters::prelude::*;
    ensure_font()?;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, size).into_drawing_area();
        draw(root.clone())?;
        root.present().map_err(draw_err)?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn font_registers_and_pngs_encode() {
        ensure_font().unwrap();
        ensure_font().unwrap();
        let png = render_png((4, 3), |_| Ok(())).unwrap();
        let decoder = png::Decoder::new(std::io::Cursor::new(png));
        let reader = decoder.read_info().unwrap();
        assert_eq!((reader.info().width, reader.info().height), (4, 3));
        assert!(matches!(render_png((0, 3), |_| Ok(())), Err(VizError::TooLarge(_))));
    }
}
