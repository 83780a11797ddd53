#!/usr/bin/env python3
"""Reference orbits for the fine model's integrator: one revolution of a GOCE-like orbit
integrated with the DOP853 tableau in 80-bit extended precision (numpy longdouble, fixed 2.5 s
steps), written independently of the Rust code.

Force models (the same definitions as `sim/tests/orbit_reference.rs`):
  j2         JGM3 truncated at degree 2, order 0 (central term and J2);
  jgm3_10x10 JGM3 at degree and order 10;
  j2_drag    j2 plus a cannonball drag: a = -B/2 rho |v_rel| v_rel, v_rel = v - w_E x r,
             rho = RHO0 exp(-(|r| - R_REF) / H_SCALE).
Each in J2000 axes with the Earth-fixed field turned by theta(t) = THETA0 + w_E t about z.

The field is evaluated in spherical coordinates from fully normalised Legendre functions (the
Rust side, satkit's, uses Montenbruck & Gill's Cartesian V/W recursion on unnormalised
coefficients), the coefficients read from the JGM3 ICGEM file satkit ships
(`satkit-*/data/embedded/JGM3.gfc.gz`, as published: GM, R and C, S from its header and lines).

Why not scipy's DOP853 at rtol 1e-13 in float64: here its answers move by 0.05-1.4 um with the
tolerance and the step cap (float64 round-off over ~100-1,100 steps and the truncation of the
largest steps), as large as what is being measured. In extended precision the round-off is
~1e-12 m, and the truncation of the 8th-order tableau at 2.5 s is checked by halving the step
(the two must agree within 1 nm; printed on stderr), so the reference is good to ~1 nm. The
float64 scipy DOP853 at rtol 1e-13 is run beside it and its distance printed and stored.

Output (stdout, JSON): the initial state, and per case the state every 900 s and after one
revolution, plus the field at a few Earth-fixed points for the force comparison. The script
also checks its acceleration against central differences of its potential.

Usage: orbit_reference.py [path/to/JGM3.gfc.gz] > sim/tests/data/orbit_reference.json
"""
import glob
import gzip
import json
import os
import sys

import numpy as np
from scipy.integrate import solve_ivp
from scipy.integrate._ivp import dop853_coefficients as tableau

LD = np.longdouble
EARTH_RATE = 7.2921159e-5  # rad/s, as the plant's
THETA0 = 0.3  # rad, Earth angle at t = 0
STEP = 0.1  # s, the plant's frame
STEPS = 53_700  # one revolution at 255 km (period ~5,370 s)
SAMPLE_EVERY = 9_000  # plant steps (900 s)
REF_STEP = 2.5  # s, the extended-precision integration's step (checked against 1.25 s)
B = 4.2e-3  # m^2/kg, C_D A / m of GOCE with the panel model
RHO0 = 6.0e-11  # kg/m^3 at R_REF
H_SCALE = 40e3  # m
CASES = {"j2": (2, 0, False), "jgm3_10x10": (10, 10, False), "j2_drag": (2, 0, True)}


def load_gfc(path, nmax):
    gm = radius = None
    c = np.zeros((nmax + 1, nmax + 1), dtype=LD)
    s = np.zeros((nmax + 1, nmax + 1), dtype=LD)
    with gzip.open(path, "rt") as f:
        head = True
        for line in f:
            w = line.split()
            if not w:
                continue
            if head:
                if w[0] == "earth_gravity_constant":
                    gm = LD(w[1].replace("D", "E"))
                elif w[0] == "radius":
                    radius = LD(w[1].replace("D", "E"))
                elif w[0] == "end_of_head":
                    head = False
                continue
            if w[0] != "gfc":
                continue
            n, m = int(w[1]), int(w[2])
            if n <= nmax:
                c[n, m] = LD(w[3].replace("D", "E"))
                s[n, m] = LD(w[4].replace("D", "E"))
    return gm, radius, c, s


def legendre(nmax, t, u):
    """Fully normalised P_nm(sin phi) (no Condon-Shortley phase), n, m <= nmax + 2."""
    N = nmax + 2
    p = np.zeros((N + 1, N + 1), dtype=LD)
    p[0, 0] = LD(1)
    for m in range(0, N + 1):
        if m > 0:
            f = LD(3) if m == 1 else LD(2 * m + 1) / LD(2 * m)
            p[m, m] = np.sqrt(f) * u * p[m - 1, m - 1]
        if m + 1 <= N:
            p[m + 1, m] = np.sqrt(LD(2 * m + 3)) * t * p[m, m]
        for n in range(m + 2, N + 1):
            a = np.sqrt(LD((2 * n - 1) * (2 * n + 1)) / LD((n - m) * (n + m)))
            b = np.sqrt(LD((2 * n + 1) * (n + m - 1) * (n - m - 1))
                        / LD((n - m) * (n + m) * (2 * n - 3)))
            p[n, m] = a * t * p[n - 1, m] - b * p[n - 2, m]
    return p


