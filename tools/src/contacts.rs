//! The pairs of a run, read back from its `particles.csv` frames: which particles are bonded,
//! for how long, and the agglomerates they make, under two rules for when a bond ends.
//!
//! The two DEM engines count agglomerates by their own laws (docs/ENGINES.md, "Case 2 to 1
//! s"): `dem-solver`'s JKR (paper eqs. 3-4) keeps a pair attached into a gap, down to the
//! break-off overlap delta_c = -3 a_c^2 / R*, while LIGGGHTS' `cohesion sjkr` pulls only while
//! the spheres overlap. Read from the positions alone, with one rule for both runs, the two
//! engines can be told apart by what they do (how many pairs they bond, how long the bonds
//! last) rather than by how each counts:
//!
//! - [`BondRule::Overlap`]: a pair is bonded while the spheres overlap (SJKR's reach);
//! - [`BondRule::JkrReach`]: a bond forms when the spheres overlap and ends once the gap
//!   exceeds the scene's JKR reach |delta_c| (`dem-solver`'s attached contact, with its
//!   hysteresis).
//!
//! A frame shows the pairs at one instant, so a contact that begins and ends between two
//! frames (a bounce lasts microseconds, the frames are `output.interval_s` apart) is not seen:
//! what is counted are the pairs that stay together across frames.

use crate::bench::median;
use crate::paper::{PaperError, Table};
use cfddem_scene::Scene;
use dem_solver::agglomerates::Agglomerates;
use dem_solver::physics::ParticleLaw;
use std::collections::HashMap;
use std::path::Path;

/// When a bond between two particles ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BondRule {
    /// While the spheres overlap.
    Overlap,
    /// From the first overlap until the gap exceeds `reach_m` (JKR's |delta_c|).
    JkrReach { reach_m: f64 },
}

impl BondRule {
    /// The largest gap at which a formed bond still holds, m.
    pub fn holds_to_gap_m(self) -> f64 {
        match self {
            BondRule::Overlap => 0.0,
            BondRule::JkrReach { reach_m } => reach_m,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            BondRule::Overlap => "overlap",
            BondRule::JkrReach { .. } => "jkr-reach",
        }
    }
}

/// The geometry the pairs are measured in: one diameter for every particle and the periods.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairGeometry {
    pub diameter_m: f64,
    pub periods: [Option<f64>; 3],
}

impl PairGeometry {
    /// Gap between two particle centres' spheres (negative: overlap), nearest periodic image.
    pub fn gap_m(&self, a: [f64; 3], b: [f64; 3]) -> f64 {
        let mut d = nalgebra::Vector3::from(b) - nalgebra::Vector3::from(a);
        for (k, p) in self.periods.iter().enumerate() {
            if let Some(p) = p {
                d[k] -= p * (d[k] / p).round();
            }
        }
        d.norm() - self.diameter_m
    }

    /// Every pair (indices into `pos`, lower first) whose gap is below `reach_m`, with the gap,
    /// in a deterministic order. Sweeps along the first axis that is not periodic (all pairs
    /// when every axis is).
    pub fn pairs_within(&self, pos: &[[f64; 3]], reach_m: f64) -> Vec<(usize, usize, f64)> {
        let range = self.diameter_m + reach_m;
        let mut out = Vec::new();
        let mut push = |i: usize, j: usize| {
            let g = self.gap_m(pos[i], pos[j]);
            if g < reach_m {
                out.push((i.min(j), i.max(j), g));
            }
        };
        match self.periods.iter().position(Option::is_none) {
            Some(axis) => {
                let mut order: Vec<usize> = (0..pos.len()).collect();
                order.sort_by(|&i, &j| pos[i][axis].total_cmp(&pos[j][axis]));
                for (k, &i) in order.iter().enumerate() {
                    for &j in &order[k + 1..] {
                        if pos[j][axis] - pos[i][axis] > range {
                            break;
                        }
                        push(i, j);
                    }
                }
            }
            None => {
                for i in 0..pos.len() {
                    for j in i + 1..pos.len() {
                        push(i, j);
                    }
                }
            }
        }
        out.sort_by_key(|&(i, j, _)| (i, j));
        out
    }
}

