//! The screening of the paper's unknowns (docs/PAPER.md, "The paper's unknowns, screened"):
//! which reading of what the study leaves open (Coulomb's range, the permittivity, the
//! particle-wall cohesion, the injection rate) decides each of its findings.
//!
//! A screen file names variants: scene keys laid over some of the paper's cases
//! (`set = { "dem.coulomb.images" = "nearest" }`, physics keys as well as numerical ones, unlike
//! a profile). Every case of every variant is written as a scene of its own into
//! `OUT/VARIANT/scenes/` (the case with its `base` laid in and the keys over it, checked by
//! loading it) and runs through the runner into `OUT/VARIANT/caseN/` for the screen's window,
//! two at a time and resumable (`crate::schedule`). Each variant's folder gets the paper
//! report (`paper::write_report`), and `OUT/SCREEN.md` and `OUT/screen.csv` one table of all:
//! the report's headline numbers per variant and case, which of them moved from the
//! reference variant (the first, the cases as they are) by more than that case's own
//! seed-to-seed spread in the same window (the reference runs its seed replicates for it), and
//! each finding's verdict with its claims, judged against the same spread.

use crate::paper::{
    self, case_folder, case_label, case_scene, findings_with_spread, relative_difference,
    replicate_spread, with_seed_replicates, CaseSummary, PaperError, Quantity, Verdict,
    FINDING_CASES, FINDING_TITLES,
};
use crate::path_io::{self, PathIoError};
use crate::schedule::{self, Job};
use crate::trade::set_dotted;
use cfddem_scene::{Scene, SceneError};
use serde::Deserialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The headline numbers a variant is compared on, as in the profile comparison.
pub const HEADLINE: [Quantity; 3] = [
    Quantity::FinalMass,
    Quantity::Deposited,
    Quantity::Agglomerates,
];

/// Mass of one micrograms, kg.
const UG: f64 = 1e-9;

#[derive(Debug, thiserror::Error)]
pub enum ScreenError {
    #[error("{path}: {message}")]
    Screen { path: String, message: String },
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Io(#[from] PathIoError),
    #[error(transparent)]
    Paper(#[from] PaperError),
}

/// A screen file (TOML).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Screen {
    /// Simulated window of every run, s.
    pub duration_s: f64,
    /// The variants; the first is the reference the others are measured against.
    pub variant: Vec<Variant>,
}

/// One reading of the unknowns, laid over some of the paper's cases.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    /// Its folder and its name in the tables: letters, digits, `-` and `_`.
    pub name: String,
    /// One line on what it reads differently, shown in SCREEN.md.
    #[serde(default)]
    pub about: String,
    /// The paper's cases it runs (1-8).
    pub cases: Vec<u32>,
    /// Also run the seed replicates of its cases (cases/paper/replicates/): `true` all of
    /// them, a list of seeds only those (`[4]`: the seed-4 runs). The reference needs them for
    /// the spread.
    #[serde(default)]
    pub replicates: Replicates,
    /// Dotted scene keys and their values, laid over every case.
    #[serde(default)]
    pub set: toml::Table,
}

/// Which seed replicates a variant runs.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Replicates {
    /// All (`true`) or none (`false`).
    All(bool),
    /// Those with these seeds.
    Seeds(Vec<u32>),
}

impl Default for Replicates {
    fn default() -> Self {
        Replicates::All(false)
    }
}

impl Variant {
    /// The case numbers it runs (`crate::paper` numbers: seed replicates included).
    pub fn numbers(&self) -> Vec<u32> {
        match &self.replicates {
            Replicates::All(false) => self.cases.clone(),
            Replicates::All(true) => with_seed_replicates(&self.cases),
            Replicates::Seeds(seeds) => {
                paper::with_seed_replicates_of(&self.cases, |seed| seeds.contains(&seed))
            }
        }
    }
}

