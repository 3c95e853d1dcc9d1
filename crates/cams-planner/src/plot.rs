//! The loss-curve picture: a small line renderer written straight to PNG (a plotting
//! library would bring fonts and an image stack for two polylines).
//!
//! Training loss in blue, validation in orange (a legend names them), log-scaled loss
//! against epochs; a grid line (labelled) at every power of ten, the first and last epoch
//! numbers below.

use std::path::Path;

use crate::{History, PlannerError};

const WIDTH: usize = 800;
const HEIGHT: usize = 480;
/// Plot area margins: left, right, top, bottom.
const MARGIN: [usize; 4] = [70, 20, 20, 40];
const TRAIN: [u8; 3] = [31, 119, 180];
const VALIDATION: [u8; 3] = [255, 127, 14];
const GRID: [u8; 3] = [220, 220, 220];
const INK: [u8; 3] = [40, 40, 40];

/// A 3 x 5 pixel font for the labels: each glyph is 5 rows of 3 bits, top row first.
fn glyph(c: char) -> Option<[u8; 5]> {
    Some(match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        'e' => [0, 7, 7, 4, 7],
        '-' => [0, 0, 7, 0, 0],
        't' => [2, 7, 2, 2, 3],
        'r' => [0, 6, 5, 4, 4],
        'a' => [0, 7, 1, 7, 7],
        'i' => [2, 0, 2, 2, 2],
        'n' => [0, 6, 5, 5, 5],
        'v' => [0, 5, 5, 5, 2],
        'l' => [6, 2, 2, 2, 7],
        'd' => [1, 1, 7, 5, 7],
        _ => return None,
    })
}

struct Canvas {
    rgb: Vec<u8>,
}

impl Canvas {
    fn new() -> Self {
        Self {
            rgb: vec![255; WIDTH * HEIGHT * 3],
        }
    }

    fn dot(&mut self, x: i64, y: i64, color: [u8; 3]) {
        if (0..WIDTH as i64).contains(&x) && (0..HEIGHT as i64).contains(&y) {
            let i = (y as usize * WIDTH + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&color);
        }
    }

    /// A line two pixels wide (DDA).
    fn line(&mut self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), color: [u8; 3]) {
        let steps = (x1 - x0).abs().max((y1 - y0).abs()).ceil().max(1.0) as usize;
        for k in 0..=steps {
            let s = k as f64 / steps as f64;
            let (x, y) = ((x0 + (x1 - x0) * s).round() as i64, (y0 + (y1 - y0) * s).round() as i64);
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                self.dot(x + dx, y + dy, color);
            }
        }
    }

    /// Text at 2x scale with its top-left corner at `(x, y)`.
    fn text(&mut self, x: i64, y: i64, text: &str) {
        for (i, g) in text.chars().filter_map(glyph).enumerate() {
            for (row, bits) in g.iter().enumerate() {
                for col in 0..3 {
                    if bits & (4 >> col) != 0 {
                        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                            self.dot(x + i as i64 * 8 + col * 2 + dx, y + row as i64 * 2 + dy, INK);
                        }
                    }
                }
            }
        }
    }
}

/// Writes the training and validation totals of `history` as a PNG.
pub(crate) fn write_loss_curve(path: &Path, history: &History) -> Result<(), PlannerError> {
    let png = loss_curve_png(history)?;
    std::fs::write(path, png).map_err(|e| PlannerError::File {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// The training and validation totals of `history` on a log scale, as PNG bytes.
pub fn loss_curve_png(history: &History) -> Result<Vec<u8>, PlannerError> {
    let train: Vec<f64> = history.epochs.iter().map(|e| e.train.total).collect();
    let validation: Vec<f64> = history
        .epochs
        .iter()
        .filter_map(|e| e.validation.map(|v| v.total))
        .collect();
    let positive = train
        .iter()
        .chain(&validation)
        .copied()
        .filter(|v| v.is_finite() && *v > 0.0);
    let (lo, hi) = positive.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let mut canvas = Canvas::new();
    let [left, right, top, bottom] = MARGIN.map(|m| m as f64);
    let (w, h) = (WIDTH as f64 - left - right, HEIGHT as f64 - top - bottom);
    if lo.is_finite() {
        let (lo10, hi10) = (lo.log10().floor(), hi.log10().ceil().max(lo.log10().floor() + 1.0));
        let y_of_log = |l: f64| top + h * (hi10 - l) / (hi10 - lo10);
        // A loss that is not positive (or not finite) sits at the bottom.
        let y_of = |v: f64| y_of_log(if v.is_finite() && v > 0.0 { v.log10() } else { lo10 });
        // Epochs count from 0; the axis ends at the last one.
        let last = train.len().saturating_sub(1);
        let x_of = |i: usize| left + w * i as f64 / last.max(1) as f64;
        for k in lo10 as i64..=hi10 as i64 {
            let y = y_of_log(k as f64);
            canvas.line((left, y), (left + w, y), GRID);
            canvas.text(8, y as i64 - 5, &format!("1e{k}"));
        }
        for (series, color) in [(&train, TRAIN), (&validation, VALIDATION)] {
            for (i, pair) in series.windows(2).enumerate() {
                canvas.line((x_of(i), y_of(pair[0])), (x_of(i + 1), y_of(pair[1])), color);
            }
        }
        // The legend, top right.
        for (row, (color, name)) in [(TRAIN, "train"), (VALIDATION, "valid")].into_iter().enumerate() {
            let y = top + 12.0 + 16.0 * row as f64;
            canvas.line((left + w - 90.0, y), (left + w - 60.0, y), color);
            canvas.text((left + w) as i64 - 50, y as i64 - 4, name);
        }
        canvas.text(left as i64 - 4, HEIGHT as i64 - bottom as i64 + 12, "0");
        canvas.text(
            (left + w) as i64 - 16,
            HEIGHT as i64 - bottom as i64 + 12,
            &format!("{last}"),
        );
    }
    canvas.line((left, top), (left, top + h), INK);
    canvas.line((left, top + h), (left + w, top + h), INK);
    let fail = |e: png::EncodingError| PlannerError::Data(format!("encoding the loss curve: {e}"));
    let mut png = Vec::new();
    let mut encoder = png::Encoder::new(&mut png, WIDTH as u32, HEIGHT as u32);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(fail)?;
    writer.write_image_data(&canvas.rgb).map_err(fail)?;
    writer.finish().map_err(fail)?;
    Ok(png)
}
