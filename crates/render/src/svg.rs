//! A small SVG writer: elements with attributes, nesting, text, and XML escaping. Coordinates
//! are written with one decimal (a tenth of a pixel), which keeps files small.

use std::fmt::{Display, Write as _};

/// One element being built: a tag name and its attributes in insertion order.
#[derive(Debug, Clone)]
pub struct Element {
    name: &'static str,
    attrs: Vec<(&'static str, String)>,
}

impl Element {
    /// A new element `<name>` without attributes.
    pub fn new(name: &'static str) -> Self {
        Self {
            name,
            attrs: Vec::new(),
        }
    }

    /// Adds an attribute (the value is escaped when written).
    pub fn attr(mut self, key: &'static str, value: impl Display) -> Self {
        self.attrs.push((key, value.to_string()));
        self
    }

    /// Adds a numeric attribute with one decimal.
    pub fn num(self, key: &'static str, value: f64) -> Self {
        self.attr(key, Num(value))
    }

    /// Adds an attribute only when `value` is `Some`.
    pub fn attr_opt(self, key: &'static str, value: Option<impl Display>) -> Self {
        match value {
            Some(v) => self.attr(key, v),
            None => self,
        }
    }
}

/// A number formatted with at most one decimal and no trailing `.0` or negative zero.
#[derive(Debug, Clone, Copy)]
pub struct Num(pub f64);

impl Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = (self.0 * 10.0).round() / 10.0;
        let r = if r == 0.0 { 0.0 } else { r };
        if r.fract() == 0.0 {
            write!(f, "{}", r as i64)
        } else {
            write!(f, "{r:.1}")
        }
    }
}

/// An SVG document being written.
#[derive(Debug)]
pub struct SvgDoc {
    buf: String,
    open: Vec<&'static str>,
}

fn escape_into(out: &mut String, s: &str) {
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
}

impl SvgDoc {
    /// Starts a document of `width` × `height` pixels (viewBox in the same units).
    pub fn new(width: u32, height: u32) -> Self {
        let mut doc = Self {
            buf: String::with_capacity(1 << 16),
            open: Vec::new(),
        };
        doc.buf
            .push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
        doc.open(
            Element::new("svg")
                .attr("xmlns", "http://www.w3.org/2000/svg")
                .attr("width", width)
                .attr("height", height)
                .attr("viewBox", format!("0 0 {width} {height}")),
        );
        doc
    }

    fn start_tag(&mut self, e: &Element) {
        self.buf.push('<');
        self.buf.push_str(e.name);
        for (k, v) in &e.attrs {
            self.buf.push(' ');
            self.buf.push_str(k);
            self.buf.push_str("=\"");
            escape_into(&mut self.buf, v);
            self.buf.push('"');
        }
    }

    /// Writes an element without children (`<path .../>`).
    pub fn leaf(&mut self, e: Element) {
        self.start_tag(&e);
        self.buf.push_str("/>\n");
    }

    /// Opens an element; children follow until [`SvgDoc::close`].
    pub fn open(&mut self, e: Element) {
        self.start_tag(&e);
        self.buf.push_str(">\n");
        self.open.push(e.name);
    }

    /// Closes the innermost open element.
    pub fn close(&mut self) {
        if let Some(name) = self.open.pop() {
            let _ = writeln!(self.buf, "</{name}>");
        }
    }

    /// Writes an element whose only child is escaped text (`<text ...>label</text>`).
    pub fn text(&mut self, e: Element, content: &str) {
        self.start_tag(&e);
        self.buf.push('>');
        escape_into(&mut self.buf, content);
        let _ = writeln!(self.buf, "</{}>", e.name);
    }

    /// Closes every open element and returns the document.
    pub fn finish(mut self) -> String {
        while !self.open.is_empty() {
            self.close();
        }
        self.buf
    }
}

/// Path data (`d` attribute) built from pixel coordinates.
#[derive(Debug, Default, Clone)]
pub struct PathData(String);

impl PathData {
    pub fn new() -> Self {
        Self::default()
    }

    /// A polyline through `points` (`M` then `L`s); `close` adds `Z`.
    pub fn polyline(points: impl IntoIterator<Item = (f64, f64)>, close: bool) -> Self {
        let mut d = Self::new();
        for (i, (x, y)) in points.into_iter().enumerate() {
            if i == 0 {
                d.move_to(x, y);
            } else {
                d.line_to(x, y);
            }
        }
        if close && !d.is_empty() {
            d.close();
        }
        d
    }

    pub fn move_to(&mut self, x: f64, y: f64) {
        let _ = write!(self.0, "M{} {}", Num(x), Num(y));
    }

    pub fn line_to(&mut self, x: f64, y: f64) {
        let _ = write!(self.0, "L{} {}", Num(x), Num(y));
    }

    pub fn close(&mut self) {
        self.0.push('Z');
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

impl Display for PathData {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_short_and_escaping_is_applied() {
        assert_eq!(Num(1.0).to_string(), "1");
        assert_eq!(Num(-0.04).to_string(), "0");
        assert_eq!(Num(2.26).to_string(), "2.3");
        let mut doc = SvgDoc::new(10, 20);
        doc.text(Element::new("text").attr("x", "a\"b"), "x < y & z");
        let s = doc.finish();
        assert!(s.contains("x=\"a&quot;b\""), "{s}");
        assert!(s.contains(">x &lt; y &amp; z</text>"), "{s}");
        assert!(s.trim_end().ends_with("</svg>"), "{s}");
        assert!(s.contains("viewBox=\"0 0 10 20\""));
    }

    #[test]
    fn path_data_from_points() {
        let d = PathData::polyline([(0.0, 0.0), (1.25, 2.0), (3.0, 4.0)], true);
        assert_eq!(d.to_string(), "M0 0L1.3 2L3 4Z");
        assert!(PathData::polyline([], true).is_empty());
    }
}
