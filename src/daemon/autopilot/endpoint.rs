//! Where the autopilot is, named as MAVLink tools name it (MAVProxy, mavlink-router):
//!
//! - `udpout:HOST:PORT` (or a bare `HOST:PORT`): send to the autopilot's UDP port; only
//!   datagrams from that address are taken;
//! - `udpin:ADDR:PORT`: listen, and answer the autopilot at the address it sends from (as
//!   ArduPilot's `udpclient` expects); only that address is taken once it is linked;
//! - `tcp:HOST:PORT`: a TCP client, reconnecting;
//! - `serial:DEVICE:BAUD` (or a bare `/dev/...:BAUD`): a serial port, the usual companion
//!   wiring (a UART to the flight controller).
//!
//! Pure: this is the name and its rules ([`Gate`]); the shell opens the sockets.

use std::net::SocketAddr;

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    UdpOut(SocketAddr),
    UdpIn(SocketAddr),
    /// `host:port` (resolved when connecting).
    Tcp(String),
    Serial {
        device: String,
        baud: u32,
    },
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Endpoint::UdpOut(a) => write!(f, "udpout:{a}"),
            Endpoint::UdpIn(a) => write!(f, "udpin:{a}"),
            Endpoint::Tcp(h) => write!(f, "tcp:{h}"),
            Endpoint::Serial { device, baud } => write!(f, "serial:{device}:{baud}"),
        }
    }
}

const FORMS: &str = "udpout:HOST:PORT, udpin:ADDR:PORT, tcp:HOST:PORT or serial:DEVICE:BAUD";

fn addr(s: &str) -> Result<SocketAddr, String> {
    s.parse::<SocketAddr>()
        .map_err(|e| format!("{s:?} is not an address:port ({e})"))
}

fn serial(rest: &str) -> Result<Endpoint, String> {
    let (device, baud) = rest
        .rsplit_once(':')
        .ok_or_else(|| format!("serial wants DEVICE:BAUD, not {rest:?}"))?;
    let baud: u32 = baud
        .parse()
        .map_err(|_| format!("serial baud rate {baud:?} is not a number"))?;
    if device.is_empty() || !(300..=12_000_000).contains(&baud) {
        return Err(format!(
            "serial wants a device and a baud rate in 300..12000000, not {rest:?}"
        ));
    }
    Ok(Endpoint::Serial {
        device: device.to_string(),
        baud,
    })
}

impl std::str::FromStr for Endpoint {
    type Err = String;

    fn from_str(s: &str) -> Result<Endpoint, String> {
        let s = s.trim();
        if let Some(rest) = s.strip_prefix("udpout:") {
            return addr(rest).map(Endpoint::UdpOut);
        }
        if let Some(rest) = s.strip_prefix("udpin:") {
            return addr(rest).map(Endpoint::UdpIn);
        }
        if let Some(rest) = s.strip_prefix("tcp:") {
            let (host, port) = rest
                .rsplit_once(':')
                .ok_or_else(|| format!("tcp wants HOST:PORT, not {rest:?}"))?;
            if host.is_empty() || port.parse::<u16>().is_err() {
                return Err(format!("tcp wants HOST:PORT, not {rest:?}"));
            }
            return Ok(Endpoint::Tcp(rest.to_string()));
        }
        if let Some(rest) = s.strip_prefix("serial:") {
            return serial(rest);
        }
        if s.starts_with('/') {
            return serial(s);
        }
        addr(s)
            .map(Endpoint::UdpOut)
            .map_err(|e| format!("{e}; an endpoint is {FORMS}"))
    }
}

/// Which datagrams on the autopilot link are the autopilot's: the rule behind "telemetry only
/// from the autopilot, over the linked endpoint".
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Gate {
    /// udpout: only this address.
    Fixed(SocketAddr),
    /// udpin: the address the autopilot's heartbeat came from; relinked only after the link
    /// was lost (a restarted autopilot sends from a new port), never while it is up.
    Learn(Option<SocketAddr>),
    /// tcp, serial: the connection is the autopilot.
    Stream,
}

