//! The reliability diagram of `riskseg eval --plot`, drawn by hand: the
//! observed obstacle frequency against the predicted p(obstacle) in ten
//! bins, the diagonal of perfect calibration, and the pixel count per bin
//! (log scale) as bars along the bottom.

use crate::eval::ReliabilityBin;
use image::{Rgb, RgbImage};

const SIZE: u32 = 560;
const LEFT: i64 = 70;
const RIGHT: i64 = 30;
const TOP: i64 = 30;
const BOTTOM: i64 = 70;

const WHITE: Rgb<u8> = Rgb([255, 255, 255]);
const GRID: Rgb<u8> = Rgb([232, 232, 232]);
const AXIS: Rgb<u8> = Rgb([0, 0, 0]);
const DIAGONAL: Rgb<u8> = Rgb([120, 120, 120]);
const BAR: Rgb<u8> = Rgb([196, 216, 242]);
const CURVE: Rgb<u8> = Rgb([205, 35, 35]);

/// 3×5 glyphs for the labels: digits, capitals (lower case draws as upper
/// case), parentheses and a few signs (anything else draws as a space).
fn glyph(c: char) -> Option<[u8; 5]> {
    Some(match c.to_ascii_uppercase() {
        'A' => [0b010, 0b101, 0b111, 0b101, 0b101],
        'B' => [0b110, 0b101, 0b110, 0b101, 0b110],
        'C' => [0b011, 0b100, 0b100, 0b100, 0b011],
        'D' => [0b110, 0b101, 0b101, 0b101, 0b110],
        'E' => [0b111, 0b100, 0b110, 0b100, 0b111],
        'F' => [0b111, 0b100, 0b110, 0b100, 0b100],
        'I' => [0b111, 0b010, 0b010, 0b010, 0b111],
        'L' => [0b100, 0b100, 0b100, 0b100, 0b111],
        'N' => [0b101, 0b111, 0b111, 0b101, 0b101],
        'O' => [0b010, 0b101, 0b101, 0b101, 0b010],
        'P' => [0b110, 0b101, 0b110, 0b100, 0b100],
        'Q' => [0b010, 0b101, 0b101, 0b111, 0b011],
        'R' => [0b110, 0b101, 0b110, 0b101, 0b101],
        'S' => [0b011, 0b100, 0b010, 0b001, 0b110],
        'T' => [0b111, 0b010, 0b010, 0b010, 0b010],
        'U' => [0b101, 0b101, 0b101, 0b101, 0b111],
        'V' => [0b101, 0b101, 0b101, 0b101, 0b010],
        'X' => [0b101, 0b101, 0b010, 0b101, 0b101],
        'Y' => [0b101, 0b101, 0b010, 0b010, 0b010],
        'G' => [0b011, 0b100, 0b101, 0b101, 0b011],
        'H' => [0b101, 0b101, 0b111, 0b101, 0b101],
        'J' => [0b001, 0b001, 0b001, 0b101, 0b010],
        'K' => [0b101, 0b101, 0b110, 0b101, 0b101],
        'M' => [0b101, 0b111, 0b101, 0b101, 0b101],
        'W' => [0b101, 0b101, 0b101, 0b111, 0b101],
        'Z' => [0b111, 0b001, 0b010, 0b100, 0b111],
        '-' => [0b000, 0b000, 0b111, 0b000, 0b000],
        '+' => [0b000, 0b010, 0b111, 0b010, 0b000],
        '=' => [0b000, 0b111, 0b000, 0b111, 0b000],
        '/' => [0b001, 0b001, 0b010, 0b100, 0b100],
        '%' => [0b101, 0b001, 0b010, 0b100, 0b101],
        ',' => [0b000, 0b000, 0b000, 0b010, 0b100],
        ':' => [0b000, 0b010, 0b000, 0b010, 0b000],
        '(' => [0b001, 0b010, 0b010, 0b010, 0b001],
        ')' => [0b100, 0b010, 0b010, 0b010, 0b100],
        '0' => [0b111, 0b101, 0b101, 0b101, 0b111],
        '1' => [0b010, 0b110, 0b010, 0b010, 0b111],
        '2' => [0b111, 0b001, 0b111, 0b100, 0b111],
        '3' => [0b111, 0b001, 0b111, 0b001, 0b111],
        '4' => [0b101, 0b101, 0b111, 0b001, 0b001],
        '5' => [0b111, 0b100, 0b111, 0b001, 0b111],
        '6' => [0b111, 0b100, 0b111, 0b101, 0b111],
        '7' => [0b111, 0b001, 0b010, 0b010, 0b010],
        '8' => [0b111, 0b101, 0b111, 0b101, 0b111],
        '9' => [0b111, 0b101, 0b111, 0b001, 0b111],
        '.' => [0b000, 0b000, 0b000, 0b000, 0b010],
        _ => return None,
    })
}

