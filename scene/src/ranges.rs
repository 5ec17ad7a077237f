//! The range of every number of the scene that has one: one table, read by validation
//! (`validate.rs`) and quoted by the scene reference (docs/SCENE.md), so that the two cannot
//! disagree. Rules between keys (`dt_fluid_s = substeps * dt_dem_s`, whole numbers of steps)
//! are in the keys' doc comments.

use crate::{MAX_FLUID_DENSITY_KG_M3, MAX_GRAVITY_M_S2, MAX_SUBSTEPS, MAX_WAIT_S};

/// One end of a range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bound {
    /// The value must exceed this.
    Open(f64),
    /// The value may equal this.
    Closed(f64),
    /// No bound (but finite).
    Unbounded,
}

/// The values a number of the scene may take; every one must also be finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    pub min: Bound,
    pub max: Bound,
    /// Why the upper bound is where it is (empty: no reason beyond the range itself).
    pub why_max: &'static str,
}

impl Range {
    const POSITIVE: Range = Range {
        min: Bound::Open(0.0),
        max: Bound::Unbounded,
        why_max: "",
    };
    const NON_NEGATIVE: Range = Range {
        min: Bound::Closed(0.0),
        max: Bound::Unbounded,
        why_max: "",
    };
    const AT_LEAST_ONE: Range = Range {
        min: Bound::Closed(1.0),
        max: Bound::Unbounded,
        why_max: "",
    };

    const fn between(min: Bound, max: Bound) -> Range {
        Range {
            min,
            max,
            why_max: "",
        }
    }

    const fn positive_at_most(max: f64, why_max: &'static str) -> Range {
        Range {
            min: Bound::Open(0.0),
            max: Bound::Closed(max),
            why_max,
        }
    }

    /// Whether `value` is finite and within the range.
    pub fn contains(&self, value: f64) -> bool {
        let above = match self.min {
            Bound::Open(m) => value > m,
            Bound::Closed(m) => value >= m,
            Bound::Unbounded => true,
        };
        let below = match self.max {
            Bound::Open(m) => value < m,
            Bound::Closed(m) => value <= m,
            Bound::Unbounded => true,
        };
        value.is_finite() && above && below
    }

    /// What a value outside the range is told: the bound it misses.
    pub(crate) fn refusal(&self, value: f64) -> String {
        let both = !matches!(self.min, Bound::Unbounded) && !matches!(self.max, Bound::Unbounded);
        let above_max = match self.max {
            Bound::Open(m) => value >= m,
            Bound::Closed(m) => value > m,
            Bound::Unbounded => false,
        };
        match self.max {
            Bound::Closed(m) | Bound::Open(m) if above_max && !self.why_max.is_empty() => {
                format!("must be at most {m:e} ({})", self.why_max)
            }
            _ if both => format!("must lie in {self}"),
            _ => format!("must be a finite number {self}"),
        }
    }
}

impl std::fmt::Display for Range {
    /// `> 0`, `>= 1`, `(0, 1]`, `(0, 86400]`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.min, self.max) {
            (Bound::Unbounded, Bound::Unbounded) => write!(f, "finite"),
            (Bound::Open(m), Bound::Unbounded) => write!(f, "> {m}"),
            (Bound::Closed(m), Bound::Unbounded) => write!(f, ">= {m}"),
            (Bound::Unbounded, Bound::Open(m)) => write!(f, "< {m}"),
            (Bound::Unbounded, Bound::Closed(m)) => write!(f, "<= {m}"),
            (lo, hi) => {
                let (open, lo) = match lo {
                    Bound::Open(m) => ('(', m),
                    Bound::Closed(m) => ('[', m),
                    Bound::Unbounded => ('(', f64::NEG_INFINITY),
                };
                let (close, hi) = match hi {
                    Bound::Open(m) => (')', m),
                    Bound::Closed(m) => (']', m),
                    Bound::Unbounded => (')', f64::INFINITY),
                };
                write!(f, "{open}{lo}, {hi}{close}")
            }
        }
    }
}

