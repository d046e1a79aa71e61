//! A small 8-bit RGB canvas for the demo's contact sheets and the benchmark's plots: text from
//! an 8x8 bitmap font, rectangles, lines, markers and an error colour map
//! on a logarithmic scale ([`LogScale`]).

use crate::image::Image;

/// An sRGB 8-bit canvas.
#[derive(Clone, Debug)]
pub struct Canvas {
    width: u32,
    height: u32,
    rgb: Vec<[u8; 3]>,
}

impl Canvas {
    /// A canvas filled with `bg`.
    pub fn new(width: u32, height: u32, bg: [u8; 3]) -> Canvas {
        Canvas {
            width,
            height,
            rgb: vec![bg; width as usize * height as usize],
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Sets one pixel; coordinates outside are ignored.
    pub fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            self.rgb[y as usize * self.width as usize + x as usize] = c;
        }
    }

    /// The pixel at `(x, y)`.
    pub fn get(&self, x: u32, y: u32) -> [u8; 3] {
        self.rgb[y as usize * self.width as usize + x as usize]
    }

    /// Fills a rectangle.
    pub fn fill_rect(&mut self, x: i64, y: i64, w: u32, h: u32, c: [u8; 3]) {
        for j in 0..i64::from(h) {
            for i in 0..i64::from(w) {
                self.put(x + i, y + j, c);
            }
        }
    }

    /// Draws a line (Bresenham).
    pub fn line(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: [u8; 3]) {
        let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
        let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
        let (mut x, mut y, mut err) = (x0, y0, dx + dy);
        loop {
            self.put(x, y, c);
            if x == x1 && y == y1 {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }

    /// A filled square marker of half-size `r` centred at `(x, y)`.
    pub fn marker(&mut self, x: i64, y: i64, r: i64, c: [u8; 3]) {
        for j in -r..=r {
            for i in -r..=r {
                self.put(x + i, y + j, c);
            }
        }
    }

    /// Writes ASCII text with its top-left corner at `(x, y)`, each glyph `8 * scale` pixels.
    /// Characters outside ASCII print as `?`.
    pub fn text(&mut self, x: i64, y: i64, s: &str, scale: u32, c: [u8; 3]) {
        let scale = i64::from(scale.max(1));
        for (n, ch) in s.chars().enumerate() {
            let code = if ch.is_ascii() {
                ch as usize
            } else {
                b'?' as usize
            };
            let glyph = font8x8::legacy::BASIC_LEGACY[code];
            let gx = x + n as i64 * 8 * scale;
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        for sy in 0..scale {
                            for sx in 0..scale {
                                self.put(gx + col * scale + sx, y + row as i64 * scale + sy, c);
                            }
                        }
                    }
                }
            }
        }
    }

    /// Width in pixels of `s` at `scale`.
    pub fn text_width(s: &str, scale: u32) -> u32 {
        s.chars().count() as u32 * 8 * scale.max(1)
    }

    /// Pastes a rendered image composited over `bg` (linear RGB) and sRGB-encoded.
    pub fn paste(&mut self, img: &Image, x: i64, y: i64, bg: [f32; 3]) {
        for j in 0..img.height() {
            for i in 0..img.width() {
                let p = img.get(i, j);
                let c = [0, 1, 2].map(|k| to_srgb8(p[k] + (1.0 - p[3]) * bg[k]));
                self.put(x + i64::from(i), y + i64::from(j), c);
            }
        }
    }

    /// Pastes per-pixel values (e.g. [`crate::measure::metrics::error_map`]) through the error colour
    /// map on the logarithmic `scale`: see [`LogScale::colour`].
    pub fn paste_heat(&mut self, values: &[f32], w: u32, x: i64, y: i64, scale: LogScale) {
        let w = w.max(1);
        for (n, v) in values.iter().enumerate() {
            let (i, j) = (n as u32 % w, n as u32 / w);
            self.put(x + i64::from(i), y + i64::from(j), scale.colour(*v));
        }
    }

    /// A horizontal colour bar of the logarithmic error map, `w` x `h` pixels with its top-left
    /// corner at `(x, y)`: a tick under the bar at every decade of `scale`, labelled `1e-5`,
    /// `1e-4`, ... centred under its tick (so the end labels reach half a label past the bar;
    /// where the bar is too narrow for every label, every second or third decade is labelled,
    /// the top one always), and `label` centred above the bar.
    pub fn colour_bar(&mut self, x: i64, y: i64, w: u32, h: u32, scale: LogScale, label: &str) {
        let w = w.max(2);
        for i in 0..w {
            let c = heat(i as f32 / (w - 1) as f32);
            self.fill_rect(x + i64::from(i), y, 1, h, c);
        }
        let white = [230, 230, 230];
        let decades = scale.decades();
        let tick_x = |k: u32| x + (i64::from(w - 1) * i64::from(k)) / i64::from(decades);
        let widest = (0..=decades)
            .map(|k| Canvas::text_width(&LogScale::label(scale.low_exp + k as i32), 1))
            .max()
            .unwrap_or(0);
        let spacing = f64::from(w - 1) / f64::from(decades);
        // Label every `step`-th decade so that neighbouring labels keep 4 pixels apart.
        let min_gap = f64::from(widest + 4);
        let step = (1..=decades)
            .find(|s| spacing * f64::from(*s) >= min_gap)
            .unwrap_or(decades);
        let mut labelled: Vec<u32> = (0..=decades).step_by(step as usize).collect();
        if labelled.last() != Some(&decades) {
            // The top decade is always labelled; drop the one before it where they would touch.
            if labelled
                .last()
                .is_some_and(|&k| spacing * f64::from(decades - k) < min_gap)
            {
                labelled.pop();
            }
            labelled.push(decades);
        }
        let ty = y + i64::from(h) + 5;
        for k in 0..=decades {
            self.fill_rect(tick_x(k), y + i64::from(h), 1, 3, white);
        }
        for k in labelled {
            let t = LogScale::label(scale.low_exp + k as i32);
            let tw = i64::from(Canvas::text_width(&t, 1));
            self.text(tick_x(k) - tw / 2, ty, &t, 1, white);
        }
        let mid = x + i64::from(w / 2) - i64::from(Canvas::text_width(label, 1) / 2);
        self.text(mid, y - 11, label, 1, white);
    }

    /// Writes the canvas as PNG, atomically: into a temporary file in the target directory,
    /// renamed over `path` once complete, so a failed write leaves an existing file as it was.
    pub fn save_png(&self, path: impl AsRef<std::path::Path>) -> crate::Result<()> {
        let bytes: Vec<u8> = self.rgb.iter().flatten().copied().collect();
        crate::io::output::write_rgb8_png(path.as_ref(), &bytes, self.width, self.height)
    }
}

