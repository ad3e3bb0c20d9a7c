//! Pictures for people: top-down scene renderings like the paper's figures (map, agents,
//! past, ground-truth future, predicted modes coloured by confidence) and training-curve plots,
//! as SVG or PNG.
//!
//! The SVG is written by this crate; the PNG is that SVG rasterised by resvg with an embedded
//! font (Noto Sans, Apache-2.0, from the `ttf-noto-sans` crate), so the two formats show the same
//! picture and no system font is ever needed.
//!
//! - [`topdown`]: [`render_scene_svg`], [`render_scene_png`], [`write_scene`] and their
//!   [`SceneRender`] options.
//! - [`plot`]: [`plot_curves`], [`plot_curves_svg`], [`write_plot`] of [`Series`].
//! - [`color`]: colours and the viridis scale.
//! - [`raster`]: SVG to PNG and a PNG decoder for checks.
//! - `svg`, `font`, `ticks`: the SVG writer, the embedded font, nice axis numbers.

pub mod color;
pub mod error;
mod font;
pub mod plot;
pub mod raster;
mod svg;
mod ticks;
pub mod topdown;

use std::path::Path;

pub use error::RenderError;
pub use plot::{PlotOptions, Series, YAxis, plot_curves, plot_curves_svg, write_plot};
pub use topdown::{
    Centre, ImageFormat, Radius, SceneRender, Targets, render_scene_png, render_scene_svg,
    write_scene,
};

/// Writes `bytes` to `path` through a temporary file and a rename, so that a reader never sees
/// half a picture.
fn write_file(path: &Path, bytes: &[u8]) -> Result<(), RenderError> {
    let io = |source| RenderError::Io {
        path: path.to_path_buf(),
        source,
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io(e)
    })
}
