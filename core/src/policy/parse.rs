//! Lenient parsing of VLM answers (REFERENCE.md section 5).
//!
//! Order: strip `<think>...</think>` and the GLM box tokens (`<|begin_of_box|>`,
//! `<|end_of_box|>`), then
//! 1. the whole remaining text as JSON,
//! 2. else the last balanced `{...}` that parses as JSON (string-aware brace matching, a trailing
//!    comma repaired) and reads as an answer,
//! 3. else a pattern: an explicit `chosen_frontier: <n>` / `final answer ... <n>`, else the last
//!    `Frontier <n>` mention.
//!
//! The parser never validates ids against the offered set: it reports what the text says
//! (negative numbers included) and the caller decides ([`super::vlm::InvalidChoicePolicy`]).

use serde_json::{Map, Value};

/// Which rule produced the answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ParseMethod {
    /// The whole text (after stripping wrappers) was a JSON object.
    Json,
    /// The last balanced `{...}` in the text.
    BalancedObject,
    /// A `chosen_frontier: n` / `Frontier n` pattern in prose.
    Pattern,
    /// Nothing usable in the text: the caller's fallback was taken.
    Fallback,
    /// Not parsed from text: an offline model decided.
    Offline,
}

/// One per-frontier entry as the text gave it (id not yet checked).
#[derive(Clone, Debug, PartialEq)]
pub struct RawFrontierObservation {
    pub frontier_id: i64,
    pub description: String,
    pub score: Option<f32>,
}

/// A planner answer as read from text, before the ids are checked against the offered set.
#[derive(Clone, Debug, PartialEq)]
pub struct ParsedAnswer {
    pub per_frontier: Vec<RawFrontierObservation>,
    pub reasoning: String,
    pub chosen: Option<i64>,
    pub confidence: Option<f32>,
    pub method: ParseMethod,
}

const BEGIN_BOX: &str = "<|begin_of_box|>";
const END_BOX: &str = "<|end_of_box|>";
const THINK_OPEN: &str = "<think>";
const THINK_CLOSE: &str = "</think>";

/// Splits a model's text into (answer, thoughts): `<think>...</think>` blocks go to thoughts
/// (an unterminated `<think>` takes the rest of the text; a `</think>` without an opening tag
/// takes everything before it, as servers that strip the opening tag send), and the GLM box
/// tokens are removed.
#[must_use]
pub fn strip_wrappers(text: &str) -> (String, String) {
    let text = text.replace(BEGIN_BOX, "").replace(END_BOX, "");
    let mut answer = String::new();
    let mut thoughts = String::new();
    let mut rest = text.as_str();
    // A close tag before any open tag: everything before it is thought.
    if let Some(close) = rest.find(THINK_CLOSE)
        && rest.find(THINK_OPEN).is_none_or(|open| open > close)
    {
        thoughts.push_str(&rest[..close]);
        rest = &rest[close + THINK_CLOSE.len()..];
    }
    while let Some(open) = rest.find(THINK_OPEN) {
        answer.push_str(&rest[..open]);
        let inner = &rest[open + THINK_OPEN.len()..];
        if let Some(close) = inner.find(THINK_CLOSE) {
            push_line(&mut thoughts, &inner[..close]);
            rest = &inner[close + THINK_CLOSE.len()..];
        } else {
            push_line(&mut thoughts, inner);
            rest = "";
        }
    }
    answer.push_str(rest);
    (answer.trim().to_owned(), thoughts.trim().to_owned())
}

fn push_line(out: &mut String, text: &str) {
    if !out.is_empty() {
        out.push('\n');
    }
    out.push_str(text.trim());
}

/// Parses a planner answer leniently; `None` when the text names no frontier at all.
///
/// The answer part (outside `<think>`) is tried first, then the thoughts.
#[must_use]
pub fn parse_planner_answer(text: &str) -> Option<ParsedAnswer> {
    let (answer, thoughts) = strip_wrappers(text);
    let mut parsed = parse_section(&answer).or_else(|| parse_section(&thoughts))?;
    if parsed.reasoning.trim().is_empty() {
        parsed.reasoning.clone_from(&thoughts);
    }
    Some(parsed)
}