/// sRGB-encodes a linear value into 8 bits.
pub fn to_srgb8(v: f32) -> u8 {
    let v = v.clamp(0.0, 1.0);
    let s = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0).round() as u8
}

/// A logarithmic scale for error heat maps: whole decades from `10^low_exp` to `10^high_exp`.
/// A value maps to its position between the two on a log axis; values below the lowest decade
/// get the ramp's bottom colour, values above the top one (and infinities and NaN) its top
/// colour, and exactly 0 pure black. On such a scale a 1e-3 structure is as visible next to a
/// 1e-1 one as their ratio deserves, where a linear map would show the first as black.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LogScale {
    /// The exponent of the bottom decade.
    pub low_exp: i32,
    /// The exponent of the top decade, above `low_exp`.
    pub high_exp: i32,
}

impl LogScale {
    /// Decades `10^low_exp ..= 10^high_exp`; `None` unless `low_exp < high_exp` and both are in
    /// -30..=30 (within f32).
    pub fn new(low_exp: i32, high_exp: i32) -> Option<LogScale> {
        let ok = low_exp < high_exp && (-30..=30).contains(&low_exp) && high_exp <= 30;
        ok.then_some(LogScale { low_exp, high_exp })
    }

    /// `decades` decades (at least 1) ending at `max` rounded up to a whole decade, e.g. 4
    /// decades for a `max` of 0.03: 1e-5..1e-1. A `max` that is 0, negative, not finite or
    /// outside 1e-30..1e30 is clamped into that range first (a non-finite one to the top).
    pub fn decades_up_to(max: f64, decades: u32) -> LogScale {
        let decades = decades.clamp(1, 60) as i32;
        let top = if max.is_nan() || max == f64::INFINITY {
            30
        } else {
            max.clamp(1e-30, 1e30).log10().ceil() as i32
        };
        let high_exp = top.clamp(-30 + decades, 30);
        LogScale {
            low_exp: high_exp - decades,
            high_exp,
        }
    }

    /// The number of decades.
    pub fn decades(&self) -> u32 {
        self.high_exp.abs_diff(self.low_exp).max(1)
    }

    /// The colour-map position of `v` in `[0, 1]`: 0 at and below `10^low_exp`, 1 at and above
    /// `10^high_exp` (infinities and NaN too), `None` for exactly 0.
    pub fn position(&self, v: f32) -> Option<f32> {
        if v == 0.0 {
            return None;
        }
        if !v.is_finite() {
            return Some(1.0);
        }
        let lg = f64::from(v.abs()).log10();
        let t = (lg - f64::from(self.low_exp)) / f64::from(self.decades());
        Some(t.clamp(0.0, 1.0) as f32)
    }

    /// The colour of `v`: [`heat`] at [`LogScale::position`], pure black for exactly 0.
    pub fn colour(&self, v: f32) -> [u8; 3] {
        self.position(v).map_or([0, 0, 0], heat)
    }

    /// The tick label of decade `10^exp`: `1e-3`, `1e0`, `1e2`.
    pub fn label(exp: i32) -> String {
        format!("1e{exp}")
    }
}

/// The error colour map at `t` in `[0, 1]` (clamped): black, purple, orange, pale yellow
/// (an inferno-like ramp; perceptually ordered, readable in grey).
pub fn heat(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] = [
        [0.0, 0.0, 0.02],
        [0.34, 0.06, 0.43],
        [0.73, 0.21, 0.33],
        [0.98, 0.55, 0.04],
        [0.99, 1.0, 0.64],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        1.0
    };
    let x = t * (STOPS.len() - 1) as f32;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f32;
    [0, 1, 2].map(|k| ((STOPS[i][k] + (STOPS[i + 1][k] - STOPS[i][k]) * f) * 255.0).round() as u8)
}
