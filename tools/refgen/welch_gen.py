import json, numpy as np, scipy
from scipy import signal
from scipy.signal import get_window

# --- confirm the window used by welch(window="hann") is the periodic Hann
for N in (256, 512, 1024, 125):
    w = get_window("hann", N)                    # what welch/_triage_segments calls
    n = np.arange(N)
    periodic = 0.5 - 0.5*np.cos(2*np.pi*n/N)
    symmetric = 0.5 - 0.5*np.cos(2*np.pi*n/(N-1))
    assert np.max(np.abs(w - periodic)) < 1e-15, N
    assert np.max(np.abs(w - symmetric)) > 1e-4, N
# and welch with explicit periodic array gives identical output
rng0 = np.random.default_rng(0); xx = rng0.standard_normal(1000)
a = signal.welch(xx, fs=1, window="hann", nperseg=125, noverlap=62)[1]
b = signal.welch(xx, fs=1, window=0.5-0.5*np.cos(2*np.pi*np.arange(125)/125), nperseg=125, noverlap=62)[1]
assert np.max(np.abs(a - b) / a) < 1e-14  # equal up to window rounding (~5e-16)

def case(name, x, fs, nperseg, noverlap):
    f, pxx = signal.welch(x, fs=fs, window="hann", nperseg=nperseg, noverlap=noverlap,
                          detrend="constant", scaling="density", return_onesided=True,
                          average="mean")
    step = nperseg - noverlap
    nseg = (len(x) - noverlap) // step
    used = (nseg - 1) * step + nperseg
    print(f"{name}: n={len(x)} segments={nseg} samples_used={used} dropped={len(x)-used} nfreq={len(f)}")
    return {"name": name, "fs": float(fs), "nperseg": nperseg, "noverlap": noverlap,
            "n_segments": nseg, "samples_used": used,
            "x": [float(v) for v in x], "f": [float(v) for v in f], "pxx": [float(v) for v in pxx]}

cases = []
rng = np.random.default_rng(20240501)
cases.append(case("white_noise_2048_fs10_nps256_nov128", rng.standard_normal(2048), 10.0, 256, 128))
rng = np.random.default_rng(20240502)
t = np.arange(3000) / 10.0
xb = 5.0 + 2.0*np.sin(2*np.pi*0.7*t) + 0.05*rng.standard_normal(3000)
cases.append(case("sine0p7Hz_amp2_offset5_3000_fs10_nps512_nov256", xb, 10.0, 512, 256))
rng = np.random.default_rng(20240503)
cases.append(case("random_walk_5000_fs10_nps1024_nov512", np.cumsum(rng.standard_normal(5000)), 10.0, 1024, 512))
rng = np.random.default_rng(20240504)
cases.append(case("white_noise_1000_fs1_nps125_nov62_odd", rng.standard_normal(1000), 1.0, 125, 62))

gen = (f"scipy {scipy.__version__} (numpy {np.__version__}): "
       "f, pxx = scipy.signal.welch(x, fs=fs, window='hann', nperseg=nperseg, noverlap=noverlap, "
       "nfft=None (=nperseg), detrend='constant', scaling='density', return_onesided=True, average='mean'). "
       "Window: scipy.signal.get_window('hann', nperseg) with default fftbins=True, i.e. the PERIODIC Hann "
       "w[n] = 0.5 - 0.5*cos(2*pi*n/nperseg), n=0..nperseg-1 (verified numerically to <1e-15; scipy 1.17's own "
       "welch default is literally named 'hann_periodic'). No boundary extension and no padding (welch uses "
       "boundary=None, padded=False): segments start at k*(nperseg-noverlap), trailing samples that do not fill "
       "a whole segment are dropped. Per segment: subtract segment mean, multiply by window, rFFT of length nperseg, "
       "P = |X|^2 / (fs * sum(w^2)); one-sided: bins 1..end doubled except DC and (for even nperseg only) the "
       "Nyquist bin; odd nperseg has (nperseg+1)//2 bins and no Nyquist bin. Average: arithmetic mean over segments. "
       "f[k] = k*fs/nperseg. Inputs generated with numpy.random.default_rng(seeds 20240501..20240504). "
       "Floats written with Python repr (shortest string that round-trips the IEEE double exactly). "
       "Extra per-case fields n_segments/samples_used are informational.")
out = {"generator": gen, "cases": cases}
with open("tests/data/welch_scipy.json", "w") as fh:
    json.dump(out, fh, indent=None, separators=(",", ":"))
    fh.write("\n")
# round-trip check
back = json.load(open("tests/data/welch_scipy.json"))
for c0, c1 in zip(cases, back["cases"]):
    for k in ("x", "f", "pxx"):
        assert np.array_equal(np.array(c0[k]), np.array(c1[k]))
print("ok")