/// An image to draw on; drawing outside it is clipped.
struct Canvas {
    img: RgbImage,
}

impl Canvas {
    fn put(&mut self, x: i64, y: i64, c: Rgb<u8>) {
        if x >= 0 && y >= 0 && (x as u32) < self.img.width() && (y as u32) < self.img.height() {
            self.img.put_pixel(x as u32, y as u32, c);
        }
    }

    fn rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb<u8>) {
        for y in y0.min(y1)..=y0.max(y1) {
            for x in x0.min(x1)..=x0.max(x1) {
                self.put(x, y, c);
            }
        }
    }

    fn disc(&mut self, cx: i64, cy: i64, r: i64, c: Rgb<u8>) {
        for dy in -r..=r {
            for dx in -r..=r {
                if dx * dx + dy * dy <= r * r {
                    self.put(cx + dx, cy + dy, c);
                }
            }
        }
    }

    /// A line of the given half-width; `dash` > 0 leaves gaps.
    fn line(
        &mut self,
        (x0, y0): (i64, i64),
        (x1, y1): (i64, i64),
        half: i64,
        dash: i64,
        c: Rgb<u8>,
    ) {
        let steps = (x1 - x0).abs().max((y1 - y0).abs()).max(1);
        for i in 0..=steps {
            if dash > 0 && (i / dash) % 2 == 1 {
                continue;
            }
            let t = i as f64 / steps as f64;
            let x = (x0 as f64 + (x1 - x0) as f64 * t).round() as i64;
            let y = (y0 as f64 + (y1 - y0) as f64 * t).round() as i64;
            if half == 0 {
                self.put(x, y, c);
            } else {
                self.disc(x, y, half, c);
            }
        }
    }

    /// Text of 3×5 glyphs scaled by `s`, its top-left corner at (x, y);
    /// `vertical` runs it bottom to top from (x, y), its bottom-left corner.
    fn text(&mut self, x: i64, y: i64, s: i64, text: &str, vertical: bool, c: Rgb<u8>) {
        let mut advance = 0;
        for ch in text.chars() {
            if let Some(rows) = glyph(ch) {
                for (r, bits) in rows.iter().enumerate() {
                    for col in 0..3 {
                        if bits & (0b100 >> col) != 0 {
                            let (u, v) = (advance + col * s, r as i64 * s);
                            let (px, py) = if vertical {
                                (x + v, y - u - s + 1)
                            } else {
                                (x + u, y + v)
                            };
                            self.rect(px, py, px + s - 1, py + s - 1, c);
                        }
                    }
                }
            }
            advance += 4 * s;
        }
    }
}

fn text_width(text: &str, s: i64) -> i64 {
    (text.chars().count() as i64 * 4 - 1) * s
}

