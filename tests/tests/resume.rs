//! Checkpoints and `--resume`: a run killed mid-way and resumed ends with the same bits as an
//! uninterrupted one, and so does a finished run extended to a later end time.

use cfddem_tests::*;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const DURATION: &str = "5e-3";
/// Files a resumed run must reproduce byte for byte.
const OUTPUTS: [&str; 7] = [
    "dem_timeseries.csv",
    "particles.csv",
    "particles_final.csv",
    "particles.pvd",
    "fluid_timeseries.csv",
    "fluid_flux.csv",
    "fluid/fluid.pvd",
];

fn runner(scene: &Path, args: &[&str]) -> Command {
    runner_for(scene, DURATION, args)
}

/// The runner on `scene` for `duration` seconds.
fn runner_for(scene: &Path, duration: &str, args: &[&str]) -> Command {
    let mut c = Command::new(bin("cfddem-run"));
    c.arg(scene).args(["--duration", duration]).args(args);
    c
}

/// Every file of [`OUTPUTS`] is the same, byte for byte, in both run folders.
fn assert_same_outputs(whole: &Path, resumed: &Path) {
    for name in OUTPUTS {
        let (a, b) = (whole.join(name), resumed.join(name));
        let (a, b) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        assert!(a == b, "{name} differs after the resume");
    }
}

/// Pids of the processes whose parent is `parent` (from /proc).
fn children(parent: u32) -> Vec<i32> {
    let mut pids = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else {
            continue;
        };
        // pid (comm) state ppid ...: comm may hold spaces, so split after the last ')'.
        let after = &stat[stat.rfind(')').unwrap() + 2..];
        if after.split(' ').nth(1).and_then(|p| p.parse::<u32>().ok()) == Some(parent) {
            pids.push(pid);
        }
    }
    pids
}

/// Runs `scene` uninterrupted into `out`; it must finish.
fn run_to_end(scene: &Path, out: &Path) {
    let o = runner(scene, &["--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_run_killed_after_its_second_checkpoint_resumes_to_the_uninterrupted_bits() {
    let dir = tempfile::tempdir().unwrap();
    let scene = two_way_long_scene(dir.path());
    let whole = dir.path().join("whole");
    run_to_end(&scene, &whole);

    // The same run, both engines killed with SIGKILL once the pair of step 200 is complete.
    let cut = dir.path().join("cut");
    let mut run = runner(&scene, &["--out", cut.to_str().unwrap()])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let ckpt = cut.join("checkpoint");
    let start = Instant::now();
    while !(ckpt.join("fluid.0000000200.ckpt").exists()
        && ckpt.join("dem.0000000200.ckpt").exists())
    {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no second checkpoint"
        );
        assert!(run.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(1));
    }
    let engines = children(run.id());
    assert_eq!(engines.len(), 2, "{engines:?}");
    for pid in engines {
        // SAFETY: SIGKILL to the runner's own children.
        unsafe { libc::kill(pid, libc::SIGKILL) };
    }
    assert!(!run.wait().unwrap().success());
    let killed: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cut.join("run.json")).unwrap()).unwrap();
    assert_eq!(killed["exit_status"], "failed", "{killed}");
    let first_wall = killed["wall_time_s"].as_f64().unwrap();
    let partial = std::fs::read_to_string(cut.join("dem_timeseries.csv")).unwrap();
    let whole_rows = std::fs::read_to_string(whole.join("dem_timeseries.csv")).unwrap();
    assert!(partial.lines().count() < whole_rows.lines().count());

    let o = runner(&scene, &["--resume", cut.to_str().unwrap()])
        .output()
        .unwrap();
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("resumed from coupling step"), "{err}");
    assert_same_outputs(&whole, &cut);
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cut.join("run.json")).unwrap()).unwrap();
    assert!(run["resumed_from_step"].as_u64().unwrap() >= 200, "{run}");
    // The case's wall time is both segments', the killed one included.
    let segment = run["segment_wall_time_s"].as_f64().unwrap();
    assert!(first_wall > 0.0 && segment > 0.0, "{run}");
    // serde_json parses floats to within an ulp or so (without its float_roundtrip feature),
    // so the sum is compared to 1e-12 relative, not bit for bit.
    let wall = run["wall_time_s"].as_f64().unwrap();
    assert!(
        (wall - (first_wall + segment)).abs() <= 1e-12 * wall,
        "{run}: {wall} vs {first_wall} + {segment}"
    );
}

