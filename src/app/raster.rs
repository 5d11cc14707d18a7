//! Particles drawn into an RGBA image on the CPU, one disc per particle, at
//! the window's own pixel size; the renderer shows that image as one
//! textured quad.
//!
//! Why not one triangle mesh: under Mesa's software Vulkan (lavapipe, the CI
//! window and any machine without a GPU driver) the rasteriser pays for
//! every tiny triangle, and the 5870-particle default case as hexagons
//! (41 000 vertices, 35 000 triangles) held the window at about 8 frames/s
//! even while paused. Filling the same discs here takes a millisecond or
//! two, and the GPU's work no longer grows with the particle count.
//!
//! Pure functions over a [`Frame`]; no Bevy systems.

use glam::Vec2;

use super::render::{ColourField, ColourSettings, kind_colour, robust_range, viridis};
use super::worker::Frame;
use crate::mps::ParticleKind;

/// Bytes per pixel (RGBA8, sRGB).
pub const BYTES_PER_PIXEL: usize = 4;

/// Where the image lies in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Viewport {
    /// World position of the image's top-left corner, m.
    pub top_left: Vec2,
    /// World metres per image pixel.
    pub metres_per_pixel: f32,
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
}

impl Viewport {
    /// The image pixel (fractional; x right, y down) of world point `p`.
    pub fn to_pixel(&self, p: Vec2) -> Vec2 {
        let d = (p - self.top_left) / self.metres_per_pixel;
        Vec2::new(d.x, -d.y)
    }
}

/// Each particle's sRGB colour (0..1) for `settings`, and the colour range
/// used (field units).
pub fn particle_colours(frame: &Frame, settings: &ColourSettings) -> (Vec<[f32; 3]>, (f64, f64)) {
    let p = &frame.particles;
    let n = p.len();
    let field = settings.field;
    // Colour range from the fluid values.
    let range = if field == ColourField::FreeSurface {
        (0.0, 1.0)
    } else if settings.auto_range {
        let mut values: Vec<f64> = (0..n)
            .filter(|&i| p.kind[i] == ParticleKind::Fluid)
            .map(|i| field.value(frame, i))
            .collect();
        robust_range(&mut values)
    } else if settings.fixed_max > settings.fixed_min {
        (settings.fixed_min, settings.fixed_max)
    } else {
        (settings.fixed_min, settings.fixed_min + 1.0)
    };
    let span = range.1 - range.0;
    let colours = (0..n)
        .map(|i| {
            let kind = p.kind[i];
            if kind != ParticleKind::Fluid {
                return kind_colour(kind);
            }
            let t = match field {
                ColourField::FreeSurface => {
                    if field.value(frame, i) > 0.5 {
                        1.0
                    } else {
                        0.25
                    }
                }
                _ => (field.value(frame, i) - range.0) / span,
            };
            viridis(t)
        })
        .collect();
    (colours, range)
}

/// An sRGB colour (0..1) as RGBA8.
pub fn rgba8(srgb: [f32; 3]) -> [u8; BYTES_PER_PIXEL] {
    let c = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    [c(srgb[0]), c(srgb[1]), c(srgb[2]), 255]
}

/// Fills the pixels whose centres lie within `radius` pixels of `centre`
/// (pixel coordinates). A radius under 1/√2 is raised to it, so a particle
/// smaller than a pixel still lights the pixel it is in.
fn fill_disc(
    rgba: &mut [u8],
    width: usize,
    height: usize,
    centre: Vec2,
    radius: f32,
    colour: [u8; BYTES_PER_PIXEL],
) {
    let r = radius.max(std::f32::consts::FRAC_1_SQRT_2);
    let r2 = r * r;
    // Rows whose centre (y + 0.5) lies within r of the centre.
    let y0 = (centre.y - r - 0.5).ceil().max(0.0);
    let y1 = (centre.y + r - 0.5).floor().min(height as f32 - 1.0);
    // Also false for a NaN centre.
    if y0.partial_cmp(&y1).is_none_or(|o| o.is_gt()) || width == 0 {
        return;
    }
    for y in y0 as usize..=y1 as usize {
        let dy = y as f32 + 0.5 - centre.y;
        let half2 = r2 - dy * dy;
        if half2 < 0.0 {
            continue;
        }
        let half = half2.sqrt();
        let x0 = (centre.x - half - 0.5).ceil().max(0.0);
        let x1 = (centre.x + half - 0.5).floor().min(width as f32 - 1.0);
        if x0.partial_cmp(&x1).is_none_or(|o| o.is_gt()) {
            continue;
        }
        let row = y * width * BYTES_PER_PIXEL;
        let span = &mut rgba
            [row + x0 as usize * BYTES_PER_PIXEL..row + (x1 as usize + 1) * BYTES_PER_PIXEL];
        for px in span.chunks_exact_mut(BYTES_PER_PIXEL) {
            px.copy_from_slice(&colour);
        }
    }
}

