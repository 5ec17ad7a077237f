//! `particles.file`: the initial particles from a CSV file, read into `particles.positions_m`
//! and the per-particle keys before validation, each refusal naming the file and line.

use crate::{Scene, SceneError, DEFAULT_MATERIAL};
use std::path::{Path, PathBuf};

/// The columns a particle file may have, in the order a row fills them.
const COLUMNS: [&str; 11] = [
    "x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz", "diameter", "material",
];

/// Largest particle file read, bytes (about 100 bytes a particle: a million particles).
pub const MAX_PARTICLE_FILE_BYTES: u64 = 128 << 20;

/// What reading the particle file leaves for the rest of loading: its bytes (for the case
/// hash), its path and the line of each particle (for the messages of validation).
pub(crate) struct ParticleFile {
    pub path: PathBuf,
    pub bytes: Vec<u8>,
    pub lines: Vec<usize>,
}

impl ParticleFile {
    /// A validation error about particle `i` of the file (`particles.positions_m[i]`, ...),
    /// placed at its line; any other error as it is.
    pub fn locate(&self, e: SceneError) -> SceneError {
        let SceneError::Invalid {
            key, value, reason, ..
        } = &e
        else {
            return e;
        };
        let index = key
            .strip_prefix("particles.")
            .and_then(|k| k.split_once('['))
            .and_then(|(_, i)| i.split(']').next())
            .and_then(|i| i.parse::<usize>().ok());
        match index.and_then(|i| self.lines.get(i)) {
            Some(&line) => SceneError::ParticleFile {
                path: self.path.clone(),
                line,
                message: format!("`{key}` = {value}: {reason}"),
            },
            None => e,
        }
    }
}

