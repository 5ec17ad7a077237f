//! Coulomb repulsion between charged particles (paper eq. 15), with a cutoff, an optional Debye
//! screening length and periodic images.
//!
//! # The law
//!
//! Paper eq. 15: F = k_e |Q1| |Q2| / d^2 along the centre line, d the centre distance. As printed
//! it uses the charge magnitudes, so every pair repels whatever the signs; the paper's particles
//! all carry the same charge, and we keep the law as printed. Its energy is
//! E(d) = k_e |Q1 Q2| / d.
//!
//! With a Debye length lambda (groundwater electrolyte, not in the paper) the law becomes the
//! screened (Yukawa, Debye-Hueckel) form E(d) = k_e |Q1 Q2| e^(-d/lambda) / d, whose force is
//! F(d) = -dE/dd = k_e |Q1 Q2| e^(-d/lambda) (1/d^2 + 1/(lambda d)). As lambda -> infinity it
//! is the bare law: the uncut forms differ by order (d/lambda)^2, and that leading term is a
//! constant force (-1/(2 lambda^2)) which the shift below removes, so the cut forms differ by
//! order (r_c/lambda)^3.
//!
//! # Cutoff: shifted force
//!
//! NOTE: a pair (or one periodic image of it) farther than the cutoff r_c contributes nothing.
//! We do not truncate the force plainly: it would jump by F(r_c) each time a pair or an image
//! crosses r_c, and in the paper's slab (z period 0.05 mm, r_c ~ 0.2 mm) images cross r_c all
//! the time. Velocity-Verlet then leaves an energy error of order F(r_c) times the step's
//! displacement at each crossing, with a random sign, so the energy random-walks. Instead we use
//! the shifted force
//!
//!   F_sf(d) = F(d) - F(r_c)                              for d < r_c, 0 beyond,
//!   E_sf(d) = E(d) - E(r_c) + (d - r_c) F(r_c)           for d < r_c, 0 beyond,
//!
//! so that both the force and the energy go to zero continuously at r_c and E_sf is the exact
//! potential of F_sf (F_sf = -dE_sf/dd everywhere). Verlet then conserves kinetic plus
//! [`CoulombRepulsion::pair_energy`] energy to O(dt^2) through any number of crossings.
//! The price is a bias: the force is lowered by F(r_c) at every distance, a relative
//! (d / r_c)^2 for the bare law (1 % at contact, d = 20 um, with r_c = 0.2 mm; 25 % at
//! d = r_c / 2), see [`CoulombRepulsion::shifted_force_bias`]. The energies this module reports
//! are the shifted ones, the conserved quantity of the dynamics, not the bare Coulomb energy. For
//! the bare law E_sf(d) = k_e |Q1 Q2| (1/d - 2/r_c + d/r_c^2) = k_e |Q1 Q2| (1 - d/r_c)^2 / d, so
//! a pair released at rest at d0 ends at the speed of bare Coulomb times (1 - d0/r_c).
//! Both the truncation and the shift are part of the cutoff error the trade study measures.
//!
//! # Periodic images
//!
//! Paper eq. 15 gives no range and no rule for periodic copies; the scene picks one
//! (`dem.coulomb.images`, [`CoulombImages`]; docs/DEM.md compares them):
//!
//! - `"sum"` (the default): a periodic axis may be shorter than twice the cutoff (the slab is
//!   0.05 mm thick in z), so a pair sums *every* image of j within r_c, not the nearest one
//!   only: for a 0.05 mm period and r_c = 0.2 mm that is up to 9 images along z;
//! - `"nearest"`: the minimum image of j only, if within r_c: one image per pair. Where a
//!   period is shorter than 2 r_c the force jumps when the nearest image changes (at half a
//!   period), so it is only a consistent law with the cutoff below half the shortest period;
//! - `"none"`: the direct separation x_i - x_j, no image at all, as if the domain were alone
//!   in space. Particles still wrap through the periodic sides (so a pair's force jumps when
//!   one of them does).
//!
//! The rest of this section is about `"sum"`. A particle's interaction with its own images is
//! left out of the forces: it is zero by symmetry (the images at +n L and -n L cancel). Its
//! energy is a constant that does not depend on positions, given by
//! [`CoulombRepulsion::self_image_energy`] and left out of [`CoulombRepulsion::total_energy`].
//!
//! NOTE: unscreened, a partner and its z images act like a line charge Q / L once the in-plane
//! distance s exceeds the period L: the uncut force is 2 k_e Q^2 / (L s), decaying only as 1/s,
//! and the uncut energy diverges (logarithmically), so no cutoff makes it converge. The
//! shifted-force cutoff keeps the fraction sqrt(1 - s^2/r_c^2) - (s^2/r_c^2) asinh(h/s) of that
//! force, h = sqrt(r_c^2 - s^2): 0.79 at s = 60 um, 0.54 at 0.1 mm, 0.22 at 0.15 mm for
//! r_c = 0.2 mm (test `slab_images_act_as_a_cut_line_charge`). The cutoff error of the
//! unscreened slab is therefore large away from contact; a Debye length makes it converge
//! exponentially.
//!
//! # Medium
//!
//! Paper eq. 15's k_e = 1 / (4 pi eps_0) is that of vacuum. In a medium of relative
//! permittivity eps_r (`dem.coulomb.relative_permittivity`; water about 78.5 at 25 C) the
//! charges are screened by it: every force and energy here is divided by eps_r (default 1,
//! the paper as printed).
//!
//! # Whole-set pass
//!
//! [`CoulombRepulsion::add_forces`] bins particles into a cell list whose cells are at least r_c
//! wide along every axis ([`CoulombCells`], owned by the caller and reused between calls, so
//! nothing is allocated once it has grown). Each unordered pair of particles in the same or
//! neighbouring cells is visited once, in a fixed order, with all its images summed; the force
//! goes to i as +f and to j as -f, so Newton's third law holds exactly pair by pair and the
//! result is bit-for-bit reproducible. There is no parallel reduction:
//! `CoulombRepulsion::add_forces_parallel` (feature `parallel`) computes the pair forces of a
//! window of cell pairs on rayon's pool into a buffer, in pass order, and sums them onto the
//! particles on the calling thread in that order, so its bits are those of `add_forces`.

use core::ops::{Index, IndexMut};

/// The periodic images a Coulomb pair sums (the scene's `dem.coulomb.images`; docs/DEM.md has
/// what each means physically and costs). The scene crate has its own serde enum of the same
/// three values; the engines map it onto this one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CoulombImages {
    /// `"sum"`: every periodic image of the partner within the cutoff.
    #[default]
    Sum,
    /// `"nearest"`: the minimum image only, one per pair, if within the cutoff.
    Nearest,
    /// `"none"`: the direct separation of the two particles, no image at all.
    FreeSpace,
}

/// A position the passes read by component, m: the particle set's `Vector3<f64>`, or a plain
/// `[f64; 3]` (the cell list keeps its own sorted copy as arrays either way).
pub trait Point: Index<usize, Output = f64> + Copy {}

impl Point for [f64; 3] {}
impl Point for nalgebra::Vector3<f64> {}

/// Coulomb constant k_e = 1 / (4 pi eps_0), N m^2 C^-2 (CODATA 2018; the paper rounds to
/// 8.988e9).
pub const COULOMB_CONSTANT_N_M2_C2: f64 = 8.987_551_792_3e9;

/// Which axes are periodic, and their period lengths.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Periodicity {
    /// Period length along x, y, z, m. `None`: not periodic along that axis. The paper: y and z
    /// periodic, 1.2e-3 and 0.05e-3.
    pub periods_m: [Option<f64>; 3],
}

impl Periodicity {
    /// Free space: no axis periodic.
    pub const NONE: Periodicity = Periodicity {
        periods_m: [None; 3],
    };

    pub fn new(periods_m: [Option<f64>; 3]) -> Self {
        Self { periods_m }
    }
}

/// Parameters of the Coulomb pass (the scene's `[dem.coulomb]` plus the domain's periods).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoulombParams {
    /// Cutoff r_c, m (scene key `dem.coulomb.cutoff_m`). Must exceed the contact range.
    pub cutoff_m: f64,
    /// Debye screening length, m (scene key `dem.coulomb.debye_length_m`). `None`: unscreened,
    /// as in the paper.
    pub debye_length_m: Option<f64>,
    /// Periodic axes of the domain.
    pub periodicity: Periodicity,
    /// Which periodic images act (scene key `dem.coulomb.images`). The paper's scenes: `Sum`.
    pub images: CoulombImages,
    /// Relative permittivity eps_r of the medium, - (scene key
    /// `dem.coulomb.relative_permittivity`). 1: vacuum, paper eq. 15 as printed.
    pub relative_permittivity: f64,
}

/// Why a Coulomb pass cannot be built from the given parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CoulombError {
    #[error("dem.coulomb.cutoff_m = {cutoff_m} m: must be a positive, finite length")]
    InvalidCutoff { cutoff_m: f64 },
    #[error(
        "dem.coulomb.cutoff_m = {cutoff_m} m is not beyond the contact range {contact_range_m} m: \
         raise dem.coulomb.cutoff_m above {contact_range_m} m (or set \
         dem.allow_short_coulomb_cutoff = true)"
    )]
    CutoffWithinContact { cutoff_m: f64, contact_range_m: f64 },
    #[error(
        "dem.coulomb.debye_length_m = {debye_length_m} m: must be a positive, finite length \
         (leave it out for no screening)"
    )]
    InvalidDebyeLength { debye_length_m: f64 },
    #[error(
        "period along {axis} = {period_m} m: must be a positive, finite length (check \
         domain.min_m and domain.max_m)"
    )]
    InvalidPeriod { axis: char, period_m: f64 },
    #[error("contact range {contact_range_m} m: must be finite and not negative")]
    InvalidContactRange { contact_range_m: f64 },
    #[error(
        "dem.coulomb.relative_permittivity = {relative_permittivity}: must be a positive, \
         finite number (1: vacuum, as the paper; water about 78.5)"
    )]
    InvalidPermittivity { relative_permittivity: f64 },
}

/// What one whole-set pass did, for logging and timing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CoulombPassStats {
    /// Unordered particle pairs taken from neighbouring cells and tested against the cutoff
    /// (each with all its images).
    pub candidate_pairs: u64,
}

