# YADE peer for interlocking grains: capsule grains (hexapods) as clumps of spheres, the way a
# YADE user models them, on the same periodic packing as `sandhom bench dem --shape hexapod`
# (its saved packing file: cell, positions, orientations), then drained triaxial loading at
# the bench's rate.
# Run headless:  yade -n -x yade_clump_triax.py packing=FILE grain=BENCH_JSON [key=value ...]
#   (-jN for N OpenMP threads)
# Keys: packing grain mu relax steps out
#   grain: the JSON line `sandhom bench dem` printed; its "grain" holds the capsules in the
#     body frame, the mass, the principal moments and the linear normal stiffness kn;
#   each capsule of radius r becomes spheres of radius r along its segment, neighbours at most
#     1.5 r apart (overlapping by at least half a radius), end spheres on the segment's ends,
#     an even number of gaps on a segment through the grain's centre (so its rods share the
#     centre sphere), spheres that coincide kept once: a hexapod of aspect 0.2 is 25 spheres;
#   YADE's FrictPhys gives two equal spheres kn = E r, so E = kn / r; ks/kn = 0.3 as in the
#     bench; the clump's mass and inertia are sandhom's (its members' sum would count the
#     overlaps twice);
#   first, untimed: isotropic compaction at mu = 0 back to 100 kPa (at most `relax` steps),
#     as the sphere peer compacts: a chain of spheres is thinner than its capsule between the
#     spheres, so on sandhom's packing it starts below the pressure;
# Prints and writes one JSON line: clump-steps per second, spheres, contacts, dt.
import sys, os, math, time, json
import numpy
import yade
from yade import utils

P = dict(packing='', grain='', mu=0.5, steps=2000, relax=200000, rho=2650., out='out/bench_vs_yade')
for arg in sys.argv[1:]:
    k, v = arg.split('=', 1)
    P[k] = type(P[k])(v)
if not P['packing'] or not P['grain']:
    sys.exit('yade_clump_triax.py needs packing=FILE grain=BENCH_JSON')
pk = json.load(open(P['packing']))
g = json.load(open(P['grain']))['grain']
if not g['body_capsules_m'] or not g['kn_npm']:
    sys.exit('yade_clump_triax.py: the bench grain has no capsules or no linear stiffness')
P0 = 1e5
offsets = []
for ca, cb, r in g['body_capsules_m']:
    ca, cb = numpy.array(ca), numpy.array(cb)
    n = max(1, math.ceil(numpy.linalg.norm(cb - ca) / (1.5 * r) - 1e-9))
    if numpy.linalg.norm(ca + cb) < 1e-3 * r:   # through the centre (to the mesh centroid's round-off)
        n += n % 2
    for k in range(n + 1):
        p = ca + (cb - ca) * k / n
        if all(numpy.linalg.norm(p - o) > 1e-6 * r for o in offsets):
            offsets.append(p)
r = g['body_capsules_m'][0][2]
mass, inertia = g['mass_kg'], g['principal_moments_kgm2']

def rotate(q, v):
    # q = (x, y, z, w) as glam writes it; v' = v + 2 w (u x v) + 2 u x (u x v)
    u, w = numpy.array(q[:3]), q[3]
    t = 2 * numpy.cross(u, v)
    return v + w * t + numpy.cross(u, t)

os.makedirs(P['out'], exist_ok=True)
# The compacted state is cached beside the output (it is most of the run's time).
compactFile = os.path.join(P['out'], 'yade_clumps_compact_%s.yade.gz' % os.path.basename(P['packing']).replace('.json', ''))

def engines():
    return [ForceResetter(),
            InsertionSortCollider([Bo1_Sphere_Aabb()]),
            InteractionLoop([Ig2_Sphere_Sphere_ScGeom()], [Ip2_FrictMat_FrictMat_FrictPhys()],
                            [Law2_ScGeom_FrictPhys_CundallStrack()]),
            PeriTriaxController(label='triax', dynCell=False, globUpdate=5),
            NewtonIntegrator(damping=0.2)]

N = len(pk['bodies'])
rate = 2.5e-4 / (2e-3 * math.sqrt(P['rho'] / P0))   # the bench's inertial number 2.5e-4
if os.path.exists(compactFile):
    O.load(compactFile)
    O.engines = engines()
    relaxed, relax_steps, relax_s = utils.getStress(), 0, 0.0
    print('loaded the compacted state', compactFile)
else:
    O.periodic = True
    h = pk['cell_h_m']          # columns (cell vectors), as glam writes a matrix
    O.cell.hSize = Matrix3(h[0][0], h[1][0], h[2][0], h[0][1], h[1][1], h[2][1], h[0][2], h[1][2], h[2][2])
    mat = O.materials.append(FrictMat(young=g['kn_npm'] / r, poisson=0.3, density=P['rho'], frictionAngle=0.))
    for b in pk['bodies']:
        x = numpy.array(b['position_m'])
        members = [utils.sphere(tuple(x + rotate(b['orientation'], o)), r, material=mat) for o in offsets]
        cid, _ = O.bodies.appendClumped(members)
        c = O.bodies[cid]
        c.state.mass = mass
        c.state.inertia = Vector3(*inertia)
    O.engines = engines()
    O.dt = 0.5 * utils.PWaveTimeStep()
    triax.goal, triax.stressMask = (-P0, -P0, -P0), 7
    triax.maxUnbalanced, triax.doneHook = 10., ''
    it0, t0 = O.iter, time.time()
    while O.iter - it0 < P['relax']:
        # The sphere peer's strain-rate cap, shrinking with the stress error.
        err = max(abs(1. + si / P0) for si in triax.stress)
        triax.maxStrainRate = Vector3.Ones * min(10., max(0.01, 10. * err ** 2))
        O.run(1000, True)
        if max(abs(1. + si / P0) for si in triax.stress) < 0.01 and utils.unbalancedForce() < 0.01:
            break
    relaxed, relax_steps, relax_s = utils.getStress(), O.iter - it0, time.time() - t0
    print('compacted: %d steps, %.1f s, stress %s' % (relax_steps, relax_s, relaxed))
    O.save(compactFile)
O.dt = 0.5 * utils.PWaveTimeStep()
triax.maxUnbalanced, triax.doneHook = 10., ''
utils.setContactFriction(math.atan(P['mu']))
for m in O.materials:
    m.frictionAngle = math.atan(P['mu'])
triax.goal, triax.stressMask = (-P0, -P0, -1.0), 3
triax.maxStrainRate = (20 * rate, 20 * rate, rate)
t0 = time.time()
O.run(P['steps'], True)
wall = time.time() - t0
contacts = sum(1 for i in O.interactions if i.isReal)
s = utils.getStress()
meta = dict(P, bench='yade_clump_hexapod', yade=yade.config.version, threads=int(os.environ.get('OMP_NUM_THREADS', '1')),
            clumps=N, spheres_per_clump=len(offsets), rod_radius_m=r, dt=O.dt, wall_s=wall,
            clump_steps_per_s=N * P['steps'] / wall, sphere_contacts=contacts,
            compaction_steps=relax_steps, compaction_s=relax_s,
            compacted_stress_pa=[relaxed[0, 0], relaxed[1, 1], relaxed[2, 2]], stress_pa=[s[0, 0], s[1, 1], s[2, 2]])
json.dump(meta, open(os.path.join(P['out'], 'yade_clumps.json'), 'w'), indent=1)
print('CLUMPS DONE', json.dumps(meta))
