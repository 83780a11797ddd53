#!/usr/bin/env python3
"""MTA design vs as flown, side by side (issue 11): every requirement cell of both runs, the
actuator usage, and where in the orbit the magnetic mode loses an axis.

Usage: scripts/as-flown-compare.py MTA_RUN_DIR AS_FLOWN_RUN_DIR
Both folders from `dfac run` with `--telemetry-every N` (N = 10 is enough), the same seed and
environment, e.g.
  dfac run --out /tmp/mta --telemetry-every 10
  dfac run --scenario scenarios/as-flown.toml --out /tmp/flown --telemetry-every 10
Standard library only (no numpy), so it runs wherever Python 3 does.
"""
import csv
import json
import math
import sys

J = (173.8, 2823.9, 2796.6)  # the flight software's principal inertias, kg m^2
AXES = "xyz"


def cells(run):
    s = json.load(open(f"{run}/summary.json"))
    out = {}
    for c in s["table1"]:
        key = (c["variable"], c["axis"], c["band"])
        rms = c["rms"]
        out[key] = (c["margin_db"], c["measured"], c["bound"], rms)
    return s, out


def telemetry(run):
    return list(csv.DictReader(open(f"{run}/telemetry.csv")))


def main(mta_dir, flown_dir):
    s_m, c_m = cells(mta_dir)
    s_f, c_f = cells(flown_dir)
    print(f"MTA design: {s_m['scenario']}, seed {s_m['seed']}, judged against {s_m['requirements']}")
    print(f"as flown:   {s_f['scenario']}, seed {s_f['seed']}, judged against {s_f['requirements']}")
    print()
    print("| variable | axis | band | MTA design margin dB | as flown margin dB | as flown measured / bound |")
    print("|---|---|---|---|---|---|")
    for key in sorted(c_m, key=lambda k: (k[0], k[2], k[1])):
        var, axis, band = key
        m = c_m[key]
        f = c_f.get(key)
        mr = f" (RMS {20 * math.log10(m[3][1] / m[3][0]):+.1f})" if m[3] else ""
        if f is None:
            fcol, fval = "not required", ""
        else:
            fr = f" (RMS {20 * math.log10(f[3][1] / f[3][0]):+.1f})" if f[3] else ""
            fcol = f"{f[0]:+.1f}{fr}"
            fval = f"{f[1]:.3e} / {f[2]:.3e}"
        print(f"| {var} | {AXES[axis]} | {band} | {m[0]:+.1f}{mr} | {fcol} | {fval} |")
    print()

    skip = lambda rows: [r for r in rows if float(r["time_s"]) >= 2700.0]
    tm = skip(telemetry(mta_dir))
    tf = skip(telemetry(flown_dir))
    mta = [float(r["mta_actual_sum_n"]) for r in tm]
    print("Actuator usage after the 2700 s transient:")
    print(f"- MTA design: sum of the eight MTA thrusts mean {1e3 * sum(mta) / len(mta):.3f} mN, "
          f"max {1e3 * max(mta):.3f} mN")
    for k, a in enumerate(AXES):
        m = [float(r[f"mtq_{a}_am2"]) for r in tf]
        rms = math.sqrt(sum(x * x for x in m) / len(m))
        sat = sum(1 for x in m if abs(x) >= 0.999 * 400.0) / len(m)
        print(f"- as flown, torquer {a}: dipole RMS {rms:.1f} A m^2, peak {max(abs(x) for x in m):.1f}, "
              f"at the 400 A m^2 range in {100 * sat:.2f} % of the samples")
    print()

    # Where the field leaves an axis without torque: the unreachable direction of angular
    # acceleration is J B (accelerations J^-1 tau with tau normal to B are those normal to
    # J B); an axis's reachable share is 1 - n_k^2 with n = J B / |J B|.
    print("Where in the orbit it bites (as flown): per 20 deg of geocentric latitude, ascending (asc) or")
    print("descending (dsc) half, the mean reachable share of a unit angular acceleration per axis")
    print("and the RMS attitude error per axis:")
    print()
    print("| latitude | half | samples | reach x | reach y | reach z | q x RMS mrad | q y RMS mrad | q z RMS mrad |")
    print("|---|---|---|---|---|---|---|---|---|")
    bins = {}
    prev_lat = None
    for r in tf:
        b = [float(r[f"field_{a}_t"]) for a in AXES]
        jb = [J[k] * b[k] for k in range(3)]
        n2 = sum(x * x for x in jb)
        reach = [1.0 - jb[k] * jb[k] / n2 for k in range(3)]
        x, y, z = (float(r[f"r_{a}_m"]) for a in AXES)
        lat = math.degrees(math.asin(z / math.sqrt(x * x + y * y + z * z)))
        half = "asc" if prev_lat is None or lat >= prev_lat else "dsc"
        prev_lat = lat
        key = (half, int(math.floor((lat + 90.0) / 20.0)))
        acc = bins.setdefault(key, [0, [0.0] * 3, [0.0] * 3])
        acc[0] += 1
        for k, a in enumerate(AXES):
            acc[1][k] += reach[k]
            acc[2][k] += float(r[f"q_{a}_rad"]) ** 2
    for (half, i) in sorted(bins, key=lambda k: (k[0], k[1])):
        n, reach, q2 = bins[(half, i)]
        lo = -90 + 20 * i
        print(f"| {lo:+d}..{lo + 20:+d} | {half} | {n} | "
              + " | ".join(f"{reach[k] / n:.3f}" for k in range(3)) + " | "
              + " | ".join(f"{1e3 * math.sqrt(q2[k] / n):.2f}" for k in range(3)) + " |")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
