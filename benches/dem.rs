//! Criterion bench of one DEM step on a dense periodic packing of 500 spheres (linear
//! contact, mu = 0.5), the kernel behind `sandhom bench dem`.

use criterion::{Criterion, criterion_group, criterion_main};
use sandhom::dem::pack::{compact, random_loose};
use sandhom::dem::{ContactModel, GrainKind, Integrator, Law, World};
use sandhom::grain::Grain;

fn packing() -> World {
    let kind = GrainKind::from_grain(&Grain::sphere(1e-3, 2650.0).unwrap());
    let (cell, bodies) = random_loose(&kind, 500, 0.3, 1).unwrap();
    let model = ContactModel::new(
        Law::Linear {
            kn_npm: 1e5,
            kt_npm: 3e4,
        },
        0.0,
        0.5,
    );
    let integ = Integrator {
        local_damping: 0.3,
        ..Integrator::default()
    };
    let mut w = World::new(cell, vec![kind], bodies, model, integ).unwrap();
    compact(&mut w, 1e5, 20.0, 1_000_000, |_| {}).unwrap();
    w.set_friction(0.5);
    w.integrator.local_damping = 0.0;
    w
}

fn step(c: &mut Criterion) {
    let mut w = packing();
    c.bench_function("dem step, 500 spheres", |b| b.iter(|| w.step().unwrap()));
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = step
}
criterion_main!(benches);