/// The whole text as JSON, else the last balanced `{...}` in it (trailing commas repaired) that
/// `read` accepts.
fn parse_json_like<T>(text: &str, read: impl Fn(&Value, ParseMethod) -> Option<T>) -> Option<T> {
    if let Ok(value) = serde_json::from_str::<Value>(text)
        && let Some(parsed) = read(&value, ParseMethod::Json)
    {
        return Some(parsed);
    }
    balanced_objects(text).into_iter().rev().find_map(|span| {
        let candidate = &text[span.0..span.1];
        let value = serde_json::from_str::<Value>(candidate).ok().or_else(|| serde_json::from_str::<Value>(&remove_trailing_commas(candidate)).ok())?;
        read(&value, ParseMethod::BalancedObject)
    })
}

fn parse_section(text: &str) -> Option<ParsedAnswer> {
    let text = text.trim();
    if text.is_empty() {
        return None;
    }
    if let Some(parsed) = parse_json_like(text, answer_from_json) {
        return Some(parsed);
    }
    let chosen = chosen_from_prose(text)?;
    Some(ParsedAnswer { per_frontier: Vec::new(), reasoning: text.to_owned(), chosen: Some(chosen), confidence: None, method: ParseMethod::Pattern })
}

/// Byte spans of the top-level balanced `{...}` in `text`, in order. Braces inside JSON strings
/// (double quotes, with backslash escapes) do not count.
#[must_use]
pub fn balanced_objects(text: &str) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut depth = 0_usize;
    let mut start = 0;
    let mut in_string = false;
    let mut escaped = false;
    for (i, c) in text.char_indices() {
        if depth > 0 && in_string {
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
            }
            continue;
        }
        match c {
            '{' => {
                if depth == 0 {
                    start = i;
                }
                depth += 1;
            }
            '}' if depth > 0 => {
                depth -= 1;
                if depth == 0 {
                    spans.push((start, i + 1));
                }
            }
            '"' if depth > 0 => in_string = true,
            _ => {}
        }
    }
    spans
}

/// Drops commas that directly precede `}` or `]` (outside strings), a common model slip.
fn remove_trailing_commas(text: &str) -> String {
    let chars: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    let mut in_string = false;
    let mut escaped = false;
    for (i, &c) in chars.iter().enumerate() {
        if in_string {
            out.push(c);
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
            }
            continue;
        }
        if c == '"' {
            in_string = true;
        }
        if c == ',' {
            let next = chars[i + 1..].iter().find(|n| !n.is_whitespace());
            if matches!(next, Some('}' | ']')) {
                continue;
            }
        }
        out.push(c);
    }
    out
}

const CHOICE_KEYS: &[&str] =
    &["chosen_frontier", "chosen_frontier_id", "selected_frontier", "best_frontier", "next_frontier", "choice", "chosen", "frontier_id", "frontier", "answer"];
const LIST_KEYS: &[&str] = &["frontiers", "per_frontier", "frontier_analysis", "frontier_scores", "scores", "observations", "analysis"];
const ID_KEYS: &[&str] = &["frontier_id", "id", "frontier", "index"];
const DESCRIPTION_KEYS: &[&str] = &["description", "observation", "analysis", "reason", "reasoning", "notes"];
const SCORE_KEYS: &[&str] = &["score", "rating", "likelihood", "probability"];
const REASONING_KEYS: &[&str] = &["reasoning", "rationale", "explanation", "thought", "thoughts"];

/// Reads an answer from a JSON value; `None` when it names neither a choice nor any frontier.
fn answer_from_json(value: &Value, method: ParseMethod) -> Option<ParsedAnswer> {
    let object = value.as_object()?;
    let chosen = CHOICE_KEYS.iter().find_map(|k| object.get(*k).and_then(integer_of)).or_else(|| {
        // One level down, e.g. {"decision": {"chosen_frontier": 2}}.
        object.values().filter_map(Value::as_object).find_map(|inner| CHOICE_KEYS.iter().take(5).find_map(|k| inner.get(*k).and_then(integer_of)))
    });
    let per_frontier = LIST_KEYS.iter().find_map(|k| object.get(*k).and_then(frontier_list)).unwrap_or_default();
    if chosen.is_none() && per_frontier.is_empty() {
        return None;
    }
    let reasoning = REASONING_KEYS.iter().find_map(|k| object.get(*k).and_then(Value::as_str)).unwrap_or_default().to_owned();
    let confidence = object.get("confidence").and_then(number_of).and_then(unit_interval);
    Some(ParsedAnswer { per_frontier, reasoning, chosen, confidence, method })
}