/// What [`draw_particles`] drew.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Drawn {
    /// The colour range used (field units).
    pub range: (f64, f64),
    /// Particles with at least part of their disc inside the image.
    pub visible: usize,
}

/// Clears `rgba` (`viewport.width × viewport.height` RGBA8 pixels, rows top
/// to bottom) to `background` and draws every particle of `frame` as a
/// disc of radius 0.6 l0 (neighbours on the lattice overlap a little, so
/// the water shows no gaps), coloured for `settings`. Wall and fluid
/// particles first, the body's last, so the wedge lies over the water.
pub fn draw_particles(
    frame: &Frame,
    settings: &ColourSettings,
    viewport: &Viewport,
    background: [u8; BYTES_PER_PIXEL],
    rgba: &mut [u8],
) -> Drawn {
    let (w, h) = (viewport.width, viewport.height);
    assert_eq!(rgba.len(), w * h * BYTES_PER_PIXEL, "image size");
    for px in rgba.chunks_exact_mut(BYTES_PER_PIXEL) {
        px.copy_from_slice(&background);
    }
    let (colours, range) = particle_colours(frame, settings);
    let p = &frame.particles;
    let radius = 0.6 * frame.l0 as f32 / viewport.metres_per_pixel;
    let margin = radius.max(1.0);
    let mut visible = 0;
    for body_pass in [false, true] {
        for (i, colour) in colours.iter().enumerate() {
            if p.kind[i].is_body() != body_pass {
                continue;
            }
            let c = viewport.to_pixel(p.position[i].as_vec2());
            if !c.is_finite()
                || c.x < -margin
                || c.y < -margin
                || c.x > w as f32 + margin
                || c.y > h as f32 + margin
            {
                continue;
            }
            visible += 1;
            fill_disc(rgba, w, h, c, radius, rgba8(*colour));
        }
    }
    Drawn { range, visible }
}

