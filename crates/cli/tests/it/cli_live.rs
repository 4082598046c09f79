//! `sbcd mpc --live`: a WebSocket client on the loopback interface sees the
//! iteration log's topics, subscribes, and receives the scene and the
//! solver's figures of every replan; a bad address or a port in use is an
//! input error naming `--live`; a signal while waiting for a viewer ends
//! the run cleanly.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use foxglove::Decode;
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

use crate::common::{data, sbcd};

/// A running `sbcd mpc --live` whose stderr lines arrive on `lines`.
struct Server {
    child: Child,
    lines: mpsc::Receiver<String>,
    seen: Vec<String>,
}

impl Server {
    fn spawn(args: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_sbcd"))
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = child.stderr.take().unwrap();
        let (send, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = send.send(line);
            }
        });
        Self {
            child,
            lines,
            seen: Vec::new(),
        }
    }

    /// The first stderr line containing `text` (within a minute).
    fn wait_for(&mut self, text: &str) -> String {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) if line.contains(text) => return line,
                Ok(line) => self.seen.push(line),
                Err(_) => {
                    let _ = self.child.kill();
                    panic!(
                        "no line with {text:?}; stderr so far:\n{}",
                        self.seen.join("\n")
                    );
                }
            }
        }
    }

    /// The exit code and the rest of stderr (within a minute).
    fn finish(mut self) -> (i32, String) {
        let deadline = Instant::now() + Duration::from_secs(60);
        while self.child.try_wait().unwrap().is_none() {
            if Instant::now() > deadline {
                let _ = self.child.kill();
                panic!("sbcd did not end; stderr:\n{}", self.seen.join("\n"));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let code = self.child.wait().unwrap().code().unwrap_or(-1);
        // Every line up to the pipe's end: the reader may still be behind.
        self.seen.extend(self.lines.iter());
        let text = self.seen.join("\n");
        assert!(!text.contains("panicked"), "sbcd panicked:\n{text}");
        (code, text)
    }
}

/// Connects to `url` as a Foxglove WebSocket client.
fn connect(url: &str) -> WebSocket<MaybeTlsStream<TcpStream>> {
    let mut request = url.into_client_request().unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (socket, _) = tungstenite::connect(request).unwrap();
    if let MaybeTlsStream::Plain(stream) = socket.get_ref() {
        stream
            .set_read_timeout(Some(Duration::from_secs(30)))
            .unwrap();
    }
    socket
}

const TOPICS: [&str; 5] = [
    "/rollout/scene",
    "/solver/iteration",
    "/rollout/state",
    "/tf",
    "/solver/log",
];

/// Invariant: a subscribed client receives, on the iteration log's topics
/// and schemas, a scene and the solver's figures for every replan (at least
/// 10), each a JSON message of its schema, at increasing times.
#[test]
fn a_client_receives_the_scene_and_the_solver_figures_of_every_replan() {
    let walk = data("tasks/walk.json");
    let mut server = Server::spawn(&[
        "mpc",
        walk.to_str().unwrap(),
        "--rate",
        "50",
        "--replans",
        "12",
        "--real-time",
        "--live",
        "127.0.0.1:0",
    ]);
    let line = server.wait_for("live: serving ws://");
    let url = line.split_whitespace().nth(2).unwrap().to_string();
    assert!(url.starts_with("ws://127.0.0.1:"), "{line}");
    let mut socket = connect(&url);

    // The advertised channels, by id: topic and schema name.
    let mut channels: BTreeMap<u64, (String, String)> = BTreeMap::new();
    while !TOPICS
        .iter()
        .all(|t| channels.values().any(|(topic, _)| topic == t))
    {
        let Message::Text(text) = socket.read().unwrap() else {
            continue;
        };
        let message: serde_json::Value = serde_json::from_str(&text).unwrap();
        if message["op"] == "advertise" {
            for c in message["channels"].as_array().unwrap() {
                // The well-known messages are the SDK's protobuf, the solver's JSON.
                let typed = c["schemaName"].as_str().unwrap().starts_with("foxglove.");
                let (encoding, schema) = match typed {
                    true => ("protobuf", "protobuf"),
                    false => ("json", "jsonschema"),
                };
                assert_eq!(c["encoding"], encoding, "{c}");
                assert_eq!(c["schemaEncoding"], schema, "{c}");
                channels.insert(
                    c["id"].as_u64().unwrap(),
                    (
                        c["topic"].as_str().unwrap().into(),
                        c["schemaName"].as_str().unwrap().into(),
                    ),
                );
            }
        }
    }
    let subscriptions: Vec<_> = channels
        .keys()
        .map(|&id| serde_json::json!({"id": id, "channelId": id}))
        .collect();
    let subscribe = serde_json::json!({"op": "subscribe", "subscriptions": subscriptions});
    socket
        .send(Message::Text(subscribe.to_string().into()))
        .unwrap();

    // Per topic, the log times received; until the server ends the run.
    let mut times: BTreeMap<String, Vec<u64>> = BTreeMap::new();
    while let Ok(message) = socket.read() {
        let Message::Binary(bytes) = message else {
            continue;
        };
        assert_eq!(bytes[0], 1, "a message-data frame");
        let id = u32::from_le_bytes(bytes[1..5].try_into().unwrap()) as u64;
        let time = u64::from_le_bytes(bytes[5..13].try_into().unwrap());
        let (topic, schema) = &channels[&id];
        let payload = &bytes[13..];
        let json = || serde_json::from_slice::<serde_json::Value>(payload).unwrap();
        match schema.as_str() {
            "foxglove.SceneUpdate" => {
                let scene = foxglove::messages::SceneUpdate::decode(payload).unwrap();
                assert!(scene.entities.len() > 5);
            }
            "foxglove.FrameTransforms" => {
                let tf = foxglove::messages::FrameTransforms::decode(payload).unwrap();
                assert!(!tf.transforms.is_empty());
            }
            "foxglove.Log" => drop(foxglove::messages::Log::decode(payload).unwrap()),
            "sbcd.SolverIteration" => assert!(json()["cost"].as_f64().unwrap().is_finite()),
            "sbcd.RolloutState" => assert!(!json()["com_z"].as_array().unwrap().is_empty()),
            other => panic!("{topic}: unexpected schema {other}"),
        }
        times.entry(topic.clone()).or_default().push(time);
    }
    let (code, stderr) = server.finish();
    assert_eq!(code, 0, "{stderr}");
    for topic in [
        "/rollout/scene",
        "/solver/iteration",
        "/rollout/state",
        "/tf",
    ] {
        let t = times.get(topic).map_or(&[][..], Vec::as_slice);
        assert!(t.len() >= 10, "{topic}: {} messages; {stderr}", t.len());
        assert!(t.windows(2).all(|w| w[0] < w[1]), "{topic}: {t:?}");
    }
    // 13 plans (the cold solve's and 12 replans') 20 ms apart in real time,
    // slower than the server's 60 Hz: one is skipped only after a replan
    // that ran a whole period late (the machine's load).
    let served: usize = stderr
        .split("live: served ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no summary: {stderr}"));
    assert!((10..=13).contains(&served), "{stderr}");
}

