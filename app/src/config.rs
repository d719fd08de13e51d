//! Navigator configuration files (TOML) and the named presets.
//!
//! A file names a preset and overrides any navigator value, e.g.
//!
//! ```toml
//! preset = "paper"            # agent actions: "paper" (forward 0.2 m, look 40 deg) or "habitat"
//! [navigator.viewpoint]
//! iterations = 20
//! [navigator.annotation]
//! unobserved_colour = [0, 0, 0]
//! ```
//!
//! Every value not given keeps its default (the paper's values, sec. 4.1); unknown keys and bad
//! values are errors that name the key. `gsnav config --preset paper` prints every value.

use anyhow::{Context, Result};
use gsnav_core::navigator::NavigatorConfig;
use gsnav_sim::AgentConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The named presets: they differ in the agent's actions (REFERENCE sec. 1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// The paper's actions: forward 0.2 m, turn 30 deg, look 40 deg.
    Paper,
    /// Habitat's ObjectNav task: forward 0.25 m, turn 30 deg, look 30 deg.
    #[default]
    Habitat,
}

impl Preset {
    pub fn agent(self) -> AgentConfig {
        match self {
            Self::Paper => AgentConfig::paper(),
            Self::Habitat => AgentConfig::habitat(),
        }
    }
}

/// A configuration file.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConfigFile {
    pub preset: Preset,
    pub navigator: NavigatorConfig,
}

impl ConfigFile {
    /// A preset with every navigator value at its default.
    pub fn preset(preset: Preset) -> Self {
        let mut c = Self { preset, navigator: NavigatorConfig::default() };
        c.navigator.local.turn_angle_deg = f64::from(preset.agent().turn_deg);
        c
    }

    /// Reads a file, or a preset given by name (`paper`, `habitat`).
    pub fn load(path_or_preset: &Path) -> Result<Self> {
        match path_or_preset.to_str() {
            Some("paper") => return Ok(Self::preset(Preset::Paper)),
            Some("habitat") => return Ok(Self::preset(Preset::Habitat)),
            _ => {}
        }
        let text = std::fs::read_to_string(path_or_preset)
            .with_context(|| format!("cannot read config {} (a TOML file, or the preset name paper or habitat)", path_or_preset.display()))?;
        Self::parse(&text).with_context(|| format!("config {}", path_or_preset.display()))
    }

    /// Parses TOML and checks the values. The file's values are laid over the preset's
    /// complete configuration, so a partial section (`[navigator.mapping]` with one key) keeps
    /// the navigator's defaults for the rest of that section, not the section type's own
    /// defaults (the navigator runs mapping with 0 backend iterations, `MappingConfig` alone
    /// with 20).
    pub fn parse(text: &str) -> Result<Self> {
        // Unknown keys and wrong types first, from the text (the errors point at the line).
        let _: Self = toml::from_str(text).map_err(|e| anyhow::anyhow!("{}", e.to_string().trim_end()))?;
        let user: toml::Table = toml::from_str(text)?;
        let preset = match user.get("preset") {
            None => Preset::default(),
            Some(v) => Preset::deserialize(v.clone()).map_err(|e| anyhow::anyhow!("preset: {}", e.to_string().trim_end()))?,
        };
        let mut merged: toml::Table = toml::from_str(&Self::preset(preset).to_toml()?)?;
        merge_tables(&mut merged, user);
        let c: Self = Self::deserialize(toml::Value::Table(merged)).map_err(|e| anyhow::anyhow!("{}", e.to_string().trim_end()))?;
        c.validate()?;
        Ok(c)
    }

    /// The navigator's checks (every section, naming the bad value) and the preset's.
    pub fn validate(&self) -> Result<()> {
        let n = &self.navigator;
        n.validate()?;
        let agent = self.preset.agent();
        anyhow::ensure!(
            (n.local.turn_angle_deg - f64::from(agent.turn_deg)).abs() < 1e-6,
            "[navigator.local] turn_angle_deg = {} differs from the {:?} agent's turn of {} deg",
            n.local.turn_angle_deg,
            self.preset,
            agent.turn_deg
        );
        Ok(())
    }