/// Issue "a newcomer's first hour" item 11: a finished run of 3 ms (its last checkpoint pair at
/// 2 ms) resumed with --duration 5 ms continues from that pair and ends with the bits of one
/// 5 ms run from the start: the checkpoint's scene hash leaves the end time out.
#[test]
fn a_finished_run_resumed_with_a_longer_duration_ends_as_one_long_run() {
    let dir = tempfile::tempdir().unwrap();
    let scene = two_way_long_scene(dir.path());
    let whole = dir.path().join("whole");
    run_to_end(&scene, &whole);
    let extended = dir.path().join("extended");
    let o = runner_for(&scene, "3e-3", &["--out", extended.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let short_rows = std::fs::read_to_string(extended.join("dem_timeseries.csv"))
        .unwrap()
        .lines()
        .count();

    let o = runner(&scene, &["--resume", extended.to_str().unwrap()])
        .output()
        .unwrap();
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("resumed from coupling step 200"), "{err}");
    let rows = std::fs::read_to_string(extended.join("dem_timeseries.csv"))
        .unwrap()
        .lines()
        .count();
    assert!(rows > short_rows, "{rows} rows after, {short_rows} before");
    assert_same_outputs(&whole, &extended);
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(extended.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["duration_s"].as_f64(), Some(5e-3), "{run}");
    assert_eq!(run["resumed_from_step"], 200, "{run}");
}

#[test]
fn resume_refuses_a_folder_without_checkpoints_another_scene_and_an_end_before_the_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let scene = two_way_long_scene(dir.path());
    let o = runner(&scene, &["--resume", dir.path().to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("no checkpoint to resume from"),
        "{}",
        stderr(&o)
    );
    // A finished run keeps its last pair (step 400, 4 ms); resuming it to an end at or before
    // that is refused before any engine starts, naming the file and what to give.
    let out = dir.path().join("run");
    run_to_end(&scene, &out);
    for end in ["4e-3", "3e-3"] {
        let o = runner_for(&scene, end, &["--resume", out.to_str().unwrap()])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{end}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(
            err.contains(".ckpt: the checkpoint is at t = ")
                && err.contains("later than the checkpoint"),
            "{end}: {err}"
        );
        assert!(!err.contains("[dem]") && !err.contains("[fluid]"), "{err}");
    }
    // Another scene (here another insertion seed) is refused by the scene hash.
    let other = dir.path().join("other.toml");
    std::fs::write(
        &other,
        std::fs::read_to_string(&scene).unwrap() + "[dem.insertion]\nplane_x_m = 0.02e-3\nrate_per_s = 2e4\nvelocity_m_s = [0.01, 0.0, 0.0]\nseed = 8\n",
    )
    .unwrap();
    let o = runner(&other, &["--resume", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains(".ckpt: written for scene hash")
            && err.contains("only its end time may change"),
        "{err}"
    );
}

/// Issue 19 item 9: the runner says why a pair cannot be resumed from (here a checksum), and
/// warns when it falls back from a damaged newest pair to an older one.
#[test]
fn resume_names_a_damaged_pair_and_warns_when_it_falls_back() {
    let dir = tempfile::tempdir().unwrap();
    let scene = two_way_long_scene(dir.path());
    let out = dir.path().join("run");
    run_to_end(&scene, &out);
    let ckpt = out.join("checkpoint");
    let names: Vec<String> = std::fs::read_dir(&ckpt)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let kept = |role: &str| {
        names
            .iter()
            .find(|n| n.starts_with(role) && n.ends_with(".ckpt"))
            .unwrap_or_else(|| panic!("no {role} checkpoint among {names:?}"))
            .clone()
    };
    let (fluid, dem) = (kept("fluid."), kept("dem."));
    // A newer pair whose fluid file is damaged: one payload byte flipped.
    let newer = |name: &str| name.replace(".00", ".99");
    std::fs::copy(ckpt.join(&dem), ckpt.join(newer(&dem))).unwrap();
    let mut bytes = std::fs::read(ckpt.join(&fluid)).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0x40;
    std::fs::write(ckpt.join(newer(&fluid)), &bytes).unwrap();
    let o = runner(&scene, &["--resume", out.to_str().unwrap()])
        .output()
        .unwrap();
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("warning:") && err.contains("checksum mismatch") && err.contains("older step"),
        "{err}"
    );
    // With the only good pair damaged too, the resume is refused with the reason.
    std::fs::write(ckpt.join(&fluid), &bytes).unwrap();
    let o = runner(&scene, &["--resume", out.to_str().unwrap()])
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("no step with a valid checkpoint") && err.contains("checksum mismatch"),
        "{err}"
    );
}
