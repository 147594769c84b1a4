//! Criterion bench of one DEM step on a dense periodic packing of 500 spheres (linear
//! contact, mu = 0.5), the kernel behind `sandhom bench dem`.

use criterion::{Criterion, criterion_group, criterion_main};
use sandhom::dem::pack::dense_packing;
use sandhom::dem::{ContactModel, GrainKind, Integrator, Law, World};
use sandhom::grain::Grain;

fn packing() -> World {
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
    dense_packing(kind, 500, 1e5, model, Integrator::default(), 1).unwrap()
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