impl Screen {
    /// Reads and checks a screen file: a positive window, at least one variant, names that
    /// can be folders and are not repeated, cases 1-8.
    pub fn read(path: &Path) -> Result<Screen, ScreenError> {
        let text = std::fs::read_to_string(path).map_err(path_io::at(path))?;
        let invalid = |message: String| ScreenError::Screen {
            path: path.display().to_string(),
            message,
        };
        let screen: Screen = toml::from_str(&text).map_err(|e| invalid(e.to_string()))?;
        if !(screen.duration_s.is_finite() && screen.duration_s > 0.0) {
            return Err(invalid(format!(
                "duration_s = {}: want a positive number of seconds",
                screen.duration_s
            )));
        }
        if screen.variant.is_empty() {
            return Err(invalid("no [[variant]]".to_owned()));
        }
        for (k, v) in screen.variant.iter().enumerate() {
            let name_ok = !v.name.is_empty()
                && v.name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
            if !name_ok {
                return Err(invalid(format!(
                    "variant name '{}': use letters, digits, '-' and '_' (it names a folder)",
                    v.name
                )));
            }
            if screen.variant[..k].iter().any(|w| w.name == v.name) {
                return Err(invalid(format!("variant '{}' is named twice", v.name)));
            }
            if v.cases.is_empty() {
                return Err(invalid(format!("variant '{}': no case", v.name)));
            }
            if let Some(n) = v.cases.iter().find(|n| !(1..=8).contains(*n)) {
                return Err(invalid(format!(
                    "variant '{}': no case {n} (the paper has 1-8)",
                    v.name
                )));
            }
            if let Replicates::Seeds(seeds) = &v.replicates {
                let known = |seed: &u32| paper::SEED_REPLICATES.iter().any(|r| r.1 == *seed);
                if let Some(seed) = seeds.iter().find(|s| !known(s)) {
                    return Err(invalid(format!(
                        "variant '{}': replicates: no seed replicate has seed {seed} (cases/paper/replicates/ has seeds 2, 3 and 4)",
                        v.name
                    )));
                }
            }
        }
        Ok(screen)
    }

    /// The variant's folder in `out`.
    pub fn dir(out: &Path, v: &Variant) -> PathBuf {
        out.join(&v.name)
    }

    /// The folder of the variant's scenes, laid out as `scenes` (so that
    /// [`paper::case_scene`] and [`paper::write_report`] find them).
    pub fn scenes_dir(out: &Path, v: &Variant) -> PathBuf {
        Self::dir(out, v).join("scenes")
    }

    /// Writes every case of every variant as a scene of its own (the case of `scenes` with
    /// its base laid in and the variant's keys over it) and loads it, so that a key the scene
    /// does not know is refused before anything runs.
    pub fn write_scenes(&self, scenes: &Path, out: &Path) -> Result<(), ScreenError> {
        for v in &self.variant {
            for n in v.numbers() {
                let source = case_scene(scenes, n);
                let mut table = Scene::merged_table(&source)?;
                for (key, value) in &v.set {
                    set_dotted(&mut table, key, value.clone()).map_err(|message| {
                        ScreenError::Screen {
                            path: source.display().to_string(),
                            message: format!("variant '{}': {message}", v.name),
                        }
                    })?;
                }
                let file = case_scene(&Self::scenes_dir(out, v), n);
                if let Some(dir) = file.parent() {
                    std::fs::create_dir_all(dir).map_err(path_io::at(dir))?;
                }
                let text =
                    format!(
                    "# Case {} read as variant '{}' of a screening (tools/src/screen.rs): {}\n{}",
                    case_label(n),
                    v.name,
                    if v.about.is_empty() { "the case as it is" } else { &v.about },
                    toml::to_string(&table).expect("a TOML table serialises")
                );
                std::fs::write(&file, text).map_err(path_io::at(&file))?;
                Scene::load(&file)?;
            }
        }
        Ok(())
    }

    /// One runner job per case of every variant, in the file's order.
    pub fn jobs(&self, out: &Path) -> Vec<Job> {
        self.variant
            .iter()
            .flat_map(|v| {
                v.numbers().into_iter().map(move |n| Job {
                    name: format!("{}/{}", v.name, case_folder(n)),
                    scene: case_scene(&Self::scenes_dir(out, v), n),
                    duration_s: Some(self.duration_s),
                    runner_args: Vec::new(),
                    out: Self::dir(out, v).join(case_folder(n)),
                })
            })
            .collect()
    }

