//! Prompt templates: versioned text files in `core/prompts/`, built into the binary
//! ([`SHIPPED`]) so that an installed `gsnav` needs no source tree. A configured prompt folder
//! (`NavigatorConfig::prompt_dir`) overrides them: its files are read at run time, so they can
//! be edited without rebuilding ([`PromptTemplate::load_configured`]). A template name is one
//! file name ending in `.txt`, resolved inside that folder ([`check_template_name`]).
//!
//! Syntax: `{name}` (a lower-case identifier in braces) is a placeholder; every other brace is
//! literal, so JSON examples can be written as they are. Lines starting with `%` are comments for
//! the people editing the file and are not sent to the model. Each template kind has a fixed
//! vocabulary of placeholders: loading a file that uses an unknown one fails (with file and line),
//! and filling fails when a placeholder the template uses has no value. Values the template does
//! not use are fine (a prompt editor may drop a placeholder).

use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

/// The first planner template shipped with gsnav (`core/prompts/planner_v1.txt`), kept so
/// that recorded runs stay comparable.
pub const PLANNER_V1: &str = "planner_v1.txt";
/// Version 1 plus the BEV's legend for the sighting rays (orange: the target beyond the depth
/// range; teal, labelled: other objects beyond it) (`core/prompts/planner_v2.txt`).
pub const PLANNER_V2: &str = "planner_v2.txt";
/// The planner template the navigator uses (`core/prompts/planner_v3.txt`): version 2 with the
/// unobserved colour as the `{unobserved}` placeholder (v1 and v2 say purple whatever colour
/// the FPVs are painted in).
pub const PLANNER_V3: &str = "planner_v3.txt";
/// [`PLANNER_V3`] without its reasoning steps and scoring guide (the paper's "no planner CoT"
/// ablation; `core/prompts/planner_v3_no_cot.txt`).
pub const PLANNER_V3_NO_COT: &str = "planner_v3_no_cot.txt";
/// The first re-verification (action-decision) template (`core/prompts/verifier_v1.txt`).
pub const VERIFIER_V1: &str = "verifier_v1.txt";
/// The re-verification template gsnav uses (`core/prompts/verifier_v2.txt`): version 1 with the
/// `{unobserved}` placeholder.
pub const VERIFIER_V2: &str = "verifier_v2.txt";

/// The shipped templates, built in: (file name, text), the same as the files in
/// [`default_prompt_dir`] when this binary was built.
pub const SHIPPED: [(&str, &str); 6] = [
    (PLANNER_V1, include_str!("../../prompts/planner_v1.txt")),
    (PLANNER_V2, include_str!("../../prompts/planner_v2.txt")),
    (PLANNER_V3, include_str!("../../prompts/planner_v3.txt")),
    (PLANNER_V3_NO_COT, include_str!("../../prompts/planner_v3_no_cot.txt")),
    (VERIFIER_V1, include_str!("../../prompts/verifier_v1.txt")),
    (VERIFIER_V2, include_str!("../../prompts/verifier_v2.txt")),
];

/// The folder holding the shipped templates, as found in the source tree this binary was built
/// from (for tests and docs; an installed binary uses the built-in [`SHIPPED`] copies).
#[must_use]
pub fn default_prompt_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/prompts"))
}

/// Checks that `name` names a template file inside the prompt folder: one plain file name
/// ending in `.txt`, so that no name (`../x.txt`, `/etc/passwd`, `sub/x.txt`) reads a file
/// outside the folder and sends it to a VLM.
pub fn check_template_name(name: &str) -> Result<(), PromptError> {
    let mut components = Path::new(name).components();
    let one_file = matches!((components.next(), components.next()), (Some(Component::Normal(_)), None));
    if one_file && !name.contains(['/', '\\']) && name.strip_suffix(".txt").is_some_and(|stem| !stem.is_empty()) {
        Ok(())
    } else {
        Err(PromptError::BadName { name: name.to_owned() })
    }
}

/// What a template is for; fixes its placeholder vocabulary.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PromptKind {
    /// Frontier selection: `{target}`, `{frontier_ids}`, `{n_frontiers}`, `{image_list}`,
    /// `{detector_notes}`, `{unobserved}`.
    Planner,
    /// Re-verification: `{target}`, `{detection}`, `{action_index}`, `{max_actions}`,
    /// `{history}`, `{unobserved}`.
    Verifier,
}

