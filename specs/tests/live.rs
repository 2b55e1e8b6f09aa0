//! `qpstack live` as a user runs it, over a raw WebSocket: the scene and
//! frames arrive, a dropped target is followed and recorded, a weight is
//! set, bad messages are refused and the run goes on, a second page
//! connects, a closed page leaves the run going, Ctrl-C writes the outputs.

#![allow(clippy::expect_used, clippy::unwrap_used)] // tests fail by panicking

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tungstenite::{Message, WebSocket};

type Socket = WebSocket<tungstenite::stream::MaybeTlsStream<TcpStream>>;

/// The program, serving `spec` live into `out`; its address.
fn start(spec: &str, out: &std::path::Path, extra: &[&str]) -> (Child, String) {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let mut child = Command::new(env!("CARGO_BIN_EXE_qpstack"))
        .current_dir(root)
        .args(["live", spec, "--out"])
        .arg(out)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start qpstack live");
    let mut line = String::new();
    BufReader::new(child.stdout.as_mut().expect("stdout"))
        .read_line(&mut line)
        .expect("read the address");
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .to_string();
    (child, url)
}

fn connect(url: &str) -> Socket {
    let ws = url.replace("http://", "ws://") + "ws";
    let (socket, _) = tungstenite::connect(ws).expect("connect");
    socket
}

fn json(socket: &mut Socket) -> serde_json::Value {
    loop {
        match socket.read().expect("read") {
            Message::Text(t) => return serde_json::from_str(&t).expect("JSON"),
            _ => continue,
        }
    }
}

/// The next message of type `kind`.
fn next(socket: &mut Socket, kind: &str) -> serde_json::Value {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        assert!(Instant::now() < deadline, "no `{kind}` message");
        let m = json(socket);
        if m["type"] == kind {
            return m;
        }
    }
}

fn send(socket: &mut Socket, text: &str) {
    socket.send(Message::text(text)).expect("send");
}

