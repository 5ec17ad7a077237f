//! Side-by-side comparison of two DEM engines' outputs of the same run (`particles.csv` and
//! `dem_timeseries.csv`, `dem-solver`'s columns): used by the engine test and by the
//! `compare-engines` example that draws docs/ENGINES.md's figure.

use std::path::Path;

/// A CSV file of numbers with a header row.
#[derive(Debug, Clone, Default)]
pub struct Table {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    pub fn read(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut lines = text.lines();
        let columns: Vec<String> = lines
            .next()
            .ok_or_else(|| format!("{}: empty", path.display()))?
            .split(',')
            .map(str::to_owned)
            .collect();
        let mut rows = Vec::new();
        for (i, line) in lines.enumerate() {
            let row: Result<Vec<f64>, _> = line.split(',').map(str::parse::<f64>).collect();
            rows.push(row.map_err(|e| format!("{}:{}: {e}", path.display(), i + 2))?);
        }
        Ok(Self { columns, rows })
    }

    pub fn column(&self, name: &str) -> Result<Vec<f64>, String> {
        let k = self
            .columns
            .iter()
            .position(|c| c == name)
            .ok_or_else(|| format!("no column {name}"))?;
        Ok(self.rows.iter().map(|r| r[k]).collect())
    }
}

/// How far the two engines are apart at one output time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowAgreement {
    pub time_s: f64,
    /// Largest distance between the two positions of one particle (nearest image), m.
    pub max_position_diff_m: f64,
    /// Largest difference of one particle's velocity, m/s.
    pub max_velocity_diff_m_s: f64,
    /// Largest particle speed of engine A, m/s (the scale of the velocity difference).
    pub max_speed_m_s: f64,
    /// Mean height z of the particles, m, in A and B.
    pub mean_z_m: [f64; 2],
    /// Kinetic energy of translation, J, in A and B.
    pub kinetic_energy_j: [f64; 2],
    /// Particle-particle contacts, in A and B.
    pub contacts: [f64; 2],
}

/// Compares the outputs in `a` and `b` (two output folders of the same scene), row by row.
/// `periods`: period of each periodic axis, m (positions are compared by nearest image).
pub fn compare(a: &Path, b: &Path, periods: [Option<f64>; 3]) -> Result<Vec<RowAgreement>, String> {
    let (pa, pb) = (
        Table::read(&a.join("particles.csv"))?,
        Table::read(&b.join("particles.csv"))?,
    );
    let (ta, tb) = (
        Table::read(&a.join("dem_timeseries.csv"))?,
        Table::read(&b.join("dem_timeseries.csv"))?,
    );
    if pa.rows.len() != pb.rows.len() || ta.rows.len() != tb.rows.len() {
        return Err(format!(
            "different output lengths: particles.csv {} vs {} rows, dem_timeseries.csv {} vs {}",
            pa.rows.len(),
            pb.rows.len(),
            ta.rows.len(),
            tb.rows.len()
        ));
    }
    let times = ta.column("time_s")?;
    let ke = [
        ta.column("kinetic_energy_j")?,
        tb.column("kinetic_energy_j")?,
    ];
    let contacts = [ta.column("contacts")?, tb.column("contacts")?];
    let n = pa.rows.len() / times.len().max(1);
    let mut out = Vec::with_capacity(times.len());
    for (r, &t) in times.iter().enumerate() {
        let mut row = RowAgreement {
            time_s: t,
            max_position_diff_m: 0.0,
            max_velocity_diff_m_s: 0.0,
            max_speed_m_s: 0.0,
            mean_z_m: [0.0; 2],
            kinetic_energy_j: [ke[0][r], ke[1][r]],
            contacts: [contacts[0][r], contacts[1][r]],
        };
        // Rows of one time in each engine's own slot order (dem-solver reorders its slots by
        // cell), matched by id.
        let block = |t: &Table| -> Result<Vec<Vec<f64>>, String> {
            let mut by_id = vec![Vec::new(); n];
            for x in &t.rows[r * n..(r + 1) * n] {
                let id = x[1] as usize;
                if x[0] != t.rows[r * n][0] || id >= n || !by_id[id].is_empty() {
                    return Err(format!(
                        "particles.csv: rows of time {} are not one per id 0..{n}",
                        x[0]
                    ));
                }
                by_id[id] = x.clone();
            }
            Ok(by_id)
        };
        let (ba, bb) = (block(&pa)?, block(&pb)?);
        for (x, y) in ba.iter().zip(&bb) {
            if x[0] != y[0] {
                return Err(format!("particles.csv: time {} vs {}", x[0], y[0]));
            }
            let mut d2 = 0.0;
            let mut v2 = 0.0;
            let mut s2 = 0.0;
            for k in 0..3 {
                let mut dk = x[2 + k] - y[2 + k];
                if let Some(p) = periods[k] {
                    dk -= p * (dk / p).round();
                }
                d2 += dk * dk;
                v2 += (x[5 + k] - y[5 + k]).powi(2);
                s2 += x[5 + k] * x[5 + k];
            }
            row.max_position_diff_m = row.max_position_diff_m.max(d2.sqrt());
            row.max_velocity_diff_m_s = row.max_velocity_diff_m_s.max(v2.sqrt());
            row.max_speed_m_s = row.max_speed_m_s.max(s2.sqrt());
            row.mean_z_m[0] += x[4] / n as f64;
            row.mean_z_m[1] += y[4] / n as f64;
        }
        out.push(row);
    }
    Ok(out)
}
