//! A small software rasteriser for `render_mode="rgb_array"`: the track, its limits, the cart,
//! the pole and a voltage bar, in the style of Gymnasium's CartPole.

use sip_dynamics::State;

const BG: [u8; 3] = [255, 255, 255];
const TRACK: [u8; 3] = [80, 80, 80];
const LIMIT: [u8; 3] = [200, 40, 40];
const CART: [u8; 3] = [40, 40, 40];
const POLE: [u8; 3] = [202, 152, 101];
const AXLE: [u8; 3] = [129, 132, 203];
const VOLT_POS: [u8; 3] = [40, 120, 200];
const VOLT_NEG: [u8; 3] = [220, 120, 40];
const TEXT: [u8; 3] = [30, 30, 30];

/// A 5 x 7 bitmap font for the overlay: each glyph is 7 rows of 5 bits (most significant bit
/// leftmost). Characters without a glyph draw as a space.
fn glyph(c: char) -> [u8; 7] {
    match c {
        '0' => [0x0e, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0e],
        '1' => [0x04, 0x0c, 0x04, 0x04, 0x04, 0x04, 0x0e],
        '2' => [0x0e, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1f],
        '3' => [0x1f, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0e],
        '4' => [0x02, 0x06, 0x0a, 0x12, 0x1f, 0x02, 0x02],
        '5' => [0x1f, 0x10, 0x1e, 0x01, 0x01, 0x11, 0x0e],
        '6' => [0x06, 0x08, 0x10, 0x1e, 0x11, 0x11, 0x0e],
        '7' => [0x1f, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0e, 0x11, 0x11, 0x0e, 0x11, 0x11, 0x0e],
        '9' => [0x0e, 0x11, 0x11, 0x0f, 0x01, 0x02, 0x0c],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0c, 0x0c],
        '-' => [0x00, 0x00, 0x00, 0x1f, 0x00, 0x00, 0x00],
        '+' => [0x00, 0x04, 0x04, 0x1f, 0x04, 0x04, 0x00],
        '=' => [0x00, 0x00, 0x1f, 0x00, 0x1f, 0x00, 0x00],
        't' => [0x08, 0x08, 0x1c, 0x08, 0x08, 0x09, 0x06],
        's' => [0x00, 0x00, 0x0e, 0x10, 0x0e, 0x01, 0x1e],
        'a' => [0x00, 0x00, 0x0e, 0x01, 0x0f, 0x11, 0x0f],
        'l' => [0x0c, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0e],
        'p' => [0x00, 0x00, 0x1e, 0x11, 0x1e, 0x10, 0x10],
        'h' => [0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x11],
        'd' => [0x01, 0x01, 0x0d, 0x13, 0x11, 0x11, 0x0f],
        'e' => [0x00, 0x00, 0x0e, 0x11, 0x1f, 0x10, 0x0e],
        'g' => [0x00, 0x0f, 0x11, 0x11, 0x0f, 0x01, 0x0e],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0a, 0x04],
        _ => [0; 7],
    }
}

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>,
}

impl Canvas {
    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            let i = 3 * (y as usize * self.w + x as usize);
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }

    fn rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, c: [u8; 3]) {
        let (xa, xb) = (x0.min(x1).round() as i64, x0.max(x1).round() as i64);
        let (ya, yb) = (y0.min(y1).round() as i64, y0.max(y1).round() as i64);
        for y in ya..=yb {
            for x in xa..=xb {
                self.put(x, y, c);
            }
        }
    }

    /// `text` in the bitmap font, its top-left corner at (`x`, `y`), each font pixel `k` pixels.
    fn text(&mut self, x: f64, y: f64, k: usize, text: &str) {
        let k = k.max(1) as i64;
        let (x0, y0) = (x.round() as i64, y.round() as i64);
        for (i, c) in text.chars().enumerate() {
            for (row, bits) in glyph(c).iter().enumerate() {
                for col in 0..5 {
                    if bits & (0x10 >> col) != 0 {
                        for dy in 0..k {
                            for dx in 0..k {
                                let px = x0 + (i as i64 * 6 + col) * k + dx;
                                self.put(px, y0 + row as i64 * k + dy, TEXT);
                            }
                        }
                    }
                }
            }
        }
    }

    /// A thick segment: every pixel within `r` of the segment.
    fn segment(&mut self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), r: f64, c: [u8; 3]) {
        let (dx, dy) = (x1 - x0, y1 - y0);
        let len2 = (dx * dx + dy * dy).max(1e-12);
        let (xa, xb) = ((x0.min(x1) - r).floor() as i64, (x0.max(x1) + r).ceil() as i64);
        let (ya, yb) = ((y0.min(y1) - r).floor() as i64, (y0.max(y1) + r).ceil() as i64);
        for y in ya..=yb {
            for x in xa..=xb {
                let (px, py) = (x as f64 - x0, y as f64 - y0);
                let t = ((px * dx + py * dy) / len2).clamp(0.0, 1.0);
                let (ex, ey) = (px - t * dx, py - t * dy);
                if ex * ex + ey * ey <= r * r {
                    self.put(x, y, c);
                }
            }
        }
    }
}

