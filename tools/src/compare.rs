//! Two reproductions of the paper's cases side by side (`paper-compare`): a speed-for-accuracy
//! profile (docs/TRADEOFFS.md, "Profiles") against the paper's own settings, each a folder as
//! `scripts/reproduce-paper` writes it (`caseN/summary.json`, `caseN/run.json`,
//! `caseN/dem_timeseries.csv`), or the small copy [`keep`] makes of one.
//!
//! What must hold for the candidate to stand in for the reference:
//! - every finding of the report ([`paper::findings`]) gets the same verdict from both, both
//!   judged against the reference's run-to-run spread ([`paper::findings_with_spread`]: the
//!   scatter is the physics', measured once, and a candidate need not run replicates);
//! - each case's headline numbers, the mass in model at the end, the particles deposited on the
//!   grains and the agglomerates (both the mean of the last 0.1 s, [`HEADLINE`]), lie where
//!   one more run of the reference's settings with another insertion seed would lie 95 times
//!   in 100 ([`CONFIDENCE`]): within the prediction interval of the reference's runs of the
//!   case's replicate group ([`paper::replicate_groups`]: cases 3/4 and 6/7 differ only in
//!   their insertion seed, and cases 1, 2, 3, 5, 6 and 8 have seed replicates, `caseN-seedS/`,
//!   where the reference ran them). Over n runs with mean m and standard deviation s the
//!   interval is m +- t s sqrt(1 + 1/n), t Student's 97.5 % quantile with n - 1 degrees of
//!   freedom ([`prediction_interval`]): the difference of a new run from the mean has the
//!   variance s^2 (1 + 1/n). A count is allowed at least one (particle or agglomerate), the
//!   mass at least one particle's mass (the cases are monodisperse): with no spread at all,
//!   one more or one fewer is the smallest difference two runs can show. A profile whose error
//!   hides in the scatter a new seed causes changes nothing a user could read from a run;
//! - and no more checks fall outside than chance alone puts there one time in twenty or more
//!   ([`Comparison::chance_of_as_many_outside`]): at 95 % each, a candidate that differs from
//!   the reference only by its seed has each of the 24 checks outside with chance 5 %, and at
//!   least one of them outside with chance 1 - 0.95^24 = 71 %, so "every check within" would
//!   fail most such candidates. The count outside is binomial: up to 3 of 24 is as likely as
//!   one time in nine, 4 of 24 one time in 34.
//!
//! The rule applied to the reference's own seeds ([`seed_calibration`], each run against the
//! others of its group) measures what the 95 % claims: on the paper settings 1 of 63 checks is
//! outside (docs/TRADEOFFS.md, "The tolerance: where one more seed lies").
//!
//! The mass-in-model series are compared too (largest difference over the run, as a fraction
//! of the reference's largest mass), for the reader; they decide nothing.

use crate::figures::{self, MassSeries};
use crate::paper::{
    self, percent, relative_difference, CaseSummary, PaperError, Quantity, Table, Verdict,
};
use engine_kit::csv::DEM_TIMESERIES_COMMON;
use statrs::distribution::{Binomial, ContinuousCDF, DiscreteCDF, StudentsT};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The headline numbers of each case the comparison holds to the seeds' prediction interval. The
/// deposits and the agglomerates are the means of the last 0.1 s: at one instant each is one
/// sample of a count that changes every output step (the deposits of cases 6-8: 1-13 over
/// 0.9-1 s, a standard deviation of 1.5-2 around 6, as passing particles touch and leave the
/// grains; case 2's agglomerates: 20-32, 1.8-2.8, as pairs form and part), so the final
/// sample of one run says little of another's.
pub const HEADLINE: [Quantity; 3] = [
    Quantity::FinalMass,
    Quantity::DepositedMean,
    Quantity::AgglomeratesMean,
];

/// How often one more run of the reference's settings with another seed lies within a check's
/// tolerance, and the chance below which a count of checks outside is not chance's.
pub const CONFIDENCE: f64 = 0.95;

/// Relative rounding a difference may carry and still equal its allowance ([`Check::within`]).
const ROUNDING: f64 = 1e-9;

/// The columns of `dem_timeseries.csv` a kept copy holds: the first eight every DEM engine
/// writes, time to the largest agglomerate.
pub const KEPT_COLUMNS: &[&str] = DEM_TIMESERIES_COMMON.split_at(8).0;

/// The fields of `run.json` a kept copy holds.
const KEPT_RUN_FIELDS: [&str; 5] = [
    "wall_time_s",
    "engine_cpu_s",
    "exit_status",
    "duration_s",
    "profile",
];

/// The paper's cases.
const CASES: std::ops::RangeInclusive<u32> = 1..=8;

/// One case of a reproduction.
#[derive(Debug, Clone)]
pub struct CaseRun {
    pub summary: CaseSummary,
    /// CPU seconds of both engines (run.json `engine_cpu_s`), when recorded.
    pub engine_cpu_s: Option<f64>,
    /// Mass in model against time, (s, kg).
    pub mass_series: Vec<(f64, f64)>,
}

/// The cases of one reproduction folder.
#[derive(Debug, Clone)]
pub struct CaseSet {
    pub dir: PathBuf,
    pub cases: Vec<CaseRun>,
}

fn read_error(path: &Path, message: impl std::fmt::Display) -> PaperError {
    PaperError::Read {
        path: path.display().to_string(),
        message: message.to_string(),
    }
}

fn write_error(path: &Path, source: std::io::Error) -> PaperError {
    PaperError::Write {
        path: path.display().to_string(),
        source,
    }
}

fn need<'a>(t: &'a Table, name: &str, path: &Path) -> Result<&'a [f64], PaperError> {
    t.column(name)
        .ok_or_else(|| read_error(path, format!("no column '{name}'")))
}

fn read_run_json(case_dir: &Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(case_dir.join("run.json")).ok()?;
    serde_json::from_str(&text).ok()
}

