//! The `cotiming` binary as a user runs it: `plan` on the bundled missions, its JSON schema,
//! its errors (exit status 2, `file:line:column`), and `demo`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cotiming"))
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn scenario(name: &str) -> PathBuf {
    root()
        .join("configs/scenarios")
        .join(format!("{name}.toml"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("the binary runs")
}

fn keys(v: &Value) -> Vec<String> {
    let mut k: Vec<String> = v.as_object().expect("an object").keys().cloned().collect();
    k.sort();
    k
}

/// A scratch file with the given text, removed when dropped.
struct Scratch(PathBuf);
impl Scratch {
    fn new(name: &str, text: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!("cotiming-cli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let p = dir.join(name);
        std::fs::write(&p, text).expect("write scratch");
        Scratch(p)
    }
    fn path(&self) -> &str {
        self.0.to_str().expect("utf-8 path")
    }
}
impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn plan_json(path: &Path, extra: &[&str]) -> Value {
    let mut args = vec!["plan", path.to_str().expect("utf-8"), "--json"];
    args.extend_from_slice(extra);
    let out = run(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

#[test]
fn plan_json_has_exactly_the_documented_schema() {
    for name in ["simultaneous", "tight", "loose"] {
        let doc = plan_json(&scenario(name), &[]);
        assert_eq!(keys(&doc), ["team", "timing", "uavs"]);
        assert_eq!(keys(&doc["team"]), ["cost", "ts_s"]);
        assert_eq!(keys(&doc["timing"]), ["delta_s", "tau_s"]);
        let uavs = doc["uavs"].as_array().expect("uavs");
        assert_eq!(uavs.len(), 3);
        let ts = doc["team"]["ts_s"].as_f64().expect("ts");
        for (i, u) in uavs.iter().enumerate() {
            assert_eq!(
                keys(u),
                ["arrival_s", "cost", "id", "path", "paths", "speed_mps"],
                "no trajectory without --trajectory-hz"
            );
            assert_eq!(u["id"].as_u64(), Some(i as u64 + 1));
            let paths = u["paths"].as_array().expect("paths");
            assert_eq!(paths.len(), 10);
            let chosen = u["path"].as_u64().expect("path") as usize;
            assert!(chosen < paths.len());
            for p in paths {
                assert_eq!(
                    keys(p),
                    [
                        "a",
                        "b",
                        "entry_turn",
                        "exposure",
                        "length_m",
                        "theta_max_s",
                        "theta_min_s",
                        "waypoints"
                    ]
                );
                let w = p["waypoints"].as_array().expect("waypoints");
                assert!(w.len() >= 2 && w.iter().all(|q| q.as_array().map(Vec::len) == Some(2)));
                assert!(p["theta_min_s"].as_f64() <= p["theta_max_s"].as_f64());
            }
            // The arrival lies in the window and in the chosen path's flyable range.
            let arrival = u["arrival_s"].as_f64().expect("arrival");
            let delta = doc["timing"]["delta_s"][i].as_f64().expect("delta");
            let tau = doc["timing"]["tau_s"][i].as_f64().expect("tau");
            assert!(arrival >= ts + delta - 1e-9 && arrival <= ts + delta + tau + 1e-9);
            let p = &paths[chosen];
            assert!(arrival >= p["theta_min_s"].as_f64().expect("min") - 1e-9);
            assert!(arrival <= p["theta_max_s"].as_f64().expect("max") + 1e-9);
            let speed = u["speed_mps"].as_f64().expect("speed");
            let len = p["length_m"].as_f64().expect("length");
            assert!((len / speed - arrival).abs() < 1e-6);
        }
    }
}

#[test]
fn trajectory_rows_are_sampled_at_the_rate_and_end_at_arrival() {
    let doc = plan_json(&scenario("tight"), &["--trajectory-hz", "4"]);
    for u in doc["uavs"].as_array().expect("uavs") {
        let rows = u["trajectory"].as_array().expect("trajectory");
        let row = |k: usize| -> Vec<f64> {
            rows[k]
                .as_array()
                .expect("row")
                .iter()
                .map(|x| x.as_f64().expect("number"))
                .collect()
        };
        assert_eq!(row(0).len(), 6);
        assert_eq!(row(0)[0], 0.0);
        assert!((row(1)[0] - 0.25).abs() < 1e-12);
        let last = row(rows.len() - 1);
        assert!((last[0] - u["arrival_s"].as_f64().expect("arrival")).abs() < 1e-9);
        let speed = u["speed_mps"].as_f64().expect("speed");
        assert!(
            rows.iter()
                .enumerate()
                .all(|(k, _)| (row(k)[4] - speed).abs() < 1e-12)
        );
    }
}

#[test]
fn human_output_has_the_team_decision() {
    let out = run(&["plan", scenario("loose").to_str().expect("utf-8")]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("team: Ts = "), "{text}");
    assert_eq!(text.matches("\nUAV ").count(), 3, "{text}");
}

fn assert_user_error(out: &Output, file: &str, line: usize, what: &str) {
    assert_eq!(out.status.code(), Some(2), "exit status");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("{file}:{line}:")),
        "expected {file}:{line}: in {err}"
    );
    assert!(err.contains(what), "expected {what:?} in {err}");
    assert!(out.stdout.is_empty(), "nothing on stdout on error");
}

fn mission_with(from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(scenario("simultaneous")).expect("read");
    assert!(text.contains(from), "{from}");
    text.replacen(from, to, 1)
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .expect("needle")
        + 1
}

#[test]
fn bad_scenarios_exit_2_with_a_location() {
    let cases = [
        ("v_min = 18.0", "v_min = nan", "v_min = nan", "finite"),
        (
            "v_max = 30.0",
            "v_max = 10.0",
            "v_max = 10.0",
            "below v_min",
        ),
        ("kappa = 0.5 ", "kapa = 0.5 ", "kapa = 0.5", "kapa"),
        ("heading_deg = 40.0\n", "", "[[uav]]", "heading_deg"),
    ];
    for (i, (from, to, at, what)) in cases.iter().enumerate() {
        let text = mission_with(from, to);
        let f = Scratch::new(&format!("bad{i}.toml"), &text);
        let out = run(&["plan", f.path(), "--json"]);
        assert_user_error(&out, f.path(), line_of(&text, at), what);
    }
}

#[test]
fn threat_on_a_start_and_an_empty_team() {
    let text = mission_with("[2276.7, 593.8],", "[2276.7, 593.8], [900.0, 1400.0],");
    let f = Scratch::new("on-start.toml", &text);
    let out = run(&["plan", f.path()]);
    assert_user_error(
        &out,
        f.path(),
        line_of(&text, "start = [900.0, 1400.0]"),
        "infinite",
    );

    let full = std::fs::read_to_string(scenario("simultaneous")).expect("read");
    let cut = full.find("[[uav]]").expect("uav");
    let text = full[..cut].replace("[0.0, 0.0, 0.0]", "[]");
    let f = Scratch::new("empty.toml", &text);
    let out = run(&["plan", f.path()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("team is empty"));
}

#[test]
fn infeasible_timing_names_the_uavs_at_the_timing_table() {
    let text = mission_with("delta_s = [0.0, 0.0, 0.0]", "delta_s = [0.0, 0.0, 900.0]");
    let f = Scratch::new("infeasible.toml", &text);
    let out = run(&["plan", f.path()]);
    assert_user_error(
        &out,
        f.path(),
        line_of(&text, "[timing]"),
        "cannot be met by UAVs",
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("UAV 3"));
}

#[test]
fn missing_file_and_bad_rate() {
    let out = run(&["plan", "/nonexistent/mission.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/mission.toml:1:1"));
    let p = scenario("tight");
    let out = run(&["plan", p.to_str().expect("utf-8"), "--trajectory-hz", "-3"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn demo_plans_the_three_paper_missions() {
    let out = run(&["demo", "--offline"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    for kind in ["simultaneous", "tight", "loose"] {
        assert!(text.contains(&format!("  {kind}")), "{kind} in {text}");
    }
}

/// `plan --svg FILE` draws the plan and still prints the tables; a file it cannot write is exit
/// status 2 with the path and the reason, and nothing half-written.
#[test]
fn plan_svg_writes_the_figure_or_says_why_not() {
    let out_file = Scratch::new("loose.svg", "");
    let p = scenario("loose");
    let out = run(&["plan", p.to_str().expect("utf-8"), "--svg", out_file.path()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("team: Ts = "));
    let svg = std::fs::read_to_string(out_file.path()).expect("the figure");
    assert!(
        svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
        "{svg:.80}"
    );
    for id in 1..=3 {
        assert!(svg.contains(&format!("UAV {id}: candidate")), "UAV {id}");
    }
    let bad = "/nonexistent/dir/figure.svg";
    let out = run(&["plan", p.to_str().expect("utf-8"), "--svg", bad]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(bad) && err.contains("No such file"), "{err}");
}

/// `plan --figures DIR` creates the directory and draws the map, the planned ranges and the
/// coordination functions, each well-formed enough to start and end as SVG and to name every
/// UAV; a directory it cannot create is exit status 2 with the reason.
#[test]
fn plan_figures_draws_the_three_figures() {
    let dir = std::env::temp_dir().join(format!("cotiming-figures-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let p = scenario("tight");
    let d = dir.join("tight");
    let out = run(&[
        "plan",
        p.to_str().expect("utf-8"),
        "--figures",
        d.to_str().expect("utf-8"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for (name, needle) in [
        ("map.svg", "UAV 3: candidate"),
        ("range.svg", "UAV 3: agreed arrival"),
        ("cf.svg", "UAV 3: cost"),
    ] {
        let svg = std::fs::read_to_string(d.join(name)).expect(name);
        assert!(
            svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{name}"
        );
        assert!(svg.contains(needle), "{name}: {needle}");
    }
    let out = run(&[
        "plan",
        p.to_str().expect("utf-8"),
        "--figures",
        "/proc/no/such",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/proc/no/such"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A run that cannot start is not a result about the team: a simulator that stops at once (it
/// could not bind, its configuration is bad) makes the demo say why and exit 2, not fly on to
/// "not every UAV arrived".
#[test]
fn a_demo_whose_simulator_cannot_start_exits_2_saying_why() {
    let dir = std::env::temp_dir().join(format!("cotiming-demo-nostart-{}", std::process::id()));
    let fake = dir.join("fake-sitl");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        &fake,
        "#!/bin/sh\necho 'error: cannot open the UDP endpoints: udp 127.0.0.1:0: Address already in use' >&2\nexit 2\n",
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    let out = bin()
        .args(["demo", "--mission", "tight", "--out"])
        .arg(dir.join("out"))
        .env("COTIMING_SITL", &fake)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("could not start: cotiming-sitl exited"),
        "{err}"
    );
    assert!(err.contains("Address already in use"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `--team-socket-fd` takes only an open, bound UDP socket; anything else stops the daemon
/// at start (exit 2) with the reason.
/// `configs/team/uav<i>.toml` in a directory of its own with a team key made by
/// `cotiming keygen` (the bundled configuration names `team.key` beside it, which a clone
/// does not have: the README's first step makes it).
fn bundled_team_config(i: u8) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cotiming-cli-team-{}-{i}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join(format!("uav{i}.toml"));
    std::fs::copy(root().join(format!("configs/team/uav{i}.toml")), &cfg).unwrap();
    let out = bin()
        .arg("keygen")
        .arg(dir.join("team.key"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    cfg
}

/// `cotiming keygen FILE` writes a key the daemon reads (mode 600) and never overwrites one:
/// exit 2 saying so, the file unchanged.
#[test]
fn keygen_writes_a_key_once() {
    let cfg = bundled_team_config(2);
    let key = cfg.with_file_name("team.key");
    let before = std::fs::read(&key).unwrap();
    assert_eq!(before.len(), 65, "64 hex digits and a newline");
    let out = bin().arg("keygen").arg(&key).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not overwritten"));
    assert_eq!(std::fs::read(&key).unwrap(), before);
    // Without the key the bundled configuration stops the daemon saying how to make one.
    std::fs::remove_file(&key).unwrap();
    let out = bin()
        .args(["daemon", "--config"])
        .arg(&cfg)
        .arg("--state-dir")
        .arg(std::env::temp_dir())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cannot read the signing key"), "{err}");
}

#[test]
fn a_bad_team_socket_fd_stops_the_daemon_with_the_reason() {
    let cfg = bundled_team_config(1);
    for (fd, why) in [
        ("1", "standard input, output or error"),
        ("250", "not open"),
    ] {
        let out = bin()
            .args(["daemon", "--config"])
            .arg(&cfg)
            .arg("--state-dir")
            .arg(std::env::temp_dir())
            .args(["--team-socket-fd", fd])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains(why), "fd {fd}: {err}");
    }
}