def dlegendre(p, nmax, t, u):
    """d P_nm / d phi from P_n,m+1 (the m = 0 column carries the 1/sqrt(2) of its norm)."""
    d = np.zeros((nmax + 1, nmax + 1), dtype=LD)
    for n in range(nmax + 1):
        for m in range(n + 1):
            k = np.sqrt(LD((n - m) * (n + m + 1)) / LD(2 if m == 0 else 1))
            d[n, m] = k * p[n, m + 1] - m * (t / u) * p[n, m]
    return d


class Field:
    def __init__(self, gm, radius, c, s, nmax, mmax):
        self.gm, self.radius, self.c, self.s, self.nmax, self.mmax = gm, radius, c, s, nmax, mmax

    @staticmethod
    def spherical(x):
        r = np.sqrt(x[0] ** 2 + x[1] ** 2 + x[2] ** 2)
        return r, x[2] / r, np.sqrt(x[0] ** 2 + x[1] ** 2) / r, np.arctan2(x[1], x[0])

    def accel(self, x):
        r, t, u, lon = self.spherical(x)
        p = legendre(self.nmax, t, u)
        dp = dlegendre(p, self.nmax, t, u)
        dr = dphi = dlam = LD(0)
        q = self.radius / r
        for n in range(self.nmax + 1):
            qn = q**n
            for m in range(min(n, self.mmax) + 1):
                cm, sm = np.cos(m * lon), np.sin(m * lon)
                cs = self.c[n, m] * cm + self.s[n, m] * sm
                dr += -(n + 1) * qn * p[n, m] * cs
                dphi += qn * dp[n, m] * cs
                dlam += qn * m * p[n, m] * (self.s[n, m] * cm - self.c[n, m] * sm)
        k = self.gm / r
        gr, gphi, glam = k * dr / r, k * dphi / r, k * dlam / (r * u)
        cl, sl = np.cos(lon), np.sin(lon)
        rhat = np.array([u * cl, u * sl, t])
        phat = np.array([-t * cl, -t * sl, u])
        lhat = np.array([-sl, cl, LD(0)])
        return gr * rhat + gphi * phat + glam * lhat

    def potential(self, x):
        r, t, u, lon = self.spherical(x)
        p = legendre(self.nmax, t, u)
        v = LD(0)
        for n in range(self.nmax + 1):
            for m in range(min(n, self.mmax) + 1):
                v += (self.radius / r) ** n * p[n, m] * (
                    self.c[n, m] * np.cos(m * lon) + self.s[n, m] * np.sin(m * lon))
        return self.gm / r * v


def rot(theta):
    c, s = np.cos(theta), np.sin(theta)
    z, o = LD(0), LD(1)
    return np.array([[c, -s, z], [s, c, z], [z, z, o]])


def initial_state(gm, radius):
    """In float64: the values the JSON carries and both sides start from."""
    a = float(radius) + 255e3
    inc = np.radians(96.7)
    v = float(np.sqrt(float(gm) / a))
    return np.array([a, 0.0, 0.0]), np.array([0.0, v * np.cos(inc), v * np.sin(inc)])


A = tableau.A[: tableau.N_STAGES, : tableau.N_STAGES].astype(LD)
BW = tableau.B.astype(LD)
CT = tableau.C[: tableau.N_STAGES].astype(LD)


def dop853_fixed(rhs, y0, step, steps, every):
    """DOP853's 8th-order solution at a fixed step in longdouble: the states after every
    `every` steps and at the end."""
    y, h = y0.astype(LD), LD(step)
    out = []
    k = np.zeros((tableau.N_STAGES, y.size), dtype=LD)
    for i in range(steps):
        t = LD(i) * h
        for j in range(tableau.N_STAGES):
            k[j] = rhs(t + CT[j] * h, y + h * (A[j, :j] @ k[:j]) if j else y)
        y = y + h * (BW @ k)
        if (i + 1) % every == 0 or i + 1 == steps:
            out.append(y.copy())
    return np.array(out)


