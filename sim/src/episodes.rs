//! ObjectNav goals and episodes (placeholder, filled in below).

/// HM3D ObjectNav categories with their task ids (chair 0 ... sofa 5).
pub const HM3D_CATEGORIES: [&str; 6] = ["chair", "bed", "plant", "toilet", "tv_monitor", "sofa"];