fn frontier_list(value: &Value) -> Option<Vec<RawFrontierObservation>> {
    let list: Vec<RawFrontierObservation> = match value {
        Value::Array(items) => items.iter().filter_map(|item| frontier_entry(item, None)).collect(),
        // {"1": {...}} or {"Frontier 1": 7.5}
        Value::Object(map) => map.iter().filter_map(|(key, item)| frontier_entry(item, integer_in_text(key))).collect(),
        _ => return None,
    };
    (!list.is_empty()).then_some(list)
}

fn frontier_entry(item: &Value, key_id: Option<i64>) -> Option<RawFrontierObservation> {
    match item {
        Value::Object(map) => {
            let frontier_id = ID_KEYS.iter().find_map(|k| map.get(*k).and_then(integer_of)).or(key_id)?;
            Some(RawFrontierObservation {
                frontier_id,
                description: first_string(map, DESCRIPTION_KEYS),
                score: SCORE_KEYS.iter().find_map(|k| map.get(*k).and_then(number_of)),
            })
        }
        Value::Number(_) | Value::String(_) => {
            Some(RawFrontierObservation { frontier_id: key_id?, description: item.as_str().unwrap_or_default().to_owned(), score: number_of(item) })
        }
        _ => None,
    }
}

fn first_string(map: &Map<String, Value>, keys: &[&str]) -> String {
    keys.iter().find_map(|k| map.get(*k).and_then(Value::as_str)).unwrap_or_default().to_owned()
}

/// An integer from a JSON number (integral floats too) or a string such as "3" / "Frontier 3".
fn integer_of(value: &Value) -> Option<i64> {
    match value {
        Value::Number(n) => n.as_i64().or_else(|| n.as_f64().filter(|f| f.fract() == 0.0 && f.abs() < 1e15).map(|f| f as i64)),
        Value::String(s) => integer_in_text(s),
        _ => None,
    }
}

fn number_of(value: &Value) -> Option<f32> {
    let x = match value {
        Value::Number(n) => n.as_f64()?,
        Value::String(s) => s.trim().trim_end_matches('%').trim().parse::<f64>().ok()?,
        _ => return None,
    };
    x.is_finite().then_some(x as f32)
}

/// Confidence in [0, 1]; a percentage (1 < x <= 100) is scaled; anything else is dropped.
fn unit_interval(x: f32) -> Option<f32> {
    if (0.0..=1.0).contains(&x) {
        Some(x)
    } else if x > 1.0 && x <= 100.0 {
        Some(x / 100.0)
    } else {
        None
    }
}

/// The first integer in a short string ("3", "Frontier 3", "#3", "-1"); `None` if there is none.
fn integer_in_text(text: &str) -> Option<i64> {
    first_integer(text).map(|(n, _)| n)
}

/// The first (optionally negative) integer in `text` and the byte offset just after it.
fn first_integer(text: &str) -> Option<(i64, usize)> {
    let bytes = text.as_bytes();
    let start = bytes.iter().position(u8::is_ascii_digit)?;
    let end = bytes[start..].iter().position(|b| !b.is_ascii_digit()).map_or(bytes.len(), |n| start + n);
    // "1.5" is not an integer: refuse rather than read 1.
    if bytes.get(end) == Some(&b'.') && bytes.get(end + 1).is_some_and(u8::is_ascii_digit) {
        return None;
    }
    let negative = start > 0 && bytes[start - 1] == b'-';
    let n: i64 = text[start..end].parse().ok()?;
    Some((if negative { -n } else { n }, end))
}

/// Phrases after which the next integer is the choice, strongest first.
const CHOICE_PHRASES: &[&str] = &[
    "chosen_frontier",
    "chosen frontier",
    "selected_frontier",
    "selected frontier",
    "final answer",
    "final choice",
    "best frontier",
    "i choose",
    "i select",
    "choice",
];

/// The choice from prose: the number after the last explicit choice phrase (within 40 bytes),
/// else the last "Frontier <n>" mention.
fn chosen_from_prose(text: &str) -> Option<i64> {
    let lower = text.to_ascii_lowercase();
    for phrase in CHOICE_PHRASES {
        if let Some(at) = lower.rfind(phrase) {
            let after = &lower[at + phrase.len()..];
            let window_end = after.char_indices().nth(40).map_or(after.len(), |(i, _)| i);
            if let Some((n, _)) = first_integer(&after[..window_end]) {
                return Some(n);
            }
        }
    }
    last_frontier_mention(&lower)
}

