//! A minimal line-plot rasterizer for the analyses' figures: axes with ticks, one polyline per
//! series (solid or dotted), a legend and a title, drawn with a built-in 3×5 bitmap font (upper
//! case letters, digits and a little punctuation) so that no font is needed.
//!
//! ```
//! use fbtf_analyze::plot::{LinePlot, Series};
//! let mut p = LinePlot::new("ERROR VS THETA", "THETA (DEG)", "MEAN ERROR (TEXELS)");
//! p.series.push(Series::new("8X32", [200, 40, 40], vec![(5.0, 0.1), (15.0, 0.2), (25.0, 0.4)]));
//! let img = p.render();
//! assert_eq!((img.width(), img.height()), (p.width, p.height));
//! ```

use std::io::Cursor;

use image::{Rgb, RgbImage};

/// One curve of a [`LinePlot`].
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend text (drawn upper case).
    pub label: String,
    /// Line colour.
    pub color: [u8; 3],
    /// `(x, y)` points in data units, in drawing order. A non-finite `y` breaks the line there.
    pub points: Vec<(f64, f64)>,
    /// Dotted instead of solid.
    pub dotted: bool,
}

impl Series {
    /// A solid series.
    pub fn new(label: impl Into<String>, color: [u8; 3], points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            color,
            points,
            dotted: false,
        }
    }

    /// The same series drawn dotted.
    pub fn dotted(mut self) -> Self {
        self.dotted = true;
        self
    }
}

/// A line plot: title, axis labels, data ranges and series.
#[derive(Clone, Debug, PartialEq)]
pub struct LinePlot {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Title above the plot area.
    pub title: String,
    /// Label under the x axis.
    pub x_label: String,
    /// Label above the y axis.
    pub y_label: String,
    /// x range; `None`: the data's range.
    pub x_range: Option<(f64, f64)>,
    /// y range; `None`: from 0 (or the data's minimum if negative) to the data's maximum,
    /// rounded out to ticks.
    pub y_range: Option<(f64, f64)>,
    /// Fixed x tick step; `None`: chosen.
    pub x_step: Option<f64>,
    /// The curves.
    pub series: Vec<Series>,
}

/// Colours for successive series, distinguishable on white.
pub const PALETTE: [[u8; 3]; 8] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [148, 103, 189],
    [255, 127, 14],
    [23, 190, 207],
    [140, 86, 75],
    [227, 119, 194],
];

/// The `k`-th colour of [`PALETTE`], cycling.
pub fn palette(k: usize) -> [u8; 3] {
    PALETTE[k % PALETTE.len()]
}

/// Pixel scale of the font in plots (each font pixel is `TEXT_SCALE²` image pixels).
pub const TEXT_SCALE: u32 = 2;

/// Width of a glyph cell of the 3×5 font in font pixels (3 plus 1 of spacing).
const CELL: u32 = 4;

/// The 3×5 glyph of a character, rows top first, bit 2 = left column. Lower case maps to upper
/// case; characters without a glyph are drawn as a blank.
fn glyph(c: char) -> [u8; 5] {
    match c.to_ascii_uppercase() {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 3, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 2, 2],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        'A' => [2, 5, 7, 5, 5],
        'B' => [6, 5, 6, 5, 6],
        'C' => [3, 4, 4, 4, 3],
        'D' => [6, 5, 5, 5, 6],
        'E' => [7, 4, 6, 4, 7],
        'F' => [7, 4, 6, 4, 4],
        'G' => [3, 4, 5, 5, 3],
        'H' => [5, 5, 7, 5, 5],
        'I' => [7, 2, 2, 2, 7],
        'J' => [1, 1, 1, 5, 2],
        'K' => [5, 5, 6, 5, 5],
        'L' => [4, 4, 4, 4, 7],
        'M' => [5, 7, 7, 5, 5],
        'N' => [6, 5, 5, 5, 5],
        'O' => [2, 5, 5, 5, 2],
        'P' => [6, 5, 6, 4, 4],
        'Q' => [2, 5, 5, 6, 3],
        'R' => [6, 5, 6, 5, 5],
        'S' => [3, 4, 2, 1, 6],
        'T' => [7, 2, 2, 2, 2],
        'U' => [5, 5, 5, 5, 7],
        'V' => [5, 5, 5, 5, 2],
        'W' => [5, 5, 7, 7, 5],
        'X' => [5, 5, 2, 5, 5],
        'Y' => [5, 5, 2, 2, 2],
        'Z' => [7, 1, 2, 4, 7],
        '.' => [0, 0, 0, 0, 2],
        ',' => [0, 0, 0, 2, 4],
        ':' => [0, 2, 0, 2, 0],
        '-' => [0, 0, 7, 0, 0],
        '+' => [0, 2, 7, 2, 0],
        '=' => [0, 7, 0, 7, 0],
        '/' => [1, 1, 2, 4, 4],
        '(' => [1, 2, 2, 2, 1],
        ')' => [4, 2, 2, 2, 4],
        '>' => [4, 2, 1, 2, 4],
        '<' => [1, 2, 4, 2, 1],
        '%' => [5, 1, 2, 4, 5],
        '°' => [2, 5, 2, 0, 0],
        '_' => [0, 0, 0, 0, 7],
        '#' => [5, 7, 5, 7, 5],
        _ => [0; 5],
    }
}

