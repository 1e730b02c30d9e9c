//! The autopilot link's transport, as the shell runs it: a UDP socket (udpout, udpin), a TCP
//! client or a serial port, each reconnecting, with the same framing. Streams are cut into
//! frames by [`Reassembler`]; which datagrams are the autopilot's is the node's rule
//! ([`crate::daemon::autopilot::endpoint::Gate`]), not decided here.

use std::net::SocketAddr;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpStream, UdpSocket};
use tokio::time::Instant;

use crate::daemon::autopilot::endpoint::Endpoint;
use cotiming_mav::frame::Reassembler;

/// A closed or failed stream is tried again this often.
const RECONNECT: Duration = Duration::from_secs(1);

/// What came in.
pub enum Incoming {
    /// A datagram of `n` bytes in the buffer, from this address.
    Datagram(SocketAddr, usize),
    /// Whole frames cut from a stream.
    Frames(Vec<Vec<u8>>),
    /// Nothing to hand on (a connection attempt, a closed stream).
    Nothing,
}

trait Stream: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send {}
impl<T: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send> Stream for T {}

enum Kind {
    Udp {
        sock: UdpSocket,
        /// udpout: where the autopilot is.
        fixed: Option<SocketAddr>,
    },
    Stream {
        stream: Option<Box<dyn Stream>>,
        next_try: Instant,
        reasm: Reassembler,
        down_said: bool,
    },
}

pub struct ApLink {
    ep: Endpoint,
    kind: Kind,
}

impl ApLink {
    /// The local address of a UDP link (as bound: port 0 becomes the system's choice).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match &self.kind {
            Kind::Udp { sock, .. } => sock.local_addr().ok(),
            Kind::Stream { .. } => None,
        }
    }

    /// Opens the endpoint: binds the UDP socket (udpout binds `bind`); streams connect on the
    /// first receive, and again whenever they drop.
    pub async fn open(ep: &Endpoint, bind: SocketAddr) -> std::io::Result<ApLink> {
        let kind = match ep {
            Endpoint::UdpOut(a) => Kind::Udp {
                sock: UdpSocket::bind(bind).await?,
                fixed: Some(*a),
            },
            Endpoint::UdpIn(a) => Kind::Udp {
                sock: UdpSocket::bind(a).await?,
                fixed: None,
            },
            Endpoint::Tcp(_) | Endpoint::Serial { .. } => Kind::Stream {
                stream: None,
                next_try: Instant::now(),
                reasm: Reassembler::default(),
                down_said: false,
            },
        };
        Ok(ApLink {
            ep: ep.clone(),
            kind,
        })
    }

    async fn connect(ep: &Endpoint) -> std::io::Result<Box<dyn Stream>> {
        match ep {
            Endpoint::Tcp(host) => {
                let s = TcpStream::connect(host.as_str()).await?;
                s.set_nodelay(true)?;
                Ok(Box::new(s))
            }
            Endpoint::Serial { device, baud } => {
                let port =
                    tokio_serial::SerialStream::open(&tokio_serial::new(device.as_str(), *baud))
                        .map_err(std::io::Error::other)?;
                Ok(Box::new(port))
            }
            _ => Err(std::io::Error::other("not a stream endpoint")),
        }
    }

    /// The next input. Cancel-safe: what a cancelled call had started is kept in `self`.
    pub async fn recv(&mut self, buf: &mut [u8]) -> std::io::Result<Incoming> {
        match &mut self.kind {
            Kind::Udp { sock, .. } => {
                let (n, from) = sock.recv_from(buf).await?;
                Ok(Incoming::Datagram(from, n))
            }
            Kind::Stream {
                stream,
                next_try,
                reasm,
                down_said,
            } => match stream {
                None => {
                    tokio::time::sleep_until(*next_try).await;
                    *next_try = Instant::now() + RECONNECT;
                    match ApLink::connect(&self.ep).await {
                        Ok(s) => {
                            tracing::info!("autopilot link: connected to {}", self.ep);
                            *stream = Some(s);
                            *down_said = false;
                        }
                        Err(e) => {
                            if !*down_said {
                                *down_said = true;
                                tracing::warn!(
                                    "autopilot link: cannot open {}: {e}; trying every second",
                                    self.ep
                                );
                            }
                        }
                    }
                    Ok(Incoming::Nothing)
                }
                Some(s) => match s.read(buf).await {
                    Ok(0) => {
                        tracing::warn!("autopilot link: {} closed; reconnecting", self.ep);
                        *stream = None;
                        *next_try = Instant::now() + RECONNECT;
                        Ok(Incoming::Nothing)
                    }
                    Err(e) => {
                        tracing::warn!("autopilot link: {} failed ({e}); reconnecting", self.ep);
                        *stream = None;
                        *next_try = Instant::now() + RECONNECT;
                        Ok(Incoming::Nothing)
                    }
                    Ok(n) => Ok(Incoming::Frames(reasm.push(&buf[..n]))),
                },
            },
        }
    }

    /// Sends to the autopilot: the udpout address, the udpin `peer` once known, or the stream.
    pub async fn send(&mut self, bytes: &[u8], peer: Option<SocketAddr>) {
        match &mut self.kind {
            Kind::Udp { sock, fixed } => {
                if let Some(to) = fixed.or(peer) {
                    if let Err(e) = sock.send_to(bytes, to).await {
                        tracing::debug!("send to the autopilot failed: {e}");
                    }
                }
            }
            Kind::Stream {
                stream, next_try, ..
            } => {
                if let Some(s) = stream {
                    if let Err(e) = s.write_all(bytes).await {
                        tracing::warn!("autopilot link: {} failed ({e}); reconnecting", self.ep);
                        *stream = None;
                        *next_try = Instant::now() + RECONNECT;
                    }
                }
            }
        }
    }
}
