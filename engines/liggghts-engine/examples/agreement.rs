//! How far two runs of one scene are apart, output by output (`liggghts_engine::compare`): the
//! agreement table of docs/SCALING.md ("Results across rank counts"), for two rank counts of
//! the LIGGGHTS engine or for the two DEM engines.
//!
//!   cargo run --release --example agreement -- CASE.toml DIR_A DIR_B
//!
//! Prints one Markdown row per output time: the largest position difference of a particle
//! (nearest periodic image) in m and in diameters, the largest velocity difference and the
//! fastest particle's speed, the kinetic energy of both and the contact counts of both.

use liggghts_engine::compare::compare;
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [case, a, b] = args.as_slice() else {
        return Err("usage: agreement CASE.toml DIR_A DIR_B".into());
    };
    let scene = cfddem_scene::Scene::load(Path::new(case))?;
    let periods = scene.domain.as_ref().map_or([None; 3], |d| d.periods());
    let d = scene.particles.diameter_m;
    let rows = compare(Path::new(a), Path::new(b), periods)?;
    println!("| t (s) | max \\|Δx\\| (m) | max \\|Δx\\| / d | max \\|Δv\\| (m/s) | fastest (m/s) | KE A (J) | KE B (J) | contacts A / B |");
    println!("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |");
    for r in &rows {
        println!(
            "| {:e} | {:.2e} | {:.2e} | {:.2e} | {:.4e} | {:.16e} | {:.16e} | {} / {} |",
            r.time_s,
            r.max_position_diff_m,
            r.max_position_diff_m / d,
            r.max_velocity_diff_m_s,
            r.max_speed_m_s,
            r.kinetic_energy_j[0],
            r.kinetic_energy_j[1],
            r.contacts[0],
            r.contacts[1]
        );
    }
    Ok(())
}
