//! Bad finite-volume input is refused with a message that names the key (or warned about,
//! for an unresolved throat), and scenes without the new keys still run the prescribed flow.

mod common;

use cfddem_scene::{FluidSolverKind, Scene};
use common::*;
use fluid_solver::fv::FiniteVolumeFlow;
use nalgebra::Point3;
use std::path::Path;

fn pack_text() -> String {
    std::fs::read_to_string(root().join("cases/paper/fluid-pack.toml")).unwrap()
}

fn refused(text: &str) -> String {
    Scene::parse(text, Path::new("case.toml"))
        .expect_err("the scene must be refused")
        .to_string()
}

#[test]
fn unpaired_periodic_sides_are_refused() {
    let msg = refused(&pack_text().replace(
        r#"y_max = { kind = "periodic" }"#,
        r#"y_max = { kind = "wall" }"#,
    ));
    assert!(
        msg.contains("fluid.finite_volume.boundaries.y_max")
            && msg.contains("periodic sides come in pairs"),
        "{msg}"
    );
}

#[test]
fn periodic_pairs_that_disagree_with_the_domain_are_refused() {
    let msg = refused(&pack_text().replace(
        "periodic = [false, true, true]",
        "periodic = [false, true, false]",
    ));
    assert!(
        msg.contains("domain.periodic[2]")
            && msg.contains("the fluid and the DEM must see the same periodic pairs"),
        "{msg}"
    );
}

#[test]
fn obstacles_outside_the_domain_are_refused() {
    let extra =
        "obstacles = [{ kind = \"cylinder\", center_m = [5e-3, 0.3e-3], radius_m = 1e-4 }]\n";
    let msg = refused(&pack_text().replace(
        "vtk_every_steps = 0\n",
        &format!("vtk_every_steps = 0\n{extra}"),
    ));
    assert!(
        msg.contains("fluid.finite_volume.obstacles[0].center_m")
            && msg.contains("lies outside the domain"),
        "{msg}"
    );
    let extra =
        "obstacles = [{ kind = \"box\", min_m = [4e-3, 0.0, 0.0], max_m = [5e-3, 1e-3, 1e-3] }]\n";
    let msg = refused(&pack_text().replace(
        "vtk_every_steps = 0\n",
        &format!("vtk_every_steps = 0\n{extra}"),
    ));
    assert!(
        msg.contains("obstacles[0].min_m") && msg.contains("the box lies outside the domain"),
        "{msg}"
    );
}

#[test]
fn finite_volume_without_its_section_or_domain_is_refused() {
    let text = pack_text();
    let cut = text.find("[fluid.finite_volume]").unwrap();
    let end = text.find("[domain]").unwrap();
    let msg = refused(&format!("{}{}", &text[..cut], &text[end..]));
    assert!(
        msg.contains("fluid.solver") && msg.contains("needs a [fluid.finite_volume] section"),
        "{msg}"
    );
    let cut = text.find("[domain]").unwrap();
    let end = text.find("[dem]").unwrap();
    let no_domain =
        format!("{}{}", &text[..cut], &text[end..]).replace("outlet_x_m = 3.74e-3\n", "");
    let msg = refused(&no_domain);
    assert!(msg.contains("needs a [domain]"), "{msg}");
    let msg = refused(&text.replace("cell_size_m = 20e-6 ", "cell_size_m = -1.0 "));
    assert!(
        msg.contains("fluid.finite_volume.cell_size_m` = -1"),
        "{msg}"
    );
}

#[test]
fn a_throat_resolved_by_fewer_than_two_cells_is_warned_about() {
    let warnings = |scene: Scene| {
        fluid_solver::grid::FluidGrid::build(&fluid_solver::fv::grid_spec(&scene).unwrap())
            .unwrap()
            .warnings
    };
    let cut = cfddem_scene::WallTreatment::CutCell;
    // The hexagonal pack's throats are 0.1 mm wide: 1.7 cells of 60 um, 2.5 of 40 um.
    let coarse = warnings(hexagonal_scene(60e-6, 0.002, cut));
    assert!(!coarse.is_empty());
    assert!(
        coarse[0].contains("fewer than 2 cells cannot resolve the flow"),
        "{}",
        coarse[0]
    );
    let fine = warnings(hexagonal_scene(40e-6, 0.002, cut));
    assert!(fine.is_empty(), "{fine:?}");
    // The staggered pack's (cases/paper) are 61 um wide: 1.5 cells of 40 um, 3.0 of 20 um.
    let coarse = warnings(paper_scene(40e-6, 0.002, cut));
    assert!(
        coarse.iter().any(|w| w.contains("fewer than 2 cells")),
        "{coarse:?}"
    );
    let fine = warnings(paper_scene(20e-6, 0.002, cut));
    assert!(fine.is_empty(), "{fine:?}");
}

#[test]
fn an_inlet_without_an_outlet_is_refused() {
    let text = pack_text().replace(
        r#"x_max = { kind = "pressure-outlet", pressure_pa = 0.0 }"#,
        r#"x_max = { kind = "wall" }"#,
    );
    let scene = Scene::parse(&text, Path::new("case.toml")).unwrap();
    let err = FiniteVolumeFlow::from_scene(&scene)
        .err()
        .expect("refused")
        .to_string();
    assert!(
        err.contains("a velocity inlet needs a pressure outlet"),
        "{err}"
    );
}

#[test]
fn scenes_without_the_new_keys_keep_the_prescribed_flow() {
    let scene = Scene::load(&root().join("cases/validation/settling-particles.toml")).unwrap();
    let fluid = scene.fluid.as_ref().unwrap();
    assert_eq!(fluid.solver, FluidSolverKind::PrescribedFlow);
    assert!(fluid.finite_volume.is_none());
}

/// The validation scenes load and their fluid matches the analytic profile they state.
#[test]
fn validation_scenes_reproduce_their_analytic_profiles() {
    for (file, centre, quarter) in [
        // u_max = -G H^2 / (8 mu); at y = H/4: 3/4 of it.
        (
            "cases/validation/fluid-poiseuille.toml",
            1.25e-3,
            0.75 * 1.25e-3,
        ),
        // 1.5 U on the centre line, 1.5 U * 3/4 at y = H/4.
        ("cases/validation/fluid-channel.toml", 0.015, 0.75 * 0.015),
    ] {
        let scene = Scene::load(&root().join(file)).unwrap();
        let flow = FiniteVolumeFlow::from_scene(&scene).unwrap();
        let p = &scene.particles.positions_m;
        let (u0, u1) = (
            flow.sample_at(&Point3::from(p[0])).velocity.x,
            flow.sample_at(&Point3::from(p[1])).velocity.x,
        );
        assert!(
            (u0 - centre).abs() < 0.01 * centre,
            "{file}: centre {u0} vs {centre}"
        );
        assert!(
            (u1 - quarter).abs() < 0.01 * quarter,
            "{file}: quarter {u1} vs {quarter}"
        );
    }
}
