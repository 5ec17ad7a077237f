//! The materials of a scene resolved into a table: `[dem.material]` (material 0, `"default"`),
//! then `[[dem.materials]]` in order, and the interaction values of every pair of them from
//! `[[dem.pairs]]` and the materials' own values (docs/DEM.md, "Materials").

use crate::{DemSection, NormalModel, Scene, WallCohesionModel};

/// The name of `[dem.material]` (with `particles.density_kg_m3`) wherever a material is named.
pub const DEFAULT_MATERIAL: &str = "default";

/// The bulk properties of one material.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solid {
    /// Shear modulus G, Pa.
    pub shear_modulus_pa: f64,
    /// Poisson ratio, -.
    pub poisson_ratio: f64,
    /// Density of its particles, kg/m^3.
    pub density_kg_m3: f64,
}

/// The interaction values of one pair of materials.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairValues {
    /// Coefficient of restitution, in (0, 1].
    pub restitution: f64,
    /// Coulomb friction coefficient, >= 0.
    pub friction: f64,
    /// JKR surface energy density between particles, J/m^2 (paper eqs. 3-4).
    pub surface_energy_j_m2: f64,
    /// Linear cohesion energy density of a particle of one against a wall of the other, J/m^3
    /// (paper eq. 14).
    pub wall_cohesion_j_m3: f64,
}

/// Every material of a scene and the values of every pair of them.
#[derive(Debug, Clone, PartialEq)]
pub struct MaterialTable {
    names: Vec<String>,
    solids: Vec<Solid>,
    /// `pairs[a * n + b]`, symmetric.
    pairs: Vec<PairValues>,
    normal_model: NormalModel,
    wall_cohesion_model: WallCohesionModel,
}

/// Why a scene's materials do not resolve: the key, its value, the reason.
pub(crate) type Refusal = (String, String, String);

impl MaterialTable {
    /// Number of materials (at least 1: the default).
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Always false: the default material is there.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// The name of material `i` (`"default"` for 0).
    pub fn name(&self, i: usize) -> &str {
        &self.names[i]
    }

    /// The index of the material called `name`.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// The bulk properties of material `i`.
    pub fn solid(&self, i: usize) -> &Solid {
        &self.solids[i]
    }

    /// The values of the pair (a, b), the same as of (b, a).
    pub fn pair(&self, a: usize, b: usize) -> &PairValues {
        &self.pairs[a * self.len() + b]
    }

    /// The normal law of every particle pair: `dem.material.normal_model`, or `"jkr"` when
    /// any pair has a surface energy > 0.
    pub fn normal_model(&self) -> NormalModel {
        self.normal_model
    }

    /// The cohesion of every particle-wall contact: `dem.material.wall_cohesion_model`, or
    /// `"linear"` when any pair has a wall cohesion > 0.
    pub fn wall_cohesion_model(&self) -> WallCohesionModel {
        self.wall_cohesion_model
    }