/// Coulomb repulsion (paper eq. 15), optionally screened, shifted-force cutoff, periodic images
/// by the scene's rule, in a medium of relative permittivity eps_r. See the module
/// documentation for the formulas and the cutoff treatment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoulombRepulsion {
    cutoff_m: f64,
    cutoff2_m2: f64,
    debye_length_m: Option<f64>,
    periodicity: Periodicity,
    images: CoulombImages,
    relative_permittivity: f64,
    /// k_e / eps_r, N m^2 C^-2: k_e itself, bit for bit, in vacuum.
    coulomb_constant: f64,
    /// Period per axis that the pass takes into account, m; 0 on a non-periodic axis, and on
    /// every axis with `CoulombImages::FreeSpace` (its cell list is then free on every axis).
    period_m: [f64; 3],
    /// 1 / period per axis, 1/m; 0 where `period_m` is.
    inv_period_m: [f64; 3],
    /// How images are found along each axis.
    axis_mode: [AxisMode; 3],
    /// Unshifted F(r_c) and E(r_c) for k_e |Q1 Q2| = 1: the shift constants.
    force_at_cutoff: f64,
    energy_at_cutoff: f64,
}

/// How [`ImageSum`] finds the images of a pair along one axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum AxisMode {
    /// Not periodic: the raw component.
    Free,
    /// Period at least 2 r_c: only the nearest image can be within the cutoff.
    NearestImage,
    /// Period shorter than 2 r_c (the slab's z): every image within the cutoff.
    AllImages,
}

/// The radial law for k_e |Q1 Q2| = 1, unshifted: (F(d), E(d)) from d and 1/d. One type per
/// law so the pair loops are monomorphised and carry no screening branch.
trait RadialLaw: Copy {
    fn eval(self, d: f64, inv_d: f64) -> (f64, f64);
}

/// Bare Coulomb, paper eq. 15.
#[derive(Clone, Copy)]
struct Bare;

impl RadialLaw for Bare {
    #[inline(always)]
    fn eval(self, _d: f64, inv_d: f64) -> (f64, f64) {
        (inv_d * inv_d, inv_d)
    }
}

/// Screened Coulomb (Yukawa).
#[derive(Clone, Copy)]
struct Screened {
    inv_lambda: f64,
}

impl RadialLaw for Screened {
    #[inline(always)]
    fn eval(self, d: f64, inv_d: f64) -> (f64, f64) {
        let e = (-d * self.inv_lambda).exp() * inv_d;
        (e * (inv_d + self.inv_lambda), e)
    }
}

/// Which images of j a pair takes, one type per `dem.coulomb.images`: the pair loops are
/// monomorphised over it and carry no branch for a rule the scene does not use.
trait ImageRule: Copy {
    /// (force on i, energy) of the shifted law for k_e |Q1 Q2| = 1 from the raw separation
    /// x_i - x_j; zero for a separation (or image) at zero distance.
    fn pair<L: RadialLaw>(self, rep: &CoulombRepulsion, law: L, delta: [f64; 3])
        -> ([f64; 3], f64);
}

/// `"sum"`: every image within the cutoff.
#[derive(Clone, Copy)]
struct ImageSum;

impl ImageRule for ImageSum {
    #[inline(always)]
    fn pair<L: RadialLaw>(
        self,
        rep: &CoulombRepulsion,
        law: L,
        delta: [f64; 3],
    ) -> ([f64; 3], f64) {
        rep.image_sum(law, delta)
    }
}

/// `"nearest"`: the minimum image only.
#[derive(Clone, Copy)]
struct MinimumImage;

impl ImageRule for MinimumImage {
    #[inline(always)]
    fn pair<L: RadialLaw>(
        self,
        rep: &CoulombRepulsion,
        law: L,
        delta: [f64; 3],
    ) -> ([f64; 3], f64) {
        // On a free axis the period and its inverse are 0, which leaves the component as is:
        // no branch per axis.
        let wrapped: [f64; 3] = core::array::from_fn(|k| {
            delta[k] - rep.period_m[k] * round_to_int(delta[k] * rep.inv_period_m[k]) as f64
        });
        rep.one_image(law, wrapped)
    }
}

/// `"none"`: the direct separation.
#[derive(Clone, Copy)]
struct NoImages;

impl ImageRule for NoImages {
    #[inline(always)]
    fn pair<L: RadialLaw>(
        self,
        rep: &CoulombRepulsion,
        law: L,
        delta: [f64; 3],
    ) -> ([f64; 3], f64) {
        rep.one_image(law, delta)
    }
}

/// Evaluates `$body` with `$law` bound to the radial law ([`Bare`] or [`Screened`]) and
/// `$images` to the image rule of `$rep`, both picked here, once per call: `$body`'s pair loop
/// is compiled once per combination, without a branch on either inside.
macro_rules! with_kernel {
    (@law $rep:expr, $rule:expr, |$law:ident, $images:ident| $body:expr) => {{
        let $images = $rule;
        match $rep.debye_length_m {
            None => {
                let $law = Bare;
                $body
            }
            Some(l) => {
                let $law = Screened {
                    inv_lambda: 1.0 / l,
                };
                $body
            }
        }
    }};
    ($rep:expr, |$law:ident, $images:ident| $body:expr) => {
        match $rep.images {
            CoulombImages::Sum => with_kernel!(@law $rep, ImageSum, |$law, $images| $body),
            CoulombImages::Nearest => {
                with_kernel!(@law $rep, MinimumImage, |$law, $images| $body)
            }
            CoulombImages::FreeSpace => {
                with_kernel!(@law $rep, NoImages, |$law, $images| $body)
            }
        }
    };
}

impl CoulombRepulsion {
    /// Builds the pass, checking every parameter. `contact_range_m` is the largest centre
    /// distance at which a contact model acts (a particle diameter plus any adhesive reach);
    /// the cutoff must be beyond it, or the repulsion would vanish before particles touch. Pass
    /// 0 to skip that check (the scene's `dem.allow_short_coulomb_cutoff`).
    pub fn new(params: CoulombParams, contact_range_m: f64) -> Result<Self, CoulombError> {
        let rc = params.cutoff_m;
        if !(rc.is_finite() && rc > 0.0) {
            return Err(CoulombError::InvalidCutoff { cutoff_m: rc });
        }
        if !(contact_range_m.is_finite() && contact_range_m >= 0.0) {
            return Err(CoulombError::InvalidContactRange { contact_range_m });
        }
        if contact_range_m > 0.0 && rc <= contact_range_m {
            return Err(CoulombError::CutoffWithinContact {
                cutoff_m: rc,
                contact_range_m,
            });
        }
        if let Some(l) = params.debye_length_m {
            if !(l.is_finite() && l > 0.0) {
                return Err(CoulombError::InvalidDebyeLength { debye_length_m: l });
            }
        }
        let eps_r = params.relative_permittivity;
        if !(eps_r.is_finite() && eps_r > 0.0) {
            return Err(CoulombError::InvalidPermittivity {
                relative_permittivity: eps_r,
            });
        }
        let mut period_m = [0.0; 3];
        let mut inv_period_m = [0.0; 3];
        let mut axis_mode = [AxisMode::Free; 3];
        for k in 0..3 {
            if let Some(l) = params.periodicity.periods_m[k] {
                if !(l.is_finite() && l > 0.0) {
                    let axis = ['x', 'y', 'z'][k];
                    return Err(CoulombError::InvalidPeriod { axis, period_m: l });
                }
                if params.images == CoulombImages::FreeSpace {
                    continue;
                }
                period_m[k] = l;
                inv_period_m[k] = 1.0 / l;
                axis_mode[k] = if l >= 2.0 * rc {
                    AxisMode::NearestImage
                } else {
                    AxisMode::AllImages
                };
            }
        }
        let (force_at_cutoff, energy_at_cutoff) = match params.debye_length_m {
            None => Bare.eval(rc, 1.0 / rc),
            Some(l) => Screened {
                inv_lambda: 1.0 / l,
            }
            .eval(rc, 1.0 / rc),
        };
        Ok(Self {
            cutoff_m: rc,
            cutoff2_m2: rc * rc,
            debye_length_m: params.debye_length_m,
            periodicity: params.periodicity,
            images: params.images,
            relative_permittivity: eps_r,
            coulomb_constant: COULOMB_CONSTANT_N_M2_C2 / eps_r,
            period_m,
            inv_period_m,
            axis_mode,
            force_at_cutoff,
            energy_at_cutoff,
        })
    }

    /// Cutoff r_c, m.
    pub fn cutoff_m(&self) -> f64 {
        self.cutoff_m
    }

    /// Debye screening length, m; `None` when unscreened.
    pub fn debye_length_m(&self) -> Option<f64> {
        self.debye_length_m
    }

    pub fn periodicity(&self) -> Periodicity {
        self.periodicity
    }

    /// Which periodic images act.
    pub fn images(&self) -> CoulombImages {
        self.images
    }

    /// Relative permittivity eps_r of the medium, -.
    pub fn relative_permittivity(&self) -> f64 {
        self.relative_permittivity
    }

    /// With `CoulombImages::Nearest`, the first periodic axis shorter than twice the cutoff
    /// and its period, m: there two images of a partner can be within the cutoff, and the
    /// force jumps where the nearest one changes (module docs). `None` otherwise.
    pub fn ambiguous_nearest_image(&self) -> Option<(char, f64)> {
        if self.images != CoulombImages::Nearest {
            return None;
        }
        (0..3).find_map(|k| {
            let l = self.periodicity.periods_m[k]?;
            (l < 2.0 * self.cutoff_m).then_some((['x', 'y', 'z'][k], l))
        })
    }

    /// Relative bias of the shifted force against the uncut law for one image at centre
    /// distance `distance_m` < r_c: F(r_c) / F(d), (d / r_c)^2 for the bare law. It leaves out
    /// the images beyond r_c, which the trade study measures by varying r_c.
    pub fn shifted_force_bias(&self, distance_m: f64) -> f64 {
        let d = distance_m;
        let f = match self.debye_length_m {
            None => Bare.eval(d, 1.0 / d).0,
            Some(l) => {
                Screened {
                    inv_lambda: 1.0 / l,
                }
                .eval(d, 1.0 / d)
                .0
            }
        };
        self.force_at_cutoff / f
    }

