//! `cotiming-sitl`: several simulated fixed-wing vehicles speaking MAVLink 2 over UDP.

fn main() {
    eprintln!(
        "cotiming-sitl: the MAVLink face is not built yet; the flight model is in the library"
    );
    std::process::exit(2);
}