impl PromptKind {
    /// The placeholders a template of this kind may use.
    #[must_use]
    pub fn placeholders(self) -> &'static [&'static str] {
        match self {
            Self::Planner => &["target", "frontier_ids", "n_frontiers", "image_list", "detector_notes", "unobserved"],
            Self::Verifier => &["target", "detection", "action_index", "max_actions", "history", "unobserved"],
        }
    }
}

/// Why a template could not be loaded or filled.
#[derive(Debug, thiserror::Error)]
pub enum PromptError {
    #[error("cannot read prompt template {path}: {error}")]
    Io { path: PathBuf, error: std::io::Error },
    #[error("prompt template {template}, line {line}: unknown placeholder {{{name}}} (known: {known})")]
    UnknownPlaceholder { template: String, line: usize, name: String, known: String },
    #[error("prompt template {template}: no value for placeholder {{{name}}}")]
    MissingValue { template: String, name: String },
    #[error("prompt template {template} is empty")]
    Empty { template: String },
    #[error("prompt template name {name:?} is not a file name in the prompt folder: it must be one file name ending in .txt, without `/`, `\\` or `..`")]
    BadName { name: String },
    #[error("prompt template {name} is not built into gsnav (built in: {shipped}); set prompt_dir to the folder that holds it")]
    NotShipped { name: String, shipped: String },
}

/// One loaded template.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PromptTemplate {
    name: String,
    kind: PromptKind,
    /// The text without comment lines.
    text: String,
}

impl PromptTemplate {
    /// Loads a template file and checks its placeholders against `kind`.
    pub fn load(path: &Path, kind: PromptKind) -> Result<Self, PromptError> {
        let text = std::fs::read_to_string(path).map_err(|error| PromptError::Io { path: path.to_owned(), error })?;
        Self::from_text(path.display().to_string(), &text, kind)
    }

    /// Loads the template file `file_name` (e.g. [`PLANNER_V1`]) from `dir`; the name must pass
    /// [`check_template_name`].
    pub fn load_named(dir: &Path, file_name: &str, kind: PromptKind) -> Result<Self, PromptError> {
        check_template_name(file_name)?;
        Self::load(&dir.join(file_name), kind)
    }