fn interrupt(child: &mut Child) -> std::process::ExitStatus {
    let pid = child.id().to_string();
    let sent = Command::new("kill").args(["-INT", &pid]).status();
    assert!(sent.is_ok_and(|s| s.success()), "kill -INT");
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            return status;
        }
        assert!(
            Instant::now() < deadline,
            "qpstack live did not end on Ctrl-C"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn a_live_run_follows_a_dropped_target_and_refuses_bad_messages() {
    let out = std::env::temp_dir().join(format!("qpstack-live-{}", std::process::id()));
    let (mut child, url) = start("specs/ur5e_circle.ron", &out, &["--speed", "2"]);
    let page = reqwest_free_get(&url);
    assert!(
        page.contains("qpstack live") && page.contains("QpScene"),
        "the page"
    );

    let mut a = connect(&url);
    let scene = next(&mut a, "scene");
    assert_eq!(scene["targets"], serde_json::json!(["arm/tool"]));
    let first = next(&mut a, "frame");
    assert!(first["positions"]
        .as_array()
        .is_some_and(|p| p.len() == 3 * 7));

    // Bad messages: each refused with its reason, none stops the run.
    for (bad, says) in [
        ("{nope", "not a request"),
        (
            r#"{"type":"target","task":"arm/tool","position":[null,0,0]}"#,
            "not a request",
        ),
        (
            r#"{"type":"target","task":"arm/nothing","position":[0.4,0,0.3]}"#,
            "no task",
        ),
        (r#"{"type":"weight","task":"arm/tool","value":-3}"#, "> 0"),
        (r#"{"type":"speed","value":1e9}"#, "speed"),
    ] {
        send(&mut a, bad);
        let refused = next(&mut a, "refused");
        let why = refused["reason"].as_str().unwrap_or_default();
        assert!(why.contains(says), "{bad}: {why}");
    }

    // Drop the target 5 cm from where it is and set the tool's weight.
    let at = next(&mut a, "frame")["targets"][0].clone();
    let now: Vec<f64> = (0..3)
        .map(|k| at[k].as_f64().unwrap_or(f64::NAN) / 1e4)
        .collect();
    let dropped = [now[0], now[1] + 0.05, now[2] - 0.03];
    send(
        &mut a,
        &format!(
            r#"{{"type":"target","task":"arm/tool","position":[{},{},{}]}}"#,
            dropped[0], dropped[1], dropped[2]
        ),
    );
    send(&mut a, r#"{"type":"weight","task":"arm/tool","value":250}"#);
    let deadline = Instant::now() + Duration::from_secs(20);
    let (dropped_at, held) = loop {
        assert!(Instant::now() < deadline, "the target was never held");
        let f = next(&mut a, "frame");
        if f["held"][0] == true && f["weights"][0] == 250.0 {
            break (f["t"].as_f64().unwrap_or(f64::NAN), f);
        }
    };
    let shown: Vec<f64> = (0..3)
        .map(|k| held["targets"][0][k].as_f64().unwrap_or(f64::NAN) / 1e4)
        .collect();
    for k in 0..3 {
        assert!(
            (shown[k] - dropped[k]).abs() < 2e-4,
            "{shown:?} vs {dropped:?}"
        );
    }

    // A second page connects; the first closes; the run goes on.
    let mut b = connect(&url);
    next(&mut b, "scene");
    let deadline = Instant::now() + Duration::from_secs(20);
    while next(&mut b, "frame")["clients"] != 2 {
        assert!(
            Instant::now() < deadline,
            "the second page was never counted"
        );
    }
    a.close(None).expect("close");
    drop(a);
    let before = next(&mut b, "frame")["tick"].as_u64().unwrap_or(0);
    // Two seconds of controller time at speed 2 (the tool settles meanwhile).
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut last = next(&mut b, "frame");
    while last["t"].as_f64().unwrap_or(0.0) < dropped_at + 2.5 {
        assert!(
            Instant::now() < deadline,
            "the run stopped after a page closed"
        );
        last = next(&mut b, "frame");
    }
    assert!(last["tick"].as_u64().unwrap_or(0) > before, "ticks go on");
    assert_eq!(last["clients"], 1);

    let status = interrupt(&mut child);
    assert!(
        status.success(),
        "Ctrl-C ends a live run normally: {status}"
    );

    // The controller's own record: the target as set, and the tool on it.
    let mut csv = csv_reader(&out.join("timeseries.csv"));
    let head: Vec<String> = csv
        .headers()
        .expect("head")
        .iter()
        .map(String::from)
        .collect();
    let col = |n: &str| {
        head.iter()
            .position(|h| h == n)
            .unwrap_or_else(|| panic!("{n}"))
    };
    let (t, residual) = (col("t"), col("arm/tool/residual"));
    let target: Vec<usize> = ["x", "y", "z"]
        .iter()
        .map(|a| col(&format!("arm/tool/target_{a}")))
        .collect();
    let rows: Vec<Vec<f64>> = csv
        .records()
        .map(|r| {
            r.expect("row")
                .iter()
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    let after: Vec<&Vec<f64>> = rows.iter().filter(|r| r[t] > dropped_at + 2.0).collect();
    assert!(!after.is_empty(), "ticks after the drop");
    for r in &after {
        for k in 0..3 {
            assert!(
                (r[target[k]] - dropped[k]).abs() < 1e-3,
                "recorded target {k}: {}",
                r[target[k]]
            );
        }
        assert!(
            r[residual] < 1e-3,
            "the tool 2 s after the drop: residual {}",
            r[residual]
        );
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary"))
            .expect("summary JSON");
    assert_eq!(summary["failed_ticks"], 0);
    assert!(summary["overrides"]
        .as_array()
        .is_some_and(|o| o.iter().any(|v| v == "live")));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_huge_message_is_refused_and_the_run_goes_on() {
    let out = std::env::temp_dir().join(format!("qpstack-live-huge-{}", std::process::id()));
    let (mut child, url) = start("specs/ur5e_circle.ron", &out, &["--no-replay"]);
    let mut a = connect(&url);
    next(&mut a, "scene");
    let pad = "x".repeat(1 << 20);
    // The server closes this connection; the send may or may not see it.
    let _ = a.send(Message::text(format!(
        r#"{{"type":"pause","pad":"{pad}"}}"#
    )));
    let closed = (0..1000).any(|_| a.read().is_err());
    assert!(closed, "a 1 MiB message closes its connection");
    let mut b = connect(&url);
    next(&mut b, "scene");
    let t0 = next(&mut b, "frame")["t"].as_f64().unwrap_or(0.0);
    let deadline = Instant::now() + Duration::from_secs(20);
    while next(&mut b, "frame")["t"].as_f64().unwrap_or(0.0) < t0 + 0.5 {
        assert!(Instant::now() < deadline, "the run stopped");
    }
    assert!(interrupt(&mut child).success());
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().expect("stderr"), &mut err)
        .expect("stderr");
    assert!(err.contains("connection ended"), "logged: {err}");
    let _ = std::fs::remove_dir_all(&out);
}

/// `GET url` over a plain TCP stream, as a browser asks for the page.
fn reqwest_free_get(url: &str) -> String {
    use std::io::{Read, Write};
    let host = url.trim_start_matches("http://").trim_end_matches('/');
    let mut s = TcpStream::connect(host).expect("connect");
    write!(
        s,
        "GET / HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"
    )
    .expect("write");
    let mut page = String::new();
    s.read_to_string(&mut page).expect("read");
    page
}

fn csv_reader(path: &std::path::Path) -> csv::Reader<std::fs::File> {
    csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn the_page_pauses_resets_speeds_up_and_asks_for_a_phase() {
    let out = std::env::temp_dir().join(format!("qpstack-live-clock-{}", std::process::id()));
    let (mut child, url) = start("specs/ur5e_pick_place.ron", &out, &["--no-replay"]);
    let mut a = connect(&url);
    let scene = next(&mut a, "scene");
    assert_eq!(scene["clock"], true);
    assert_eq!(scene["phases"][0], "approach");
    let frame_where = |a: &mut Socket, what: &str, ok: &dyn Fn(&serde_json::Value) -> bool| {
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            assert!(Instant::now() < deadline, "no frame where {what}");
            let f = next(a, "frame");
            if ok(&f) {
                return f;
            }
        }
    };
    let t = |f: &serde_json::Value| f["t"].as_f64().unwrap_or(f64::NAN);
    frame_where(&mut a, "t > 0.3", &|f| t(f) > 0.3);
    // Paused: the clock stops.
    send(&mut a, r#"{"type":"pause"}"#);
    let paused = frame_where(&mut a, "paused", &|f| f["paused"] == true);
    std::thread::sleep(Duration::from_millis(300));
    let later = frame_where(&mut a, "paused", &|f| f["paused"] == true);
    assert_eq!(t(&paused), t(&later), "a paused run holds its time");
    // Resumed at 4×: the clock runs four times as fast as the wall's.
    send(&mut a, r#"{"type":"speed","value":4}"#);
    send(&mut a, r#"{"type":"resume"}"#);
    let start = frame_where(&mut a, "running at 4×", &|f| {
        f["paused"] == false && f["speed"] == 4.0
    });
    let wall = Instant::now();
    let end = frame_where(&mut a, "a second of run time", &|f| t(f) > t(&start) + 1.0);
    let rate = (t(&end) - t(&start)) / wall.elapsed().as_secs_f64();
    assert!(rate > 2.0 && rate < 6.0, "{rate}× real time at speed 4");
    // A phase asked for is entered, whatever the transitions say.
    send(&mut a, r#"{"type":"phase","to":"carry"}"#);
    frame_where(&mut a, "phase carry", &|f| f["phase"] == "carry");
    // Reset: the run starts again, in the first phase.
    let before = t(&next(&mut a, "frame"));
    send(&mut a, r#"{"type":"reset"}"#);
    let reset = frame_where(&mut a, "t back near 0", &|f| t(f) < 0.5 && t(f) < before);
    assert_eq!(reset["phase"], "approach");
    // Paused, so the run's last tick is the time the page shows.
    send(&mut a, r#"{"type":"pause"}"#);
    let held = frame_where(&mut a, "paused after the reset", &|f| f["paused"] == true);
    std::thread::sleep(Duration::from_millis(100));
    let held = frame_where(&mut a, "paused", &|f| {
        f["paused"] == true && t(f) == t(&held)
    });
    let status = interrupt(&mut child);
    let mut said = String::new();
    let _ = std::io::Read::read_to_string(child.stdout.as_mut().expect("stdout"), &mut said);
    let _ = std::io::Read::read_to_string(child.stderr.as_mut().expect("stderr"), &mut said);
    assert!(status.success(), "{status}: {said}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary"))
            .expect("summary JSON");
    // The outputs are those of the run since the reset: its ticks end at
    // the paused time (the last tick's is t, the first's 0).
    let ticks = summary["ticks"].as_u64().unwrap_or(0) as f64;
    let recorded = (ticks - 1.0) * 0.002;
    assert!(
        (recorded - t(&held)).abs() < 1e-9,
        "{recorded} s recorded, paused at {} s after a reset at {before} s",
        t(&held)
    );
    let _ = std::fs::remove_dir_all(&out);
}
