//! The fluid engine's checkpoint: what `--resume` needs to continue a run bit for bit, in the
//! container of [`engine_kit::checkpoint`] (written at the top of coupling step n, before
//! `Particles(n)` is received).

use crate::fv::FvCheckpoint;
use serde::{Deserialize, Serialize};

/// The fluid's state at the top of a coupling step, and where its outputs stood.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FluidCheckpoint {
    /// Bytes of `fluid_timeseries.csv` (rows of steps 0..n-1).
    pub timeseries_len: u64,
    /// Bytes of `fluid_flux.csv` (finite volume: rows of steps 0..n).
    pub flux_len: Option<u64>,
    /// The `fluid.pvd` series so far (time s, file).
    pub vtk_entries: Vec<(f64, String)>,
    /// Substeps of the last fluid step (the run logs when it changes).
    pub last_substeps: u32,
    /// The finite-volume flow; `None` for the prescribed flow, which has no state.
    pub flow: Option<FvCheckpoint>,
}

#[cfg(test)]
mod tests {
    use crate::fv::{FiniteVolumeFlow, FvCheckpoint};
    use cfddem_scene::{PressureSolverKind, Scene};
    use coupling_protocol::ParticleState;

    fn particles(n: u64) -> Vec<ParticleState> {
        (0..6)
            .map(|i| ParticleState {
                id: i,
                position_m: [
                    0.03e-3 + 0.025e-3 * i as f64 + 1e-6 * n as f64,
                    0.05e-3,
                    0.03e-3,
                ],
                velocity_m_s: [0.01, 0.0, 0.0],
                radius_m: 10e-6,
                momentum_from_fluid_n_s: [1e-13 * (n + 1) as f64, -2e-14, 0.0],
            })
            .collect()
    }

    fn step(flow: &mut FiniteVolumeFlow, n: u64) {
        let p = particles(n);
        flow.map_particles(&p, 1e-5).unwrap();
        flow.step(1e-5).unwrap();
        flow.begin_samples();
        for q in &p {
            flow.sample_for_interval(q, 1e-5);
        }
    }

    fn bytes(c: &FvCheckpoint) -> Vec<u8> {
        bincode::serde::encode_to_vec(c, bincode::config::standard()).unwrap()
    }

    /// Two-way coupling with the fluid fraction replaced every step: the pressure solver runs
    /// CG on a matrix newer than its factor, which the restored solver must rebuild exactly.
    #[test]
    fn a_restored_flow_continues_bit_for_bit() {
        restored_flow_continues_bit_for_bit(PressureSolverKind::Cholesky);
    }

    /// The same with `pressure_solver = "multigrid-cg"`: the hierarchy is rebuilt from the
    /// checkpoint's weights.
    #[test]
    fn a_restored_flow_with_the_multigrid_pressure_solver_continues_bit_for_bit() {
        restored_flow_continues_bit_for_bit(PressureSolverKind::MultigridCg);
    }

    fn restored_flow_continues_bit_for_bit(kind: PressureSolverKind) {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/golden/two-way-short.toml"
        );
        let mut scene = Scene::load(std::path::Path::new(path)).unwrap();
        let fluid = scene.fluid.as_mut().unwrap();
        fluid.finite_volume.as_mut().unwrap().pressure_solver = kind;
        let mut flow = FiniteVolumeFlow::from_scene(&scene).unwrap();
        for n in 0..5 {
            step(&mut flow, n);
        }
        // Saved in the middle of a CG (the matrix newer than its factor).
        assert!(flow.transient.pressure.last_cg_iterations() > 0);
        let saved = bytes(&flow.checkpoint());
        let (c, _): (FvCheckpoint, _) =
            bincode::serde::decode_from_slice(&saved, bincode::config::standard()).unwrap();
        let mut restored = FiniteVolumeFlow::from_scene(&scene).unwrap();
        restored.restore(c).unwrap();
        assert_eq!(bytes(&restored.checkpoint()), saved);
        let mut cg_steps = 0;
        for n in 5..10 {
            step(&mut flow, n);
            step(&mut restored, n);
            cg_steps += u32::from(flow.transient.pressure.last_cg_iterations() > 0);
        }
        assert!(cg_steps > 0, "the continuation ran CG");
        assert_eq!(bytes(&restored.checkpoint()), bytes(&flow.checkpoint()));
        let probe = &particles(3)[2];
        assert_eq!(
            format!("{:?}", flow.sample(probe)),
            format!("{:?}", restored.sample(probe))
        );
    }
}