/// The number of the last "frontier <n>" (also "frontier #n", "frontier_n", "frontier: n").
fn last_frontier_mention(lower: &str) -> Option<i64> {
    let mut found = None;
    let mut from = 0;
    while let Some(rel) = lower[from..].find("frontier") {
        let after_word = from + rel + "frontier".len();
        let rest = &lower[after_word..];
        let skipped = rest.len() - rest.trim_start_matches(|c: char| c.is_whitespace() || matches!(c, '#' | '_' | ':' | '-')).len();
        let digits = &rest[skipped..];
        let n_digits = digits.bytes().take_while(u8::is_ascii_digit).count();
        if n_digits > 0
            && let Ok(n) = digits[..n_digits].parse::<i64>()
        {
            // "frontier -1" reads as -1 (an invalid id the caller rejects), "frontier_1" as 1.
            let negative = rest[..skipped].trim_end().ends_with('-') && !rest[..skipped].contains('_');
            found = Some(if negative { -n } else { n });
        }
        from = after_word;
    }
    found
}

/// The re-verification action space (paper sec. 3.3), plus `Confirm` (the target is verified).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum VerifierAction {
    /// Render the view 0.25 m forward.
    Forward,
    /// Render the view 0.25 m backward.
    Backward,
    /// Render the view turned 10 deg left.
    TurnLeft,
    /// Render the view turned 10 deg right.
    TurnRight,
    /// The candidate is the target.
    Confirm,
    /// The candidate is not the target: leave it and keep exploring.
    Leave,
}

impl VerifierAction {
    /// The token the verifier prompt asks for.
    #[must_use]
    pub fn token(self) -> &'static str {
        match self {
            Self::Forward => "forward",
            Self::Backward => "backward",
            Self::TurnLeft => "turn_left",
            Self::TurnRight => "turn_right",
            Self::Confirm => "confirm",
            Self::Leave => "leave",
        }
    }

    /// Reads a token leniently: "turn_left", "Turn Left", "turn left (10 deg)", "move_forward".
    #[must_use]
    pub fn from_token(text: &str) -> Option<Self> {
        let t = text.trim().to_ascii_lowercase().replace(['-', ' '], "_");
        let t = t.trim_matches(|c: char| !c.is_ascii_alphanumeric() && c != '_');
        let action = if t.starts_with("turn_left") || t == "left" {
            Self::TurnLeft
        } else if t.starts_with("turn_right") || t == "right" {
            Self::TurnRight
        } else if t.starts_with("forward") || t.starts_with("move_forward") {
            Self::Forward
        } else if t.starts_with("backward") || t.starts_with("move_backward") || t == "back" {
            Self::Backward
        } else if t.starts_with("confirm") {
            Self::Confirm
        } else if t.starts_with("leave") || t.starts_with("reject") {
            Self::Leave
        } else {
            return None;
        };
        Some(action)
    }
}

/// A verifier answer as read from text.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VerifierAnswer {
    pub action: VerifierAction,
    pub reasoning: String,
    pub confidence: Option<f32>,
    pub method: ParseMethod,
}

/// Parses the verifier's action leniently (same order as the planner: JSON, last balanced
/// object, then the last action token in prose, written with underscores as the prompt asks).
#[must_use]
pub fn parse_verifier_answer(text: &str) -> Option<VerifierAnswer> {
    let (answer, thoughts) = strip_wrappers(text);
    let mut parsed = verifier_section(&answer).or_else(|| verifier_section(&thoughts))?;
    if parsed.reasoning.trim().is_empty() {
        parsed.reasoning = thoughts;
    }
    Some(parsed)
}

fn verifier_section(text: &str) -> Option<VerifierAnswer> {
    let text = text.trim();
    if text.is_empty() {
        return None;
    }
    let from_json = |value: &Value, method| {
        let object = value.as_object()?;
        let action = ["action", "decision", "next_action"].iter().find_map(|k| object.get(*k).and_then(Value::as_str).and_then(VerifierAction::from_token))?;
        Some(VerifierAnswer {
            action,
            reasoning: first_string(object, REASONING_KEYS),
            confidence: object.get("confidence").and_then(number_of).and_then(unit_interval),
            method,
        })
    };
    if let Some(parsed) = parse_json_like(text, from_json) {
        return Some(parsed);
    }
    let lower = text.to_ascii_lowercase();
    let tokens = ["turn_left", "turn_right", "forward", "backward", "confirm", "leave"];
    let (_, action) = tokens.iter().filter_map(|t| whole_word_rfind(&lower, t).map(|at| (at, VerifierAction::from_token(t)))).max_by_key(|(at, _)| *at)?;
    Some(VerifierAnswer { action: action?, reasoning: text.to_owned(), confidence: None, method: ParseMethod::Pattern })
}

