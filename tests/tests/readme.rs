//! The README's first-hour walk, run from the README itself: the commands of its section "Your
//! first hour" in the order written, from the repository root, with the output folder moved to
//! a temporary one; then what each numbered step of that section names is checked to be there.

use cfddem_tests::*;
use serde_json::Value;
use std::process::Command;

const SECTION: &str = "## Your first hour";
const FOLDER: &str = "results/first-look";

/// The commands of the section's first `sh` block.
fn first_hour_commands() -> Vec<String> {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let section = readme
        .split_once(SECTION)
        .unwrap_or_else(|| panic!("README.md has no section '{SECTION}'"))
        .1;
    let block = section
        .split_once("```sh\n")
        .and_then(|(_, rest)| rest.split_once("```"))
        .expect("an sh block in the section")
        .0;
    block
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(str::to_owned)
        .collect()
}

#[test]
fn the_readme_first_hour_runs_as_written() {
    let commands = first_hour_commands();
    assert_eq!(commands.len(), 2, "{commands:?}");
    assert!(commands.iter().all(|c| c.contains(FOLDER)), "{commands:?}");
    if commands[1].contains("vtk-summary") {
        let probe = Command::new("python3")
            .args(["-c", "import numpy, vtkmodules.vtkIOXML"])
            .output();
        if !probe.is_ok_and(|o| o.status.success()) {
            print_skip(
                "the_readme_first_hour_runs_as_written",
                "python3 has no vtk package: scripts/install-vtk installs it",
            );
            return;
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("first-look");
    bin("cfddem-run");
    let mut outputs = Vec::new();
    for command in &commands {
        let line = command.replace(FOLDER, out.to_str().unwrap());
        let words: Vec<&str> = line.split_whitespace().collect();
        let o = Command::new(root().join(words[0]))
            .args(&words[1..])
            .current_dir(root())
            .output()
            .unwrap();
        assert!(o.status.success(), "{command}: {}", stderr(&o));
        outputs.push(o);
    }

    // 1. Progress, then the key numbers.
    let shown = format!(
        "{}{}",
        String::from_utf8_lossy(&outputs[0].stdout),
        stderr(&outputs[0])
    );
    for line in [
        "summary of case1 at t = 5e-2 s:",
        "mass in model (kg)",
        "inserted",
        "exited through the outlet",
        "agglomerates",
        "worst momentum balance",
        "wall time (s)",
    ] {
        assert!(shown.contains(line), "no '{line}' in:\n{shown}");
    }
    // 2. The two figures, whole PNGs.
    for figure in ["mass_in_model.png", "breakthrough.png"] {
        decoded_png_size(&out.join(figure)).unwrap();
    }
    // 3. Both series, with a snapshot at 0 and 0.05 s each.
    for pvd in ["particles.pvd", "fluid/fluid.pvd"] {
        let text = std::fs::read_to_string(out.join(pvd)).unwrap();
        let times: Vec<&str> = text
            .split("timestep=\"")
            .skip(1)
            .map(|t| t.split('"').next().unwrap())
            .collect();
        assert_eq!(times.len(), 2, "{pvd}: {times:?}");
        assert_eq!(times[0].parse::<f64>().unwrap(), 0.0);
        assert_eq!(times[1].parse::<f64>().unwrap(), 0.05);
    }
    // 4. VTK reads the fluid series: the slab's grid, and the arrays the README names.
    let series: Value = serde_json::from_slice(&outputs[1].stdout).unwrap();
    let series = series.as_array().unwrap();
    assert_eq!(series.len(), 2);
    for s in series {
        assert_eq!(s["cells"].as_u64(), Some(187 * 60 * 3));
        for array in ["velocity", "solid_mask", "fluid_fraction", "pressure"] {
            assert_eq!(s["arrays"][array]["finite"], true, "{array}");
        }
    }
}
