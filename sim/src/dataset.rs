//! Habitat ObjectNav v1 episode files (JSON, optionally gzip): reading the real datasets
//! (HM3D v1/v2, MP3D, home-robot) and writing gsnav's own. Field names and nesting follow
//! habitat-lab's `ObjectNavDatasetV1`; fields gsnav does not model are kept in `extra` maps so
//! a file survives a read-write round trip. Habitat splits a dataset into a top-level file
//! (category maps, often no episodes) and `content/<scene>.json.gz`; [`load_split`] reads both.

use crate::env::yaw_to_xyzw;
use crate::episodes::{Episode, GoalObject, HM3D_CATEGORIES, SceneGoals};
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::{Map, Value};
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    // The messages carry the cause, so the causes are fields, not `source()`s (a report that
    // walks the chain would print them twice).
    #[error("cannot read {path}: {error}")]
    Read { path: String, error: std::io::Error },
    #[error("cannot write {path}: {error}")]
    Write { path: String, error: std::io::Error },
    #[error("{path} is not an ObjectNav v1 dataset: {error}")]
    Json { path: String, error: serde_json::Error },
    #[error("{path}: {why}")]
    Invalid { path: String, why: String },
}

fn id_string<'de, D: Deserializer<'de>>(d: D) -> Result<String, D::Error> {
    match Value::deserialize(d)? {
        Value::String(s) => Ok(s),
        Value::Number(n) => Ok(n.to_string()),
        other => Err(serde::de::Error::custom(format!("episode_id must be a string or number, got {other}"))),
    }
}

/// `info` of an episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeInfo {
    pub geodesic_distance: f32,
    #[serde(default)]
    pub euclidean_distance: Option<f32>,
    #[serde(default)]
    pub closest_goal_object_id: Option<Value>,
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

