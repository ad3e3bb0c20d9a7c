//! SVG to PNG with resvg, text shaped with the embedded font only.

use resvg::{tiny_skia, usvg};

use crate::error::RenderError;
use crate::font;

/// Rasterises an SVG document (as this crate writes them: pixel-sized `width`/`height`) to a
/// PNG of the same size, on a white background.
pub fn svg_to_png(svg: &str) -> Result<Vec<u8>, RenderError> {
    let options = usvg::Options {
        fontdb: font::database(),
        font_family: "Noto Sans".to_owned(),
        ..usvg::Options::default()
    };
    let tree = usvg::Tree::from_str(svg, &options).map_err(|e| RenderError::Svg(e.to_string()))?;
    let size = tree.size().to_int_size();
    let mut pixmap = tiny_skia::Pixmap::new(size.width(), size.height()).ok_or_else(|| {
        RenderError::Raster(format!(
            "cannot allocate a {}x{} pixmap",
            size.width(),
            size.height()
        ))
    })?;
    pixmap.fill(tiny_skia::Color::WHITE);
    resvg::render(&tree, tiny_skia::Transform::default(), &mut pixmap.as_mut());
    pixmap
        .encode_png()
        .map_err(|e| RenderError::Raster(format!("PNG encoding: {e}")))
}

/// A decoded PNG as RGBA rows, for tests and checks of what was drawn.
#[derive(Debug, Clone)]
pub struct DecodedPng {
    pub width: u32,
    pub height: u32,
    /// `height` rows of `width` RGBA pixels (not premultiplied).
    pub rgba: Vec<u8>,
}

impl DecodedPng {
    /// Decodes PNG bytes.
    pub fn decode(bytes: &[u8]) -> Result<Self, RenderError> {
        let pixmap = tiny_skia::Pixmap::decode_png(bytes)
            .map_err(|e| RenderError::Raster(format!("PNG decoding: {e}")))?;
        let rgba = pixmap
            .pixels()
            .iter()
            .flat_map(|p| {
                let c = p.demultiply();
                [c.red(), c.green(), c.blue(), c.alpha()]
            })
            .collect();
        Ok(Self {
            width: pixmap.width(),
            height: pixmap.height(),
            rgba,
        })
    }

    /// The RGB colour at `(x, y)`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 4 * (y as usize * self.width as usize + x as usize);
        [self.rgba[i], self.rgba[i + 1], self.rgba[i + 2]]
    }

    /// How many pixels are within `tol` (per channel) of `rgb`.
    pub fn count_near(&self, rgb: [u8; 3], tol: u8) -> usize {
        self.rgba
            .chunks_exact(4)
            .filter(|p| (0..3).all(|c| p[c].abs_diff(rgb[c]) <= tol))
            .count()
    }

    /// Number of distinct RGB colours (a blank picture has one).
    pub fn distinct_colours(&self) -> usize {
        let mut set = std::collections::HashSet::new();
        for p in self.rgba.chunks_exact(4) {
            set.insert([p[0], p[1], p[2]]);
        }
        set.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_renders_with_the_embedded_font() {
        let svg = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"120\" height=\"40\">\
             <text x=\"4\" y=\"28\" font-family=\"{}\" font-size=\"24\" fill=\"#000000\">Hello</text></svg>",
            font::FAMILY
        );
        let png = svg_to_png(&svg).unwrap();
        let img = DecodedPng::decode(&png).unwrap();
        assert_eq!((img.width, img.height), (120, 40));
        // Glyphs were drawn: dark pixels exist (a missing font draws nothing).
        assert!(img.count_near([0, 0, 0], 60) > 50);
    }

    #[test]
    fn unparsable_svg_is_an_error() {
        assert!(matches!(svg_to_png("<svg"), Err(RenderError::Svg(_))));
    }
}
