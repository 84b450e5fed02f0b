//! gyrocal-plot: what every figure of the toolkit shares.
//!
//! One palette, so that a reader who has learnt that x is red in one figure finds it red in
//! every other: the three axes ([`AXIS`]: x red, y green, z blue), and for what belongs to no
//! axis, [`OTHER`] in turn. A reference (a truth, a "before", a raw rate) is drawn thin in the
//! colour of what it is the reference of ([`styles`]). A figure's key goes in a strip of its
//! own beside the data ([`beside`], [`key`]), so that it covers no point. Figures are SVG
//! written to a `String` ([`svg`]): a program writes it to a file, the certificate puts it in
//! its page, and neither needs a scratch file.

#![warn(missing_docs)]

use plotters::coord::Shift;
use plotters::prelude::*;

pub use plotters;

/// The colour of each axis: x, y, z.
pub const AXIS: [RGBColor; 3] = [
    RGBColor(200, 40, 40),
    RGBColor(30, 120, 30),
    RGBColor(30, 60, 200),
];

/// Colours for what belongs to no axis, in turn.
pub const OTHER: [RGBColor; 4] = [
    RGBColor(90, 90, 90),
    RGBColor(150, 60, 170),
    RGBColor(220, 130, 20),
    RGBColor(20, 150, 160),
];

/// Grey for notes and reference lines that are no series.
pub const NOTE: RGBColor = RGBColor(80, 80, 80);

/// `c` blended with white, keeping `share` of it: an area's fill that a key can show as it is.
pub fn light(c: RGBColor, share: f64) -> RGBColor {
    let blend = |v: u8| (255.0 - (255.0 - f64::from(v)) * share.clamp(0.0, 1.0)).round() as u8;
    RGBColor(blend(c.0), blend(c.1), blend(c.2))
}

/// Where a figure is drawn.
pub type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// A drawing error as text (plotters' errors carry the backend's type).
pub fn failed(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// A figure of `size` pixels drawn by `draw` on a white ground, as SVG text.
pub fn svg(
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> Result<(), String>,
) -> Result<String, String> {
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        root.fill(&WHITE).map_err(failed)?;
        draw(&root)?;
        root.present().map_err(failed)?;
    }
    Ok(text)
}

/// The axis a column or a quantity belongs to: a name of two letters ending in x, y or z (`gx`,
/// `ay`, `mz`), or an Euler angle (roll is about x, pitch about y, heading about z);
/// `truth_`, `before_`, `after_` and `_raw` are looked through.
pub fn axis_of(name: &str) -> Option<usize> {
    let base = name.strip_prefix("truth_").unwrap_or(name);
    let base = base
        .strip_prefix("before_")
        .or_else(|| base.strip_prefix("after_"))
        .unwrap_or(base);
    let base = base.strip_suffix("_raw").unwrap_or(base);
    match base {
        "roll" => return Some(0),
        "pitch" => return Some(1),
        "heading" => return Some(2),
        _ => {}
    }
    let b = base.as_bytes();
    if b.len() != 2 || !b[0].is_ascii_alphabetic() {
        return None;
    }
    match b[1] {
        b'x' => Some(0),
        b'y' => Some(1),
        b'z' => Some(2),
        _ => None,
    }
}

/// How a series is drawn: its colour, and whether it is the thin reference of another.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style {
    /// The colour of the series' axis.
    pub colour: RGBColor,
    /// True for a reference (the truth, or the data before the correction): thin.
    pub thin: bool,
}

impl Style {
    /// The line of this style: 1 pixel for a reference, 2 else.
    pub fn line(self) -> ShapeStyle {
        self.colour.stroke_width(if self.thin { 1 } else { 2 })
    }
}

/// The style of each named series: its axis's colour (others take [`OTHER`] in turn, a
/// `truth_X` the colour of X), thin when it is the reference beside another (`truth_X`,
/// `before_X`, `X_raw`).
pub fn styles(names: &[String]) -> Vec<Style> {
    let mut plain: Vec<&str> = Vec::new();
    names
        .iter()
        .map(|name| {
            let thin =
                name.starts_with("truth_") || name.starts_with("before_") || name.ends_with("_raw");
            let colour = axis_of(name).map_or_else(
                || {
                    let base = name.strip_prefix("truth_").unwrap_or(name);
                    let i = plain.iter().position(|n| *n == base).unwrap_or_else(|| {
                        plain.push(base);
                        plain.len() - 1
                    });
                    OTHER[i % OTHER.len()]
                },
                |a| AXIS[a],
            );
            Style { colour, thin }
        })
        .collect()
}

/// The pixels a key's strip takes beside a panel.
pub const KEY_WIDTH: u32 = 170;

/// `area` split into the panel's part and, at its right, a strip of `width` pixels for the key.
pub fn beside<'a>(area: &Area<'a>, width: u32) -> (Area<'a>, Area<'a>) {
    let total = area.dim_in_pixel().0;
    area.split_horizontally(total.saturating_sub(width))
}

/// How a key's entry is marked: a line (thin or not) or a dot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mark {
    /// A line in a style.
    Line(Style),
    /// A dot of a colour.
    Dot(RGBColor),
}

/// A key: one entry a line, each its mark and its name, from the top of `area`.
pub fn key(area: &Area<'_>, entries: &[(String, Mark)]) -> Result<(), String> {
    for (i, (name, mark)) in entries.iter().enumerate() {
        let y = 40 + 22 * i as i32;
        match *mark {
            Mark::Line(style) => area
                .draw(&PathElement::new(vec![(8, y), (32, y)], style.line()))
                .map_err(failed)?,
            Mark::Dot(c) => area
                .draw(&Circle::new((20, y), 3, c.filled()))
                .map_err(failed)?,
        }
        area.draw(&Text::new(
            name.clone(),
            (40, y - 7),
            ("sans-serif", 13).into_font(),
        ))
        .map_err(failed)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One colour per axis in every figure: a sensor's x, y and z, the Euler angle about each
    /// axis, and a reference (truth, before, raw) in the same colour, thin.
    #[test]
    fn each_axis_has_its_colour_and_a_reference_is_thin() {
        let names: Vec<String> = [
            "gx",
            "truth_heading",
            "heading",
            "before_gy",
            "after_gy",
            "gz_raw",
            "ax",
            "error_deg",
            "temp",
            "truth_temp",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let st = styles(&names);
        let colours: Vec<_> = st.iter().map(|s| s.colour).collect();
        assert_eq!(
            colours,
            vec![
                AXIS[0], AXIS[2], AXIS[2], AXIS[1], AXIS[1], AXIS[2], AXIS[0], OTHER[0], OTHER[1],
                OTHER[1]
            ]
        );
        let thin: Vec<bool> = st.iter().map(|s| s.thin).collect();
        assert_eq!(
            thin,
            vec![
                false, true, false, true, false, true, false, false, false, true
            ]
        );
    }

    /// A figure comes back as one SVG document with what was drawn in it.
    #[test]
    fn a_figure_is_svg_text() {
        let text = svg((200, 100), |root| {
            key(
                root,
                &[(
                    "gx <&>".to_string(),
                    Mark::Line(Style {
                        colour: AXIS[0],
                        thin: false,
                    }),
                )],
            )
        })
        .unwrap();
        assert!(text.starts_with("<svg"), "{}", &text[..40]);
        assert!(text.trim_end().ends_with("</svg>"));
        assert!(
            text.contains("gx &lt;&amp;&gt;"),
            "the key's text is escaped"
        );
        assert!(
            text.contains("#C82828") || text.contains("rgb(200,40,40)"),
            "{text}"
        );
    }
}