    /// Resolves `dem` (with `[dem.material]`) and the default density; a refusal names the key.
    pub(crate) fn build(dem: &DemSection, default_density: f64) -> Result<Self, Refusal> {
        let default = dem.material.as_ref().ok_or_else(|| {
            (
                "dem.material".to_owned(),
                "(absent)".to_owned(),
                "must be given: [[dem.materials]] and [[dem.pairs]] refine the default material, which [dem.material] is".to_owned(),
            )
        })?;
        let mut names = vec![DEFAULT_MATERIAL.to_owned()];
        let mut solids = vec![Solid {
            shear_modulus_pa: default.shear_modulus_pa,
            poisson_ratio: default.poisson_ratio,
            density_kg_m3: default_density,
        }];
        // Each material's own values, and the key that set each (for messages).
        type Own = [(f64, String); 4];
        let own_default: Own = [
            (default.restitution, "dem.material.restitution".into()),
            (default.friction, "dem.material.friction".into()),
            (
                default.surface_energy_j_m2,
                "dem.material.surface_energy_j_m2".into(),
            ),
            (
                default.wall_cohesion_j_m3,
                "dem.material.wall_cohesion_j_m3".into(),
            ),
        ];
        let mut own: Vec<Own> = vec![own_default.clone()];
        for (i, m) in dem.materials.iter().enumerate() {
            let key = format!("dem.materials[{i}].name");
            let ok = !m.name.is_empty()
                && m.name.len() <= 64
                && m.name
                    .bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
            if !ok {
                return Err((
                    key,
                    format!("{:?}", m.name),
                    "must be 1-64 characters from A-Z a-z 0-9 - _".into(),
                ));
            }
            if names.contains(&m.name) {
                let reason = if m.name == DEFAULT_MATERIAL {
                    "is the name of [dem.material]: choose another".to_owned()
                } else {
                    "names two materials: each name once".to_owned()
                };
                return Err((key, format!("{:?}", m.name), reason));
            }
            names.push(m.name.clone());
            solids.push(Solid {
                shear_modulus_pa: m.shear_modulus_pa,
                poisson_ratio: m.poisson_ratio,
                density_kg_m3: m.density_kg_m3,
            });
            let field = |v: Option<f64>, k: usize, name: &str| match v {
                Some(v) => (v, format!("dem.materials[{i}].{name}")),
                None => own_default[k].clone(),
            };
            own.push([
                field(m.restitution, 0, "restitution"),
                field(m.friction, 1, "friction"),
                field(m.surface_energy_j_m2, 2, "surface_energy_j_m2"),
                field(m.wall_cohesion_j_m3, 3, "wall_cohesion_j_m3"),
            ]);
        }
        let n = names.len();
        // The pair entries: both names known, each pair once.
        let mut entry_of = vec![None; n * n];
        for (k, pair) in dem.pairs.iter().enumerate() {
            let key = format!("dem.pairs[{k}].materials");
            let mut idx = [0; 2];
            for (s, name) in pair.materials.iter().enumerate() {
                idx[s] = names.iter().position(|x| x == name).ok_or_else(|| {
                    (
                        key.clone(),
                        format!("{:?}", pair.materials),
                        format!(
                            "names {name:?}, which is no material (known: {})",
                            names.join(", ")
                        ),
                    )
                })?;
            }
            let [a, b] = idx;
            if let Some(other) = entry_of[a * n + b] {
                return Err((
                    key,
                    format!("{:?}", pair.materials),
                    format!("is the pair of dem.pairs[{other}] again: each pair once"),
                ));
            }
            entry_of[a * n + b] = Some(k);
            entry_of[b * n + a] = Some(k);
        }
        const FIELDS: [&str; 4] = [
            "restitution",
            "friction",
            "surface_energy_j_m2",
            "wall_cohesion_j_m3",
        ];
        let mut pairs = Vec::with_capacity(n * n);
        // The key that set each pair's value, for the model checks below.
        let mut set_by = Vec::with_capacity(n * n);
        for a in 0..n {
            for b in 0..n {
                let entry = entry_of[a * n + b].map(|k| (k, &dem.pairs[k]));
                let mut v = [0.0; 4];
                let mut keys: [String; 4] = Default::default();
                for f in 0..4 {
                    let given = entry.and_then(|(k, p)| {
                        let value = [
                            p.restitution,
                            p.friction,
                            p.surface_energy_j_m2,
                            p.wall_cohesion_j_m3,
                        ][f];
                        value.map(|x| (x, format!("dem.pairs[{k}].{}", FIELDS[f])))
                    });
                    let (value, key) = match given {
                        Some(g) => g,
                        None => {
                            let ((va, ka), (vb, kb)) = (&own[a][f], &own[b][f]);
                            if va != vb {
                                return Err((
                                    kb.clone(),
                                    vb.to_string(),
                                    format!(
                                        "differs from {ka} = {va} of material {:?}: give the pair's {} in a [[dem.pairs]] entry with materials = [{:?}, {:?}]",
                                        names[a], FIELDS[f], names[a], names[b]
                                    ),
                                ));
                            }
                            (*va, ka.clone())
                        }
                    };
                    v[f] = value;
                    keys[f] = key;
                }
                pairs.push(PairValues {
                    restitution: v[0],
                    friction: v[1],
                    surface_energy_j_m2: v[2],
                    wall_cohesion_j_m3: v[3],
                });
                set_by.push(keys);
            }
        }
        // One normal law and one wall cohesion for every pair: a named law must agree with
        // every pair's value, as `[dem.material]`'s must with its own.
        let any_gamma = pairs.iter().any(|p| p.surface_energy_j_m2 > 0.0);
        let normal_model = default.normal_model.unwrap_or(if any_gamma {
            NormalModel::Jkr
        } else {
            NormalModel::Hertz
        });
        for (p, keys) in pairs.iter().zip(&set_by) {
            let gamma = p.surface_energy_j_m2;
            match (normal_model, gamma > 0.0) {
                (NormalModel::Jkr, false) => {
                    return Err((
                        keys[2].clone(),
                        gamma.to_string(),
                        "must be > 0 for every pair of materials under the JKR normal law (dem.material.normal_model = \"jkr\", named or implied by a pair with a surface energy > 0)".into(),
                    ))
                }
                (NormalModel::Hertz, true) => {
                    return Err((
                        keys[2].clone(),
                        gamma.to_string(),
                        "is ignored by dem.material.normal_model = \"hertz\": set it to 0, or name \"jkr\"".into(),
                    ))
                }
                _ => {}
            }
        }
        let any_k = pairs.iter().any(|p| p.wall_cohesion_j_m3 > 0.0);
        let wall_cohesion_model = default.wall_cohesion_model.unwrap_or(if any_k {
            WallCohesionModel::Linear
        } else {
            WallCohesionModel::None
        });
        match (wall_cohesion_model, any_k) {
            (WallCohesionModel::Linear, false) => return Err((
                "dem.material.wall_cohesion_j_m3".into(),
                default.wall_cohesion_j_m3.to_string(),
                "must be > 0 with dem.material.wall_cohesion_model = \"linear\" (or name \"none\")"
                    .into(),
            )),
            (WallCohesionModel::None, true) => {
                let (p, keys) = pairs
                    .iter()
                    .zip(&set_by)
                    .find(|(p, _)| p.wall_cohesion_j_m3 > 0.0)
                    .expect("some pair has cohesion");
                return Err((
                    keys[3].clone(),
                    p.wall_cohesion_j_m3.to_string(),
                    "is ignored by dem.material.wall_cohesion_model = \"none\": set it to 0, or name \"linear\"".into(),
                ));
            }
            _ => {}
        }
        Ok(Self {
            names,
            solids,
            pairs,
            normal_model,
            wall_cohesion_model,
        })
    }
}

