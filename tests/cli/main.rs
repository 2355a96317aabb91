//! End-to-end tests of the `dcmrta` binary: what a user types, what they see.

mod agvs;
mod fleet;
mod policies;
mod replay;
mod service;

use std::path::PathBuf;
use std::process::{Command, Output};

fn dcmrta(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dcmrta")).args(args).output().expect("the binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8(o.stderr.clone()).unwrap()
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dcmrta-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Runs `args` and expects exit status 2 with `message` in standard error and no panic.
fn check_error(args: &[&str], message: &str) {
    let o = dcmrta(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(message), "{args:?}: expected '{message}' in: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
}

fn sim_json(args: &[&str]) -> serde_json::Value {
    let mut all = vec!["sim", "--json"];
    all.extend_from_slice(args);
    let o = dcmrta(&all);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_str(&stdout(&o)).unwrap()
}

#[test]
fn sim_json_report_is_deterministic() {
    let args = [
        "--layout", "A", "--nav", "astar", "--robots", "10", "--tasks", "200", "--policy", "rbts",
        "--seed", "7",
    ];
    let mut a = sim_json(&args);
    let mut b = sim_json(&args);
    assert!(a["ttd"].as_f64().unwrap() > 0.0);
    assert_eq!(a["tasks"], 200);
    assert_eq!(a["decisions"], 200);
    assert_eq!(a["nav"], "astar");
    assert!(a["wall_time_s"].as_f64().is_some());
    a.as_object_mut().unwrap().remove("wall_time_s");
    b.as_object_mut().unwrap().remove("wall_time_s");
    assert_eq!(a, b);
    let other_seed = sim_json(&[
        "--layout", "A", "--robots", "10", "--tasks", "200", "--policy", "rbts", "--seed", "8",
    ]);
    assert_ne!(a["ttd"], other_seed["ttd"]);
}

/// On a layout with obstacles the A* metric is never shorter than the straight line.
#[test]
fn astar_ttd_at_least_direct() {
    for layout in ["B", "gen:64x64"] {
        let base = [
            "--layout", layout, "--robots", "1", "--tasks", "60", "--policy", "random", "--seed",
            "3",
        ];
        let mut direct = base.to_vec();
        direct.extend(["--nav", "direct"]);
        let mut astar = base.to_vec();
        astar.extend(["--nav", "astar"]);
        let (d, a) = (sim_json(&direct), sim_json(&astar));
        assert!(a["ttd"].as_f64().unwrap() >= d["ttd"].as_f64().unwrap(), "{layout}: {a} vs {d}");
    }
}

#[test]
fn decision_log_has_every_decision() {
    let path = temp("decisions.jsonl");
    let p = path.to_str().unwrap();
    let r = sim_json(&[
        "--layout",
        "C",
        "--robots",
        "5",
        "--tasks",
        "40",
        "--queue",
        "4",
        "--decisions",
        p,
    ]);
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<serde_json::Value> =
        text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 40);
    let mut chosen: Vec<u64> = lines.iter().map(|d| d["chosen"].as_u64().unwrap()).collect();
    chosen.sort();
    assert_eq!(chosen, (0..40).collect::<Vec<_>>());
    let first = &lines[0];
    assert_eq!(first["queue"].as_array().unwrap().len(), 4);
    for key in ["time", "robot", "position", "ttd"] {
        assert!(first.get(key).is_some(), "{key} in {first}");
    }
    for key in ["id", "origin", "destination", "k", "l"] {
        assert!(first["queue"][0].get(key).is_some(), "{key} in {first}");
    }
    let total: f64 = lines.iter().map(|d| d["ttd"].as_f64().unwrap()).sum();
    assert!((total - r["ttd"].as_f64().unwrap()).abs() < 1e-6);
}

#[test]
fn task_file_is_used() {
    let path = temp("tasks.csv");
    std::fs::write(&path, "origin_x,origin_y,destination_x,destination_y\n1,1,5,5\n2,2,0,0\n")
        .unwrap();
    let r = sim_json(&[
        "--layout",
        "direct:8x8",
        "--nav",
        "direct",
        "--robots",
        "1",
        "--task-file",
        path.to_str().unwrap(),
    ]);
    assert_eq!(r["tasks"], 2);
    std::fs::write(&path, "origin_x,origin_y,destination_x,destination_y\n1,1,9,9\n").unwrap();
    check_error(
        &["sim", "--layout", "direct:8x8", "--task-file", path.to_str().unwrap()],
        "task 0: destination (9, 9) is not a reachable free cell of layout 'direct:8x8'",
    );
}

#[test]
fn human_report() {
    let o = dcmrta(&["sim", "--layout", "D", "--robots", "3", "--tasks", "30"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    for key in ["total TTD", "makespan", "wait", "utilisation", "wall time"] {
        assert!(out.contains(key), "{key}: {out}");
    }
}

#[test]
fn table_markdown_and_csv() {
    let csv_path = temp("table.csv");
    let o = dcmrta(&[
        "table",
        "--robots",
        "2,4",
        "--seeds",
        "1..3",
        "--tasks",
        "30",
        "--layouts",
        "Direct,A",
        "--jobs",
        "2",
        "--csv-out",
        csv_path.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let md = stdout(&o);
    assert!(md.starts_with("| Layout | Robots | MPDM | RBTS | % imp. RBTS vs MPDM |"), "{md}");
    for row in ["| Direct | 2 |", "| Direct | 4 |", "| A | 2 |", "| A | 4 |"] {
        assert!(md.contains(row), "{row}: {md}");
    }
    assert!(md.contains("±"), "{md}");
    let csv = std::fs::read_to_string(&csv_path).unwrap();
    assert_eq!(csv.lines().count(), 5, "{csv}");
    assert!(csv.lines().next().unwrap().starts_with("layout,robots,seeds,mpdm_ttd_mean"), "{csv}");

    // The table is the same however many threads ran it.
    let one = dcmrta(&[
        "table",
        "--robots",
        "2,4",
        "--seeds",
        "1..3",
        "--tasks",
        "30",
        "--layouts",
        "Direct,A",
        "--jobs",
        "1",
        "--csv",
    ]);
    assert_eq!(stdout(&one), csv);
}

#[test]
fn layout_list_and_show() {
    let o = dcmrta(&["layout"]);
    assert!(o.status.success());
    assert!(stdout(&o).contains("A-256"), "{}", stdout(&o));
    let o = dcmrta(&["layout", "A"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.starts_with("A: 64×64 cells"), "{out}");
    assert_eq!(out.lines().count(), 65);
    let o = dcmrta(&["layout", "gen:32x32", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(json["width"], 32);

    // A layout written as JSON can be read back and simulated on.
    let path = temp("gen.json");
    std::fs::write(&path, stdout(&o)).unwrap();
    sim_json(&[
        "--layout",
        path.to_str().unwrap(),
        "--robots",
        "2",
        "--tasks",
        "10",
        "--task-mode",
        "regions",
    ]);
}

#[test]
fn errors_are_messages_with_status_2() {
    check_error(&["sim", "--layout", "Z"], "unknown layout 'Z'");
    check_error(
        &["sim", "--layout", "no/such/file.map"],
        "neither a layout file nor a built-in layout",
    );
    check_error(
        &["sim", "--nav", "teleport"],
        "unknown navigation 'teleport', expected direct, astar, astar8, orca or astar-continuous",
    );
    check_error(
        &["sim", "--policy", "best"],
        "unknown policy 'best', expected one of random, mpdm, rbts, lookahead",
    );
    check_error(
        &["sim", "--layout", "direct:4x4", "--robots", "17"],
        "cannot place 17 robots on the 16 reachable free cells",
    );
    check_error(
        &["sim", "--policy", "dcmrta/Nope"],
        "unknown policy 'dcmrta/Nope': the built-in policies are dcmrta/A, dcmrta/B,",
    );
    check_error(&["sim", "--tasks", "0"], "--tasks must be at least 1");
    check_error(&["sim", "--queue", "0"], "the queue must hold at least one task");
    check_error(&["sim", "--robots", "-3"], "error:");
    check_error(&["table", "--seeds", "9..1"], "bad --seeds '9..1'");
    check_error(&["sim", "--threads", "100000"], "100000 threads: expected 1 to 256");
    check_error(
        &["orca", "--scenario", "x.json", "--threads", "0"],
        "0 threads: expected 1 to 256",
    );
    check_error(&["table", "--jobs", "257"], "257 threads: expected 1 to 256");
    check_error(&["collisions", "--jobs", "two"], "'two' is not a whole number");
    check_error(
        &["table", "--candidate", "random"],
        "--candidate 'random' is not one of --policies mpdm,rbts",
    );
    check_error(
        &["sim", "--task-file", "/nonexistent/tasks.csv"],
        "/nonexistent/tasks.csv: No such file",
    );
    let bad = temp("bad.map");
    std::fs::write(&bad, "type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n").unwrap();
    check_error(&["sim", "--layout", bad.to_str().unwrap()], "bad.map:6:2:");
}

/// `--noise MODEL` chooses the execution-time model; a bare `--noise` is `paper`; bad models
/// are clap errors naming what is wrong.
#[test]
fn noise_models_on_the_command_line() {
    let run = |noise: &[&str]| {
        let mut args = noise.to_vec();
        args.extend(["--layout", "A", "--robots", "10", "--tasks", "100", "--seed", "4"]);
        args.extend(["--policy", "lookahead"]);
        let mut r = sim_json(&args);
        r.as_object_mut().unwrap().remove("wall_time_s");
        r
    };
    let default = run(&[]);
    assert_eq!(default, run(&["--noise", "none"]));
    let paper = run(&["--noise", "paper"]);
    assert_eq!(paper, run(&["--noise"]), "a bare --noise is paper");
    let exp = run(&["--noise=exp:0.3"]);
    let makespan = |r: &serde_json::Value| r["makespan"].as_f64().unwrap();
    assert!(makespan(&default) < makespan(&paper), "{default} {paper}");
    assert!(makespan(&paper) < makespan(&exp), "{paper} {exp}");
    check_error(&["sim", "--noise", "foo"], "unknown noise model \"foo\": expected none, paper");
    check_error(&["sim", "--noise", "exp:"], "exp:F needs a factor F after the colon");
    check_error(&["sim", "--noise", "exp:-1"], "the factor must be finite, above 0 and at most 10");
    check_error(&["table", "--noise", "exp:nan"], "the factor must be finite, above 0");
}

/// The rollout references run in `sim` and as `table` columns with the event-driven metrics,
/// deterministically and ahead of MPDM here; they are refused with continuous motion and
/// through a service, and a bad horizon or sample count is a usage error.
#[test]
fn rollout_references_in_sim_and_table() {
    let args = [
        "--layout", "A", "--nav", "astar", "--robots", "10", "--tasks", "120", "--seed", "3",
        "--noise", "exp:0.3",
    ];
    let run = |policy: &str| {
        let mut all = args.to_vec();
        all.extend(["--policy", policy]);
        let mut r = sim_json(&all);
        r.as_object_mut().unwrap().remove("wall_time_s");
        r
    };
    let oracle = run("oracle-rollout:10");
    assert_eq!(oracle["policy"], "oracle-rollout:10");
    assert_eq!(oracle["decisions"], 120);
    assert_eq!(oracle, run("oracle-rollout:10"), "the same seed gives the same run");
    let mpdm = run("mpdm");
    assert!(oracle["ttd"].as_f64() < mpdm["ttd"].as_f64(), "{oracle} {mpdm}");
    assert_eq!(run("oracle-rollout")["policy"], "oracle-rollout:30");
    let sampled = run("sampled-rollout:10:4");
    assert_eq!(sampled["policy"], "sampled-rollout:10:4");
    assert_eq!(sampled["decisions"], 120);
    assert_eq!(sampled, run("sampled-rollout:10:4"), "the same seed gives the same run");
    assert_ne!(sampled["ttd"], oracle["ttd"], "{sampled} {oracle}");

    let table = "table --layouts A --robots 5 --tasks 60 --seeds 1..2 \
                 --policies mpdm,oracle-rollout:5,sampled-rollout:5:2,rbts --candidate rbts";
    let o = dcmrta(&table.split_whitespace().collect::<Vec<_>>());
    assert!(o.status.success(), "{}", stderr(&o));
    let table = stdout(&o);
    assert!(table.contains("| ORACLE-ROLLOUT:5 | SAMPLED-ROLLOUT:5:2 |"), "{table}");
    assert!(table.contains("% imp. RBTS vs ORACLE-ROLLOUT:5"), "{table}");
    assert!(table.contains("% imp. RBTS vs SAMPLED-ROLLOUT:5:2"), "{table}");
    assert!(table.contains("clairvoyant reference"), "{table}");
    assert!(table.contains("knows only the plan and the tasks seen so far"), "{table}");

    check_error(
        &["sim", "--nav", "orca", "--policy", "oracle-rollout"],
        "oracle-rollout:30 is a rollout reference of the event-driven simulator",
    );
    check_error(
        &["table", "--nav", "orca", "--policies", "mpdm,oracle-rollout:3"],
        "run it with --nav direct, astar or astar8",
    );
    check_error(
        &["sim", "--server", "ws://127.0.0.1:9/v1/ws", "--policy", "oracle-rollout:3"],
        "only the simulator runs (it rolls copies of the simulation on)",
    );
    check_error(
        &["sim", "--server", "ws://127.0.0.1:9/v1/ws", "--policy", "sampled-rollout"],
        "sampled-rollout is a rollout reference that only the simulator runs",
    );
    check_error(
        &["sim", "--nav", "orca", "--policy", "sampled-rollout:4"],
        "sampled-rollout:4:16 is a rollout reference of the event-driven simulator",
    );
    check_error(
        &["sim", "--policy", "oracle-rollout:0"],
        "\"oracle-rollout:0\": the horizon H must be a whole number from 1 to 1000",
    );
    check_error(
        &["sim", "--policy", "oracle-rollout:5:2"],
        "\"oracle-rollout:5:2\": the horizon H must be a whole number from 1 to 1000",
    );
    check_error(
        &["sim", "--policy", "sampled-rollout:5:0"],
        "the samples S of sampled-rollout:H:S must be a whole number from 1 to 256",
    );
}

#[test]
fn sim_with_orca_motion() {
    let r = sim_json(&[
        "--layout", "A", "--nav", "orca", "--robots", "10", "--tasks", "40", "--seed", "2",
    ]);
    assert_eq!(r["nav"], "orca");
    let m = &r["motion"];
    assert_eq!(m["completed"], 40, "{r}");
    assert_eq!(m["incomplete"], false);
    assert_eq!(m["radius"], 0.4);
    for key in [
        "robot_collisions",
        "wall_collisions",
        "stuck_events",
        "stuck_arrivals",
        "steps",
        "max_overlap",
    ] {
        assert!(m.get(key).is_some(), "{key} in {m}");
    }
    // Identical with two threads computing the velocities.
    let mut two = sim_json(&[
        "--layout",
        "A",
        "--nav",
        "orca",
        "--robots",
        "10",
        "--tasks",
        "40",
        "--seed",
        "2",
        "--threads",
        "2",
    ]);
    let mut one = r.clone();
    one.as_object_mut().unwrap().remove("wall_time_s");
    two.as_object_mut().unwrap().remove("wall_time_s");
    assert_eq!(one, two);
    // The event-driven report has no motion section.
    assert!(sim_json(&["--tasks", "5"]).get("motion").is_none());
}

/// `--radius` sets the robots' radius in a continuous run, up to the paper's 0.75 cells.
#[test]
fn sim_radius_flag() {
    let run = ["--layout", "A", "--nav", "orca", "--robots", "4", "--tasks", "10", "--seed", "3"];
    let r = sim_json(&[&run[..], &["--radius", "0.75"]].concat());
    assert_eq!(r["motion"]["radius"], 0.75);
    assert_eq!(r["motion"]["completed"], 10, "{r}");
    for bad in ["0", "0.8", "NaN"] {
        check_error(
            &["sim", "--nav", "orca", "--radius", bad],
            &format!("robot radius {bad} cells: give more than 0 and at most 0.75"),
        );
    }
    check_error(
        &["sim", "--nav", "astar", "--radius", "0.5"],
        "--radius is for the continuous modes (--nav orca or astar-continuous), not --nav astar",
    );
}

#[test]
fn collisions_table() {
    let o = dcmrta(&[
        "collisions",
        "--layouts",
        "A,D",
        "--seeds",
        "1..2",
        "--robots",
        "10",
        "--tasks",
        "10",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.starts_with("| Robot–robot collisions | A | D |"), "{out}");
    assert!(out.contains("| A* (no avoidance) |") && out.contains("| A*+ORCA |"), "{out}");
    assert!(out.contains("| Robot–wall contacts | A | D |"), "{out}");
}

#[test]
fn table_with_orca_defaults_to_layout_rows() {
    let o = dcmrta(&[
        "table",
        "--nav",
        "orca",
        "--robots",
        "5",
        "--seeds",
        "1",
        "--tasks",
        "15",
        "--layouts",
        "B",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("| B | 5 |"), "{}", stdout(&o));
}

#[test]
fn orca_scenario_dump() {
    let scenario = temp("pair.json");
    std::fs::write(
        &scenario,
        r#"{"time_step": 0.25,
            "defaults": {"neighbor_dist": 15.0, "max_neighbors": 10, "time_horizon": 10.0, "time_horizon_obst": 10.0, "radius": 1.5, "max_speed": 2.0},
            "agents": [{"start": [-10.0, 0.0], "goal": [10.0, 0.0]}, {"start": [10.0, 0.0], "goal": [-10.0, 0.0]}]}"#,
    )
    .unwrap();
    let dump = temp("pair.csv");
    let o = dcmrta(&[
        "orca",
        "--scenario",
        scenario.to_str().unwrap(),
        "--steps",
        "200",
        "--every",
        "50",
        "--dump",
        dump.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("all at their goals: yes"), "{}", stdout(&o));
    let csv = std::fs::read_to_string(&dump).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "step,id,x,y");
    // Steps 0, 50, 100, 150, 200, two agents each.
    assert_eq!(lines.len(), 1 + 5 * 2, "{csv}");
    assert!(lines[1].starts_with("0,0,-10,0"), "{csv}");

    std::fs::write(&scenario, r#"{"time_step": 0.25}"#).unwrap();
    check_error(&["orca", "--scenario", scenario.to_str().unwrap()], "pair.json:");
}

/// With several threads, `dcmrta orca` runs each step on its pool or on the calling thread,
/// whichever has lately been faster, says how many steps went each way, and dumps the same
/// positions as one thread.
#[test]
fn orca_threads_are_governed_and_change_no_position() {
    // The shipped 1000-agent circle: a crowd large enough to share out.
    let scenario =
        format!("{}/crates/dcmrta-orca/scenarios/circle1000.json", env!("CARGO_MANIFEST_DIR"));
    let dumps: Vec<String> = ["1", "2"]
        .iter()
        .map(|threads| {
            let dump = temp(&format!("circle1000-{threads}.csv"));
            let o = dcmrta(&[
                "orca",
                "--scenario",
                &scenario,
                "--steps",
                "300",
                "--every",
                "100",
                "--threads",
                threads,
                "--dump",
                dump.to_str().unwrap(),
            ]);
            assert!(o.status.success(), "{}", stderr(&o));
            let out = stdout(&o);
            if *threads == "2" {
                let line = out.lines().find(|l| l.starts_with("steps on the pool: ")).unwrap();
                let counts: Vec<u64> = line
                    .split(|c: char| !c.is_ascii_digit())
                    .filter_map(|w| w.parse().ok())
                    .collect();
                // Pool steps, caller steps, switches: every window probes the other way.
                assert_eq!(counts[0] + counts[1], 300, "{line}");
                assert!(counts[1] >= 8 && counts[0] >= 8, "{line}");
            } else {
                assert!(!out.contains("steps on the pool"), "{out}");
            }
            std::fs::read_to_string(&dump).unwrap()
        })
        .collect();
    assert_eq!(dumps[0], dumps[1]);

    // Too few agents to share out: nothing to govern, and the report says so.
    let blocks = format!("{}/crates/dcmrta-orca/scenarios/blocks.json", env!("CARGO_MANIFEST_DIR"));
    let o = dcmrta(&["orca", "--scenario", &blocks, "--steps", "2", "--threads", "2"]);
    let out = stdout(&o);
    assert!(out.contains("100 agents are too few to share out"), "{out}");
    assert!(!out.contains("steps on the pool"), "{out}");
}

/// `dcmrta orca` clamps speeds unless told not to (by the flag or the scenario), and says which.
#[test]
fn orca_speed_clamp_flag() {
    let path = format!("{}/crates/dcmrta-orca/scenarios/blocks.json", env!("CARGO_MANIFEST_DIR"));
    let on = dcmrta(&["orca", "--scenario", &path, "--steps", "2"]);
    assert!(stdout(&on).contains("speed clamp on)"), "{}", stdout(&on));
    let off = dcmrta(&["orca", "--scenario", &path, "--steps", "2", "--no-speed-clamp"]);
    assert!(off.status.success(), "{}", stderr(&off));
    assert!(stdout(&off).contains("speed clamp off)"), "{}", stdout(&off));
    let scenario = temp("unclamped.json");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&scenario, text.replacen('{', r#"{"speed_clamp": false, "#, 1)).unwrap();
    let o = dcmrta(&["orca", "--scenario", scenario.to_str().unwrap(), "--steps", "2"]);
    assert!(stdout(&o).contains("speed clamp off)"), "{}{}", stdout(&o), stderr(&o));

    let run = ["--layout", "A", "--nav", "orca", "--robots", "4", "--tasks", "10", "--seed", "3"];
    let r = sim_json(&[&run[..], &["--no-speed-clamp"]].concat());
    assert_eq!(r["motion"]["completed"], 10, "{r}");
    check_error(
        &["sim", "--nav", "astar", "--no-speed-clamp"],
        "--no-speed-clamp is for the continuous modes (--nav orca or astar-continuous), not --nav astar",
    );
}

#[test]
fn shipped_scenarios_load() {
    for name in ["circle", "blocks"] {
        let path =
            format!("{}/crates/dcmrta-orca/scenarios/{name}.json", env!("CARGO_MANIFEST_DIR"));
        let o = dcmrta(&["orca", "--scenario", &path, "--steps", "2"]);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
    }
}