    /// Writes each variant's paper report from its cases that finished the screen's window
    /// (by their `run.json`: a stopped or failed run is left out) and returns their
    /// summaries, variant by variant (empty for a variant none of whose cases finished).
    pub fn reports(&self, out: &Path) -> Result<Vec<Vec<CaseSummary>>, ScreenError> {
        let mut all = Vec::new();
        for v in &self.variant {
            let dir = Self::dir(out, v);
            let finished: Vec<u32> = v
                .numbers()
                .into_iter()
                .filter(|&n| schedule::finished(&dir.join(case_folder(n)), Some(self.duration_s)))
                .collect();
            all.push(match finished.is_empty() {
                true => Vec::new(),
                false => paper::write_report_of(&dir, &finished, &Self::scenes_dir(out, v))?,
            });
        }
        Ok(all)
    }
}

/// How far a variant's case moved from the reference's in `q`: the relative difference, and
/// whether the difference is beyond what the reference case's own seed-to-seed spread allows.
/// The spread is taken at the reference's value (its relative spread times that value, at
/// least one count or one particle's mass), not at the mean of the two compared: a variant
/// may move a number far, and a pair that differs by one agglomerate where the reference has
/// none (a relative spread of 200 %) must not allow a variant's 22. A screen asks whether a
/// reading moves a number at all, on one short window per case, so the largest pairwise
/// difference will do; the profile comparison holds a candidate to a calibrated prediction
/// interval instead (tools/src/compare.rs). `None` when either has no value or the reference
/// no spread.
pub fn moved(q: Quantity, case: &CaseSummary, reference: &[CaseSummary]) -> Option<(f64, bool)> {
    let r = reference.iter().find(|s| s.case == case.case)?;
    let (a, b) = (q.of(case)?, q.of(r)?);
    let spread = replicate_spread(reference, q, &[r]).ok()?;
    let resolution = crate::compare::resolution(q, r).unwrap_or(0.0);
    let allowed = (spread.relative * b.abs()).max(resolution);
    Some((relative_difference(a, b), (a - b).abs() > allowed))
}

/// The reference case's own spread in `q` (its seed pair, or the pair the spread rule picks),
/// for the table's header rows.
fn spread_text(q: Quantity, case: &CaseSummary, reference: &[CaseSummary]) -> String {
    match replicate_spread(reference, q, &[case]) {
        Ok(s) => format!("{} ({})", paper::percent(s.relative), s.from),
        Err(_) => "-".to_owned(),
    }
}

/// A finding's verdict in a word, and its claims counted.
fn verdict_text(v: &Verdict, evidence: &[String]) -> String {
    let count = |p: &str| evidence.iter().filter(|e| e.starts_with(p)).count();
    let word = match v {
        Verdict::Reproduced => "reproduced",
        Verdict::NotReproduced => "not reproduced",
        Verdict::CannotTell(_) => "cannot tell",
    };
    format!(
        "{word} ({} yes, {} no, {} open)",
        count("yes:"),
        count("no:"),
        count("cannot tell:")
    )
}

fn headline_value(q: Quantity, s: &CaseSummary) -> String {
    match q {
        Quantity::FinalMass => format!("{:.4}", s.final_mass_in_model_kg / UG),
        Quantity::Agglomerates => format!("{} ({})", s.agglomerates, s.largest_agglomerate),
        _ => q.of(s).map_or("-".to_owned(), |x| format!("{x}")),
    }
}

