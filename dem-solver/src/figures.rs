//! Figures a person would rather look at than read, drawn as PNG with plotters.

use coupling_protocol::scene::Scene;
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

/// Seed eq. 23 for a single sphere released at rest, integrated with classical RK4 at
/// `dt_s`: returns (t, fall velocity, fall distance) every `every` steps. Positive down.
pub fn settling_theory(scene: &Scene, end_s: f64, dt_s: f64, every: usize) -> Vec<[f64; 3]> {
    let d = scene.particles.diameter_m;
    let (rho_p, rho, mu) = (
        scene.particles.density_kg_m3,
        scene.fluid.density_kg_m3,
        scene.fluid.viscosity_pa_s,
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
            .label("theory (seed eq. 23-24)")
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
