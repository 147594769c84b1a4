#!/usr/bin/python3
"""docs/results/critical_state_vs_yade.md from scripts/critical_state_vs_yade.sh's runs.

usage: critical_state_table.py OUT   (OUT/sandhom: the sweep; OUT/yade: the peer's CSV and JSON)

Both codes' critical states by one rule (scripts/peers/steady.py, sandhom's line for line): the
steady part from MSER-5's start, at least 0.1 of log axial strain, settled in sin phi and the
solid fraction by batch means. The critical friction angle is asin((s1 - s3)/(s1 + s3)) of the
mean principal stresses over that part; standard errors are the batch means'. The rule in Python
is checked against sandhom's own stop on sandhom's series.
"""
import csv, glob, json, math, os, sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), 'peers'))
import steady  # noqa: E402

WINDOW = 0.1


def principal(S):
    ev = np.linalg.eigvalsh(S)  # ascending
    return ev[:, 2], ev[:, 1], ev[:, 0]


def critical(strain, s1, s2, s3, phi, ended_steady):
    """The critical state of a series as sandhom's yield_point takes it for a test run until
    steady: from the later MSER start, at most the last WINDOW of strain back."""
    sp = list((s1 - s3) / (s1 + s3))
    n = len(strain)
    tail = steady.window_from(list(strain), n - 1, WINDOW)
    found = steady.steady_start(sp, list(phi))
    start = min(found[0] if found else 0, tail, n - 3)
    a, b = steady.batch_means(sp[start:]), steady.batch_means(list(phi[start:]))
    m1, m2, m3 = s1[start:].mean(), s2[start:].mean(), s3[start:].mean()
    sin = (m1 - m3) / (m1 + m3)
    return dict(
        p=float((s1[start:] + s2[start:] + s3[start:]).mean() / 3), b=(m2 - m3) / (m1 - m3),
        phi_cs=math.degrees(math.asin(sin)),
        phi_cs_se=math.degrees(a['standard_error'] / math.sqrt(1 - sin * sin)),
        sf=b['mean'], sf_se=b['standard_error'], start=start, from_strain=strain[start],
        end_strain=strain[-1], steady=ended_steady)


def sandhom_runs(out, folder='sandhom', shear=False):
    runs = {}
    for summ in sorted(glob.glob(os.path.join(out, folder, 'points', '*', 'summary.json'))):
        s = json.load(open(summ))
        rows = [r for r in csv.DictReader(open(os.path.join(os.path.dirname(summ), 'series.csv')))
                if r['phase'] == 'loading']
        f = lambda k: np.array([float(r[k]) for r in rows])  # noqa: E731
        S = np.zeros((len(rows), 3, 3))
        for (i, j), c in {(0, 0): 'sxx_pa', (1, 1): 'syy_pa', (2, 2): 'szz_pa', (0, 1): 'sxy_pa',
                          (0, 2): 'sxz_pa', (1, 2): 'syz_pa'}.items():
            S[:, i, j] = S[:, j, i] = -f(c)
        s1, _, s3 = principal(S)
        strain = 2 * (f('exz') - f('exz')[0]) if shear else np.abs(f('ezz') - f('ezz')[0])
        phi = f('solid_fraction')
        # The rule in Python on sandhom's series: the same stop, the same start.
        window = s['steady_window']
        found = steady.first_steady(list(strain), list((s1 - s3) / (s1 + s3)), list(phi), window)
        w = s['critical_window']
        if s['ended_by'] == 'steady':
            agrees = found is not None and found[0] == len(rows) - 1 and found[1] == w['first_sample']
        else:
            agrees = found is None
        crit = next(y for y in s['yield_points'] if y['kind'] == 'critical')
        runs[(s['friction'], s['seed'])] = dict(
            p=crit['p_pa'], b=(crit['s2_pa'] - crit['s3_pa']) / (crit['s1_pa'] - crit['s3_pa']),
            phi_cs=s['critical_friction_angle_deg'], phi_cs_se=s['critical_friction_angle_standard_error_deg'],
            sf=s['critical_solid_fraction'], sf_se=s['critical_solid_fraction_standard_error'],
            from_strain=w['strain_from'], end_strain=s['end_strain'], steady=s['ended_by'] == 'steady',
            peak=s['peak_friction_angle_deg'], peak_se=s['peak_friction_angle_standard_error_deg'],
            wall=s['wall_s'] - s['preparation_wall_s'], steps=s['test_steps'], agrees=agrees)
    return runs