/// SCREEN.md: the variants, the headline numbers with their moves, and the findings.
pub fn markdown(screen: &Screen, summaries: &[Vec<CaseSummary>]) -> String {
    let reference = &summaries[0];
    let ref_name = &screen.variant[0].name;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Screening of the paper's unknowns, {} s windows\n\n\
         Each variant lays its keys over the paper's cases (its scenes in VARIANT/scenes/, its \
         report in VARIANT/REPORT.md). A number marked * moved from the reference variant \
         '{ref_name}' by more than that case's seed-to-seed spread in the same window (the \
         reference's seed replicates; the spread rule of docs/PAPER.md, \"Criteria\").\n",
        screen.duration_s
    );
    let _ = writeln!(
        md,
        "| variant | cases | what it reads differently |\n|---|---|---|"
    );
    for v in &screen.variant {
        let cases: Vec<String> = v.cases.iter().map(u32::to_string).collect();
        let about = if v.about.is_empty() { "-" } else { &v.about };
        let _ = writeln!(md, "| {} | {} | {about} |", v.name, cases.join(", "));
    }
    let _ = writeln!(
        md,
        "\n## Headline numbers at {} s\n\n\
         Mass in model in ug; agglomerates with the largest in brackets; the change against \
         '{ref_name}' in brackets after each number.\n",
        screen.duration_s
    );
    let _ = writeln!(
        md,
        "| variant | case | mass in model | deposited | agglomerates | exited: outlet, inlet |\n|---|---|---:|---:|---:|---|"
    );
    for (v, ss) in screen.variant.iter().zip(summaries) {
        for s in ss.iter().filter(|s| v.cases.contains(&s.case)) {
            let cells: Vec<String> = HEADLINE
                .iter()
                .map(|&q| {
                    let value = headline_value(q, s);
                    if std::ptr::eq(v, &screen.variant[0]) {
                        return value;
                    }
                    match moved(q, s, reference) {
                        Some((d, beyond)) => {
                            format!(
                                "{value} ({}{})",
                                paper::percent(d),
                                if beyond { " *" } else { "" }
                            )
                        }
                        None => value,
                    }
                })
                .collect();
            let _ = writeln!(
                md,
                "| {} | {} | {} | {}, {} |",
                v.name,
                s.case,
                cells.join(" | "),
                s.exited,
                s.exited_inlet
            );
        }
    }
    let _ = writeln!(
        md,
        "\nThe reference's own spread in the window, case by case:\n\n\
         | case | mass in model | deposited | agglomerates |\n|---|---|---|---|"
    );
    for s in reference
        .iter()
        .filter(|s| screen.variant[0].cases.contains(&s.case))
    {
        let cells: Vec<String> = HEADLINE
            .iter()
            .map(|&q| spread_text(q, s, reference))
            .collect();
        let _ = writeln!(md, "| {} | {} |", s.case, cells.join(" | "));
    }
    let _ = writeln!(
        md,
        "\n## The findings, variant by variant\n\n\
         Each finding where the variant ran all of its cases to the end of the window (- where \
         not), judged against the reference's \
         spread; a window shorter than the paper's 1 s turns a 'no' into 'cannot tell' (not \
         yet), so the claims are counted beside the verdict (VARIANT/REPORT.md has them).\n"
    );
    let mut header = "| variant |".to_owned();
    let mut rule = "|---|".to_owned();
    for title in FINDING_TITLES {
        let _ = write!(header, " {} |", finding_short(title));
        rule.push_str("---|");
    }
    let _ = writeln!(md, "{header}\n{rule}");
    for (v, ss) in screen.variant.iter().zip(summaries) {
        let found = findings_with_spread(ss, reference);
        let cells: Vec<String> = found
            .iter()
            .zip(FINDING_CASES)
            .map(|(f, needs)| {
                // Judged where the variant ran every case of the finding to its end.
                let ran = |n: &u32| v.cases.contains(n) && ss.iter().any(|s| s.case == *n);
                match needs.iter().all(ran) {
                    true => verdict_text(&f.verdict, &f.evidence),
                    false => "-".to_owned(),
                }
            })
            .collect();
        let _ = writeln!(md, "| {} | {} |", v.name, cells.join(" | "));
    }
    md
}

/// The short header of a finding: the case it is about ("finding of case 1").
fn finding_short(title: &str) -> String {
    let case = title.split(':').next().unwrap_or(title);
    format!("finding of {}", case.to_lowercase())
}

