//! One side of a flat plate in free-molecular flow: Sentman's model (Sentman 1961, "Free
//! molecule flow theory and its application to the determination of aerodynamic forces",
//! LMSC-448514) with the energy accommodation coefficient of Moe & Moe (2005) and Doornbos
//! (2012, "Thermospheric density and wind determination from satellite dynamics", sec. 5.2):
//! the gas, a drifting Maxwellian, is absorbed by the surface (its momentum fully transferred)
//! and re-emitted diffusely, as a half-Maxwellian at the temperature the accommodation gives.
//!
//! Why Sentman rather than Schaaf-Chambre: the satellite-drag literature for GOCE (the GOCE+
//! density and crosswind products, March et al. 2019 and 2021) uses it, and its one surface
//! parameter, the energy accommodation alpha, is the one those studies fit; Schaaf-Chambre's
//! separate normal and tangential momentum accommodations have no GOCE values.
//!
//! Per unit area and dynamic pressure q = rho V^2 / 2, for gas moving along the unit vector `u`
//! relative to the plate, a plate of outward normal `n`, gamma = -u.n (1 head on, 0 grazing,
//! negative on the lee side), speed ratio s = V / sqrt(2 k T / m), and r = V_r / V_i:
//!
//! ```text
//! e = exp(-s^2 gamma^2),  Z = 1 + erf(s gamma) = erfc(-s gamma)
//! g = e / (s sqrt(pi)) + gamma Z                       (incident flux of momentum along u)
//! f = g u - (Z / (2 s^2) + sqrt(pi) r g / 2) n         (force on the plate)
//! ```
//!
//! The first term is the incident momentum (along the flow, with the tangential part that is
//! the shear, 1 / (s sqrt(pi)) for a grazing plate), the second the incident gas's thermal
//! pressure and the re-emitted molecules' recoil. It is Sentman's drag and lift coefficients
//! (Doornbos 2012 eq. 5.15-5.16) written as one vector: f.u gives
//! `P/sqrt(pi) + gamma Q Z + gamma r (gamma sqrt(pi) Z + P) / 2` with P = e / s, Q = 1 +
//! 1/(2 s^2). The re-emission speed ratio (the hyperthermal form, incident energy m V^2 / 2):
//! `r = sqrt((1 + alpha (4 R T_w / V^2 - 1)) / 2)`, R = k / m.
//!
//! The Jacobian df/du (for the plant's linearised coefficients) is exact, from g' = Z and
//! Z' = 2 s e / sqrt(pi) (d/dgamma):
//! `J = g I - Z u n^T + (e / (s sqrt(pi)) + sqrt(pi) r Z / 2) n n^T`.

use nalgebra::{Matrix3, Vector3};

/// Boltzmann's constant, J/K (SI 2019, exact).
pub const BOLTZMANN: f64 = 1.380_649e-23;
/// Atomic mass constant, kg (CODATA 2018).
pub const AMU: f64 = 1.660_539_066_60e-27;

const SQRT_PI: f64 = 1.772_453_850_905_516;

/// The flow of one gas species as a plate sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stream {
    /// Speed ratio s = V / sqrt(2 k T / m).
    pub s: f64,
    /// Re-emitted over incident speed, V_r / V_i (Sentman with energy accommodation).
    pub r: f64,
}

/// Beyond this |s gamma| the exponential and the complementary error function no longer
/// reach the terms: exp(-36) / (s sqrt(pi)) and erfc(6) = 2e-17 are below half an ulp of the
/// O(1) terms they join, and on the lee side every term is below 1e-16.
const SATURATED: f64 = 6.0;

impl Stream {
    /// A species of molecular mass `mass_kg` at ambient temperature `temp_k`, met at relative
    /// speed `speed` by a wall at `wall_k` with energy accommodation `alpha` (0..1).
    pub fn new(speed: f64, temp_k: f64, mass_kg: f64, wall_k: f64, alpha: f64) -> Self {
        let s = speed / (2.0 * BOLTZMANN * temp_k / mass_kg).sqrt();
        let wall = 4.0 * BOLTZMANN * wall_k / (mass_kg * speed * speed);
        // alpha <= 1 and a wall colder than the flow's kinetic temperature keep this positive.
        let r = (0.5 * (1.0 + alpha * (wall - 1.0))).max(0.0).sqrt();
        Self { s, r }
    }
}