    /// Force on i, N, from j and those of j's periodic images within the cutoff that the
    /// image rule takes. `delta_m` = x_i - x_j, raw (not wrapped into the box); charges in C.
    /// An image at zero distance is skipped, so `delta_m` = 0 gives the force from one's own
    /// images: zero.
    #[inline]
    pub fn pair_force(&self, delta_m: [f64; 3], q_i_c: f64, q_j_c: f64) -> [f64; 3] {
        let s = self.coulomb_constant * (q_i_c * q_j_c).abs();
        let (f, _) = with_kernel!(self, |law, images| images.pair(self, law, delta_m));
        [s * f[0], s * f[1], s * f[2]]
    }

    /// Shifted pair energy, J, of i with j and the images of j that [`Self::pair_force`] takes
    /// (same arguments; it is their potential).
    #[inline]
    pub fn pair_energy(&self, delta_m: [f64; 3], q_i_c: f64, q_j_c: f64) -> f64 {
        let s = self.coulomb_constant * (q_i_c * q_j_c).abs();
        let (_, e) = with_kernel!(self, |law, images| images.pair(self, law, delta_m));
        s * e
    }

    /// Energy, J, of one particle of charge `q_c` with its own periodic images within the
    /// cutoff: half the sum over its images (the periodic convention E = 1/2 sum_i sum_j sum_n,
    /// in which the bond to image +n and the bond to image -n are one bond seen from each end).
    /// A constant of the run, independent of positions; zero without periodicity and for the
    /// rules `"nearest"` and `"none"` (no image of oneself but the one at zero distance). Not
    /// included in [`Self::total_energy`].
    pub fn self_image_energy(&self, q_c: f64) -> f64 {
        0.5 * self.pair_energy([0.0; 3], q_c, q_c)
    }

    /// Sum over all images of j within r_c of the shifted law for k_e |Q1 Q2| = 1: (force on i,
    /// energy). Axes are nested x, y, z; each level only visits the images that the distance
    /// left over by the outer levels can reach, so the inner branch is almost always taken.
    #[inline(always)]
    fn image_sum<L: RadialLaw>(&self, law: L, delta: [f64; 3]) -> ([f64; 3], f64) {
        let rc = self.cutoff_m;
        let rc2 = self.cutoff2_m2;
        let fc = self.force_at_cutoff;
        let ec = self.energy_at_cutoff;
        let [px, py, pz] = self.period_m;
        let wx = self.wrap(0, delta[0]);
        let wy = self.wrap(1, delta[1]);
        let wz = self.wrap(2, delta[2]);
        let mut f = [0.0; 3];
        let mut e = 0.0;
        let (lox, hix) = self.image_range(0, wx, rc2);
        for nx in lox..=hix {
            let dx = wx + nx as f64 * px;
            let left_x = rc2 - dx * dx;
            if left_x <= 0.0 {
                continue;
            }
            let (loy, hiy) = self.image_range(1, wy, left_x);
            for ny in loy..=hiy {
                let dy = wy + ny as f64 * py;
                let dxy2 = dx * dx + dy * dy;
                if dxy2 >= rc2 {
                    continue;
                }
                let (loz, hiz) = self.image_range(2, wz, rc2 - dxy2);
                // Along the z images dx and dy are fixed: sum the factors, multiply once.
                let (mut s_sum, mut sz_sum) = (0.0, 0.0);
                for nz in loz..=hiz {
                    let dz = wz + nz as f64 * pz;
                    let r2 = dxy2 + dz * dz;
                    // r2 == 0: a particle's own image at the origin (or coincident centres).
                    if r2 >= rc2 || r2 == 0.0 {
                        continue;
                    }
                    let inv_r = 1.0 / r2.sqrt();
                    let r = r2 * inv_r;
                    let (fr, er) = law.eval(r, inv_r);
                    let s = (fr - fc) * inv_r;
                    s_sum += s;
                    sz_sum += s * dz;
                    e += er - ec + (r - rc) * fc;
                }
                f[0] += s_sum * dx;
                f[1] += s_sum * dy;
                f[2] += sz_sum;
            }
        }
        (f, e)
    }

    /// The shifted law of one image at separation `d` (m) for k_e |Q1 Q2| = 1: (force on i,
    /// energy), zero beyond the cutoff or at zero distance.
    #[inline(always)]
    fn one_image<L: RadialLaw>(&self, law: L, d: [f64; 3]) -> ([f64; 3], f64) {
        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        if r2 >= self.cutoff2_m2 || r2 == 0.0 {
            return ([0.0; 3], 0.0);
        }
        let (rc, fc) = (self.cutoff_m, self.force_at_cutoff);
        let inv_r = 1.0 / r2.sqrt();
        let r = r2 * inv_r;
        let (fr, er) = law.eval(r, inv_r);
        let s = (fr - fc) * inv_r;
        (
            [s * d[0], s * d[1], s * d[2]],
            er - self.energy_at_cutoff + (r - rc) * fc,
        )
    }

    /// The component `d` along axis `k`, wrapped to the nearest image (|w| <= L/2) on a
    /// periodic axis.
    #[inline(always)]
    fn wrap(&self, k: usize, d: f64) -> f64 {
        match self.axis_mode[k] {
            AxisMode::Free => d,
            AxisMode::NearestImage | AxisMode::AllImages => {
                d - self.period_m[k] * round_to_int(d * self.inv_period_m[k]) as f64
            }
        }
    }

    /// Image indices n along axis `k` with (w + n L)^2 < `left2` (the squared distance the
    /// outer axes leave), possibly empty (lo > hi). A free axis and a nearest-image axis (period
    /// at least 2 r_c: only the image at |w| <= L/2 can be within r_c) have the one candidate 0,
    /// tested by the caller; only a period shorter than 2 r_c costs a square root here.
    #[inline(always)]
    fn image_range(&self, k: usize, w: f64, left2: f64) -> (i32, i32) {
        match self.axis_mode[k] {
            AxisMode::Free | AxisMode::NearestImage => (0, 0),
            AxisMode::AllImages => {
                let h = left2.sqrt();
                let inv_l = self.inv_period_m[k];
                (ceil_to_int((-h - w) * inv_l), floor_to_int((h - w) * inv_l))
            }
        }
    }

    /// Adds the Coulomb force on every particle, N, to `forces` (it does not zero them).
    /// `positions` (m, raw: periodic axes need not be wrapped) and `charges` (C) are per slot.
    /// Uses and updates the caller's reusable `cells`. Deterministic; Newton's third law exact.
    pub fn add_forces<X: Point, F: IndexMut<usize, Output = f64>>(
        &self,
        positions: &[X],
        charges: &[f64],
        forces: &mut [F],
        cells: &mut CoulombCells,
    ) -> CoulombPassStats {
        assert_eq!(positions.len(), forces.len(), "one force per particle");
        cells.build(self, positions, charges);
        let candidate_pairs = with_kernel!(self, |law, images| self
            .accumulate_forces(law, images, cells));
        cells.add_to(forces);
        CoulombPassStats { candidate_pairs }
    }

    /// [`Self::add_forces`] with the pair forces computed on rayon's current pool, bit for
    /// bit the same result. The cell pairs are taken in windows of about [`PAIR_WINDOW`] particle
    /// pairs: each window's pair forces go to a buffer in parallel, in pass order, then are
    /// summed onto the particles in that order on the calling thread (so at most a window's
    /// buffer is held). With one thread, or fewer than [`PARALLEL_FROM_PAIRS`] pairs, it is
    /// `add_forces`.
    #[cfg(feature = "parallel")]
    pub fn add_forces_parallel<X: Point, F: IndexMut<usize, Output = f64>>(
        &self,
        positions: &[X],
        charges: &[f64],
        forces: &mut [F],
        cells: &mut CoulombCells,
    ) -> CoulombPassStats {
        assert_eq!(positions.len(), forces.len(), "one force per particle");
        cells.build(self, positions, charges);
        let total = cells.grid.blocks(&mut cells.blocks);
        let candidate_pairs = if rayon::current_num_threads() > 1 && total >= PARALLEL_FROM_PAIRS {
            with_kernel!(self, |law, images| self
                .accumulate_forces_parallel(law, images, cells));
            total
        } else {
            with_kernel!(self, |law, images| self
                .accumulate_forces(law, images, cells))
        };
        cells.add_to(forces);
        CoulombPassStats { candidate_pairs }
    }

