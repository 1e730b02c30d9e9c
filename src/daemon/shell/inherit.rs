//! A team socket handed over already bound by whoever starts the daemon (`--team-socket-fd`):
//! a supervisor, or the demo, which binds every team socket of its run itself so that no other
//! program can take a port between choosing it and the daemon binding it (the race a
//! bind-and-release port choice has).
//!
//! The descriptor is checked before it is taken: open, a socket, a datagram one, bound.

use std::io;
use std::net::UdpSocket;

/// The UDP socket open at descriptor `fd`, taken over (it is closed with the socket).
#[cfg(unix)]
pub fn udp_socket(fd: i32) -> io::Result<UdpSocket> {
    use std::os::fd::FromRawFd;
    let invalid = |why: String| io::Error::new(io::ErrorKind::InvalidInput, why);
    if fd < 3 {
        return Err(invalid(format!(
            "descriptor {fd} is standard input, output or error"
        )));
    }
    // SAFETY: fcntl and getsockopt only read the descriptor's state; a closed or foreign one
    // makes them fail, which is checked.
    if unsafe { libc::fcntl(fd, libc::F_GETFD) } < 0 {
        return Err(io::Error::new(
            io::ErrorKind::NotFound,
            format!("descriptor {fd} is not open"),
        ));
    }
    let mut kind: libc::c_int = 0;
    let mut len = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
    let got = unsafe {
        libc::getsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_TYPE,
            (&mut kind as *mut libc::c_int).cast(),
            &mut len,
        )
    };
    if got < 0 {
        return Err(invalid(format!("descriptor {fd} is not a socket")));
    }
    if kind != libc::SOCK_DGRAM {
        return Err(invalid(format!("descriptor {fd} is not a UDP socket")));
    }
    // SAFETY: an open datagram socket no one else in this process owns (main takes it once,
    // at start, before anything else opens descriptors).
    let sock = unsafe { UdpSocket::from_raw_fd(fd) };
    let at = sock.local_addr()?;
    if at.port() == 0 {
        return Err(invalid(format!(
            "the socket at descriptor {fd} is not bound"
        )));
    }
    sock.set_nonblocking(true)?;
    Ok(sock)
}

#[cfg(not(unix))]
pub fn udp_socket(fd: i32) -> io::Result<UdpSocket> {
    Err(io::Error::new(
        io::ErrorKind::Unsupported,
        format!("--team-socket-fd {fd}: inherited sockets are a Unix feature"),
    ))
}

#[cfg(all(test, unix))]
mod tests {
    use super::*;
    use std::os::fd::IntoRawFd;

    #[test]
    fn a_bound_udp_socket_is_taken_and_anything_else_refused() {
        let s = UdpSocket::bind("127.0.0.1:0").unwrap();
        let at = s.local_addr().unwrap();
        let fd = s.into_raw_fd();
        let taken = udp_socket(fd).unwrap();
        assert_eq!(taken.local_addr().unwrap(), at);
        // (A closed descriptor is not tried here: another test's thread could open one with
        // its number at any moment.)
        assert!(udp_socket(1).is_err());
        let tcp = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let fd = tcp.into_raw_fd();
        let e = udp_socket(fd).unwrap_err().to_string();
        assert!(e.contains("not a UDP socket"), "{e}");
        // SAFETY: the listener's descriptor, still owned here.
        drop(unsafe { <std::net::TcpListener as std::os::fd::FromRawFd>::from_raw_fd(fd) });
        let file = std::fs::File::open("Cargo.toml").unwrap();
        let fd = file.into_raw_fd();
        assert!(
            udp_socket(fd)
                .unwrap_err()
                .to_string()
                .contains("not a socket")
        );
        drop(unsafe { <std::fs::File as std::os::fd::FromRawFd>::from_raw_fd(fd) });
    }
}
