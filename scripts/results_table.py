#!/usr/bin/env python3
"""The table across shapes of scripts/reproduce_results.sh: one row per case folder of OUT
(CASE/sweep from `sandhom sweep`, CASE/card.toml from `sandhom fit --kind critical`), written
as Markdown to the file given (the full run: docs/results/README.md).

    scripts/results_table.py OUT OUTPUT.md [--quick]

Per case: the grains, the tests, wall time of the sweep; the fitted linear Mohr-Coulomb,
nonlinear F and Drucker-Prager with their 95% intervals, RMS, R2, AIC and the best by AIC;
whether a tensile strength (F's T) or a cohesion is shown by the data (likelihood-ratio test
of the fit); the peak and critical friction angles and the critical solid fraction and
coordination (means over the sheared tests, with their spread), the stress ratio q/p at the
critical state and the least s3/p (a tension is negative), the bulk and shear power
laws B = B_ref (p / p_ref)^n; the card's path. Every figure is read from the files: nothing
is typed in."""
import csv
import json
import os
import statistics
import sys
import tomllib


def tests(sweep):
    """The sheared tests' summaries of a sweep folder."""
    out = []
    points = os.path.join(sweep, "points")
    for name in sorted(os.listdir(points)):
        path = os.path.join(points, name, "summary.json")
        if os.path.exists(path):
            s = json.load(open(path))
            if s.get("protocol") != "isotropic":
                out.append(s)
    return out


def mean_spread(values, fmt):
    values = [v for v in values if v is not None]
    if not values:
        return "—"
    if len(values) == 1:
        return fmt % values[0]
    return (fmt + " ± " + fmt) % (statistics.mean(values), statistics.stdev(values))


def model_row(card, name):
    models = {m["model"]: m for m in card["fit"]["models"]}
    m = models.get(name)
    if m is None:
        return "—", "—", "—", "—"
    params = "; ".join(
        "%s %.4g [%.4g, %.4g]" % (p["name"], p["value"], p["ci95"][0], p["ci95"][1])
        if "ci95" in p else "%s %.4g" % (p["name"], p["value"])
        for p in m["parameters"])
    q = m["quality"]
    return params, "%.2f" % (q["rms_pa"] / 1e3), "%.3f" % q["r_squared"], "%.1f" % q["aic"]


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    out_dir, output = sys.argv[1], sys.argv[2]
    quick = "--quick" in sys.argv[3:]
    cases = sorted(d for d in os.listdir(out_dir)
                   if os.path.exists(os.path.join(out_dir, d, "card.toml")))
    if not cases:
        sys.exit("results_table.py: no case with a card.toml in %s" % out_dir)
    lines = []
    if quick:
        lines += ["# Results (quick run: tiny packings, the pipeline only — not physics)", ""]
    else:
        lines += ["# The shapes characterised", ""]
    lines += [
        "Made by `scripts/reproduce_results.sh%s`; every figure below is read from its output "
        "(`%s/CASE/`) by `scripts/results_table.py`. Yield points are the critical states of "
        "true-triaxial tests at constant p; intervals are the fit's 95%% bootstrap intervals. The "
        "friction angles are means over the tests where they are defined (s3 ≥ 0): interlocking "
        "grains can carry a tensile s3, and there the stress ratio q/p is the measure." % (
            " --quick" if quick else "", out_dir), ""]
    head = ("| case | grains | tests | MC | F | DP | best by AIC | φ_peak (°) | φ_cs (°) | "
            "q/p at cs | least s3/p at cs | φ_c solid fraction | coordination |")
    lines += [head, "|" + "---|" * (head.count("|") - 1)]
    detail = []
    for c in cases:
        card = tomllib.load(open(os.path.join(out_dir, c, "card.toml"), "rb"))
        ts = tests(os.path.join(out_dir, c, "sweep"))
        grains = sorted({t["grains"] for t in ts})
        aic = {m["model"]: m["quality"]["aic"] for m in card["fit"]["models"]}
        short = {"mohr_coulomb": "MC", "nonlinear_mc": "F", "drucker_prager": "DP"}
        cells = []
        for m in ("mohr_coulomb", "nonlinear_mc", "drucker_prager"):
            cells.append("AIC %.1f" % aic[m] if m in aic else "—")
        best = short.get(card["fit"]["best_by_aic"], card["fit"]["best_by_aic"])
        crit = [next((y for y in t["yield_points"] if y["kind"] == "critical"), None) for t in ts]
        crit = [y for y in crit if y]
        lines.append("| %s | %s | %d | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |" % (
            c, ",".join(str(g) for g in grains), len(ts), cells[0], cells[1], cells[2], best,
            mean_spread([t.get("peak_friction_angle_deg") for t in ts], "%.2f"),
            mean_spread([t.get("critical_friction_angle_deg") for t in ts], "%.2f"),
            mean_spread([y["q_pa"] / y["p_pa"] for y in crit], "%.3f"),
            "%.3f" % min(y["s3_pa"] / y["p_pa"] for y in crit) if crit else "—",
            mean_spread([t.get("critical_solid_fraction") for t in ts], "%.4f"),
            mean_spread([t.get("critical_coordination") for t in ts], "%.2f")))
        detail += ["", "## %s" % c, "",
                   "| model | parameters (95% CI) | RMS (kPa) | R² | AIC |",
                   "|---|---|---|---|---|"]
        for m in ("mohr_coulomb", "nonlinear_mc", "drucker_prager"):
            params, rms, r2, a = model_row(card, m)
            detail.append("| %s | %s | %s | %s | %s |" % (m, params, rms, r2, a))
        detail.append("")
        for n in card["fit"].get("nested", []):
            detail.append("- %s, %s: free value %.3g kPa, likelihood ratio %.2f against %.2f: %s" % (
                n["model"], n["parameter"], n["free_value_pa"] / 1e3, n["statistic"], n["critical"],
                "shown by the data" if n["kept"] != "zero" else "not shown by the data (held at 0)"))
        el = card.get("elasticity", {})
        for key, label in (("bulk_power_law", "B(p)"), ("shear_power_law", "G(p)")):
            law = el.get(key)
            if law:
                detail.append("- %s = %.3g Pa (p / %.3g Pa)^%.3f, R² %.3f" % (
                    label, law["modulus_ref_pa"], law["p_ref_pa"], law["exponent"], law["r_squared"]))
        detail.append("- card: `%s`, plots `%s`" % (
            os.path.join(out_dir, c, "card.toml"), os.path.join(out_dir, c, "card_*.png")))
    open(output, "w").write("\n".join(lines + detail) + "\n")
    print("wrote %s (%d cases)" % (output, len(cases)))


if __name__ == "__main__":
    main()
