//! Figures a person would rather look at than read, drawn as PNG with plotters.

use cfddem_scene::Scene;
use plotters::prelude::*;
use std::path::Path;

/// Where the figures' font comes from (Debian package fonts-dejavu-core).
const FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    #[error("{FONT_PATH}: cannot read the figure font ({0}); install the Debian package fonts-dejavu-core")]
    Font(std::io::Error),
    #[error("{path}: cannot draw the figure: {message}")]
    Draw { path: String, message: String },
}

fn register_font() -> Result<(), FigureError> {
    static REGISTERED: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            let bytes = std::fs::read(FONT_PATH).map_err(|e| e.to_string())?;
            // The font lives for the whole process: plotters wants it 'static.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
                .map_err(|_| "not a font".to_owned())
        })
        .clone()
        .map_err(|e| FigureError::Font(std::io::Error::other(e)))
}

/// Figure 2b of the paper for a finished run in `dir`: the first particle of `particles.csv`
/// (fall velocity and distance at every output row) against eq. 23 integrated with RK4,
/// written as `dir/settling.png`. The runner calls it when `output.settling_figure` is set.
pub fn write_settling_figure_of_run(scene: &Scene, dir: &Path) -> Result<(), FigureError> {
    let path = dir.join("particles.csv");
    let fail = |message: String| FigureError::Draw {
        path: path.display().to_string(),
        message,
    };
    let text = std::fs::read_to_string(&path).map_err(|e| fail(e.to_string()))?;
    let mut first: Option<(String, f64)> = None;
    let mut simulation = Vec::new();
    for line in text.lines().skip(1) {
        // time_s,id,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,... (engine_kit::csv::PARTICLES_HEADER)
        let f: Vec<&str> = line.split(',').collect();
        let num = |k: usize| -> Result<f64, FigureError> {
            f.get(k)
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| fail(format!("unreadable row {line:?}")))
        };
        let (t, z, vz) = (num(0)?, num(4)?, num(7)?);
        let id = f[1].to_owned();
        let z0 = match &first {
            None => {
                first = Some((id.clone(), z));
                z
            }
            Some((first_id, _)) if *first_id != id => continue,
            Some((_, z0)) => *z0,
        };
        simulation.push([t, -vz, z0 - z]);
    }
    if simulation.is_empty() {
        return Err(fail("no particle rows to draw".to_owned()));
    }
    let every = (scene.output.interval_s.max(scene.coupling.dt_fluid_s) / 1e-5)
        .round()
        .max(1.0) as usize;
    let theory = settling_theory(scene, scene.run.end_time_s, 1e-5, every);
    write_settling_figure(&dir.join("settling.png"), &simulation, &theory)
}

