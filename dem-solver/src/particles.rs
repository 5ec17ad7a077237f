//! Particle storage: one contiguous array per quantity, indexed by slot, so the hot loops stream
//! through memory.

use nalgebra::Vector3;

/// All particles of a run. Slot `i` of every vector belongs to the same particle.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct ParticleSet {
    pub id: Vec<u64>,
    /// Centre position, m.
    pub position: Vec<Vector3<f64>>,
    /// Velocity, m/s.
    pub velocity: Vec<Vector3<f64>>,
    /// Angular velocity, rad/s.
    pub omega: Vec<Vector3<f64>>,
    /// Radius, m.
    pub radius: Vec<f64>,
    /// Mass, kg.
    pub mass: Vec<f64>,
    /// 1 / mass, 1/kg: the kick multiplies by it (no division per particle and step).
    pub inv_mass: Vec<f64>,
    /// 1 / (2/5 m r^2), the inverse moment of inertia of a solid sphere, 1/(kg m^2).
    pub inv_inertia: Vec<f64>,
    /// Momentum received from the fluid since the last coupling exchange, N s.
    pub momentum_from_fluid: Vec<Vector3<f64>>,
    /// Material index (the scene's `cfddem_scene::MaterialTable`; 0: the default material).
    pub material: Vec<u16>,
}

impl ParticleSet {
    pub fn len(&self) -> usize {
        self.id.len()
    }

    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }

    /// Appends a particle of the default material (set `material` after for another).
    pub fn push(
        &mut self,
        id: u64,
        position: Vector3<f64>,
        velocity: Vector3<f64>,
        radius: f64,
        density: f64,
    ) {
        self.id.push(id);
        self.position.push(position);
        self.velocity.push(velocity);
        self.omega.push(Vector3::zeros());
        self.radius.push(radius);
        let mass = density * sphere_volume(radius);
        self.mass.push(mass);
        self.inv_mass.push(1.0 / mass);
        self.inv_inertia.push(1.0 / (0.4 * mass * radius * radius));
        self.momentum_from_fluid.push(Vector3::zeros());
        self.material.push(0);
    }

    /// Removes slot `i`; the last particle takes its slot.
    pub fn swap_remove(&mut self, i: usize) {
        self.id.swap_remove(i);
        self.position.swap_remove(i);
        self.velocity.swap_remove(i);
        self.omega.swap_remove(i);
        self.radius.swap_remove(i);
        self.mass.swap_remove(i);
        self.inv_mass.swap_remove(i);
        self.inv_inertia.swap_remove(i);
        self.momentum_from_fluid.swap_remove(i);
        self.material.swap_remove(i);
    }

    /// Reorders the particles: slot k takes the particle of slot `order[k]`.
    pub fn permute(&mut self, order: &[u32]) {
        permute(&mut self.id, order);
        permute(&mut self.position, order);
        permute(&mut self.velocity, order);
        permute(&mut self.omega, order);
        permute(&mut self.radius, order);
        permute(&mut self.mass, order);
        permute(&mut self.inv_mass, order);
        permute(&mut self.inv_inertia, order);
        permute(&mut self.momentum_from_fluid, order);
        permute(&mut self.material, order);
    }

    /// Total kinetic energy of translation, J.
    pub fn kinetic_energy(&self) -> f64 {
        self.mass
            .iter()
            .zip(&self.velocity)
            .map(|(m, v)| 0.5 * m * v.norm_squared())
            .sum()
    }

    /// Total linear momentum, kg m/s.
    pub fn momentum(&self) -> Vector3<f64> {
        let mut p = Vector3::zeros();
        for (m, v) in self.mass.iter().zip(&self.velocity) {
            p += v * *m;
        }
        p
    }
}

pub fn sphere_volume(radius: f64) -> f64 {
    4.0 / 3.0 * core::f64::consts::PI * radius * radius * radius
}

/// `v[k] = old v[order[k]]`.
pub fn permute<T: Clone>(v: &mut Vec<T>, order: &[u32]) {
    if v.len() == order.len() {
        *v = order.iter().map(|&i| v[i as usize].clone()).collect();
    }
}
