//! GOCE as flat panels in free-molecular flow: each panel's Sentman force ([`super::sentman`])
//! for every gas species of NRLMSISE-00, weighted by the species' share of the mass density
//! (each species has its own speed ratio: helium's is half atomic oxygen's), and its torque
//! about the centre of mass at the panel's centroid.
//!
//! A panel is one side of a flat surface: a thin wing or fin is two panels with opposite
//! normals at the same centroid. Self-shadowing: the body hides part of the thermal flux from
//! the surfaces at its concave junctions (17 % of it from the wings and fins, 9 % from the
//! flats they stand on); each panel's force is scaled by its unshadowed share, computed by
//! test particles at zero incidence (`tools/refgen/shadowing_mc.py`), constant in attitude
//! (at 2 deg of cross-flow the shares move by up to 1.5 % on the wings, 9 % on the fins).
//! Molecules re-emitted by one surface onto another are not followed.
//!
//! Coefficients are per dynamic pressure q = rho V^2 / 2: force = q C_F (m^2), torque = q C_T
//! (m^3), body axes, for gas moving along the unit vector `u` relative to the body.

use nalgebra::{Matrix3, Vector3};

use super::sentman::{PlateTerms, Stream, AMU};
use crate::SimError;

/// NRLMSISE-00's species in its output order, with the masses (u) its total mass density is
/// summed with (so the mass fractions add up to the density it reports).
pub const SPECIES: [(&str, f64); 8] = [
    ("He", 4.0),
    ("O", 16.0),
    ("N2", 28.0),
    ("O2", 32.0),
    ("Ar", 40.0),
    ("H", 1.0),
    ("N", 14.0),
    ("anomalous O", 16.0),
];

/// The gas at a point: its temperature and composition.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Gas {
    /// Neutral temperature, K.
    pub temp_k: f64,
    /// Mass fraction of each of [`SPECIES`] (sums to 1).
    pub mass_fractions: [f64; 8],
}

// Linear extrapolation between samples (the plant's environment cache).
impl core::ops::Add for Gas {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self {
            temp_k: self.temp_k + o.temp_k,
            mass_fractions: core::array::from_fn(|j| self.mass_fractions[j] + o.mass_fractions[j]),
        }
    }
}

impl core::ops::Sub for Gas {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self {
            temp_k: self.temp_k - o.temp_k,
            mass_fractions: core::array::from_fn(|j| self.mass_fractions[j] - o.mass_fractions[j]),
        }
    }
}

impl core::ops::Mul<f64> for Gas {
    type Output = Self;
    fn mul(self, k: f64) -> Self {
        Self {
            temp_k: self.temp_k * k,
            mass_fractions: self.mass_fractions.map(|w| w * k),
        }
    }
}

/// One side of a flat surface.
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    /// Name (for reports and errors).
    pub name: String,
    /// Area, m^2 (the plant passes the geometric area times the panel's unshadowed share).
    pub area_m2: f64,
    /// Outward unit normal, body axes.
    pub normal: Vector3<f64>,
    /// Centroid relative to the centre of mass, body axes, m.
    pub centroid_m: Vector3<f64>,
}

/// Force and torque per dynamic pressure, body axes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Coefficients {
    /// C_F, m^2: force = q C_F.
    pub force: Vector3<f64>,
    /// C_T, m^3: torque about the centre of mass = q C_T.
    pub torque: Vector3<f64>,
}

/// [`Coefficients`] and their derivatives with respect to the flow direction `u`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Linearised {
    /// At the flow direction of the evaluation.
    pub at: Coefficients,
    /// d C_F / d u, m^2.
    pub d_force: Matrix3<f64>,
    /// d C_T / d u, m^3.
    pub d_torque: Matrix3<f64>,
}

/// The panel set with its gas-surface interaction.
#[derive(Clone, Debug, PartialEq)]
pub struct PanelModel {
    panels: Vec<Panel>,
    /// The panels in evaluation order: each with the later panel of exactly opposite normal
    /// it shares its exponentials and error functions with ([`PlateTerms::pair`]), if any.
    groups: Vec<(usize, Option<usize>)>,
    /// Energy accommodation coefficient.
    alpha: f64,
    /// Wall temperature, K.
    wall_k: f64,
}

