//! Rigid-body dynamics: COM motion in J2000 (eq. 5) and attitude (eq. 6-7) integrated as a
//! quaternion with the full inertia tensor, by classical RK4.
//!
//! The state is (r, v, Q, omega): Q rotates body to J2000, omega is the inertial rate in body
//! axes. Euler angles (eq. 3) are derived for output only, never integrated.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

use crate::SimError;

/// A symmetric positive-definite inertia tensor and its inverse.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertia {
    /// J, kg m^2, body axes.
    pub j: Matrix3<f64>,
    /// J^-1.
    pub j_inv: Matrix3<f64>,
}

impl Inertia {
    /// From [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] (products as tensor entries, J_xy = Ixy). Refused
    /// unless positive definite and satisfying the triangle inequalities of a real body.
    pub fn new(c: &[f64; 6]) -> Result<Self, SimError> {
        let [xx, yy, zz, xy, xz, yz] = *c;
        let j = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
        let eig = j.symmetric_eigenvalues();
        let (a, b, d) = (eig[0], eig[1], eig[2]);
        let physical = a > 0.0 && b > 0.0 && d > 0.0 && a + b >= d && a + d >= b && b + d >= a;
        let bad = || {
            SimError::config(
                "plant.spacecraft.inertia_kgm2",
                format!("{c:?}"),
                "must be positive definite with principal moments obeying the triangle inequality",
            )
        };
        if !physical {
            return Err(bad());
        }
        let j_inv = j.try_inverse().ok_or_else(bad)?;
        Ok(Self { j, j_inv })
    }
}

/// The 6-axis state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State {
    /// COM position, J2000, m.
    pub r: Vector3<f64>,
    /// COM velocity, J2000, m/s.
    pub v: Vector3<f64>,
    /// Attitude, body to J2000.
    pub q: UnitQuaternion<f64>,
    /// Inertial angular rate, body axes, rad/s.
    pub w: Vector3<f64>,
}

/// Time derivative of a [`State`].
#[derive(Clone, Copy, Debug)]
pub struct Deriv {
    /// dr/dt.
    pub dr: Vector3<f64>,
    /// dv/dt.
    pub dv: Vector3<f64>,
    /// dQ/dt (not unit).
    pub dq: Quaternion<f64>,
    /// d omega/dt.
    pub dw: Vector3<f64>,
}

/// Forces and torques acting at one instant, as a right-hand side sees them.
#[derive(Clone, Copy, Debug)]
pub struct Loads {
    /// Total acceleration of the COM, J2000, m/s^2 (gravity + non-gravitational).
    pub accel: Vector3<f64>,
    /// Total torque, body axes, N m.
    pub torque: Vector3<f64>,
}

impl State {
    /// Derivative for the given loads (eq. 5, and eq. 7 with quaternion kinematics).
    #[inline]
    pub fn deriv(&self, loads: &Loads, inertia: &Inertia) -> Deriv {
        let w = self.w;
        let jw = inertia.j * w;
        let dw = inertia.j_inv * (loads.torque - w.cross(&jw));
        let dq = self.q.quaternion() * Quaternion::new(0.0, w.x, w.y, w.z) * 0.5;
        Deriv {
            dr: self.v,
            dv: loads.accel,
            dq,
            dw,
        }
    }

    /// `self + h * d`, renormalising the quaternion only at the end of a step.
    #[inline]
    fn add(&self, d: &Deriv, h: f64) -> Self {
        Self {
            r: self.r + d.dr * h,
            v: self.v + d.dv * h,
            q: UnitQuaternion::new_unchecked(self.q.quaternion() + d.dq * h),
            w: self.w + d.dw * h,
        }
    }
}

/// One RK4 stage as the right-hand side sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stage {
    /// 0..4 in RK4's order.
    pub index: usize,
    /// Time from the step's start: 0, h/2, h/2, h.
    pub offset: f64,
    /// RK4 weight: 1/6, 1/3, 1/3, 1/6.
    pub weight: f64,
}

/// One classical RK4 step of length `h`. `loads(stage, &state)` evaluates the right-hand side
/// and may record what it computes; it receives the stage's index, time offset and weight so
/// that the caller can share work between stages and accumulate step means consistent with the
/// integration.
#[inline]
pub fn rk4_step<F>(s: &State, h: f64, inertia: &Inertia, loads: F) -> State
where
    F: FnMut(Stage, &State) -> Loads,
{
    // A zero carry adds each increment as a plain sum: the same bits as without one.
    rk4_step_carried(s, &mut Carry::default(), h, inertia, loads)
}

