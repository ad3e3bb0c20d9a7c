//! The embedded font: Noto Sans Regular and Bold from the `ttf-noto-sans` crate (the fonts are
//! under the Apache License 2.0). The PNG rasteriser loads only these faces, never system
//! fonts, so a picture looks the same on every machine; the SVG names the same family first.

use std::sync::{Arc, OnceLock};

use resvg::usvg::fontdb;

/// The family every text element asks for; viewers without Noto Sans fall back to sans-serif.
pub const FAMILY: &str = "Noto Sans, DejaVu Sans, Arial, sans-serif";

/// The font database with the embedded faces only (built once).
pub fn database() -> Arc<fontdb::Database> {
    static DB: OnceLock<Arc<fontdb::Database>> = OnceLock::new();
    DB.get_or_init(|| {
        let mut db = fontdb::Database::new();
        db.load_font_data(ttf_noto_sans::REGULAR.to_vec());
        db.load_font_data(ttf_noto_sans::BOLD.to_vec());
        db.set_sans_serif_family("Noto Sans");
        Arc::new(db)
    })
    .clone()
}

/// Approximate advance width of `text` at `font_size` px in Noto Sans (for layout only: legend
/// columns and label boxes). Uses per-class averages of the face's advance widths.
pub fn text_width(text: &str, font_size: f64) -> f64 {
    let em: f64 = text
        .chars()
        .map(|c| match c {
            'i' | 'j' | 'l' | '!' | '|' | '.' | ',' | ':' | ';' | '\'' => 0.27,
            'f' | 't' | 'r' | 'I' | '(' | ')' | '[' | ']' | ' ' | '-' => 0.34,
            'm' | 'w' | 'M' | 'W' => 0.86,
            c if c.is_ascii_digit() => 0.57,
            c if c.is_ascii_uppercase() => 0.66,
            _ => 0.56,
        })
        .sum();
    em * font_size
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_database_holds_only_the_embedded_faces() {
        let db = database();
        assert_eq!(db.len(), 2);
        assert!(
            db.faces()
                .all(|f| f.families.iter().any(|(n, _)| n == "Noto Sans"))
        );
        assert!(text_width("minADE", 10.0) > text_width("ill", 10.0));
    }
}