/// The scalars of one plate's force and Jacobian at incidence cosine gamma: the force is
/// `g u - normal n` and its Jacobian `g I - z u n^T + curvature n n^T`. Linear in them, so a
/// mixture of species is the mass-weighted sum of its species' terms.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlateTerms {
    /// g: incident momentum flux along u.
    pub g: f64,
    /// The normal coefficient: thermal pressure and re-emission recoil.
    pub normal: f64,
    /// Z = erfc(-s gamma) = dg/dgamma.
    pub z: f64,
    /// e / (s sqrt(pi)) + sqrt(pi) r Z / 2: -d(normal)/dgamma.
    pub curvature: f64,
}

impl PlateTerms {
    /// The terms of stream `st` at incidence cosine `gamma` (= -u.n).
    #[inline]
    pub fn new(st: &Stream, gamma: f64) -> Self {
        let sg = st.s * gamma;
        if sg <= -SATURATED {
            return Self::default();
        }
        let (e, z) = if sg >= SATURATED {
            (0.0, 2.0)
        } else {
            ((-sg * sg).exp(), libm::erfc(-sg))
        };
        Self::from_e_z(st, gamma, e, z)
    }

    /// The terms at `gamma` and at `-gamma` (two panels of opposite normals: the sides of a
    /// wing, opposite flats of the body) from one exponential and one complementary error
    /// function: e is even in s gamma and erfc(-x) = 2 - erfc(x). Z comes from erfc(|s gamma|),
    /// the small side, and 2 minus it on the other, as libm itself does for |x| >= 0.84375 (the
    /// same bits as [`Self::new`] there; below, within an ulp of 2).
    #[inline]
    pub fn pair(st: &Stream, gamma: f64) -> [Self; 2] {
        let sg = st.s * gamma;
        if sg >= SATURATED {
            return [Self::from_e_z(st, gamma, 0.0, 2.0), Self::default()];
        }
        if sg <= -SATURATED {
            return [Self::default(), Self::from_e_z(st, -gamma, 0.0, 2.0)];
        }
        let e = (-sg * sg).exp();
        let small = libm::erfc(sg.abs());
        let large = 2.0 - small;
        let (z_plus, z_minus) = if sg > 0.0 {
            (large, small)
        } else {
            (small, large)
        };
        [
            Self::from_e_z(st, gamma, e, z_plus),
            Self::from_e_z(st, -gamma, e, z_minus),
        ]
    }

    /// The terms from e = exp(-s^2 gamma^2) and Z = erfc(-s gamma).
    #[inline]
    fn from_e_z(st: &Stream, gamma: f64, e: f64, z: f64) -> Self {
        let g = e / (st.s * SQRT_PI) + gamma * z;
        Self {
            g,
            normal: z / (2.0 * st.s * st.s) + 0.5 * SQRT_PI * st.r * g,
            z,
            curvature: e / (st.s * SQRT_PI) + 0.5 * SQRT_PI * st.r * z,
        }
    }

    /// `self + w * o` (mixing species by mass fraction).
    #[inline]
    pub fn add_weighted(&mut self, w: f64, o: &Self) {
        self.g += w * o.g;
        self.normal += w * o.normal;
        self.z += w * o.z;
        self.curvature += w * o.curvature;
    }

    /// The force for flow `u` on a plate of normal `n`.
    #[inline]
    pub fn force(&self, u: &Vector3<f64>, n: &Vector3<f64>) -> Vector3<f64> {
        self.g * u - self.normal * n
    }

    /// The force's Jacobian with respect to `u` (u free, not kept unit).
    #[inline]
    pub fn jacobian(&self, u: &Vector3<f64>, n: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::from_diagonal_element(self.g) - self.z * (u * n.transpose())
            + self.curvature * (n * n.transpose())
    }
}