/// Draw the plant at `s` into an RGB buffer (row-major, `height x width x 3`).
///
/// Drawn to scale (one metre is the same number of pixels both ways): at most `+-1.25 x_limit`
/// of track fills the width, and the pole, drawn as the uniform rod of the equations of motion
/// (length `2 lp`: 0.66 m for the default `lp`; the real rod is 0.6413 m), fits above the track.
/// The red marks are the failure limits `+-x_limit`. The pole is drawn at the true angle
/// (counter-clockwise positive, so a positive `alpha` leans left). The bar at the bottom shows
/// the applied voltage as a fraction `volts_frac` of the limit (blue right, orange left). With
/// `full_circle` (the swing-up task) the track runs through the middle and the pole fits both
/// above and below it, so a hanging pole is drawn whole. `overlay`, when given, is written in the
/// top-left corner (time, angle, voltage).
#[allow(clippy::too_many_arguments)]
pub fn draw(
    s: &State,
    x_limit: f64,
    lp: f64,
    volts_frac: f64,
    full_circle: bool,
    width: usize,
    height: usize,
    overlay: Option<&str>,
) -> Vec<u8> {
    draw_links(s.x, &[(s.alpha, 2.0 * lp)], x_limit, volts_frac, full_circle, width, height, overlay)
}

/// [`draw`] for a chain of links on the cart at `x`: each `(angle from upright, length in m)`,
/// the first hinged on the cart, each next one at the end of the one before (the double
/// pendulum: the lower link to its joint, then the upper link), an axle at every hinge.
#[allow(clippy::too_many_arguments)]
pub fn draw_links(
    x: f64,
    links: &[(f64, f64)],
    x_limit: f64,
    volts_frac: f64,
    full_circle: bool,
    width: usize,
    height: usize,
    overlay: Option<&str>,
) -> Vec<u8> {
    let mut cv = Canvas { w: width, h: height, px: [BG].repeat(width * height).concat() };
    let (w, h) = (width as f64, height as f64);
    let (room, track_y) = if full_circle { (0.36 * h, 0.45 * h) } else { (0.6 * h, 0.75 * h) };
    let reach: f64 = links.iter().map(|l| l.1).sum();
    let scale = (w / (2.5 * x_limit)).min(room / reach);
    let to_px = |x: f64| w / 2.0 + x * scale;
    cv.rect(0.0, track_y, w, track_y + 1.0, TRACK);
    for sign in [-1.0, 1.0] {
        let xl = to_px(sign * x_limit);
        cv.rect(xl - 1.0, track_y - 0.08 * h, xl + 1.0, track_y + 0.04 * h, LIMIT);
    }
    let cx = if x.is_finite() { to_px(x) } else { w / 2.0 };
    let (cw, ch) = (0.1 * w, 0.06 * h);
    cv.rect(cx - cw / 2.0, track_y - ch, cx + cw / 2.0, track_y, CART);
    let mut pivot = (cx, track_y - ch);
    for &(angle, length) in links {
        let len = length * scale;
        let a = if angle.is_finite() { angle } else { 0.0 };
        let tip = (pivot.0 - len * a.sin(), pivot.1 - len * a.cos());
        cv.segment(pivot, tip, (0.012 * w).max(1.5), POLE);
        cv.segment(pivot, pivot, (0.008 * w).max(1.5), AXLE);
        pivot = tip;
    }
    let f = if volts_frac.is_finite() { volts_frac.clamp(-1.0, 1.0) } else { 0.0 };
    let bar_y = 0.9 * h;
    cv.rect(w / 2.0, bar_y, w / 2.0 + f * 0.4 * w, bar_y + 0.02 * h, if f >= 0.0 { VOLT_POS } else { VOLT_NEG });
    cv.rect(w / 2.0, bar_y - 0.01 * h, w / 2.0, bar_y + 0.03 * h, TRACK);
    if let Some(t) = overlay {
        cv.text(0.02 * w, 0.02 * h, (height / 200).max(1), t);
    }
    cv.px
}