/// Width in pixels of `text` drawn at `scale` (without the trailing spacing column).
pub fn text_width(text: &str, scale: u32) -> u32 {
    let n = text.chars().count() as u32;
    if n == 0 { 0 } else { (n * CELL - 1) * scale }
}

/// Height in pixels of one line of text at `scale`.
pub fn text_height(scale: u32) -> u32 {
    5 * scale
}

/// Draws `text` with its top-left corner at `(x, y)` (pixels may fall outside the image; they
/// are clipped).
pub fn draw_text(img: &mut RgbImage, x: i64, y: i64, text: &str, scale: u32, color: [u8; 3]) {
    let s = i64::from(scale);
    for (k, c) in text.chars().enumerate() {
        let g = glyph(c);
        let x0 = x + k as i64 * i64::from(CELL) * s;
        for (r, bits) in g.iter().enumerate() {
            for col in 0..3 {
                if bits >> (2 - col) & 1 == 1 {
                    fill_rect(
                        img,
                        x0 + col * s,
                        y + r as i64 * s,
                        s as u32,
                        s as u32,
                        color,
                    );
                }
            }
        }
    }
}

/// Fills a `w × h` rectangle at `(x, y)`, clipped to the image.
pub fn fill_rect(img: &mut RgbImage, x: i64, y: i64, w: u32, h: u32, color: [u8; 3]) {
    let (iw, ih) = (i64::from(img.width()), i64::from(img.height()));
    for py in y.max(0)..(y + i64::from(h)).min(ih) {
        for px in x.max(0)..(x + i64::from(w)).min(iw) {
            img.put_pixel(px as u32, py as u32, Rgb(color));
        }
    }
}

/// A line from `a` to `b` (pixel coordinates) with a square brush of `thick` pixels; with
/// `dotted`, only every other stretch of 4 pixels along the line is drawn (`phase` carries the
/// pattern on between segments).
fn draw_line(
    img: &mut RgbImage,
    a: (f64, f64),
    b: (f64, f64),
    thick: u32,
    color: [u8; 3],
    dotted: bool,
    phase: &mut f64,
) {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len = dx.hypot(dy);
    let steps = len.ceil().max(1.0) as usize;
    let half = f64::from(thick) / 2.0;
    for k in 0..=steps {
        let t = k as f64 / steps as f64;
        let along = *phase + t * len;
        if dotted && (along / 4.0).floor() as i64 % 2 == 1 {
            continue;
        }
        let (x, y) = (a.0 + t * dx, a.1 + t * dy);
        fill_rect(
            img,
            (x - half).round() as i64,
            (y - half).round() as i64,
            thick,
            thick,
            color,
        );
    }
    *phase += len;
}

/// "Nice" tick values (steps of 1, 2 or 5 times a power of ten) covering `[lo, hi]` with at most
/// about `max_ticks` ticks. Returns the step and the ticks from the first multiple of the step
/// at or below `lo` to the first at or above `hi`.
pub fn nice_ticks(lo: f64, hi: f64, max_ticks: usize) -> (f64, Vec<f64>) {
    let (lo, hi) = if hi > lo { (lo, hi) } else { (lo, lo + 1.0) };
    let raw = (hi - lo) / max_ticks.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw * (1.0 - 1e-9))
        .unwrap_or(10.0 * mag);
    ticks_with_step(lo, hi, step)
}

fn ticks_with_step(lo: f64, hi: f64, step: f64) -> (f64, Vec<f64>) {
    let first = (lo / step + 1e-9).floor() as i64;
    let last = (hi / step - 1e-9).ceil() as i64;
    let ticks = (first..=last).map(|k| k as f64 * step).collect();
    (step, ticks)
}

/// A tick label: as many decimals as the step needs.
pub fn tick_label(v: f64, step: f64) -> String {
    let dec = if step >= 1.0 {
        0
    } else {
        (-step.log10()).ceil().clamp(0.0, 6.0) as usize
    };
    let s = format!("{v:.dec$}");
    if s.starts_with('-') && s.trim_start_matches(['-', '0', '.']).is_empty() {
        s[1..].to_string()
    } else {
        s
    }
}