def yade_runs(out):
    runs = {}
    for fn in sorted(glob.glob(os.path.join(out, 'yade', 'triax_*.csv'))):
        meta_path = fn[:-4] + '.json'
        if not os.path.exists(meta_path):
            continue
        meta = json.load(open(meta_path))
        d = np.genfromtxt(fn, delimiter=',', names=True)
        S = np.zeros((len(d), 3, 3))
        for (i, j), c in {(0, 0): 's_xx', (1, 1): 's_yy', (2, 2): 's_zz', (0, 1): 's_xy',
                          (0, 2): 's_xz', (1, 2): 's_yz'}.items():
            S[:, i, j] = S[:, j, i] = -d[c]
        s1, s2, s3 = principal(S)
        strain = -np.log(1 - d['eps_zz'])
        sp = (s1 - s3) / (s1 + s3)
        c = critical(strain, s1, s2, s3, d['solid_fraction'], meta.get('ended_by') == 'steady')
        c['lateral_kpa'] = [float(-d[k][c['start']:].mean()) / 1e3 for k in ('s_xx', 's_yy')]
        ipk = int(np.argmax(sp))
        c.update(peak=math.degrees(math.asin(sp[ipk])), wall=meta['wall_s'], steps=meta['steps'])
        runs[(float(meta['mu']), int(meta['seed']))] = c
    return runs


def cell(r, key, digits):
    return ('%.*f ± %.*f' % (digits, r[key], digits, r[key + '_se'])) if r else '—'


def spread(rs, key):
    v = [r[key] for r in rs if r]
    if not v:
        return float('nan'), float('nan'), float('nan')
    sd = float(np.std(v, ddof=1)) if len(v) > 1 else 0.0
    return float(np.mean(v)), sd, float(np.mean([r[key + '_se'] for r in rs if r]))