impl PanelModel {
    /// A panel set; `key` names the scenario list in errors. Normals need not be unit (they are
    /// normalised); areas must be positive.
    pub fn new(key: &str, panels: Vec<Panel>, alpha: f64, wall_k: f64) -> Result<Self, SimError> {
        if panels.is_empty() {
            return Err(SimError::config(key, "[]", "must list at least one panel"));
        }
        let mut out = Vec::with_capacity(panels.len());
        for (k, mut p) in panels.into_iter().enumerate() {
            let norm = p.normal.norm();
            if !(norm.is_finite() && norm > 0.0) {
                return Err(SimError::config(
                    &format!("{key}[{k}].normal"),
                    format!("{:?}", p.normal.as_slice()),
                    "must be a non-zero finite vector",
                ));
            }
            p.normal /= norm;
            out.push(p);
        }
        let mut paired = vec![false; out.len()];
        let mut groups = Vec::with_capacity(out.len());
        for j in 0..out.len() {
            if paired[j] {
                continue;
            }
            let mate = (j + 1..out.len()).find(|&k| !paired[k] && out[k].normal == -out[j].normal);
            if let Some(k) = mate {
                paired[k] = true;
            }
            groups.push((j, mate));
        }
        Ok(Self {
            panels: out,
            groups,
            alpha,
            wall_k,
        })
    }

    /// The panels (normals unit).
    pub fn panels(&self) -> &[Panel] {
        &self.panels
    }

    /// The gas as streams of distinct molecular mass with their mass fractions (anomalous
    /// oxygen has atomic oxygen's mass, so the two are one stream: the same speed ratio).
    fn streams(&self, speed: f64, gas: &Gas) -> [(f64, Stream); 7] {
        let w = &gas.mass_fractions;
        let stream = |j: usize| {
            Stream::new(
                speed,
                gas.temp_k,
                SPECIES[j].1 * AMU,
                self.wall_k,
                self.alpha,
            )
        };
        [
            (w[0], stream(0)),
            (w[1] + w[7], stream(1)),
            (w[2], stream(2)),
            (w[3], stream(3)),
            (w[4], stream(4)),
            (w[5], stream(5)),
            (w[6], stream(6)),
        ]
    }

    /// The mixture terms of panel `j` for flow `u`, and of its opposite `mate` if it has one
    /// (its incidence cosine is exactly -gamma: the normals are exact negatives).
    #[inline]
    fn terms(
        &self,
        streams: &[(f64, Stream); 7],
        u: &Vector3<f64>,
        (j, mate): (usize, Option<usize>),
    ) -> [PlateTerms; 2] {
        let gamma = -u.dot(&self.panels[j].normal);
        let mut t = [PlateTerms::default(); 2];
        for (w, st) in streams {
            if *w > 0.0 {
                if mate.is_some() {
                    let [a, b] = PlateTerms::pair(st, gamma);
                    t[0].add_weighted(*w, &a);
                    t[1].add_weighted(*w, &b);
                } else {
                    t[0].add_weighted(*w, &PlateTerms::new(st, gamma));
                }
            }
        }
        t
    }