/// Reads `particles.file` (relative to the folder of `scene_path`) into the scene's particles;
/// `None` when the scene names no file.
pub(crate) fn read(
    scene: &mut Scene,
    scene_path: &Path,
) -> Result<Option<ParticleFile>, SceneError> {
    let Some(name) = scene.particles.file.clone() else {
        return Ok(None);
    };
    let path = scene_path.parent().unwrap_or(Path::new(".")).join(&name);
    let at = |line: usize, message: String| SceneError::ParticleFile {
        path: path.clone(),
        line,
        message,
    };
    // About the file as a whole: at the scene's key.
    let whole = |reason: String| SceneError::Invalid {
        at: crate::Location::file(scene_path),
        key: "particles.file".into(),
        value: format!("{name:?}"),
        reason,
    };
    let p = &scene.particles;
    let given = [
        ("positions_m", !p.positions_m.is_empty()),
        ("velocities_m_s", p.velocities_m_s.is_some()),
        (
            "angular_velocities_rad_s",
            p.angular_velocities_rad_s.is_some(),
        ),
        ("diameters_m", p.diameters_m.is_some()),
        ("materials", p.materials.is_some()),
    ];
    if let Some((key, _)) = given.iter().find(|(_, set)| *set) {
        return Err(whole(format!(
            "particles.{key} is given too: the particles come from the file or from the scene, not both"
        )));
    }
    let bytes = {
        use std::io::Read;
        let file = std::fs::File::open(&path)
            .map_err(|e| whole(format!("cannot read {}: {e}", path.display())))?;
        let mut bytes = Vec::new();
        file.take(MAX_PARTICLE_FILE_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| whole(format!("cannot read {}: {e}", path.display())))?;
        if bytes.len() as u64 > MAX_PARTICLE_FILE_BYTES {
            return Err(whole(format!(
                "{} is larger than {} MiB, the most a particle file may hold",
                path.display(),
                MAX_PARTICLE_FILE_BYTES >> 20
            )));
        }
        bytes
    };
    let text = std::str::from_utf8(&bytes)
        .map_err(|e| whole(format!("{} is not UTF-8 text: {e}", path.display())))?;
    let mut rows = text
        .lines()
        .enumerate()
        .map(|(k, l)| (k + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let (header_line, header) = rows.next().ok_or_else(|| {
        at(
            1,
            "has no header line (x,y,z[,vx,vy,vz,wx,wy,wz,diameter,material])".into(),
        )
    })?;
    // column[k]: which of COLUMNS the k-th field is.
    let mut column = Vec::new();
    for name in header.split(',').map(str::trim) {
        let Some(c) = COLUMNS.iter().position(|&n| n == name) else {
            return Err(at(
                header_line,
                format!("unknown column {name:?} (known: {})", COLUMNS.join(", ")),
            ));
        };
        if column.contains(&c) {
            return Err(at(header_line, format!("column {name:?} twice")));
        }
        column.push(c);
    }
    let has = |c: usize| column.contains(&c);
    for (c, name) in COLUMNS.iter().enumerate().take(3) {
        if !has(c) {
            return Err(at(
                header_line,
                format!("has no column {name:?} (x, y and z are required)"),
            ));
        }
    }
    for group in [[3, 4, 5], [6, 7, 8]] {
        let n = group.iter().filter(|&&c| has(c)).count();
        if n != 0 && n != 3 {
            let names: Vec<&str> = group.iter().map(|&c| COLUMNS[c]).collect();
            return Err(at(
                header_line,
                format!(
                    "has some of the columns {} but not all three",
                    names.join(", ")
                ),
            ));
        }
    }
    let known: Vec<&str> = std::iter::once(DEFAULT_MATERIAL)
        .chain(scene.dem.materials.iter().map(|m| m.name.as_str()))
        .collect();
    let (mut x, mut v, mut w, mut d, mut m, mut lines) = (
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
    );
    for (line, row) in rows {
        let fields: Vec<&str> = row.split(',').map(str::trim).collect();
        if fields.len() != column.len() {
            return Err(at(
                line,
                format!("has {} fields, the header {}", fields.len(), column.len()),
            ));
        }
        let mut values = [0.0; 10];
        let mut material = DEFAULT_MATERIAL;
        for (&c, field) in column.iter().zip(&fields) {
            if c == 10 {
                if !known.contains(field) {
                    return Err(at(
                        line,
                        format!(
                            "material {field:?} is no material (known: {}; add it as a [[dem.materials]] entry)",
                            known.join(", ")
                        ),
                    ));
                }
                material = field;
                continue;
            }
            let value: f64 = field
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| {
                    at(
                        line,
                        format!("{} = {field:?} is not a finite number", COLUMNS[c]),
                    )
                })?;
            if c == 9 && !(value > 0.0) {
                return Err(at(line, format!("diameter = {field} must be > 0")));
            }
            values[c] = value;
        }
        x.push([values[0], values[1], values[2]]);
        v.push([values[3], values[4], values[5]]);
        w.push([values[6], values[7], values[8]]);
        d.push(if has(9) {
            values[9]
        } else {
            scene.particles.diameter_m
        });
        m.push(material.to_owned());
        lines.push(line);
    }
    let p = &mut scene.particles;
    p.positions_m = x;
    p.velocities_m_s = has(3).then_some(v);
    p.angular_velocities_rad_s = has(6).then_some(w);
    p.diameters_m = has(9).then_some(d);
    p.materials = has(10).then_some(m);
    Ok(Some(ParticleFile { path, bytes, lines }))
}

#[cfg(test)]
mod tests {
    use crate::testing::{MATERIAL, MINIMAL};
    use crate::Scene;

    const HARD: &str = "\n[[dem.materials]]\nname = \"hard\"\nshear_modulus_pa = 4e7\npoisson_ratio = 0.3\ndensity_kg_m3 = 7800\n";

    /// A scene naming `particles.file` with `csv` in a folder of its own: the scene's path,
    /// and what loading it gives.
    fn load(csv: &str, extra: &str) -> (tempfile::TempDir, Result<Scene, crate::SceneError>) {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("x.csv"), csv).unwrap();
        let text = MINIMAL
            .replace("capacity = 4", "capacity = 10")
            .replace("positions_m = [[0.0, 0.0, 0.0]]", "file = \"x.csv\"")
            + MATERIAL
            + HARD
            + extra;
        let path = dir.path().join("case.toml");
        std::fs::write(&path, text).unwrap();
        let scene = Scene::load(&path);
        (dir, scene)
    }

    /// The file's columns fill the per-particle keys, in any order; comments and blank lines
    /// are skipped; the case hash covers the file.
    #[test]
    fn a_particle_file_fills_the_particles() {
        let csv = "# two particles\nx,y,z,vx,vy,vz,material,diameter\n\n0,0,0, 0.1,0,0, default,20e-6\n30.1e-6,0,0,-0.1,0,0,hard,40e-6\n";
        let (_dir, s) = load(csv, "");
        let s = s.unwrap();
        let p = &s.particles;
        assert_eq!(p.positions_m, vec![[0.0; 3], [30.1e-6, 0.0, 0.0]]);
        assert_eq!(p.initial_velocity_of(1), [-0.1, 0.0, 0.0]);
        assert_eq!(p.initial_angular_velocity_of(1), [0.0; 3]);
        assert_eq!(p.diameter_of(1), 40e-6);
        assert_eq!(s.particle_materials(), vec![0, 1]);
        let (dir, other) = load(&csv.replace("0.1,0,0", "0.2,0,0"), "");
        assert_ne!(s.hash(), other.unwrap().hash());
        // PROTOCOL.md section 5, computed independently: the scene's bytes, a 0 byte, the
        // particle file's bytes.
        let text = std::fs::read(dir.path().join("case.toml")).unwrap();
        let csv = std::fs::read(dir.path().join("x.csv")).unwrap();
        let file = xxhash_rust::xxh3::xxh3_64(&[text, vec![0], csv].concat());
        let again = Scene::load(&dir.path().join("case.toml")).unwrap();
        assert_eq!(
            again.hash(),
            xxhash_rust::xxh3::xxh3_64_with_seed(&file.to_le_bytes(), 1e-4f64.to_bits())
        );
        let (_dir, s) = load("x,y,z\n0,0,0\n1e-3,0,0\n", "");
        let p = &s.unwrap().particles;
        assert_eq!((p.positions_m.len(), p.diameter_of(1)), (2, 20e-6));
        assert!(p.velocities_m_s.is_none() && p.materials.is_none());
    }

    /// Every refusal of a line names the file and the line; a particle refused by the rest of
    /// validation (an overlap) too.
    #[test]
    fn a_bad_particle_file_is_refused_naming_file_and_line() {
        let cases = [
            ("x,y,z\n0,0,0\n1e-3,0,zero\n", 3, "z = \"zero\" is not a finite number"),
            ("x,y,z\n0,0,0\n1e-3,0\n", 3, "has 2 fields, the header 3"),
            ("x,y,z,colour\n", 1, "unknown column \"colour\""),
            ("x,y\n0,0\n", 1, "has no column \"z\""),
            ("x,y,z,vx\n0,0,0,1\n", 1, "has some of the columns vx, vy, vz but not all three"),
            ("x,y,z,diameter\n0,0,0,-1e-6\n", 2, "diameter = -1e-6 must be > 0"),
            ("x,y,z,material\n0,0,0,hard\n\n1e-3,0,0,gold\n", 4, "material \"gold\" is no material (known: default, hard;"),
            ("# only a comment\n", 1, "has no header line"),
            ("x,y,z\n0,0,0\n# apart\n1e-3,0,0\n1.01e-5,0,0\n", 5, "`particles.positions_m[2]` = [1.01e-5, 0.0, 0.0]: overlaps particles.positions_m[0]"),
        ];
        for (csv, line, expected) in cases {
            let (dir, s) = load(csv, "");
            let msg = s.unwrap_err().to_string();
            let at = format!(
                "{}:{line}: `particles.file`: ",
                dir.path().join("x.csv").display()
            );
            assert!(
                msg.starts_with(&at) && msg.contains(expected),
                "{csv:?}: {msg}"
            );
        }
        // The file and the scene's own particles at once; a missing file.
        let (_dir, s) = load("x,y,z\n0,0,0\n", "");
        s.unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("case.toml");
        let text = MINIMAL.replace(
            "positions_m = [[0.0, 0.0, 0.0]]",
            "positions_m = [[0.0, 0.0, 0.0]]\nfile = \"missing.csv\"",
        );
        std::fs::write(&path, &text).unwrap();
        let msg = Scene::load(&path).unwrap_err().to_string();
        assert!(
            msg.contains("`particles.file` = \"missing.csv\": particles.positions_m is given too"),
            "{msg}"
        );
        std::fs::write(&path, text.replace("positions_m = [[0.0, 0.0, 0.0]]\n", "")).unwrap();
        let msg = Scene::load(&path).unwrap_err().to_string();
        assert!(
            msg.contains("`particles.file` = \"missing.csv\": cannot read")
                && msg.contains("missing.csv"),
            "{msg}"
        );
    }
}