/// Draws the diagram.
pub fn reliability_image(bins: &[ReliabilityBin]) -> RgbImage {
    let mut c = Canvas {
        img: RgbImage::from_pixel(SIZE, SIZE, WHITE),
    };
    let (w, h) = (
        i64::from(SIZE) - LEFT - RIGHT,
        i64::from(SIZE) - TOP - BOTTOM,
    );
    let px = |x: f64| LEFT + (x.clamp(0.0, 1.0) * w as f64).round() as i64;
    let py = |y: f64| TOP + ((1.0 - y.clamp(0.0, 1.0)) * h as f64).round() as i64;
    for i in 1..10 {
        let t = f64::from(i) / 10.0;
        c.line((px(t), py(0.0)), (px(t), py(1.0)), 0, 0, GRID);
        c.line((px(0.0), py(t)), (px(1.0), py(t)), 0, 0, GRID);
    }
    // Pixel counts per bin, log scale, up to a quarter of the height.
    let max = bins.iter().map(|b| b.count).max().unwrap_or(0);
    let n = bins.len().max(1) as f64;
    if max > 0 {
        for (i, b) in bins.iter().enumerate() {
            if b.count == 0 {
                continue;
            }
            let frac = (1.0 + b.count as f64).ln() / (1.0 + max as f64).ln();
            let (x0, x1) = (px(i as f64 / n) + 3, px((i + 1) as f64 / n) - 3);
            c.rect(x0, py(0.25 * frac), x1, py(0.0), BAR);
        }
    }
    c.line((px(0.0), py(0.0)), (px(1.0), py(1.0)), 1, 8, DIAGONAL);
    // Frame and ticks.
    c.line((px(0.0), py(0.0)), (px(1.0), py(0.0)), 1, 0, AXIS);
    c.line((px(0.0), py(0.0)), (px(0.0), py(1.0)), 1, 0, AXIS);
    c.line((px(1.0), py(0.0)), (px(1.0), py(1.0)), 0, 0, AXIS);
    c.line((px(0.0), py(1.0)), (px(1.0), py(1.0)), 0, 0, AXIS);
    for i in 0..=10 {
        let t = f64::from(i) / 10.0;
        let len = if i % 5 == 0 { 10 } else { 5 };
        c.line((px(t), py(0.0)), (px(t), py(0.0) + len), 0, 0, AXIS);
        c.line((px(0.0) - len, py(t)), (px(0.0), py(t)), 0, 0, AXIS);
    }
    for (t, label) in [(0.0, "0"), (0.5, "0.5"), (1.0, "1")] {
        let s = 3;
        c.text(
            px(t) - text_width(label, s) / 2,
            py(0.0) + 18,
            s,
            label,
            false,
            AXIS,
        );
        c.text(
            px(0.0) - 16 - text_width(label, s),
            py(t) - 7,
            s,
            label,
            false,
            AXIS,
        );
    }
    let x_title = "PREDICTED P(OBSTACLE)";
    c.text(
        px(0.5) - text_width(x_title, 2) / 2,
        py(0.0) + 46,
        2,
        x_title,
        false,
        AXIS,
    );
    let y_title = "OBSERVED FREQUENCY";
    c.text(
        LEFT - 62,
        py(0.5) + text_width(y_title, 2) / 2,
        2,
        y_title,
        true,
        AXIS,
    );
    let title = "RELIABILITY (BARS: PIXELS PER BIN)";
    c.text(
        px(0.5) - text_width(title, 2) / 2,
        10,
        2,
        title,
        false,
        AXIS,
    );
    // Observed frequency against mean predicted p.
    let points: Vec<(i64, i64)> = bins
        .iter()
        .filter_map(|b| Some((px(b.mean_predicted()?), py(b.observed()?))))
        .collect();
    for pair in points.windows(2) {
        c.line(pair[0], pair[1], 1, 0, CURVE);
    }
    for &(x, y) in &points {
        c.disc(x, y, 5, CURVE);
    }
    c.img
}

/// PNG bytes of the diagram.
pub fn reliability_png(bins: &[ReliabilityBin]) -> super::CliResult<Vec<u8>> {
    let img = reliability_image(bins);
    super::output::encode_png(
        img.width(),
        img.height(),
        image::ExtendedColorType::Rgb8,
        img.as_raw(),
    )
}

/// One bar of the stage chart (the paper's Fig. 5): milliseconds per frame
/// by part of the pipeline.
#[derive(Clone, Debug, PartialEq)]
pub struct StageBar {
    /// Label under the bar (the resolution).
    pub label: String,
    /// BNN classification and learning.
    pub bnn_ms: f64,
    /// Optimization: every annealing pass.
    pub anneal_ms: f64,
    /// Sobel: the edge stage.
    pub sobel_ms: f64,
    /// Overhead: upload, readback and the wall-clock time outside the GPU
    /// work (host conversion, submission, waiting).
    pub overhead_ms: f64,
    /// End-to-end frames per second, printed above the bar.
    pub fps: f64,
}