/// One frame of `particles.csv`: the particles present at `time_s`.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub time_s: f64,
    pub ids: Vec<u64>,
    pub positions_m: Vec<[f64; 3]>,
}

/// The frames of a `particles.csv` (columns `time_s`, `id`, `x_m`, `y_m`, `z_m`), in time order.
pub fn read_frames(path: &Path) -> Result<Vec<Frame>, PaperError> {
    let table = Table::read(path)?;
    let column = |name: &str| {
        table.column(name).ok_or_else(|| PaperError::Read {
            path: path.display().to_string(),
            message: format!("no column '{name}'"),
        })
    };
    let (t, id, x, y, z) = (
        column("time_s")?,
        column("id")?,
        column("x_m")?,
        column("y_m")?,
        column("z_m")?,
    );
    let mut frames: Vec<Frame> = Vec::new();
    for r in 0..table.rows {
        if frames.last().is_none_or(|f| f.time_s != t[r]) {
            if frames.last().is_some_and(|f| f.time_s > t[r]) {
                return Err(PaperError::Read {
                    path: path.display().to_string(),
                    message: format!("row {}: time {} goes back", r + 2, t[r]),
                });
            }
            frames.push(Frame {
                time_s: t[r],
                ids: Vec::new(),
                positions_m: Vec::new(),
            });
        }
        let f = frames.last_mut().expect("pushed above");
        f.ids.push(id[r] as u64);
        f.positions_m.push([x[r], y[r], z[r]]);
    }
    Ok(frames)
}

/// The bonds of one rule over one frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameCounts {
    pub bonds: usize,
    /// Agglomerates of two or more particles among the bonds.
    pub agglomerates: usize,
    pub largest: u32,
    /// Bonds that formed since the frame before.
    pub formed: usize,
    /// Bonds that ended since the frame before (a particle that left ends its bonds).
    pub ended: usize,
    /// Median gap of the bonds (negative: overlap), m; 0 without bonds.
    pub median_gap_m: f64,
}

/// Follows the bonds of one rule from frame to frame.
#[derive(Debug, Clone)]
pub struct BondTracker {
    rule: BondRule,
    /// Time each open bond was first seen, by pair of ids (lower first).
    open: HashMap<(u64, u64), f64>,
    /// How long each ended bond was seen for, s: from its first frame to the first frame
    /// without it (so within one frame interval of its life).
    pub lifetimes_s: Vec<f64>,
    pub formed_total: usize,
}

impl BondTracker {
    pub fn new(rule: BondRule) -> Self {
        Self {
            rule,
            open: HashMap::new(),
            lifetimes_s: Vec::new(),
            formed_total: 0,
        }
    }

    pub fn rule(&self) -> BondRule {
        self.rule
    }

    /// Takes one frame, with its pairs from [`PairGeometry::pairs_within`] at a reach of at
    /// least the rule's.
    pub fn step(&mut self, frame: &Frame, pairs: &[(usize, usize, f64)]) -> FrameCounts {
        let holds = self.rule.holds_to_gap_m();
        let mut now: HashMap<(u64, u64), f64> = HashMap::new();
        let mut bonded = Vec::new();
        let mut gaps = Vec::new();
        let mut formed = 0;
        for &(i, j, gap) in pairs {
            let (a, b) = (frame.ids[i], frame.ids[j]);
            let key = (a.min(b), a.max(b));
            let since = match self.open.get(&key) {
                Some(&t) if gap <= holds => t,
                _ if gap < 0.0 => {
                    formed += 1;
                    frame.time_s
                }
                _ => continue,
            };
            now.insert(key, since);
            bonded.push((i, j));
            gaps.push(gap);
        }
        let mut ended = 0;
        for (key, since) in &self.open {
            if !now.contains_key(key) {
                self.lifetimes_s.push(frame.time_s - since);
                ended += 1;
            }
        }
        self.open = now;
        self.formed_total += formed;
        let groups = Agglomerates::from_contacts(frame.ids.len(), &bonded);
        FrameCounts {
            bonds: bonded.len(),
            agglomerates: groups.count(),
            largest: groups.largest(),
            formed,
            ended,
            median_gap_m: median(&gaps).unwrap_or(0.0),
        }
    }

