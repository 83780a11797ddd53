import numpy as np, ppigrf, importlib.metadata as md, os
from ppigrf.ppigrf import read_shc
base = os.path.dirname(ppigrf.__file__)
def parse(fn):
    hdr, rows, params, times = [], {}, None, None
    for line in open(fn):
        if line.startswith('#'): hdr.append(line.rstrip()); continue
        if params is None: params = line.split(); continue
        if times is None: times = [float(v) for v in line.split()]; continue
        p = line.split(); rows[(int(p[0]), int(p[1]))] = p[2:]   # keep original decimal strings
    return hdr, params, times, rows
epochs = [2000.0, 2005.0, 2010.0, 2015.0]
res = {}
for name in ("IGRF13", "IGRF14"):
    hdr, params, times, rows = parse(f"{base}/{name}.shc")
    idx = [times.index(e) for e in epochs]
    res[name] = (hdr, params, times, rows, idx)
    print(name, hdr, params, times[0], times[-1], len(rows))
# compare 13 vs 14 at these epochs
h13, h14 = res["IGRF13"], res["IGRF14"]
maxd = 0; diffs = []
for k, v in h14[3].items():
    a = np.array([float(v[i]) for i in h14[4]]); b = np.array([float(h13[3][k][i]) for i in h13[4]])
    d = np.max(np.abs(a-b)); maxd = max(maxd, d)
    if d > 0: diffs.append((k, a, b))
print("max |IGRF14-IGRF13| over 2000..2015 coefficients:", maxd, "n differing:", len(diffs))
for d in diffs[:10]: print(d)
hdr, params, times, rows, idx = h14
# cross-check with ppigrf.read_shc
g, h = read_shc(f"{base}/IGRF14.shc")
ver = md.version("ppigrf")
lines = [
 "# IGRF-14 main-field Gauss coefficients (Schmidt semi-normalised), epochs 2000.0, 2005.0, 2010.0, 2015.0",
 "# Model: IGRF-14 (International Geomagnetic Reference Field, 14th generation; DGRF for all four epochs),",
 "#   see https://doi.org/10.5281/zenodo.14012302",
 f"# Source: file IGRF14.shc shipped with the PyPI package ppigrf {ver} (ppigrf/IGRF14.shc, ppigrf's default model);",
 "#   values copied verbatim (same decimal strings) from that file's columns 2000.0 2005.0 2010.0 2015.0.",
 "#   (ppigrf also ships IGRF13.shc; for these four epochs its values are identical to IGRF-14's.)",
 "# Units: nT. Reference radius a = 6371.2 km. Degrees n = 1..13, orders m = 0..n (104 rows, one per (n, m); 195 g,h coefficients per epoch).",
 "# Epoch t means t-01-01 00:00 (ppigrf interpolates linearly in elapsed time between epochs).",
 "# Columns: n m g2000 h2000 g2005 h2005 g2010 h2010 g2015 h2015   (h = 0 for m = 0)",
]
out = []
for n in range(1, 14):
    for m in range(0, n+1):
        gv = rows[(n, m)]
        hv = rows[(n, -m)] if m > 0 else None
        cols = [str(n), str(m)]
        for j, i in enumerate(idx):
            gs = gv[i]; hs = hv[i] if hv else "0"
            assert float(gs) == g.loc[g.index[i], (n, m)] and float(hs) == (h.loc[h.index[i], (n, m)])
            assert abs(times[i] - epochs[j]) == 0 and g.index[i].year == int(epochs[j]) and g.index[i].day_of_year == 1
            cols += [gs, hs]
        out.append(" ".join(cols))
assert len(out) == 104
# sanity: n=1 m=0 2010 should be -29496.57
print(out[0], out[1])
with open("sim/data/igrf14_2000_2015.txt", "w") as f:
    f.write("\n".join(lines + out) + "\n")