/// Force per unit area and dynamic pressure on one side of a plate (outward normal `n`, unit)
/// from gas moving along `u` (unit) relative to it.
#[inline]
pub fn plate_force(st: &Stream, u: &Vector3<f64>, n: &Vector3<f64>) -> Vector3<f64> {
    PlateTerms::new(st, -u.dot(n)).force(u, n)
}

/// [`plate_force`] and its Jacobian with respect to `u` (u free, not kept unit).
#[inline]
pub fn plate_force_jacobian(
    st: &Stream,
    u: &Vector3<f64>,
    n: &Vector3<f64>,
) -> (Vector3<f64>, Matrix3<f64>) {
    let t = PlateTerms::new(st, -u.dot(n));
    (t.force(u, n), t.jacobian(u, n))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stream(s: f64, r: f64) -> Stream {
        Stream { s, r }
    }

    #[test]
    fn a_plate_parallel_to_the_flow_feels_the_textbook_shear_and_no_recoil_beyond_it() {
        // gamma = 0: e = 1, Z = 1. Shear 1/(s sqrt(pi)) along the flow (Schaaf & Chambre's
        // grazing plate with full tangential accommodation); normal: the gas's thermal
        // pressure 1/(2 s^2) (n k T / 2 over q) plus the re-emitted recoil r / (2 s).
        let (s, r) = (7.5, 0.2);
        let f = plate_force(&stream(s, r), &Vector3::x(), &Vector3::z());
        let shear = 1.0 / (s * SQRT_PI);
        assert!((f.x - shear).abs() < 1e-16, "{f}");
        assert_eq!(f.y, 0.0);
        let normal = 1.0 / (2.0 * s * s) + r / (2.0 * s);
        assert!((f.z + normal).abs() < 1e-16, "{f}");
    }

    #[test]
    fn a_plate_normal_to_the_flow_has_the_textbook_drag() {
        // gamma = 1, large s: e -> 0, Z -> 2: Cd = 2 + 1/s^2 + sqrt(pi) r (Sentman's flat plate
        // facing the flow), all along the flow, no lift.
        let (s, r) = (9.0, 0.2);
        let u = -Vector3::x();
        let f = plate_force(&stream(s, r), &u, &Vector3::x());
        let cd = 2.0 + 1.0 / (s * s) + SQRT_PI * r;
        // e = exp(-81) ~ 7e-36 and erfc(-9) = 2 - 4e-37: the limit holds to rounding.
        assert!((f.dot(&u) - cd).abs() < 4.0 * f64::EPSILON * cd, "{f}");
        assert!(f.y == 0.0 && f.z == 0.0);
    }

    #[test]
    fn the_force_is_sentmans_drag_and_lift_coefficients() {
        // Doornbos (2012) eq. 5.15-5.16 in its own variables, at an oblique incidence.
        let (s, r) = (6.0, 0.15);
        let st = stream(s, r);
        let n = Vector3::new(0.3, -0.2, 0.9).normalize();
        let u = Vector3::new(-0.8, 0.1, -0.55).normalize();
        let gamma = -u.dot(&n);
        let p = (-(gamma * s).powi(2)).exp() / s;
        let z = 1.0 + libm::erf(gamma * s);
        let q = 1.0 + 1.0 / (2.0 * s * s);
        let cd = p / SQRT_PI + gamma * q * z + 0.5 * gamma * r * (gamma * SQRT_PI * z + p);
        // Lift direction: in the (u, n) plane, normal to u, pointing away from n's side.
        let ul = (-(n + gamma * u)).normalize();
        let l = -ul.dot(&n);
        let cl = l / (2.0 * s * s) * z + 0.5 * l * r * (gamma * SQRT_PI * z + p);
        let f = plate_force(&st, &u, &n);
        assert!((f.dot(&u) - cd).abs() < 1e-14, "{} {cd}", f.dot(&u));
        assert!((f.dot(&ul) - cl).abs() < 1e-14, "{} {cl}", f.dot(&ul));
        assert!(f.dot(&u.cross(&n)).abs() < 1e-15);
    }

    #[test]
    fn the_saturated_shortcut_agrees_with_the_full_functions() {
        // Just inside and beyond |s gamma| = 6, the terms with and without the shortcut.
        let st = stream(8.0, 0.2);
        for gamma in [0.7499, 0.75, 0.76, 1.0, -0.7499, -0.75, -1.0] {
            let t = PlateTerms::new(&st, gamma);
            let sg = st.s * gamma;
            let (e, z) = ((-sg * sg).exp(), libm::erfc(-sg));
            let g = e / (st.s * SQRT_PI) + gamma * z;
            let normal = z / (2.0 * st.s * st.s) + 0.5 * SQRT_PI * st.r * g;
            let curvature = e / (st.s * SQRT_PI) + 0.5 * SQRT_PI * st.r * z;
            for (a, b) in [
                (t.g, g),
                (t.normal, normal),
                (t.z, z),
                (t.curvature, curvature),
            ] {
                // 1e-16 absolute on terms of order 0.01..2: below the rounding of the sums.
                assert!((a - b).abs() < 1e-16, "gamma {gamma}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn the_jacobian_matches_central_differences() {
        let st = stream(7.2, 0.19);
        let n = Vector3::new(0.1, 0.98, -0.15).normalize();
        for u in [
            Vector3::new(-1.0, 0.03, -0.02),
            Vector3::new(-0.6, -0.7, 0.2),
            Vector3::new(-0.99, 0.1, 0.05),
        ] {
            let u = u.normalize();
            let (f, j) = plate_force_jacobian(&st, &u, &n);
            assert_eq!(f, plate_force(&st, &u, &n));
            let h = 1e-6;
            for k in 0..3 {
                let mut d = Vector3::zeros();
                d[k] = h;
                let fd =
                    (plate_force(&st, &(u + d), &n) - plate_force(&st, &(u - d), &n)) / (2.0 * h);
                // Central differences: truncation ~h^2 |f'''| ~ 1e-12 * s^2 and rounding
                // ~eps / h ~ 2e-10.
                for i in 0..3 {
                    assert!((fd[i] - j[(i, k)]).abs() < 1e-9, "{k} {i}: {fd} {j}");
                }
            }
        }
    }

    #[test]
    fn the_re_emission_speed_follows_the_accommodation() {
        // alpha = 0: the molecules leave with the incident energy, V_r / V_i = sqrt(1/2);
        // alpha = 1: with the wall's, sqrt(2 R T_w) / V; atomic oxygen at 7.7 km/s.
        let m = 16.0 * AMU;
        assert!((Stream::new(7700.0, 1000.0, m, 300.0, 0.0).r - 0.5f64.sqrt()).abs() < 1e-15);
        let full = Stream::new(7700.0, 1000.0, m, 300.0, 1.0).r;
        let want = (2.0 * BOLTZMANN * 300.0 / m).sqrt() / 7700.0;
        assert!((full - want).abs() < 1e-15, "{full} {want}");
        let s = Stream::new(7700.0, 1000.0, m, 300.0, 0.9).s;
        assert!((s - 7700.0 / (2.0 * BOLTZMANN * 1000.0 / m).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn a_pair_is_both_sides_evaluated_alone() {
        // Z = 2 - erfc(|s gamma|) on the windward side: libm's own formula from |x| = 0.84375
        // on (the same bits), below it within an ulp of 2 (2 eps) of libm's erfc(-x); each
        // term's own rounding of an O(1) sum adds up to one ulp more.
        let st = stream(7.4, 0.18);
        for gamma in [0.0, 1e-4, -3e-3, 0.05, -0.11, 0.2, -0.5, 0.8, -0.95, 1.0] {
            let [p, m] = PlateTerms::pair(&st, gamma);
            for (got, want) in [
                (p, PlateTerms::new(&st, gamma)),
                (m, PlateTerms::new(&st, -gamma)),
            ] {
                if (st.s * gamma).abs() >= 0.84375 {
                    assert_eq!(got, want, "gamma {gamma}");
                }
                for (a, b) in [
                    (got.g, want.g),
                    (got.normal, want.normal),
                    (got.z, want.z),
                    (got.curvature, want.curvature),
                ] {
                    assert!(
                        (a - b).abs() <= 4.0 * f64::EPSILON,
                        "gamma {gamma}: {a} vs {b}"
                    );
                }
            }
        }
    }
}
