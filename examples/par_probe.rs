//! Times the force loop of a 3000-sphere packing on 1 and 2 threads (a diagnostic).
use sandhom::dem::pack::dense_packing;
use sandhom::dem::{ContactModel, GrainKind, Integrator, Law};
use sandhom::grain::Grain;
use std::time::Instant;
fn main() {
    let kind = GrainKind::from_grain(&Grain::sphere(1e-3, 2650.0).unwrap());
    let model = ContactModel::new(
        Law::Linear {
            kn_npm: 1e5,
            kt_npm: 3e4,
        },
        0.5,
        0.5,
    )
    .expect("a valid contact model");
    let pool1 = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let pool2 = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let mut w =
        pool1.install(|| dense_packing(kind, 3000, 1e5, model, Integrator::default(), 1).unwrap());
    println!("pairs {}", w.pairs().len());
    for (name, pool) in [("1", &pool1), ("2", &pool2), ("1", &pool1), ("2", &pool2)] {
        let t = Instant::now();
        let (f0, p0) = (w.timers.forces_s, w.timers.pairs_s);
        pool.install(|| w.run(1000).unwrap());
        println!(
            "threads {name}: {:.3} s, forces {:.3} s, pairs {:.3} s",
            t.elapsed().as_secs_f64(),
            w.timers.forces_s - f0,
            w.timers.pairs_s - p0
        );
    }
}
