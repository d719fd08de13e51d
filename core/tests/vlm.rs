#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The VLM planner client against a loopback mock server speaking the OpenAI chat-completions
//! protocol over real HTTP/1.1 (std::net on 127.0.0.1, one thread per connection, a scripted list
//! of replies, stops by itself after the script or a deadline), plus the shipped prompt templates.

mod common;

use base64::Engine as _;
use gsnav_core::policy::parse::parse_verifier_answer;
use gsnav_core::policy::prompts::{PLANNER_V1, PLANNER_V2, PLANNER_V3, PLANNER_V3_NO_COT, VERIFIER_V1, VERIFIER_V2, default_prompt_dir};
use gsnav_core::policy::vlm::{planner_answer_schema, verifier_answer_schema};
use gsnav_core::policy::{
    ApiKey, InvalidChoicePolicy, Planner, PlannerError, PlanningQuery, PromptKind, PromptTemplate, QueryImage, RetryPolicy, VerifierAction, VlmConfig,
    VlmPlanner, VlmPreset,
};
use serde_json::{Value, json};
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

const KEY: &str = "sk-gsnav-TEST-9f8e7d6c5b4a";

/// One scripted reply.
#[derive(Clone)]
struct Reply {
    status: u16,
    body: String,
    headers: Vec<(String, String)>,
    delay: Duration,
}

impl Reply {
    fn status(status: u16, body: &str) -> Self {
        Self { status, body: body.to_owned(), headers: Vec::new(), delay: Duration::ZERO }
    }
    /// A chat completion whose message is `message` (content, reasoning_content, ...).
    fn message(message: &Value) -> Self {
        // Some servers omit `object`; this mock does too.
        let body = json!({
            "id": "chatcmpl-mock",
            "model": "test-model",
            "choices": [{"index": 0, "message": message, "finish_reason": "stop"}],
        });
        Self::status(200, &body.to_string())
    }
    fn content(content: &str) -> Self {
        Self::message(&json!({"role": "assistant", "content": content}))
    }
    fn delayed(mut self, delay: Duration) -> Self {
        self.delay = delay;
        self
    }
    fn header(mut self, name: &str, value: &str) -> Self {
        self.headers.push((name.to_owned(), value.to_owned()));
        self
    }
}

#[derive(Clone, Debug)]
struct Recorded {
    request_line: String,
    headers: Vec<(String, String)>,
    body: Vec<u8>,
}

impl Recorded {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers.iter().find(|(n, _)| n.eq_ignore_ascii_case(name)).map(|(_, v)| v.as_str())
    }
    fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap()
    }
}

struct Mock {
    base: String,
    stop: Arc<AtomicBool>,
    recorded: Arc<Mutex<Vec<Recorded>>>,
    thread: Option<JoinHandle<()>>,
}

impl Mock {
    /// Serves `script` in order, one reply per connection (`Connection: close`), then stops; also
    /// stops after 20 s or when `finish` is called.
    fn serve(script: Vec<Reply>) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        listener.set_nonblocking(true).unwrap();
        let base = format!("http://{}", listener.local_addr().unwrap());
        let stop = Arc::new(AtomicBool::new(false));
        let recorded = Arc::new(Mutex::new(Vec::new()));
        let (stop2, recorded2) = (stop.clone(), recorded.clone());
        let thread = std::thread::spawn(move || {
            let deadline = Instant::now() + Duration::from_secs(20);
            let mut handlers = Vec::new();
            let mut script = script.into_iter();
            let mut next = script.next();
            while let Some(reply) = next.take() {
                if stop2.load(Ordering::SeqCst) || Instant::now() > deadline {
                    break;
                }
                match listener.accept() {
                    Ok((stream, _)) => {
                        let recorded = recorded2.clone();
                        handlers.push(std::thread::spawn(move || {
                            handle(stream, &reply, &recorded);
                        }));
                        next = script.next();
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                        std::thread::sleep(Duration::from_millis(2));
                        next = Some(reply);
                    }
                    Err(e) => panic!("accept: {e}"),
                }
            }
            for h in handlers {
                h.join().unwrap();
            }
        });
        Self { base, stop, recorded, thread: Some(thread) }
    }

    /// Stops the server and returns the requests it received, in order.
    fn finish(mut self) -> Vec<Recorded> {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            t.join().unwrap();
        }
        self.recorded.lock().unwrap().clone()
    }
}

fn handle(mut stream: TcpStream, reply: &Reply, recorded: &Mutex<Vec<Recorded>>) {
    stream.set_nonblocking(false).unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut data = Vec::new();
    let mut buf = [0_u8; 8192];
    let header_end = loop {
        if let Some(pos) = data.windows(4).position(|w| w == b"\r\n\r\n") {
            break pos + 4;
        }
        let n = stream.read(&mut buf).unwrap();
        assert!(n > 0, "connection closed before the request headers ended");
        data.extend_from_slice(&buf[..n]);
    };
    let head = String::from_utf8(data[..header_end].to_vec()).unwrap();
    let mut lines = head.split("\r\n");
    let request_line = lines.next().unwrap().to_owned();
    let headers: Vec<(String, String)> = lines
        .filter(|l| !l.is_empty())
        .map(|l| {
            let (n, v) = l.split_once(':').unwrap();
            (n.trim().to_owned(), v.trim().to_owned())
        })
        .collect();
    let length: usize = headers.iter().find(|(n, _)| n.eq_ignore_ascii_case("content-length")).map_or(0, |(_, v)| v.parse().unwrap());
    while data.len() < header_end + length {
        let n = stream.read(&mut buf).unwrap();
        assert!(n > 0, "connection closed before the request body ended");
        data.extend_from_slice(&buf[..n]);
    }
    let body = data[header_end..header_end + length].to_vec();
    recorded.lock().unwrap().push(Recorded { request_line, headers, body });
    std::thread::sleep(reply.delay);
    let reason = match reply.status {
        200 => "OK",
        400 => "Bad Request",
        401 => "Unauthorized",
        429 => "Too Many Requests",
        500 => "Internal Server Error",
        503 => "Service Unavailable",
        _ => "Status",
    };
    let mut response =
        format!("HTTP/1.1 {} {reason}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n", reply.status, reply.body.len());
    for (n, v) in &reply.headers {
        response.push_str(&format!("{n}: {v}\r\n"));
    }
    response.push_str("\r\n");
    response.push_str(&reply.body);
    // The client may have given up (timeouts): ignore write errors.
    let _ = stream.write_all(response.as_bytes());
    let _ = stream.flush();
}

fn config(mock: &Mock) -> VlmConfig {
    let mut c = VlmPreset::Vllm.config();
    c.base_url = format!("{}/v1", mock.base);
    c.model = "test-model".into();
    c.api_key_env = None;
    c.timeout = Duration::from_secs(3);
    c.retry = RetryPolicy { max_attempts: 3, initial_delay: Duration::from_millis(5), max_delay: Duration::from_millis(20), multiplier: 2.0 };
    c.answer_retries = 0;
    c
}

fn planner(c: VlmConfig) -> VlmPlanner {
    VlmPlanner::with_api_key(c, ApiKey::new(KEY)).unwrap()
}

const PNG_BYTES: &[u8] = b"\x89PNG\r\n\x1a\nnot-really-a-png-but-bytes";
const JPEG_BYTES: &[u8] = b"\xff\xd8\xff\xe0jpeg-bytes\xff\xd9";

fn query() -> PlanningQuery {
    PlanningQuery {
        target_category: "bed".into(),
        frontier_ids: vec![1, 2, 3],
        images: vec![
            QueryImage::png("composite X: frontier FPVs 1-3 and the BEV", PNG_BYTES.to_vec()),
            QueryImage::jpeg("current observation", JPEG_BYTES.to_vec()),
        ],
        prompt: "Find a bed. Frontiers: 1, 2, 3. Answer in JSON.".into(),
        frontiers: Vec::new(),
    }
}

fn answer_json(chosen: i64) -> String {
    json!({
        "frontiers": [
            {"frontier_id": 1, "description": "kitchen, mostly explored", "score": 2},
            {"frontier_id": 2, "description": "hallway toward closed doors, much purple", "score": 7.5},
            {"frontier_id": 3, "description": "uncertain", "score": 4},
            {"frontier_id": 9, "description": "not offered", "score": 10}
        ],
        "reasoning": "Bedrooms open off hallways.",
        "chosen_frontier": chosen,
        "confidence": 0.7
    })
    .to_string()
}