    /// The force of one pair of sorted positions, N, on `a` (`b` receives its negative): what
    /// both the serial and the parallel pass add.
    #[inline(always)]
    fn sorted_pair_force<L: RadialLaw, I: ImageRule>(
        &self,
        law: L,
        images: I,
        pos: &[[f64; 3]],
        charge: &[f64],
        a: usize,
        b: usize,
    ) -> Option<[f64; 3]> {
        let qq = charge[a] * charge[b];
        if qq == 0.0 {
            return None;
        }
        let (pa, pb) = (pos[a], pos[b]);
        let (f, _) = images.pair(self, law, [pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]]);
        let s = self.coulomb_constant * qq;
        Some([s * f[0], s * f[1], s * f[2]])
    }

    /// The parallel pass over `cells.blocks` (built by the caller).
    #[cfg(feature = "parallel")]
    fn accumulate_forces_parallel<L: RadialLaw + Sync, I: ImageRule + Sync>(
        &self,
        law: L,
        images: I,
        cells: &mut CoulombCells,
    ) {
        let CoulombCells {
            pos,
            charge,
            force,
            blocks,
            pair_force,
            ..
        } = cells;
        force.clear();
        force.resize(pos.len(), [0.0; 3]);
        let (pos, charge) = (&pos[..], &charge[..]);
        let pair = |a: usize, b: usize| {
            // A pair without charge adds nothing in the serial pass; +0 here adds nothing
            // either (the sums start at +0 and so are never -0).
            self.sorted_pair_force(law, images, pos, charge, a, b)
                .unwrap_or([0.0; 3])
        };
        let mut first = 0;
        while first < blocks.len() {
            // The window: whole blocks, at least one, up to PAIR_WINDOW pairs.
            let start = blocks[first].first;
            let mut end = first + 1;
            while end < blocks.len()
                && blocks[end].first + blocks[end].pairs() - start <= PAIR_WINDOW
            {
                end += 1;
            }
            let window = &blocks[first..end];
            let last = window[window.len() - 1];
            pair_force.clear();
            pair_force.resize((last.first + last.pairs() - start) as usize, [0.0; 3]);
            compute_window(window, pair_force, &pair);
            let mut k = 0;
            for block in window {
                block.for_each_pair(|a, b| {
                    let f = pair_force[k];
                    k += 1;
                    let fa = &mut force[a];
                    fa[0] += f[0];
                    fa[1] += f[1];
                    fa[2] += f[2];
                    let fb = &mut force[b];
                    fb[0] -= f[0];
                    fb[1] -= f[1];
                    fb[2] -= f[2];
                });
            }
            first = end;
        }
    }

    fn accumulate_forces<L: RadialLaw, I: ImageRule>(
        &self,
        law: L,
        images: I,
        cells: &mut CoulombCells,
    ) -> u64 {
        let CoulombCells {
            grid,
            pos,
            charge,
            force,
            ..
        } = cells;
        force.clear();
        force.resize(pos.len(), [0.0; 3]);
        grid.for_each_pair(|a, b| {
            let Some(f) = self.sorted_pair_force(law, images, pos, charge, a, b) else {
                return;
            };
            let fa = &mut force[a];
            fa[0] += f[0];
            fa[1] += f[1];
            fa[2] += f[2];
            let fb = &mut force[b];
            fb[0] -= f[0];
            fb[1] -= f[1];
            fb[2] -= f[2];
        })
    }

    /// Total shifted Coulomb energy of the set, J: the sum over unordered pairs of
    /// [`Self::pair_energy`] (the images of the rule). Excludes the constant self-image
    /// energies.
    pub fn total_energy<X: Point>(
        &self,
        positions: &[X],
        charges: &[f64],
        cells: &mut CoulombCells,
    ) -> f64 {
        assert_eq!(positions.len(), charges.len(), "one charge per particle");
        cells.build(self, positions, charges);
        with_kernel!(self, |law, images| self
            .accumulate_energy(law, images, cells))
    }

    fn accumulate_energy<L: RadialLaw, I: ImageRule>(
        &self,
        law: L,
        images: I,
        cells: &CoulombCells,
    ) -> f64 {
        let CoulombCells {
            grid, pos, charge, ..
        } = cells;
        let mut total = 0.0;
        grid.for_each_pair(|a, b| {
            let qq = charge[a] * charge[b];
            if qq == 0.0 {
                return;
            }
            let pa = pos[a];
            let pb = pos[b];
            let (_, e) = images.pair(self, law, [pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]]);
            total += self.coulomb_constant * qq * e;
        });
        total
    }

    /// Reference O(N^2) version of [`Self::add_forces`]: every pair i < j in slot order. For
    /// tests and small sets.
    pub fn add_forces_direct<X: Point, F: IndexMut<usize, Output = f64>>(
        &self,
        positions: &[X],
        charges: &[f64],
        forces: &mut [F],
    ) {
        assert_eq!(positions.len(), charges.len(), "one charge per particle");
        assert_eq!(positions.len(), forces.len(), "one force per particle");
        let n = positions.len();
        for i in 0..n {
            for j in i + 1..n {
                let (pi, pj) = (positions[i], positions[j]);
                let f = self.pair_force(
                    [pi[0] - pj[0], pi[1] - pj[1], pi[2] - pj[2]],
                    charges[i],
                    charges[j],
                );
                for k in 0..3 {
                    forces[i][k] += f[k];
                    forces[j][k] -= f[k];
                }
            }
        }
    }

    /// Reference O(N^2) version of [`Self::total_energy`].
    pub fn total_energy_direct<X: Point>(&self, positions: &[X], charges: &[f64]) -> f64 {
        assert_eq!(positions.len(), charges.len(), "one charge per particle");
        let n = positions.len();
        let mut total = 0.0;
        for i in 0..n {
            for j in i + 1..n {
                let (pi, pj) = (positions[i], positions[j]);
                total += self.pair_energy(
                    [pi[0] - pj[0], pi[1] - pj[1], pi[2] - pj[2]],
                    charges[i],
                    charges[j],
                );
            }
        }
        total
    }
}

// NOTE: rounding by truncating casts (one instruction each) rather than f64::round/floor/ceil,
// which the baseline x86-64 target (no SSE4.1) expands into longer sequences. The helpers
// saturate for huge arguments and map NaN to 0, after which a NaN distance still propagates
// into the force.

/// Nearest integer, halves away from zero (the wrap tolerates either choice at a tie).
#[inline(always)]
fn round_to_int(x: f64) -> i64 {
    (x + 0.5f64.copysign(x)) as i64
}

#[inline(always)]
fn floor_to_int(x: f64) -> i32 {
    let t = x as i32;
    if (t as f64) > x {
        t - 1
    } else {
        t
    }
}

#[inline(always)]
fn ceil_to_int(x: f64) -> i32 {
    let t = x as i32;
    if (t as f64) < x {
        t + 1
    } else {
        t
    }
}

/// The cell list of the whole-set pass: cells at least r_c wide along every axis, with the
/// particles' positions and charge magnitudes copied in cell order for locality. Owned by the
/// caller and reused between passes: once grown, a pass allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct CoulombCells {
    grid: CellGrid,
    /// Slot of the particle at each sorted position.
    order: Vec<usize>,
    /// Cell of each slot (scratch of the counting sort).
    cell_of: Vec<usize>,
    /// Positions, m, |charges|, C, and force accumulators, N, in sorted order.
    pos: Vec<[f64; 3]>,
    charge: Vec<f64>,
    force: Vec<[f64; 3]>,
    /// The parallel pass: the cell pairs in pass order, and one window's pair forces, N.
    #[cfg(feature = "parallel")]
    blocks: Vec<CellBlock>,
    #[cfg(feature = "parallel")]
    pair_force: Vec<[f64; 3]>,
}

/// Particle pairs from which `CoulombRepulsion::add_forces_parallel` hands the pass to the
/// pool: below it a hand-off costs more than a second thread saves (docs/BENCHMARKS.md,
/// "Two threads for the DEM of one case").
pub const PARALLEL_FROM_PAIRS: u64 = 4096;

/// Particle pairs per window of the parallel pass: 1.5 MB of pair forces, about a core's L2.
pub const PAIR_WINDOW: u64 = 1 << 16;

/// One pair of cells the pass visits: sorted positions `a0..a1` against `b0..b1`, or the pairs
/// within one cell when `b0 == a0`; `first` is the index of its first particle pair in the
/// pass order.
#[cfg(feature = "parallel")]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct CellBlock {
    a0: usize,
    a1: usize,
    b0: usize,
    b1: usize,
    first: u64,
}

#[cfg(feature = "parallel")]
impl CellBlock {
    fn within_one_cell(&self) -> bool {
        self.b0 == self.a0
    }

    fn pairs(&self) -> u64 {
        let n = (self.a1 - self.a0) as u64;
        match self.within_one_cell() {
            true => n * n.saturating_sub(1) / 2,
            false => n * (self.b1 - self.b0) as u64,
        }
    }

    /// The block's particle pairs in pass order (that of [`CellGrid::for_each_pair`]).
    #[inline(always)]
    fn for_each_pair(&self, mut visit: impl FnMut(usize, usize)) {
        if self.within_one_cell() {
            for i in self.a0..self.a1 {
                for j in i + 1..self.a1 {
                    visit(i, j);
                }
            }
        } else {
            for i in self.a0..self.a1 {
                for j in self.b0..self.b1 {
                    visit(i, j);
                }
            }
        }
    }
}

/// The pair forces of `blocks` into `out` (one entry per particle pair, in pass order), split
/// in halves by pair count onto rayon's pool down to blocks of a few thousand pairs.
#[cfg(feature = "parallel")]
fn compute_window(
    blocks: &[CellBlock],
    out: &mut [[f64; 3]],
    pair: &(impl Fn(usize, usize) -> [f64; 3] + Sync),
) {
    const LEAF_PAIRS: usize = 2048;
    if blocks.len() > 1 && out.len() > LEAF_PAIRS {
        let start = blocks[0].first;
        let half = start + out.len() as u64 / 2;
        let mid = blocks
            .partition_point(|b| b.first < half)
            .clamp(1, blocks.len() - 1);
        let (lo, hi) = out.split_at_mut((blocks[mid].first - start) as usize);
        rayon::join(
            || compute_window(&blocks[..mid], lo, pair),
            || compute_window(&blocks[mid..], hi, pair),
        );
        return;
    }
    let mut k = 0;
    for block in blocks {
        block.for_each_pair(|a, b| {
            out[k] = pair(a, b);
            k += 1;
        });
    }
}

#[derive(Debug, Clone, Default)]
struct CellGrid {
    /// Cells along x, y, z.
    dims: [usize; 3],
    periodic: [bool; 3],
    /// Sorted positions of cell c are cell_start[c]..cell_start[c + 1].
    cell_start: Vec<usize>,
}

impl CoulombCells {
    /// Adds the pass's force of each sorted position to its particle in `forces`.
    fn add_to<F: IndexMut<usize, Output = f64>>(&self, forces: &mut [F]) {
        for (s, &i) in self.order.iter().enumerate() {
            let f = self.force[s];
            let out = &mut forces[i];
            out[0] += f[0];
            out[1] += f[1];
            out[2] += f[2];
        }
    }

    pub fn new() -> Self {
        Self::default()
    }

    /// Cells along x, y, z of the last pass.
    pub fn dims(&self) -> [usize; 3] {
        self.grid.dims
    }

