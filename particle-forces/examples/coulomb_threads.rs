//! The Coulomb pass on one thread against the pass on a pool, side by side: N particles
//! (default 806, case 1 late in its run) at random in the paper's slab downstream of the inlet
//! (x 0.3-3.7 mm, y period 1.2 mm, z period 0.05 mm), charge 1e-15 C, cutoff 0.2 mm, images
//! summed; the median of 200 passes each, three rounds alternated. Arguments: N, threads
//! (default 2). docs/BENCHMARKS.md, "Two threads for the DEM of one case".
use particle_forces::coulomb::*;
use std::time::Instant;

fn main() {
    let n: usize = std::env::args().nth(1).map_or(806, |s| s.parse().unwrap());
    let threads: usize = std::env::args().nth(2).map_or(2, |s| s.parse().unwrap());
    let mut x = 0x1234_5678_u64;
    let mut r = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    let pos: Vec<[f64; 3]> = (0..n)
        .map(|_| [0.3e-3 + r() * 3.4e-3, r() * 1.2e-3, r() * 0.05e-3])
        .collect();
    let q = vec![1e-15; n];
    let c = CoulombRepulsion::new(
        CoulombParams {
            cutoff_m: 0.2e-3,
            debye_length_m: None,
            periodicity: Periodicity::new([None, Some(1.2e-3), Some(0.05e-3)]),
            images: CoulombImages::Sum,
            relative_permittivity: 1.0,
        },
        20e-6,
    )
    .unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let mut cells = CoulombCells::new();
    let mut f = vec![[0.0; 3]; n];
    let time = |par: bool, cells: &mut CoulombCells, f: &mut Vec<[f64; 3]>| {
        let mut t = Vec::new();
        for _ in 0..200 {
            let t0 = Instant::now();
            if par {
                pool.install(|| c.add_forces_parallel(&pos, &q, f, cells));
            } else {
                c.add_forces(&pos, &q, f, cells);
            }
            t.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    };
    for _ in 0..3 {
        let s = time(false, &mut cells, &mut f);
        let p = time(true, &mut cells, &mut f);
        println!(
            "n {n}: serial {s:.3} ms, {threads} threads {p:.3} ms, ratio {:.2}",
            p / s
        );
    }
}