impl CaseSet {
    /// Reads every `dir/caseN/` (and seed replicate `dir/caseN-seedS/`) that has a
    /// `summary.json` (scripts/reproduce-paper writes it once the case is over). An error when
    /// there is no case.
    pub fn read(dir: &Path) -> Result<CaseSet, PaperError> {
        let mut cases = Vec::new();
        for n in paper::with_seed_replicates(&CASES.collect::<Vec<_>>()) {
            let case_dir = dir.join(paper::case_folder(n));
            let summary_path = case_dir.join("summary.json");
            let Ok(text) = std::fs::read_to_string(&summary_path) else {
                continue;
            };
            let mut summary: CaseSummary =
                serde_json::from_str(&text).map_err(|e| read_error(&summary_path, e))?;
            // The folder names the case: summaries written before seeds 2 and 3 joined seed 4
            // numbered `caseN-seed4` 100 + N, not 400 + N.
            summary.case = n;
            let engine_cpu_s =
                read_run_json(&case_dir).and_then(|v| v.get("engine_cpu_s")?.as_f64());
            let ts_path = case_dir.join("dem_timeseries.csv");
            let ts = Table::read(&ts_path)?;
            let time = need(&ts, "time_s", &ts_path)?;
            let mass = need(&ts, "mass_in_model_kg", &ts_path)?;
            cases.push(CaseRun {
                summary,
                engine_cpu_s,
                mass_series: time.iter().copied().zip(mass.iter().copied()).collect(),
            });
        }
        if cases.is_empty() {
            return Err(read_error(
                dir,
                "no caseN/summary.json (run scripts/reproduce-paper, or paper-report on it, first)",
            ));
        }
        Ok(CaseSet {
            dir: dir.to_owned(),
            cases,
        })
    }

    pub fn summaries(&self) -> Vec<CaseSummary> {
        self.cases.iter().map(|c| c.summary.clone()).collect()
    }

    pub fn case(&self, n: u32) -> Option<&CaseRun> {
        self.cases.iter().find(|c| c.summary.case == n)
    }

    /// The folder's last component ("paper", "fast"), its name in the tables.
    pub fn name(&self) -> String {
        self.dir.file_name().map_or_else(
            || self.dir.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        )
    }
}

/// Writes the small copy of a reproduction that the comparison can be redone from:
/// `out/caseN/summary.json` as it is, `out/caseN/run.json` with the run's times, status and
/// profile only, and `out/caseN/dem_timeseries.csv` with [`KEPT_COLUMNS`], one row per
/// `every_s` of simulated time (the first row at or after each multiple) and the last row.
pub fn keep(set: &CaseSet, out: &Path, every_s: f64) -> Result<(), PaperError> {
    let write =
        |path: &Path, text: &str| std::fs::write(path, text).map_err(|e| write_error(path, e));
    for case in &set.cases {
        let n = case.summary.case;
        let from = set.dir.join(paper::case_folder(n));
        let to = out.join(paper::case_folder(n));
        std::fs::create_dir_all(&to).map_err(|e| write_error(&to, e))?;
        let summary_path = from.join("summary.json");
        let summary =
            std::fs::read_to_string(&summary_path).map_err(|e| read_error(&summary_path, e))?;
        write(&to.join("summary.json"), &summary)?;
        let run = read_run_json(&from).unwrap_or_default();
        let kept: serde_json::Map<String, serde_json::Value> = KEPT_RUN_FIELDS
            .iter()
            .filter_map(|k| Some((k.to_string(), run.get(*k)?.clone())))
            .collect();
        let json = serde_json::to_string_pretty(&kept).expect("plain JSON") + "\n";
        write(&to.join("run.json"), &json)?;
        let ts_path = from.join("dem_timeseries.csv");
        let ts = Table::read(&ts_path)?;
        let columns = KEPT_COLUMNS
            .iter()
            .map(|c| need(&ts, c, &ts_path))
            .collect::<Result<Vec<_>, _>>()?;
        let mut csv = KEPT_COLUMNS.join(",") + "\n";
        for i in downsample(columns[0], every_s) {
            let row: Vec<String> = columns.iter().map(|c| c[i].to_string()).collect();
            csv += &(row.join(",") + "\n");
        }
        write(&to.join("dem_timeseries.csv"), &csv)?;
    }
    Ok(())
}

/// Indices of the first row at or after each multiple of `every_s`, and of the last row.
pub fn downsample(time_s: &[f64], every_s: f64) -> Vec<usize> {
    // A sample a rounding error short of its multiple counts as on it.
    let slack = 1e-9;
    let mut rows = Vec::new();
    let mut next = 0.0;
    for (i, &t) in time_s.iter().enumerate() {
        if t >= next - slack * every_s {
            rows.push(i);
            next = ((t / every_s + slack).floor() + 1.0) * every_s;
        }
    }
    if let Some(last) = time_s.len().checked_sub(1) {
        if rows.last() != Some(&last) {
            rows.push(last);
        }
    }
    rows
}

/// How one headline number of one case compares.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    pub case: u32,
    pub quantity: Quantity,
    /// The mean of the reference's runs of the case's replicate group (the case's own value
    /// when it has no other run).
    pub reference: f64,
    pub candidate: f64,
    /// The largest difference from `reference` allowed, in the quantity's unit, and where it
    /// comes from; an error says why there is none (the case was run once).
    pub allowed: Result<(f64, String), String>,
    /// The reference's runs `reference` is the mean of.
    pub runs: usize,
    /// The difference over s sqrt(1 + 1/n), Student's t with n - 1 degrees of freedom for a
    /// candidate that differs only by its seed; `None` with fewer than two runs, or when they
    /// all agree.
    pub t: Option<f64>,
}

impl Check {
    /// Within the tolerance, outside it, or unknown with the reason. A difference of exactly
    /// the allowed amount is within it, to the rounding of the numbers it is made from: one
    /// particle fewer is the difference of two masses in model (sums of hundreds of particles'
    /// masses), the resolution the mass over the particles.
    pub fn within(&self) -> Result<bool, String> {
        let (allowed, _) = self.allowed.clone()?;
        Ok((self.candidate - self.reference).abs() <= allowed * (1.0 + ROUNDING))
    }
}

/// Whether two verdicts are the same verdict (a "cannot tell" for whatever reason).
pub fn same_verdict(a: &Verdict, b: &Verdict) -> bool {
    std::mem::discriminant(a) == std::mem::discriminant(b)
}

