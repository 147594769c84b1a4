#!/usr/bin/env python3
"""The table of scripts/rve_size.sh: per packing size (OUT/n<N>/, a sweep over seeds of one
true-triaxial test), the mean and seed-to-seed spread of the peak and critical stress ratio
q/p, the friction angle where it is defined (sin phi = (s1 - s3) / (s1 + s3) needs s3 >= 0;
interlocking grains can carry a tensile s3, and then the stress ratio is the measure), the
least principal stress over p, the critical solid fraction and coordination, and the wall time
of a test. Every figure is read from the tests' summary.json.

    scripts/rve_size_table.py OUT OUTPUT.md"""
import json
import math
import os
import re
import statistics
import sys


def spread(values, fmt):
    values = [v for v in values if v is not None and math.isfinite(v)]
    if not values:
        return "—"
    if len(values) == 1:
        return fmt % values[0]
    return (fmt + " ± " + fmt) % (statistics.mean(values), statistics.stdev(values))


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    out, output = sys.argv[1], sys.argv[2]
    sizes = sorted((int(m.group(1)), d) for d in os.listdir(out)
                   for m in [re.fullmatch(r"n(\d+)", d)] if m)
    if not sizes:
        sys.exit("rve_size_table.py: no n<N> folder in %s" % out)
    head = ("| grains | seeds | strain | q/p peak | q/p critical | φ peak (°) | φ critical (°) | "
            "s3/p peak | s3/p critical | p critical (kPa) | critical solid fraction | "
            "critical coordination | "
            "steady critical windows | wall per test (s) |")
    first = None
    for _, d in sizes:
        points = os.path.join(out, d, "points")
        for name in sorted(os.listdir(points)) if os.path.isdir(points) else []:
            path = os.path.join(points, name, "summary.json")
            if os.path.exists(path):
                first = json.load(open(path))
                break
        if first:
            break
    what = ""
    if first:
        what = ("%s, μ = %g, %s contacts, %s at p0 = %g kPa, Lode %g°. " % (
            first["shape"], first["friction"], first["contact_law"], first["protocol"],
            first["pressure_pa"] / 1e3, first.get("lode_target_deg") or 0.0))
    lines = ["# RVE size (scripts/rve_size.sh)", "",
             what + "Mean ± seed-to-seed standard deviation; φ only where s3 ≥ 0 at the point. "
             "Read from `%s/n*/points/*/summary.json`." % out, "", head,
             "|" + "---|" * (head.count("|") - 1)]
    for n, d in sizes:
        points = os.path.join(out, d, "points")
        tests = []
        for name in sorted(os.listdir(points)) if os.path.isdir(points) else []:
            path = os.path.join(points, name, "summary.json")
            if os.path.exists(path):
                tests.append(json.load(open(path)))
        if not tests:
            continue

        def point(t, kind):
            return next((y for y in t["yield_points"] if y["kind"] == kind), None)

        def ratio(kind, f):
            return [f(point(t, kind)) for t in tests if point(t, kind)]

        def angle(y):
            if y["s3_pa"] < 0:
                return None
            return math.degrees(math.asin((y["s1_pa"] - y["s3_pa"]) / (y["s1_pa"] + y["s3_pa"])))

        steady = sum(1 for t in tests if (t.get("critical_window") or {}).get("steady"))
        lines.append("| %d | %d | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %d of %d | %s |" % (
            n, len(tests), spread([t["end_strain"] for t in tests], "%.3f"),
            spread(ratio("peak", lambda y: y["q_pa"] / y["p_pa"]), "%.3f"),
            spread(ratio("critical", lambda y: y["q_pa"] / y["p_pa"]), "%.3f"),
            spread(ratio("peak", angle), "%.1f"),
            spread(ratio("critical", angle), "%.1f"),
            spread(ratio("peak", lambda y: y["s3_pa"] / y["p_pa"]), "%.3f"),
            spread(ratio("critical", lambda y: y["s3_pa"] / y["p_pa"]), "%.3f"),
            spread(ratio("critical", lambda y: y["p_pa"] / 1e3), "%.0f"),
            spread([t.get("critical_solid_fraction") for t in tests], "%.4f"),
            spread([t.get("critical_coordination") for t in tests], "%.2f"),
            steady, len(tests),
            spread([t["wall_s"] for t in tests], "%.0f")))
    for n, d in sizes:
        path = os.path.join(out, d, "sweep.json")
        if os.path.exists(path):
            for f in json.load(open(path)).get("failed", []):
                error = f.get("error", "")
                lines.append("- %d grains, %s: %s" % (n, f.get("id", "?"), error.split("; hint")[0]))
    open(output, "w").write("\n".join(lines) + "\n")
    print("wrote %s" % output)


if __name__ == "__main__":
    main()