    /// Bins the particles. A periodic axis of length L gets floor(L / r_c) cells (at least one)
    /// and positions are taken modulo L; a free axis spans the particles' extent with cells no
    /// narrower than r_c. The total is capped near 2 N cells so a sparse set costs no more than
    /// a dense one.
    fn build<X: Point>(&mut self, rep: &CoulombRepulsion, positions: &[X], charges: &[f64]) {
        assert_eq!(positions.len(), charges.len(), "one charge per particle");
        let n = positions.len();
        let rc = rep.cutoff_m;
        let max_cells = 2 * n + 27;
        let mut lo = [0.0; 3];
        let mut extent = [0.0; 3];
        let mut dims = [1usize; 3];
        for k in 0..3 {
            let periodic = rep.inv_period_m[k] != 0.0;
            self.grid.periodic[k] = periodic;
            let len = if periodic {
                rep.period_m[k]
            } else {
                let (mut a, mut b) = (f64::INFINITY, f64::NEG_INFINITY);
                for p in positions {
                    a = a.min(p[k]);
                    b = b.max(p[k]);
                }
                lo[k] = a;
                b - a
            };
            extent[k] = len;
            if len.is_finite() && len > 0.0 {
                dims[k] = ((len / rc) as usize).clamp(1, max_cells);
            }
        }
        // Coarsen the finest axis until the cell count is bounded; cells only grow, so they
        // stay at least r_c wide.
        while dims[0] * dims[1] * dims[2] > max_cells {
            let k = (0..3).max_by_key(|&k| dims[k]).unwrap_or(0);
            dims[k] = dims[k].div_ceil(2);
        }
        self.grid.dims = dims;
        let mut scale = [0.0; 3];
        for k in 0..3 {
            if extent[k].is_finite() && extent[k] > 0.0 {
                scale[k] = dims[k] as f64 / extent[k];
            }
        }
        let cell_count = dims[0] * dims[1] * dims[2];
        self.cell_of.clear();
        for p in positions {
            let mut c = [0usize; 3];
            for k in 0..3 {
                let t = if self.grid.periodic[k] {
                    let s = p[k] * rep.inv_period_m[k];
                    (s - s.floor()) * dims[k] as f64
                } else {
                    (p[k] - lo[k]) * scale[k]
                };
                // `as usize` saturates (NaN -> 0); the clamp catches t == dims from round-off.
                c[k] = (t as usize).min(dims[k] - 1);
            }
            self.cell_of.push((c[0] * dims[1] + c[1]) * dims[2] + c[2]);
        }
        // Counting sort, stable in slot order: the pass order is fixed by the slots alone.
        let start = &mut self.grid.cell_start;
        start.clear();
        start.resize(cell_count + 1, 0);
        for &c in &self.cell_of {
            start[c + 1] += 1;
        }
        for c in 0..cell_count {
            start[c + 1] += start[c];
        }
        self.order.clear();
        self.order.resize(n, 0);
        // Use cell_start[c] as the fill cursor, then shift it back.
        for (i, &c) in self.cell_of.iter().enumerate() {
            self.order[start[c]] = i;
            start[c] += 1;
        }
        for c in (1..=cell_count).rev() {
            start[c] = start[c - 1];
        }
        start[0] = 0;
        self.pos.clear();
        self.charge.clear();
        for &i in &self.order {
            let x = &positions[i];
            self.pos.push([x[0], x[1], x[2]]);
            self.charge.push(charges[i].abs());
        }
    }
}