/// The byte offset of the last whole-word occurrence of `word` in `text`.
fn whole_word_rfind(text: &str, word: &str) -> Option<usize> {
    let bytes = text.as_bytes();
    let is_word = |b: u8| b.is_ascii_alphanumeric() || b == b'_';
    text.match_indices(word)
        .map(|(at, _)| at)
        .filter(|&at| {
            let before_ok = at == 0 || !is_word(bytes[at - 1]);
            let end = at + word.len();
            let after_ok = end >= bytes.len() || !is_word(bytes[end]);
            before_ok && after_ok
        })
        .last()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chosen(text: &str) -> Option<i64> {
        parse_planner_answer(text).and_then(|p| p.chosen)
    }

    #[test]
    fn plain_json() {
        let p = parse_planner_answer(
            r#"{"frontiers":[{"frontier_id":1,"description":"hallway","score":3},{"frontier_id":2,"description":"bedroom door","score":8.5}],"reasoning":"beds are in bedrooms","chosen_frontier":2,"confidence":0.8}"#,
        )
        .unwrap();
        assert_eq!(p.method, ParseMethod::Json);
        assert_eq!(p.chosen, Some(2));
        assert_eq!(p.confidence, Some(0.8));
        assert_eq!(p.reasoning, "beds are in bedrooms");
        assert_eq!(p.per_frontier.len(), 2);
        assert_eq!(p.per_frontier[1].frontier_id, 2);
        assert_eq!(p.per_frontier[1].description, "bedroom door");
        assert_eq!(p.per_frontier[1].score, Some(8.5));
    }

    #[test]
    fn think_and_box_wrappers_are_stripped() {
        let text = "<think>Frontier 1 looks like a kitchen {not json}. Maybe frontier 4?</think>\n<|begin_of_box|>{\"chosen_frontier\": 3, \"reasoning\": \"door\"}<|end_of_box|>";
        let p = parse_planner_answer(text).unwrap();
        assert_eq!(p.chosen, Some(3));
        assert_eq!(p.method, ParseMethod::Json);
        let (answer, thoughts) = strip_wrappers(text);
        assert!(!answer.contains("think") && !answer.contains("box"), "{answer}");
        assert!(thoughts.contains("kitchen"));
    }

    #[test]
    fn close_tag_without_open_and_unterminated_think() {
        assert_eq!(chosen("thinking about frontier 9 </think> {\"chosen_frontier\": 2}"), Some(2));
        let (answer, thoughts) = strip_wrappers("Answer: Frontier 5 <think> frontier 7 maybe");
        assert_eq!(answer, "Answer: Frontier 5");
        assert_eq!(thoughts, "frontier 7 maybe");
        assert_eq!(chosen("Answer: Frontier 5 <think> frontier 7 maybe"), Some(5));
        // Only thoughts: the choice comes from them, the reasoning is the thoughts.
        let p = parse_planner_answer("<think>I pick Frontier 6.</think>").unwrap();
        assert_eq!(p.chosen, Some(6));
        assert!(p.reasoning.contains("I pick"));
    }

    #[test]
    fn last_balanced_object_in_prose_with_fences() {
        let text =
            "Step 1: {\"chosen_frontier\": 1} was my first idea.\n```json\n{\"reasoning\": \"a brace } in a string {\", \"chosen_frontier\": 4,}\n```\nDone.";
        let p = parse_planner_answer(text).unwrap();
        assert_eq!(p.method, ParseMethod::BalancedObject);
        assert_eq!(p.chosen, Some(4));
        assert_eq!(p.reasoning, "a brace } in a string {");
    }

    #[test]
    fn balanced_spans_ignore_braces_in_strings_and_escapes() {
        let text = r#"x {"a": "\"}{"} y {"b": {"c": 1}} z {unclosed"#;
        let spans = balanced_objects(text);
        assert_eq!(spans.len(), 2);
        assert_eq!(&text[spans[0].0..spans[0].1], r#"{"a": "\"}{"}"#);
        assert_eq!(&text[spans[1].0..spans[1].1], r#"{"b": {"c": 1}}"#);
    }

    #[test]
    fn prose_patterns() {
        assert_eq!(chosen("Frontier 2 shows a sofa; Frontier 3 leads to a hallway. I choose Frontier 3."), Some(3));
        assert_eq!(chosen("Final answer: **Frontier #12**"), Some(12));
        assert_eq!(chosen("frontier_7 is best"), Some(7));
        assert_eq!(chosen("chosen_frontier = 5 (because of the bed)"), Some(5));
        assert_eq!(chosen("Python-ish {'chosen_frontier': 8, 'reasoning': 'x'}"), Some(8));
        assert_eq!(chosen("I would go to frontier -1"), Some(-1));
        assert_eq!(chosen("I can't tell from these images."), None);
        assert_eq!(chosen(""), None);
        assert_eq!(chosen("   <think></think>  "), None);
    }

    #[test]
    fn json_variants() {
        // String ids, integral floats, aliases, map-shaped scores, percent confidence.
        let p = parse_planner_answer(
            r#"{"frontier_scores": {"Frontier 1": 2, "Frontier 2": {"score": "7", "observation": "bed"}}, "choice": "Frontier 2", "confidence": "85%"}"#,
        )
        .unwrap();
        assert_eq!(p.chosen, Some(2));
        assert_eq!(p.confidence, Some(0.85));
        assert_eq!(p.per_frontier.len(), 2);
        assert_eq!(p.per_frontier[0].score, Some(2.0));
        assert_eq!(p.per_frontier[1].description, "bed");
        assert_eq!(chosen(r#"{"chosen_frontier": 3.0}"#), Some(3));
        assert_eq!(chosen(r#"{"decision": {"chosen_frontier": 6}}"#), Some(6));
        // Scores but no choice: parsed, chosen None (the caller's policy decides).
        let p = parse_planner_answer(r#"{"frontiers": [{"id": 1, "score": 4}]}"#).unwrap();
        assert_eq!((p.chosen, p.per_frontier.len()), (None, 1));
        // A JSON object that is not an answer falls through to the prose pattern.
        assert_eq!(chosen(r#"{"status": "ok"} so Frontier 2"#), Some(2));
        assert_eq!(chosen(r#"{"confidence": 2.5e9, "chosen_frontier": 1.5}"#), None);
    }

    #[test]
    fn confidence_out_of_range_is_dropped() {
        let p = parse_planner_answer(r#"{"chosen_frontier": 1, "confidence": -3}"#).unwrap();
        assert_eq!(p.confidence, None);
        let p = parse_planner_answer(r#"{"chosen_frontier": 1, "confidence": 400}"#).unwrap();
        assert_eq!(p.confidence, None);
    }

    #[test]
    fn unicode_does_not_split_chars() {
        assert_eq!(chosen("Ich wähle Frontier 4 — sie führt ins Schlafzimmer 🛏️"), Some(4));
        assert_eq!(chosen("选择 frontier：2"), None, "full-width colon is not skipped");
        assert_eq!(chosen("final answer — ünïcödé ünïcödé ünïcödé ünïcödé ünïcödé 3"), None);
    }

    #[test]
    fn verifier_answers() {
        let a = parse_verifier_answer(r#"{"action": "turn_left", "reasoning": "chair cut off at the left edge", "confidence": 0.6}"#).unwrap();
        assert_eq!((a.action, a.method), (VerifierAction::TurnLeft, ParseMethod::Json));
        let a = parse_verifier_answer("<think>maybe forward</think>{\"action\": \"Confirm\"}").unwrap();
        assert_eq!(a.action, VerifierAction::Confirm);
        assert_eq!(a.reasoning, "maybe forward");
        let a = parse_verifier_answer("The object is a stool, not a chair. Action: leave").unwrap();
        assert_eq!((a.action, a.method), (VerifierAction::Leave, ParseMethod::Pattern));
        assert_eq!(parse_verifier_answer("Move to the leftmost part").map(|a| a.action), None);
        assert_eq!(VerifierAction::from_token("Turn Right (10 deg)"), Some(VerifierAction::TurnRight));
        for a in [
            VerifierAction::Forward,
            VerifierAction::Backward,
            VerifierAction::TurnLeft,
            VerifierAction::TurnRight,
            VerifierAction::Confirm,
            VerifierAction::Leave,
        ] {
            assert_eq!(VerifierAction::from_token(a.token()), Some(a));
        }
    }
}