/// The default case at l0 = 0.02 m, as the window would first draw it
/// (for the drawing tests).
#[cfg(test)]
pub(super) fn default_frame() -> Frame {
    let case = crate::case::CaseFile::parse(
        crate::case::DEFAULT_CASE,
        "default",
        &["solver.l0=0.02".into()],
    )
    .expect("valid");
    let run = crate::run::Run::new(case, "default").expect("builds");
    Frame::of(&run)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pixel(rgba: &[u8], width: usize, x: usize, y: usize) -> [u8; 4] {
        let k = (y * width + x) * BYTES_PER_PIXEL;
        [rgba[k], rgba[k + 1], rgba[k + 2], rgba[k + 3]]
    }

    #[test]
    fn a_disc_covers_the_pixels_within_its_radius() {
        let (w, h) = (20, 10);
        let mut rgba = vec![0; w * h * BYTES_PER_PIXEL];
        fill_disc(&mut rgba, w, h, Vec2::new(10.0, 5.0), 2.0, [9, 8, 7, 255]);
        let lit: Vec<(usize, usize)> = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| pixel(&rgba, w, x, y)[3] == 255)
            .collect();
        for &(x, y) in &lit {
            let d = Vec2::new(x as f32 + 0.5, y as f32 + 0.5) - Vec2::new(10.0, 5.0);
            assert!(d.length() <= 2.0, "({x}, {y}) lit at {}", d.length());
        }
        // The 12 pixel centres within 2 px of a pixel corner.
        assert_eq!(lit.len(), 12);
        // Partly outside the image: clipped, no panic.
        fill_disc(&mut rgba, w, h, Vec2::new(-1.0, 9.5), 3.0, [1, 1, 1, 255]);
        assert_eq!(pixel(&rgba, w, 0, 9), [1, 1, 1, 255]);
        fill_disc(&mut rgba, w, h, Vec2::new(1e9, -1e9), 3.0, [1, 1, 1, 255]);
        // A particle under a pixel wide still lights its pixel.
        let mut rgba = vec![0; w * h * BYTES_PER_PIXEL];
        fill_disc(&mut rgba, w, h, Vec2::new(3.9, 7.1), 0.01, [5, 5, 5, 255]);
        assert_eq!(pixel(&rgba, w, 3, 7), [5, 5, 5, 255]);
        assert_eq!(rgba.iter().filter(|&&b| b == 255).count(), 1);
    }

    #[test]
    fn every_particle_lands_where_it_is_with_its_colour() {
        let frame = default_frame();
        let p = &frame.particles;
        // Two pixels per l0, the image's top-left at the scene's.
        let lo = p
            .position
            .iter()
            .fold(Vec2::splat(f32::INFINITY), |a, q| a.min(q.as_vec2()));
        let hi = p
            .position
            .iter()
            .fold(Vec2::splat(f32::NEG_INFINITY), |a, q| a.max(q.as_vec2()));
        let mpp = 0.5 * frame.l0 as f32;
        let viewport = Viewport {
            top_left: Vec2::new(lo.x - 0.1, hi.y + 0.1),
            metres_per_pixel: mpp,
            width: ((hi.x - lo.x + 0.2) / mpp) as usize + 1,
            height: ((hi.y - lo.y + 0.2) / mpp) as usize + 1,
        };
        let mut rgba = vec![0; viewport.width * viewport.height * BYTES_PER_PIXEL];
        let background = [1, 2, 3, 255];
        let drawn = draw_particles(
            &frame,
            &ColourSettings::default(),
            &viewport,
            background,
            &mut rgba,
        );
        assert_eq!(drawn.visible, p.len());
        let (colours, range) = particle_colours(&frame, &ColourSettings::default());
        assert_eq!(drawn.range, range);
        let at = |i: usize| {
            let c = viewport.to_pixel(p.position[i].as_vec2());
            pixel(&rgba, viewport.width, c.x as usize, c.y as usize)
        };
        let first = |kind| p.kind.iter().position(|k| *k == kind).expect("present");
        // Walls are grey (equal channels), the wedge orange (red > blue),
        // each exactly its particle's colour.
        let wall = first(ParticleKind::Wall);
        let body = first(ParticleKind::BodySurface);
        assert_eq!(at(wall), rgba8(colours[wall]));
        assert_eq!(at(body), rgba8(colours[body]));
        assert!(at(wall)[0].abs_diff(at(wall)[2]) < 20);
        assert!(at(body)[0] > 2 * at(body)[2]);
        // Far corners are background.
        assert_eq!(pixel(&rgba, viewport.width, 0, 0), background);
        let fixed = ColourSettings {
            auto_range: false,
            fixed_min: 10.0,
            fixed_max: 20.0,
            ..ColourSettings::default()
        };
        assert_eq!(particle_colours(&frame, &fixed).1, (10.0, 20.0));
        // Moved right by ten pixels' worth, the same particle is ten pixels on.
        let shifted = Viewport {
            top_left: viewport.top_left - Vec2::new(10.0 * mpp, 0.0),
            ..viewport
        };
        let a = viewport.to_pixel(p.position[wall].as_vec2());
        let b = shifted.to_pixel(p.position[wall].as_vec2());
        assert!((b.x - a.x - 10.0).abs() < 1e-3 && (b.y - a.y).abs() < 1e-3);
    }

    #[test]
    fn particles_outside_the_image_are_skipped() {
        let frame = default_frame();
        let viewport = Viewport {
            top_left: Vec2::new(100.0, 100.0),
            metres_per_pixel: 0.001,
            width: 8,
            height: 8,
        };
        let mut rgba = vec![0; 8 * 8 * BYTES_PER_PIXEL];
        let drawn = draw_particles(
            &frame,
            &ColourSettings::default(),
            &viewport,
            [7, 7, 7, 255],
            &mut rgba,
        );
        assert_eq!(drawn.visible, 0);
        assert!(rgba.chunks_exact(4).all(|px| px == [7, 7, 7, 255]));
    }
}