/// One episode record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    #[serde(deserialize_with = "id_string")]
    pub episode_id: String,
    pub scene_id: String,
    pub start_position: [f32; 3],
    /// Quaternion `[x, y, z, w]`.
    pub start_rotation: [f32; 4],
    pub info: EpisodeInfo,
    pub object_category: String,
    #[serde(default)]
    pub goals: Vec<Value>,
    #[serde(default)]
    pub start_room: Option<Value>,
    #[serde(default)]
    pub shortest_paths: Option<Value>,
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentStateRecord {
    pub position: [f32; 3],
    pub rotation: [f32; 4],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewPointRecord {
    pub agent_state: AgentStateRecord,
    pub iou: f32,
}

/// One goal object in `goals_by_category`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GoalRecord {
    pub position: [f32; 3],
    #[serde(default)]
    pub radius: Option<f32>,
    pub object_id: Value,
    #[serde(default)]
    pub object_name: Option<String>,
    pub object_category: String,
    #[serde(default)]
    pub room_id: Option<Value>,
    #[serde(default)]
    pub room_name: Option<Value>,
    pub view_points: Vec<ViewPointRecord>,
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

/// A whole file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectNavDataset {
    pub episodes: Vec<EpisodeRecord>,
    #[serde(default)]
    pub goals_by_category: BTreeMap<String, Vec<GoalRecord>>,
    #[serde(default)]
    pub category_to_task_category_id: BTreeMap<String, u32>,
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

impl ObjectNavDataset {
    /// An empty dataset with HM3D's category ids.
    #[must_use]
    pub fn new_hm3d() -> Self {
        let ids: BTreeMap<String, u32> = HM3D_CATEGORIES.iter().enumerate().map(|(i, c)| ((*c).to_owned(), i as u32)).collect();
        let mut extra = Map::new();
        extra.insert("category_to_scene_annotation_category_id".into(), serde_json::to_value(&ids).unwrap_or(Value::Null));
        Self { episodes: Vec::new(), goals_by_category: BTreeMap::new(), category_to_task_category_id: ids, extra }
    }

    /// The `goals_by_category` key of an episode: `<basename of scene_id>_<category>`.
    #[must_use]
    pub fn goal_key(scene_id: &str, category: &str) -> String {
        let base = scene_id.rsplit('/').next().unwrap_or(scene_id);
        format!("{base}_{category}")
    }

    /// The goal objects of an episode.
    #[must_use]
    pub fn goals_of(&self, e: &EpisodeRecord) -> Option<&Vec<GoalRecord>> {
        self.goals_by_category.get(&Self::goal_key(&e.scene_id, &e.object_category))
    }

    /// Adds one scene's episodes and its goals (every object of every category an episode uses).
    pub fn add_scene(&mut self, episodes: &[Episode], goals: &SceneGoals) {
        for e in episodes {
            let key = Self::goal_key(&e.scene_id, &e.object_category);
            if !self.goals_by_category.contains_key(&key)
                && let Some(objs) = goals.objects.get(&e.object_category)
            {
                self.goals_by_category.insert(key, objs.iter().filter(|o| !o.view_points.is_empty()).map(goal_record).collect());
            }
            let mut info_extra = Map::new();
            info_extra.insert("gsnav".into(), Value::Bool(true));
            self.episodes.push(EpisodeRecord {
                episode_id: format!("{}", self.episodes.len()),
                scene_id: e.scene_id.clone(),
                start_position: e.start_position,
                start_rotation: e.start_rotation,
                info: EpisodeInfo {
                    geodesic_distance: e.geodesic_distance,
                    euclidean_distance: Some(e.euclidean_distance),
                    closest_goal_object_id: Some(Value::from(e.closest_goal_object_id)),
                    extra: info_extra,
                },
                object_category: e.object_category.clone(),
                goals: Vec::new(),
                start_room: None,
                shortest_paths: None,
                extra: Map::new(),
            });
        }
    }

    /// Checks what a reader relies on: every episode's goals exist and have view points.
    pub fn validate(&self, path: &str) -> Result<(), DatasetError> {
        for e in &self.episodes {
            if !self.goals_by_category.is_empty() {
                let g = self.goals_of(e).ok_or_else(|| DatasetError::Invalid {
                    path: path.into(),
                    why: format!("episode {} has no goals_by_category entry '{}'", e.episode_id, Self::goal_key(&e.scene_id, &e.object_category)),
                })?;
                if g.iter().all(|o| o.view_points.is_empty()) {
                    return Err(DatasetError::Invalid { path: path.into(), why: format!("episode {}: no goal has view points", e.episode_id) });
                }
            }
        }
        Ok(())
    }
}

fn goal_record(o: &GoalObject) -> GoalRecord {
    let c = o.aabb.centre();
    let mut extra = Map::new();
    extra.insert("object_name_id".into(), Value::Null);
    GoalRecord {
        position: [c.x, c.y, c.z],
        radius: None,
        object_id: Value::from(o.instance_id),
        object_name: Some(format!("{}_{}", o.category, o.instance_id)),
        object_category: o.category.clone(),
        room_id: None,
        room_name: None,
        view_points: o
            .view_points
            .iter()
            .map(|v| ViewPointRecord {
                agent_state: AgentStateRecord { position: [v.position.x, v.position.y, v.position.z], rotation: yaw_to_xyzw(v.yaw_rad) },
                iou: v.visible_fraction,
            })
            .collect(),
        extra,
    }
}

/// Reads a dataset file (gzip detected by its magic bytes).
pub fn read_dataset(path: &Path) -> Result<ObjectNavDataset, DatasetError> {
    let name = path.display().to_string();
    let io = |error| DatasetError::Read { path: name.clone(), error };
    let raw = std::fs::read(path).map_err(io)?;
    let text = if raw.starts_with(&[0x1f, 0x8b]) {
        let mut s = Vec::new();
        flate2::read::GzDecoder::new(&raw[..]).read_to_end(&mut s).map_err(io)?;
        s
    } else {
        raw
    };
    serde_json::from_slice(&text).map_err(|error| DatasetError::Json { path: name, error })
}

/// Writes a dataset (gzip when the file name ends in `.gz`).
pub fn write_dataset(path: &Path, d: &ObjectNavDataset) -> Result<(), DatasetError> {
    let name = path.display().to_string();
    let json = serde_json::to_vec(d).map_err(|error| DatasetError::Json { path: name.clone(), error })?;
    let io = |error| DatasetError::Write { path: name.clone(), error };
    let f = std::fs::File::create(path).map_err(io)?;
    let mut w = std::io::BufWriter::new(f);
    if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("gz")) {
        let mut gz = flate2::write::GzEncoder::new(w, flate2::Compression::default());
        gz.write_all(&json).map_err(io)?;
        w = gz.finish().map_err(io)?;
    } else {
        w.write_all(&json).map_err(io)?;
    }
    // Dropping a BufWriter flushes it but drops the error: a full disk must not pass as written.
    w.flush().map_err(io)
}

/// Reads a Habitat split: the top-level file plus every `content/*.json.gz` beside it, merged.
pub fn load_split(top: &Path) -> Result<ObjectNavDataset, DatasetError> {
    let mut d = read_dataset(top)?;
    let content = top.parent().map_or_else(|| PathBuf::from("content"), |p| p.join("content"));
    if content.is_dir() {
        let mut files: Vec<PathBuf> = std::fs::read_dir(&content)
            .map_err(|error| DatasetError::Read { path: content.display().to_string(), error })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.to_string_lossy().ends_with(".json.gz") || p.to_string_lossy().ends_with(".json"))
            .collect();
        files.sort();
        for f in files {
            let part = read_dataset(&f)?;
            d.episodes.extend(part.episodes);
            d.goals_by_category.extend(part.goals_by_category);
            for (k, v) in part.category_to_task_category_id {
                d.category_to_task_category_id.entry(k).or_insert(v);
            }
        }
    }
    Ok(d)
}