impl Scene {
    /// The materials of the scene; `None` without `[dem.material]` (free particles).
    pub fn material_table(&self) -> Option<MaterialTable> {
        self.dem.material.as_ref()?;
        Some(
            MaterialTable::build(&self.dem, self.particles.density_kg_m3)
                .expect("validation resolved the materials"),
        )
    }

    /// The material index of each initial particle, in `particles.positions_m` order (all 0
    /// without `[dem.material]`).
    pub fn particle_materials(&self) -> Vec<usize> {
        let table = self.material_table();
        (0..self.particles.positions_m.len())
            .map(|i| {
                let name = self.particles.material_of(i);
                table.as_ref().and_then(|t| t.index(name)).unwrap_or(0)
            })
            .collect()
    }

    /// The material index of each wall, planes first then cylinders, as the DEM orders them.
    pub fn wall_materials(&self) -> Vec<usize> {
        let table = self.material_table();
        let dem = &self.dem;
        let names = dem
            .planes
            .iter()
            .map(|w| w.material.as_deref())
            .chain(dem.cylinders.iter().map(|c| c.material.as_deref()));
        names
            .map(|name| {
                let name = name.unwrap_or(DEFAULT_MATERIAL);
                table.as_ref().and_then(|t| t.index(name)).unwrap_or(0)
            })
            .collect()
    }