/// Paper eq. 23 for a single sphere released at rest, integrated with classical RK4 at
/// `dt_s`: returns (t, fall velocity, fall distance) every `every` steps. Positive down.
pub fn settling_theory(scene: &Scene, end_s: f64, dt_s: f64, every: usize) -> Vec<[f64; 3]> {
    let d = scene.particles.diameter_m;
    // No fluid, no settling (a dry scene cannot ask for the figure: output.settling_figure).
    let Some(fluid) = &scene.fluid else {
        return Vec::new();
    };
    let (rho_p, rho, mu) = (
        scene.particles.density_kg_m3,
        fluid.density_kg_m3,
        fluid.viscosity_pa_s,
    );
    let g = {
        let v = scene.run.gravity_m_s2;
        (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
    };
    let law = scene.coupling.drag_law;
    // du/dt = (1 - rho/rho_p) g - 3/4 rho C_d u^2 / (rho_p d) = (1 - rho/rho_p) g - K u / m.
    let m = rho_p * core::f64::consts::PI * d * d * d / 6.0;
    let accel = |u: f64| (1.0 - rho / rho_p) * g - law.coefficient(d, u.abs(), rho, mu) * u / m;
    let steps = (end_s / dt_s).round() as usize;
    let (mut u, mut x) = (0.0, 0.0);
    let mut out = vec![[0.0, 0.0, 0.0]];
    for n in 0..steps {
        let k1 = accel(u);
        let k2 = accel(u + 0.5 * dt_s * k1);
        let k3 = accel(u + 0.5 * dt_s * k2);
        let k4 = accel(u + dt_s * k3);
        x += dt_s * (u + dt_s / 6.0 * (k1 + k2 + k3));
        u += dt_s / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        if (n + 1) % every == 0 {
            out.push([(n + 1) as f64 * dt_s, u, x]);
        }
    }
    out
}

/// The paper's Figure 2b: velocity and displacement against time, simulation (points) and
/// theory (lines). Both series are (t, velocity, displacement).
pub fn write_settling_figure(
    path: &Path,
    simulation: &[[f64; 3]],
    theory: &[[f64; 3]],
) -> Result<(), FigureError> {
    register_font()?;
    let fail = |e: &dyn std::fmt::Display| FigureError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let root = BitMapBackend::new(path, (1100, 450)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let (left, right) = root.split_horizontally(550);
    let t_end = theory.last().map_or(1.0, |p| p[0]);
    for (area, column, label) in [
        (left, 1, "fall velocity (m/s)"),
        (right, 2, "displacement (m)"),
    ] {
        let top = theory
            .iter()
            .chain(simulation)
            .map(|p| p[column])
            .fold(0.0f64, f64::max)
            * 1.1;
        let mut chart = ChartBuilder::on(&area)
            .caption(format!("Settling sphere: {label}"), ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_end, 0.0..top.max(1e-12))
            .map_err(|e| fail(&e))?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc(label)
            .draw()
            .map_err(|e| fail(&e))?;
        chart
            .draw_series(LineSeries::new(
                theory.iter().map(|p| (p[0], p[column])),
                BLUE.stroke_width(2),
            ))
            .map_err(|e| fail(&e))?
            .label("theory (paper eq. 23-24)")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE.stroke_width(2)));
        let stride = (simulation.len() / 40).max(1);
        chart
            .draw_series(
                simulation
                    .iter()
                    .step_by(stride)
                    .map(|p| Circle::new((p[0], p[column]), 4, RED.filled())),
            )
            .map_err(|e| fail(&e))?
            .label("simulation (fluid-solver + dem-solver)")
            .legend(|(x, y)| Circle::new((x + 10, y), 4, RED.filled()));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(|e| fail(&e))?;
    }
    root.present().map_err(|e| fail(&e))
}

/// A circle in the x-y plane (a soil grain seen from above), m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle2 {
    pub center_m: [f64; 2],
    pub radius_m: f64,
}

impl Circle2 {
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let (dx, dy) = (p[0] - self.center_m[0], p[1] - self.center_m[1]);
        dx * dx + dy * dy < self.radius_m * self.radius_m
    }
}

/// One line of a mass-in-model figure: (t s, mass kg) points.
pub struct MassSeries {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// Colours of the lines and agglomerates: distinct on white, none of them grey.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
    RGBColor(227, 119, 194),
    RGBColor(140, 86, 75),
    RGBColor(188, 189, 34),
    RGBColor(0, 0, 128),
];

/// The paper's Figures 3a, 4a and 5a: mass of particles in the model against time, one line
/// per case, in micrograms.
pub fn write_mass_figure(
    path: &Path,
    title: &str,
    series: &[MassSeries],
) -> Result<(), FigureError> {
    register_font()?;
    let fail = |e: &dyn std::fmt::Display| FigureError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    draw_mass_chart(&root, title, 22, series).map_err(|e| fail(&e))?;
    root.present().map_err(|e| fail(&e))
}