/// One finding's verdict from either reproduction.
#[derive(Debug, Clone)]
pub struct VerdictPair {
    pub title: &'static str,
    pub reference: Verdict,
    pub candidate: Verdict,
}

/// Cost and series of one case both ran: [reference, candidate].
#[derive(Debug, Clone, PartialEq)]
pub struct CaseCost {
    pub case: u32,
    pub wall_s: [Option<f64>; 2],
    pub cpu_s: [Option<f64>; 2],
    /// Largest |difference| of the mass-in-model series over the reference's largest mass.
    pub series_deviation: Option<f64>,
}

/// The whole comparison.
#[derive(Debug, Clone)]
pub struct Comparison {
    pub names: [String; 2],
    pub verdicts: Vec<VerdictPair>,
    pub checks: Vec<Check>,
    pub costs: Vec<CaseCost>,
    /// Cases only one of the two has.
    pub unpaired: Vec<u32>,
    /// The same rule on the reference's own seeds.
    pub calibration: SeedCalibration,
}

impl Comparison {
    pub fn verdicts_unchanged(&self) -> bool {
        self.verdicts
            .iter()
            .all(|v| same_verdict(&v.reference, &v.candidate))
    }

    /// Every check within its tolerance (an unknown tolerance is not within).
    pub fn all_within(&self) -> bool {
        self.checks.iter().all(|c| c.within() == Ok(true))
    }

    /// The checks outside their tolerance, as (case, quantity).
    pub fn outside_checks(&self) -> Vec<(u32, Quantity)> {
        self.checks
            .iter()
            .filter(|c| c.within() == Ok(false))
            .map(|c| (c.case, c.quantity))
            .collect()
    }

    /// How many checks are outside their tolerance.
    pub fn outside(&self) -> usize {
        self.outside_checks().len()
    }

    /// The chance that a candidate differing from the reference only by its seeds has at
    /// least as many checks outside as this one: binomial, each check outside with chance
    /// 1 - [`CONFIDENCE`].
    pub fn chance_of_as_many_outside(&self) -> f64 {
        chance_of_at_least(self.outside(), self.checks.len())
    }

    /// The headline numbers stand in (module doc): every tolerance known, and no more checks
    /// outside than chance gives with [`CONFIDENCE`]'s complement or more.
    pub fn headline_within_chance(&self) -> bool {
        self.checks.iter().all(|c| c.within().is_ok())
            && self.chance_of_as_many_outside() >= 1.0 - CONFIDENCE
    }

    /// Reference over candidate, summed over the cases both ran: how many times cheaper the
    /// candidate is in wall time and in engine CPU time (`None` when a case lacks the time).
    pub fn speedups(&self) -> [Option<f64>; 2] {
        let ratio = |pick: fn(&CaseCost) -> [Option<f64>; 2]| {
            let [r, k] = self.costs.iter().try_fold([0.0, 0.0], |acc, c| {
                let [r, k] = pick(c);
                Some([acc[0] + r?, acc[1] + k?])
            })?;
            Some(r / k)
        };
        [ratio(|c| c.wall_s), ratio(|c| c.cpu_s)]
    }
}

/// The largest difference of `candidate`'s series from `reference`'s (linear in time between
/// its samples), at the reference's samples within the candidate's time span, over the
/// reference's largest value.
pub fn series_deviation(reference: &[(f64, f64)], candidate: &[(f64, f64)]) -> Option<f64> {
    let scale = reference.iter().map(|p| p.1.abs()).fold(0.0, f64::max);
    let end = candidate.last()?.0;
    if scale <= 0.0 {
        return None;
    }
    let at = |t: f64| -> f64 {
        let k = candidate.partition_point(|p| p.0 < t);
        match (k.checked_sub(1).map(|j| candidate[j]), candidate.get(k)) {
            (Some(a), Some(b)) if b.0 > a.0 => a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0),
            (_, Some(b)) => b.1,
            (Some(a), None) => a.1,
            (None, None) => unreachable!("the candidate series is not empty"),
        }
    };
    reference
        .iter()
        .filter(|p| p.0 <= end)
        .map(|&(t, m)| (at(t) - m).abs() / scale)
        .reduce(f64::max)
}

