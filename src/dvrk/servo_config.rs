//! The servo loop's configuration (rate, deadman, retries, the per-arm safety limits and
//! real-time policy) and its validation, and the names of the two arms it drives. Kept
//! apart from [`super::servo`], whose job is the tick itself.

use super::pins::ActiveLevel;
use super::realtime::RealTime;
use super::safety::Limits;
use serde::Serialize;
use std::time::Duration;

/// The two arms of the bilateral dVRK.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum ArmId {
    Psm1,
    Psm2,
}

impl ArmId {
    pub const ALL: [ArmId; 2] = [ArmId::Psm1, ArmId::Psm2];
    pub fn index(self) -> usize {
        self as usize
    }
    pub fn name(self) -> &'static str {
        match self {
            ArmId::Psm1 => "PSM1",
            ArmId::Psm2 => "PSM2",
        }
    }
}

/// Servo loop configuration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(default)]
pub struct ServoConfig {
    /// Tick rate (Hz), 100–1500.
    pub rate_hz: f64,
    /// Feedback older than this (while an arm is ready) faults: the dVRK's own FPGA
    /// watchdog default, 30 ms.
    #[serde(with = "millis")]
    pub deadman: Duration,
    /// Enabling and homing must finish within this.
    #[serde(with = "millis")]
    pub bringup_timeout: Duration,
    /// `state_command` is re-sent this often while waiting for its effect.
    #[serde(with = "millis")]
    pub command_retry: Duration,
    /// While faulted, `hold` is re-sent this often (UDP may lose one).
    #[serde(with = "millis")]
    pub hold_resend: Duration,
    /// A status report every this many ticks.
    pub status_every: u32,
    pub estop_active: ActiveLevel,
    pub limits: [Limits; 2],
    /// `SCHED_FIFO` priority and CPU pinning for the loop's thread (where the OS allows;
    /// refused → a logged warning and the default policy).
    pub realtime: RealTime,
}

mod millis {
    use serde::{Deserialize, Deserializer, Serializer};
    use std::time::Duration;
    pub fn serialize<S: Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(d.as_secs_f64() * 1000.0)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Duration, D::Error> {
        let ms = f64::deserialize(d)?;
        Duration::try_from_secs_f64(ms / 1000.0).map_err(serde::de::Error::custom)
    }
}

impl Default for ServoConfig {
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            deadman: Duration::from_millis(30),
            bringup_timeout: Duration::from_secs(30),
            command_retry: Duration::from_millis(500),
            hold_resend: Duration::from_millis(100),
            status_every: 10,
            estop_active: ActiveLevel::High,
            limits: [Limits::default(); 2],
            realtime: RealTime::default(),
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ServoConfigError {
    #[error("servo rate {0} Hz is outside 100–1500 Hz")]
    Rate(f64),
    #[error("{0} must be positive")]
    NonPositive(&'static str),
    #[error("arm {0}: workspace box is empty or not finite")]
    Workspace(&'static str),
}

impl ServoConfig {
    pub fn validate(&self) -> Result<(), ServoConfigError> {
        if !(100.0..=1500.0).contains(&self.rate_hz) {
            return Err(ServoConfigError::Rate(self.rate_hz));
        }
        if self.deadman.is_zero() {
            return Err(ServoConfigError::NonPositive("deadman"));
        }
        if self.status_every == 0 {
            return Err(ServoConfigError::NonPositive("status_every"));
        }
        for arm in ArmId::ALL {
            let l = &self.limits[arm.index()];
            if !l.workspace.is_valid() {
                return Err(ServoConfigError::Workspace(arm.name()));
            }
            for (name, v) in [
                ("max_speed", l.max_speed),
                ("max_angular_speed", l.max_angular_speed),
                ("max_jaw_speed", l.max_jaw_speed),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(ServoConfigError::NonPositive(name));
                }
            }
        }
        Ok(())
    }

    pub fn period(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.rate_hz)
    }
}