/// Mass-in-model charts side by side, two columns: one panel (title, lines) per entry of
/// `panels`, the lines of each panel in the same colours (`paper-compare`'s figure).
pub fn write_mass_panels(
    path: &Path,
    panels: &[(String, Vec<MassSeries>)],
) -> Result<(), FigureError> {
    register_font()?;
    let fail = |e: &dyn std::fmt::Display| FigureError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let rows = panels.len().div_ceil(2).max(1);
    let root = BitMapBackend::new(path, (1200, 330 * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    for (area, (title, series)) in root.split_evenly((rows, 2)).iter().zip(panels) {
        draw_mass_chart(area, title, 18, series).map_err(|e| fail(&e))?;
    }
    root.present().map_err(|e| fail(&e))
}

/// One mass-in-model chart (ug against s) with its legend, on `area`.
fn draw_mass_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    title_size: u32,
    series: &[MassSeries],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let t_end = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0))
        .fold(0.0f64, f64::max);
    let top_ug = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1 * 1e9))
        .fold(0.0f64, f64::max)
        * 1.1;
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", title_size))
        .margin(14)
        .x_label_area_size(45)
        .y_label_area_size(75)
        .build_cartesian_2d(0.0..t_end.max(1e-12), 0.0..top_ug.max(1e-6))?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("mass in model (ug)")
        .draw()?;
    for (k, s) in series.iter().enumerate() {
        let colour = PALETTE[k % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(
                s.points.iter().map(|&(t, m)| (t, m * 1e9)),
                colour.stroke_width(2),
            ))?
            .label(&s.label)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
}

/// The breakthrough curve of a run: outlet C/C0 against time, one point per output row
/// (`run_summary::breakthrough` defines it), with the level C/C0 = 1 (as many particles
/// leave through the outlet as are injected) dashed.
pub fn write_breakthrough_figure(
    path: &Path,
    title: &str,
    points: &[(f64, f64)],
) -> Result<(), FigureError> {
    register_font()?;
    let fail = |e: &dyn std::fmt::Display| FigureError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let t_end = points.iter().map(|p| p.0).fold(0.0f64, f64::max);
    let top = points.iter().map(|p| p.1).fold(1.0f64, f64::max) * 1.1;
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(14)
        .x_label_area_size(45)
        .y_label_area_size(75)
        .build_cartesian_2d(0.0..t_end.max(1e-12), 0.0..top)
        .map_err(|e| fail(&e))?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("outlet C/C0")
        .draw()
        .map_err(|e| fail(&e))?;
    let dashes = (0..40).map(|k| {
        let (a, b) = (t_end * k as f64 / 40.0, t_end * (k as f64 + 0.5) / 40.0);
        PathElement::new([(a, 1.0), (b, 1.0)], BLACK.mix(0.5))
    });
    chart.draw_series(dashes).map_err(|e| fail(&e))?;
    chart
        .draw_series(LineSeries::new(
            points.iter().copied(),
            PALETTE[0].stroke_width(2),
        ))
        .map_err(|e| fail(&e))?;
    root.present().map_err(|e| fail(&e))
}

/// The size distribution of a run (`run_summary::size_bins`): the particles counted in each
/// diameter bin as bars, the count the scene's distribution expects as a line through the bin
/// centres, diameters in um on the x axis.
pub fn write_size_figure(
    path: &Path,
    title: &str,
    bins: &[crate::run_summary::SizeBin],
) -> Result<(), FigureError> {
    register_font()?;
    let fail = |e: &dyn std::fmt::Display| FigureError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let um = |m: f64| m * 1e6;
    let x0 = bins.first().map_or(0.0, |b| um(b.low_m));
    let x1 = bins.last().map_or(1.0, |b| um(b.high_m));
    // Discrete sizes: each bin drawn at least 2 % of the axis wide around its size.
    let pad = 0.05 * (x1 - x0).max(1e-3);
    let top = bins
        .iter()
        .map(|b| (b.count as f64).max(b.expected))
        .fold(1.0f64, f64::max)
        * 1.15;
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(14)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d((x0 - pad)..(x1 + pad), 0.0..top)
        .map_err(|e| fail(&e))?;
    chart
        .configure_mesh()
        .x_desc("diameter (um)")
        .y_desc("particles per bin")
        .draw()
        .map_err(|e| fail(&e))?;
    let half = 0.01 * (x1 - x0 + 2.0 * pad);
    let bar = |b: &crate::run_summary::SizeBin| {
        let (a, c) = (um(b.low_m), um(b.high_m));
        let (a, c) = if c - a < 2.0 * half {
            let mid = 0.5 * (a + c);
            (mid - half, mid + half)
        } else {
            (a, c)
        };
        Rectangle::new(
            [(a, 0.0), (c, b.count as f64)],
            PALETTE[0].mix(0.6).filled(),
        )
    };
    chart
        .draw_series(bins.iter().map(bar))
        .map_err(|e| fail(&e))?
        .label("particles in the model")
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], PALETTE[0].filled()));
    let expected: Vec<(f64, f64)> = bins
        .iter()
        .map(|b| (0.5 * (um(b.low_m) + um(b.high_m)), b.expected))
        .collect();
    let red = PALETTE[1];
    chart
        .draw_series(LineSeries::new(
            expected.iter().copied(),
            red.stroke_width(2),
        ))
        .map_err(|e| fail(&e))?
        .label("expected by the scene's distribution")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], red.stroke_width(2)));
    chart
        .draw_series(expected.iter().map(|&p| Circle::new(p, 4, red.filled())))
        .map_err(|e| fail(&e))?;
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| fail(&e))?;
    root.present().map_err(|e| fail(&e))
}

