//! Checks a screenshot of the real window (taken by `.ci/window_test.sh`
//! under Xvfb): the particle area shows several distinct colours of the
//! colour map, and the side panel is there.
//!
//! Ignored by default; run it with the screenshot's path in
//! `MPS_LAB_SCREENSHOT`:
//! `MPS_LAB_SCREENSHOT=shot.png cargo test --release --test window_screenshot -- --ignored`

use std::fs::File;
use std::io::BufReader;

use bevy::color::ColorToComponents;
use mps_lab::app::render::{BACKGROUND, viridis};

/// An RGB8 image.
struct Shot {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

impl Shot {
    fn load(path: &str) -> Shot {
        let file = File::open(path).unwrap_or_else(|e| panic!("cannot open {path}: {e}"));
        let mut decoder = png::Decoder::new(BufReader::new(file));
        decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
        let mut reader = decoder
            .read_info()
            .unwrap_or_else(|e| panic!("{path} is not a PNG: {e}"));
        let mut buf = vec![0; reader.output_buffer_size().expect("a sane PNG size")];
        let info = reader.next_frame(&mut buf).expect("a decodable frame");
        let channels = info.color_type.samples();
        assert!(
            channels >= 3,
            "colour screenshot expected, got {channels} channels"
        );
        let (width, height) = (info.width as usize, info.height as usize);
        let mut rgb = Vec::with_capacity(width * height * 3);
        for px in buf[..width * height * channels].chunks(channels) {
            rgb.extend_from_slice(&px[..3]);
        }
        Shot { width, height, rgb }
    }

    fn pixel(&self, x: usize, y: usize) -> [i32; 3] {
        let k = 3 * (y * self.width + x);
        [
            self.rgb[k] as i32,
            self.rgb[k + 1] as i32,
            self.rgb[k + 2] as i32,
        ]
    }
}

fn distance2(a: [i32; 3], b: [i32; 3]) -> i32 {
    (0..3).map(|c| (a[c] - b[c]).pow(2)).sum()
}

fn to_u8(c: [f32; 3]) -> [i32; 3] {
    c.map(|v| (v * 255.0).round() as i32)
}

#[test]
#[ignore = "needs a screenshot: run .ci/window_test.sh"]
fn screenshot_shows_the_field_and_the_panel() {
    let path = std::env::var("MPS_LAB_SCREENSHOT")
        .expect("set MPS_LAB_SCREENSHOT to the window screenshot's path");
    let shot = Shot::load(&path);
    let (w, h) = (shot.width, shot.height);
    assert!(w >= 800 && h >= 500, "screenshot {w}x{h} is too small");

    // The panel: egui's dark panel fill over most of the left strip.
    let fill = bevy_egui::egui::Visuals::dark().panel_fill;
    let fill = [fill.r() as i32, fill.g() as i32, fill.b() as i32];
    let share_of_fill = |x0: usize, x1: usize| {
        let mut hits = 0usize;
        let mut all = 0usize;
        for y in 0..h {
            for x in x0..x1 {
                all += 1;
                if distance2(shot.pixel(x, y), fill) <= 3 * 4 * 4 {
                    hits += 1;
                }
            }
        }
        hits as f64 / all as f64
    };
    let panel = share_of_fill(0, 250);
    assert!(
        panel > 0.5,
        "panel colour {fill:?} covers only {:.0} % of the left strip",
        panel * 100.0
    );
    let scene = share_of_fill(w * 2 / 5, w * 19 / 20);
    assert!(
        scene < 0.05,
        "the panel colour covers {:.0} % of the scene",
        scene * 100.0
    );

    // The scene: many pixels of the colour map, spread over several bins.
    let samples: Vec<[i32; 3]> = (0..=64).map(|k| to_u8(viridis(k as f64 / 64.0))).collect();
    let background = to_u8(BACKGROUND.to_srgba().to_f32_array_no_alpha());
    const BINS: usize = 8;
    let mut bins = [0usize; BINS];
    let mut total = 0usize;
    let mut background_pixels = 0usize;
    // Above the colour bar, right of the panel.
    for y in h / 20..h.saturating_sub(90) {
        for x in w * 2 / 5..w * 19 / 20 {
            total += 1;
            let px = shot.pixel(x, y);
            if distance2(px, background) <= 3 * 4 * 4 {
                background_pixels += 1;
                continue;
            }
            let (k, d) = samples
                .iter()
                .enumerate()
                .map(|(k, s)| (k, distance2(px, *s)))
                .min_by_key(|(_, d)| *d)
                .expect("samples");
            if d <= 3 * 10 * 10 {
                bins[(k * BINS / 65).min(BINS - 1)] += 1;
            }
        }
    }
    let mapped: usize = bins.iter().sum();
    assert!(
        mapped as f64 > 0.2 * total as f64,
        "only {mapped} of {total} scene pixels are colour-map colours"
    );
    let used = bins
        .iter()
        .filter(|&&b| b as f64 > 0.005 * total as f64)
        .count();
    assert!(
        used >= 4,
        "the field shows {used} of {BINS} colour-map bins (one flat colour?): {bins:?}"
    );
    assert!(
        background_pixels > 0,
        "no background visible around the tank"
    );
}
