//! The side-by-side figure and table of docs/ENGINES.md: two output folders of the same scene
//! (dem-solver's and liggghts-engine's), compared by `liggghts_engine::compare`.
//!
//!   cargo run --release --features figure --example compare-engines -- CASE.toml DIR_A DIR_B OUT.png
//!
//! Prints a Markdown table (every 1 ms) and draws kinetic energy, mean height and the largest
//! position difference against time.

use liggghts_engine::compare::compare;
use plotters::prelude::*;
use std::path::Path;

/// The figures' font (Debian package fonts-dejavu-core), as dem-solver's figures.
const FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [case, a, b, png] = args.as_slice() else {
        return Err("usage: compare-engines CASE.toml DIR_A DIR_B OUT.png".into());
    };
    let scene = cfddem_scene::Scene::load(Path::new(case))?;
    let periods = scene.domain.as_ref().map_or([None; 3], |d| d.periods());
    let rows = compare(Path::new(a), Path::new(b), periods)?;

    println!("| t (ms) | KE dem-solver (J) | KE liggghts-engine (J) | mean z dem-solver (µm) | mean z liggghts-engine (µm) | contacts (dem-solver / liggghts) | max \\|Δx\\| (nm) | max \\|Δv\\| (µm/s) |");
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in rows.iter().filter(|r| {
        let ms = r.time_s * 1e3;
        (ms - ms.round()).abs() < 1e-6
    }) {
        println!(
            "| {:.0} | {:.4e} | {:.4e} | {:.4} | {:.4} | {} / {} | {:.2} | {:.1} |",
            r.time_s * 1e3,
            r.kinetic_energy_j[0],
            r.kinetic_energy_j[1],
            r.mean_z_m[0] * 1e6,
            r.mean_z_m[1] * 1e6,
            r.contacts[0],
            r.contacts[1],
            r.max_position_diff_m * 1e9,
            r.max_velocity_diff_m_s * 1e6
        );
    }

    let font = std::fs::read(FONT_PATH)
        .map_err(|e| format!("{FONT_PATH}: {e} (install fonts-dejavu-core)"))?;
    let font: &'static [u8] = Box::leak(font.into_boxed_slice());
    plotters::style::register_font("sans-serif", FontStyle::Normal, font)
        .map_err(|_| "not a font")?;
    let root = BitMapBackend::new(png, (900, 1000)).into_drawing_area();
    root.fill(&WHITE)?;
    let panels = root.split_evenly((3, 1));
    let t_end = rows.last().map_or(1.0, |r| r.time_s * 1e3);
    let t: Vec<f64> = rows.iter().map(|r| r.time_s * 1e3).collect();
    let blue = RGBColor(31, 119, 180);
    let orange = RGBColor(255, 127, 14);

    // Kinetic energy in fJ (log scale, from the first non-zero row).
    let ke: Vec<[f64; 2]> = rows
        .iter()
        .map(|r| r.kinetic_energy_j.map(|v| v * 1e15))
        .collect();
    let positive = |v: f64| v > 0.0;
    let ke_max = ke.iter().flatten().copied().fold(0.0, f64::max);
    let ke_min = ke
        .iter()
        .flatten()
        .copied()
        .filter(|&v| positive(v))
        .fold(ke_max, f64::min);
    let mut chart = ChartBuilder::on(&panels[0])
        .caption("settling bed: kinetic energy", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..t_end, (ke_min * 0.5..ke_max * 2.0).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("t (ms)")
        .y_desc("KE (fJ)")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()?;
    for (k, (name, color)) in [("dem-solver", blue), ("liggghts-engine", orange)]
        .into_iter()
        .enumerate()
    {
        chart
            .draw_series(LineSeries::new(
                t.iter()
                    .zip(&ke)
                    .filter(|(_, v)| positive(v[k]))
                    .map(|(x, v)| (*x, v[k])),
                color.stroke_width(2),
            ))?
            .label(name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE)
        .draw()?;

    // Mean height.
    let z: Vec<[f64; 2]> = rows.iter().map(|r| r.mean_z_m.map(|v| v * 1e6)).collect();
    let (z_lo, z_hi) = z
        .iter()
        .flatten()
        .fold((f64::MAX, f64::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    let pad = 0.05 * (z_hi - z_lo).max(1e-3);
    let mut chart = ChartBuilder::on(&panels[1])
        .caption("mean particle height", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..t_end, z_lo - pad..z_hi + pad)?;
    chart
        .configure_mesh()
        .x_desc("t (ms)")
        .y_desc("mean z (µm)")
        .draw()?;
    for (k, (name, color)) in [("dem-solver", blue), ("liggghts-engine", orange)]
        .into_iter()
        .enumerate()
    {
        chart
            .draw_series(LineSeries::new(
                t.iter().zip(&z).map(|(x, v)| (*x, v[k])),
                color.stroke_width(2),
            ))?
            .label(name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE)
        .draw()?;

    // Largest position difference of one particle.
    let dx: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.max_position_diff_m > 0.0)
        .map(|r| (r.time_s * 1e3, r.max_position_diff_m * 1e9))
        .collect();
    let dx_max = dx.iter().map(|p| p.1).fold(1e-3, f64::max);
    let dx_min = dx.iter().map(|p| p.1).fold(dx_max, f64::min);
    let mut chart = ChartBuilder::on(&panels[2])
        .caption(
            "largest position difference of one particle, liggghts-engine vs dem-solver",
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..t_end, (dx_min * 0.5..dx_max * 2.0).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("t (ms)")
        .y_desc("max |Δx| (nm)")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()?;
    chart.draw_series(LineSeries::new(dx, BLACK.stroke_width(2)))?;
    root.present()?;
    eprintln!("wrote {png}");
    Ok(())
}
