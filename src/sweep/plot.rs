//! `sweep.png`: error against wall time on log axes, one colour per value
//! of the first varied key, the Pareto front joined and labelled.

use std::path::Path;
use std::sync::OnceLock;

use plotters::prelude::*;
use plotters::style::FontStyle;

use super::{Row, Sweep};

/// Ubuntu Light (Ubuntu Font Licence, `assets/fonts/UFL.txt`), embedded so
/// that no system font library is needed.
const FONT: &[u8] = include_bytes!("../../assets/fonts/Ubuntu-Light.ttf");
const FAMILY: &str = "sans-serif";

fn register_font() -> Result<(), String> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED
        .get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err("the embedded font could not be read".into())
    }
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
    RGBColor(127, 127, 127),
];
const FRONT: RGBColor = RGBColor(214, 39, 40);

/// Draws the plot; rows without a positive error or wall time are left out.
pub fn draw(path: &Path, sweep: &Sweep, rows: &[Row]) -> Result<(), String> {
    register_font()?;
    let shown: Vec<&Row> = rows
        .iter()
        .filter(|r| r.status == "completed")
        .filter(|r| r.wall.is_some_and(|w| w > 0.0) && r.error.is_some_and(|e| e > 0.0))
        .collect();
    let root = BitMapBackend::new(path, (1280, 760)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (plot_area, panel) = root.split_horizontally(900);
    let name = Path::new(&sweep.file)
        .file_stem()
        .map_or(sweep.file.clone(), |n| n.to_string_lossy().into_owned());
    let title = format!("{name}: error ({:?}) against wall time", sweep.reference)
        .replace("MartinMoyce", "Martin & Moyce");
    if shown.is_empty() {
        root.draw(&Text::new(
            format!("{title}: no completed, scored point yet"),
            (40, 40),
            (FAMILY, 22).into_font(),
        ))
        .map_err(|e| e.to_string())?;
        return root.present().map_err(|e| e.to_string());
    }
    let (mut w0, mut w1, mut e0, mut e1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for r in &shown {
        let (w, e) = (r.wall.unwrap_or(1.0), r.error.unwrap_or(1.0));
        w0 = w0.min(w);
        w1 = w1.max(w);
        e0 = e0.min(e);
        e1 = e1.max(e);
    }
    let (w0, w1) = (w0 / 1.6, w1 * 1.6);
    // Headroom at the top for the legend.
    let (e0, e1) = (e0 / 1.5, e1 * 5.0);

    let mut chart = ChartBuilder::on(&plot_area)
        .caption(title, (FAMILY, 24))
        .margin(18)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d((w0..w1).log_scale(), (e0..e1).log_scale())
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("wall time of the stepping, s (log)")
        .y_desc("error (log)")
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v))
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 17))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| e.to_string())?;

    let first = sweep.short_keys().first().cloned().unwrap_or_default();
    let mut groups: Vec<String> = Vec::new();
    for r in &shown {
        let v = r.values.first().cloned().unwrap_or_default();
        if !groups.contains(&v) {
            groups.push(v);
        }
    }
    for (g, value) in groups.iter().enumerate() {
        let colour = PALETTE[g % PALETTE.len()];
        let points: Vec<(f64, f64)> = shown
            .iter()
            .filter(|r| r.values.first() == Some(value))
            .map(|r| (r.wall.unwrap_or(1.0), r.error.unwrap_or(1.0)))
            .collect();
        chart
            .draw_series(
                points
                    .iter()
                    .map(|&p| Circle::new(p, 5, colour.mix(0.75).filled())),
            )
            .map_err(|e| e.to_string())?
            .label(format!("{first} = {value}"))
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, colour.filled()));
    }

    let mut front: Vec<&Row> = shown.iter().copied().filter(|r| r.pareto).collect();
    front.sort_by(|a, b| a.wall.unwrap_or(0.0).total_cmp(&b.wall.unwrap_or(0.0)));
    let line: Vec<(f64, f64)> = front
        .iter()
        .map(|r| (r.wall.unwrap_or(1.0), r.error.unwrap_or(1.0)))
        .collect();
    chart
        .draw_series(LineSeries::new(line.clone(), FRONT.stroke_width(2)))
        .map_err(|e| e.to_string())?
        .label("Pareto front")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], FRONT.stroke_width(2)));
    chart
        .draw_series(
            line.iter()
                .map(|&p| Circle::new(p, 7, FRONT.stroke_width(2))),
        )
        .map_err(|e| e.to_string())?;
    for (i, r) in front.iter().enumerate() {
        let at = (r.wall.unwrap_or(1.0), r.error.unwrap_or(1.0));
        // Alternately above and below: neighbours on the front are often close.
        let offset = if i % 2 == 0 { (6, -22) } else { (6, 8) };
        chart
            .draw_series(std::iter::once(
                EmptyElement::at(at)
                    + Text::new(
                        format!("#{}", r.index),
                        offset,
                        (FAMILY, 16).into_font().color(&FRONT),
                    ),
            ))
            .map_err(|e| e.to_string())?;
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    let keys = sweep.short_keys();
    let text = |line: String, y: i32, size: u32, colour: RGBColor| {
        panel.draw(&Text::new(
            line,
            (10, y),
            (FAMILY, size).into_font().color(&colour),
        ))
    };
    text("Pareto front, fastest first".into(), 40, 20, FRONT).map_err(|e| e.to_string())?;
    let mut y = 72;
    for r in &front {
        text(
            format!(
                "#{}: {} s wall, error {}",
                r.index,
                super::short(r.wall),
                super::short(r.error)
            ),
            y,
            16,
            BLACK,
        )
        .map_err(|e| e.to_string())?;
        y += 20;
        for (k, v) in keys.iter().zip(&r.values) {
            text(format!("    {k} = {v}"), y, 14, RGBColor(70, 70, 70))
                .map_err(|e| e.to_string())?;
            y += 17;
        }
        y += 8;
        if y > 720 {
            text("(more in sweep.md)".into(), y, 14, BLACK).map_err(|e| e.to_string())?;
            break;
        }
    }
    root.present().map_err(|e| e.to_string())
}