    pub fn to_toml(&self) -> Result<String> {
        Ok(toml::to_string(self)?)
    }
}

/// Lays `over` onto `base`: tables merge key by key, anything else replaces.
fn merge_tables(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, v) => {
                base.insert(key, v);
            }
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct ConfigArgs {
    /// The preset to print.
    #[arg(long, value_enum, default_value_t = Preset::Habitat)]
    pub preset: Preset,
    /// Print this file's resolved values instead (checks it).
    #[arg(long)]
    pub file: Option<std::path::PathBuf>,
}

/// `gsnav config`: prints a complete configuration as TOML.
pub fn print(args: &ConfigArgs) -> Result<()> {
    let c = match &args.file {
        Some(p) => ConfigFile::load(p)?,
        None => ConfigFile::preset(args.preset),
    };
    print!("# gsnav navigator configuration ({:?} preset); every value is optional in a file.\n{}", c.preset, c.to_toml()?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_round_trip_through_toml() {
        for p in [Preset::Paper, Preset::Habitat] {
            let c = ConfigFile::preset(p);
            let text = c.to_toml().unwrap();
            let back = ConfigFile::parse(&text).unwrap();
            assert_eq!(back.preset, p);
            assert_eq!(format!("{:?}", back.navigator), format!("{:?}", c.navigator));
        }
    }

    /// `configs/paper.toml` and `configs/habitat.toml` list every value of their preset, as
    /// `gsnav config --preset` prints them: a navigator value added without its line (or left
    /// after a rename) fails here. `configs/large-houses.toml` parses and sets only what it says.
    #[test]
    fn shipped_configs_list_every_preset_value() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        for (file, preset) in [("paper.toml", Preset::Paper), ("habitat.toml", Preset::Habitat)] {
            let text = std::fs::read_to_string(dir.join(file)).unwrap();
            let shipped: toml::Table = toml::from_str(&text).unwrap();
            let expected: toml::Table = toml::from_str(&ConfigFile::preset(preset).to_toml().unwrap()).unwrap();
            assert_eq!(shipped, expected, "configs/{file} differs from `gsnav config --preset`: regenerate it");
        }
        let large = ConfigFile::load(&dir.join("large-houses.toml")).unwrap();
        let mut paper = ConfigFile::preset(Preset::Paper);
        paper.navigator.map_size_m = large.navigator.map_size_m;
        assert!(large.navigator.map_size_m > NavigatorConfig::default().map_size_m);
        assert_eq!(format!("{:?}", large.navigator), format!("{:?}", paper.navigator));
    }

    #[test]
    fn paper_values_are_the_defaults() {
        let c = ConfigFile::parse("preset = \"paper\"").unwrap();
        let v = c.navigator.viewpoint;
        assert_eq!((v.alpha, v.r_min_m, v.r_max_m), (0.7, 1.0, 4.0));
        assert_eq!((v.lambda_opa, v.lambda_vis, v.lambda_cos, v.lambda_traj, v.beta_per_m, v.iterations), (0.01, 1.0, 0.01, 0.1, 5.0, 40));
        let t = c.navigator.trajectory;
        assert_eq!((t.step_cost, t.safety_distance_cells, t.penalty_weight), (4.0, 10.0, 5.0));
        assert_eq!(c.navigator.active.tau, 0.3);
        let l = c.navigator.mapping.loss;
        assert_eq!((l.colour_mse_share, l.photometric, l.depth_per_m2), (0.2, 1.0, 0.7));
        assert_eq!((c.navigator.verify.max_actions, c.navigator.verify.step_m, c.navigator.verify.turn_deg), (5, 0.25, 10.0));
        assert_eq!(c.preset.agent().forward_step_m, 0.2);
        assert_eq!(ConfigFile::parse("preset = \"habitat\"").unwrap().preset.agent().forward_step_m, 0.25);
    }

    #[test]
    fn a_partial_section_keeps_the_navigator_defaults() {
        // The navigator maps with 0 backend iterations; `MappingConfig::default()` has 20. A
        // file that sets one mapping key must not switch the backend on.
        let c = ConfigFile::parse("[navigator.mapping]\ndepth_error_factor = 5.0\n").unwrap();
        let defaults = NavigatorConfig::default();
        assert_eq!(c.navigator.mapping.depth_error_factor, 5.0);
        assert_eq!(c.navigator.mapping.iterations, defaults.mapping.iterations);
        assert_eq!(c.navigator.mapping.stride, defaults.mapping.stride);
        assert_ne!(defaults.mapping.iterations, gsnav_core::mapping::MappingConfig::default().iterations, "the test needs the two defaults to differ");
        // Nested tables merge too, and the paper preset's turn angle is kept.
        let c = ConfigFile::parse("preset = \"paper\"\n[navigator.mapping.loss]\nphotometric = 0.5\n").unwrap();
        assert_eq!((c.navigator.mapping.loss.photometric, c.navigator.mapping.loss.depth_per_m2), (0.5, defaults.mapping.loss.depth_per_m2));
        assert_eq!(c.navigator.mapping.iterations, defaults.mapping.iterations);
    }

    #[test]
    fn overrides_apply_and_bad_values_name_the_key() {
        let c = ConfigFile::parse("[navigator.viewpoint]\niterations = 7\nmode = \"initial_only\"\n[navigator.annotation]\nunobserved_colour = [0, 0, 0]\n")
            .unwrap();
        assert_eq!(c.navigator.viewpoint.iterations, 7);
        assert_eq!(c.navigator.viewpoint.mode, gsnav_core::viewpoint::ViewpointMode::InitialOnly);
        assert_eq!(c.navigator.annotation.unobserved_colour, Some([0, 0, 0]));
        let err = |text: &str| format!("{:#}", ConfigFile::parse(text).unwrap_err());
        assert!(err("[navigator.viewpoint]\niterationz = 7").contains("iterationz"), "{}", err("[navigator.viewpoint]\niterationz = 7"));
        assert!(err("preset = \"gibson\"").contains("gibson"));
        assert!(err("[navigator.viewpoint]\nr_min_m = -1.0").contains("r_min"), "{}", err("[navigator.viewpoint]\nr_min_m = -1.0"));
        assert!(err("[navigator.verify]\nmax_actions = 0").contains("max_actions"));
        assert!(err("[navigator]\nmap_size_m = nan").contains("map_size_m"));
        assert!(err("[navigator.local]\nturn_angle_deg = 15.0").contains("turn_angle_deg"));
        assert!(err("[navigator.viewpoint]\niterations = \"many\"").contains("iterations"));
        // The prior's section and the context radius (at most the map's side).
        assert!(
            err("[navigator.prior]\nunknown_area_cap_m2 = -1.0").contains("prior.unknown_area_cap_m2"),
            "{}",
            err("[navigator.prior]\nunknown_area_cap_m2 = -1.0")
        );
        assert!(err("[navigator]\ncontext_radius_m = 100.0").contains("context_radius_m"), "{}", err("[navigator]\ncontext_radius_m = 100.0"));
        assert!(ConfigFile::parse("[navigator]\ncontext_radius_m = 5.0\nblind_floor_explored = false\n").is_ok());
        // Values that would ask for absurd allocations or millions of turns, and infinities
        // that pass a "> 0" check.
        for (text, key) in [
            ("[navigator]\nmap_size_m = 1000000.0", "map_size_m"),
            ("[navigator.annotation]\nbev_scale = 1000", "bev_scale"),
            ("[navigator]\nfpv_width = 100000", "fpv_width"),
            ("[navigator.verify]\nheight = 100000", "width"),
            ("[navigator.active]\nturn_step_deg = 0.000001", "turn_step_deg"),
            ("[navigator.active]\nturn_step_deg = 10.0", "turn_step_deg"),
            ("[navigator.viewpoint]\nbeta_per_m = inf", "beta_per_m"),
            ("[navigator.viewpoint]\nvis_sample_radius_m = -1.0", "vis_sample_radius_m"),
            ("[navigator.mapping.learning_rates]\nmeans_m = nan", "learning_rates.means_m"),
            ("[navigator.mapping.loss]\nphotometric = -1.0", "loss.photometric"),
            ("[navigator.mapping]\ndepth_error_factor = inf", "depth_error_factor"),
        ] {
            assert!(err(text).contains(key), "{text}: {}", err(text));
        }
    }

    /// The unobserved colour by name (the issue's purple / black / gray / any RGB, and none),
    /// with errors that say what is accepted; "none" survives a write and a read.
    #[test]
    fn unobserved_colours_by_name_array_hex_or_none() {
        let colour = |v: &str| {
            ConfigFile::parse(&format!("[navigator.annotation]\nunobserved_colour = {v}\n"))
                .map(|c| c.navigator.annotation.unobserved_colour)
                .map_err(|e| format!("{e:#}"))
        };
        assert_eq!(colour("\"black\""), Ok(Some([0, 0, 0])));
        assert_eq!(colour("\"Grey\""), Ok(Some(gsnav_core::annotate::GRAY)));
        assert_eq!(colour("\"purple\""), Ok(Some(gsnav_core::annotate::PURPLE)));
        assert_eq!(colour("\"#ff8000\""), Ok(Some([255, 128, 0])));
        assert_eq!(colour("\"none\""), Ok(None));
        assert_eq!(colour("[1, 2, 3]"), Ok(Some([1, 2, 3])));
        for (bad, why) in [
            ("\"pink\"", "'pink' is not a colour: use [r, g, b], purple, black, gray"),
            ("\"#ff80\"", "'#ff80' is not a #rrggbb colour"),
            ("\"#gg0000\"", "'#gg0000' is not a #rrggbb colour"),
            ("\"#+f+f+f\"", "is not a #rrggbb colour"),
            ("[1, 2]", "invalid length 2"),
            ("[1, 2, 3, 4]", "invalid length 4"),
            ("[0, 0, 300]", "expected u8"),
            ("7", "invalid type: integer `7`"),
        ] {
            let e = colour(bad).unwrap_err();
            assert!(e.contains(why), "{bad}: {e}");
        }
        // Written and read back: an array, or "none" when the pixels are left as rendered.
        let mut n = NavigatorConfig::default();
        n.annotation.unobserved_colour = None;
        let text = toml::to_string(&n.annotation).unwrap();
        assert!(text.contains("unobserved_colour = \"none\""), "{text}");
        let back: gsnav_core::annotate::AnnotationConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, n.annotation);
        assert!(toml::to_string(&NavigatorConfig::default().annotation).unwrap().contains("unobserved_colour = [150, 40, 190]"));
    }

    /// Every numeric value of both presets mutated to NaN, the infinities, 0, -1, tiny and huge
    /// numbers, one at a time: each mutation is refused with an error naming its key, or it
    /// loads with every float finite (infinity only where it means "off") and a short episode
    /// runs with it without a panic or an abort (an allocation it cannot make).
    #[test]
    fn every_config_key_mutated_is_refused_by_name_or_runs() {
        use gsnav_core::detect::{ErrorModel, SemanticDetector};
        use gsnav_core::navigator::{Navigator, NullSink};
        /// Keys where infinity is a documented value ("off" / no budget).
        const INFINITE_OK: [&str; 1] = ["relabel_depth_margin_m"];
        fn leaves(table: &toml::Table, path: &mut Vec<String>, out: &mut Vec<(Vec<String>, toml::Value)>) {
            for (k, v) in table {
                path.push(k.clone());
                match v {
                    toml::Value::Table(t) => leaves(t, path, out),
                    toml::Value::Integer(_) | toml::Value::Float(_) => out.push((path.clone(), v.clone())),
                    toml::Value::Array(a) if a.iter().all(|x| matches!(x, toml::Value::Integer(_) | toml::Value::Float(_))) => {
                        out.push((path.clone(), v.clone()));
                    }
                    _ => {}
                }
                path.pop();
            }
        }
        fn non_finite(v: &toml::Value, path: &mut Vec<String>, out: &mut Vec<String>) {
            match v {
                toml::Value::Float(f) if !f.is_finite() => out.push(path.join(".")),
                toml::Value::Table(t) => {
                    for (k, x) in t {
                        path.push(k.clone());
                        non_finite(x, path, out);
                        path.pop();
                    }
                }
                toml::Value::Array(a) => a.iter().for_each(|x| non_finite(x, path, out)),
                _ => {}
            }
        }
        let floats = ["nan", "inf", "-inf", "0.0", "-1.0", "1e-300", "1e300"];
        let ints = ["0", "-1", "1000000000", "4294967296", "9223372036854775807"];
        let (mut refused, mut ran, mut problems) = (0, 0, Vec::new());
        for preset in [Preset::Paper, Preset::Habitat] {
            let base: toml::Table = toml::from_str(&ConfigFile::preset(preset).to_toml().unwrap()).unwrap();
            let mut keys = Vec::new();
            leaves(&base, &mut Vec::new(), &mut keys);
            assert!(keys.len() > 100, "{} numeric keys", keys.len());
            let (env, _, episode, categories) = crate::episode::house_1_chair(preset.agent());
            // A small sensor keeps the few hundred short episodes quick.
            let mut env =
                gsnav_sim::Env::new(env.scene.clone(), preset.agent(), gsnav_sim::SensorConfig { width: 64, height: 48, ..gsnav_sim::SensorConfig::default() })
                    .unwrap();
            for (path, value) in &keys {
                let key = path.last().unwrap().clone();
                let section = path[..path.len() - 1].join(".");
                let mutations: Vec<String> = match value {
                    toml::Value::Float(_) => floats.iter().map(|m| (*m).to_string()).collect(),
                    toml::Value::Integer(_) => ints.iter().map(|m| (*m).to_string()).collect(),
                    toml::Value::Array(a) => (0..a.len())
                        .flat_map(|i| floats.iter().map(move |m| (i, *m)))
                        .map(|(i, m)| {
                            let items: Vec<String> = a.iter().enumerate().map(|(j, x)| if j == i { m.to_string() } else { x.to_string() }).collect();
                            format!("[{}]", items.join(", "))
                        })
                        .collect(),
                    _ => Vec::new(),
                };
                for m in mutations {
                    let text = format!("preset = \"{}\"\n[{section}]\n{key} = {m}\n", if preset == Preset::Paper { "paper" } else { "habitat" });
                    let c = match ConfigFile::parse(&text) {
                        Err(e) => {
                            let msg = format!("{e:#}");
                            if !msg.contains(&key) && !msg.contains(&section.replace("navigator.", "")) {
                                problems.push(format!("{section}.{key} = {m}: the error names neither the key nor its section: {msg}"));
                            }
                            refused += 1;
                            continue;
                        }
                        Ok(c) => c,
                    };
                    let mut bad = Vec::new();
                    non_finite(&toml::Value::Table(toml::from_str(&c.to_toml().unwrap()).unwrap()), &mut Vec::new(), &mut bad);
                    bad.retain(|k| !INFINITE_OK.iter().any(|ok| k.ends_with(ok)));
                    if !bad.is_empty() {
                        problems.push(format!("{section}.{key} = {m}: accepted with non-finite {bad:?}"));
                        continue;
                    }
                    // A few steps with it: no panic, no abort.
                    let detector = SemanticDetector::new(categories.clone(), ErrorModel::default());
                    let planner = gsnav_core::policy::baselines::PriorPlanner { weights: c.navigator.prior };
                    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<(), String> {
                        let mut nav = Navigator::new(c.navigator.clone(), "chair", Box::new(planner), Box::new(detector), categories.clone())
                            .map_err(|e| e.to_string())?;
                        let mut obs = env.reset_to(episode.start_state()).map_err(|e| e.to_string())?;
                        for _ in 0..3 {
                            let a = nav.step(&crate::episode::to_nav(&obs), &mut NullSink).map_err(|e| e.to_string())?;
                            obs = env.step(crate::episode::to_sim(a)).map_err(|e| e.to_string())?;
                        }
                        Ok(())
                    }));
                    match outcome {
                        Ok(_) => ran += 1,
                        Err(_) => problems.push(format!("{section}.{key} = {m}: accepted, then the navigator panicked")),
                    }
                }
            }
        }
        assert!(problems.is_empty(), "{} problems ({refused} refused, {ran} ran):\n{}", problems.len(), problems.join("\n"));
        assert!(refused > 300 && ran > 100, "{refused} refused, {ran} ran");
    }
}