#[test]
fn request_carries_model_text_images_schema_and_key() {
    let mock = Mock::serve(vec![Reply::content(&answer_json(2))]);
    let mut p = planner(config(&mock));
    let answer = p.choose(&query()).unwrap();
    let requests = mock.finish();
    assert_eq!(requests.len(), 1);
    let r = &requests[0];
    assert_eq!(r.request_line, "POST /v1/chat/completions HTTP/1.1");
    assert_eq!(r.header("authorization"), Some(format!("Bearer {KEY}").as_str()));
    assert!(r.header("content-type").unwrap().starts_with("application/json"));
    let body = r.json();
    assert_eq!(body["model"], "test-model");
    let parts = body["messages"][0]["content"].as_array().unwrap();
    assert_eq!(body["messages"][0]["role"], "user");
    assert_eq!(parts[0], json!({"type": "text", "text": query().prompt}));
    let urls: Vec<&str> = parts.iter().filter(|p| p["type"] == "image_url").map(|p| p["image_url"]["url"].as_str().unwrap()).collect();
    assert_eq!(urls.len(), 2, "every image is sent");
    let b64 = base64::engine::general_purpose::STANDARD;
    let png = urls[0].strip_prefix("data:image/png;base64,").unwrap();
    assert_eq!(b64.decode(png).unwrap(), PNG_BYTES);
    let jpeg = urls[1].strip_prefix("data:image/jpeg;base64,").unwrap();
    assert_eq!(b64.decode(jpeg).unwrap(), JPEG_BYTES);
    // Each image is preceded by its label.
    assert!(parts.iter().any(|p| { p["text"].as_str().is_some_and(|t| t.contains("composite X")) }));
    assert_eq!(body["response_format"]["type"], "json_schema");
    assert_eq!(body["response_format"]["json_schema"]["schema"], planner_answer_schema());
    assert!(body.get("thinking").is_none());

    assert_eq!(answer.chosen_frontier, Some(2));
    assert_eq!(answer.confidence, Some(0.7));
    assert_eq!(answer.reasoning, "Bedrooms open off hallways.");
    assert_eq!(answer.planner, "vlm:test-model");
    assert_eq!(answer.raw_text, answer_json(2));
    let ids: Vec<usize> = answer.per_frontier.iter().map(|f| f.frontier_id).collect();
    assert_eq!(ids, vec![1, 2, 3], "the id that was not offered is dropped");
    assert_eq!(answer.per_frontier[1].score, Some(7.5));
}

#[test]
fn glm_thinking_without_structured_output() {
    let mock = Mock::serve(vec![Reply::content(&answer_json(3))]);
    let mut c = config(&mock);
    c.thinking = Some(true);
    c.structured_output = false;
    let answer = planner(c).choose(&query()).unwrap();
    let body = mock.finish()[0].json();
    assert_eq!(body["thinking"], json!({"type": "enabled"}));
    assert!(body.get("response_format").is_none());
    assert_eq!(answer.chosen_frontier, Some(3));
}