/// `starts/<g>.png`: a group's mean smoothed probe signals after impact,
/// each in a band of ±2 standard errors, and Wagner's Cp_max where known.
pub fn draw_starts(
    path: &Path,
    title: &str,
    group: &super::starts::Group,
    columns: &[String],
    unit: &str,
    wagner: Option<f64>,
) -> Result<(), String> {
    register_font()?;
    let root = BitMapBackend::new(path, (1100, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let step = group.series_step;
    let len = group.series.iter().map(Vec::len).max().unwrap_or(0);
    let t1 = (len.max(2) - 1) as f64 * step * 1e3;
    let top = group
        .series
        .iter()
        .flatten()
        .map(|(m, e)| m + 2.0 * e)
        .chain(wagner)
        .fold(0.0, f64::max)
        * 1.1;
    let bottom = group
        .series
        .iter()
        .flatten()
        .map(|(m, e)| m - 2.0 * e)
        .fold(0.0, f64::min);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FAMILY, 20))
        .margin(18)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t1.max(1e-3), bottom..top.max(1e-9))
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(match group.impact_speed {
            Some(v) if v.max > v.min => format!(
                "time after impact, ms, at the mean impact speed {:.3} m/s (each run's t·V / V_mean)",
                v.mean
            ),
            _ => "time after impact, ms".into(),
        })
        .y_desc(format!("smoothed pressure, {unit}"))
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 17))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| e.to_string())?;
    let names = columns.iter().map(|c| c.split('[').next().unwrap_or(c));
    for (j, (name, series)) in names.zip(&group.series).enumerate() {
        if series.is_empty() {
            continue;
        }
        let colour = PALETTE[j % PALETTE.len()];
        let t = |k: usize| k as f64 * step * 1e3;
        let mut band: Vec<(f64, f64)> = series
            .iter()
            .enumerate()
            .map(|(k, (m, e))| (t(k), m + 2.0 * e))
            .collect();
        band.extend(
            series
                .iter()
                .enumerate()
                .rev()
                .map(|(k, (m, e))| (t(k), m - 2.0 * e)),
        );
        chart
            .draw_series(std::iter::once(Polygon::new(
                band,
                colour.mix(0.2).filled(),
            )))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(
                series.iter().enumerate().map(|(k, (m, _))| (t(k), *m)),
                colour.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?
            .label(name.to_string())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
    }
    if let Some(cp) = wagner {
        chart
            .draw_series(LineSeries::new(
                [(0.0, cp), (t1, cp)],
                FRONT.stroke_width(1),
            ))
            .map_err(|e| e.to_string())?
            .label(format!("Wagner's Cp_max {cp:.2}"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], FRONT.stroke_width(1)));
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    root.present().map_err(|e| e.to_string())
}

/// The series' legend, boxed, at `position`.
fn legend<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<(), String>
where
    DB: DrawingBackend + 'a,
    CT: CoordTranslate,
{
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .label_font((FAMILY, 15))
        .draw()
        .map_err(|e| e.to_string())
}

/// An axis tick's value to three significant digits, without the
/// round-off a log axis leaves in it (0.6000000000000001 reads 0.6).
fn tick_label(v: f64) -> String {
    format!("{v:.2e}")
        .parse::<f64>()
        .map_or_else(|_| v.to_string(), |r| r.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_drop_the_round_off() {
        assert_eq!(tick_label(0.6000000000000001), "0.6");
        assert_eq!(tick_label(0.1 * 3.0), "0.3");
        assert_eq!(tick_label(20.0), "20");
        assert_eq!(tick_label(0.012345), "0.0123");
    }
}