    /// Bonds still open after the last frame.
    pub fn open_bonds(&self) -> usize {
        self.open.len()
    }
}

/// The pair geometry and the JKR reach of a scene, or why it cannot be read this way.
pub fn scene_rules(scene: &Scene) -> Result<(PairGeometry, BondRule), String> {
    if scene.particles.diameters_m.is_some()
        || scene
            .dem
            .insertion
            .as_ref()
            .is_some_and(|i| i.size_distribution.is_some())
    {
        return Err(
            "the particles differ in size (particles.diameters_m or dem.insertion.size_distribution); the frames carry no radius"
                .into(),
        );
    }
    let material = scene
        .dem
        .material
        .as_ref()
        .ok_or("the scene has no [dem.material]: its particles do not touch")?;
    let law = ParticleLaw::from_material(material).map_err(|e| format!("dem.material: {e}"))?;
    let d = scene.particles.diameter_m;
    let geometry = PairGeometry {
        diameter_m: d,
        periods: scene.domain.as_ref().map_or([None; 3], |s| s.periods()),
    };
    let reach_m = law.reach_m(d / 4.0);
    Ok((geometry, BondRule::JkrReach { reach_m }))
}

/// One frame's time, particle count and, for each rule, its [`FrameCounts`].
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRow {
    pub time_s: f64,
    pub particles: usize,
    pub counts: Vec<FrameCounts>,
}

/// The rules' rows, one per frame, and their trackers after the last frame.
pub struct History {
    pub rules: Vec<BondRule>,
    pub rows: Vec<FrameRow>,
    pub trackers: Vec<BondTracker>,
}

/// Whether `time_s` lies in the closing `window_s` of a run that ends at `end_s`, the sample
/// at the window's start included (to round-off).
pub fn in_closing_window(time_s: f64, end_s: f64, window_s: f64) -> bool {
    time_s >= end_s - window_s - 1e-9 * end_s.max(1.0)
}

