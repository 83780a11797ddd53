"""Independent check of GOCE along-track drag with pymsis NRLMSISE-00 (version=0)."""
import numpy as np, pymsis
from pymsis import Variable

MU = 3.986004415e14; WE = 7.2921159e-5
REQ = 6378137.0; F = 1/298.257223563; E2 = F*(2-F)
INC = np.radians(96.7); A_REF = 1.1
JD0 = 2455136.5                      # 2009-11-01T00:00:00 UTC
d = JD0 - 2451545.0
raan = np.radians((280.460 + 0.9856474*d) % 360 + 90.0)
a = REQ*(1 - F*np.sin(INC)**2/2) + 250e3
nmot = np.sqrt(MU/a**3)
gmst0 = np.radians((280.46061837 + 360.98564736629*d) % 360)

P = np.array([np.cos(raan), np.sin(raan), 0.0])
Q = np.array([-np.sin(raan)*np.cos(INC), np.cos(raan)*np.cos(INC), np.sin(INC)])

N = 3600
u = np.linspace(0, 2*np.pi, N, endpoint=False)
t = u/nmot
r = a*(np.outer(np.cos(u), P) + np.outer(np.sin(u), Q))
v = a*nmot*(np.outer(-np.sin(u), P) + np.outer(np.cos(u), Q))
print("a = %.3f m, period %.1f s, r0 = %s" % (a, 2*np.pi/nmot, np.round(r[0], 2)))

# Earth-fixed: Rz(-theta) * inertial, i.e. rotate by -theta
th = gmst0 + WE*t
c, s = np.cos(th), np.sin(th)
x = c*r[:, 0] + s*r[:, 1]; y = -s*r[:, 0] + c*r[:, 1]; z = r[:, 2]

def geodetic(x, y, z):
    lon = np.arctan2(y, x); p = np.hypot(x, y)
    lat = np.arctan2(z, p*(1-E2))
    for _ in range(10):
        Nn = REQ/np.sqrt(1 - E2*np.sin(lat)**2)
        h = p/np.cos(lat) - Nn
        lat = np.arctan2(z, p*(1 - E2*Nn/(Nn + h)))
    Nn = REQ/np.sqrt(1 - E2*np.sin(lat)**2)
    h = p/np.cos(lat) - Nn
    return np.degrees(lat), np.degrees(lon), h/1e3
lat, lon, alt = geodetic(x, y, z)
print("geodetic alt range %.2f..%.2f km, mean %.2f km" % (alt.min(), alt.max(), alt.mean()))

wxr = np.cross(np.array([0, 0, WE]), r)
vrel = v - wxr
iO = v/np.linalg.norm(v, axis=1)[:, None]
fac = np.linalg.norm(vrel, axis=1)*np.einsum('ij,ij->i', vrel, iO)

dates = np.datetime64('2009-11-01T00:00:00') + (t*1e6).astype('timedelta64[us]')
presets = {'low': (70, 4), 'mean': (150, 15), 'high': (200, 27), 'extreme': (250, 50)}
rows = []
for case, alts in (('(a) circular orbit, varying alt', alt), ('(b) same track, const 250 km', np.full(N, 250.0))):
    print("\n" + case)
    print("%-6s %-4s %8s %8s %8s %6s  %s" % ('preset', 'Cd', 'min mN', 'max mN', 'mean mN', 'max/min', 'rho(start) kg/m^3'))
    for name, (f107, ap) in presets.items():
        out = pymsis.calculate(dates, lon, lat, alts, np.full(N, f107), np.full(N, f107),
                               np.full((N, 7), ap), version=0)
        rho = np.squeeze(out)[:, Variable.MASS_DENSITY]
        for cd in (2.3, 2.6, 3.0):
            D = 0.5*rho*cd*A_REF*fac*1e3
            print("%-6s %-4.1f %8.2f %8.2f %8.2f %6.2f   %.4e" % (name, cd, D.min(), D.max(), D.mean(), D.max()/D.min(), rho[0]))

# (c) ITA envelope, independently of sim/src/envelope.rs: peak along-track drag over one day of
# the circular orbit (Earth turning beneath), attitude on LORF, box areas (1.1, 2, 5) m^2 with
# the co-rotation cross-wind, Cd 2.6; lowest mean altitude keeping it within 90 % of 20 mN.
AREAS = np.array([1.1, 2.0, 5.0])
def day_peak(h_km, f107, ap, per_rev=90):
    a = REQ*(1 - F*np.sin(INC)**2/2) + h_km*1e3
    n = np.sqrt(MU/a**3)                       # two-body rate: the samples' spacing only
    revs = 86400.0*n/(2*np.pi)
    k = np.arange(int(np.ceil(revs*per_rev)))
    u = k*2*np.pi/per_rev; t = u/n
    r = a*(np.outer(np.cos(u), P) + np.outer(np.sin(u), Q))
    v = a*n*(np.outer(-np.sin(u), P) + np.outer(np.cos(u), Q))
    th = gmst0 + WE*t; c, s = np.cos(th), np.sin(th)
    lat, lon, alt = geodetic(c*r[:, 0] + s*r[:, 1], -s*r[:, 0] + c*r[:, 1], r[:, 2])
    d = np.datetime64('2009-11-01T00:00:00') + (t*1e6).astype('timedelta64[us]')
    m = len(u)
    out = pymsis.calculate(d, lon, lat, alt, np.full(m, f107), np.full(m, f107),
                           np.full((m, 7), ap), version=0)
    rho = np.squeeze(out)[:, Variable.MASS_DENSITY]
    vrel = v - np.cross(np.array([0, 0, WE]), r)
    i_o = v/np.linalg.norm(v, axis=1)[:, None]
    j_o = np.cross(r, v); j_o /= np.linalg.norm(j_o, axis=1)[:, None]
    k_o = np.cross(i_o, j_o)
    vl = np.stack([np.einsum('ij,ij->i', vrel, e) for e in (i_o, j_o, k_o)], axis=1)
    sp = np.linalg.norm(vl, axis=1)
    area = (np.abs(vl)*AREAS).sum(axis=1)/sp
    return (0.5*rho*2.6*area*sp*vl[:, 0]).max()*1e3
print("\n(c) ITA envelope: day peak drag, Cd 2.6, box areas, mN")
for name, (f107, ap) in presets.items():
    pk = day_peak(250.0, f107, ap)
    lo, hi = 150.0, 1000.0
    while hi - lo > 0.1:
        mid = 0.5*(lo + hi)
        if day_peak(mid, f107, ap) <= 18.0: hi = mid
        else: lo = mid
    print("%-7s peak at 250 km %6.2f mN; within 18 mN from %.1f km" % (name, pk, hi))