impl CellGrid {
    /// Calls `visit(a0..a1, b0..b1)` with the sorted-position ranges of every unordered pair of
    /// the same or neighbouring cells, the first cell not empty, each once (from its
    /// lower-numbered cell; a cell with itself gives `b0 == a0`), in a fixed order.
    #[inline]
    fn for_each_cell_pair(&self, mut visit: impl FnMut(usize, usize, usize, usize)) {
        let [nx, ny, nz] = self.dims;
        let start = &self.cell_start;
        for cx in 0..nx {
            let (bxs, kx) = neighbour_cells(cx, nx, self.periodic[0]);
            for cy in 0..ny {
                let (bys, ky) = neighbour_cells(cy, ny, self.periodic[1]);
                for cz in 0..nz {
                    let a = (cx * ny + cy) * nz + cz;
                    let (a0, a1) = (start[a], start[a + 1]);
                    if a0 == a1 {
                        continue;
                    }
                    let (bzs, kz) = neighbour_cells(cz, nz, self.periodic[2]);
                    for &bx in &bxs[..kx] {
                        for &by in &bys[..ky] {
                            for &bz in &bzs[..kz] {
                                let b = (bx * ny + by) * nz + bz;
                                if b >= a {
                                    visit(a0, a1, start[b], start[b + 1]);
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    /// Calls `visit(a, b)` (sorted positions, a before b within a cell) once for every
    /// unordered pair of particles in the same or neighbouring cells, in a fixed order, and
    /// returns the number of pairs visited.
    #[inline]
    fn for_each_pair(&self, mut visit: impl FnMut(usize, usize)) -> u64 {
        let mut count = 0u64;
        self.for_each_cell_pair(|a0, a1, b0, b1| {
            if b0 == a0 {
                for i in a0..a1 {
                    for j in i + 1..a1 {
                        visit(i, j);
                    }
                }
                count += ((a1 - a0) * (a1 - a0 - 1) / 2) as u64;
            } else {
                for i in a0..a1 {
                    for j in b0..b1 {
                        visit(i, j);
                    }
                }
                count += ((a1 - a0) * (b1 - b0)) as u64;
            }
        });
        count
    }
}

#[cfg(feature = "parallel")]
impl CellGrid {
    /// The cell pairs of [`Self::for_each_pair`], in its order, into `out` (cleared first),
    /// each with the index of its first particle pair; returns the particle pairs in all.
    fn blocks(&self, out: &mut Vec<CellBlock>) -> u64 {
        out.clear();
        let mut first = 0u64;
        self.for_each_cell_pair(|a0, a1, b0, b1| {
            let block = CellBlock {
                a0,
                a1,
                b0,
                b1,
                first,
            };
            let pairs = block.pairs();
            if pairs > 0 {
                out.push(block);
                first += pairs;
            }
        });
        first
    }
}

/// The distinct cells next to (and including) cell `c` of `n` along one axis. A periodic axis
/// wraps; with 1 or 2 cells the wrapped neighbours coincide, so they are listed once (each
/// cell pair must be visited once; all images are summed by the pair law).
#[inline]
fn neighbour_cells(c: usize, n: usize, periodic: bool) -> ([usize; 3], usize) {
    if periodic {
        match n {
            1 => ([0, 0, 0], 1),
            2 => ([0, 1, 0], 2),
            _ => ([(c + n - 1) % n, c, (c + 1) % n], 3),
        }
    } else {
        let mut out = [0; 3];
        let mut k = 0;
        if c > 0 {
            out[k] = c - 1;
            k += 1;
        }
        out[k] = c;
        k += 1;
        if c + 1 < n {
            out[k] = c + 1;
            k += 1;
        }
        (out, k)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Paper charge, C (cases 3-8).
    const Q: f64 = 1e-14;

    fn rep(
        cutoff_m: f64,
        debye_length_m: Option<f64>,
        periods_m: [Option<f64>; 3],
    ) -> CoulombRepulsion {
        rep_with(cutoff_m, debye_length_m, periods_m, CoulombImages::Sum, 1.0)
    }

    fn rep_with(
        cutoff_m: f64,
        debye_length_m: Option<f64>,
        periods_m: [Option<f64>; 3],
        images: CoulombImages,
        relative_permittivity: f64,
    ) -> CoulombRepulsion {
        let params = CoulombParams {
            cutoff_m,
            debye_length_m,
            periodicity: Periodicity::new(periods_m),
            images,
            relative_permittivity,
        };
        CoulombRepulsion::new(params, 0.0).unwrap()
    }

    /// Paper slab periods: y 1.2 mm, z 0.05 mm.
    const SLAB: [Option<f64>; 3] = [None, Some(1.2e-3), Some(0.05e-3)];

    fn norm(a: [f64; 3]) -> f64 {
        (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
    }

    fn diff(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
    }

    /// Small deterministic generator (no dependency): splitmix64 to [0, 1).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn random_set(n: usize, size_m: [f64; 3], seed: u64) -> (Vec<[f64; 3]>, Vec<f64>) {
        let mut rng = Rng(seed);
        let pos = (0..n)
            .map(|_| {
                [
                    rng.next() * size_m[0],
                    rng.next() * size_m[1],
                    rng.next() * size_m[2],
                ]
            })
            .collect();
        let q = (0..n).map(|_| Q * (0.1 + rng.next())).collect();
        (pos, q)
    }

    /// Reference: explicit sum over images n in -200..=200 per periodic axis, each kept if
    /// closer than r_c, with the shifted bare law written out independently.
    fn brute_force_bare(
        rc: f64,
        periods: [Option<f64>; 3],
        d: [f64; 3],
        qq: f64,
    ) -> ([f64; 3], f64) {
        let range = |k: usize| {
            if periods[k].is_some() {
                -200..=200
            } else {
                0..=0
            }
        };
        let l = |k: usize| periods[k].unwrap_or(0.0);
        let (mut f, mut e) = ([0.0; 3], 0.0);
        for nx in range(0) {
            for ny in range(1) {
                for nz in range(2) {
                    let r = [
                        d[0] + nx as f64 * l(0),
                        d[1] + ny as f64 * l(1),
                        d[2] + nz as f64 * l(2),
                    ];
                    let rn = norm(r);
                    if rn < rc && rn > 0.0 {
                        let mag = 1.0 / (rn * rn) - 1.0 / (rc * rc);
                        for k in 0..3 {
                            f[k] += COULOMB_CONSTANT_N_M2_C2 * qq * mag * r[k] / rn;
                        }
                        e += COULOMB_CONSTANT_N_M2_C2
                            * qq
                            * (1.0 / rn - 1.0 / rc + (rn - rc) / (rc * rc));
                    }
                }
            }
        }
        (f, e)
    }

    #[test]
    fn free_pair_is_seed_eq_15_minus_shift() {
        // Reference: paper eq. 15 with the shift F(r_c); relative 1e-14.
        let rc = 0.2e-3;
        let c = rep(rc, None, [None; 3]);
        let d = 20e-6;
        let f = c.pair_force([d, 0.0, 0.0], Q, -2.0 * Q);
        let expect = COULOMB_CONSTANT_N_M2_C2 * 2.0 * Q * Q * (1.0 / (d * d) - 1.0 / (rc * rc));
        assert!((f[0] - expect).abs() <= 1e-14 * expect, "{f:?} vs {expect}");
        assert_eq!((f[1], f[2]), (0.0, 0.0));
        // Repulsive whatever the signs (eq. 15 uses |Q1||Q2|).
        assert!(f[0] > 0.0);
        // Bias at contact is (d/rc)^2 = 1 %.
        assert!((c.shifted_force_bias(d) - 0.01).abs() < 1e-15);
    }

    #[test]
    fn force_is_minus_numerical_gradient_of_energy() {
        // Central differences with h = 1e-5 |delta|; tolerance relative 1e-6 on the vector.
        let cases = [
            (rep(0.2e-3, None, [None; 3]), [23e-6, -7e-6, 4e-6]),
            (rep(0.2e-3, Some(30e-6), [None; 3]), [23e-6, -7e-6, 4e-6]),
            (rep(0.2e-3, None, SLAB), [41e-6, 1.19e-3, 0.013e-3]),
            (rep(0.2e-3, Some(50e-6), SLAB), [-61e-6, 17e-6, 0.31e-3]),
            (
                rep(0.13e-3, None, [Some(0.25e-3), Some(0.3e-3), Some(0.05e-3)]),
                [0.1e-3, 0.02e-3, 0.01e-3],
            ),
            (
                rep_with(0.2e-3, None, SLAB, CoulombImages::Nearest, 1.0),
                [41e-6, 1.19e-3, 0.013e-3],
            ),
            (
                rep_with(0.2e-3, Some(50e-6), SLAB, CoulombImages::Nearest, 78.5),
                [-61e-6, 17e-6, 0.31e-3],
            ),
            (
                rep_with(0.2e-3, None, SLAB, CoulombImages::FreeSpace, 1.0),
                [41e-6, 50e-6, 13e-6],
            ),
            (
                rep_with(0.2e-3, Some(30e-6), SLAB, CoulombImages::FreeSpace, 78.5),
                [23e-6, -7e-6, 4e-6],
            ),
        ];
        for (c, d) in cases {
            let f = c.pair_force(d, Q, 0.7 * Q);
            let h = 1e-5 * norm(d);
            let mut g = [0.0; 3];
            for k in 0..3 {
                let (mut a, mut b) = (d, d);
                a[k] += h;
                b[k] -= h;
                g[k] = -(c.pair_energy(a, Q, 0.7 * Q) - c.pair_energy(b, Q, 0.7 * Q)) / (2.0 * h);
            }
            let err = norm(diff(f, g)) / norm(f);
            println!("gradient check at {d:?}: rel err {err:.2e}");
            assert!(
                err < 1e-6,
                "delta {d:?}: force {f:?}, -grad E {g:?}, rel err {err:e}"
            );
        }
    }

    #[test]
    fn image_sum_matches_brute_force_and_respects_cutoff() {
        // Reference: explicit image sum of +-200 periods; relative 1e-12.
        let rc = 0.2e-3;
        let c = rep(rc, None, SLAB);
        for d in [
            [30e-6, 0.0, 0.0],
            [30e-6, 5e-6, 17e-6],
            [0.15e-3, 1.1e-3, -3.3e-3],
            [0.199e-3, 0.0, 0.0],
        ] {
            let f = c.pair_force(d, Q, Q);
            let e = c.pair_energy(d, Q, Q);
            let (fb, eb) = brute_force_bare(rc, SLAB, d, Q * Q);
            assert!(
                norm(diff(f, fb)) <= 1e-12 * norm(fb),
                "{d:?}: {f:?} vs {fb:?}"
            );
            assert!((e - eb).abs() <= 1e-12 * eb.abs(), "{d:?}: {e} vs {eb}");
        }
        // Beyond the cutoff in the plane: no image is within r_c, nothing at all.
        let far = [0.2e-3 * (1.0 + 1e-12), 0.0, 0.0];
        assert_eq!(c.pair_force(far, Q, Q), [0.0; 3]);
        assert_eq!(c.pair_energy(far, Q, Q), 0.0);
        // Free space, just inside and just beyond.
        let free = rep(rc, None, [None; 3]);
        assert_eq!(
            free.pair_force([0.0, 0.0, rc * (1.0 + 1e-12)], Q, Q),
            [0.0; 3]
        );
        assert!(free.pair_force([0.0, 0.0, rc * 0.999], Q, Q)[2] > 0.0);
        // The shifted force and energy go to zero continuously at r_c.
        let near = free.pair_force([0.0, 0.0, rc * (1.0 - 1e-9)], Q, Q)[2];
        assert!(near < 1e-8 * free.pair_force([0.0, 0.0, 20e-6], Q, Q)[2]);
    }

    /// In the slab a partner and its z images act like a line charge (density Q / L): the uncut
    /// force at in-plane distance s >> L is 2 k Q^2 / (L s). Integrating the shifted law over
    /// the images within r_c (h = sqrt(r_c^2 - s^2)) keeps the fraction
    /// sqrt(1 - s^2/r_c^2) - (s^2/r_c^2) asinh(h/s). Reference: that integral; tolerance 1e-2
    /// relative (the image sum is a quadrature of the integral with spacing L; its error comes
    /// from the kink of the shifted force at the cutoff and from s being only 1.2-3 L).
    #[test]
    fn slab_images_act_as_a_cut_line_charge() {
        let (rc, l) = (0.2e-3, 0.05e-3);
        let c = rep(rc, None, SLAB);
        for s_m in [60e-6, 100e-6, 150e-6] {
            let f = c.pair_force([s_m, 0.0, 0.0], Q, Q)[0];
            let line = 2.0 * COULOMB_CONSTANT_N_M2_C2 * Q * Q / (l * s_m);
            let h = (rc * rc - s_m * s_m).sqrt();
            let x = s_m * s_m / (rc * rc);
            let fraction = (1.0 - x).sqrt() - x * (h / s_m).asinh();
            let err = (f / line - fraction).abs() / fraction;
            println!(
                "s = {s_m:e} m: F / line {:.5}, integral {fraction:.5}, rel err {err:.2e}",
                f / line
            );
            assert!(
                err < 1e-2,
                "s {s_m:e}: F / line {} vs {fraction}, rel err {err:e}",
                f / line
            );
        }
    }

    #[test]
    fn nine_images_along_the_thin_z_period() {
        // In-plane offset 1 um, dz = 10 um: images of j at dz = -190, -140, ..., 160 um are
        // within r_c = 0.2 mm (210 um is not): 8 images. Reference: the explicit sum written
        // with the closed form E_sf = k q q (1/r - 2/r_c + r/r_c^2); relative 1e-13.
        let rc = 0.2e-3;
        let c = rep(rc, None, SLAB);
        let d = [1e-6, 0.0, 10e-6];
        let e = c.pair_energy(d, Q, Q);
        let mut count = 0;
        let mut sum = 0.0;
        for n in -10..=10 {
            let r = norm([d[0], 0.0, d[2] + n as f64 * 50e-6]);
            if r < rc {
                count += 1;
                sum += COULOMB_CONSTANT_N_M2_C2 * Q * Q * (1.0 / r - 2.0 / rc + r / (rc * rc));
            }
        }
        assert_eq!(count, 8);
        assert!((e - sum).abs() <= 1e-13 * sum);
    }

    #[test]
    fn image_sum_is_symmetric() {
        // Tolerance: relative 1e-13 (summation order differs between the compared calls).
        let c = rep(0.2e-3, None, SLAB);
        let d = [37e-6, -12e-6, 13e-6];
        let f = c.pair_force(d, Q, Q);
        // Newton's third law for the pair law: swapping i and j flips the force.
        let g = c.pair_force([-d[0], -d[1], -d[2]], Q, Q);
        assert!(norm([f[0] + g[0], f[1] + g[1], f[2] + g[2]]) <= 1e-13 * norm(f));
        // Shifting j by whole periods (raw, unwrapped positions) changes nothing.
        let shifted = c.pair_force([d[0], d[1] + 3.0 * 1.2e-3, d[2] - 7.0 * 0.05e-3], Q, Q);
        assert!(norm(diff(f, shifted)) <= 1e-12 * norm(f));
        // Mirror in z: the z force flips, the rest is unchanged.
        let m = c.pair_force([d[0], d[1], -d[2]], Q, Q);
        assert!((m[2] + f[2]).abs() <= 1e-13 * norm(f) && (m[0] - f[0]).abs() <= 1e-13 * norm(f));
        // Half a period apart in z with no in-plane offset: the images balance, no z force.
        let half = c.pair_force([20e-6, 0.0, 25e-6], Q, Q);
        assert!(half[2].abs() <= 1e-13 * norm(half), "{half:?}");
        // Own images: zero force (to round-off: +n and -n images are added in turn), constant
        // energy.
        let own = norm(c.pair_force([0.0; 3], Q, Q));
        assert!(own <= 1e-15 * norm(f), "{own:e}");
        assert!(c.self_image_energy(Q) > 0.0);
        assert_eq!(rep(0.2e-3, None, [None; 3]).self_image_energy(Q), 0.0);
    }

    #[test]
    fn debye_form_reduces_to_coulomb_for_long_screening() {
        // With the shifted cutoff the differences are O((r_c / lambda)^3) (module docs): they
        // must fall by more than 500 per decade of lambda (measured: 1000) and be below 1e-10
        // relative, force and energy, from lambda = 1e3 r_c on.
        let rc = 0.2e-3;
        let bare = rep(rc, None, SLAB);
        let d = [31e-6, 4e-6, 9e-6];
        let fb = bare.pair_force(d, Q, Q);
        let eb = bare.pair_energy(d, Q, Q);
        let mut last = f64::INFINITY;
        for lambda_over_rc in [1e1, 1e2, 1e3, 1e4, 1e5] {
            let s = rep(rc, Some(lambda_over_rc * rc), SLAB);
            let err = norm(diff(s.pair_force(d, Q, Q), fb)) / norm(fb);
            let err_e = (s.pair_energy(d, Q, Q) - eb).abs() / eb;
            println!(
                "lambda = {lambda_over_rc:e} r_c: force rel diff {err:.2e}, energy {err_e:.2e}"
            );
            assert!(
                err < last / 500.0 || err < 1e-13,
                "lambda/rc {lambda_over_rc}: {err:e} after {last:e}"
            );
            last = err;
            if lambda_over_rc >= 1e3 {
                assert!(err < 1e-10 && err_e < 1e-10, "{err:e} {err_e:e}");
            }
        }
        // And screening does weaken the force.
        let s = rep(rc, Some(20e-6), SLAB);
        assert!(norm(s.pair_force(d, Q, Q)) < 0.5 * norm(fb));
    }

    #[test]
    fn newton_third_law_is_exact_in_the_whole_set_pass() {
        let c = rep(0.2e-3, Some(80e-6), SLAB);
        let pos = vec![[10e-6, 1.19e-3, 0.01e-3], [40e-6, 0.02e-3, 0.3e-3]];
        let q = vec![Q, 0.4 * Q];
        let mut f = vec![[0.0; 3]; 2];
        c.add_forces(&pos, &q, &mut f, &mut CoulombCells::new());
        assert!(norm(f[0]) > 0.0);
        assert_eq!(f[0], [-f[1][0], -f[1][1], -f[1][2]]);
    }

    /// Cell list against the direct sum on several geometries: periodic axes with 1, 2 and
    /// >= 3 cells, free axes, raw (unwrapped) positions. Tolerance: 1e-12 of the largest force.
    #[test]
    fn cell_list_matches_direct_sum_and_conserves_momentum() {
        /// Cutoff, Debye length, periods, size of the box the particles are placed in.
        type Geometry = (f64, Option<f64>, [Option<f64>; 3], [f64; 3]);
        let geometries: [Geometry; 4] = [
            // The paper's slab, x free.
            (0.2e-3, None, SLAB, [1.0e-3, 1.2e-3, 0.05e-3]),
            // Fully periodic box: 2 cells along x (L / r_c = 2.5), 1 along z.
            (
                0.1e-3,
                Some(40e-6),
                [Some(0.25e-3), Some(0.6e-3), Some(0.05e-3)],
                [0.25e-3, 0.6e-3, 0.05e-3],
            ),
            // Cutoff longer than every period: one cell, many images per axis.
            (
                0.12e-3,
                None,
                [Some(0.1e-3), Some(0.08e-3), Some(0.05e-3)],
                [0.1e-3, 0.08e-3, 0.05e-3],
            ),
            // Free space.
            (0.15e-3, None, [None; 3], [0.6e-3, 0.5e-3, 0.4e-3]),
        ];
        // Each geometry with each image rule.
        let rules = [
            CoulombImages::Sum,
            CoulombImages::Nearest,
            CoulombImages::FreeSpace,
        ];
        let cases = geometries
            .into_iter()
            .enumerate()
            .flat_map(|(g, geometry)| rules.map(move |images| (g, geometry, images)));
        for (g, (rc, lambda, periods, size), images) in cases {
            let c = rep_with(rc, lambda, periods, images, 1.0);
            let (mut pos, q) = random_set(300, size, 7 + g as u64);
            // Unwrap some positions by whole periods: the pass must not care.
            for (i, p) in pos.iter_mut().enumerate() {
                for k in 0..3 {
                    if let Some(l) = periods[k] {
                        p[k] += ((i % 5) as f64 - 2.0) * l;
                    }
                }
            }
            let mut cells = CoulombCells::new();
            let mut f = vec![[0.0; 3]; pos.len()];
            let stats = c.add_forces(&pos, &q, &mut f, &mut cells);
            let mut fd = vec![[0.0; 3]; pos.len()];
            c.add_forces_direct(&pos, &q, &mut fd);
            let fmax = fd.iter().map(|&v| norm(v)).fold(0.0, f64::max);
            let abs_sum: f64 = f.iter().map(|&v| norm(v)).sum();
            assert!(fmax > 0.0);
            for i in 0..pos.len() {
                assert!(
                    norm(diff(f[i], fd[i])) <= 1e-12 * fmax,
                    "geometry {g} {images:?}, particle {i}: {:?} vs {:?}",
                    f[i],
                    fd[i]
                );
            }
            // Momentum: the forces sum to zero to round-off.
            let mut total = [0.0; 3];
            for v in &f {
                for k in 0..3 {
                    total[k] += v[k];
                }
            }
            assert!(
                norm(total) <= 1e-14 * abs_sum,
                "geometry {g} {images:?}: total {total:?}, sum |f| {abs_sum:e}"
            );
            // Energy: cell list equals direct.
            let e = c.total_energy(&pos, &q, &mut cells);
            let ed = c.total_energy_direct(&pos, &q);
            let max_dev = (0..pos.len())
                .map(|i| norm(diff(f[i], fd[i])))
                .fold(0.0, f64::max);
            println!(
                "geometry {g} {images:?}: cells {:?}, cells vs direct {:.2e} of max |f|, |sum f| {:.2e} of \
                 sum |f|, energy rel diff {:.2e}",
                cells.dims(),
                max_dev / fmax,
                norm(total) / abs_sum,
                (e - ed).abs() / ed.abs()
            );
            assert!(
                (e - ed).abs() <= 1e-12 * ed.abs(),
                "geometry {g} {images:?}: {e} vs {ed}"
            );
            // Deterministic: a second pass with the reused cells is bit-for-bit the same.
            let mut f2 = vec![[0.0; 3]; pos.len()];
            assert_eq!(c.add_forces(&pos, &q, &mut f2, &mut cells), stats);
            assert_eq!(f, f2);
        }
    }

    /// The parallel pass is the serial pass bit for bit, on two threads, over several windows
    /// (about 2e6 pairs), for every image rule, bare and screened, with an uncharged particle
    /// among them; and a set below the hand-off threshold as well.
    #[cfg(feature = "parallel")]
    #[test]
    fn the_parallel_pass_is_the_serial_pass_bit_for_bit() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        for (n, seed) in [(3000, 7), (40, 8)] {
            let (pos, mut q) = random_set(n, [0.6e-3, 1.2e-3, 0.05e-3], seed);
            q[n / 2] = 0.0;
            for images in [
                CoulombImages::Sum,
                CoulombImages::Nearest,
                CoulombImages::FreeSpace,
            ] {
                for debye in [None, Some(50e-6)] {
                    let c = rep_with(0.2e-3, debye, SLAB, images, 1.0);
                    let mut serial = vec![[0.0; 3]; n];
                    let s = c.add_forces(&pos, &q, &mut serial, &mut CoulombCells::new());
                    let mut cells = CoulombCells::new();
                    let mut parallel = vec![[0.0; 3]; n];
                    let p =
                        pool.install(|| c.add_forces_parallel(&pos, &q, &mut parallel, &mut cells));
                    assert_eq!(s, p, "{n} {images:?} {debye:?}");
                    if n > 1000 {
                        assert!(s.candidate_pairs > 4 * PAIR_WINDOW, "{s:?}");
                    } else {
                        assert!(s.candidate_pairs < PARALLEL_FROM_PAIRS, "{s:?}");
                    }
                    let bits = |f: &[[f64; 3]]| {
                        f.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>()
                    };
                    assert!(bits(&serial) == bits(&parallel), "{n} {images:?} {debye:?}");
                    assert!(serial.iter().filter(|f| f[0] != 0.0).count() > n / 2);
                }
            }
        }
    }

    #[test]
    fn add_forces_adds_to_existing_forces() {
        let c = rep(0.2e-3, None, [None; 3]);
        let pos = vec![[0.0; 3], [30e-6, 0.0, 0.0]];
        let q = vec![Q, Q];
        let mut f = vec![[1.0, 2.0, 3.0]; 2];
        c.add_forces(&pos, &q, &mut f, &mut CoulombCells::new());
        let p = c.pair_force([-30e-6, 0.0, 0.0], Q, Q);
        assert_eq!(f[0], [1.0 + p[0], 2.0, 3.0]);
    }

    #[test]
    fn cutoff_within_contact_range_is_refused_with_the_scene_key() {
        let params = CoulombParams {
            cutoff_m: 15e-6,
            debye_length_m: None,
            periodicity: Periodicity::NONE,
            images: CoulombImages::Sum,
            relative_permittivity: 1.0,
        };
        let err = CoulombRepulsion::new(params, 20e-6).unwrap_err();
        assert_eq!(
            err,
            CoulombError::CutoffWithinContact {
                cutoff_m: 15e-6,
                contact_range_m: 20e-6
            }
        );
        let msg = err.to_string();
        assert!(
            msg.contains("dem.coulomb.cutoff_m") && msg.contains("raise"),
            "{msg}"
        );
        // Equal to the contact range is not beyond it either.
        assert!(CoulombRepulsion::new(
            CoulombParams {
                cutoff_m: 20e-6,
                ..params
            },
            20e-6
        )
        .is_err());
        assert!(CoulombRepulsion::new(
            CoulombParams {
                cutoff_m: 0.2e-3,
                ..params
            },
            20e-6
        )
        .is_ok());
    }

    #[test]
    fn bad_parameters_name_their_key() {
        let ok = CoulombParams {
            cutoff_m: 0.2e-3,
            debye_length_m: None,
            periodicity: Periodicity::new(SLAB),
            images: CoulombImages::Sum,
            relative_permittivity: 1.0,
        };
        let cases = [
            (
                CoulombParams {
                    cutoff_m: -1.0,
                    ..ok
                },
                "dem.coulomb.cutoff_m",
            ),
            (
                CoulombParams {
                    cutoff_m: f64::NAN,
                    ..ok
                },
                "dem.coulomb.cutoff_m",
            ),
            (
                CoulombParams {
                    debye_length_m: Some(0.0),
                    ..ok
                },
                "dem.coulomb.debye_length_m",
            ),
            (
                CoulombParams {
                    periodicity: Periodicity::new([None, Some(0.0), None]),
                    ..ok
                },
                "along y",
            ),
            (
                CoulombParams {
                    relative_permittivity: 0.0,
                    ..ok
                },
                "dem.coulomb.relative_permittivity = 0",
            ),
            (
                CoulombParams {
                    relative_permittivity: -78.5,
                    ..ok
                },
                "dem.coulomb.relative_permittivity = -78.5",
            ),
            (
                CoulombParams {
                    relative_permittivity: f64::NAN,
                    ..ok
                },
                "dem.coulomb.relative_permittivity = NaN",
            ),
            (
                CoulombParams {
                    relative_permittivity: f64::INFINITY,
                    ..ok
                },
                "dem.coulomb.relative_permittivity = inf",
            ),
        ];
        for (p, key) in cases {
            let msg = CoulombRepulsion::new(p, 20e-6).unwrap_err().to_string();
            assert!(msg.contains(key), "{msg}");
        }
    }

    /// `images = "sum"` in vacuum is the pass as it was before the option existed, bit for
    /// bit: the bits of pair forces and energies, and a digest of a whole-set pass and its
    /// energy, recorded from that pass (paper slab, bare and screened).
    #[test]
    fn the_default_image_sum_in_vacuum_keeps_its_bits() {
        let pairs: [([f64; 3], [u64; 4]); 3] = [
            (
                [30e-6, 5e-6, 17e-6],
                [
                    0x3e08437dbdb877db,
                    0x3de02cfe7e7afa93,
                    0x3dd33ee180f2f65c,
                    0x3d1f41b6a6741669,
                ],
            ),
            (
                [0.15e-3, 1.1e-3, -3.3e-3],
                [
                    0x3d9d20e040b9ad0a,
                    0xbd936b402b267354,
                    0x0,
                    0x3c91de1af2a21b2b,
                ],
            ),
            (
                [20e-6, 0.0, 0.0],
                [
                    0x3e1dac5d06871a90,
                    0x0,
                    0x3a6735f3ada8ccb9,
                    0x3d2750283c6ce134,
                ],
            ),
        ];
        let screened: [[u64; 4]; 3] = [
            [
                0x3e03eda71ac1e59b,
                0x3dda923423ad3225,
                0x3dd24c7bb65565b2,
                0x3d1381112d1f9a62,
            ],
            [
                0x3d7ec3703b73c9cb,
                0xbd74824ad24d3129,
                0x0,
                0x3c7249a17d9fc1f2,
            ],
            [
                0x3e1b713af53a4707,
                0x0,
                0xba7fea2f0ec8197e,
                0x3d20a20aee03a62e,
            ],
        ];
        let bits = |c: &CoulombRepulsion, d: [f64; 3]| {
            let f = c.pair_force(d, Q, 0.7e-14);
            let e = c.pair_energy(d, Q, 0.7e-14);
            [f[0].to_bits(), f[1].to_bits(), f[2].to_bits(), e.to_bits()]
        };
        let bare = rep_with(0.2e-3, None, SLAB, CoulombImages::Sum, 1.0);
        let yukawa = rep_with(0.2e-3, Some(50e-6), SLAB, CoulombImages::Sum, 1.0);
        for (k, (d, expect)) in pairs.into_iter().enumerate() {
            assert_eq!(bits(&bare, d), expect, "bare, {d:?}");
            assert_eq!(bits(&yukawa, d), screened[k], "screened, {d:?}");
        }
        let passes = [(bare, 0xdd16dcd769947f2e_u64, 0x3da519a1f57ce891_u64)];
        let passes = passes
            .into_iter()
            .chain([(yukawa, 0x45887baf4327555f, 0x3d966bb053d7ed89)]);
        for (c, digest, energy) in passes {
            let (pos, q) = random_set(300, [1.0e-3, 1.2e-3, 0.05e-3], 11);
            let mut f = vec![[0.0; 3]; pos.len()];
            c.add_forces(&pos, &q, &mut f, &mut CoulombCells::new());
            let e = c.total_energy(&pos, &q, &mut CoulombCells::new());
            let h = f
                .iter()
                .flatten()
                .fold(0u64, |h, x| h.rotate_left(5) ^ x.to_bits());
            assert_eq!((h, e.to_bits()), (digest, energy));
        }
    }

    /// `images = "none"` across the slab's y seam: particles at y = 0.01 mm and y = 1.19 mm
    /// are 20 um apart through the seam but 1.18 mm apart directly, and the direct separation
    /// is the one that acts, with no image along z either. Reference: the shifted law of paper
    /// eq. 15 at the direct distance, k q_i q_j / eps_r (1/d^2 - 1/r_c^2) along x_i - x_j, with
    /// a cutoff beyond it; relative 1e-14.
    #[test]
    fn free_space_acts_at_the_direct_distance_across_a_seam() {
        let rc = 2e-3;
        let (qi, qj) = (Q, 0.7 * Q);
        for eps_r in [1.0, 78.5] {
            let c = rep_with(rc, None, SLAB, CoulombImages::FreeSpace, eps_r);
            let delta = [25e-6, 0.01e-3 - 1.19e-3, 10e-6];
            let d = norm(delta);
            let mag =
                COULOMB_CONSTANT_N_M2_C2 * qi * qj / eps_r * (1.0 / (d * d) - 1.0 / (rc * rc));
            let f = c.pair_force(delta, qi, qj);
            let expect = delta.map(|x| mag * x / d);
            assert!(
                norm(diff(f, expect)) <= 1e-14 * mag,
                "eps_r {eps_r}: {f:?} vs {expect:?}"
            );
            let e = c.pair_energy(delta, qi, qj);
            let e_expect = COULOMB_CONSTANT_N_M2_C2 * qi * qj / eps_r * (1.0 - d / rc).powi(2) / d;
            assert!(
                (e - e_expect).abs() <= 1e-13 * e_expect,
                "{e} vs {e_expect}"
            );
            // The seam is ignored: within the default cutoff the pair does not interact at all,
            // and a particle has no images of itself.
            let short = rep_with(0.2e-3, None, SLAB, CoulombImages::FreeSpace, eps_r);
            assert_eq!(short.pair_force(delta, qi, qj), [0.0; 3]);
            assert_eq!(short.self_image_energy(Q), 0.0);
        }
    }

    /// `images = "nearest"` in the slab: the pair above, 20 um apart through the y seam, and
    /// 10 um apart in z (its z images at -40 um, +60 um, ... do not act). Reference: the
    /// shifted law at the minimum-image separation (25, 20, 10) um; relative 1e-14. The image
    /// sum of the same pair is larger (its z images push too), by more than 1 %.
    #[test]
    fn nearest_image_acts_at_the_minimum_image_distance() {
        let rc = 0.2e-3;
        for eps_r in [1.0, 78.5] {
            let c = rep_with(rc, None, SLAB, CoulombImages::Nearest, eps_r);
            let delta = [25e-6, 0.01e-3 - 1.19e-3, 10e-6 + 3.0 * 0.05e-3];
            let nearest = [25e-6, 20e-6, 10e-6];
            let d = norm(nearest);
            let mag = COULOMB_CONSTANT_N_M2_C2 * Q * Q / eps_r * (1.0 / (d * d) - 1.0 / (rc * rc));
            let f = c.pair_force(delta, Q, Q);
            let expect = nearest.map(|x| mag * x / d);
            assert!(
                norm(diff(f, expect)) <= 1e-14 * mag,
                "eps_r {eps_r}: {f:?} vs {expect:?}"
            );
            let sum = rep_with(rc, None, SLAB, CoulombImages::Sum, eps_r).pair_force(delta, Q, Q);
            assert!(norm(diff(sum, f)) > 1e-2 * mag, "{sum:?} vs {f:?}");
            assert_eq!(c.self_image_energy(Q), 0.0);
        }
        // With every period at least 2 r_c there is one image within reach: the nearest image
        // and the image sum agree (relative 1e-15).
        let wide = [Some(0.5e-3), Some(0.5e-3), None];
        let (n, s) = (
            rep_with(rc, None, wide, CoulombImages::Nearest, 1.0),
            rep_with(rc, None, wide, CoulombImages::Sum, 1.0),
        );
        let delta = [0.47e-3, 30e-6, 5e-6];
        let (fn_, fs) = (n.pair_force(delta, Q, Q), s.pair_force(delta, Q, Q));
        assert!(norm(fs) > 0.0 && norm(diff(fn_, fs)) <= 1e-15 * norm(fs));
        assert_eq!(n.ambiguous_nearest_image(), None);
        assert_eq!(
            rep_with(rc, None, SLAB, CoulombImages::Nearest, 1.0).ambiguous_nearest_image(),
            Some(('z', 0.05e-3))
        );
    }

    /// The medium divides every force and energy by eps_r, whatever the image rule and the
    /// screening. Reference: the vacuum values / 78.5; relative 1e-15 (one extra rounding).
    #[test]
    fn permittivity_scales_force_and_energy_by_its_inverse() {
        let eps_r = 78.5;
        let d = [31e-6, 4e-6, 9e-6];
        for images in [
            CoulombImages::Sum,
            CoulombImages::Nearest,
            CoulombImages::FreeSpace,
        ] {
            for debye in [None, Some(50e-6)] {
                let vacuum = rep_with(0.2e-3, debye, SLAB, images, 1.0);
                let water = rep_with(0.2e-3, debye, SLAB, images, eps_r);
                let (f0, f) = (vacuum.pair_force(d, Q, Q), water.pair_force(d, Q, Q));
                let (e0, e) = (vacuum.pair_energy(d, Q, Q), water.pair_energy(d, Q, Q));
                let scaled = f0.map(|x| x / eps_r);
                assert!(
                    norm(diff(f, scaled)) <= 1e-15 * norm(scaled),
                    "{images:?} {debye:?}: {f:?} vs {scaled:?}"
                );
                assert!((e - e0 / eps_r).abs() <= 1e-15 * e0 / eps_r, "{e} vs {e0}");
                // The whole-set pass too.
                let (pos, q) = random_set(50, [0.3e-3, 1.2e-3, 0.05e-3], 5);
                let (mut a, mut b) = (vec![[0.0; 3]; 50], vec![[0.0; 3]; 50]);
                vacuum.add_forces(&pos, &q, &mut a, &mut CoulombCells::new());
                water.add_forces(&pos, &q, &mut b, &mut CoulombCells::new());
                for (x, y) in a.iter().zip(&b) {
                    assert!(norm(diff(x.map(|v| v / eps_r), *y)) <= 1e-15 * norm(*x));
                }
            }
        }
    }

    #[test]
    fn cells_stay_at_least_a_cutoff_wide_and_bounded() {
        let rc = 0.2e-3;
        let c = rep(rc, None, SLAB);
        let (pos, q) = random_set(1000, [3.74e-3, 1.2e-3, 0.05e-3], 3);
        let mut cells = CoulombCells::new();
        let mut f = vec![[0.0; 3]; pos.len()];
        c.add_forces(&pos, &q, &mut f, &mut cells);
        // x: floor(extent / rc) = 18 (extent just under 3.74 mm); y: 1.2 mm / 0.2 mm is
        // 5.999... in floating point, so 5 cells of 0.24 mm; z: 1.
        assert_eq!(cells.dims(), [18, 5, 1]);
        // A sparse set with a tiny cutoff: the cell count is capped near 2 N.
        let tiny = rep(1e-9, None, [None; 3]);
        let pos = vec![[0.0; 3], [1.0, 1.0, 1.0], [0.5, 0.2, 0.9]];
        let mut f = vec![[0.0; 3]; 3];
        tiny.add_forces(&pos, &[Q; 3], &mut f, &mut cells);
        let [a, b, d] = cells.dims();
        assert!(a * b * d <= 2 * 3 + 27);
    }
}