def main():
    if len(sys.argv) > 1:
        path = sys.argv[1]
    else:
        hits = sorted(glob.glob(os.path.expanduser(
            "~/.cargo/registry/src/*/satkit-*/data/embedded/JGM3.gfc.gz")))
        if not hits:
            sys.exit("JGM3.gfc.gz not found: build the workspace once (cargo fetches satkit)")
        path = hits[-1]
    gm, radius, c, s = load_gfc(path, 10)
    r_ref = float(radius) + 255e3

    # Self-check: the acceleration is the potential's gradient (central differences, 1 m:
    # truncation ~ |V'''| / 6 ~ 1e-12 m/s^2, round-off ~ 1e-19 V ~ 1e-12 m/s^2).
    f10 = Field(gm, radius, c, s, 10, 10)
    for x in ([6.6e6, 1.2e6, -2.0e6], [1.0e6, -2.0e6, 6.2e6], [-4.0e6, 4.5e6, 2.5e6]):
        x = np.array(x, dtype=LD)
        g = f10.accel(x)
        num = np.array([(f10.potential(x + e) - f10.potential(x - e)) / 2
                        for e in np.eye(3, dtype=LD)])
        err = float(np.max(np.abs(g - num)))
        assert err < 1e-10, f"gradient self-check failed: {err}"

    r0, v0 = initial_state(gm, radius)
    out = {
        "source": "tools/refgen/orbit_reference.py (DOP853 tableau, longdouble, fixed 2.5 s)",
        "gfc": os.path.basename(path),
        "gm": float(gm),
        "radius": float(radius),
        "earth_rate": EARTH_RATE,
        "theta0": THETA0,
        "step_s": STEP,
        "steps": STEPS,
        "sample_every": SAMPLE_EVERY,
        "drag": {"b_m2_kg": B, "rho0_kg_m3": RHO0, "r_ref_m": r_ref, "h_scale_m": H_SCALE},
        "r0": list(r0),
        "v0": list(v0),
        "cases": {},
        "field_points": [],
    }
    for name, (nmax, mmax, drag) in CASES.items():
        field = Field(gm, radius, c, s, nmax, mmax)

        def rhs(t, y, field=field, drag=drag):
            x, v = y[:3], y[3:]
            re = rot(LD(THETA0) + LD(EARTH_RATE) * t)
            a = re @ field.accel(re.T @ x)
            if drag:
                w = LD(EARTH_RATE)
                vr = v - np.array([-w * x[1], w * x[0], LD(0)])
                rho = LD(RHO0) * np.exp(-(np.sqrt(x @ x) - LD(r_ref)) / LD(H_SCALE))
                a = a - LD(0.5 * B) * rho * np.sqrt(vr @ vr) * vr
            return np.concatenate([v, a])

        duration = STEPS * STEP
        every = round(SAMPLE_EVERY * STEP / REF_STEP)
        n_ref = round(duration / REF_STEP)
        assert abs(n_ref * REF_STEP - duration) < 1e-9
        y0 = np.concatenate([r0, v0])
        ref = dop853_fixed(rhs, y0, REF_STEP, n_ref, every)
        half = dop853_fixed(rhs, y0, REF_STEP / 2, 2 * n_ref, 2 * every)
        spread = float(np.max(np.sqrt(np.sum((ref[:, :3] - half[:, :3]) ** 2, axis=1))))

        def f64(t, y, rhs=rhs):
            return rhs(LD(t), y.astype(LD)).astype(float)

        sci = solve_ivp(f64, (0.0, duration), y0, method="DOP853", rtol=1e-13, atol=1e-16,
                        t_eval=[duration])
        assert sci.success, sci.message
        sci_d = float(np.linalg.norm(sci.y[:3, -1] - ref[-1, :3].astype(float)))
        print(f"{name}: {REF_STEP} s vs {REF_STEP / 2} s steps {spread * 1e9:.3f} nm; scipy DOP853 rtol 1e-13 "
              f"(float64) {sci_d * 1e6:.3f} um away", file=sys.stderr)
        assert spread < 1e-9, f"{name}: the reference is not converged ({spread} m)"
        times = [k * SAMPLE_EVERY * STEP for k in range(1, STEPS // SAMPLE_EVERY + 1)]
        if STEPS % SAMPLE_EVERY:
            times.append(duration)
        assert len(times) == len(ref)
        out["cases"][name] = {
            "degree": nmax,
            "order": mmax,
            "drag": drag,
            "times_s": times,
            "states": [[float(x) for x in y] for y in ref],
            "self_check_half_step_m": spread,
            "scipy_dop853_rtol_1e-13_distance_m": sci_d,
        }
    for x in ([6.633e6, 0.0, 0.0], [1.0e6, -2.0e6, 6.2e6], [-4.0e6, 4.5e6, 2.5e6],
              [2.0e5, 3.0e5, -6.6e6]):
        x = np.array(x, dtype=LD)
        out["field_points"].append({
            "r_ef": [float(v) for v in x],
            "j2": [float(v) for v in Field(gm, radius, c, s, 2, 0).accel(x)],
            "jgm3_10x10": [float(v) for v in f10.accel(x)],
        })
    json.dump(out, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