/// The mean of `values` over the closing `window_s` of `time_s` ([`in_closing_window`]);
/// `None` without samples there.
pub fn closing_mean(time_s: &[f64], values: &[f64], window_s: f64) -> Option<f64> {
    let end = *time_s.last()?;
    let v: Vec<f64> = time_s
        .iter()
        .zip(values)
        .filter(|(t, _)| in_closing_window(**t, end, window_s))
        .map(|(_, v)| *v)
        .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Runs every rule over the frames.
pub fn history(frames: &[Frame], geometry: &PairGeometry, rules: &[BondRule]) -> History {
    let reach = rules.iter().map(|r| r.holds_to_gap_m()).fold(0.0, f64::max);
    let mut trackers: Vec<BondTracker> = rules.iter().map(|&r| BondTracker::new(r)).collect();
    let rows = frames
        .iter()
        .map(|f| {
            let pairs = geometry.pairs_within(&f.positions_m, reach);
            FrameRow {
                time_s: f.time_s,
                particles: f.ids.len(),
                counts: trackers.iter_mut().map(|t| t.step(f, &pairs)).collect(),
            }
        })
        .collect();
    History {
        rules: rules.to_vec(),
        rows,
        trackers,
    }
}

impl History {
    /// The per-frame CSV: time, particles, then bonds, agglomerates, largest, formed and
    /// ended for each rule.
    pub fn csv(&self) -> String {
        let mut header = vec!["time_s".to_owned(), "particles".to_owned()];
        for r in &self.rules {
            for c in [
                "bonds",
                "agglomerates",
                "largest",
                "formed",
                "ended",
                "median_gap_m",
            ] {
                header.push(format!("{c}_{}", r.name().replace('-', "_")));
            }
        }
        let mut out = header.join(",") + "\n";
        for row in &self.rows {
            let mut line = vec![row.time_s.to_string(), row.particles.to_string()];
            for c in &row.counts {
                line.extend(
                    [
                        c.bonds,
                        c.agglomerates,
                        c.largest as usize,
                        c.formed,
                        c.ended,
                    ]
                    .map(|v| v.to_string()),
                );
                line.push(c.median_gap_m.to_string());
            }
            out += &(line.join(",") + "\n");
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const D: f64 = 20e-6;
    const REACH: f64 = 0.167e-6;

    fn geometry() -> PairGeometry {
        PairGeometry {
            diameter_m: D,
            periods: [None, Some(1.2e-3), Some(50e-6)],
        }
    }

    /// Two particles, the second at centre distance `d` along x from the first.
    fn frame(t: f64, d: f64) -> Frame {
        Frame {
            time_s: t,
            ids: vec![7, 3],
            positions_m: vec![[1e-3, 0.5e-3, 25e-6], [1e-3 + d, 0.5e-3, 25e-6]],
        }
    }

    #[test]
    fn the_gap_is_taken_to_the_nearest_image() {
        let g = geometry();
        // 1 um from each side of y's period: 2 um apart through the boundary.
        let a = [1e-3, 1e-6, 25e-6];
        let b = [1e-3 + 19e-6, 1.2e-3 - 1e-6, 25e-6];
        let expected = (19e-6f64.powi(2) + 2e-6f64.powi(2)).sqrt() - D;
        assert!((g.gap_m(a, b) - expected).abs() < 1e-15);
        assert_eq!(g.pairs_within(&[a, b], 0.0).len(), 1);
        // z's period is 2.5 diameters: a particle 40 um above is 10 um below, overlapping.
        let c = [1e-3, 0.5e-3, 5e-6];
        let e = [1e-3, 0.5e-3, 45e-6];
        assert!((g.gap_m(c, e) - (10e-6 - D)).abs() < 1e-15);
    }

    #[test]
    fn the_sweep_finds_what_all_pairs_find() {
        let g = geometry();
        let mut all_periodic = g;
        all_periodic.periods[0] = Some(1.0);
        // A lattice a little under a diameter apart in x, shuffled by a fixed stride.
        let pos: Vec<[f64; 3]> = (0..60)
            .map(|k| {
                let k = (k * 37) % 60;
                [
                    1e-3 + (k % 10) as f64 * 19.9e-6,
                    0.5e-3 + (k / 10) as f64 * 20.1e-6,
                    25e-6,
                ]
            })
            .collect();
        let swept = g.pairs_within(&pos, REACH);
        assert_eq!(swept, all_periodic.pairs_within(&pos, REACH));
        // 9 neighbours in x per row of 10 (overlapping), none in y (0.1 um gap < reach counts).
        let overlapping = swept.iter().filter(|p| p.2 < 0.0).count();
        assert_eq!(overlapping, 6 * 9);
        assert_eq!(swept.len(), 6 * 9 + 5 * 10);
    }

    #[test]
    fn a_bond_in_a_gap_ends_for_the_overlap_rule_and_holds_for_jkr() {
        let g = geometry();
        let rules = [BondRule::Overlap, BondRule::JkrReach { reach_m: REACH }];
        let frames = [
            frame(0.000, D + 1e-6),         // apart
            frame(0.001, D - 0.1e-6),       // overlap: both form
            frame(0.002, D - 0.2e-6),       // overlap
            frame(0.003, D + 0.1e-6),       // in the gap: overlap ends, JKR holds
            frame(0.004, D - 0.05e-6),      // overlap again: a new overlap bond
            frame(0.005, D + REACH + 1e-9), // beyond the reach: both end
            frame(0.006, D + 0.1e-6),       // in the gap without touching: no bond
        ];
        let h = history(&frames, &g, &rules);
        let bonds: Vec<[usize; 2]> = h
            .rows
            .iter()
            .map(|r| [r.counts[0].bonds, r.counts[1].bonds])
            .collect();
        assert_eq!(
            bonds,
            [[0, 0], [1, 1], [1, 1], [0, 1], [1, 1], [0, 0], [0, 0]]
        );
        let [overlap, jkr] = [&h.trackers[0], &h.trackers[1]];
        assert_eq!(overlap.formed_total, 2);
        assert_eq!(jkr.formed_total, 1);
        let close = |a: &[f64], b: &[f64]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
        };
        assert!(
            close(&overlap.lifetimes_s, &[0.002, 0.001]),
            "{:?}",
            overlap.lifetimes_s
        );
        assert!(close(&jkr.lifetimes_s, &[0.004]), "{:?}", jkr.lifetimes_s);
        assert_eq!(h.rows[1].counts[1].agglomerates, 1);
        assert_eq!(h.rows[1].counts[1].largest, 2);
    }

    #[test]
    fn a_particle_that_leaves_ends_its_bonds() {
        let mut t = BondTracker::new(BondRule::Overlap);
        let g = geometry();
        let f = frame(0.0, D - 0.1e-6);
        t.step(&f, &g.pairs_within(&f.positions_m, 0.0));
        let gone = Frame {
            time_s: 0.001,
            ids: vec![7],
            positions_m: vec![[1e-3, 0.5e-3, 25e-6]],
        };
        let c = t.step(&gone, &g.pairs_within(&gone.positions_m, 0.0));
        assert_eq!((c.bonds, c.ended, t.open_bonds()), (0, 1, 0));
    }

    #[test]
    fn the_paper_scene_reaches_jkr_break_off() {
        // R* = 5 um, E* = 1.333e7 Pa, gamma = 0.1: a_c = (pi gamma R*^2 / (4 E*))^(1/3),
        // |delta_c| = 3 a_c^2 / R* = 0.167 um (by hand from paper eqs. 3-4).
        let scene =
            Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases/paper/case2.toml"))
                .unwrap();
        let (g, rule) = scene_rules(&scene).unwrap();
        let e_star = 2.0 * 1e7 * 1.25 / (2.0 * (1.0 - 0.0625));
        let a_c = (std::f64::consts::PI * 0.1 * 25e-12 / (4.0 * e_star)).cbrt();
        let BondRule::JkrReach { reach_m } = rule else {
            panic!("{rule:?}")
        };
        assert!(
            (reach_m / (3.0 * a_c * a_c / 5e-6) - 1.0).abs() < 1e-9,
            "{reach_m}"
        );
        assert!((reach_m - 0.167e-6).abs() < 1e-9);
        assert_eq!(g.periods, [None, Some(1.2e-3), Some(0.05e-3)]);
    }

    #[test]
    fn frames_are_read_in_order_and_a_step_back_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("particles.csv");
        std::fs::write(
            &p,
            "time_s,id,x_m,y_m,z_m,vx_m_s\n1e-3,0,1,2,3,0\n1e-3,4,5,6,7,0\n2e-3,4,8,9,10,0\n",
        )
        .unwrap();
        let f = read_frames(&p).unwrap();
        assert_eq!(f.len(), 2);
        assert_eq!(
            (f[0].ids.clone(), f[1].positions_m.clone()),
            (vec![0, 4], vec![[8.0, 9.0, 10.0]])
        );
        std::fs::write(&p, "time_s,id,x_m,y_m,z_m\n2e-3,0,1,2,3\n1e-3,0,1,2,3\n").unwrap();
        assert!(read_frames(&p)
            .unwrap_err()
            .to_string()
            .contains("goes back"));
    }
}