impl StageBar {
    fn parts(&self) -> [f64; 4] {
        [self.bnn_ms, self.anneal_ms, self.sobel_ms, self.overhead_ms].map(|v| {
            if v.is_finite() {
                v.max(0.0)
            } else {
                0.0
            }
        })
    }

    fn total(&self) -> f64 {
        self.parts().iter().sum()
    }
}

/// Colours and legend names of the four parts, bottom to top.
pub const STAGE_PARTS: [(&str, Rgb<u8>); 4] = [
    ("BNN LEARNING + CLASSIFICATION", Rgb([52, 101, 164])),
    ("OPTIMIZATION (ANNEALING)", Rgb([245, 121, 0])),
    ("SOBEL (EDGES)", Rgb([78, 154, 6])),
    ("OVERHEAD (UPLOAD, READBACK, HOST)", Rgb([150, 150, 150])),
];

/// A round axis step giving at most about six ticks up to `max`.
fn tick_step(max: f64) -> f64 {
    if !(max.is_finite() && max > 0.0) {
        return 1.0;
    }
    let raw = max / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag)
}

/// A number as a short label (no more than three significant digits
/// after the point for small values).
fn short_number(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// A tick value with as many decimals as its step needs.
fn tick_label(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10()).ceil().clamp(0.0, 6.0) as usize
    };
    format!("{v:.decimals$}")
}

const CHART_W: u32 = 1000;
const CHART_H: u32 = 560;

/// Draws the stage chart: on the left the milliseconds per frame stacked
/// by part, on the right each part's share of the frame time.
pub fn stage_bars_image(bars: &[StageBar]) -> RgbImage {
    let mut c = Canvas {
        img: RgbImage::from_pixel(CHART_W, CHART_H, WHITE),
    };
    let title = "TIME PER FRAME BY STAGE";
    let mid = i64::from(CHART_W) / 2;
    c.text(mid - text_width(title, 3) / 2, 10, 3, title, false, AXIS);

    let (top, bottom) = (70i64, i64::from(CHART_H) - 150);
    let panels = [(80i64, 470i64, false), (590i64, 970i64, true)];
    let n = bars.len().max(1) as i64;
    let max_ms = bars.iter().map(StageBar::total).fold(0.0, f64::max);
    for (left, right, share) in panels {
        let (scale_max, step, unit) = if share {
            (100.0, 20.0, "SHARE OF FRAME TIME (%)")
        } else {
            let step = tick_step(max_ms);
            let top_tick = (max_ms / step).ceil().max(1.0) * step;
            (top_tick, step, "MS PER FRAME")
        };
        let py = |v: f64| {
            bottom - ((v / scale_max).clamp(0.0, 1.0) * (bottom - top) as f64).round() as i64
        };
        // Grid and ticks.
        let mut t = 0.0;
        while t <= scale_max + 1e-9 {
            let y = py(t);
            if t > 0.0 {
                c.line((left, y), (right, y), 0, 0, GRID);
            }
            c.line((left - 6, y), (left, y), 0, 0, AXIS);
            let label = tick_label(t, step);
            c.text(
                left - 10 - text_width(&label, 2),
                y - 5,
                2,
                &label,
                false,
                AXIS,
            );
            t += step;
        }
        c.text(
            left - 66,
            (top + bottom) / 2 + text_width(unit, 2) / 2,
            2,
            unit,
            true,
            AXIS,
        );
        // Bars.
        let slot = (right - left) / n;
        let width = (slot * 3 / 5).max(4);
        for (i, bar) in bars.iter().enumerate() {
            let x0 = left + slot * i as i64 + (slot - width) / 2;
            let x1 = x0 + width;
            let total = bar.total();
            let mut acc = 0.0;
            for (part, (_, colour)) in bar.parts().iter().zip(STAGE_PARTS) {
                let v = if share {
                    if total > 0.0 {
                        100.0 * part / total
                    } else {
                        0.0
                    }
                } else {
                    *part
                };
                if v > 0.0 {
                    let (ya, yb) = (py(acc), py(acc + v));
                    if ya > yb {
                        c.rect(x0, yb, x1, ya - 1, colour);
                    }
                }
                acc += v;
            }
            let label = &bar.label;
            c.text(
                (x0 + x1) / 2 - text_width(label, 2) / 2,
                bottom + 10,
                2,
                label,
                false,
                AXIS,
            );
            if !share {
                let ms = format!("{} MS", short_number(total));
                let fps = format!("{} FPS", short_number(bar.fps.max(0.0)));
                let y = py(total);
                c.text(
                    (x0 + x1) / 2 - text_width(&ms, 2) / 2,
                    y - 30,
                    2,
                    &ms,
                    false,
                    AXIS,
                );
                c.text(
                    (x0 + x1) / 2 - text_width(&fps, 2) / 2,
                    y - 16,
                    2,
                    &fps,
                    false,
                    AXIS,
                );
            }
        }
        c.line((left, bottom), (right, bottom), 1, 0, AXIS);
        c.line((left, bottom), (left, top), 1, 0, AXIS);
    }
    // Legend, two columns under the panels.
    for (i, (name, colour)) in STAGE_PARTS.iter().enumerate() {
        let x = 80 + 510 * (i as i64 % 2);
        let y = bottom + 50 + 30 * (i as i64 / 2);
        c.rect(x, y, x + 18, y + 14, *colour);
        c.text(x + 28, y + 2, 2, name, false, AXIS);
    }
    c.img
}

