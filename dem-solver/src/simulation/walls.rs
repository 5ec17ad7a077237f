//! Particle-wall contacts: each particle against the walls within its reach, in wall order.

use super::params::DemParameters;
use super::state::DemState;
use super::{Scratch, World};
use crate::contact::{ContactForce, ContactModel, ContactState, PairGeometry};
use crate::particles::ParticleSet;
use crate::physics::LawTable;
use crate::walls::Wall;
use nalgebra::Vector3;
use rayon::prelude::*;

/// The particle-wall law of a force pass. `PRESENT` is false only for [`NoWalls`], so a scene
/// without walls (or without a contact law) compiles no wall code into its loops.
pub(crate) trait WallModel: ContactModel + Sync {
    const PRESENT: bool = true;
}

impl WallModel for crate::contact::HertzMindlin {}
impl<M: ContactModel + Sync> WallModel for crate::contact::WithWallCohesion<M> {}

/// No particle-wall law: the scene has no walls, or no `[dem.material]`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct NoWalls;

impl ContactModel for NoWalls {
    fn force(&self, _: &PairGeometry, _: &mut ContactState, _: f64) -> Option<ContactForce> {
        None
    }

    fn reach_m(&self, _: f64) -> f64 {
        0.0
    }
}

impl WallModel for NoWalls {
    const PRESENT: bool = false;
}

/// The walls' contacts with one particle, in wall order.
pub(super) struct WallPass<'a, M> {
    /// The law of each (particle material, wall material) pair.
    pub model: &'a LawTable<M>,
    pub walls: &'a [Wall],
    /// The material of each wall.
    pub wall_material: &'a [u16],
    pub periods: [Option<f64>; 3],
    pub dt: f64,
    /// `wall_near_start` and `wall_near` of the scratch when they cover every particle.
    pub near: Option<(&'a [u32], &'a [u16])>,
}

impl<'a, M: ContactModel> WallPass<'a, M> {
    /// The pass of one step, testing only the walls near each particle when they are known.
    pub fn new(
        model: &'a LawTable<M>,
        world: &'a World,
        params: &DemParameters,
        scratch: &'a Scratch,
        n: usize,
    ) -> Self {
        Self::with_near(
            model,
            world,
            params,
            (&scratch.wall_near_start, &scratch.wall_near),
            n,
        )
    }

    /// [`Self::new`] from the scratch's `wall_near_start` and `wall_near` alone.
    pub fn with_near(
        model: &'a LawTable<M>,
        world: &'a World,
        params: &DemParameters,
        (start, near): (&'a [u32], &'a [u16]),
        n: usize,
    ) -> Self {
        let near = (start.len() == n + 1).then_some((start, near));
        Self {
            model,
            walls: &world.walls,
            wall_material: &world.wall_material,
            periods: params.periods,
            dt: params.dt_s,
            near,
        }
    }

    /// Adds the walls' forces and torques on particle `i` (at `x`) to `force` and `torque`,
    /// updating its wall contacts `states`. Returns how many wall contacts it evaluated the
    /// law of (for the cost breakdown).
    #[inline(always)]
    pub fn add(
        &self,
        p: &ParticleSet,
        i: usize,
        x: &Vector3<f64>,
        states: &mut Vec<(u16, ContactState)>,
        force: &mut Vector3<f64>,
        torque: &mut Vector3<f64>,
    ) -> u64 {
        self.each(p, i, x, states, |f, t| {
            *force += f;
            *torque += t;
        })
    }

    /// [`Self::add`], handing each wall contact's force and torque on `i` to `apply` in wall
    /// order instead.
    #[inline(always)]
    pub fn each(
        &self,
        p: &ParticleSet,
        i: usize,
        x: &Vector3<f64>,
        states: &mut Vec<(u16, ContactState)>,
        mut apply: impl FnMut(Vector3<f64>, Vector3<f64>),
    ) -> u64 {
        let mut evaluated = 0;
        let (r, material) = (p.radius[i], p.material[i] as usize);
        let all = 0..self.walls.len() as u16;
        let near = self
            .near
            .map(|(start, near)| &near[start[i] as usize..start[i + 1] as usize]);
        let mut candidates = near.map(|n| n.iter().copied());
        let mut every = all.clone();
        let next = move || match candidates.as_mut() {
            Some(it) => it.next(),
            None => every.next(),
        };
        for w in std::iter::from_fn(next) {
            let (w, wall) = (w as usize, &self.walls[w as usize]);
            let model = self.model.get(material, self.wall_material[w] as usize);
            let reach = model.reach_m(r);
            let c = wall.contact(x, r, &self.periods);
            let slot = states.iter().position(|(k, _)| *k as usize == w);
            if c.overlap_m < -reach || (c.overlap_m < 0.0 && slot.is_none()) {
                if let Some(s) = slot {
                    states.swap_remove(s);
                }
                continue;
            }
            let nrm = c.normal;
            let cw = p.omega[i].cross(&nrm);
            let geometry = PairGeometry {
                overlap_m: c.overlap_m,
                normal: nrm,
                rel_velocity_m_s: p.velocity[i] - cw * r,
                r_star_m: r,
                m_star_kg: p.mass[i],
            };
            let s = slot.unwrap_or_else(|| {
                states.push((w as u16, ContactState::default()));
                states.len() - 1
            });
            evaluated += 1;
            match model.force(&geometry, &mut states[s].1, self.dt) {
                Some(ContactForce { force_n: f, .. }) => apply(f, (nrm * -r).cross(&f)),
                None => {
                    states.swap_remove(s);
                }
            }
        }
        evaluated
    }
}