def main():
    out = sys.argv[1]
    sh, ya = sandhom_runs(out), yade_runs(out)
    mus = sorted({k[0] for k in list(sh) + list(ya)})
    seeds = sorted({k[1] for k in list(sh) + list(ya)})
    p = print
    p('# The critical state of 1,000 spheres, steady by one rule: sandhom and YADE')
    p()
    p('Made by `scripts/critical_state_vs_yade.sh` (this file by `scripts/critical_state_table.py`).')
    p('The set-up of `scenes/critical_state_spheres.toml` in both codes: 1,000 spheres, R = 1 mm,')
    p('2650 kg/m³, linear contacts kn = E R (E = 1e8 Pa), kt/kn = 0.3, compacted at μ = 0 to')
    p('100 kPa, then drained triaxial compression (lateral stress 100 kPa) at I = 2.5e-4 and the')
    p('friction μ. Each code makes its own packing from the same seed number (the packings differ).')
    p('Both stop at the first sample where the critical state is steady by the same rule')
    p('(`src/rve/stationarity.rs`; `scripts/peers/steady.py` for YADE, line for line): from the')
    p('later MSER-5 start of sin φ and of the solid fraction, the series in its first half, at')
    p('least %.1f of log axial strain long, each without a significant slope or curvature of its' % WINDOW)
    p('batch means at ten batches that are not correlated; else at the cap, 0.8 of log axial')
    p('strain (the 1,000-grain cell then keeps four grain sizes). φ_cs is asin((s1 − s3)/(s1 + s3))')
    p('of the mean principal stresses over the steady part, ± the batch-means standard error;')
    p('"ended" is *steady* or *cap* (a value at the cap is over the last part, not steady).')
    p('p_cs and b_cs = (s2 − s3)/(s1 − s3) are those of the mean principal stresses over the')
    p('steady part: triaxial compression is b = 0.')
    p('One thread each. Wall times are the loading only, and noisy (the host moves the vCPUs).')
    p()
    p('## Per seed')
    p()
    p('| μ | seed | code | φ_peak (°) | φ_cs (°) | φ_c | p_cs (kPa) | b_cs | steady part (strain) | ended | steps | wall (s) |')
    p('|---|---|---|---|---|---|---|---|---|---|---|---|')
    for mu in mus:
        for seed in seeds:
            for name, runs in (('sandhom', sh), ('YADE', ya)):
                r = runs.get((mu, seed))
                if not r:
                    p('| %g | %d | %s | — | — | — | — | — | — | not run | — | — |' % (mu, seed, name))
                    continue
                p('| %g | %d | %s | %.2f | %s | %s | %.1f | %.2f | %.3f–%.3f | %s | %d | %.0f |' % (
                    mu, seed, name, r['peak'], cell(r, 'phi_cs', 2), cell(r, 'sf', 4), r['p'] / 1e3, r['b'],
                    r['from_strain'], r['end_strain'], 'steady' if r['steady'] else 'cap',
                    r['steps'], r['wall']))
    p()
    p('## Over the seeds')
    p()
    p('Mean over the seeds, the seed-to-seed standard deviation (sd), and the mean of the')
    p('runs\' own standard errors (se): a spread much larger than the errors says the')
    p('packings differ by more than one run\'s window can show.')
    p()
    p('| μ | code | runs steady | φ_cs mean (°) | sd | se | φ_c mean | sd | se |')
    p('|---|---|---|---|---|---|---|---|---|')
    for mu in mus:
        for name, runs in (('sandhom', sh), ('YADE', ya)):
            rs = [runs.get((mu, s)) for s in seeds]
            n_steady = sum(1 for r in rs if r and r['steady'])
            a, b = spread(rs, 'phi_cs'), spread(rs, 'sf')
            p('| %g | %s | %d of %d | %.2f | %.2f | %.2f | %.4f | %.4f | %.4f |' % (
                mu, name, n_steady, sum(1 for r in rs if r), a[0], a[1], a[2], b[0], b[1], b[2]))
    p()
    p('sandhom against YADE: the difference of the seed means, against the standard error of')
    p('that difference from the seed-to-seed spreads (sqrt(sd_a²/n_a + sd_b²/n_b)):')
    p()
    p('| μ | Δφ_cs (°) | its se | Δφ_c | its se |')
    p('|---|---|---|---|---|')
    for mu in mus:
        rows = []
        for key in ('phi_cs', 'sf'):
            a_ = [r[key] for r in (sh.get((mu, s_)) for s_ in seeds) if r]
            b_ = [r[key] for r in (ya.get((mu, s_)) for s_ in seeds) if r]
            if len(a_) < 2 or len(b_) < 2:
                rows.append(('—', '—'))
                continue
            d = np.mean(a_) - np.mean(b_)
            se = math.sqrt(np.var(a_, ddof=1) / len(a_) + np.var(b_, ddof=1) / len(b_))
            rows.append((d, se))
        fmt = lambda v, k: v if isinstance(v, str) else '%.*f' % (k, v)  # noqa: E731
        p('| %g | %s | %s | %s | %s |' % (mu, fmt(rows[0][0], 2), fmt(rows[0][1], 2),
                                          fmt(rows[1][0], 4), fmt(rows[1][1], 4)))
    lateral = []
    for (mu, seed), r in sorted(ya.items()):
        lateral.append(r['b'])
    if lateral:
        p()
        p('**YADE\'s "triaxial" tests are not all triaxial.** Its PeriTriaxController holds the')
        lat = [v for r in ya.values() for v in r['lateral_kpa']]
        gap = max(abs(r['lateral_kpa'][0] - r['lateral_kpa'][1]) for r in ya.values())
        p('lateral stresses off their 100 kPa target and unequal: over the steady parts σ_xx and')
        p('σ_yy average %.0f to %.0f kPa, and differ by up to %.0f kPa in one run. So its critical' % (
            min(lat), max(lat), gap))
        p('states sit at b_cs = %.2f to %.2f, where sandhom\'s servo keeps b_cs within %.2f of 0.' % (
            min(lateral), max(lateral), max(abs(r['b']) for r in sh.values())))
        p('A critical state at b > 0 has a larger friction angle (sandhom\'s simple shear at b = ½')
        p('below against its triaxial compression), so YADE\'s angles are not those of triaxial')
        p('compression alone; the solid fractions, which the critical state ties to p, are the')
        p('closer comparison.')
    shear = sandhom_runs(out, 'sandhom_shear', shear=True)
    if shear:
        p()
        p('## The same critical state by a path without end: simple shear at constant p')
        p()
        p('sandhom only (`scenes/critical_state_shear_spheres.toml`: the same grains and packings,')
        p('the three normal stresses held at 100 kPa, so p = 100 kPa and b = ½; steady over at')
        p('least 0.3 of shear strain γ, cap γ = 4; the cell is sheared without end by its')
        p('Lees–Edwards flips). The critical state is one state of flow at constant stress and')
        p('volume: its solid fraction depends on p alone (the triaxial tests reach it at the p_cs')
        p('above), its friction angle on the Lode angle (0 here, −30° in triaxial compression).')
        p()
        p('| μ | seed | φ_peak (°) | φ_cs (°) | φ_c | p_cs (kPa) | b_cs | steady part (γ) | ended | steps | wall (s) |')
        p('|---|---|---|---|---|---|---|---|---|---|---|')
        for mu in mus:
            for seed in seeds:
                r = shear.get((mu, seed))
                if not r:
                    continue
                p('| %g | %d | %.2f | %s | %s | %.1f | %.2f | %.2f–%.2f | %s | %d | %.0f |' % (
                    mu, seed, r['peak'], cell(r, 'phi_cs', 2), cell(r, 'sf', 4), r['p'] / 1e3, r['b'],
                    r['from_strain'], r['end_strain'], 'steady' if r['steady'] else 'cap',
                    r['steps'], r['wall']))
        p()
        p('| μ | path | runs steady | φ_cs mean (°) | sd | se | φ_c mean | sd | se |')
        p('|---|---|---|---|---|---|---|---|---|')
        for mu in mus:
            for name, runs in (('triaxial compression', sh), ('simple shear, constant p', shear)):
                rs = [runs.get((mu, s)) for s in seeds]
                a, b = spread(rs, 'phi_cs'), spread(rs, 'sf')
                p('| %g | %s | %d of %d | %.2f | %.2f | %.2f | %.4f | %.4f | %.4f |' % (
                    mu, name, sum(1 for r in rs if r and r['steady']), sum(1 for r in rs if r),
                    a[0], a[1], a[2], b[0], b[1], b[2]))
    agree = [r['agrees'] for r in list(sh.values()) + list(shear.values())]
    p()
    p('The rule in Python, run on sandhom\'s own series, stops where sandhom stopped and starts')
    p('the steady part where sandhom did in %d of %d runs.' % (sum(agree), len(agree)))


if __name__ == '__main__':
    main()
