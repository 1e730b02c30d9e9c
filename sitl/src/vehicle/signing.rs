//! MAVLink 2 signing as ArduPilot does it once a key is in its storage: every frame the
//! vehicle sends is signed, and a frame it hears is taken only with a good signature, but for
//! RADIO_STATUS and RADIO (which radios inject unsigned). Bad frames are dropped without a
//! word, as ArduPilot drops them.
//!
//! Where this differs from ArduPilot: the key comes from the simulator's configuration (the
//! vehicles fly from the start, and ArduPilot refuses SETUP_SIGNING when armed, so a key set
//! "on the ground" is the configured one), and there is no channel 0 that takes unsigned
//! frames (ArduPilot trusts its first serial port, USB): every peer of the vehicle's endpoint
//! is as one on ArduPilot's SERIAL1 and up. The signing clock is the vehicle's unix time.

use cotiming_mav::dialect::cotiming::*;
use cotiming_mav::frame::Frame;
use cotiming_mav::signing::{Check, Key, Signing};
use mavlink_core::MessageData;

use super::{Dest, Msgs, Vehicle};
use crate::mission::Peer;

/// RADIO_STATUS and RADIO: ArduPilot takes them unsigned on a signed link.
const UNSIGNED_OK: [u32; 2] = [RADIO_STATUS_DATA::ID, RADIO_DATA::ID];

impl Vehicle {
    /// Signs with `key` from now on (None: unsigned, the default).
    pub fn set_signing_key(&mut self, key: Option<Key>) {
        self.signing = key.map(|k| Signing::new(k, 0, 0.0).named("autopilot"));
    }

    /// The vehicle's signing, when on: what it accepted and rejected.
    pub fn signing(&self) -> Option<&Signing> {
        self.signing.as_ref()
    }

    fn unix_s(&self) -> f64 {
        self.epoch_us as f64 * 1e-6 + self.t()
    }

    /// Whether a frame heard at the vehicle's endpoint is taken (handled or routed on).
    pub fn admit(&mut self, frame: &Frame) -> bool {
        let now = self.unix_s();
        match &mut self.signing {
            None => true,
            Some(s) => {
                s.check(now, &frame.bytes) == Check::Good || UNSIGNED_OK.contains(&frame.msgid)
            }
        }
    }

    /// A frame the vehicle sends (`frame::encode`d), signed when it has a key.
    pub fn seal(&mut self, bytes: Vec<u8>) -> Vec<u8> {
        let now = self.unix_s();
        match &mut self.signing {
            None => bytes,
            Some(s) => s.sign(now, &bytes),
        }
    }

    /// SETUP_SIGNING: ArduPilot will not change its key while armed, and the vehicle is
    /// always flying.
    pub(super) fn setup_signing(&mut self, from: Peer) -> Msgs {
        vec![(
            Dest::To(from),
            self.status(
                MavSeverity::MAV_SEVERITY_WARNING,
                "ERROR: Won't setup signing when armed",
            ),
        )]
    }
}