/// screen.csv: one row per variant and case, every headline number, its change against the
/// reference and whether that is beyond the spread.
pub fn csv(screen: &Screen, summaries: &[Vec<CaseSummary>]) -> String {
    let reference = &summaries[0];
    let mut out = "variant,case,simulated_s,mass_in_model_kg,deposited,agglomerates,largest_agglomerate,exited,exited_inlet".to_owned();
    for q in HEADLINE {
        let key = q.name().replace(' ', "_");
        let _ = write!(out, ",{key}_change,{key}_beyond_spread");
    }
    out.push('\n');
    for (v, ss) in screen.variant.iter().zip(summaries) {
        for s in ss.iter().filter(|s| v.cases.contains(&s.case)) {
            let _ = write!(
                out,
                "{},{},{},{:e},{},{},{},{},{}",
                v.name,
                s.case,
                s.simulated_duration_s,
                s.final_mass_in_model_kg,
                s.deposited_on_cylinders,
                s.agglomerates,
                s.largest_agglomerate,
                s.exited,
                s.exited_inlet
            );
            for q in HEADLINE {
                match moved(q, s, reference) {
                    Some((d, beyond)) => {
                        let _ = write!(out, ",{d:e},{}", u8::from(beyond));
                    }
                    None => out.push_str(",,"),
                }
            }
            out.push('\n');
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paper::tests::paper_like;

    fn screen(text: &str) -> Result<Screen, ScreenError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("screen.toml");
        std::fs::write(&path, text).unwrap();
        Screen::read(&path)
    }

    fn refused(text: &str, fragment: &str) {
        let e = screen(text).unwrap_err().to_string();
        assert!(e.contains(fragment), "{e}");
    }

    #[test]
    fn a_screen_file_is_checked_before_anything_runs() {
        let ok = "duration_s = 0.3\n[[variant]]\nname = \"as-is\"\ncases = [1, 2]\n";
        assert_eq!(screen(ok).unwrap().variant[0].numbers(), vec![1, 2]);
        refused(
            "duration_s = 0\n[[variant]]\nname = \"a\"\ncases = [1]\n",
            "positive",
        );
        refused("duration_s = 0.3\n", "variant");
        refused(
            "duration_s = 0.3\n[[variant]]\nname = \"a b\"\ncases = [1]\n",
            "names a folder",
        );
        refused(
            "duration_s = 0.3\n[[variant]]\nname = \"a\"\ncases = [1]\n[[variant]]\nname = \"a\"\ncases = [2]\n",
            "named twice",
        );
        refused(
            "duration_s = 0.3\n[[variant]]\nname = \"a\"\ncases = [9]\n",
            "no case 9",
        );
        refused(
            "duration_s = 0.3\n[[variant]]\nname = \"a\"\ncases = [1]\nreplicates = [5]\n",
            "no seed replicate has seed 5",
        );
        refused(
            "duration_s = 0.3\n[[variant]]\nname = \"a\"\ncases = []\n",
            "no case",
        );
        refused(
            "duration_s = 0.3\n[[variant]]\nname = \"a\"\ncases = [1]\nsett = {}\n",
            "sett",
        );
    }

    #[test]
    fn every_case_of_a_variant_becomes_a_scene_of_its_own() {
        let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases/paper");
        let s = screen(
            "duration_s = 0.3\n\
             [[variant]]\nname = \"as-is\"\ncases = [1, 3]\nreplicates = true\n\
             [[variant]]\nname = \"near\"\ncases = [3]\nset = { \"dem.coulomb.images\" = \"nearest\", \"dem.coulomb.cutoff_m\" = 24e-6 }\n",
        )
        .unwrap();
        let out = tempfile::tempdir().unwrap();
        s.write_scenes(&scenes, out.path()).unwrap();
        let jobs = s.jobs(out.path());
        let names: Vec<&str> = jobs.iter().map(|j| j.name.as_str()).collect();
        // The cases, then the seed replicates of each (case 1 seeds 4, 2 and 3, case 3 seed 2).
        assert_eq!(
            names,
            [
                "as-is/case1",
                "as-is/case3",
                "as-is/case1-seed4",
                "as-is/case1-seed2",
                "as-is/case1-seed3",
                "as-is/case3-seed2",
                "near/case3"
            ]
        );
        assert!(jobs.iter().all(|j| j.duration_s == Some(0.3)));
        assert_eq!(jobs[6].out, out.path().join("near/case3"));
        // A list of seeds runs only those replicates, after the cases.
        let v = |replicates: &str| -> Variant {
            toml::from_str(&format!(
                "name = \"v\"\ncases = [1, 8, 3]\nreplicates = {replicates}\n"
            ))
            .unwrap()
        };
        let folders =
            |v: Variant| -> Vec<String> { v.numbers().into_iter().map(case_folder).collect() };
        assert_eq!(
            folders(v("[4]")),
            ["case1", "case8", "case3", "case1-seed4", "case8-seed4"]
        );
        assert_eq!(folders(v("false")), ["case1", "case8", "case3"]);
        assert_eq!(folders(v("true")).len(), 3 + 6);
        let near = Scene::load(&jobs[6].scene).unwrap();
        let asis = Scene::load(&jobs[1].scene).unwrap();
        let (cn, ca) = (
            near.dem.coulomb.as_ref().unwrap(),
            asis.dem.coulomb.as_ref().unwrap(),
        );
        assert_eq!(
            (cn.images, cn.cutoff_m),
            (cfddem_scene::CoulombImages::Nearest, 24e-6)
        );
        assert_eq!(
            (ca.images, ca.cutoff_m),
            (cfddem_scene::CoulombImages::Sum, 2e-4)
        );
        // Only the keys set differ: the written case is the case.
        let original = Scene::load(&scenes.join("case3.toml")).unwrap();
        assert_eq!(
            serde_json::to_string(&asis).unwrap(),
            serde_json::to_string(&original).unwrap()
        );
        // A key the scene does not know is refused, naming the variant's scene.
        let bad = screen(
            "duration_s = 0.3\n[[variant]]\nname = \"bad\"\ncases = [2]\nset = { \"dem.coulomb.image\" = \"none\" }\n",
        )
        .unwrap();
        let e = bad
            .write_scenes(&scenes, out.path())
            .unwrap_err()
            .to_string();
        assert!(e.contains("image") && e.contains("bad"), "{e}");
    }

    /// Every screen file under cases/screening/ reads, and every scene of every variant
    /// loads (a key a scene does not know, or a value out of its range, is refused).
    #[test]
    fn every_screen_under_cases_screening_writes_scenes_that_load() {
        let cases = Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases");
        let mut checked = 0;
        for entry in std::fs::read_dir(cases.join("screening")).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_none_or(|e| e != "toml") {
                continue;
            }
            let s = Screen::read(&path).unwrap_or_else(|e| panic!("{e}"));
            let out = tempfile::tempdir().unwrap();
            s.write_scenes(&cases.join("paper"), out.path())
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            checked += s.jobs(out.path()).len();
            if path.ends_with("grain-lattice.toml") {
                // The paper: "0.6 mm between centres, a porosity of 0.366". The staggered
                // reading (cases/paper) gives 0.366 with 0.539 mm grains and 61 um throats;
                // the hexagonal one keeps 0.5 mm grains and gives 0.370 with 100 um.
                let (p, gap) = lattice(&out.path().join("as-is/scenes/case1.toml"));
                assert!(
                    (p - 0.366).abs() < 5e-4 && (gap - 61e-6).abs() < 0.5e-6,
                    "{p} {gap}"
                );
                let (p, gap) = lattice(&out.path().join("grains-hexagonal/scenes/case1.toml"));
                assert!(
                    (p - 0.370).abs() < 5e-4 && (gap - 100e-6).abs() < 0.5e-6,
                    "{p} {gap}"
                );
            }
        }
        assert!(checked >= 30, "{checked} runs");
    }

    /// The grains of a scene: (porosity of the pack, narrowest gap between grains, m). The
    /// pack's area per grain is the column spacing times the spacing along a column (two
    /// grains per column over the 1.2 mm period), as in both readings of the paper's "0.6 mm
    /// between centres".
    fn lattice(scene: &Path) -> (f64, f64) {
        let grains = Scene::load(scene).unwrap().dem.cylinders;
        assert_eq!(
            grains.len(),
            10,
            "eight whole and four half grains: {scene:?}"
        );
        let mut xs: Vec<f64> = grains.iter().map(|g| g.center_m[0]).collect();
        xs.sort_by(f64::total_cmp);
        xs.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
        let column = (xs[xs.len() - 1] - xs[0]) / (xs.len() - 1) as f64;
        let r = grains[0].radius_m;
        let porosity = 1.0 - std::f64::consts::PI * r * r / (column * 0.6e-3);
        let mut gap = f64::INFINITY;
        for (i, a) in grains.iter().enumerate() {
            for b in &grains[i + 1..] {
                for dy in [-1.2e-3, 0.0, 1.2e-3] {
                    let d =
                        (a.center_m[0] - b.center_m[0]).hypot(a.center_m[1] - b.center_m[1] - dy);
                    gap = gap.min(d - a.radius_m - b.radius_m);
                }
            }
        }
        (porosity, gap)
    }

    #[test]
    fn a_number_beyond_the_references_spread_is_marked() {
        let s = screen(
            "duration_s = 1.0\n\
             [[variant]]\nname = \"as-is\"\ncases = [1, 2, 3, 4, 5, 6, 7, 8]\n\
             [[variant]]\nname = \"other\"\ncases = [3]\n",
        )
        .unwrap();
        // Cases 3 and 4 differ by 1 % in mass: the spread of case 3.
        let reference = paper_like();
        let mut within = reference[2].clone();
        paper::tests::set_mass(&mut within, 2.01e-9);
        let mut beyond = within.clone();
        paper::tests::set_mass(&mut beyond, 2.2e-9);
        let md = |v: &CaseSummary| markdown(&s, &[reference.clone(), vec![v.clone()]]);
        // The headline row (the first "| other | 3 |" is the variant's line in the list).
        let row = |m: &str| {
            m.lines()
                .filter(|l| l.starts_with("| other | 3 |"))
                .nth(1)
                .unwrap()
                .to_owned()
        };
        assert!(!row(&md(&within)).contains('*'), "{}", md(&within));
        assert!(row(&md(&beyond)).contains("(9.5 % *)"), "{}", md(&beyond));
        assert_eq!(
            moved(Quantity::FinalMass, &beyond, &reference).map(|m| m.1),
            Some(true)
        );
        // A pair one agglomerate apart where the reference has none allows one, not a variant's
        // 22 (the mean of 0 and 22 times the pair's 200 % would allow 22).
        let mut sparse = reference.clone();
        sparse[2].agglomerates = 0;
        sparse[3].agglomerates = 1;
        let mut many = sparse[2].clone();
        many.agglomerates = 22;
        assert_eq!(
            moved(Quantity::Agglomerates, &many, &sparse).map(|m| m.1),
            Some(true)
        );
        many.agglomerates = 1;
        assert_eq!(
            moved(Quantity::Agglomerates, &many, &sparse).map(|m| m.1),
            Some(false)
        );
        // The variant ran only case 3: the findings it cannot judge alone are left out.
        let findings = md(&beyond);
        let line = findings.lines().last().unwrap();
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        assert_eq!(
            cells[1..8],
            ["other", "-", "-", "-", "-", "-", "-"],
            "{line}"
        );
        // The reference's own row judges every finding.
        let own = findings
            .lines()
            .rfind(|l| l.starts_with("| as-is |"))
            .unwrap();
        assert_eq!(own.matches("reproduced (").count(), 6, "{own}");
        let csv = csv(&s, &[reference.clone(), vec![beyond]]);
        let row = csv.lines().find(|l| l.starts_with("other,3,")).unwrap();
        assert!(row.ends_with(",1,0e0,0,0e0,0"), "{row}");
    }
}
