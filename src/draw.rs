//! A small 8-bit RGB canvas for the demo's contact sheets and the benchmark's plots: text from
//! an 8x8 bitmap font, rectangles, lines, markers and an error colour map.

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

    /// Pastes per-pixel values through the error colour map, `full_scale` mapping to the top.
    pub fn paste_heat(&mut self, values: &[f32], w: u32, x: i64, y: i64, full_scale: f32) {
        for (n, v) in values.iter().enumerate() {
            let (i, j) = (n as u32 % w, n as u32 / w);
            self.put(x + i64::from(i), y + i64::from(j), heat(v / full_scale));
        }
    }

    /// A horizontal colour bar of the error map with labels at 0 and `full_scale`.
    pub fn colour_bar(&mut self, x: i64, y: i64, w: u32, h: u32, full_scale: f32, label: &str) {
        for i in 0..w {
            let c = heat(i as f32 / (w.max(2) - 1) as f32);
            self.fill_rect(x + i64::from(i), y, 1, h, c);
        }
        let white = [230, 230, 230];
        let ty = y + i64::from(h) + 2;
        self.text(x, ty, "0", 1, white);
        let top = format!("{full_scale:.3}");
        self.text(
            x + i64::from(w) - i64::from(Canvas::text_width(&top, 1)),
            ty,
            &top,
            1,
            white,
        );
        let mid = x + i64::from(w / 2) - i64::from(Canvas::text_width(label, 1) / 2);
        self.text(mid, y - 11, label, 1, white);
    }

    /// Writes the canvas as PNG.
    pub fn save_png(&self, path: impl AsRef<std::path::Path>) -> crate::Result<()> {
        let path = path.as_ref();
        let bytes: Vec<u8> = self.rgb.iter().flatten().copied().collect();
        image::save_buffer(
            path,
            &bytes,
            self.width,
            self.height,
            image::ColorType::Rgb8,
        )?;
        Ok(())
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