/// What compensated (Kahan) summation of the position and velocity increments has not yet
/// added: the low-order bits a plain `r + dr` drops. Over the 53,700 steps of a revolution at
/// 0.1 s those drops add up to ~1 um in position (ulp(6.6e6 m) = 9e-10 m per step, partly
/// systematic); carried, they stay at the force evaluation's round-off (test orbit_reference).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Carry {
    r: Vector3<f64>,
    v: Vector3<f64>,
}

/// `x + d` with Kahan's compensation `c` (updated): the sum rounded once per step as if the
/// increments had been added exactly.
#[inline]
fn kahan(x: &Vector3<f64>, d: Vector3<f64>, c: &mut Vector3<f64>) -> Vector3<f64> {
    let y = d - *c;
    let t = x + y;
    *c = (t - x) - y;
    t
}

/// [`rk4_step`] with the position and velocity increments added through `carry`.
#[inline]
pub fn rk4_step_carried<F>(
    s: &State,
    carry: &mut Carry,
    h: f64,
    inertia: &Inertia,
    mut loads: F,
) -> State
where
    F: FnMut(Stage, &State) -> Loads,
{
    let stage = |index, offset, weight| Stage {
        index,
        offset,
        weight,
    };
    let k1 = s.deriv(&loads(stage(0, 0.0, 1.0 / 6.0), s), inertia);
    let s2 = s.add(&k1, 0.5 * h);
    let k2 = s2.deriv(&loads(stage(1, 0.5 * h, 1.0 / 3.0), &s2), inertia);
    let s3 = s.add(&k2, 0.5 * h);
    let k3 = s3.deriv(&loads(stage(2, 0.5 * h, 1.0 / 3.0), &s3), inertia);
    let s4 = s.add(&k3, h);
    let k4 = s4.deriv(&loads(stage(3, h, 1.0 / 6.0), &s4), inertia);
    let h6 = h / 6.0;
    let q = s.q.quaternion() + (k1.dq + (k2.dq + k3.dq) * 2.0 + k4.dq) * h6;
    State {
        r: kahan(
            &s.r,
            (k1.dr + 2.0 * (k2.dr + k3.dr) + k4.dr) * h6,
            &mut carry.r,
        ),
        v: kahan(
            &s.v,
            (k1.dv + 2.0 * (k2.dv + k3.dv) + k4.dv) * h6,
            &mut carry.v,
        ),
        q: UnitQuaternion::new_normalize(q),
        w: s.w + (k1.dw + 2.0 * (k2.dw + k3.dw) + k4.dw) * h6,
    }
}

/// LORF of eq. 2: columns i_O = v/|v|, j_O = r x v/|r x v|, k_O = i_O x j_O (LORF to J2000).
#[inline]
pub fn lorf(r: &Vector3<f64>, v: &Vector3<f64>) -> Matrix3<f64> {
    let i = v.normalize();
    let j = r.cross(v).normalize();
    let k = i.cross(&j);
    Matrix3::from_columns(&[i, j, k])
}

/// Orbit rate omega_O of eq. 4.
#[inline]
pub fn orbit_rate(r: &Vector3<f64>, v: &Vector3<f64>) -> f64 {
    r.cross(v).norm() / r.norm_squared()
}

/// Euler angles (roll q_x, pitch q_y, yaw q_z) of R(q) = Z(q_z) Y(q_y) X(q_x), eq. 3.
#[inline]
pub fn euler_zyx(r: &Matrix3<f64>) -> [f64; 3] {
    let qy = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    let qx = r[(2, 1)].atan2(r[(2, 2)]);
    let qz = r[(1, 0)].atan2(r[(0, 0)]);
    [qx, qy, qz]
}

/// R(q) = Z(q_z) Y(q_y) X(q_x) of eq. 3.
pub fn rot_zyx(q: &[f64; 3]) -> Matrix3<f64> {
    let x = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), q[0]);
    let y = nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), q[1]);
    let z = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), q[2]);
    (z * y * x).into_inner()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_round_trip() {
        let q = [1e-3, -2e-4, 3e-2];
        let e = euler_zyx(&rot_zyx(&q));
        for k in 0..3 {
            assert!((e[k] - q[k]).abs() < 1e-15);
        }
    }

    #[test]
    fn inertia_refuses_unphysical() {
        assert!(Inertia::new(&[173.8, 2823.9, 2796.6, 20.1, -1.8, -1.1]).is_ok());
        let e = Inertia::new(&[1.0, 1.0, 5.0, 0.0, 0.0, 0.0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("plant.spacecraft.inertia_kgm2"), "{e}");
        assert!(Inertia::new(&[-1.0, 1.0, 1.0, 0.0, 0.0, 0.0]).is_err());
    }
}