    /// The panels with their mixture terms for flow `u`, in evaluation order.
    #[inline]
    fn each_panel<'a>(
        &'a self,
        streams: &'a [(f64, Stream); 7],
        u: &'a Vector3<f64>,
    ) -> impl Iterator<Item = (&'a Panel, PlateTerms)> + 'a {
        self.groups.iter().flat_map(move |&(j, mate)| {
            let [a, b] = self.terms(streams, u, (j, mate));
            core::iter::once((&self.panels[j], a)).chain(mate.map(|k| (&self.panels[k], b)))
        })
    }

    /// Coefficients for gas moving along `u` (unit, body axes) at `speed` (m/s).
    pub fn coefficients(&self, u: &Vector3<f64>, speed: f64, gas: &Gas) -> Coefficients {
        let streams = self.streams(speed, gas);
        let mut c = Coefficients::default();
        for (p, t) in self.each_panel(&streams, u) {
            let f = p.area_m2 * t.force(u, &p.normal);
            c.force += f;
            c.torque += p.centroid_m.cross(&f);
        }
        c
    }

    /// [`Self::coefficients`] with their exact derivatives with respect to `u`.
    pub fn linearised(&self, u: &Vector3<f64>, speed: f64, gas: &Gas) -> Linearised {
        let streams = self.streams(speed, gas);
        let mut l = Linearised::default();
        for (p, t) in self.each_panel(&streams, u) {
            let f = p.area_m2 * t.force(u, &p.normal);
            let j = p.area_m2 * t.jacobian(u, &p.normal);
            l.at.force += f;
            l.at.torque += p.centroid_m.cross(&f);
            l.d_force += j;
            l.d_torque += p.centroid_m.cross_matrix() * j;
        }
        l
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn oxygen() -> Gas {
        let mut w = [0.0; 8];
        w[1] = 1.0;
        Gas {
            temp_k: 1000.0,
            mass_fractions: w,
        }
    }

    fn plate(name: &str, area: f64, n: [f64; 3], c: [f64; 3]) -> Panel {
        Panel {
            name: name.into(),
            area_m2: area,
            normal: Vector3::from(n),
            centroid_m: Vector3::from(c),
        }
    }

    #[test]
    fn a_cube_in_head_on_flow_has_drag_only_and_no_torque_about_its_centre() {
        let faces = [
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ];
        let panels = faces
            .iter()
            .map(|n| plate("face", 1.0, *n, n.map(|x| 0.5 * x)))
            .collect();
        let m = PanelModel::new("plant.aero.panels", panels, 0.93, 300.0).unwrap();
        let u = -Vector3::x();
        let c = m.coefficients(&u, 7700.0, &oxygen());
        assert!(c.force.x < -2.0, "{}", c.force);
        assert!(c.force.y.abs() < 1e-15 && c.force.z.abs() < 1e-15);
        assert!(c.torque.norm() < 1e-15, "{}", c.torque);
    }

    #[test]
    fn the_linearisation_is_the_sum_of_the_plates_and_their_jacobians() {
        let panels = vec![
            plate("front", 1.1, [1.0, 0.0, 0.0], [2.6, 0.0, 0.0]),
            plate("fin", 0.5, [0.0, 1.0, 0.2], [-2.3, 0.4, 0.1]),
        ];
        let m = PanelModel::new("p", panels, 0.85, 350.0).unwrap();
        let u = Vector3::new(-1.0, 0.02, -0.03).normalize();
        let mut gas = oxygen();
        gas.mass_fractions = [0.01, 0.6, 0.37, 0.02, 0.0, 0.0, 0.0, 0.0];
        let l = m.linearised(&u, 7650.0, &gas);
        assert_eq!(l.at, m.coefficients(&u, 7650.0, &gas));
        let h = 1e-6;
        for k in 0..3 {
            let mut d = Vector3::zeros();
            d[k] = h;
            let (p, q) = (
                m.coefficients(&(u + d), 7650.0, &gas),
                m.coefficients(&(u - d), 7650.0, &gas),
            );
            let df = (p.force - q.force) / (2.0 * h);
            let dt = (p.torque - q.torque) / (2.0 * h);
            for i in 0..3 {
                // Central differences: rounding ~eps |C| / h ~ 1e-9, truncation smaller.
                assert!((df[i] - l.d_force[(i, k)]).abs() < 1e-8);
                assert!((dt[i] - l.d_torque[(i, k)]).abs() < 3e-8);
            }
        }
    }

    #[test]
    fn panels_of_opposite_normals_share_their_terms_to_rounding() {
        // A wing (two sides), opposite flats, and one unpaired panel, against each panel's
        // terms evaluated alone (PlateTerms::new): the pairing is exact to rounding.
        let panels = vec![
            plate("flat +y", 2.5, [0.0, 1.0, 0.0], [0.0, 0.58, 0.0]),
            plate("wing", 1.4, [0.0, 0.0, 1.0], [-1.3, 0.0, 0.84]),
            plate("front", 1.1, [1.0, 0.0, 0.0], [2.6, 0.0, 0.0]),
            plate("wing (back)", 1.4, [0.0, 0.0, -1.0], [-1.3, 0.0, 0.84]),
            plate("flat -y", 2.5, [0.0, -1.0, 0.0], [0.0, -0.58, 0.0]),
        ];
        let m = PanelModel::new("p", panels, 0.93, 300.0).unwrap();
        assert_eq!(m.groups, vec![(0, Some(4)), (1, Some(3)), (2, None)]);
        let u = Vector3::new(-1.0, 0.013, -0.002).normalize();
        let mut gas = oxygen();
        gas.mass_fractions = [0.02, 0.6, 0.35, 0.03, 0.0, 0.0, 0.0, 0.0];
        let streams = m.streams(7700.0, &gas);
        let mut alone = Coefficients::default();
        for p in m.panels() {
            let gamma = -u.dot(&p.normal);
            let mut t = PlateTerms::default();
            for (w, st) in &streams {
                if *w > 0.0 {
                    t.add_weighted(*w, &PlateTerms::new(st, gamma));
                }
            }
            let f = p.area_m2 * t.force(&u, &p.normal);
            alone.force += f;
            alone.torque += p.centroid_m.cross(&f);
        }
        let c = m.coefficients(&u, 7700.0, &gas);
        // Sums of ~10 terms of O(1) m^2 with Z off by up to an ulp of 2: 1e-14 is ~50 ulp.
        assert!(
            (c.force - alone.force).norm() < 1e-14,
            "{} vs {}",
            c.force,
            alone.force
        );
        assert!(
            (c.torque - alone.torque).norm() < 1e-14,
            "{} vs {}",
            c.torque,
            alone.torque
        );
        assert!(c.force.x < -2.0);
    }

    #[test]
    fn a_zero_normal_is_refused_by_name() {
        let e = PanelModel::new(
            "plant.aero.panels",
            vec![plate("x", 1.0, [0.0, 0.0, 0.0], [0.0; 3])],
            0.9,
            300.0,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("plant.aero.panels[0].normal"), "{e}");
    }
}