#[test]
fn retries_429_and_500_then_succeeds() {
    let mock = Mock::serve(vec![
        Reply::status(429, r#"{"error": {"message": "rate limited"}}"#).header("Retry-After", "0"),
        Reply::status(500, "internal"),
        Reply::status(503, "overloaded"),
        Reply::content(&answer_json(1)),
    ]);
    let mut c = config(&mock);
    c.retry.max_attempts = 4;
    let start = Instant::now();
    let answer = planner(c).choose(&query()).unwrap();
    assert_eq!(answer.chosen_frontier, Some(1));
    assert_eq!(mock.finish().len(), 4);
    assert!(start.elapsed() < Duration::from_secs(2), "tiny backoff delays: {:?}", start.elapsed());
}

#[test]
fn persistent_5xx_ends_in_http_status_error() {
    let mock = Mock::serve(vec![Reply::status(500, "upstream overloaded"); 3]);
    let err = planner(config(&mock)).choose(&query()).unwrap_err();
    assert_eq!(mock.finish().len(), 3, "max_attempts bounds the requests");
    match &err {
        PlannerError::HttpStatus { status: 500, attempts: 3, body_excerpt, .. } => {
            assert!(body_excerpt.contains("upstream overloaded"));
        }
        other => panic!("expected HttpStatus 500, got {other:?}"),
    }
    assert!(err.to_string().contains("HTTP 500"), "{err}");
}

#[test]
fn client_errors_are_not_retried() {
    let mock = Mock::serve(vec![Reply::status(400, r#"{"error": "bad schema"}"#), Reply::content(&answer_json(1))]);
    let err = planner(config(&mock)).choose(&query()).unwrap_err();
    assert!(matches!(err, PlannerError::HttpStatus { status: 400, attempts: 1, .. }), "{err:?}");
    assert_eq!(mock.finish().len(), 1);
}

#[test]
fn timeout_is_retried_then_succeeds() {
    let mock = Mock::serve(vec![Reply::content(&answer_json(1)).delayed(Duration::from_millis(800)), Reply::content(&answer_json(2))]);
    let mut c = config(&mock);
    c.timeout = Duration::from_millis(250);
    let answer = planner(c).choose(&query()).unwrap();
    assert_eq!(answer.chosen_frontier, Some(2), "the late first reply is not used");
    assert_eq!(mock.finish().len(), 2);
}

#[test]
fn timeouts_exhaust_attempts() {
    let mock = Mock::serve(vec![Reply::content(&answer_json(1)).delayed(Duration::from_millis(600)); 2]);
    let mut c = config(&mock);
    c.timeout = Duration::from_millis(150);
    c.retry.max_attempts = 2;
    let start = Instant::now();
    let err = planner(c).choose(&query()).unwrap_err();
    assert!(matches!(err, PlannerError::Timeout { attempts: 2, timeout_ms: 150, .. }), "{err:?}");
    assert!(start.elapsed() < Duration::from_secs(1), "{:?}", start.elapsed());
    assert_eq!(mock.finish().len(), 2);
}

#[test]
fn connection_refused_is_a_transport_error() {
    let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let mut c = VlmPreset::Ollama.config();
    c.base_url = format!("http://127.0.0.1:{port}/v1/");
    c.retry = RetryPolicy { max_attempts: 2, initial_delay: Duration::from_millis(1), max_delay: Duration::from_millis(2), multiplier: 2.0 };
    let err = VlmPlanner::with_api_key(c, ApiKey::new(KEY)).unwrap().choose(&query()).unwrap_err();
    assert!(matches!(err, PlannerError::Transport { attempts: 2, .. }), "{err:?}");
    assert!(!format!("{err} {err:?}").contains(KEY));
}

#[test]
fn non_json_answer_falls_back_to_frontier_pattern() {
    let mock = Mock::serve(vec![Reply::content(
        "Frontier 1 is a kitchen. Frontier 3 shows a doorway with a lot of purple behind it, \
         likely a bedroom. I choose Frontier 3.",
    )]);
    let answer = planner(config(&mock)).choose(&query()).unwrap();
    mock.finish();
    assert_eq!(answer.chosen_frontier, Some(3));
    assert!(answer.reasoning.contains("doorway"));
    assert!(answer.per_frontier.is_empty());
    assert_eq!(answer.confidence, None);
}

#[test]
fn unparseable_answer_is_retried_then_errors() {
    // Retried once, then a clear error.
    let mock = Mock::serve(vec![Reply::content("I cannot decide."), Reply::content("Still no idea, sorry.")]);
    let mut c = config(&mock);
    c.answer_retries = 1;
    let err = planner(c.clone()).choose(&query()).unwrap_err();
    assert_eq!(mock.finish().len(), 2);
    match &err {
        PlannerError::Unparseable { excerpt, attempts: 2 } => assert!(excerpt.contains("Still no idea")),
        other => panic!("expected Unparseable, got {other:?}"),
    }
    // Retried once, then a good answer.
    let mock = Mock::serve(vec![Reply::content("I cannot decide."), Reply::content(&answer_json(2))]);
    c.base_url = format!("{}/v1", mock.base);
    assert_eq!(planner(c).choose(&query()).unwrap().chosen_frontier, Some(2));
    assert_eq!(mock.finish().len(), 2);
}

#[test]
fn think_wrappers_box_tokens_and_reasoning_content() {
    let mock = Mock::serve(vec![
        // GLM-4.5V style: thoughts inline, the answer in a box.
        Reply::content(&format!(
            "<think>Frontier 1 is a kitchen; maybe {{\"chosen_frontier\": 1}}? No: frontier 3.</think>\n<|begin_of_box|>{}<|end_of_box|>",
            json!({"chosen_frontier": 3, "confidence": 0.9})
        )),
        // Reasoning in a separate field, JSON content without reasoning.
        Reply::message(&json!({"role": "assistant", "content": "{\"chosen_frontier\": 2}", "reasoning_content": "The hallway leads to bedrooms."})),
        // Everything in reasoning_content, content empty (some servers when the budget ran out).
        Reply::message(&json!({"role": "assistant", "content": "", "reasoning_content": "... so the answer is Frontier 1."})),
        // Content as a list of parts, `reasoning` instead of `reasoning_content`.
        Reply::message(
            &json!({"role": "assistant", "content": [{"type": "text", "text": "{\"chosen_frontier\": 2,"}, {"type": "text", "text": "\"reasoning\": \"parts\"}"}], "reasoning": "r"}),
        ),
    ]);
    let mut p = planner(config(&mock));
    let a = p.choose(&query()).unwrap();
    assert_eq!(a.chosen_frontier, Some(3));
    assert!(a.reasoning.contains("kitchen"), "the thoughts become the reasoning: {}", a.reasoning);
    assert_eq!(a.confidence, Some(0.9));
    let a = p.choose(&query()).unwrap();
    assert_eq!((a.chosen_frontier, a.reasoning.as_str()), (Some(2), "The hallway leads to bedrooms."));
    let a = p.choose(&query()).unwrap();
    assert_eq!(a.chosen_frontier, Some(1));
    assert!(a.raw_text.contains("Frontier 1"));
    let a = p.choose(&query()).unwrap();
    assert_eq!((a.chosen_frontier, a.reasoning.as_str()), (Some(2), "parts"));
    assert_eq!(mock.finish().len(), 4);
}

#[test]
fn out_of_range_frontier_ids() {
    let serve = || Mock::serve(vec![Reply::content(&answer_json(9))]);
    // Error policy (the default).
    let mock = serve();
    let err = planner(config(&mock)).choose(&query()).unwrap_err();
    mock.finish();
    match &err {
        PlannerError::FrontierOutOfRange { chosen: 9, offered } => {
            assert_eq!(offered, &vec![1, 2, 3]);
        }
        other => panic!("expected FrontierOutOfRange, got {other:?}"),
    }
    assert!(err.to_string().contains("not offered"), "{err}");
    // BestScored: the best-scored offered frontier (9 scored 10 but was not offered).
    let mock = serve();
    let mut c = config(&mock);
    c.on_invalid_choice = InvalidChoicePolicy::BestScored;
    let a = planner(c).choose(&query()).unwrap();
    mock.finish();
    assert_eq!(a.chosen_frontier, Some(2));
    assert!(a.reasoning.contains("not offered"), "{}", a.reasoning);
    // Unchosen: an answer with no choice, for the caller to fall back.
    let mock = serve();
    let mut c = config(&mock);
    c.on_invalid_choice = InvalidChoicePolicy::Unchosen;
    let a = planner(c).choose(&query()).unwrap();
    mock.finish();
    assert_eq!(a.chosen_frontier, None);
    assert_eq!(a.per_frontier.len(), 3);
    // Negative and huge ids never wrap into the offered set.
    for bad in ["{\"chosen_frontier\": -1}", "{\"chosen_frontier\": 18446744073709551617}", "Frontier -2 it is"] {
        let mock = Mock::serve(vec![Reply::content(bad)]);
        let err = planner(config(&mock)).choose(&query()).unwrap_err();
        mock.finish();
        assert!(matches!(err, PlannerError::FrontierOutOfRange { .. } | PlannerError::Unparseable { .. }), "{bad}: {err:?}");
    }
    // A retry can fix it.
    let mock = Mock::serve(vec![Reply::content(&answer_json(9)), Reply::content(&answer_json(3))]);
    let mut c = config(&mock);
    c.answer_retries = 1;
    assert_eq!(planner(c).choose(&query()).unwrap().chosen_frontier, Some(3));
    assert_eq!(mock.finish().len(), 2);
}

#[test]
fn empty_answers_end_in_empty_answer_error() {
    let mock = Mock::serve(vec![
        Reply::content(""),
        Reply::message(&json!({"role": "assistant", "content": null})),
        Reply::status(200, r#"{"choices": []}"#),
        Reply::content("  <think> </think> <|begin_of_box|><|end_of_box|> "),
    ]);
    let mut c = config(&mock);
    c.answer_retries = 3;
    let err = planner(c).choose(&query()).unwrap_err();
    assert!(matches!(err, PlannerError::EmptyAnswer { attempts: 4 }), "{err:?}");
    assert_eq!(mock.finish().len(), 4);
}

#[test]
fn malformed_responses_are_errors() {
    let mock = Mock::serve(vec![
        Reply::status(200, "<html>gateway</html>"),
        Reply::status(200, r#"{"error": {"message": "model not found"}}"#),
        Reply::status(200, r#"{"object": "list", "data": []}"#),
    ]);
    let mut p = planner(config(&mock));
    for expected in ["not JSON", "error object", "no `choices`"] {
        let err = p.choose(&query()).unwrap_err();
        assert!(matches!(&err, PlannerError::MalformedResponse { reason, .. } if reason.contains(expected)), "{expected}: {err:?}");
    }
    assert_eq!(mock.finish().len(), 3);
}

#[test]
fn no_frontiers_sends_nothing() {
    let mock = Mock::serve(vec![Reply::content(&answer_json(1))]);
    let mut q = query();
    q.frontier_ids.clear();
    let err = planner(config(&mock)).choose(&q).unwrap_err();
    assert!(matches!(err, PlannerError::NoFrontiers));
    assert!(mock.finish().is_empty());
}

#[test]
fn api_key_never_appears_in_errors_or_debug() {
    let echo = format!("invalid api key: Bearer {KEY} (key {KEY})");
    let mock = Mock::serve(vec![
        Reply::status(401, &echo),
        Reply::status(500, &echo),
        Reply::status(500, &echo),
        Reply::status(500, &echo),
        Reply::status(200, &format!("not json {KEY}")),
        Reply::content(&format!("I refuse. Your key is {KEY}")),
        Reply::content(&format!("{{\"chosen_frontier\": 2, \"reasoning\": \"ok\"}} {KEY}")),
    ]);
    let c = config(&mock);
    let mut p = planner(c.clone());
    let mut texts = vec![format!("{p:?}"), format!("{c:?}"), format!("{:?}", ApiKey::new(KEY)), format!("{}", ApiKey::new(KEY).unwrap())];
    let mut errors = Vec::new();
    for _ in 0..4 {
        // 401 (no retry), 500 x3 (retried), non-JSON body, an unparseable answer echoing the key.
        match p.choose(&query()) {
            Err(e) => errors.push(e),
            Ok(a) => panic!("expected an error, got {a:?}"),
        }
    }
    assert!(matches!(errors[0], PlannerError::HttpStatus { status: 401, .. }));
    assert!(matches!(errors[1], PlannerError::HttpStatus { status: 500, attempts: 3, .. }));
    assert!(matches!(errors[2], PlannerError::MalformedResponse { .. }));
    assert!(matches!(errors[3], PlannerError::Unparseable { .. }));
    for e in &errors {
        texts.push(format!("{e}"));
        texts.push(format!("{e:?}"));
    }
    // The request did carry the key, so the redaction is doing the work.
    assert!(texts.iter().any(|t| t.contains("<redacted>")));
    // A good answer whose text echoes the key: redacted in the answer too.
    let a = p.choose(&query()).unwrap();
    assert_eq!(a.chosen_frontier, Some(2));
    assert!(a.raw_text.ends_with("<redacted>"), "{}", a.raw_text);
    texts.push(a.raw_text.clone());
    texts.push(format!("{a:?}"));
    texts.push(format!("{:?}", a.per_frontier));
    texts.push(a.reasoning.clone());
    texts.push(a.planner.clone());
    let requests = mock.finish();
    assert_eq!(requests.len(), 7);
    assert!(requests.iter().all(|r| r.header("authorization") == Some(format!("Bearer {KEY}").as_str())));
    for t in &texts {
        assert!(!t.contains(KEY), "the key leaked into: {t}");
        assert!(!t.contains("9f8e7d6c5b4a"), "part of the key leaked into: {t}");
    }
}

#[test]
fn missing_key_variable_is_a_clear_error() {
    let mut c = VlmPreset::Gemini.config();
    c.api_key_env = Some("GSNAV_VLM_TEST_UNSET_KEY_VARIABLE".into());
    let err = VlmPlanner::from_env(c).unwrap_err();
    assert!(err.to_string().contains("GSNAV_VLM_TEST_UNSET_KEY_VARIABLE"), "{err}");
    assert!(matches!(err, PlannerError::MissingApiKey { .. }));
}

#[test]
fn verifier_roundtrip_through_ask() {
    let mock = Mock::serve(vec![Reply::content(
        r#"<think>the chair is cut off on the left</think>{"observation": "a chair back at the left edge", "reasoning": "need to see more", "action": "turn_left", "confidence": 0.4}"#,
    )]);
    let template = PromptTemplate::load_named(&default_prompt_dir(), VERIFIER_V2, PromptKind::Verifier).unwrap();
    let prompt = template.fill_verifier("chair", "chair 0.62 at (40, 80)-(120, 200)", 1, 5, &[], "GRAY").unwrap();
    assert!(prompt.contains("GRAY pixels are space that has not been observed yet") && !prompt.contains("PURPLE"), "{prompt}");
    let p = planner(config(&mock));
    let view = QueryImage::png("candidate view", PNG_BYTES.to_vec());
    let reply = p.ask(&prompt, std::slice::from_ref(&view), Some(("gsnav_verifier_action", verifier_answer_schema()))).unwrap();
    let parsed = parse_verifier_answer(&reply.content).unwrap();
    assert_eq!(parsed.action, VerifierAction::TurnLeft);
    assert_eq!(parsed.confidence, Some(0.4));
    let body = mock.finish()[0].json();
    assert_eq!(body["response_format"]["json_schema"]["name"], "gsnav_verifier_action");
    assert!(body["messages"][0]["content"][0]["text"].as_str().unwrap().contains("chair 0.62"));
}

/// `{detector_notes}`: nothing when the map shows everything; a target sighting names the
/// frontiers in its direction; objects seen beyond the depth range are listed per frontier, and
/// the filled prompt carries both.
#[test]
fn detector_notes_say_what_the_map_cannot_show() {
    use gsnav_core::policy::FrontierFacts;
    let f = |id: usize, sightings: u32, beyond: &[&str]| FrontierFacts {
        frontier_id: id,
        target_sightings: sightings,
        categories_beyond: beyond.iter().map(|c| ((*c).to_string(), 1)).collect(),
        ..FrontierFacts::default()
    };
    assert_eq!(PromptTemplate::detector_notes("toilet", &[f(1, 0, &[]), f(2, 0, &[])]), "");
    let notes = PromptTemplate::detector_notes("toilet", &[f(1, 0, &["bed"]), f(2, 1, &["sink", "cabinet"]), f(3, 2, &[])]);
    assert!(notes.contains("a possible toilet") && notes.contains("frontier(s) 2, 3."), "{notes}");
    assert!(notes.contains("frontier 1: bed; frontier 2: sink, cabinet."), "{notes}");
    let planner_t = PromptTemplate::load_named(&default_prompt_dir(), PLANNER_V1, PromptKind::Planner).unwrap();
    let text = planner_t.fill_planner("toilet", &[1, 2, 3], "Image 1: the composite image X.", &notes, "PURPLE").unwrap();
    assert!(text.contains("frontier 2: sink, cabinet") && text.contains("frontier(s) 2, 3"), "{text}");
}

#[test]
fn shipped_prompts_load_fill_and_match_the_schemas() {
    let dir = default_prompt_dir();
    for name in [PLANNER_V1, PLANNER_V2, PLANNER_V3, PLANNER_V3_NO_COT] {
        let planner_t = PromptTemplate::load_named(&dir, name, PromptKind::Planner).unwrap();
        let mut used = planner_t.used_placeholders();
        used.sort_unstable();
        let mut expected = vec!["detector_notes", "frontier_ids", "image_list", "n_frontiers", "target"];
        if name == PLANNER_V3 || name == PLANNER_V3_NO_COT {
            expected.push("unobserved");
        }
        assert_eq!(used, expected, "{name}");
        let text = planner_t
            .fill_planner(
                "potted plant",
                &[2, 5, 7],
                "Image 1: the composite image X.",
                "Detector note: a possible potted plant was detected too far away to place.",
                "PURPLE",
            )
            .unwrap();
        for needle in [
            "potted plant",
            "2, 5, 7",
            "3 candidate frontiers",
            "Image 1: the composite image X.",
            "Detector note: a possible potted plant",
            "RED DOT",
            "PURPLE",
            "BLUE",
        ] {
            assert!(text.contains(needle), "planner prompt lacks {needle:?}");
        }
        assert!(!text.contains("{target}") && !text.starts_with('%') && !text.contains("\n%"));
        let schema = planner_answer_schema();
        for key in schema["properties"].as_object().unwrap().keys() {
            assert!(text.contains(&format!("\"{key}\"")), "the planner prompt's JSON spec lacks {key}");
        }
        for key in schema["properties"]["frontiers"]["items"]["properties"].as_object().unwrap().keys() {
            assert!(text.contains(&format!("\"{key}\"")), "the planner prompt's JSON spec lacks {key}");
        }
        // Version 2 adds the BEV's legend for the rays gsnav draws.
        assert_eq!(name != PLANNER_V1, text.contains("ORANGE ray") && text.contains("TEAL ray"), "{name}");
        // The no-CoT ablation keeps the input description and drops the reasoning steps.
        assert_eq!(name == PLANNER_V3_NO_COT, !text.contains("Step 1") && !text.contains("Scoring guide"), "{name}");
    }
    let cot = PromptTemplate::load_named(&dir, PLANNER_V3, PromptKind::Planner).unwrap().fill_planner("bed", &[1, 2], "Image 1.", "", "PURPLE").unwrap();
    let no_cot =
        PromptTemplate::load_named(&dir, PLANNER_V3_NO_COT, PromptKind::Planner).unwrap().fill_planner("bed", &[1, 2], "Image 1.", "", "PURPLE").unwrap();
    let input = |t: &str| t[..t.find("\n## Reasoning steps").or_else(|| t.find("\n## Task")).unwrap()].to_owned();
    assert_eq!(input(&cot), input(&no_cot), "the same input description");

    for name in [VERIFIER_V1, VERIFIER_V2] {
        let verifier_t = PromptTemplate::load_named(&dir, name, PromptKind::Verifier).unwrap();
        // Version 2 names the unobserved colour it is given; version 1 always says purple.
        let text = verifier_t.fill_verifier("chair", "chair 0.62", 5, 5, &["forward", "turn_left"], "WHITE").unwrap();
        assert_eq!(name == VERIFIER_V2, text.contains("WHITE pixels"), "{name}");
        assert!(text.contains("decision 5 of at most 5") && text.contains("forward, turn_left"));
        let schema = verifier_answer_schema();
        for token in schema["properties"]["action"]["enum"].as_array().unwrap() {
            let token = token.as_str().unwrap();
            assert!(text.contains(token), "the verifier prompt lacks action {token}");
            assert!(VerifierAction::from_token(token).is_some());
        }
        for key in schema["properties"].as_object().unwrap().keys() {
            assert!(text.contains(&format!("\"{key}\"")), "the verifier prompt's JSON spec lacks {key}");
        }
    }
}

// ---------------------------------------------------------------- the HTTP detector

mod http_detector {
    use super::{Mock, Reply};
    use base64::Engine;
    use gsnav_core::detect::{DetectError, Detector, DetectorInput, HttpDetector};
    use serde_json::json;
    use std::time::Duration;

    fn image() -> Vec<[u8; 3]> {
        (0..40 * 30).map(|i| [(i % 251) as u8, 7, 200]).collect()
    }

    #[test]
    fn request_carries_the_image_and_targets_and_answers_are_mapped_and_clamped() {
        let answer = json!({"detections": [
            {"label": "couch", "score": 0.9, "bbox": [5.0, 4.0, 60.0, 20.0]},
            {"category": "chair", "score": 0.4, "bbox": [1.0, 1.0, 3.0, 3.0]},
            {"category": "dog", "score": 0.8, "bbox": [1.0, 1.0, 9.0, 9.0]}
        ]});
        let mock = Mock::serve(vec![Reply::status(200, &answer.to_string())]);
        let det = HttpDetector::new(&format!("{}/detect", mock.base), Duration::from_secs(5)).unwrap();
        let rgb = image();
        let input = DetectorInput { width: 40, height: 30, rgb: &rgb, semantic: None };
        let dets = det.request(&input, &["sofa".to_string(), "chair".to_string()]).unwrap();
        let rec = mock.finish();
        assert_eq!(rec.len(), 1);
        assert!(rec[0].request_line.starts_with("POST /detect "));
        let body = rec[0].json();
        assert_eq!((body["width"].as_u64(), body["height"].as_u64()), (Some(40), Some(30)));
        assert_eq!(body["targets"], json!(["sofa", "chair"]));
        // The image is a PNG data URL of the observation, pixel for pixel.
        let url = body["image"].as_str().unwrap();
        let b64 = url.strip_prefix("data:image/png;base64,").expect("a PNG data URL");
        let png = base64::engine::general_purpose::STANDARD.decode(b64).unwrap();
        let mut reader = png::Decoder::new(std::io::Cursor::new(png)).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (40, 30));
        assert_eq!(&buf[..3], &rgb[0]);
        assert_eq!(&buf[3 * 41..3 * 42], &rgb[41]);
        // couch -> sofa, box clamped to the image; the dog is not a target.
        assert_eq!(dets.len(), 2);
        assert_eq!(dets[0].category, "sofa");
        assert_eq!(dets[0].bbox, [5, 4, 40, 20]);
        assert_eq!(dets[0].pixels, 35 * 16);
        assert_eq!(dets[1].category, "chair");
    }

    #[test]
    fn failures_are_typed_errors_and_the_detector_reports_nothing() {
        let rgb = image();
        let input = DetectorInput { width: 40, height: 30, rgb: &rgb, semantic: None };
        let t = vec!["chair".to_string()];
        let mock = Mock::serve(vec![
            Reply::status(500, "boom"),
            Reply::status(200, "not json"),
            Reply::status(200, &json!({"detections": [{"category": "chair", "score": 1.5, "bbox": [0, 0, 5, 5]}]}).to_string()),
            Reply::status(200, &json!({"detections": [{"category": "chair", "score": 0.5, "bbox": [9, 0, 5, 5]}]}).to_string()),
            Reply::status(200, "{}").delayed(Duration::from_millis(1500)),
        ]);
        let mut det = HttpDetector::new(&format!("{}/d", mock.base), Duration::from_millis(300)).unwrap();
        assert!(matches!(det.request(&input, &t), Err(DetectError::HttpStatus { status: 500, .. })));
        assert!(matches!(det.request(&input, &t), Err(DetectError::Malformed { .. })));
        let e = det.request(&input, &t).unwrap_err();
        assert!(e.to_string().contains("1.5"), "{e}");
        let e = det.request(&input, &t).unwrap_err();
        assert!(e.to_string().contains("box"), "{e}");
        // Through the trait: a timeout gives no detections and keeps the error.
        assert!(det.detect(&input, &t).is_empty());
        assert!(det.last_error.as_deref().is_some_and(|e| e.contains("failed")), "{:?}", det.last_error);
        // The navigator takes it once (a `DetectorFailed` event).
        assert!(det.take_error().is_some_and(|e| e.contains("failed")));
        assert_eq!(det.take_error(), None);
        mock.finish();
        if !cfg!(feature = "tls") {
            assert!(matches!(HttpDetector::new("https://example.com/d", Duration::from_secs(1)), Err(DetectError::TlsUnavailable { .. })));
        }
    }
}

// ---------------------------------------------------------------- the VLM inside the episode loop

/// The navigator with a VLM planner in a simulated house: the first planning step sends the
/// filled planner prompt (target, offered ids) and the composite image X as a PNG data URL; the
/// answer's choice becomes the frontier goal; the key appears in no event.
#[test]
fn navigator_sends_the_composite_and_prompt_to_the_vlm_and_follows_its_choice() {
    use gsnav_core::detect::{ErrorModel, SemanticDetector};
    use gsnav_core::navigator::{Goal, NavEvent, Navigator, NavigatorConfig};
    use gsnav_sim::{Action, Env};
    use std::collections::HashMap;

    let common::HouseEpisode { mut env, episode, categories, .. } = common::house_episode(1, "bed", 160, 120);
    // The loop is deterministic: a first run with the nearest planner shows which frontiers
    // the first planning step offers; the VLM's scripted answer picks the last of them.
    let start = episode.start_state();
    let run_until_planned = |planner: Box<dyn Planner>, env: &mut Env, unobserved_colour: Option<[u8; 3]>| -> (Navigator, Vec<NavEvent>) {
        let annotation = gsnav_core::annotate::AnnotationConfig { unobserved_colour, ..Default::default() };
        let config = NavigatorConfig { active_perception: false, annotation, ..NavigatorConfig::default() };
        let mut nav =
            Navigator::new(config, "bed", planner, Box::new(SemanticDetector::new(HashMap::new(), ErrorModel::default())), categories.clone()).unwrap();
        let mut obs = env.reset_to(start).unwrap();
        let mut events = Vec::new();
        for _ in 0..14 {
            let nav_obs = common::nav_observation(&obs);
            let a = nav.step(&nav_obs, &mut events).unwrap();
            if events.iter().any(|e| matches!(e, NavEvent::Planned { .. } | NavEvent::PlannerFailed { .. })) {
                break;
            }
            obs = env.step(if a == gsnav_core::local_planner::Action::Forward { Action::MoveForward } else { Action::TurnLeft }).unwrap();
        }
        (nav, events)
    };
    let purple = Some(gsnav_core::annotate::PURPLE);
    let (_, probe_events) = run_until_planned(Box::new(gsnav_core::policy::baselines::NearestPlanner), &mut env, purple);
    let offered: Vec<usize> = probe_events
        .iter()
        .find_map(|e| if let NavEvent::Planned { frontiers, .. } = e { Some(frontiers.iter().map(|f| f.0).collect()) } else { None })
        .expect("a planning step within 14 steps");
    let pick = *offered.last().unwrap();
    let mock = Mock::serve((0..4).map(|_| Reply::content(&answer_json(pick as i64))).collect());
    let (nav, events) = run_until_planned(Box::new(planner(config_for_loop(&mock))), &mut env, purple);
    let rec = mock.finish();
    assert!(!rec.is_empty(), "the VLM was asked");
    let body = rec[0].json();
    let content = body["messages"].as_array().unwrap().iter().flat_map(|m| m["content"].as_array().cloned().unwrap_or_default()).collect::<Vec<_>>();
    let text: String = content.iter().filter_map(|c| c["text"].as_str()).collect();
    let images: Vec<&str> = content.iter().filter_map(|c| c["image_url"]["url"].as_str()).collect();
    assert!(text.contains("bed"), "the prompt names the target");
    let (ids, answer) = events
        .iter()
        .find_map(|e| {
            if let NavEvent::Planned { frontiers, answer, .. } = e { Some((frontiers.iter().map(|f| f.0).collect::<Vec<_>>(), answer.clone())) } else { None }
        })
        .expect("a planning decision");
    let id_list = ids.iter().map(ToString::to_string).collect::<Vec<_>>().join(", ");
    assert!(text.contains(&id_list), "the prompt lists the offered ids {id_list}");
    assert_eq!(images.len(), 1, "one composite image X");
    let png = base64::engine::general_purpose::STANDARD.decode(images[0].strip_prefix("data:image/png;base64,").expect("a PNG data URL")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    // The composite in the events is the image that was sent.
    let composite =
        events.iter().find_map(|e| if let NavEvent::Composite { image, prompt, .. } = e { Some((image.clone(), prompt.clone())) } else { None }).unwrap();
    assert_eq!(png, gsnav_core::annotate::encode_png(&composite.0));
    assert!(text.contains(composite.1.trim()));
    assert_eq!(ids, offered, "the same frontiers as the probe run");
    assert_eq!(answer.chosen_frontier, Some(pick));
    assert!(answer.planner.starts_with("vlm:"), "{}", answer.planner);
    assert!(matches!(nav.goal(), Some(Goal::Frontier { id, .. }) if id == pick), "{:?}", nav.goal());
    assert!(!format!("{events:?}").contains(KEY), "the key never reaches an event");
    // The prompt names the colour the FPVs' unobserved pixels are painted in.
    assert!(text.contains("PURPLE pixels are space the robot has not observed yet"), "{text}");
    let mock = Mock::serve((0..4).map(|_| Reply::content(&answer_json(pick as i64))).collect());
    let (_, events) = run_until_planned(Box::new(planner(config_for_loop(&mock))), &mut env, Some(gsnav_core::annotate::BLACK));
    let body = mock.finish()[0].json();
    let text: String = body["messages"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|m| m["content"].as_array().cloned().unwrap_or_default())
        .filter_map(|c| c["text"].as_str().map(str::to_owned))
        .collect();
    assert!(text.contains("BLACK pixels are space the robot has not observed yet") && text.contains("is BLACK (unexplored)"), "{text}");
    assert!(!text.contains("PURPLE pixels") && !text.to_lowercase().contains("purple area"), "{text}");
    assert!(text.contains("PURPLE TRIANGLE"), "the agent marker stays purple");
    assert!(events.iter().any(|e| matches!(e, NavEvent::Planned { .. })));
}

/// The planning seam reproduces a VLM planning step (the planner against the loopback mock):
/// the map rebuilt from the recorded deltas and the recorded `PlanningInputs` give the same
/// frontier views, composite X and prompt, the composite is the PNG the VLM was sent, and a
/// navigator resumed from the memory snapshot repeats the whole step (the same events, the
/// mock answering the same way).
#[test]
fn the_seam_reproduces_a_vlm_planning_step() {
    use gsnav_core::detect::{ErrorModel, SemanticDetector};
    use gsnav_core::navigator::seam::{self, SeamOptions};
    use gsnav_core::navigator::{NavEvent, Navigator, NavigatorConfig};
    use gsnav_sim::Action;
    use std::collections::HashMap;

    let common::HouseEpisode { mut env, episode, categories, .. } = common::house_episode(1, "bed", 160, 120);
    let config = NavigatorConfig { active_perception: false, ..NavigatorConfig::default() };
    let navigator = |mock: &Mock| {
        Navigator::new(
            config.clone(),
            "bed",
            Box::new(planner(config_for_loop(mock))),
            Box::new(SemanticDetector::new(HashMap::new(), ErrorModel::default())),
            categories.clone(),
        )
        .unwrap()
    };
    // Every answer names frontier 1, which every planning step offers.
    let mock = Mock::serve((0..8).map(|_| Reply::content(&answer_json(1))).collect());
    let mut nav = navigator(&mock);
    let mut obs = env.reset_to(episode.start_state()).unwrap();
    let mut map = gsnav_renderer::GaussianSet::with_sh_degree(0);
    let mut step_events = Vec::new();
    for _ in 0..20 {
        let mut events = Vec::new();
        let a = nav.step(&common::nav_observation(&obs), &mut events).unwrap();
        for e in &events {
            if let NavEvent::MapUpdated { delta, .. } = e {
                delta.apply(&mut map).unwrap();
            }
        }
        if events.iter().any(|e| matches!(e, NavEvent::Planned { .. })) {
            step_events = events;
            break;
        }
        obs = env.step(if a == gsnav_core::local_planner::Action::Forward { Action::MoveForward } else { Action::TurnLeft }).unwrap();
    }
    let sent = mock.finish();
    assert_eq!(sent.len(), 1, "one planning step, one request");
    let find = |f: &dyn Fn(&NavEvent) -> bool| step_events.iter().find(|e| f(e)).cloned().expect("the planning step's event");
    let NavEvent::PlanningInputs { inputs, .. } = find(&|e| matches!(e, NavEvent::PlanningInputs { .. })) else { unreachable!() };
    let NavEvent::FrontierViews { views, .. } = find(&|e| matches!(e, NavEvent::FrontierViews { .. })) else { unreachable!() };
    let NavEvent::Composite { image, prompt, .. } = find(&|e| matches!(e, NavEvent::Composite { .. })) else { unreachable!() };
    let out = seam::plan_step(&map, &inputs, SeamOptions { render_views: true, images: true }).unwrap();
    assert_eq!(out.views.views, views, "the frontier views");
    assert_eq!(out.composite.as_ref(), Some(&image), "composite X");
    assert_eq!(out.prompt, prompt, "the prompt");
    assert!(inputs.settings.planner_prompt.is_some(), "the template in force is in the inputs");
    let body = sent[0].json();
    let content = body["messages"].as_array().unwrap().iter().flat_map(|m| m["content"].as_array().cloned().unwrap_or_default()).collect::<Vec<_>>();
    let url = content.iter().find_map(|c| c["image_url"]["url"].as_str()).unwrap();
    let png = base64::engine::general_purpose::STANDARD.decode(url.strip_prefix("data:image/png;base64,").unwrap()).unwrap();
    assert_eq!(png, gsnav_core::annotate::encode_png(out.composite.as_ref().unwrap()), "the PNG sent is the seam's composite");
    assert_eq!(out.query.images[0].bytes, png);
    assert!(content.iter().filter_map(|c| c["text"].as_str()).collect::<String>().contains(out.prompt.trim()));
    // The whole step again, from the map and the memory snapshot.
    let NavEvent::MemorySnapshot { memory, .. } = find(&|e| matches!(e, NavEvent::MemorySnapshot { .. })) else { unreachable!() };
    let NavEvent::Observed { world_from_camera, .. } = find(&|e| matches!(e, NavEvent::Observed { .. })) else { unreachable!() };
    let mock = Mock::serve(vec![Reply::content(&answer_json(1))]);
    let mut again = navigator(&mock).resumed(map, *memory);
    let mut replayed = Vec::new();
    assert!(again.replan(&world_from_camera, &mut replayed).unwrap());
    mock.finish();
    let first = step_events.iter().position(|e| matches!(e, NavEvent::MemorySnapshot { .. })).unwrap();
    let last = step_events.iter().position(|e| matches!(e, NavEvent::Planned { .. })).unwrap();
    assert_eq!(replayed, step_events[first..=last].to_vec(), "the replayed step's events");
}

fn config_for_loop(mock: &Mock) -> VlmConfig {
    let mut c = config(mock);
    c.on_invalid_choice = InvalidChoicePolicy::Error;
    c
}

/// `planner_prompt` picks the VLM planner's template in `prompt_dir`: an older version loads
/// (to reproduce runs made with it), a missing file is an error naming it, an empty name is a
/// config error.
#[test]
fn the_planner_template_is_a_config_value() {
    use gsnav_core::detect::{ErrorModel, SemanticDetector};
    use gsnav_core::navigator::{Navigator, NavigatorConfig};
    use std::collections::HashMap;
    let mock = Mock::serve(Vec::new());
    let nav = |planner_prompt: &str| {
        let nav_config = NavigatorConfig { planner_prompt: planner_prompt.into(), ..NavigatorConfig::default() };
        Navigator::new(
            nav_config,
            "bed",
            Box::new(planner(config(&mock))),
            Box::new(SemanticDetector::new(HashMap::new(), ErrorModel::default())),
            HashMap::new(),
        )
        .map(|_| ())
        .map_err(|e| e.to_string())
    };
    assert_eq!(nav(PLANNER_V2), Ok(()));
    assert_eq!(nav(PLANNER_V3), Ok(()));
    let err = nav("planner_v9.txt").unwrap_err();
    assert!(err.contains("planner_v9.txt"), "{err}");
    let err = nav(" ").unwrap_err();
    assert!(err.contains("planner_prompt"), "{err}");
    assert_eq!(NavigatorConfig::default().planner_prompt, PLANNER_V3);
    assert_eq!(NavigatorConfig::default().verifier_prompt, VERIFIER_V2);
    mock.finish();
}

/// A remote detector that fails inside the episode loop: every failed frame is a
/// `DetectorFailed` event (its URL shown without the query that may carry a key), a good answer
/// resets the count, and after `DETECTOR_FAILURES_IN_A_ROW_MAX` failures in a row the episode
/// ends with an error that says so, instead of searching blind.
#[test]
fn a_failing_http_detector_is_recorded_and_ends_the_episode_after_ten_frames_in_a_row() {
    use gsnav_core::detect::{HttpDetector, shown_url};
    use gsnav_core::navigator::{DETECTOR_FAILURES_IN_A_ROW_MAX, NavEvent, Navigator, NavigatorConfig};
    assert_eq!(shown_url("https://user:pw@example.com:8443/v1/detect?key=abc&x=1"), "https://example.com:8443/v1/detect?<redacted>");
    assert_eq!(shown_url("http://localhost:9000/detect"), "http://localhost:9000/detect");
    let common::HouseEpisode { mut env, episode, categories, .. } = common::house_episode(1, "chair", 160, 120);
    let n = DETECTOR_FAILURES_IN_A_ROW_MAX as usize;
    let mut replies = vec![Reply::status(200, "not json"), Reply::status(500, "boom"), Reply::status(200, "{\"detections\": []}")];
    replies.extend((0..n).map(|_| Reply::status(200, "[1, 2")));
    let mock = Mock::serve(replies);
    let detector = HttpDetector::new(&format!("{}/detect?key=SECRET", mock.base), Duration::from_secs(5)).unwrap();
    let mut nav =
        Navigator::new(NavigatorConfig::default(), "chair", Box::new(gsnav_core::policy::baselines::NearestPlanner), Box::new(detector), categories).unwrap();
    let mut obs = env.reset_to(episode.start_state()).unwrap();
    let mut error = None;
    let mut events = Vec::new();
    for step in 1..=2 * n as u32 {
        match nav.step(&common::nav_observation(&obs), &mut events) {
            Ok(a) => obs = env.step(common::sim_action(a)).unwrap(),
            Err(e) => {
                error = Some((step, e.to_string()));
                break;
            }
        }
    }
    let recorded = mock.finish();
    assert_eq!(recorded.len(), 3 + n, "one request per frame");
    let (step, message) = error.expect("the episode ends");
    assert_eq!(step as usize, 3 + n, "{message}");
    assert!(message.contains(&format!("{n} frames in a row")), "{message}");
    let failed: Vec<u32> = events.iter().filter_map(|e| if let NavEvent::DetectorFailed { step, .. } = e { Some(*step) } else { None }).collect();
    let expected: Vec<u32> = [1, 2].into_iter().chain(4..3 + n as u32).collect();
    assert_eq!(failed, expected, "every failure but the last is an event; frame 3 answered");
    let shown = format!("{events:?} {message}");
    assert!(shown.contains("/detect?<redacted>") && !shown.contains("SECRET"), "the query never reaches an event or the error");
}

/// The action-decision VLM as the paper feeds it: the first decision gets the camera image the
/// detector flagged the candidate in, with the detector's box outlined and its coordinates in
/// that image's pixels; after a view change the next decision gets a render from the map at
/// the moved viewpoint, the candidate's centre marked by the red dot; the answers drive the
/// cycle (forward, then confirm) and the key, echoed in the answers, reaches no step.
#[test]
fn the_vlm_verifier_sees_the_camera_image_first_then_renders() {
    use gsnav_core::detect::Detection;
    use gsnav_core::policy::prompts::{PromptKind, PromptTemplate};
    use gsnav_core::verify::{BOX_GREEN, CameraView, VerifyConfig, VlmVerifier, verify_candidate_seen};
    use gsnav_renderer::GaussianSet;
    use nalgebra::{Point3, Vector3};
    // A red box of splats 2 m ahead on a grey floor.
    let mut map = GaussianSet::with_sh_degree(0);
    for ix in 0..30 {
        for iz in 0..30 {
            map.push_rgb([-1.2 + 0.08 * ix as f32, 0.0, -3.2 + 0.08 * iz as f32], [1.0, 0.0, 0.0, 0.0], [0.05f32.ln(); 3], 4.0, [0.5, 0.5, 0.5]);
        }
    }
    for iy in 0..10 {
        for ix in 0..6 {
            map.push_rgb([-0.2 + 0.08 * ix as f32, 0.05 + 0.08 * iy as f32, -2.0], [1.0, 0.0, 0.0, 0.0], [0.05f32.ln(); 3], 4.0, [0.9, 0.1, 0.1]);
        }
    }
    let start = gsnav_renderer::camera::look_at(&Point3::new(0.0, 0.88, 0.0), &Point3::new(0.0, 0.45, -2.0), &Vector3::y()).unwrap();
    let (w, h) = (64u32, 48u32);
    let camera_rgb: Vec<[u8; 3]> = (0..w * h).map(|p| [(p % w * 4) as u8, (p / w * 5) as u8, 77]).collect();
    let detection = Detection { category: "chair".into(), score: 0.8, bbox: [20, 10, 44, 40], pixels: 24 * 30, instance_id: None };
    // The answers echo the key (as a misbehaving server might): it reaches no step.
    let answer = |action: &str| json!({"observation": "a red box", "reasoning": format!("see {KEY}"), "action": action, "confidence": 0.9}).to_string();
    let mock = Mock::serve(vec![Reply::content(&answer("forward")), Reply::content(&answer("confirm"))]);
    let template = PromptTemplate::load_named(&default_prompt_dir(), VERIFIER_V2, PromptKind::Verifier).unwrap();
    let mut verifier = VlmVerifier { client: planner(config(&mock)), template, annotation: gsnav_core::annotate::AnnotationConfig::default() };
    let cfg = VerifyConfig::default();
    let camera = CameraView { width: w, height: h, rgb: &camera_rgb };
    let r = verify_candidate_seen(&map, &start, &Point3::new(0.0, 0.45, -2.0), &detection, "chair", &Vector3::y(), Some(camera), &mut verifier, &cfg).unwrap();
    let rec = mock.finish();
    assert_eq!(rec.len(), 2, "two decisions");
    assert!(r.confirmed && r.steps.len() == 2, "{:?}", r.steps.iter().map(|s| s.answer.action).collect::<Vec<_>>());
    let sent = |i: usize| -> (String, (u32, u32, Vec<u8>)) {
        let body = rec[i].json();
        let content: Vec<Value> = body["messages"].as_array().unwrap().iter().flat_map(|m| m["content"].as_array().cloned().unwrap_or_default()).collect();
        let text: String = content.iter().filter_map(|c| c["text"].as_str()).collect();
        let url = content.iter().find_map(|c| c["image_url"]["url"].as_str()).unwrap().to_owned();
        let png = base64::engine::general_purpose::STANDARD.decode(url.strip_prefix("data:image/png;base64,").unwrap()).unwrap();
        let mut reader = png::Decoder::new(std::io::Cursor::new(png)).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        (text, (info.width, info.height, buf))
    };
    let (text, (iw, ih, pixels)) = sent(0);
    assert_eq!((iw, ih), (w, h), "the camera image first");
    let px = |x: u32, y: u32| pixels[(3 * (y * w + x)) as usize..(3 * (y * w + x) + 3) as usize].to_vec();
    assert_eq!(px(5, 5), camera_rgb[(5 * w + 5) as usize].to_vec(), "outside the box: the camera's pixels");
    assert_eq!(px(32, 25), camera_rgb[(25 * w + 32) as usize].to_vec(), "inside the box: the camera's pixels");
    assert_eq!(px(20, 10), BOX_GREEN.to_vec(), "the box's corner is outlined");
    assert_eq!(px(43, 39), BOX_GREEN.to_vec(), "and its far corner");
    assert!(text.contains("outlined in green") && text.contains("box x 20-44, y 10-40 of its 64x48 pixels"), "{text}");
    assert!(text.contains("decision 1 of at most 5"), "{text}");
    let (text, (iw, ih, _)) = sent(1);
    assert_eq!((iw, ih), (cfg.width, cfg.height), "then a render from the map");
    assert!(text.contains("its centre is the red dot in the image") && !text.contains("outlined"), "{text}");
    assert!(text.contains("Actions taken so far: forward"), "{text}");
    assert!(!format!("{:?}", r.steps).contains(KEY));
}

/// With the `tls` feature (on in the `gsnav` binary and the test build), an HTTPS endpoint is
/// spoken to over TLS: against a plain-HTTP server the handshake fails with a transport error
/// naming the URL (not "built without tls"), and the key is not in it.
#[cfg(feature = "tls")]
#[test]
fn https_endpoints_go_through_tls() {
    // A server that answers every connection in plain HTTP, whatever it was sent.
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let server = std::thread::spawn(move || {
        listener.set_nonblocking(false).unwrap();
        let mut served = 0;
        while served < 3 {
            let Ok((mut stream, _)) = listener.accept() else { break };
            let mut buf = [0u8; 512];
            let _ = stream.read(&mut buf);
            let _ = stream.write_all(b"HTTP/1.1 200 OK\r\ncontent-length: 0\r\n\r\n");
            served += 1;
        }
    });
    let mock = Mock::serve(Vec::new());
    let mut c = config(&mock);
    mock.finish();
    c.base_url = format!("https://{addr}/v1");
    let err = planner(c).choose(&query()).unwrap_err();
    drop(server);
    assert!(matches!(err, PlannerError::Transport { .. }), "{err}");
    let text = err.to_string();
    assert!(text.contains("https://127.0.0.1") && !text.contains(KEY), "{text}");
}

// ---------------------------------------------------------------- built-in prompts, template names, URL credentials, Ollama

/// The shipped templates are built in, the same text as the files of `core/prompts/`: without
/// `prompt_dir` the navigator uses them; a `prompt_dir` overrides them (its file is read, so an
/// edited copy or a new name works, and a file it lacks is an error naming the path, not a
/// quiet fallback); a name that is not shipped, without `prompt_dir`, says to set it.
#[test]
fn shipped_prompts_are_built_in_and_prompt_dir_overrides_them() {
    use gsnav_core::detect::{ErrorModel, SemanticDetector};
    use gsnav_core::navigator::{Navigator, NavigatorConfig};
    use gsnav_core::policy::PromptError;
    use gsnav_core::policy::prompts::SHIPPED;
    use std::collections::HashMap;
    let names: Vec<&str> = SHIPPED.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, [PLANNER_V1, PLANNER_V2, PLANNER_V3, PLANNER_V3_NO_COT, VERIFIER_V1, VERIFIER_V2]);
    let shipped_dir = default_prompt_dir();
    for (name, text) in SHIPPED {
        assert_eq!(text, std::fs::read_to_string(shipped_dir.join(name)).unwrap(), "{name}");
        let kind = if name.starts_with("planner") { PromptKind::Planner } else { PromptKind::Verifier };
        let built_in = PromptTemplate::load_configured(None, name, kind).unwrap();
        let from_file = PromptTemplate::load_configured(Some(shipped_dir.as_path()), name, kind).unwrap();
        assert_eq!(built_in.text(), from_file.text(), "{name}");
    }
    let dir = std::env::temp_dir().join(format!("gsnav-prompt-override-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join(PLANNER_V3), "% edited\nEDITED: find a {target} among {frontier_ids}.").unwrap();
    std::fs::write(dir.join("my_planner.txt"), "MINE: {target} {frontier_ids}").unwrap();
    let t = PromptTemplate::load_configured(Some(dir.as_path()), PLANNER_V3, PromptKind::Planner).unwrap();
    assert_eq!(t.text(), "EDITED: find a {target} among {frontier_ids}.");
    let err = PromptTemplate::load_configured(Some(dir.as_path()), VERIFIER_V2, PromptKind::Verifier).unwrap_err();
    assert!(matches!(err, PromptError::Io { .. }) && err.to_string().contains(&dir.join(VERIFIER_V2).display().to_string()), "{err}");
    let err = PromptTemplate::load_configured(None, "my_planner.txt", PromptKind::Planner).unwrap_err();
    assert!(matches!(err, PromptError::NotShipped { .. }), "{err}");
    assert!(err.to_string().contains("my_planner.txt") && err.to_string().contains("prompt_dir"), "{err}");
    // The navigator: None is the built-in set, a prompt_dir its own files.
    let mock = Mock::serve(Vec::new());
    let nav = |prompt_dir: Option<std::path::PathBuf>, planner_prompt: &str| {
        let nav_config = NavigatorConfig { prompt_dir, planner_prompt: planner_prompt.into(), ..NavigatorConfig::default() };
        Navigator::new(
            nav_config,
            "bed",
            Box::new(planner(config(&mock))),
            Box::new(SemanticDetector::new(HashMap::new(), ErrorModel::default())),
            HashMap::new(),
        )
        .map(|_| ())
        .map_err(|e| e.to_string())
    };
    assert_eq!(nav(None, PLANNER_V3), Ok(()));
    assert_eq!(nav(Some(dir.clone()), "my_planner.txt"), Ok(()));
    let err = nav(None, "my_planner.txt").unwrap_err();
    assert!(err.contains("my_planner.txt") && err.contains("prompt_dir"), "{err}");
    mock.finish();
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A template name resolves inside the prompt folder: `..`, `/` and absolute names are refused
/// when loading, even where the file exists and would load as a template (its text would be
/// sent to the VLM), and by the config check, naming the field.
#[test]
fn template_names_cannot_leave_the_prompt_folder() {
    use gsnav_core::navigator::NavigatorConfig;
    use gsnav_core::policy::PromptError;
    let root = std::env::temp_dir().join(format!("gsnav-prompt-escape-{}", std::process::id()));
    let dir = root.join("prompts");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(root.join("outside.txt"), "PRIVATE TEXT, NO PLACEHOLDERS").unwrap();
    let outside = root.join("outside.txt").display().to_string();
    for name in ["../outside.txt", outside.as_str(), "sub/../../outside.txt", "/etc/passwd", "../../../../etc/passwd"] {
        let err = PromptTemplate::load_configured(Some(dir.as_path()), name, PromptKind::Planner).unwrap_err();
        assert!(matches!(&err, PromptError::BadName { name: n } if n == name), "{name}: {err}");
        assert!(err.to_string().contains(name), "{err}");
        let err = PromptTemplate::load_named(&dir, name, PromptKind::Verifier).unwrap_err();
        assert!(matches!(err, PromptError::BadName { .. }), "{name}: {err}");
        assert!(matches!(PromptTemplate::load_configured(None, name, PromptKind::Planner), Err(PromptError::BadName { .. })), "{name}");
    }
    for (field, bad) in [
        ("planner_prompt", "../../../../etc/passwd"),
        ("verifier_prompt", "/etc/passwd"),
        ("planner_prompt", "sub/planner_v3.txt"),
        ("verifier_prompt", "verifier_v2"),
        ("planner_prompt", " "),
    ] {
        let mut c = NavigatorConfig::default();
        if field == "planner_prompt" {
            c.planner_prompt = bad.into();
        } else {
            c.verifier_prompt = bad.into();
        }
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains(field) && err.contains(&format!("{bad:?}")), "{err}");
    }
    NavigatorConfig::default().validate().unwrap();
    std::fs::remove_dir_all(&root).unwrap();
}

/// A base URL with credentials (`http://alice:s3cr3t@host/v1`, which the client sends as Basic
/// auth): the requests carry them, and no error (a 401 echoing the password, 5xx, a non-JSON
/// body, an unparseable answer, a timeout, a refused connection, HTTPS), no answer and no `Debug`
/// of a planner or a config shows the password, as written or percent-decoded.
#[test]
fn url_credentials_never_appear_in_errors_answers_or_debug() {
    let echo = "bad credentials alice:s3cr3t (password s3cr3t) at http://alice:s3cr3t@gpu:8000/v1";
    let good = json!({"frontiers": [{"frontier_id": 2, "description": "s3cr3t", "score": 5}], "reasoning": "ok s3cr3t", "chosen_frontier": 2});
    let mock = Mock::serve(vec![
        Reply::status(401, echo),
        Reply::status(500, echo),
        Reply::status(500, echo),
        Reply::status(500, echo),
        Reply::status(200, &format!("not json {echo}")),
        Reply::content("I refuse: s3cr3t"),
        Reply::content(&good.to_string()),
        Reply::content("{\"action\": \"forward\"} s3cr3t"),
        Reply::status(401, "wrong password s3cr3t%21x / s3cr3t!x"),
        Reply::content(&answer_json(1)).delayed(Duration::from_millis(600)),
    ]);
    let host = mock.base.trim_start_matches("http://").to_owned();
    let shown = format!("{}/v1/chat/completions", mock.base);
    let mut c = config(&mock);
    c.base_url = format!("http://alice:s3cr3t@{host}/v1");
    let mut p = VlmPlanner::with_api_key(c.clone(), None).unwrap();
    let mut texts = vec![format!("{p:?}"), format!("{c:?}")];
    let mut errors = Vec::new();
    for _ in 0..4 {
        errors.push(p.choose(&query()).unwrap_err());
    }
    assert!(matches!(errors[0], PlannerError::HttpStatus { status: 401, attempts: 1, .. }), "{:?}", errors[0]);
    assert!(matches!(errors[1], PlannerError::HttpStatus { status: 500, attempts: 3, .. }), "{:?}", errors[1]);
    assert!(matches!(errors[2], PlannerError::MalformedResponse { .. }), "{:?}", errors[2]);
    assert!(matches!(errors[3], PlannerError::Unparseable { .. }), "{:?}", errors[3]);
    let first = errors[0].to_string();
    assert!(first.contains(&shown) && first.contains("<redacted>"), "the error names the endpoint, the echo is redacted: {first}");
    let a = p.choose(&query()).unwrap();
    assert_eq!(a.chosen_frontier, Some(2));
    texts.extend([a.raw_text.clone(), a.reasoning.clone(), format!("{a:?}")]);
    texts.push(p.ask("decide", &[], None).unwrap().content);
    // The password percent-encoded in the URL: neither form is shown.
    let mut c2 = c.clone();
    c2.base_url = format!("http://alice:s3cr3t%21x@{host}/v1");
    let mut p2 = VlmPlanner::with_api_key(c2.clone(), None).unwrap();
    texts.extend([format!("{p2:?}"), format!("{c2:?}")]);
    errors.push(p2.choose(&query()).unwrap_err());
    // A timeout.
    let mut c3 = c.clone();
    c3.timeout = Duration::from_millis(150);
    c3.retry.max_attempts = 1;
    errors.push(VlmPlanner::with_api_key(c3, None).unwrap().choose(&query()).unwrap_err());
    assert!(matches!(errors.last(), Some(PlannerError::Timeout { .. })), "{:?}", errors.last());
    let requests = mock.finish();
    // A refused connection, then HTTPS (refused at construction without `tls`, a failed
    // connection with it).
    let closed = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let mut c4 = c.clone();
    c4.base_url = format!("http://alice:s3cr3t@127.0.0.1:{closed}/v1");
    c4.retry.max_attempts = 1;
    errors.push(VlmPlanner::with_api_key(c4.clone(), None).unwrap().choose(&query()).unwrap_err());
    assert!(matches!(errors.last(), Some(PlannerError::Transport { .. })), "{:?}", errors.last());
    c4.base_url = format!("https://alice:s3cr3t@127.0.0.1:{closed}/v1");
    texts.push(format!("{c4:?}"));
    match VlmPlanner::with_api_key(c4, None) {
        Err(e) => errors.push(e),
        Ok(mut p4) => {
            texts.push(format!("{p4:?}"));
            errors.push(p4.choose(&query()).unwrap_err());
        }
    }
    // The requests did carry the credentials, so the redaction is doing the work.
    let b64 = base64::engine::general_purpose::STANDARD;
    let (plain, encoded) = (format!("Basic {}", b64.encode("alice:s3cr3t")), format!("Basic {}", b64.encode("alice:s3cr3t%21x")));
    let auth: Vec<Option<&str>> = requests.iter().map(|r| r.header("authorization")).collect();
    assert_eq!(auth.len(), 10);
    assert_eq!(auth.iter().filter(|h| **h == Some(plain.as_str())).count(), 9, "{auth:?}");
    assert_eq!(auth.iter().filter(|h| **h == Some(encoded.as_str())).count(), 1, "{auth:?}");
    for e in &errors {
        texts.push(format!("{e}"));
        texts.push(format!("{e:?}"));
    }
    for t in &texts {
        assert!(!t.contains("s3cr3t"), "the URL's password leaked into: {t}");
    }
}

/// The Ollama preset asks for structured output: `response_format` with the planner's JSON
/// schema, as the vLLM and Gemini presets do.
#[test]
fn ollama_preset_sends_the_json_schema() {
    let mock = Mock::serve(vec![Reply::content(&answer_json(2))]);
    let mut c = VlmPreset::Ollama.config();
    c.base_url = format!("{}/v1/", mock.base);
    let answer = VlmPlanner::with_api_key(c, None).unwrap().choose(&query()).unwrap();
    let requests = mock.finish();
    let body = requests[0].json();
    assert_eq!(requests[0].request_line, "POST /v1/chat/completions HTTP/1.1");
    assert_eq!(body["model"], "qwen2.5vl:7b");
    assert_eq!(body["response_format"]["type"], "json_schema");
    assert_eq!(body["response_format"]["json_schema"]["schema"], planner_answer_schema());
    assert_eq!(answer.chosen_frontier, Some(2));
}

/// The HTTP detector's URL credentials (user info, query) reach neither its `Debug` nor an
/// error, nor the excerpt of a reply that echoes them; the request carried them.
#[test]
fn http_detector_hides_url_credentials() {
    use gsnav_core::detect::{DetectError, Detector, DetectorInput, HttpDetector};
    let mock = Mock::serve(vec![Reply::status(401, "bad password s3cr3t for http://alice:s3cr3t@gpu/detect")]);
    let url = format!("http://alice:s3cr3t@{}/detect?key=K3Y", mock.base.trim_start_matches("http://"));
    let mut d = HttpDetector::new(&url, Duration::from_secs(5)).unwrap();
    let rgb = vec![[0u8; 3]; 16 * 16];
    let err = d.request(&DetectorInput { width: 16, height: 16, rgb: &rgb, semantic: None }, &[]).unwrap_err();
    assert!(matches!(err, DetectError::HttpStatus { status: 401, .. }), "{err}");
    // A wrong pixel count fails before any request.
    let short = DetectorInput { width: 16, height: 16, rgb: &rgb[..10], semantic: None };
    let malformed = d.request(&short, &[]).unwrap_err();
    assert!(matches!(malformed, DetectError::Malformed { .. }), "{malformed}");
    assert!(d.detect(&short, &[]).is_empty());
    let texts = [
        format!("{err}"),
        format!("{err:?}"),
        format!("{malformed}"),
        format!("{malformed:?}"),
        format!("{d:?}"),
        d.name(),
        d.take_error().unwrap_or_default(),
    ];
    let requests = mock.finish();
    assert_eq!(requests.len(), 1);
    let basic = format!("Basic {}", base64::engine::general_purpose::STANDARD.encode("alice:s3cr3t"));
    assert_eq!(requests[0].header("authorization"), Some(basic.as_str()));
    assert!(texts[4].contains("/detect?<redacted>") && texts[6].contains("pixel count"), "{texts:?}");
    for t in &texts {
        assert!(!t.contains("s3cr3t") && !t.contains("K3Y"), "leaked into: {t}");
    }
}