/// Where one more run of settings whose runs gave `values` lies with [`CONFIDENCE`]: their
/// mean, and the half-width t s sqrt(1 + 1/n) of the prediction interval around it (module
/// doc), with s their standard deviation and n their number; `None` with fewer than two.
pub fn prediction_interval(values: &[f64]) -> Option<(f64, f64)> {
    let n = values.len();
    if n < 2 {
        return None;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let sd = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
    Some((mean, t_quantile(n) * sd * (1.0 + 1.0 / n as f64).sqrt()))
}

/// Student's two-sided [`CONFIDENCE`] quantile for a prediction from `n` runs (n - 1 degrees
/// of freedom, n >= 2): 12.71 for two runs, 4.30 for three, 3.18 for four.
fn t_quantile(n: usize) -> f64 {
    StudentsT::new(0.0, 1.0, (n - 1) as f64)
        .expect("one degree of freedom or more")
        .inverse_cdf(0.5 + 0.5 * CONFIDENCE)
}

/// The chance of `outside` or more of `checks` outside when each is with 1 - [`CONFIDENCE`].
pub fn chance_of_at_least(outside: usize, checks: usize) -> f64 {
    match outside.checked_sub(1) {
        None => 1.0,
        Some(k) => Binomial::new(1.0 - CONFIDENCE, checks as u64)
            .expect("a probability in [0, 1]")
            .sf(k as u64),
    }
}

/// The smallest difference two runs of `case` can show in `q`: one particle for a count, one
/// particle's mass for the mass (the cases are monodisperse); `None` for the mass of an empty
/// domain.
pub fn resolution(q: Quantity, case: &CaseSummary) -> Option<f64> {
    match q {
        Quantity::FinalMass | Quantity::EquilibriumMass => (case.final_particles_in_domain > 0)
            .then(|| case.final_mass_in_model_kg / case.final_particles_in_domain as f64),
        _ => Some(1.0),
    }
}

/// A headline check of case `case`'s `candidate` value against `values`, the reference's runs
/// of its replicate group (module doc), `own` the case's own reference value.
fn check(
    case: &CaseSummary,
    quantity: Quantity,
    values: &[f64],
    own: f64,
    candidate: f64,
    reference_name: &str,
) -> Check {
    let resolution = resolution(quantity, case);
    let Some((mean, half)) = prediction_interval(values) else {
        return Check {
            case: case.case,
            quantity,
            reference: own,
            candidate,
            allowed: Err(format!(
                "case {} has one run in `{reference_name}`: run its seed replicates \
                 (reproduce-paper --replicates)",
                paper::case_label(case.case)
            )),
            runs: values.len(),
            t: None,
        };
    };
    let n = values.len();
    let from = format!("{:.0} % of another seed, {n} runs", 100.0 * CONFIDENCE);
    let allowed = match resolution {
        Some(r) if half < r => (r, format!("resolution; {from}")),
        _ => (half, from),
    };
    let sd_new = half / t_quantile(n);
    Check {
        case: case.case,
        quantity,
        reference: mean,
        candidate,
        allowed: Ok(allowed),
        runs: n,
        t: (sd_new > 0.0 && (candidate - mean).is_finite())
            .then(|| (candidate - mean).abs() / sd_new),
    }
}

/// Compares `candidate` with `reference` (module doc).
pub fn compare(reference: &CaseSet, candidate: &CaseSet) -> Comparison {
    let ref_summaries = reference.summaries();
    let verdicts = paper::findings(&ref_summaries)
        .into_iter()
        .zip(paper::findings_with_spread(
            &candidate.summaries(),
            &ref_summaries,
        ))
        .map(|(r, c)| VerdictPair {
            title: r.title,
            reference: r.verdict,
            candidate: c.verdict,
        })
        .collect();
    let mut checks = Vec::new();
    let mut costs = Vec::new();
    let mut unpaired = Vec::new();
    for n in CASES {
        let (r, c) = match (reference.case(n), candidate.case(n)) {
            (Some(r), Some(c)) => (r, c),
            (None, None) => continue,
            _ => {
                unpaired.push(n);
                continue;
            }
        };
        let reference_name = reference.name();
        for q in HEADLINE {
            // A summary written before the deposits' window mean has none: not judged.
            let (x, y) = (q.of(&r.summary), q.of(&c.summary));
            checks.push(match (x, y) {
                (Some(x), Some(y)) => check(
                    &r.summary,
                    q,
                    &paper::group_values(&ref_summaries, q, n),
                    x,
                    y,
                    &reference_name,
                ),
                _ => Check {
                    case: n,
                    quantity: q,
                    reference: x.unwrap_or(f64::NAN),
                    candidate: y.unwrap_or(f64::NAN),
                    allowed: Err(format!(
                        "no {} in a summary.json: rerun paper-report on both folders",
                        q.name()
                    )),
                    runs: 0,
                    t: None,
                },
            });
        }
        costs.push(CaseCost {
            case: n,
            wall_s: [r.summary.wall_time_s, c.summary.wall_time_s],
            cpu_s: [r.engine_cpu_s, c.engine_cpu_s],
            series_deviation: series_deviation(&r.mass_series, &c.mass_series),
        });
    }
    Comparison {
        names: [reference.name(), candidate.name()],
        verdicts,
        checks,
        costs,
        unpaired,
        calibration: seed_calibration(reference),
    }
}

/// The rule on the reference's own seeds: how often the paper settings with another insertion
/// seed would fail it.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedCalibration {
    /// Headline checks made: each run of a replicate group of three or more against the
    /// others of its group, each headline quantity they all have.
    pub checks: usize,
    /// Of those, outside the tolerance.
    pub outside: usize,
}

/// Each run of a replicate group of three or more runs taken in turn as the candidate against
/// the other runs of its group, held to the tolerance [`compare`] sets (their prediction
/// interval, at least the resolution): what the rule does with a candidate that differs from
/// the reference only by chance. A group of three leaves two runs, a prediction from one
/// degree of freedom.
pub fn seed_calibration(reference: &CaseSet) -> SeedCalibration {
    let summaries = reference.summaries();
    let get = |n: u32| summaries.iter().find(|s| s.case == n);
    let mut out = SeedCalibration {
        checks: 0,
        outside: 0,
    };
    for group in paper::replicate_groups() {
        let runs: Vec<&CaseSummary> = group.iter().filter_map(|&n| get(n)).collect();
        if runs.len() < 3 {
            continue;
        }
        for candidate in &runs {
            let others: Vec<&CaseSummary> = runs
                .iter()
                .filter(|r| r.case != candidate.case)
                .copied()
                .collect();
            for q in HEADLINE {
                let values: Option<Vec<f64>> = others.iter().map(|r| q.of(r)).collect();
                let (Some(values), Some(y)) = (values, q.of(candidate)) else {
                    continue;
                };
                let check = check(others[0], q, &values, values[0], y, &reference.name());
                out.checks += 1;
                out.outside += usize::from(check.within() != Ok(true));
            }
        }
    }
    out
}

fn verdict_text(v: &Verdict) -> String {
    match v {
        Verdict::Reproduced => "reproduced".to_owned(),
        Verdict::NotReproduced => "not reproduced".to_owned(),
        Verdict::CannotTell(why) => format!("cannot tell ({why})"),
    }
}

fn value_text(q: Quantity, v: f64) -> String {
    if v.is_nan() {
        return "-".to_owned();
    }
    match q {
        Quantity::FinalMass | Quantity::EquilibriumMass => format!("{:.4} ug", v * 1e9),
        Quantity::DepositedMean | Quantity::AgglomeratesMean => format!("{v:.2}"),
        _ => format!("{v}"),
    }
}

fn seconds(s: Option<f64>) -> String {
    s.map_or("-".to_owned(), |s| format!("{s:.0}"))
}

fn yes_no(b: bool) -> &'static str {
    if b {
        "yes"
    } else {
        "**no**"
    }
}