impl Gate {
    pub fn of(ep: &Endpoint) -> Gate {
        match ep {
            Endpoint::UdpOut(a) => Gate::Fixed(*a),
            Endpoint::UdpIn(_) => Gate::Learn(None),
            Endpoint::Tcp(_) | Endpoint::Serial { .. } => Gate::Stream,
        }
    }

    /// Whether a datagram from `from` is taken; `heartbeat`: it carries the autopilot's own
    /// heartbeat (which links an unlinked udpin endpoint).
    pub fn admit(&mut self, from: Option<SocketAddr>, heartbeat: bool) -> bool {
        match self {
            Gate::Fixed(a) => from == Some(*a),
            Gate::Learn(Some(a)) => from == Some(*a),
            Gate::Learn(linked @ None) => {
                if heartbeat && from.is_some() {
                    *linked = from;
                    true
                } else {
                    false
                }
            }
            Gate::Stream => true,
        }
    }

    /// The link was lost: a udpin endpoint may link to a new address.
    pub fn unlink(&mut self) {
        if let Gate::Learn(a) = self {
            *a = None;
        }
    }

    /// Where to answer the autopilot on UDP (none before a udpin endpoint is linked, and none
    /// on a stream).
    pub fn peer(&self) -> Option<SocketAddr> {
        match self {
            Gate::Fixed(a) | Gate::Learn(Some(a)) => Some(*a),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_as_mavlink_tools_write_them() {
        let a: SocketAddr = "127.0.0.1:14560".parse().unwrap();
        assert_eq!(
            "127.0.0.1:14560".parse::<Endpoint>(),
            Ok(Endpoint::UdpOut(a))
        );
        assert_eq!(
            "udpout:127.0.0.1:14560".parse::<Endpoint>(),
            Ok(Endpoint::UdpOut(a))
        );
        assert_eq!(
            "udpin:127.0.0.1:14560".parse::<Endpoint>(),
            Ok(Endpoint::UdpIn(a))
        );
        assert_eq!(
            "tcp:localhost:5760".parse::<Endpoint>(),
            Ok(Endpoint::Tcp("localhost:5760".into()))
        );
        let s = Endpoint::Serial {
            device: "/dev/ttyAMA0".into(),
            baud: 921_600,
        };
        assert_eq!(
            "serial:/dev/ttyAMA0:921600".parse::<Endpoint>(),
            Ok(s.clone())
        );
        assert_eq!("/dev/ttyAMA0:921600".parse::<Endpoint>(), Ok(s.clone()));
        assert_eq!(s.to_string(), "serial:/dev/ttyAMA0:921600");
        for bad in [
            "udpin:nowhere",
            "tcp:5760",
            "serial:/dev/ttyS0",
            "serial:/dev/ttyS0:fast",
            "/dev/x:1",
            "hello",
        ] {
            assert!(bad.parse::<Endpoint>().is_err(), "{bad}");
        }
    }

    #[test]
    fn a_udpin_link_is_the_autopilot_heartbeat_s_sender_until_lost() {
        let ap: SocketAddr = "127.0.0.1:40000".parse().unwrap();
        let other: SocketAddr = "127.0.0.1:40001".parse().unwrap();
        let mut g = Gate::of(&Endpoint::UdpIn("0.0.0.0:14550".parse().unwrap()));
        assert!(!g.admit(Some(other), false), "no heartbeat: not linked");
        assert!(g.admit(Some(ap), true));
        assert_eq!(g.peer(), Some(ap));
        assert!(
            !g.admit(Some(other), true),
            "another sender, even with a heartbeat"
        );
        assert!(g.admit(Some(ap), false));
        g.unlink();
        assert!(
            g.admit(Some(other), true),
            "after a loss, a restarted autopilot links"
        );
        assert_eq!(g.peer(), Some(other));
        let mut f = Gate::of(&Endpoint::UdpOut(ap));
        assert!(f.admit(Some(ap), false) && !f.admit(Some(other), true));
        assert!(Gate::Stream.admit(None, false));
    }
}