    /// The built-in copy of a shipped template ([`SHIPPED`]).
    pub fn built_in(name: &str, kind: PromptKind) -> Result<Self, PromptError> {
        check_template_name(name)?;
        match SHIPPED.iter().find(|(n, _)| *n == name) {
            Some((_, text)) => Self::from_text(format!("{name} (built in)"), text, kind),
            None => Err(PromptError::NotShipped { name: name.to_owned(), shipped: SHIPPED.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ") }),
        }
    }

    /// The template `name` as configured: from the folder `prompt_dir` when one is set (the
    /// override, read at run time), else the built-in copy ([`Self::built_in`]).
    pub fn load_configured(prompt_dir: Option<&Path>, name: &str, kind: PromptKind) -> Result<Self, PromptError> {
        match prompt_dir {
            Some(dir) => Self::load_named(dir, name, kind),
            None => Self::built_in(name, kind),
        }
    }

    /// A template from text; `name` is used in error messages.
    pub fn from_text(name: impl Into<String>, text: &str, kind: PromptKind) -> Result<Self, PromptError> {
        let name = name.into();
        let known = kind.placeholders();
        let mut kept = String::with_capacity(text.len());
        for (i, line) in text.lines().enumerate() {
            if line.starts_with('%') {
                continue;
            }
            for placeholder in placeholders_in(line) {
                if !known.contains(&placeholder) {
                    return Err(PromptError::UnknownPlaceholder {
                        template: name,
                        line: i + 1,
                        name: placeholder.to_owned(),
                        known: known.iter().map(|k| format!("{{{k}}}")).collect::<Vec<_>>().join(", "),
                    });
                }
            }
            kept.push_str(line);
            kept.push('\n');
        }
        let text = kept.trim().to_owned();
        if text.is_empty() {
            return Err(PromptError::Empty { template: name });
        }
        Ok(Self { name, kind, text })
    }

    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    #[must_use]
    pub fn kind(&self) -> PromptKind {
        self.kind
    }

    /// The template text (comments removed, placeholders unfilled).
    #[must_use]
    pub fn text(&self) -> &str {
        &self.text
    }

    /// The distinct placeholders the template uses, in order of first use.
    #[must_use]
    pub fn used_placeholders(&self) -> Vec<&str> {
        let mut used: Vec<&str> = Vec::new();
        for p in placeholders_in(&self.text) {
            if !used.contains(&p) {
                used.push(p);
            }
        }
        used
    }

    /// Fills the placeholders; every placeholder the template uses needs a value.
    pub fn fill(&self, values: &BTreeMap<&str, String>) -> Result<String, PromptError> {
        let mut out = String::with_capacity(self.text.len() + 256);
        let mut rest = self.text.as_str();
        while let Some((start, name, end)) = next_placeholder(rest) {
            let value = values.get(name).ok_or_else(|| PromptError::MissingValue { template: self.name.clone(), name: name.to_owned() })?;
            out.push_str(&rest[..start]);
            out.push_str(value);
            rest = &rest[end..];
        }
        out.push_str(rest);
        Ok(out)
    }

    /// The planner prompt's `{detector_notes}` for a search for `target` over `frontiers`:
    /// what the map (and so the FPVs) cannot show. A sighting of the target beyond the depth
    /// range names the frontiers in its direction; other objects seen beyond the range are
    /// listed per frontier. Empty when there is neither.
    #[must_use]
    pub fn detector_notes(target: &str, frontiers: &[super::FrontierFacts]) -> String {
        let mut notes = String::new();
        let sighted: Vec<String> = frontiers.iter().filter(|f| f.target_sightings > 0).map(|f| f.frontier_id.to_string()).collect();
        if !sighted.is_empty() {
            notes.push_str(&format!(
                "Detector note: a possible {target} was detected too far away to be placed on the map (beyond the depth sensor's range), in the direction of frontier(s) {}. It is not verified, and the map does not show it; a frontier in its direction may lead to it.\n",
                sighted.join(", ")
            ));
        }
        let beyond: Vec<String> = frontiers
            .iter()
            .filter(|f| !f.categories_beyond.is_empty())
            .map(|f| format!("frontier {}: {}", f.frontier_id, f.categories_beyond.iter().map(|(c, _)| c.as_str()).collect::<Vec<_>>().join(", ")))
            .collect();
        if !beyond.is_empty() {
            notes.push_str(&format!(
                "Seen beyond the depth sensor's range (so not on the map and not in the FPVs), in the direction of {}. These objects hint at the rooms past those frontiers.\n",
                beyond.join("; ")
            ));
        }
        notes
    }

    /// Fills a planner template: `target`, the offered ids ("1, 2, 5"), their count, a
    /// description of the images in the order they are sent, what the detector adds (its
    /// sightings beyond the depth range; empty when none) and the name of the FPVs' unobserved
    /// colour (`annotate::unobserved_colour_name`).
    pub fn fill_planner(&self, target: &str, frontier_ids: &[usize], image_list: &str, detector_notes: &str, unobserved: &str) -> Result<String, PromptError> {
        let ids = frontier_ids.iter().map(ToString::to_string).collect::<Vec<_>>().join(", ");
        let values = BTreeMap::from([
            ("target", target.to_owned()),
            ("frontier_ids", ids),
            ("n_frontiers", frontier_ids.len().to_string()),
            ("image_list", image_list.to_owned()),
            ("detector_notes", detector_notes.to_owned()),
            ("unobserved", unobserved.to_owned()),
        ]);
        self.fill(&values)
    }

    /// Fills a verifier template. `history` lists the actions taken so far in this cycle
    /// ("none" when empty); `action_index` is 1-based; `unobserved` names the view's unobserved
    /// colour.
    pub fn fill_verifier(
        &self,
        target: &str,
        detection: &str,
        action_index: usize,
        max_actions: usize,
        history: &[&str],
        unobserved: &str,
    ) -> Result<String, PromptError> {
        let history = if history.is_empty() { "none".to_owned() } else { history.join(", ") };
        let values = BTreeMap::from([
            ("target", target.to_owned()),
            ("detection", detection.to_owned()),
            ("action_index", action_index.to_string()),
            ("max_actions", max_actions.to_string()),
            ("history", history),
            ("unobserved", unobserved.to_owned()),
        ]);
        self.fill(&values)
    }
}

/// The next `{ident}` in `text`: (start, name, end) in bytes.
fn next_placeholder(text: &str) -> Option<(usize, &str, usize)> {
    let mut from = 0;
    while let Some(rel) = text[from..].find('{') {
        let start = from + rel;
        let after = &text[start + 1..];
        let len = after.bytes().take_while(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || *b == b'_').count();
        if len > 0 && after.as_bytes()[0].is_ascii_lowercase() && after.as_bytes().get(len) == Some(&b'}') {
            return Some((start, &after[..len], start + 1 + len + 1));
        }
        from = start + 1;
    }
    None
}

fn placeholders_in(text: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some((_, name, end)) = next_placeholder(rest) {
        out.push(name);
        rest = &rest[end..];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fills_and_keeps_json_braces() {
        let t = PromptTemplate::from_text(
            "t",
            "% comment {not_a_placeholder_check}\nFind a {target} among {n_frontiers}: {frontier_ids}.\n{\"chosen_frontier\": <one of {frontier_ids}>, \"x\": {\"y\": 1}}\n{Target} {a-b} {}",
            PromptKind::Planner,
        )
        .unwrap();
        assert_eq!(t.used_placeholders(), vec!["target", "n_frontiers", "frontier_ids"]);
        let filled = t.fill_planner("bed", &[1, 4], "one composite", "", "PURPLE").unwrap();
        assert_eq!(filled, "Find a bed among 2: 1, 4.\n{\"chosen_frontier\": <one of 1, 4>, \"x\": {\"y\": 1}}\n{Target} {a-b} {}");
    }

    #[test]
    fn unknown_placeholder_names_line() {
        let err = PromptTemplate::from_text("p.txt", "ok {target}\n\nbad {frontier_id}", PromptKind::Planner).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, PromptError::UnknownPlaceholder { line: 3, .. }), "{msg}");
        assert!(msg.contains("{frontier_id}") && msg.contains("{frontier_ids}") && msg.contains("p.txt"), "{msg}");
        // A verifier placeholder in a planner template is unknown too.
        assert!(PromptTemplate::from_text("p", "{detection}", PromptKind::Planner).is_err());
    }

    #[test]
    fn missing_value_and_empty() {
        let t = PromptTemplate::from_text("v", "{target} {history}", PromptKind::Verifier).unwrap();
        let err = t.fill(&BTreeMap::from([("target", "chair".to_owned())])).unwrap_err();
        assert!(matches!(&err, PromptError::MissingValue { name, .. } if name == "history"), "{err}");
        assert!(matches!(PromptTemplate::from_text("e", "% only a comment\n\n", PromptKind::Verifier), Err(PromptError::Empty { .. })));
        let err = PromptTemplate::load(Path::new("/nonexistent/prompt.txt"), PromptKind::Planner).unwrap_err();
        assert!(err.to_string().contains("/nonexistent/prompt.txt"));
    }

    #[test]
    fn template_names_stay_inside_the_folder() {
        for good in [PLANNER_V3, "my planner (edited).txt", "..x.txt"] {
            assert!(check_template_name(good).is_ok(), "{good}");
        }
        for bad in [
            "../x.txt",
            "../../../../etc/passwd",
            "/etc/passwd",
            "/tmp/x.txt",
            "sub/x.txt",
            "./x.txt",
            "x.txt/",
            "..",
            ".txt",
            "",
            " ",
            "planner_v3",
            "a\\b.txt",
        ] {
            let err = check_template_name(bad).unwrap_err();
            assert!(matches!(&err, PromptError::BadName { name } if name == bad), "{bad}: {err}");
            assert!(err.to_string().contains(&format!("{bad:?}")), "{err}");
            assert!(matches!(PromptTemplate::load_named(&default_prompt_dir(), bad, PromptKind::Planner), Err(PromptError::BadName { .. })), "{bad}");
            assert!(matches!(PromptTemplate::load_configured(None, bad, PromptKind::Planner), Err(PromptError::BadName { .. })), "{bad}");
        }
        // The shipped folder seen from inside itself: an escape is refused even where it would resolve.
        assert!(matches!(
            PromptTemplate::load_named(&default_prompt_dir(), "../prompts/planner_v3.txt", PromptKind::Planner),
            Err(PromptError::BadName { .. })
        ));
    }

    #[test]
    fn built_in_templates_need_no_files() {
        for (name, text) in SHIPPED {
            let kind = if name.starts_with("planner") { PromptKind::Planner } else { PromptKind::Verifier };
            let t = PromptTemplate::load_configured(None, name, kind).unwrap();
            assert_eq!(t.text(), PromptTemplate::from_text(name, text, kind).unwrap().text(), "{name}");
            assert!(t.name().contains(name), "{}", t.name());
        }
        let err = PromptTemplate::load_configured(None, "planner_v9.txt", PromptKind::Planner).unwrap_err();
        assert!(matches!(err, PromptError::NotShipped { .. }), "{err}");
        let msg = err.to_string();
        assert!(msg.contains("planner_v9.txt") && msg.contains("prompt_dir") && msg.contains(PLANNER_V3), "{msg}");
    }
}