/// What a particle-distribution picture shows besides the particles.
pub struct DistributionView {
    /// The domain in x and y, m.
    pub x_range_m: (f64, f64),
    pub y_range_m: (f64, f64),
    /// The grains, periodic images included: each is clipped to the domain.
    pub grains: Vec<Circle2>,
    /// The insertion plane, drawn as a dashed line.
    pub insertion_x_m: Option<f64>,
}

/// The paper's Figures 3b-d, 4b-d, 5b-c: the particles in the pores seen from above (x-y),
/// the grains in tan, singletons grey, each agglomerate in one colour.
pub fn write_distribution_figure(
    path: &Path,
    title: &str,
    view: &DistributionView,
    particles: &[crate::paper::FinalParticle],
) -> Result<(), FigureError> {
    register_font()?;
    let fail = |e: &dyn std::fmt::Display| FigureError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let mm = |m: f64| m * 1e3;
    let (x0, x1) = (mm(view.x_range_m.0), mm(view.x_range_m.1));
    let (y0, y1) = (mm(view.y_range_m.0), mm(view.y_range_m.1));
    // 400 px per mm keeps a 20 um particle 8 px across on the paper's 3.74 mm domain.
    let px_per_mm = (1500.0 / (x1 - x0).max(1e-9)).min(400.0);
    let (plot_w, plot_h) = (
        ((x1 - x0) * px_per_mm).round() as u32,
        ((y1 - y0) * px_per_mm).round().max(1.0) as u32,
    );
    let (left, bottom, margin, caption) = (60, 45, 12, 34);
    let size = (
        plot_w + left + 2 * margin,
        plot_h + bottom + 2 * margin + caption,
    );
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(margin)
        .x_label_area_size(bottom)
        .y_label_area_size(left)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| fail(&e))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (mm), flow direction")
        .y_desc("y (mm)")
        .draw()
        .map_err(|e| fail(&e))?;
    let tan = RGBColor(222, 196, 150);
    for g in &view.grains {
        // A polygon of the circle with y clamped to the domain is exactly the part of the
        // grain inside it (the clamped points trace the cut chord).
        let outline: Vec<(f64, f64)> = (0..=180)
            .map(|k| {
                let a = k as f64 / 180.0 * std::f64::consts::TAU;
                (
                    mm(g.center_m[0] + g.radius_m * a.cos()).clamp(x0, x1),
                    mm(g.center_m[1] + g.radius_m * a.sin()).clamp(y0, y1),
                )
            })
            .collect();
        if outline.iter().all(|p| p.1 == y0) || outline.iter().all(|p| p.1 == y1) {
            continue;
        }
        chart
            .draw_series(std::iter::once(Polygon::new(outline.clone(), tan.filled())))
            .map_err(|e| fail(&e))?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                outline,
                RGBColor(150, 120, 80),
            )))
            .map_err(|e| fail(&e))?;
    }
    if let Some(x) = view.insertion_x_m {
        let dashes = (0..40).map(|k| {
            let (a, b) = (
                y0 + (y1 - y0) * k as f64 / 40.0,
                y0 + (y1 - y0) * (k as f64 + 0.5) / 40.0,
            );
            PathElement::new([(mm(x), a), (mm(x), b)], BLACK.mix(0.5))
        });
        chart.draw_series(dashes).map_err(|e| fail(&e))?;
    }
    let grey = RGBColor(150, 150, 150);
    // Singletons first, so agglomerates are drawn on top.
    let mut order: Vec<&crate::paper::FinalParticle> = particles.iter().collect();
    order.sort_by_key(|p| p.agglomerate_size >= 2);
    let dots = order.into_iter().map(|p| {
        let colour = if p.agglomerate_size >= 2 {
            PALETTE[p.agglomerate as usize % PALETTE.len()]
        } else {
            grey
        };
        let r_px = (p.radius_m * 1e3 * px_per_mm).max(1.5).round() as i32;
        Circle::new(
            (mm(p.position_m[0]), mm(p.position_m[1])),
            r_px,
            colour.filled(),
        )
    });
    chart.draw_series(dots).map_err(|e| fail(&e))?;
    root.present().map_err(|e| fail(&e))
}