    /// Whether the scene has more than one material or gives the particles diameters of their
    /// own: what an engine of one particle type cannot honour. The key, if so.
    pub fn beyond_one_particle_type(&self) -> Option<&'static str> {
        let p = &self.particles;
        let other = |m: &Option<String>| m.as_deref().is_some_and(|m| m != DEFAULT_MATERIAL);
        if !self.dem.materials.is_empty() {
            return Some("dem.materials");
        }
        if !self.dem.pairs.is_empty() {
            return Some("dem.pairs");
        }
        let sizes = self.dem.insertion.as_ref().map(|i| &i.size_distribution);
        if sizes.is_some_and(Option::is_some) {
            return Some("dem.insertion.size_distribution");
        }
        // Without further materials every name is "default" (validation).
        debug_assert!(!p.materials.iter().flatten().any(|m| m != DEFAULT_MATERIAL));
        debug_assert!(!self.dem.planes.iter().any(|w| other(&w.material)));
        debug_assert!(!self.dem.cylinders.iter().any(|c| other(&c.material)));
        match &p.diameters_m {
            Some(d) if d.iter().any(|&x| x != p.diameter_m) => Some("particles.diameters_m"),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::testing::{parse, MATERIAL, MINIMAL};

    const TWO: &str = "positions_m = [[0.0, 0.0, 0.0], [5e-5, 0.0, 0.0]]";
    const IRON: &str = "\n[[dem.materials]]\nname = \"iron\"\nshear_modulus_pa = 8e10\npoisson_ratio = 0.29\ndensity_kg_m3 = 7870\n";

    fn two(extra_particles: &str, extra: &str) -> String {
        MINIMAL.replace(
            "positions_m = [[0.0, 0.0, 0.0]]",
            &format!("{TWO}\n{extra_particles}"),
        ) + MATERIAL
            + extra
    }

    /// The pair rule: a value the pair gives; else the two materials' own where they agree
    /// (a material without its own takes `[dem.material]`'s); where they differ the pair must
    /// give it, and the refusal names both keys and the pair to write.
    #[test]
    fn pairs_take_their_own_values_or_the_materials_where_they_agree() {
        let s = parse(&two("materials = [\"default\", \"iron\"]", IRON)).unwrap();
        let t = s.material_table().unwrap();
        assert_eq!((t.len(), t.name(1), t.index("iron")), (2, "iron", Some(1)));
        assert_eq!(t.pair(0, 1).restitution, 0.55);
        assert_eq!(t.solid(1).density_kg_m3, 7870.0);
        assert_eq!(t.solid(0).density_kg_m3, 2600.0);
        assert_eq!(s.particle_materials(), vec![0, 1]);
        let own = format!("{IRON}restitution = 0.3\n");
        let msg = parse(&two("", &own)).unwrap_err().to_string();
        assert!(
            msg.contains("`dem.materials[0].restitution` = 0.3: differs from dem.material.restitution = 0.55 of material \"default\": give the pair's restitution in a [[dem.pairs]] entry with materials = [\"default\", \"iron\"]"),
            "{msg}"
        );
        let pair = format!("{own}[[dem.pairs]]\nmaterials = [\"iron\", \"default\"]\nrestitution = 0.4\nfriction = 0.1\n");
        let t = parse(&two("", &pair)).unwrap().material_table().unwrap();
        assert_eq!(
            (t.pair(0, 1).restitution, t.pair(1, 0).friction),
            (0.4, 0.1)
        );
        assert_eq!(
            (t.pair(1, 1).restitution, t.pair(0, 0).restitution),
            (0.3, 0.55)
        );
        assert_eq!(t.pair(1, 1).friction, 0.8, "from dem.material");
    }

    /// Every material name is checked: a particle's, a wall's, a pair's; a duplicate or the
    /// reserved name; a material without `[dem.material]`; values out of range. Each refusal
    /// names the key and its line.
    #[test]
    fn bad_materials_are_refused_naming_the_key() {
        let line_of =
            |text: &str, start: &str| text.lines().position(|l| l.starts_with(start)).unwrap() + 1;
        let text = two("materials = [\"default\", \"copper\"]", IRON);
        let msg = parse(&text).unwrap_err().to_string();
        assert!(
            msg.starts_with(&format!("case.toml:{}:", line_of(&text, "materials ="))),
            "{msg}"
        );
        assert!(
            msg.contains(
                "`particles.materials[1]` = \"copper\": is no material (known: default, iron;"
            ),
            "{msg}"
        );
        let msg = parse(&two("materials = [\"default\"]", IRON))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("`particles.materials` = 1 entry: must have one entry per particles.positions_m (2)"),
            "{msg}"
        );
        let cases = [
            (
                format!("{IRON}[[dem.pairs]]\nmaterials = [\"iron\", \"quartz\"]\n"),
                "`dem.pairs[0].materials` = [\"iron\", \"quartz\"]: names \"quartz\", which is no material (known: default, iron)",
            ),
            (
                format!("{IRON}[[dem.pairs]]\nmaterials = [\"iron\", \"default\"]\n[[dem.pairs]]\nmaterials = [\"default\", \"iron\"]\n"),
                "`dem.pairs[1].materials` = [\"default\", \"iron\"]: is the pair of dem.pairs[0] again",
            ),
            (
                format!("{IRON}{IRON}"),
                "`dem.materials[1].name` = \"iron\": names two materials",
            ),
            (
                IRON.replace("\"iron\"", "\"default\""),
                "`dem.materials[0].name` = \"default\": is the name of [dem.material]",
            ),
            (
                IRON.replace("\"iron\"", "\"ir on\""),
                "`dem.materials[0].name` = \"ir on\": must be 1-64 characters",
            ),
            (
                IRON.replace("0.29", "0.5"),
                "`dem.materials[0].poisson_ratio` = 0.5: must lie in (-1, 0.5)",
            ),
            (
                IRON.replace("7870", "0"),
                "`dem.materials[0].density_kg_m3` = 0: must be a finite number > 0",
            ),
            (
                format!("{IRON}[[dem.pairs]]\nmaterials = [\"iron\", \"iron\"]\nrestitution = 1.5\n"),
                "`dem.pairs[0].restitution` = 1.5: must lie in (0, 1]",
            ),
            (
                "\n[[dem.planes]]\npoint_m = [0.0, 0.0, -1e-3]\nnormal = [0.0, 0.0, 1.0]\nmaterial = \"glass\"\n".to_owned(),
                "`dem.planes[0].material` = \"glass\": is no material",
            ),
            (
                "\n[[dem.cylinders]]\ncenter_m = [0.0, 1e-3]\nradius_m = 1e-4\nmaterial = \"glass\"\n".to_owned(),
                "`dem.cylinders[0].material` = \"glass\": is no material",
            ),
            (
                format!("{IRON}surface_energy_j_m2 = 0.1\n[[dem.pairs]]\nmaterials = [\"default\", \"iron\"]\nsurface_energy_j_m2 = 0.1\n"),
                "`dem.material.surface_energy_j_m2` = 0: must be > 0 for every pair of materials under the JKR normal law",
            ),
        ];
        for (extra, expected) in cases {
            let msg = parse(&two("", &extra)).unwrap_err().to_string();
            assert!(msg.contains(expected), "{extra}: {msg}");
        }
        // Materials refine [dem.material]: without it they are refused.
        let text = MINIMAL.to_owned() + IRON;
        let msg = parse(&text).unwrap_err().to_string();
        assert!(
            msg.contains("`dem.material` = (absent): must be given"),
            "{msg}"
        );
    }

