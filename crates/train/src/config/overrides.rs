//! A configuration from a preset name or a TOML file, back to TOML, and `key=value` overrides.

use super::*;
use crate::error::{Result, TrainError};

impl TrainConfig {
    /// A preset name, or the path of a TOML file.
    pub fn from_name_or_file(spec: &str) -> Result<Self> {
        if PRESETS.contains(&spec) {
            return Self::preset(spec);
        }
        let path = std::path::Path::new(spec);
        let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
        Self::from_toml(&text).map_err(|e| TrainError::Config(format!("{spec}: {e}")))
    }

    /// Parse and validate TOML.
    pub fn from_toml(text: &str) -> Result<Self> {
        let c: Self = toml::from_str(text).map_err(|e| TrainError::Config(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// Serialise to TOML.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| TrainError::Config(e.to_string()))
    }

    /// Apply `key=value` overrides, keys dotted paths into the TOML document
    /// (`optimizer.lr=3e-4`, `model.dim=64`, `limits.max_minutes=5`). The value is parsed as a
    /// TOML value (number, boolean, string, array), or taken as a string when that fails.
    pub fn with_overrides<S: AsRef<str>>(&self, sets: &[S]) -> Result<Self> {
        if sets.is_empty() {
            return Ok(self.clone());
        }
        let mut doc: toml::Table = toml::Table::try_from(self)
            .map_err(|e| TrainError::Config(format!("cannot represent the config: {e}")))?;
        for set in sets {
            let set = set.as_ref();
            let (key, raw) = set.split_once('=').ok_or_else(|| {
                TrainError::Config(format!("override `{set}` is not of the form key=value"))
            })?;
            let value = parse_value(raw.trim());
            let parts: Vec<&str> = key.trim().split('.').collect();
            let mut table = &mut doc;
            for (i, part) in parts.iter().enumerate() {
                if i + 1 == parts.len() {
                    table.insert((*part).to_string(), value.clone());
                } else {
                    let next = table
                        .entry((*part).to_string())
                        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                    table = next.as_table_mut().ok_or_else(|| {
                        TrainError::Config(format!(
                            "override `{set}`: `{}` is not a table",
                            parts[..=i].join(".")
                        ))
                    })?;
                }
            }
        }
        let c: Self = doc.try_into().map_err(|e| {
            TrainError::Config(format!(
                "after overrides {sets:?}: {e}",
                sets = sets.iter().map(|s| s.as_ref()).collect::<Vec<_>>()
            ))
        })?;
        c.validate()?;
        Ok(c)
    }
}

fn parse_value(raw: &str) -> toml::Value {
    match format!("v = {raw}").parse::<toml::Table>() {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(raw.into())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}
