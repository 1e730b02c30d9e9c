//! Generates the project's MAVLink dialect (src/dialect/cotiming.xml, including common.xml)
//! into Rust with mavlink-bindgen, MAVLink 2 message extensions on.

use std::path::PathBuf;

fn main() {
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    let dir = PathBuf::from("src/dialect");
    let xml = dir.join("cotiming.xml");
    let bindings =
        mavlink_bindgen::generate(mavlink_bindgen::XmlDefinitions::Files(vec![&xml]), &out)
            .unwrap_or_else(|e| {
                panic!("generating the MAVLink dialect from {}: {e}", xml.display())
            });
    mavlink_bindgen::emit_cargo_build_messages(&bindings);
    for f in [
        "ardupilotmega.xml",
        "common.xml",
        "standard.xml",
        "minimal.xml",
        "uAvionix.xml",
        "icarous.xml",
        "loweheiser.xml",
        "cubepilot.xml",
        "csAirLink.xml",
    ] {
        println!("cargo:rerun-if-changed={}", dir.join(f).display());
    }
    println!("cargo:rerun-if-changed=build.rs");
}