/// One knob of a trade study: (cost s, error, label) per setting.
pub struct TradeSeries {
    pub label: String,
    pub points: Vec<(f64, f64, String)>,
}

/// A trade study's figure (`tools/src/trade.rs`): error against cost (`x_desc`: CPU or wall
/// time), log-log, one colour and marker per knob, each point labelled with its setting, and
/// the Pareto front (`front`, by cost) drawn as a dashed staircase.
pub fn write_trade_figure(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[TradeSeries],
    front: &[(f64, f64)],
) -> Result<(), FigureError> {
    register_font()?;
    let fail = |e: &dyn std::fmt::Display| FigureError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let all = || series.iter().flat_map(|s| s.points.iter());
    let span = |f: fn(&(f64, f64, String)) -> f64| {
        let (lo, hi) = all().map(f).fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
        if lo.is_finite() && hi > 0.0 {
            (lo / 2.0, hi * 2.0)
        } else {
            (1e-3, 1.0)
        }
    };
    let (x, y) = (span(|p| p.0), span(|p| p.1));
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(14)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d((x.0..x.1).log_scale(), (y.0..y.1).log_scale())
        .map_err(|e| fail(&e))?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()
        .map_err(|e| fail(&e))?;
    if front.len() > 1 {
        let mut stairs = Vec::new();
        for w in front.windows(2) {
            stairs.push(w[0]);
            stairs.push((w[1].0, w[0].1));
        }
        stairs.push(front[front.len() - 1]);
        chart
            .draw_series(DashedLineSeries::new(stairs, 6, 4, BLACK.stroke_width(1)))
            .map_err(|e| fail(&e))?
            .label("Pareto front")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK));
    }
    for (k, s) in series.iter().enumerate() {
        let colour = PALETTE[k % PALETTE.len()];
        // One marker shape per knob as well as one colour: the shapes stay apart in print.
        macro_rules! markers {
            ($shape:ident, $size:expr, $style:expr) => {
                chart
                    .draw_series(
                        s.points
                            .iter()
                            .map(|p| $shape::new((p.0, p.1), $size, $style)),
                    )
                    .map_err(|e| fail(&e))?
                    .label(&s.label)
                    .legend(move |(x, y)| $shape::new((x + 10, y), $size, $style))
            };
        }
        match k % 3 {
            0 => markers!(Circle, 5, colour.filled()),
            1 => markers!(TriangleMarker, 6, colour.filled()),
            _ => markers!(Cross, 5, colour.stroke_width(2)),
        };
        chart
            .draw_series(
                s.points
                    .iter()
                    .map(|p| Text::new(p.2.clone(), (p.0, p.1), ("sans-serif", 13).into_font())),
            )
            .map_err(|e| fail(&e))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerLeft)
        .draw()
        .map_err(|e| fail(&e))?;
    root.present().map_err(|e| fail(&e))
}