/// PNG bytes of the stage chart.
pub fn stage_bars_png(bars: &[StageBar]) -> super::CliResult<Vec<u8>> {
    let img = stage_bars_image(bars);
    super::output::encode_png(
        img.width(),
        img.height(),
        image::ExtendedColorType::Rgb8,
        img.as_raw(),
    )
}

/// Refuses a plot file name that does not end in `.png` (any case): the
/// plots are PNG, and a `.jpg` name would hold a PNG.
pub fn check_png_name(path: &std::path::Path) -> super::CliResult<()> {
    let png = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if png {
        Ok(())
    } else {
        Err(super::CliError::file(
            path,
            "plots are written as PNG: give a file name ending in .png",
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagram_has_points_where_bins_have_pixels() {
        let mut bins = [ReliabilityBin::default(); 10];
        bins[0] = ReliabilityBin {
            count: 100,
            positives: 5,
            sum_p: 2.0,
        };
        bins[9] = ReliabilityBin {
            count: 10,
            positives: 9,
            sum_p: 9.5,
        };
        let img = reliability_image(&bins);
        assert_eq!(img.dimensions(), (SIZE, SIZE));
        let red = img.pixels().filter(|p| **p == CURVE).count();
        assert!(red > 100, "{red}");
        // An empty diagram still draws its frame.
        let empty = reliability_image(&[ReliabilityBin::default(); 10]);
        assert!(empty.pixels().any(|p| *p == AXIS));
        assert!(!empty.pixels().any(|p| *p == CURVE));
    }

    #[test]
    fn stage_bars_draw_every_part() {
        let bars = vec![
            StageBar {
                label: "320x240".into(),
                bnn_ms: 5.0,
                anneal_ms: 20.0,
                sobel_ms: 1.0,
                overhead_ms: 2.0,
                fps: 35.7,
            },
            StageBar {
                label: "1920x1080".into(),
                bnn_ms: 150.0,
                anneal_ms: 500.0,
                sobel_ms: 30.0,
                overhead_ms: f64::NAN,
                fps: 1.4,
            },
        ];
        let img = stage_bars_image(&bars);
        assert_eq!(img.dimensions(), (CHART_W, CHART_H));
        for (name, colour) in STAGE_PARTS {
            let n = img.pixels().filter(|p| **p == colour).count();
            // Every part shows at least in the legend and the share panel.
            assert!(n > 300, "{name}: {n} pixels");
        }
        // No bars: axes only, no panic.
        let empty = stage_bars_image(&[]);
        assert!(empty.pixels().any(|p| *p == AXIS));
        assert_eq!(tick_step(0.0), 1.0);
        assert_eq!(tick_step(95.0), 20.0);
        assert_eq!(tick_step(3000.0), 500.0);
        assert_eq!(tick_label(20.0, 20.0), "20");
        assert_eq!(tick_label(0.4, 0.2), "0.4");
        assert_eq!(tick_label(0.05, 0.05), "0.05");
    }
}
