//! Navigator configuration files (TOML).

use anyhow::Result;
use gsnav_core::navigator::NavigatorConfig;
use std::path::Path;

pub fn load(path: &Path) -> Result<NavigatorConfig> {
    anyhow::bail!("config files are not read yet ({})", path.display())
}
