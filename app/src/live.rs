//! `--foxglove [ADDR]`: the recording's channels served live over Foxglove's WebSocket
//! protocol (the `foxglove` SDK's server) while the episode runs, for the Foxglove app.

use anyhow::{Context as _, Result};
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};
use gsnav_recordings::{Message, MessageTap};
use std::collections::HashMap;
use std::sync::Arc;

/// Foxglove's default address.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// A running server and the channels advertised on it (one per topic, as topics appear).
#[allow(missing_debug_implementations)]
pub struct FoxgloveLive {
    context: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    channels: HashMap<String, Arc<RawChannel>>,
}

impl FoxgloveLive {
    /// Starts the server on `addr` (`host:port`; port 0 picks a free one).
    pub fn start(addr: &str) -> Result<Self> {
        let (host, port) = addr.rsplit_once(':').with_context(|| format!("--foxglove {addr}: expected HOST:PORT"))?;
        let port: u16 = port.parse().with_context(|| format!("--foxglove {addr}: the port is not a number"))?;
        let context = Context::new();
        let server = WebSocketServer::new()
            .name("gsnav")
            .bind(host, port)
            .context(&context)
            .start_blocking()
            .with_context(|| format!("--foxglove: cannot serve on {addr}"))?;
        Ok(Self { context, server: Some(server), channels: HashMap::new() })
    }

    /// The port served on.
    pub fn port(&self) -> u16 {
        self.server.as_ref().map_or(0, WebSocketServerHandle::port)
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.server.as_ref().map_or(0, WebSocketServerHandle::client_count)
    }

    /// Waits until a client connects (`--foxglove-wait`), saying where to connect.
    pub fn wait_for_client(&self) {
        eprintln!("waiting for a Foxglove client on ws://127.0.0.1:{} (Open connection > Foxglove WebSocket)", self.port());
        while self.clients() == 0 {
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
    }
}

impl Drop for FoxgloveLive {
    fn drop(&mut self) {
        if let Some(server) = self.server.take() {
            // Give connected clients the last messages before closing.
            if server.client_count() > 0 {
                std::thread::sleep(std::time::Duration::from_millis(500));
            }
            let _ = server.stop();
        }
    }
}

impl MessageTap for FoxgloveLive {
    fn publish(&mut self, m: &Message) {
        let channel = if let Some(c) = self.channels.get(&m.topic) {
            Arc::clone(c)
        } else {
            let s = &m.schema;
            let built = ChannelBuilder::new(m.topic.clone())
                .message_encoding(s.message_encoding.clone())
                .schema(Schema::new(s.name.clone(), s.encoding.clone(), s.data.clone()))
                .context(&self.context)
                .build_raw();
            // A channel the server refuses (a duplicate topic cannot happen here) is skipped.
            let Ok(c) = built else { return };
            self.channels.insert(m.topic.clone(), Arc::clone(&c));
            c
        };
        channel.log_with_meta(&m.data, PartialMetadata { log_time: Some(m.log_time_ns) });
    }
}
