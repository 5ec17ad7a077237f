//! The snapshots open as ParaView opens them: paper case 1 for 2 ms with a snapshot every
//! millisecond, both `.pvd` series read by VTK's own XML readers (tests/scripts/vtk-summary),
//! and what they read compared with the engines' CSVs and the scene's geometry.

use cfddem_tests::*;
use serde_json::Value;
use std::path::Path;
use std::process::Command;

/// Why VTK's Python readers cannot run here, or `None`.
fn vtk_unavailable() -> Option<String> {
    let probe = Command::new("python3")
        .args(["-c", "import numpy, vtkmodules.vtkIOXML"])
        .output();
    match probe {
        Ok(o) if o.status.success() => None,
        Ok(_) => Some("python3 has no vtk package: scripts/install-vtk installs it".into()),
        Err(e) => Some(format!("python3 cannot be started: {e}")),
    }
}

fn vtk_summary(pvd: &Path) -> Vec<Value> {
    let o = Command::new(root().join("tests/scripts/vtk-summary"))
        .arg(pvd)
        .arg("--values")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}: {}", pvd.display(), stderr(&o));
    serde_json::from_slice::<Value>(&o.stdout)
        .unwrap()
        .as_array()
        .unwrap()
        .clone()
}

fn values(snapshot: &Value, array: &str) -> Vec<f64> {
    let a = &snapshot["arrays"][array];
    assert_eq!(a["finite"], true, "{array} has a NaN or an infinity");
    let flat = |v: &Value| -> Vec<f64> {
        match v {
            Value::Array(items) => items
                .iter()
                .flat_map(|i| match i {
                    Value::Array(c) => c.iter().map(|x| x.as_f64().unwrap()).collect(),
                    x => vec![x.as_f64().unwrap()],
                })
                .collect(),
            _ => panic!("{array}: no values"),
        }
    };
    flat(&a["values"])
}

#[test]
fn paper_snapshots_open_in_vtk_and_agree_with_the_csvs() {
    if let Some(reason) = vtk_unavailable() {
        print_skip(
            "paper_snapshots_open_in_vtk_and_agree_with_the_csvs",
            &reason,
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(case("paper/nzvi-base.toml"))
        .unwrap()
        .replace("snapshot_interval_s = 0.05", "snapshot_interval_s = 1e-3");
    std::fs::write(dir.path().join("nzvi-base.toml"), base).unwrap();
    let scene = dir.path().join("case1.toml");
    std::fs::copy(case("paper/case1.toml"), &scene).unwrap();
    let out = dir.path().join("out");
    let o = run_case(&[
        scene.to_str().unwrap(),
        "--duration",
        "0.002",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));

    // Particles: one snapshot per millisecond; the last holds, bit for bit, the particles of
    // particles.csv's last rows (written by a separate CSV writer).
    let particles = vtk_summary(&out.join("particles.pvd"));
    let times: Vec<f64> = particles
        .iter()
        .map(|s| s["time_s"].as_f64().unwrap())
        .collect();
    assert_eq!(times, [0.0, 1e-3, 2e-3]);
    let last = particles.last().unwrap();
    let rows = last_rows(&read_particles(&out.join("particles.csv")));
    assert!(!rows.is_empty(), "particles were inserted in 2 ms");
    assert_eq!(last["points"].as_u64(), Some(rows.len() as u64));
    assert_eq!(last["verts"].as_u64(), Some(rows.len() as u64));
    let ids = values(last, "id");
    let positions: Vec<f64> = last["positions"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|p| p.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
        .collect();
    let velocity = values(last, "velocity");
    for r in &rows {
        let k = ids
            .iter()
            .position(|&id| id == r.id as f64)
            .unwrap_or_else(|| panic!("particle {} not in the snapshot", r.id));
        assert_eq!(positions[3 * k..3 * k + 3], r.position, "particle {}", r.id);
        assert_eq!(velocity[3 * k..3 * k + 3], r.velocity, "particle {}", r.id);
    }
    for radius in values(last, "radius") {
        assert_eq!(radius, 10e-6);
    }
    for name in ["agglomerate", "force_magnitude"] {
        assert_eq!(
            last["arrays"][name]["tuples"].as_u64(),
            Some(rows.len() as u64),
            "{name}"
        );
    }

    // Fluid: snapshots with the particle snapshots (the default), on the scene's grid of
    // 3.74 x 1.2 x 0.05 mm in 20 um cells.
    let fluid = vtk_summary(&out.join("fluid/fluid.pvd"));
    let fluid_times: Vec<f64> = fluid
        .iter()
        .map(|s| s["time_s"].as_f64().unwrap())
        .collect();
    assert_eq!(
        fluid_times, times,
        "fluid snapshots go with the particle snapshots"
    );
    let cells: [u64; 3] = [187, 60, 3];
    let grains = cfddem_scene::Scene::load(&scene)
        .unwrap()
        .dem
        .cylinders
        .iter()
        .map(|c| std::f64::consts::PI * c.radius_m * c.radius_m)
        .sum::<f64>()
        / (3.74e-3 * 1.2e-3);
    for s in &fluid {
        let dims: Vec<u64> = s["dimensions"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| d.as_u64().unwrap())
            .collect();
        assert_eq!(dims, cells.map(|n| n + 1), "points of the image");
        let n = cells.iter().product::<u64>();
        assert_eq!(s["cells"].as_u64(), Some(n));
        for name in ["velocity", "pressure", "fluid_fraction", "solid_mask"] {
            assert_eq!(
                s["arrays"][name]["tuples"].as_u64(),
                Some(n),
                "{}: {name}",
                s["file"]
            );
        }
        let eps = values(s, "fluid_fraction");
        assert!(
            eps.iter().all(|&e| e > 0.5 && e <= 1.0),
            "fluid fraction out of (0.5, 1]"
        );
        // The ten grains (periodic in y, so the four on y = 0 count whole) cover
        // 10 pi r^2 / (3.74 x 1.2 mm^2) of the slab: 50.84 % at the staggered lattice's
        // r = 0.2695 mm; the cut cells' open volume resolves a circle's area to well under 1 %.
        let open = values(s, "open_volume_fraction");
        let solid = 1.0 - open.iter().sum::<f64>() / open.len() as f64;
        assert!(
            (solid - grains).abs() < 0.01 * grains,
            "solid fraction {solid} vs grains {grains}"
        );
    }
    // Continuity: every cross-section carries the inlet's 2 mm/s times the slab's section, so
    // the mean x velocity over the open cells is 2 mm/s over the open fraction (4.07 mm/s in
    // the staggered pack, 3.56 mm/s in the hexagonal one, where 3.54 mm/s was measured: the
    // cell-centred mask and velocities cost the rest).
    let s = fluid.last().unwrap();
    let velocity = values(s, "velocity");
    let mask = values(s, "solid_mask");
    let open: Vec<f64> = (0..mask.len())
        .filter(|&i| mask[i] == 0.0)
        .map(|i| velocity[3 * i])
        .collect();
    let mean = open.iter().sum::<f64>() / open.len() as f64;
    let expected = 2e-3 / (1.0 - grains);
    assert!(
        (mean - expected).abs() < 0.02 * expected,
        "mean u_x {mean} vs {expected}"
    );
}