/// The comparison as markdown: the verdicts, the headline checks, the cost.
pub fn markdown(c: &Comparison) -> String {
    let [rn, cn] = &c.names;
    let mut r = String::new();
    let _ = writeln!(
        r,
        "# `{cn}` against `{rn}`: the paper's cases side by side\n"
    );
    let _ = writeln!(
        r,
        "Written by `paper-compare` (the rule: tools/src/compare.rs, module doc). Verdicts \
         unchanged: **{}**. Headline numbers within what another seed gives: **{}** ({} of {} \
         checks outside; as many or more by chance alone: {}).\n",
        yes_no(c.verdicts_unchanged()).trim_matches('*'),
        yes_no(c.headline_within_chance()).trim_matches('*'),
        c.outside(),
        c.checks.len(),
        percent(c.chance_of_as_many_outside())
    );
    if !c.unpaired.is_empty() {
        let list: Vec<String> = c.unpaired.iter().map(u32::to_string).collect();
        let _ = writeln!(
            r,
            "Run by only one of the two (left out): case {}.\n",
            list.join(", ")
        );
    }
    let _ = writeln!(r, "## The findings\n");
    let _ = writeln!(r, "| finding | `{rn}` | `{cn}` | same |");
    let _ = writeln!(r, "|---|---|---|---|");
    for v in &c.verdicts {
        let _ = writeln!(
            r,
            "| {} | {} | {} | {} |",
            v.title,
            verdict_text(&v.reference),
            verdict_text(&v.candidate),
            yes_no(same_verdict(&v.reference, &v.candidate))
        );
    }
    let _ = writeln!(r, "\n## Headline numbers at the end\n");
    let _ = writeln!(
        r,
        "`{rn}`: the mean of its runs of the case's replicate group (their number in \
         brackets). Allowed: where one more run of `{rn}` with another seed lies 95 times in \
         100, t s sqrt(1 + 1/n) from the mean (n runs, standard deviation s, t Student's \
         97.5 % quantile with n - 1 degrees of freedom: 12.71, 4.30, 3.18 for two, three, four \
         runs), at least the resolution: 1 for a count, one particle's mass for the mass. t: \
         the difference over s sqrt(1 + 1/n), for reading. A check outside is what another \
         seed gives one time in twenty; the comparison asks that no more be outside than \
         chance gives one time in twenty or more.\n"
    );
    let _ = writeln!(
        r,
        "| case | quantity | `{rn}` | `{cn}` | difference | allowed | within | t |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|");
    for k in &c.checks {
        let (allowed, within) = match &k.allowed {
            Ok((a, from)) => (
                format!("{} ({from})", value_text(k.quantity, *a)),
                yes_no(k.within() == Ok(true)).to_owned(),
            ),
            Err(why) => (format!("- ({why})"), "cannot tell".to_owned()),
        };
        let t = k.t.map_or("-".to_owned(), |t| format!("{t:.1}"));
        let runs = match k.runs {
            0 | 1 => String::new(),
            n => format!(" ({n})"),
        };
        let _ = writeln!(
            r,
            "| {} | {} | {}{runs} | {} | {} ({}) | {allowed} | {within} | {t} |",
            k.case,
            k.quantity.name(),
            value_text(k.quantity, k.reference),
            value_text(k.quantity, k.candidate),
            value_text(k.quantity, (k.candidate - k.reference).abs()),
            percent(relative_difference(k.reference, k.candidate)),
        );
    }
    let SeedCalibration { checks, outside } = c.calibration;
    let _ = writeln!(
        r,
        "\nThe same rule on `{rn}`'s own seeds: each run of a replicate group of three or more \
         taken as the candidate against the other runs of its group is outside in \
         **{outside} of {checks}** checks ({}; the rule claims 5 %).",
        percent(outside as f64 / checks.max(1) as f64)
    );
    let _ = writeln!(r, "\n## Cost, and the mass-in-model series\n");
    let _ = writeln!(
        r,
        "Wall and engine CPU time from each case's run.json. Series: the largest difference of \
         the mass in model over the run, over `{rn}`'s largest mass.\n"
    );
    let _ = writeln!(
        r,
        "| case | wall `{rn}` (s) | wall `{cn}` (s) | CPU `{rn}` (s) | CPU `{cn}` (s) | CPU ratio | series |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|");
    for k in &c.costs {
        let ratio = match k.cpu_s {
            [Some(a), Some(b)] => format!("{:.2}x", a / b),
            _ => "-".to_owned(),
        };
        let _ = writeln!(
            r,
            "| {} | {} | {} | {} | {} | {ratio} | {} |",
            k.case,
            seconds(k.wall_s[0]),
            seconds(k.wall_s[1]),
            seconds(k.cpu_s[0]),
            seconds(k.cpu_s[1]),
            k.series_deviation.map_or("-".to_owned(), percent)
        );
    }
    let [wall, cpu] = c.speedups();
    let ratio = |x: Option<f64>| x.map_or("-".to_owned(), |x| format!("{x:.2}x"));
    let _ = writeln!(
        r,
        "\nAll these cases together: `{cn}` is {} cheaper than `{rn}` in wall time and {} in \
         engine CPU time.",
        ratio(wall),
        ratio(cpu)
    );
    r
}

