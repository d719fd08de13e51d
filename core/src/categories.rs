//! Category names: the ObjectNav targets and how other names map onto them. Planners,
//! detectors and the verifier compare names only through [`objectnav_category`].

/// The six ObjectNav target categories of HM3D (Habitat's challenge).
pub const OBJECTNAV_CATEGORIES: [&str; 6] = ["chair", "bed", "plant", "toilet", "tv_monitor", "sofa"];

/// The ObjectNav name of a category or detector class (COCO names and common synonyms):
/// couch -> sofa, tv / television / monitor -> tv_monitor, potted plant -> plant; others
/// lower-case with `_` for spaces and dashes.
#[must_use]
pub fn objectnav_category(name: &str) -> String {
    match name.trim().to_ascii_lowercase().replace([' ', '-'], "_").as_str() {
        "couch" => "sofa".into(),
        "tv" | "tvmonitor" | "television" | "monitor" => "tv_monitor".into(),
        "potted_plant" | "pottedplant" => "plant".into(),
        other => other.to_string(),
    }
}

/// Categories that say nothing about the room (structure, not furniture).
#[must_use]
pub fn is_structure(category: &str) -> bool {
    matches!(category, "wall" | "floor" | "ceiling" | "door" | "window" | "stairs" | "column" | "beam" | "unknown" | "void" | "")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synonyms_map_to_the_objectnav_names() {
        assert_eq!(objectnav_category("Couch"), "sofa");
        assert_eq!(objectnav_category("tv"), "tv_monitor");
        assert_eq!(objectnav_category("potted plant"), "plant");
        assert_eq!(objectnav_category("Chest-of drawers"), "chest_of_drawers");
        assert!(OBJECTNAV_CATEGORIES.iter().all(|c| objectnav_category(c) == *c));
        assert!(is_structure("wall") && !is_structure("chair"));
    }
}
