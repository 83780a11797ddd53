//! Open-loop command law: the ITA held at a constant thrust (the mean drag), MTAs idle.
//!
//! Used to characterise the plant (the paper's Fig. 1 drag and Fig. 2 gradiometer noise)
//! before any loop is closed.

use dfac_ipc::{mode, CommandFrame, SensorFrame, N_MTA};

/// Constant-thrust open-loop law.
#[derive(Clone, Copy, Debug)]
pub struct OpenLoop {
    ita_thrust: f64,
}

impl OpenLoop {
    /// A law that commands `ita_thrust` newtons every frame (non-finite or negative values
    /// command zero thrust).
    pub fn new(ita_thrust: f64) -> Self {
        let ita_thrust = if ita_thrust.is_finite() && ita_thrust > 0.0 {
            ita_thrust
        } else {
            0.0
        };
        Self { ita_thrust }
    }

    /// One frame: answer sensor frame i with command frame i.
    pub fn step(&mut self, sensors: &SensorFrame) -> CommandFrame {
        CommandFrame {
            frame: sensors.frame,
            time: sensors.time,
            ita_thrust: self.ita_thrust,
            mta_thrust: [0.0; N_MTA],
            mode: mode::OPEN_LOOP,
            health: 0,
            mtq_dipole: [0.0; 3],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_thrust_and_echoes_frame() {
        let mut law = OpenLoop::new(7.5e-3);
        let s = SensorFrame {
            frame: 42,
            time: 4.2,
            ..Default::default()
        };
        let c = law.step(&s);
        assert_eq!((c.frame, c.time, c.ita_thrust), (42, 4.2, 7.5e-3));
        assert!(c.mta_thrust.iter().all(|&u| u == 0.0));
        assert_eq!(OpenLoop::new(f64::NAN).step(&s).ita_thrust, 0.0);
    }
}
