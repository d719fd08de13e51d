//! `gsnav run --foxglove`: a WebSocket client on loopback, speaking Foxglove's protocol
//! (subprotocol `foxglove.sdk.v1`: advertise, subscribe, binary message data), subscribes
//! during a run and receives the camera and event channels.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::{BTreeSet, HashMap};
use std::io::BufRead;
use std::time::{Duration, Instant};
use tungstenite::Message;
use tungstenite::client::IntoClientRequest;

#[test]
fn a_client_subscribes_during_a_run_and_receives_the_camera_and_the_events() {
    let dir = std::env::temp_dir().join(format!("gsnav-live-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_gsnav"))
        .args(["run", "--house", "1", "--target", "chair", "--size", "96x72", "--max-steps", "40", "--foxglove", "127.0.0.1:0", "--foxglove-wait", "--out"])
        .arg(dir.join("ep.png"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut stdout = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    let port: u16 = loop {
        line.clear();
        assert!(stdout.read_line(&mut line).unwrap() > 0, "gsnav ended before serving");
        if let Some(rest) = line.trim().strip_prefix("serving the episode live on ws://127.0.0.1:") {
            break rest.split_whitespace().next().unwrap().parse().unwrap();
        }
    };
    // Drain the rest of gsnav's output so it never blocks on a full pipe.
    std::thread::spawn(move || std::io::copy(&mut stdout, &mut std::io::sink()));
    let stream = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut request = format!("ws://127.0.0.1:{port}").into_client_request().unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, response) = tungstenite::client(request, stream).unwrap();
    assert_eq!(response.headers()["sec-websocket-protocol"], "foxglove.sdk.v1");
    let (mut topics, mut received) = (HashMap::new(), BTreeSet::new());
    let mut next_subscription = 1u32;
    let start = Instant::now();
    let wanted = ["/camera/rgb", "/gsnav/event/Acted", "/gsnav/event/Observed", "/tf"];
    while start.elapsed() < Duration::from_mins(1) && !wanted.iter().all(|t| received.contains(*t)) {
        match ws.read() {
            Ok(Message::Text(text)) => {
                let v: serde_json::Value = serde_json::from_str(&text).unwrap();
                if v["op"] == "advertise" {
                    let mut subs = Vec::new();
                    for c in v["channels"].as_array().unwrap() {
                        topics.insert(next_subscription, c["topic"].as_str().unwrap().to_string());
                        subs.push(serde_json::json!({"id": next_subscription, "channelId": c["id"]}));
                        next_subscription += 1;
                    }
                    ws.send(Message::text(serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string())).unwrap();
                }
            }
            Ok(Message::Binary(data)) if data.first() == Some(&1) => {
                let sub = u32::from_le_bytes(data[1..5].try_into().unwrap());
                let topic = topics[&sub].clone();
                if topic == "/gsnav/event/Acted" {
                    let v: serde_json::Value = serde_json::from_slice(&data[13..]).unwrap();
                    assert!(v["event"]["Acted"]["step"].as_u64().unwrap() >= 1, "{v}");
                }
                if topic == "/camera/rgb" {
                    // A foxglove.CompressedImage: its PNG is in there.
                    assert!(data[13..].windows(4).any(|w| w == b"\x89PNG"), "no PNG in /camera/rgb");
                }
                received.insert(topic);
            }
            Ok(_) => {}
            Err(e) => panic!("the WebSocket failed: {e}; received {received:?}"),
        }
    }
    assert!(wanted.iter().all(|t| received.contains(*t)), "received {received:?} of {} advertised", topics.len());
    drop(ws);
    assert!(child.wait().unwrap().success());
    let _ = std::fs::remove_dir_all(&dir);
}
