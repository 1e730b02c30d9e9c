//! Generates the project's MAVLink dialect (dialect/cotiming.xml, including common.xml) into
//! Rust with mavlink-bindgen, MAVLink 2 message extensions on.
//!
//! bindgen's own `mod.rs` puts each dialect behind a cargo feature (`dialect-cotiming`); this
//! crate has one dialect and no use for the switch, so the module is declared here instead,
//! always built: there is no feature combination in which it is missing.

use std::path::PathBuf;

fn main() {
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    let dir = PathBuf::from("dialect");
    let xml = dir.join("cotiming.xml");
    let bindings =
        mavlink_bindgen::generate(mavlink_bindgen::XmlDefinitions::Files(vec![&xml]), &out)
            .unwrap_or_else(|e| {
                panic!("generating the MAVLink dialect from {}: {e}", xml.display())
            });
    mavlink_bindgen::emit_cargo_build_messages(&bindings);
    let generated = out.join("cotiming.rs");
    let module = format!(
        "#[allow(non_camel_case_types, non_snake_case, clippy::derive_partial_eq_without_eq, \
         clippy::field_reassign_with_default, clippy::unnecessary_cast, clippy::bad_bit_mask, \
         clippy::suspicious_else_formatting)]\n#[path = {:?}]\npub mod cotiming;\n",
        generated.display().to_string()
    );
    std::fs::write(out.join("dialect.rs"), module)
        .unwrap_or_else(|e| panic!("writing {}: {e}", out.join("dialect.rs").display()));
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