/// Wall contacts, particle by particle (each particle's walls in wall order, so the sums do
/// not depend on the thread count), in parallel unless the pool has one thread. (With one
/// thread and particle contacts, the pair pass does this particle by particle instead.)
/// Returns the wall contacts evaluated.
pub(super) fn wall_contacts<W: WallModel>(
    model: &LawTable<W>,
    world: &World,
    params: &DemParameters,
    state: &mut DemState,
    scratch: &Scratch,
) -> u64 {
    if !W::PRESENT {
        return 0;
    }
    let p = &state.particles;
    let pass = WallPass::new(model, world, params, scratch, p.len());
    type Slot<'a> = (
        usize,
        (
            (&'a mut Vec<(u16, ContactState)>, &'a mut Vector3<f64>),
            &'a mut Vector3<f64>,
        ),
    );
    let particle = |(i, ((states, force), torque)): Slot| {
        pass.add(p, i, &p.position[i], states, force, torque)
    };
    if rayon::current_num_threads() == 1 {
        // No hand-off to the pool's one worker and back, once per step.
        state
            .wall_states
            .iter_mut()
            .zip(state.force.iter_mut())
            .zip(state.torque.iter_mut())
            .enumerate()
            .map(particle)
            .sum()
    } else {
        state
            .wall_states
            .par_iter_mut()
            .zip(state.force.par_iter_mut())
            .zip(state.torque.par_iter_mut())
            .enumerate()
            .with_min_len(256)
            .map(particle)
            .sum()
    }
}

/// The walls within reach of each particle until the next neighbour-list rebuild: a particle
/// moves less than half the skin before that, so every wall it can touch, or still holds a
/// contact with, is within the wall law's reach plus the whole skin now. Testing only those
/// gives the same sums in the same order as testing every wall (a wall out of reach without a
/// contact adds nothing).
pub(super) fn find_near_walls<W: WallModel>(
    model: &LawTable<W>,
    walls: &[Wall],
    params: &DemParameters,
    state: &DemState,
    scratch: &mut Scratch,
) {
    scratch.forget_near_walls();
    scratch.wall_near.clear();
    let Some(nl) = &state.neighbors else { return };
    if !W::PRESENT {
        return;
    }
    let skin = nl.skin_m();
    let p = &state.particles;
    scratch.wall_near_start.push(0);
    for i in 0..p.len() {
        let r = p.radius[i];
        let margin = model.max_reach_m(r) + skin;
        for (w, wall) in walls.iter().enumerate() {
            if wall.contact(&p.position[i], r, &params.periods).overlap_m > -margin {
                scratch.wall_near.push(w as u16);
            }
        }
        scratch.wall_near_start.push(scratch.wall_near.len() as u32);
    }
}

/// The wall contacts of the particles in slots `first..` at the current state, for the forces
/// of new particles: every wall, each particle on a fresh history that is dropped, dt = 0 (the
/// tangential spring at its zero displacement). Returns the wall contacts evaluated.
pub(super) fn add_new_wall_contacts<W: WallModel>(
    model: &LawTable<W>,
    world: &World,
    params: &DemParameters,
    state: &mut DemState,
    first: usize,
) -> u64 {
    if !W::PRESENT {
        return 0;
    }
    let pass = WallPass {
        model,
        walls: &world.walls,
        wall_material: &world.wall_material,
        periods: params.periods,
        dt: 0.0,
        near: None,
    };
    let p = &state.particles;
    let mut fresh = Vec::new();
    let mut evaluated = 0;
    for i in first..p.len() {
        fresh.clear();
        evaluated += pass.add(
            p,
            i,
            &p.position[i],
            &mut fresh,
            &mut state.force[i],
            &mut state.torque[i],
        );
    }
    evaluated
}