/// One panel per case both ran: the two reproductions' mass in model against time.
pub fn write_figure(
    path: &Path,
    reference: &CaseSet,
    candidate: &CaseSet,
) -> Result<(), PaperError> {
    let panels: Vec<(String, Vec<MassSeries>)> = CASES
        .filter_map(|n| {
            let (r, c) = (reference.case(n)?, candidate.case(n)?);
            let line = |set: &CaseSet, run: &CaseRun| MassSeries {
                label: set.name(),
                points: run.mass_series.clone(),
            };
            Some((
                format!("case {n}"),
                vec![line(reference, r), line(candidate, c)],
            ))
        })
        .collect();
    figures::write_mass_panels(path, &panels)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downsample_keeps_one_row_per_interval_and_the_last() {
        let t: Vec<f64> = (0..=25).map(|k| k as f64 * 1e-3).collect();
        assert_eq!(downsample(&t, 1e-2), vec![0, 10, 20, 25]);
        // 0.1 written as 0.09999999999999999 still counts as the 0.1 sample.
        let t = [0.0, 0.049, 0.09999999999999999, 0.15, 0.2];
        assert_eq!(downsample(&t, 0.1), vec![0, 2, 4]);
        assert!(downsample(&[], 0.1).is_empty());
    }

    #[test]
    fn series_deviation_interpolates_the_candidate() {
        let reference = [(0.0, 0.0), (1.0, 2.0), (2.0, 4.0)];
        // The same line sampled elsewhere: no deviation.
        let same = [(0.0, 0.0), (0.5, 1.0), (2.0, 4.0)];
        assert!(series_deviation(&reference, &same).unwrap() < 1e-15);
        // Offset by 0.4 everywhere: 0.4 / 4 = 10 %.
        let off = [(0.0, 0.4), (2.0, 4.4)];
        assert!((series_deviation(&reference, &off).unwrap() - 0.1).abs() < 1e-12);
        // A candidate that stops at 1 s is compared up to 1 s only: |3 - 2| / 4.
        let short = [(0.0, 0.0), (1.0, 3.0)];
        assert!((series_deviation(&reference, &short).unwrap() - 0.25).abs() < 1e-12);
    }

    #[test]
    fn verdicts_compare_by_kind() {
        assert!(same_verdict(
            &Verdict::CannotTell("a".into()),
            &Verdict::CannotTell("b".into())
        ));
        assert!(!same_verdict(&Verdict::Reproduced, &Verdict::NotReproduced));
    }

    fn set(name: &str, summaries: Vec<CaseSummary>) -> CaseSet {
        CaseSet {
            dir: PathBuf::from("results").join(name),
            cases: summaries
                .into_iter()
                .map(|s| CaseRun {
                    engine_cpu_s: s.wall_time_s,
                    mass_series: vec![(0.0, 0.0), (1.0, s.final_mass_in_model_kg)],
                    summary: s,
                })
                .collect(),
        }
    }

    /// The paper-like summaries with a seed-4 replicate of cases 1, 2, 5 and 8 equal to the
    /// case: every case has a replicate group of two (cases 3/4 differ by 1 % in mass, 6/7 by
    /// 2 %, the others not at all).
    fn seeded() -> Vec<CaseSummary> {
        let mut s = paper::tests::paper_like();
        for n in [1, 2, 5, 8] {
            let mut r = s[n as usize - 1].clone();
            r.case = paper::seed_replicate_number(n, 4);
            s.push(r);
        }
        s
    }

    /// Student's 97.5 % quantiles from the published table (1, 2, 3 degrees of freedom: 12.706,
    /// 4.303, 3.182): seeds 30, 32, 34 give 32 +- 4.303 x 2 x sqrt(4/3) = 9.937; one run gives
    /// none.
    #[test]
    fn the_prediction_interval_is_students() {
        let (mean, half) = prediction_interval(&[30.0, 32.0, 34.0]).unwrap();
        assert_eq!(mean, 32.0);
        assert!(
            (half - 4.303 * 2.0 * (4.0f64 / 3.0).sqrt()).abs() < 1e-3,
            "{half}"
        );
        let (_, half) = prediction_interval(&[1.0, 3.0]).unwrap();
        assert!(
            (half - 12.706 * 2f64.sqrt() * 1.5f64.sqrt()).abs() < 1e-3,
            "{half}"
        );
        assert!((t_quantile(4) - 3.182).abs() < 1e-3);
        assert_eq!(prediction_interval(&[5.0]), None);
    }

    /// The binomial chance of k or more of 24 checks outside at 5 % each: 1 for none,
    /// 1 - 0.95^24 for one, and for four 1 minus the first four terms.
    #[test]
    fn the_chance_of_as_many_outside_is_binomial() {
        assert_eq!(chance_of_at_least(0, 24), 1.0);
        assert!((chance_of_at_least(1, 24) - (1.0 - 0.95f64.powi(24))).abs() < 1e-12);
        let term = |k: i32| {
            let choose = (0..k).fold(1.0, |c, i| c * f64::from(24 - i) / f64::from(i + 1));
            choose * 0.05f64.powi(k) * 0.95f64.powi(24 - k)
        };
        let four = 1.0 - (0..4).map(term).sum::<f64>();
        assert!((chance_of_at_least(4, 24) - four).abs() < 1e-12);
        assert!(chance_of_at_least(3, 24) > 0.05 && four < 0.05, "{four}");
    }

    /// Against the seeded summaries: a candidate half a percent off in mass and one
    /// agglomerate off stands in; one that loses 3 % of case 1's mass, or has two more
    /// deposits or agglomerates where the seeds agree, is outside that check, and within what
    /// chance gives; four such checks are not.
    #[test]
    fn a_candidate_inside_the_seeds_interval_stands_in_and_one_far_outside_does_not() {
        let reference = set("paper", seeded());
        let mut close = paper::tests::paper_like();
        paper::tests::set_mass(&mut close[0], 5e-9 * 1.005);
        close[1].agglomerates_mean_last_window = Some(4.0);
        for s in &mut close {
            s.wall_time_s = Some(30.0);
        }
        let c = compare(&reference, &set("fast", close.clone()));
        assert!(c.verdicts_unchanged());
        assert!(
            c.all_within() && c.headline_within_chance(),
            "{}",
            markdown(&c)
        );
        assert_eq!(c.checks.len(), 8 * HEADLINE.len());
        // 60 s each against 30 s each.
        assert_eq!(c.speedups(), [Some(2.0), Some(2.0)]);
        let text = markdown(&c);
        assert!(text.contains("Verdicts unchanged: **yes**"), "{text}");
        assert!(text.contains("(0 of 24 checks outside"), "{text}");
        assert!(text.contains("2.00x cheaper"), "{text}");

        // Case 1's seeds agree: 3 % of its mass is three particles, beyond the one allowed.
        let mut off = close.clone();
        paper::tests::set_mass(&mut off[0], 5e-9 * 1.03);
        let c = compare(&reference, &set("fast", off.clone()));
        assert!(c.verdicts_unchanged());
        assert_eq!(c.outside_checks(), [(1, Quantity::FinalMass)]);
        assert!(!c.all_within() && c.headline_within_chance());

        // Two more deposits, two more agglomerates where the seeds agree exactly.
        off[4].deposited_mean_last_window = off[4].deposited_mean_last_window.map(|d| d + 2.0);
        off[1].agglomerates_mean_last_window = Some(5.0);
        let c = compare(&reference, &set("fast", off.clone()));
        assert_eq!(
            c.outside_checks(),
            [
                (1, Quantity::FinalMass),
                (2, Quantity::AgglomeratesMean),
                (5, Quantity::DepositedMean)
            ]
        );
        assert!(
            c.headline_within_chance(),
            "3 of 24 is chance one time in nine"
        );
        // A fourth is not.
        off[7].deposited_mean_last_window = Some(3.0);
        let c = compare(&reference, &set("fast", off));
        assert_eq!(c.outside(), 4);
        assert!(!c.headline_within_chance());
        assert!(markdown(&c).contains("Headline numbers within what another seed gives: **no**"));

        // Case 8 with clearly less mass than case 7: a verdict changes.
        let mut flipped = close;
        paper::tests::set_mass(&mut flipped[7], 0.1e-9);
        let c = compare(&reference, &set("fast", flipped));
        assert!(!c.verdicts_unchanged());
        assert!(markdown(&c).contains("| **no** |"));
    }

    /// The candidate's findings are judged against the reference's spread, its seed replicates
    /// included: a candidate that ran no replicates is held to the same scatter.
    #[test]
    fn the_candidates_findings_take_the_references_spread() {
        let mut with_replicate = paper::tests::paper_like();
        let mut r = with_replicate[0].clone();
        r.case = paper::seed_replicate_number(1, 4);
        paper::tests::set_mass(&mut r, 5.5e-9);
        with_replicate.push(r);
        let reference = set("paper", with_replicate);
        let mut candidate = paper::tests::paper_like();
        paper::tests::set_mass(&mut candidate[0], 2.1e-9);
        // By its own spread (cases 3/4, 1 %) case 3's 2e-9 is the least mass of cases 1-3...
        let title = "Case 3: fewer, smaller agglomerates than case 2; least mass of cases 1-3";
        let own = paper::findings(&candidate);
        assert_eq!(
            (own[2].title, &own[2].verdict),
            (title, &Verdict::Reproduced)
        );
        // ...by the reference's (case 1 with its seed replicate, 9.5 %) 4.9 % cannot tell.
        let c = compare(&reference, &set("fast", candidate));
        assert_eq!(c.verdicts[2].reference, Verdict::Reproduced);
        assert!(
            matches!(&c.verdicts[2].candidate, Verdict::CannotTell(why) if why.contains("case 1, seeds 1/4")),
            "{}",
            markdown(&c)
        );
    }

    /// Three runs of case 1 that agree give no check outside; one of them with five more
    /// deposits is outside against the other two (they agree: one count allowed), while
    /// either of those against it and the third is within (12.7 of their standard deviations
    /// of 3.5). Groups of two runs (cases 3/4 and 6/7 here) are left out.
    #[test]
    fn the_seed_calibration_counts_what_chance_alone_puts_outside() {
        let mut summaries = paper::tests::paper_like();
        for seed in [4, 2] {
            let mut r = summaries[0].clone();
            r.case = paper::seed_replicate_number(1, seed);
            summaries.push(r);
        }
        let calibration = |s: &[CaseSummary]| seed_calibration(&set("paper", s.to_vec()));
        assert_eq!(
            calibration(&summaries),
            SeedCalibration {
                checks: 3 * HEADLINE.len(),
                outside: 0
            }
        );
        summaries[8].deposited_mean_last_window = Some(5.0);
        assert_eq!(calibration(&summaries).outside, 1);
    }

    /// t is the difference from the seeds' mean over s sqrt(1 + 1/n): seeds with 30, 32 and
    /// 34 deposits (s = 2) and a candidate 2 x 2 sqrt(4/3) above their mean give t = 2 over
    /// three runs, within 4.303; 10 above is outside (module doc). A case whose runs all agree
    /// has no t.
    #[test]
    fn t_counts_the_difference_in_standard_deviations_of_a_new_seed() {
        let mut summaries = paper::tests::paper_like();
        for (seed, deposits) in [(4, 32.0), (2, 34.0)] {
            let mut r = summaries[0].clone();
            r.case = paper::seed_replicate_number(1, seed);
            r.deposited_mean_last_window = Some(deposits);
            summaries.push(r);
        }
        summaries[0].deposited_mean_last_window = Some(30.0);
        let reference = set("paper", summaries);
        let with_deposits = |d: f64| {
            let mut candidate = paper::tests::paper_like();
            candidate[0].deposited_mean_last_window = Some(d);
            let c = compare(&reference, &set("fast", candidate));
            let get = |q: Quantity| {
                c.checks
                    .iter()
                    .find(|k| k.case == 1 && k.quantity == q)
                    .unwrap()
                    .clone()
            };
            (
                get(Quantity::DepositedMean),
                get(Quantity::AgglomeratesMean),
            )
        };
        let (deposits, agglomerates) = with_deposits(32.0 + 4.0 * (4.0f64 / 3.0).sqrt());
        assert_eq!((deposits.reference, deposits.runs), (32.0, 3));
        assert!((deposits.t.unwrap() - 2.0).abs() < 1e-12, "{deposits:?}");
        assert_eq!(deposits.within(), Ok(true));
        assert_eq!((agglomerates.t, agglomerates.runs), (None, 3));
        assert_eq!(with_deposits(42.0).0.within(), Ok(false));
    }

    /// One particle fewer in the model is within the one-particle resolution, though the
    /// difference of the two masses in model rounds a little above the mass over the
    /// particles (case 2 at 1 s: 967 particles against 966 of the same mass).
    #[test]
    fn one_particle_fewer_is_within_the_resolution() {
        let one = 1.053145633287404e-8 / 967.0;
        let check = |candidate: f64| Check {
            case: 2,
            quantity: Quantity::FinalMass,
            reference: 1.053145633287404e-8,
            candidate,
            allowed: Ok((one, "resolution".to_owned())),
            runs: 3,
            t: None,
        };
        let fewer = check(1.0520565478341595e-8);
        assert!(fewer.reference - fewer.candidate > one);
        assert_eq!(fewer.within(), Ok(true));
        assert_eq!(check(1.053145633287404e-8 - 2.0 * one).within(), Ok(false));
    }

    /// Seeds that agree exactly leave the resolution: one particle's mass (case 1 has 100
    /// particles, 5e-9 kg in all).
    #[test]
    fn with_no_spread_the_mass_is_allowed_one_particle() {
        let reference = set("paper", seeded());
        let mut candidate = paper::tests::paper_like();
        paper::tests::set_mass(&mut candidate[0], 5e-9 + 0.9 * 5e-11);
        let c = compare(&reference, &set("fast", candidate.clone()));
        assert!(c.all_within(), "{}", markdown(&c));
        paper::tests::set_mass(&mut candidate[0], 5e-9 + 1.1 * 5e-11);
        assert!(!compare(&reference, &set("fast", candidate)).all_within());
    }

    /// Without both replicates of a pair there is no spread: the check cannot tell, and does
    /// not pass.
    #[test]
    fn without_replicates_nothing_is_within() {
        let only: Vec<CaseSummary> = paper::tests::paper_like()
            .into_iter()
            .filter(|s| s.case <= 2)
            .collect();
        let c = compare(&set("paper", only.clone()), &set("fast", only));
        assert!(c.checks.iter().all(|k| k.within().is_err()));
        assert!(!c.all_within() && !c.headline_within_chance());
        assert!(markdown(&c).contains("case 1 has one run in `paper`"));
    }

    /// A kept copy reads back as the same comparison: same summaries, same cost, the series
    /// downsampled without changing a straight line.
    #[test]
    fn a_kept_copy_compares_as_the_full_folder() {
        let dir = tempfile::tempdir().unwrap();
        let full = dir.path().join("paper");
        for s in seeded() {
            let case = full.join(paper::case_folder(s.case));
            std::fs::create_dir_all(&case).unwrap();
            std::fs::write(
                case.join("summary.json"),
                serde_json::to_string(&s).unwrap(),
            )
            .unwrap();
            std::fs::write(
                case.join("run.json"),
                r#"{"wall_time_s": 60.0, "engine_cpu_s": 55.5, "timing": {"dem": {}}, "exit_status": "finished"}"#,
            )
            .unwrap();
            let mut csv = KEPT_COLUMNS.join(",") + ",kinetic_energy_j\n";
            for k in 0..=1000 {
                let t = k as f64 * 1e-3;
                csv += &format!(
                    "{t},{k},{},{k},0,0,0,0,1e-20\n",
                    t * s.final_mass_in_model_kg
                );
            }
            std::fs::write(case.join("dem_timeseries.csv"), csv).unwrap();
        }
        let original = CaseSet::read(&full).unwrap();
        let kept_dir = dir.path().join("kept").join("paper");
        keep(&original, &kept_dir, 0.01).unwrap();
        let kept = CaseSet::read(&kept_dir).unwrap();
        assert_eq!(kept.summaries(), original.summaries());
        assert_eq!(kept.cases[0].engine_cpu_s, Some(55.5));
        assert_eq!(kept.cases[0].mass_series.len(), 101);
        let run = std::fs::read_to_string(kept_dir.join("case1/run.json")).unwrap();
        assert!(!run.contains("timing"), "{run}");
        let c = compare(&original, &kept);
        assert!(c.verdicts_unchanged() && c.all_within());
        for cost in &c.costs {
            assert!(cost.series_deviation.unwrap() < 1e-12, "{cost:?}");
        }
    }

    /// The measured reproductions kept in docs/data/profiles (docs/TRADEOFFS.md, "The eight
    /// paper cases with the fast profile beside the paper profile"): the paper settings stand
    /// in for themselves; held to where one more seed of the paper settings lies, every fast
    /// form keeps every verdict and has one check of 24 outside, what chance gives seven
    /// times in ten: the fast profile case 6's deposits, with the interval at 2e-5 s case 1's,
    /// its first form (the parallel scheme) case 2's agglomerates, halved. The parallel scheme
    /// moves finding 6 to 'cannot tell'. The rule puts 1 of 63 of the paper settings' own
    /// checks of a seed against its others outside, where it claims 5 %.
    #[test]
    fn the_kept_reproductions_compare_as_the_tradeoffs_page_says() {
        let kept = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/data/profiles");
        let read = |name: &str| CaseSet::read(&kept.join(name)).unwrap();
        let paper = read("paper");
        let itself = compare(&paper, &paper);
        assert!(itself.verdicts_unchanged() && itself.headline_within_chance());
        assert_eq!(
            itself.calibration,
            SeedCalibration {
                checks: 63,
                outside: 1
            }
        );
        let moved = |c: &Comparison| -> Vec<&str> {
            c.verdicts
                .iter()
                .filter(|v| !same_verdict(&v.reference, &v.candidate))
                .map(|v| &v.title[..6])
                .collect()
        };
        use Quantity::{AgglomeratesMean as Agglomerates, DepositedMean as Deposited};
        // (kept copy, the check outside, the candidate's case 2 agglomerates)
        let fast_forms = [
            ("fast", (6, Deposited), 27.25),
            ("fast-interval-2e-5", (1, Deposited), 31.09),
            ("fast-parallel", (2, Agglomerates), 14.6),
        ];
        for (name, expected, agglomerates) in fast_forms {
            let c = compare(&paper, &read(name));
            assert!(moved(&c).is_empty(), "{name}: {:?}", moved(&c));
            assert_eq!(c.outside_checks(), [expected], "{name}");
            assert!(c.headline_within_chance(), "{name}");
            let case2 = c
                .checks
                .iter()
                .find(|k| k.case == 2 && k.quantity == Agglomerates)
                .unwrap();
            assert_eq!(case2.candidate, agglomerates, "{name}");
            assert_eq!(c.checks.len(), 24, "{name}");
        }
        let parallel = compare(&paper, &read("paper-parallel"));
        assert_eq!(moved(&parallel), ["Case 6"]);
        assert_eq!(parallel.outside(), 0);
    }
}