impl LinePlot {
    /// An empty 800×520 plot.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            width: 800,
            height: 520,
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            x_range: None,
            y_range: None,
            x_step: None,
            series: Vec::new(),
        }
    }

    fn data_range(&self, pick: impl Fn(&(f64, f64)) -> f64) -> Option<(f64, f64)> {
        let vals: Vec<f64> = self
            .series
            .iter()
            .flat_map(|s| {
                s.points
                    .iter()
                    .filter(|p| p.0.is_finite() && p.1.is_finite())
            })
            .map(pick)
            .collect();
        let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lo <= hi).then_some((lo, hi))
    }

    /// Draws the plot.
    pub fn render(&self) -> RgbImage {
        let (w, h) = (self.width.max(200), self.height.max(150));
        let mut img = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
        let s = TEXT_SCALE;
        let th = i64::from(text_height(s));
        let black = [0, 0, 0];
        let grey = [225, 225, 225];
        // x and y ranges and ticks
        let (x0, x1) = self
            .x_range
            .or_else(|| self.data_range(|p| p.0))
            .unwrap_or((0.0, 1.0));
        let (x0, x1) = if x1 > x0 { (x0, x1) } else { (x0, x0 + 1.0) };
        let (xstep, xticks) = match self.x_step {
            Some(st) if st > 0.0 && (x1 - x0) / st <= 100.0 => ticks_with_step(x0, x1, st),
            _ => nice_ticks(x0, x1, 10),
        };
        let (y0, y1) = match self.y_range {
            Some(r) => r,
            None => {
                let (lo, hi) = self.data_range(|p| p.1).unwrap_or((0.0, 1.0));
                (lo.min(0.0), hi.max(lo.min(0.0) + 1e-9))
            }
        };
        let (ystep, yticks) = nice_ticks(y0, y1, 8);
        let (y0, y1) = if self.y_range.is_some() {
            (y0, y1)
        } else {
            (
                yticks.first().copied().unwrap_or(y0),
                yticks.last().copied().unwrap_or(y1),
            )
        };
        let y1 = if y1 > y0 { y1 } else { y0 + 1.0 };
        let yticks: Vec<f64> = yticks
            .into_iter()
            .filter(|v| *v >= y0 - 1e-9 && *v <= y1 + 1e-9)
            .collect();
        let xticks: Vec<f64> = xticks
            .into_iter()
            .filter(|v| *v >= x0 - 1e-9 && *v <= x1 + 1e-9)
            .collect();
        // plot area
        let ylab_w = yticks
            .iter()
            .map(|v| text_width(&tick_label(*v, ystep), s))
            .max()
            .unwrap_or(0);
        let left = i64::from(ylab_w) + 24;
        let right = i64::from(w) - 24;
        let top = 3 * th + 24;
        let bottom = i64::from(h) - 3 * th - 16;
        let (pw, ph) = ((right - left) as f64, (bottom - top) as f64);
        let px = |x: f64| left as f64 + (x - x0) / (x1 - x0) * pw;
        let py = |y: f64| bottom as f64 - (y - y0) / (y1 - y0) * ph;
        // grid lines and ticks
        for &v in &yticks {
            let y = py(v).round() as i64;
            fill_rect(&mut img, left, y, (right - left) as u32, 1, grey);
            fill_rect(&mut img, left - 6, y, 6, 1, black);
            let lab = tick_label(v, ystep);
            draw_text(
                &mut img,
                left - 10 - i64::from(text_width(&lab, s)),
                y - th / 2,
                &lab,
                s,
                black,
            );
        }
        for &v in &xticks {
            let x = px(v).round() as i64;
            fill_rect(&mut img, x, top, 1, (bottom - top) as u32, grey);
            fill_rect(&mut img, x, bottom, 1, 6, black);
            let lab = tick_label(v, xstep);
            draw_text(
                &mut img,
                x - i64::from(text_width(&lab, s)) / 2,
                bottom + 10,
                &lab,
                s,
                black,
            );
        }
        // axes
        fill_rect(&mut img, left, top, 1, (bottom - top + 1) as u32, black);
        fill_rect(&mut img, left, bottom, (right - left + 1) as u32, 1, black);
        // labels and title
        draw_text(
            &mut img,
            (left + right) / 2 - i64::from(text_width(&self.x_label, s)) / 2,
            bottom + 10 + th + 10,
            &self.x_label,
            s,
            black,
        );
        draw_text(&mut img, left - 6, top - th - 10, &self.y_label, s, black);
        draw_text(
            &mut img,
            i64::from(w) / 2 - i64::from(text_width(&self.title, s)) / 2,
            10,
            &self.title,
            s,
            black,
        );
        // series, clipped to the plot area
        let clip = |(x, y): (f64, f64)| {
            (
                x.clamp(left as f64, right as f64),
                y.clamp(top as f64, bottom as f64),
            )
        };
        for ser in &self.series {
            let mut prev: Option<(f64, f64)> = None;
            let mut phase = 0.0;
            for &(x, y) in &ser.points {
                if !(x.is_finite() && y.is_finite()) {
                    prev = None;
                    continue;
                }
                let p = clip((px(x), py(y)));
                if let Some(a) = prev {
                    draw_line(&mut img, a, p, 2, ser.color, ser.dotted, &mut phase);
                }
                // markers: 5 pixels for solid series, 3 for dotted ones (so that an isolated
                // point still shows)
                let m = if ser.dotted { 3 } else { 5 };
                let r = i64::from(m / 2);
                fill_rect(&mut img, p.0 as i64 - r, p.1 as i64 - r, m, m, ser.color);
                prev = Some(p);
            }
        }
        // legend, top left inside the plot area
        let lx = left + 16;
        let mut ly = top + 12;
        let lw = self
            .series
            .iter()
            .map(|s| text_width(&s.label, TEXT_SCALE))
            .max()
            .unwrap_or(0);
        if !self.series.is_empty() {
            let box_h = self.series.len() as i64 * (th + 8) + 8;
            let box_w = i64::from(lw) + 60;
            fill_rect(
                &mut img,
                lx - 8,
                ly - 8,
                box_w as u32,
                box_h as u32,
                [255, 255, 255],
            );
            for (x, y, bw, bh) in [
                (lx - 8, ly - 8, box_w, 1),
                (lx - 8, ly - 8 + box_h, box_w, 1),
                (lx - 8, ly - 8, 1, box_h),
                (lx - 8 + box_w, ly - 8, 1, box_h + 1),
            ] {
                fill_rect(&mut img, x, y, bw as u32, bh as u32, [160, 160, 160]);
            }
        }
        for ser in &self.series {
            let mut phase = 0.0;
            let y = (ly + th / 2) as f64;
            draw_line(
                &mut img,
                (lx as f64, y),
                (lx as f64 + 32.0, y),
                2,
                ser.color,
                ser.dotted,
                &mut phase,
            );
            draw_text(&mut img, lx + 40, ly, &ser.label, TEXT_SCALE, black);
            ly += th + 8;
        }
        img
    }

    /// The plot as PNG bytes.
    pub fn to_png(&self) -> Result<Vec<u8>, crate::Error> {
        let mut out = Vec::new();
        self.render()
            .write_to(&mut Cursor::new(&mut out), image::ImageFormat::Png)
            .map_err(|source| crate::Error::Image {
                what: "encoding the plot".into(),
                source,
            })?;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice_and_cover_the_range() {
        let (step, t) = nice_ticks(0.0, 80.0, 10);
        assert_eq!(step, 10.0);
        assert_eq!(t.first(), Some(&0.0));
        assert_eq!(t.last(), Some(&80.0));
        let (step, t) = nice_ticks(0.0, 0.37, 8);
        assert_eq!(step, 0.05);
        assert!(*t.last().unwrap() >= 0.37 && *t.last().unwrap() < 0.41);
        assert_eq!(tick_label(0.15, 0.05), "0.15");
        assert_eq!(tick_label(20.0, 10.0), "20");
        assert_eq!(tick_label(-0.0, 0.5), "0.0");
    }

    #[test]
    fn text_is_drawn_where_asked() {
        let mut img = RgbImage::from_pixel(40, 20, Rgb([255, 255, 255]));
        draw_text(&mut img, 1, 1, "1", 1, [0, 0, 0]);
        // '1' = rows 010/110/010/010/111: top-middle pixel set, top-left not
        assert_eq!(img.get_pixel(2, 1).0, [0, 0, 0]);
        assert_eq!(img.get_pixel(1, 1).0, [255, 255, 255]);
        assert_eq!(img.get_pixel(1, 5).0, [0, 0, 0]);
        assert_eq!(text_width("12", 2), 14);
        // clipped, no panic
        draw_text(&mut img, -5, 17, "WWW", 3, [0, 0, 0]);
    }

    #[test]
    fn series_colour_appears_in_the_plot() {
        let mut p = LinePlot::new("T", "X", "Y");
        p.series.push(Series::new(
            "A",
            [10, 200, 30],
            vec![(0.0, 0.0), (1.0, 1.0), (2.0, f64::NAN), (3.0, 0.5)],
        ));
        p.series
            .push(Series::new("B", [200, 10, 30], vec![(0.0, 1.0), (3.0, 0.0)]).dotted());
        let img = p.render();
        let count = |c: [u8; 3]| img.pixels().filter(|px| px.0 == c).count();
        assert!(count([10, 200, 30]) > 100);
        assert!(count([200, 10, 30]) > 50);
        let png = p.to_png().unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }
}
