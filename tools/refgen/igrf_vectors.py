import numpy as np, ppigrf, importlib.metadata as md, warnings, io, contextlib
from datetime import datetime, timedelta
from math import factorial
from scipy.special import lpmv
from ppigrf.ppigrf import yearfrac_to_datetime, read_shc, shc_fn
warnings.filterwarnings("ignore")

def is_leap(y): return (y % 4 == 0 and y % 100 != 0) or y % 400 == 0
def dy_to_dt(dy):
    y = int(np.floor(dy)); diy = 366 if is_leap(y) else 365
    days = (dy - y) * diy
    return datetime(y, 1, 1) + timedelta(days=days)   # timedelta rounds to nearest microsecond

rng = np.random.default_rng(20091101)
N = 60
years = list(np.round(rng.uniform(2009.0, 2011.0, N), 4))
fixed_years = {0: 2009.0, 1: 2009.8329, 2: 2010.0, 3: 2011.0, 4: 2009.8329, 5: 2009.8329,
               6: 2009.5, 7: 2010.5, 8: 2009.9999, 9: 2010.0001}
for k, v in fixed_years.items(): years[k] = v
years = [float(v) for v in years]
RE84 = 6378.137
alts = [250.0]*N
for k in (10, 11, 12, 13): alts[k] = 150.0
for k in (14, 15, 16, 17): alts[k] = 400.0
colat = list(np.round(rng.uniform(1.0, 179.0, N), 3))
lon = list(np.round(rng.uniform(-180.0, 180.0, N), 3))
fixed_geo = {0: (0.5, 12.3), 1: (179.5, -77.7), 2: (1.0, -180.0), 3: (179.0, 180.0), 4: (90.0, 0.0),
             5: (45.0, 135.0), 6: (135.0, -45.0), 7: (0.5, 180.0), 8: (179.5, -180.0), 9: (90.0, -90.0),
             10: (60.0, 10.0), 11: (120.0, -170.0), 12: (0.5, 90.0), 13: (179.5, 0.0),
             14: (30.0, -120.0), 15: (150.0, 60.0), 16: (1.0, 0.0), 17: (179.0, -90.0),
             18: (89.999, 179.999), 19: (2.5, -2.5)}
for k, (c, l) in fixed_geo.items(): colat[k], lon[k] = c, l
colat = [float(v) for v in colat]; lon = [float(v) for v in lon]

rows, dts = [], []
for i in range(N):
    dt = dy_to_dt(years[i]); dts.append(dt)
    # consistency with ppigrf's own decimal-year converter (ns precision)
    dpp = yearfrac_to_datetime([years[i]])[0]
    assert abs((dpp - dt).total_seconds()) <= 2e-6, (years[i], dpp, dt)
    r = RE84 + alts[i]
    Br, Bt, Bp = ppigrf.igrf_gc(r, colat[i], lon[i], dt)
    rows.append((years[i], r, colat[i], lon[i], float(Br.ravel()[0]), float(Bt.ravel()[0]), float(Bp.ravel()[0])))

with open("sim/tests/data/igrf_vectors.csv", "w") as f:
    f.write("decimal_year,r_km,colat_deg,lon_deg,br_nt,btheta_nt,bphi_nt\n")
    for row in rows: f.write(",".join(repr(v) for v in row) + "\n")

# ---------- independent check: own potential from the coefficient table + numerical gradient ----------
tab = {}
for line in open("sim/data/igrf14_2000_2015.txt"):
    if line.startswith("#"): continue
    p = line.split(); n, m = int(p[0]), int(p[1]); v = list(map(float, p[2:]))
    tab[(n, m)] = (v[0::2], v[1::2])
E = [datetime(2000,1,1), datetime(2005,1,1), datetime(2010,1,1), datetime(2015,1,1)]
def coeffs(dt, mode="time", dy=None):
    k = 1 if dt < E[2] else 2
    if mode == "time": w = (dt - E[k]).total_seconds() / (E[k+1] - E[k]).total_seconds()
    else: w = (dy - (2000 + 5*k)) / 5.0
    return {nm: ((1-w)*g[k] + w*g[k+1], (1-w)*h[k] + w*h[k+1]) for nm, (g, h) in tab.items()}
a = 6371.2
def V(r, th, ph, C):
    th, ph = np.radians(th), np.radians(ph); x = np.cos(th); s = 0.0
    for (n, m), (g, h) in C.items():
        S = np.sqrt((2 - (m == 0)) * factorial(n-m) / factorial(n+m))
        P = S * (-1)**m * lpmv(m, n, x)            # remove Condon-Shortley phase
        s += a * (a/r)**(n+1) * P * (g*np.cos(m*ph) + h*np.sin(m*ph))
    return s
def B(r, th, ph, C, e=1e-4):
    dr = (V(r+e, th, ph, C) - V(r-e, th, ph, C)) / (2*e)
    dth = (V(r, th+e, ph, C) - V(r, th-e, ph, C)) / (2*np.radians(e))
    dph = (V(r, th, ph+e, C) - V(r, th, ph-e, C)) / (2*np.radians(e))
    return np.array([-dr, -dth/r, -dph/(r*np.sin(np.radians(th)))])  # B = -grad V
maxrel = 0; maxabs = 0; maxconv = 0
for i, row in enumerate(rows):
    ref = np.array(row[4:]); own = B(row[1], row[2], row[3], coeffs(dts[i]))
    maxabs = max(maxabs, np.max(np.abs(own - ref))); maxrel = max(maxrel, np.max(np.abs(own-ref))/np.linalg.norm(ref))
    own_dy = B(row[1], row[2], row[3], coeffs(dts[i], "dy", row[0]))
    maxconv = max(maxconv, np.max(np.abs(own_dy - own)))
print("independent check: max |diff| nT =", maxabs, " max diff/|B| =", maxrel)
print("ppigrf(time-linear) vs decimal-year-linear interpolation: max |dB| nT =", maxconv)
# sign sanity
print("row4 (colat 90, lon 0):", rows[4][4:], " row0 (colat 0.5):", rows[0][4:], " row1 (colat 179.5):", rows[1][4:])
Fm = [np.linalg.norm(r_[4:]) for r_ in rows]; print("|B| range nT:", min(Fm), max(Fm))
with open("/tmp/igrf_dt_table.txt", "w") as f:
    for i, row in enumerate(rows): f.write(f"{i+2:3d} {row[0]!r:>10} {dts[i].isoformat(sep=' ')}\n")