/// The range of each number that has one, by dotted key (`[]` for any index of an array).
pub const VALUE_RANGES: &[(&str, Range)] = &[
    ("run.end_time_s", Range::POSITIVE),
    // Of the vector's magnitude.
    (
        "run.gravity_m_s2",
        Range {
            min: Bound::Closed(0.0),
            max: Bound::Closed(MAX_GRAVITY_M_S2),
            why_max: "1000 g, beyond any centrifuge test",
        },
    ),
    ("coupling.dt_fluid_s", Range::POSITIVE),
    ("coupling.dt_dem_s", Range::POSITIVE),
    (
        "coupling.substeps",
        Range {
            min: Bound::Closed(1.0),
            max: Bound::Closed(MAX_SUBSTEPS as f64),
            why_max: "DEM steps per coupling step",
        },
    ),
    ("coupling.mapping_half_width_m", Range::POSITIVE),
    (
        "coupling.min_fluid_fraction",
        Range::between(Bound::Open(0.0), Bound::Open(1.0)),
    ),
    ("coupling.fluid_fraction_tolerance", Range::NON_NEGATIVE),
    (
        "coupling.timeout_s",
        Range::positive_at_most(MAX_WAIT_S, "one day"),
    ),
    (
        "coupling.connect_timeout_s",
        Range::positive_at_most(MAX_WAIT_S, "one day"),
    ),
    (
        "fluid.density_kg_m3",
        Range::positive_at_most(MAX_FLUID_DENSITY_KG_M3, "denser than any liquid"),
    ),
    ("fluid.viscosity_pa_s", Range::POSITIVE),
    ("fluid.finite_volume.cell_size_m", Range::POSITIVE),
    (
        "fluid.finite_volume.max_cfl",
        Range::between(Bound::Open(0.0), Bound::Closed(1.0)),
    ),
    (
        "fluid.finite_volume.max_viscous_number",
        Range::between(Bound::Open(0.0), Bound::Closed(0.5)),
    ),
    ("fluid.finite_volume.steady_tolerance", Range::POSITIVE),
    (
        "fluid.finite_volume.steady_max_iterations",
        Range::AT_LEAST_ONE,
    ),
    (
        "fluid.finite_volume.fluid_fraction_lag_steps",
        Range {
            min: Bound::Closed(0.0),
            max: Bound::Closed(100.0),
            why_max: "the fluid would see the particles a millisecond late at the paper's step",
        },
    ),
    ("fluid.finite_volume.obstacles[].radius_m", Range::POSITIVE),
    ("particles.diameter_m", Range::POSITIVE),
    // Of each entry.
    ("particles.diameters_m", Range::POSITIVE),
    ("particles.density_kg_m3", Range::POSITIVE),
    ("particles.capacity", Range::AT_LEAST_ONE),
    ("output.interval_s", Range::NON_NEGATIVE),
    ("output.snapshot_interval_s", Range::POSITIVE),
    ("output.checkpoint_interval_s", Range::NON_NEGATIVE),
    ("dem.material.shear_modulus_pa", Range::POSITIVE),
    (
        "dem.material.poisson_ratio",
        Range::between(Bound::Open(-1.0), Bound::Open(0.5)),
    ),
    (
        "dem.material.restitution",
        Range::between(Bound::Open(0.0), Bound::Closed(1.0)),
    ),
    ("dem.material.friction", Range::NON_NEGATIVE),
    ("dem.material.surface_energy_j_m2", Range::NON_NEGATIVE),
    ("dem.material.wall_cohesion_j_m3", Range::NON_NEGATIVE),
    ("dem.materials[].shear_modulus_pa", Range::POSITIVE),
    (
        "dem.materials[].poisson_ratio",
        Range::between(Bound::Open(-1.0), Bound::Open(0.5)),
    ),
    ("dem.materials[].density_kg_m3", Range::POSITIVE),
    (
        "dem.materials[].restitution",
        Range::between(Bound::Open(0.0), Bound::Closed(1.0)),
    ),
    ("dem.materials[].friction", Range::NON_NEGATIVE),
    ("dem.materials[].surface_energy_j_m2", Range::NON_NEGATIVE),
    ("dem.materials[].wall_cohesion_j_m3", Range::NON_NEGATIVE),
    (
        "dem.pairs[].restitution",
        Range::between(Bound::Open(0.0), Bound::Closed(1.0)),
    ),
    ("dem.pairs[].friction", Range::NON_NEGATIVE),
    ("dem.pairs[].surface_energy_j_m2", Range::NON_NEGATIVE),
    ("dem.pairs[].wall_cohesion_j_m3", Range::NON_NEGATIVE),
    ("dem.cylinders[].radius_m", Range::POSITIVE),
    ("dem.coulomb.charge_c", Range::NON_NEGATIVE),
    ("dem.coulomb.cutoff_m", Range::POSITIVE),
    ("dem.coulomb.debye_length_m", Range::POSITIVE),
    ("dem.coulomb.refresh_every_steps", Range::AT_LEAST_ONE),
    ("dem.coulomb.relative_permittivity", Range::POSITIVE),
    ("dem.insertion.rate_per_s", Range::POSITIVE),
    ("expect.end_time_s", Range::POSITIVE),
    ("expect.max_speed_m_s", Range::POSITIVE),
    (
        "dem.insertion.size_distribution.diameters_m",
        Range::POSITIVE,
    ),
    (
        "dem.insertion.size_distribution.number_fractions",
        Range::between(Bound::Closed(0.0), Bound::Closed(1.0)),
    ),
    ("dem.insertion.size_distribution.median_m", Range::POSITIVE),
    (
        "dem.insertion.size_distribution.geometric_std",
        Range::between(Bound::Open(1.0), Bound::Closed(10.0)),
    ),
    ("dem.insertion.size_distribution.min_m", Range::POSITIVE),
    ("dem.insertion.size_distribution.max_m", Range::POSITIVE),
    (
        "dem.max_overlap_fraction",
        Range::positive_at_most(
            1.0,
            "an overlap of a whole radius puts a centre on the partner's surface",
        ),
    ),
];

