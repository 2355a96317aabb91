//! `dcmrta layout`: list the built-in layouts or show one.

use dcmrta_layout::{BUILTIN_NAMES, CellKind};

use crate::args::LayoutArgs;
use crate::error::CliError;
use crate::{output, resolve};

pub fn run(a: &LayoutArgs) -> Result<(), CliError> {
    let Some(spec) = &a.layout else {
        return output::print(&format!(
            "Built-in layouts: {}\n\
             Parametric: direct:WxH (obstacle-free), gen:WxH (generated warehouse).\n\
             Files: .cfg (SBPL), .map (MovingAI), .lp (asprilo), .json (JSON grid).\n",
            BUILTIN_NAMES.join(", ")
        ));
    };
    let layout = resolve::layout(spec)?;
    if a.json {
        return output::print(&(dcmrta_layout::to_json(&layout) + "\n"));
    }
    let count = |k| layout.kinds().iter().filter(|&&c| c == k).count();
    let summary = format!(
        "{}: {}×{} cells ({} m each), {} free, {} blocked, {} pickup, {} drop; main area {} cells; \
         task regions: {} pickup, {} drop cells\n",
        layout.name(),
        layout.width(),
        layout.height(),
        layout.cell_size_m(),
        count(CellKind::Free),
        count(CellKind::Blocked),
        count(CellKind::Pickup),
        count(CellKind::Drop),
        layout.main_area().len(),
        layout.pickup_region().len(),
        layout.drop_region().len(),
    );
    output::print(&(summary + &layout.to_ascii()))
}
