"""sandhom's steady-state rule (src/rve/stationarity.rs, src/rve/protocol.rs) for a peer's series.

batch_means(x): the window cut into 10 batches (5, then 3, while the batch means' lag-1
autocorrelation about their least-squares line exceeds 2/sqrt(B)); the mean's standard error
sd/sqrt(B); steady when neither the batch means' slope (Student's t, 5%, B-2 dof) nor their curvature (a
parabola's quadratic term, B-3 dof) is significant. A window is settled when sin phi and the
solid fraction are both steady at ten batches, not correlated. mser_start(x): MSER-5's start of the steady part (White 1997),
searched over all but the last 10 batches, and whether it is in the first half.
steady_from(...): that start (the later of sin phi's and the solid fraction's) if the part
from it is in the first half, spans `window` of strain and is settled. first_steady(...)
walks the samples as sandhom's lab does and returns the first index where that holds.
Kept line for line with the Rust; scripts/critical_state_vs_yade.sh checks both agree on
sandhom's own series.
"""
import math

T_CRITICAL = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306]
BATCHES = 10


def _means_of(x, b):
    n = len(x) // b
    tail = x[len(x) - b * n:]
    return [sum(tail[i * n:(i + 1) * n]) / n for i in range(b)]


def _line(x):
    k = len(x)
    mean, xm = sum(x) / k, (k - 1) / 2
    sxx = sum((i - xm) ** 2 for i in range(k))
    slope = sum((i - xm) * (v - mean) for i, v in enumerate(x)) / sxx
    res = [v - mean - slope * (i - xm) for i, v in enumerate(x)]
    return mean, slope, sxx, res


def _lag1(x):
    r = _line(x)[3]
    var = sum(v * v for v in r)
    if var == 0:
        return 0.0
    return sum(r[i] * r[i + 1] for i in range(len(r) - 1)) / var


def _with(x, b, correlated):
    means = _means_of(x, b)
    mean, slope, sxx, res = _line(means)
    var = sum((m - mean) ** 2 for m in means) / (b - 1)
    residual = sum(r * r for r in res) / (b - 2)
    t = _t_statistic(slope, math.sqrt(residual / sxx))
    tc = T_CRITICAL[b - 3]
    ct = _curvature_t(res)
    curvature_ok = b < 4 or abs(ct) < T_CRITICAL[b - 4]
    return dict(mean=mean, standard_error=math.sqrt(var / b), batches=b, trend_t=t,
                t_critical=tc, curvature_t=ct, steady=abs(t) < tc and curvature_ok,
                correlated=correlated)


def _t_statistic(value, se):
    if se > 0:
        return value / se
    return 0.0 if value == 0 else math.inf


def _curvature_t(residuals):
    k = len(residuals)
    if k < 4:
        return 0.0
    xm = (k - 1) / 2
    x2m = sum((i - xm) ** 2 for i in range(k)) / k
    q = [(i - xm) ** 2 - x2m for i in range(k)]
    sqq = sum(v * v for v in q)
    c2 = sum(a * r for a, r in zip(q, residuals)) / sqq
    rss = sum((r - c2 * a) ** 2 for a, r in zip(q, residuals))
    return _t_statistic(c2, math.sqrt(rss / (k - 3) / sqq))


def batch_means(x):
    x = list(x)
    most = min(BATCHES, len(x) // 2)
    if most < 3:
        return None
    counts = [c for c in (10, 5, 3) if c <= most]
    if not counts or counts[0] != most:
        counts.insert(0, most)
    for i, b in enumerate(counts):
        correlated = _lag1(_means_of(x, b)) > 2 / math.sqrt(b)
        if not correlated or i == len(counts) - 1:
            return _with(x, b, correlated)


def settled_stats(b):
    return b is not None and b['steady'] and not b['correlated'] and b['batches'] == BATCHES


MSER_BATCH, MSER_KEPT = 5, 10


def mser_start(x):
    n = len(x) // MSER_BATCH
    if n < MSER_KEPT:
        return None
    y = [sum(x[i * MSER_BATCH:(i + 1) * MSER_BATCH]) / MSER_BATCH for i in range(n)]
    s1 = s2 = 0.0
    stats = [0.0] * n
    for d in range(n - 1, -1, -1):
        s1 += y[d]
        s2 += y[d] * y[d]
        k = n - d
        stats[d] = max(s2 - s1 * s1 / k, 0.0) / (k * k)
    best = (math.inf, 0)
    for d in range(n - MSER_KEPT + 1):
        if stats[d] < best[0]:
            best = (stats[d], d)
    return best[1] * MSER_BATCH, best[1] <= n // 2


def steady_start(sin_phi, phi):
    a, b = mser_start(sin_phi), mser_start(phi)
    if a is None or b is None:
        return None
    return max(a[0], b[0]), a[1] and b[1]


def steady_from(sin_phi, phi, strain, window):
    found = steady_start(sin_phi, phi)
    if found is None:
        return None
    start, first_half = found
    long = strain[-1] - strain[start] >= window
    ok = first_half and long and settled_stats(batch_means(sin_phi[start:])) \
        and settled_stats(batch_means(phi[start:]))
    return start if ok else None


def first_steady(strain, sin_phi, phi, window):
    """(end, start): the first sample index at which the samples up to it are steady over at
    least `window` of strain, and where their steady part starts; None if never."""
    for end in range(1, len(strain)):
        if strain[end] < window:
            continue
        start = steady_from(sin_phi[:end + 1], phi[:end + 1], strain[:end + 1], window)
        if start is not None:
            return end, start
    return None


def window_from(strain, end, window):
    """First index of the samples with strain >= strain[end] - window (strain ascending)."""
    lo, hi = 0, end + 1
    target = strain[end] - window
    while lo < hi:
        mid = (lo + hi) // 2
        if strain[mid] < target:
            lo = mid + 1
        else:
            hi = mid
    return lo


def first_settled(strain, sin_phi, phi, window, start=0):
    """The first sample index (from `start`) whose last `window` of strain is settled, or None."""
    for end in range(start, len(strain)):
        if strain[end] < window:
            continue
        a = window_from(strain, end, window)
        if settled_stats(batch_means(sin_phi[a:end + 1])) and \
                settled_stats(batch_means(phi[a:end + 1])):
            return end
    return None