/// The range of `key` (indices written `[]` or `[3]`), if it has one.
pub fn value_range(key: &str) -> Option<Range> {
    let mut general = String::with_capacity(key.len());
    let mut in_index = false;
    for c in key.chars() {
        match c {
            '[' => {
                in_index = true;
                general.push('[');
            }
            ']' => {
                in_index = false;
                general.push(']');
            }
            _ if in_index => {}
            c => general.push(c),
        }
    }
    VALUE_RANGES
        .iter()
        .find(|(k, _)| *k == general)
        .map(|(_, r)| *r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_read_as_written_and_hold_their_ends() {
        let r = |k: &str| value_range(k).unwrap();
        assert_eq!(r("dem.material.restitution").to_string(), "(0, 1]");
        assert_eq!(r("dem.cylinders[7].radius_m").to_string(), "> 0");
        assert_eq!(r("coupling.timeout_s").to_string(), "(0, 86400]");
        assert_eq!(r("particles.capacity").to_string(), ">= 1");
        let restitution = r("dem.material.restitution");
        assert!(restitution.contains(1.0) && !restitution.contains(0.0));
        assert!(!restitution.contains(f64::NAN));
        assert!(!r("output.interval_s").contains(f64::INFINITY));
        assert_eq!(
            r("coupling.timeout_s").refusal(1e20),
            "must be at most 8.64e4 (one day)"
        );
        assert_eq!(
            r("coupling.timeout_s").refusal(-1.0),
            "must lie in (0, 86400]"
        );
        assert_eq!(value_range("run.name"), None);
    }
}
