//! A WebSocket client against the live server: the Foxglove protocol handshake, the channel
//! advertisement, a subscription to `/tf`, and the poses that arrive. Also the error when the
//! port is taken.
#![cfg(feature = "live")]

mod common;

use std::net::{SocketAddr, TcpListener};
use std::time::{Duration, Instant};

use common::description;
use foxglove::messages::FrameTransforms;
use prost::Message as _;
use ptswarm_foxglove::{LiveError, LiveSample, LiveServer, Status};
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

fn loopback_any() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

#[test]
fn a_client_subscribes_to_tf_and_receives_the_published_poses() {
    let desc = description(2, "launch");
    let mut server = LiveServer::start(loopback_any(), &desc).unwrap();
    let addr = server.local_addr();
    assert!(addr.ip().is_loopback() && addr.port() != 0);

    let mut req = format!("ws://{addr}").into_client_request().unwrap();
    req.headers_mut()
        .insert("sec-websocket-protocol", "foxglove.sdk.v1".parse().unwrap());
    let stream = std::net::TcpStream::connect(addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let (mut ws, _) = tungstenite::client(req, stream).expect("handshake");

    let deadline = Instant::now() + Duration::from_secs(20);
    let mut tf_channel = None;
    let mut subscribed = false;
    let mut tick = 0u64;
    let positions = [[1.25, -2.5, 3.0], [0.1, 0.2, 0.3]];
    let received = loop {
        assert!(Instant::now() < deadline, "no /tf pose within 20 s");
        if subscribed {
            tick += 50;
            server.publish(&LiveSample {
                tick,
                t: tick as f64 * 0.001,
                real_time_factor: 1.0,
                round_p99_us: 20.0,
                positions: &positions,
                formation_error: &[0.5, 0.25],
                status: &[Status::Active, Status::CutOff],
            });
        }
        let msg = match ws.read() {
            Ok(m) => m,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue
            }
            Err(e) => panic!("websocket: {e}"),
        };
        match msg {
            Message::Text(text) => {
                let json: serde_json::Value = serde_json::from_str(&text).unwrap();
                if json["op"] == "advertise" {
                    for ch in json["channels"].as_array().unwrap() {
                        if ch["topic"] == "/tf" {
                            assert_eq!(ch["schemaName"], "foxglove.FrameTransforms");
                            tf_channel = ch["id"].as_u64();
                        }
                    }
                }
                if let (Some(id), false) = (tf_channel, subscribed) {
                    let sub = serde_json::json!({
                        "op": "subscribe",
                        "subscriptions": [{"id": 7, "channelId": id}],
                    });
                    ws.send(Message::Text(sub.to_string().into())).unwrap();
                    subscribed = true;
                }
            }
            Message::Binary(bin) => {
                assert_eq!(bin[0], 1, "message data opcode");
                let sub_id = u32::from_le_bytes(bin[1..5].try_into().unwrap());
                assert_eq!(sub_id, 7);
                let log_time = u64::from_le_bytes(bin[5..13].try_into().unwrap());
                break (log_time, FrameTransforms::decode(&bin[13..]).unwrap());
            }
            _ => {}
        }
    };
    let (log_time, tf) = received;
    assert_eq!(log_time % 50_000_000, 0, "stamped with simulated time");
    let names: Vec<&str> = tf
        .transforms
        .iter()
        .map(|t| t.child_frame_id.as_str())
        .collect();
    assert_eq!(names, ["F1", "F2"]);
    let p = tf.transforms[0].translation.as_ref().unwrap();
    assert_eq!([p.x, p.y, p.z], positions[0]);
    assert_eq!(server.client_count(), 1);
    let _ = ws.close(None);
    server.stop();
}

#[test]
fn a_taken_port_is_a_clear_error() {
    let taken = TcpListener::bind(loopback_any()).unwrap();
    let addr = taken.local_addr().unwrap();
    let err = LiveServer::start(addr, &description(1, "launch")).unwrap_err();
    assert!(matches!(err, LiveError::AddrInUse { .. }), "{err:?}");
    let text = err.to_string();
    assert!(
        text.contains(&addr.to_string()) && text.contains("already in use"),
        "{text}"
    );
}