/// Invariant: an address that does not parse, and a port in use, are input
/// errors (exit 2) naming `--live` and the value.
#[test]
fn a_bad_address_or_a_port_in_use_is_an_input_error() {
    let walk = data("tasks/walk.json");
    let walk = walk.to_str().unwrap();
    let (code, _, stderr) = sbcd(&["mpc", walk, "--live", "local:host", "--replans", "1"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--live = \"local:host\""), "{stderr}");
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let address = taken.local_addr().unwrap().to_string();
    let (code, _, stderr) = sbcd(&["mpc", walk, "--live", &address, "--replans", "1"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains(&format!("--live = \"{address}\"")) && stderr.contains("in use"),
        "{stderr}"
    );
}

/// Invariant: SIGINT while the run waits for a viewer ends it cleanly: no
/// replan, the summary printed, exit 3 (interrupted).
#[test]
fn a_signal_while_waiting_for_a_viewer_ends_the_run_cleanly() {
    let walk = data("tasks/walk.json");
    let mut server = Server::spawn(&[
        "mpc",
        walk.to_str().unwrap(),
        "--live",
        "127.0.0.1:0",
        "--json",
    ]);
    server.wait_for("waiting for a viewer");
    let sent = Command::new("kill")
        .args(["-INT", &server.child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let (code, stderr) = server.finish();
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("interrupted after 0 replans"), "{stderr}");
}