    /// `particles.diameters_m`: one per position, each > 0; the overlap check of the initial
    /// particles uses each pair's own radii.
    #[test]
    fn per_particle_diameters_are_checked() {
        let ok = two("diameters_m = [20e-6, 60e-6]", "");
        let s = parse(&ok).unwrap();
        assert_eq!(s.particles.diameter_of(1), 60e-6);
        assert_eq!(s.particles.largest_diameter_m(), 60e-6);
        assert_eq!(s.beyond_one_particle_type(), Some("particles.diameters_m"));
        let msg = parse(&two("diameters_m = [20e-6, 90e-6]", ""))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains(
                "`particles.positions_m[1]` = [5e-5, 0.0, 0.0]: overlaps particles.positions_m[0]"
            ),
            "{msg}"
        );
        let msg = parse(&two("diameters_m = [20e-6]", ""))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("`particles.diameters_m` = 1 entry: must have one entry per particles.positions_m (2)"),
            "{msg}"
        );
        let msg = parse(&two("diameters_m = [20e-6, -1e-6]", ""))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("`particles.diameters_m[1]` = -0.000001: must be a finite number > 0"),
            "{msg}"
        );
        assert_eq!(parse(MINIMAL).unwrap().beyond_one_particle_type(), None);
    }
}
