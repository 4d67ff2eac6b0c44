//! Edits to a scenario before it is resolved: the one place where a scenario changes after it
//! was written.
//!
//! Every caller that runs a scenario other than exactly as its file says — a sweep point's
//! values, Python's `overrides=` and `duration=`, `forcetrack run --duration`, `compare`'s
//! laws — describes the change as an [`Edits`] and loads through [`Edits::load`]. The edits are
//! applied before [`Scenario::resolve`], so every check of the loaded scenario (gains, paths,
//! the robot, the start pose) sees the edited values, and a [`LoadedScenario`] never changes
//! after it was checked.
//!
//! Two levels, in this order:
//! 1. **Overrides** by dotted path (`controller.kf`, `faults.0.start`: a numeric part indexes
//!    an array), set on the file's TOML table ([`set_dotted`]), which is then written back as
//!    text: the run's [`LoadedScenario::hash`] is the edited text's, so two different sets of
//!    overrides never share a hash.
//! 2. **Typed edits** on the parsed [`Scenario`]: a cut of the duration (never longer than the
//!    file's), the law on the constrained axis, the task frame (the fixed frame drops the
//!    surface frame's path and normal orientation), and `expect_unstable`. These leave the hash
//!    as the file's (or the overridden text's): the same input, run shorter, under another law
//!    or in another frame.

use std::path::Path;

use crate::error::{Result, SimError};
use crate::scenario::{LawSpec, LoadedScenario, RealizationSpec, Scenario, sc_err};
use crate::task::{Frame, Orientation};

/// Where a scenario's text comes from.
#[derive(Debug, Clone, Copy)]
pub enum Source<'a> {
    /// A file, read here (its folder anchors the relative paths inside it).
    File(&'a Path),
    /// Text in memory, as if read from `path` (which names it in errors and anchors its
    /// relative paths).
    Text {
        /// The scenario file's text.
        text: &'a str,
        /// The path it stands for.
        path: &'a Path,
    },
}

impl Source<'_> {
    /// The path that names the scenario in errors.
    pub fn path(&self) -> &Path {
        match self {
            Source::File(p) => p,
            Source::Text { path, .. } => path,
        }
    }
}

/// The changes made to a scenario before it is resolved (see the [module docs](self)). The
/// default changes nothing.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Edits {
    /// Dotted-path overrides of the file's keys, applied in order ([`set_dotted`]). Default:
    /// none.
    pub overrides: Vec<(String, toml::Value)>,
    /// Simulate at most this many seconds (`min` with the file's `duration`; must be finite
    /// and > 0). Default: `None`, the whole duration.
    pub max_duration: Option<f64>,
    /// The law on the constrained axis, and its realization where the law has one (`None`
    /// keeps the file's realization). Default: `None`, the file's law.
    pub law: Option<(LawSpec, Option<RealizationSpec>)>,
    /// The task frame (`task.frame`). [`Frame::Fixed`] also drops what only the surface frame
    /// has: `task.path` and `task.orientation` (back to the default, held), so a surface-frame
    /// scenario runs as the paper's fixed axis `into_wall` with its straight `task.motion`
    /// (what `compare` puts beside the surface frame). [`Frame::Surface`] sets the frame only:
    /// the path defaults to a line along `motion.along`. Default: `None`, the file's frame.
    pub frame: Option<Frame>,
    /// Run even where the stability check predicts instability (sets `expect_unstable`).
    /// Default: false, the file's setting.
    pub expect_unstable: bool,
}

impl Edits {
    /// Edits that only cut the duration (`forcetrack run --duration`).
    pub fn duration(max_duration: Option<f64>) -> Self {
        Self {
            max_duration,
            ..Self::default()
        }
    }

    /// Whether these edits change nothing.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }

    /// Reads the scenario, applies the edits, validates and loads it and everything it names.
    /// Errors name the file and the key: an override that cannot be set is
    /// [`SimError::Override`], everything else as [`Scenario::resolve`] reports it.
    pub fn load(&self, source: Source<'_>) -> Result<LoadedScenario> {
        let path = source.path();
        let file_text;
        let text = match source {
            Source::File(p) => {
                file_text = std::fs::read_to_string(p).map_err(|source| SimError::Io {
                    path: p.to_path_buf(),
                    source,
                })?;
                file_text.as_str()
            }
            Source::Text { text, .. } => text,
        };
        let edited;
        let text = if self.overrides.is_empty() {
            text
        } else {
            edited = self.override_text(text, path)?;
            edited.as_str()
        };
        let mut scenario: Scenario = crate::error::parse_toml(text, path, sc_err)?;
        self.apply_typed(&mut scenario, path)?;
        scenario.resolve_hashed(path, text)
    }

    /// The scenario's text with the overrides set: the file's table, each override set by
    /// [`set_dotted`], written back as TOML.
    pub fn override_text(&self, text: &str, path: &Path) -> Result<String> {
        let table = self.overridden_table(text, path)?;
        toml::to_string(&table).map_err(|e| sc_err(path, "toml", e.to_string()))
    }

    /// The file's table with the overrides set.
    fn overridden_table(&self, text: &str, path: &Path) -> Result<toml::Table> {
        let mut table: toml::Table = crate::error::parse_toml(text, path, sc_err)?;
        for (key, value) in &self.overrides {
            set_override(&mut table, key, value.clone(), path)?;
        }
        Ok(table)
    }

    /// A scenario text that, loaded as it is, gives what [`load`](Self::load) gives (the
    /// same values; its hash is this text's): the overrides set, then the typed edits written
    /// into the table. What a worker that has only text (a Ray task) is given.
    pub fn to_text(&self, text: &str, path: &Path) -> Result<String> {
        let mut table = self.overridden_table(text, path)?;
        if let Some(d) = self.max_duration {
            check_duration(d, path)?;
            let current = table
                .get("duration")
                .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)));
            if let Some(c) = current {
                table.insert("duration".into(), toml::Value::Float(d.min(c)));
            }
        }
        let typed = |e: toml::ser::Error| sc_err(path, "toml", e.to_string());
        if let Some((law, realization)) = self.law {
            let law = toml::Value::try_from(law).map_err(typed)?;
            set_override(&mut table, "controller.law", law, path)?;
            if let Some(r) = realization {
                let r = toml::Value::try_from(r).map_err(typed)?;
                set_override(&mut table, "controller.realization", r, path)?;
            }
        }
        if let Some(frame) = self.frame {
            set_frame_in_table(&mut table, frame, path)?;
        }
        if self.expect_unstable {
            table.insert("expect_unstable".into(), toml::Value::Boolean(true));
        }
        toml::to_string(&table).map_err(|e| sc_err(path, "toml", e.to_string()))
    }

    /// The typed edits, on the parsed scenario.
    fn apply_typed(&self, scenario: &mut Scenario, path: &Path) -> Result<()> {
        if let Some(d) = self.max_duration {
            check_duration(d, path)?;
            scenario.duration = d.min(scenario.duration);
        }
        if let Some((law, realization)) = self.law {
            scenario.controller.law = law;
            if let Some(r) = realization {
                scenario.controller.realization = r;
            }
        }
        if let Some(frame) = self.frame {
            let task = &mut scenario.task;
            task.frame = frame;
            if frame == Frame::Fixed {
                task.path = None;
                task.orientation = Orientation::Held;
            }
        }
        if self.expect_unstable {
            scenario.expect_unstable = true;
        }
        Ok(())
    }
}

/// [`Edits::frame`] written into a scenario's table: `task.frame` set, and for the fixed
/// frame `task.path` and `task.orientation` removed.
fn set_frame_in_table(table: &mut toml::Table, frame: Frame, path: &Path) -> Result<()> {
    let name = toml::Value::try_from(frame).map_err(|e| sc_err(path, "toml", e.to_string()))?;
    set_override(table, "task.frame", name, path)?;
    if frame == Frame::Fixed
        && let Some(toml::Value::Table(task)) = table.get_mut("task")
    {
        task.remove("path");
        task.remove("orientation");
    }
    Ok(())
}

/// [`set_dotted`], its error a [`SimError::Override`] naming `path` and `key`.
fn set_override(table: &mut toml::Table, key: &str, value: toml::Value, path: &Path) -> Result<()> {
    set_dotted(table, key, value).map_err(|message| SimError::Override {
        file: path.to_path_buf(),
        key: key.into(),
        message,
    })
}

/// A duration cut must be a positive number of seconds.
fn check_duration(d: f64, path: &Path) -> Result<()> {
    if d.is_finite() && d > 0.0 {
        Ok(())
    } else {
        Err(sc_err(
            path,
            "duration",
            format!("cut to {d}: must be a positive number of seconds"),
        ))
    }
}

/// Sets the dotted `key` of `table` to `value`, creating the tables on the way; a numeric part
/// indexes an array (`faults.0.start`). The error says which part cannot be set and why.
pub fn set_dotted(
    table: &mut toml::Table,
    key: &str,
    value: toml::Value,
) -> std::result::Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err("an empty part in the dotted key".into());
    }
    let Some((last, parents)) = parts.split_last() else {
        return Err("empty key".into());
    };
    let mut root = toml::Value::Table(std::mem::take(table));
    let result = set_in(&mut root, &parts, parents, last, value);
    if let toml::Value::Table(t) = root {
        *table = t;
    }
    result
}

/// [`set_dotted`]'s walk: `parents` then `last`, the parts of `parts`.
fn set_in(
    root: &mut toml::Value,
    parts: &[&str],
    parents: &[&str],
    last: &str,
    value: toml::Value,
) -> std::result::Result<(), String> {
    let index = |a: &mut Vec<toml::Value>, part: &str, of: &str| {
        let n = a.len();
        part.parse::<usize>()
            .ok()
            .filter(|&j| j < n)
            .ok_or_else(|| format!("`{of}` is a list of {n}: `{part}` is not an index into it"))
    };
    let mut cur = root;
    for (i, part) in parents.iter().enumerate() {
        let here = parts[..=i].join(".");
        cur = match cur {
            toml::Value::Table(t) => t
                .entry((*part).to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new())),
            toml::Value::Array(a) => {
                let j = index(a, part, &parts[..i].join("."))?;
                &mut a[j]
            }
            other => {
                return Err(format!(
                    "`{}` is a {}, not a table: `{here}` cannot be set",
                    parts[..i].join("."),
                    other.type_str()
                ));
            }
        };
    }
    match cur {
        toml::Value::Table(t) => {
            t.insert(last.to_string(), value);
            Ok(())
        }
        toml::Value::Array(a) => {
            let j = index(a, last, &parents.join("."))?;
            a[j] = value;
            Ok(())
        }
        other => Err(format!(
            "`{}` is a {}, not a table",
            parents.join("."),
            other.type_str()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> toml::Table {
        text.parse().expect("test TOML")
    }

    #[test]
    fn sets_nested_keys_creating_tables() {
        let mut t = table("a = 1\n[b]\nc = 2\n");
        set_dotted(&mut t, "b.c", toml::Value::Integer(3)).expect("set");
        set_dotted(&mut t, "x.y.z", toml::Value::Boolean(true)).expect("set");
        assert_eq!(t["b"]["c"].as_integer(), Some(3));
        assert_eq!(t["x"]["y"]["z"].as_bool(), Some(true));
        assert_eq!(t["a"].as_integer(), Some(1));
    }

    #[test]
    fn numeric_parts_index_arrays() {
        let mut t = table("[[faults]]\nstart = 1.0\n[[faults]]\nstart = 2.0\n");
        set_dotted(&mut t, "faults.1.start", toml::Value::Float(5.0)).expect("set");
        assert_eq!(t["faults"][1]["start"].as_float(), Some(5.0));
        assert_eq!(t["faults"][0]["start"].as_float(), Some(1.0));
        let e =
            set_dotted(&mut t, "faults.2.start", toml::Value::Float(5.0)).expect_err("must fail");
        assert_eq!(e, "`faults` is a list of 2: `2` is not an index into it");
        let e = set_dotted(&mut t, "faults.x", toml::Value::Float(5.0)).expect_err("must fail");
        assert_eq!(e, "`faults` is a list of 2: `x` is not an index into it");
    }

    #[test]
    fn refuses_keys_inside_values_and_empty_parts() {
        let mut t = table("a = 1\n");
        let before = t.clone();
        let e = set_dotted(&mut t, "a.b", toml::Value::Integer(2)).expect_err("must fail");
        assert_eq!(e, "`a` is a integer, not a table");
        let e = set_dotted(&mut t, "a.b.c", toml::Value::Integer(2)).expect_err("must fail");
        assert_eq!(e, "`a` is a integer, not a table: `a.b` cannot be set");
        let e = set_dotted(&mut t, "a..b", toml::Value::Integer(2)).expect_err("must fail");
        assert_eq!(e, "an empty part in the dotted key");
        // A failed edit leaves the table as it was.
        assert_eq!(t, before);
    }

    const SURFACE: &str = r#"
name = "s"
[task]
frame = "surface"
orientation = "normal"
[task.path]
kind = "line"
speed = 0.05
"#;

    #[test]
    fn the_fixed_frame_drops_the_path_and_the_orientation() {
        let edits = Edits {
            frame: Some(Frame::Fixed),
            ..Edits::default()
        };
        assert!(!edits.is_empty());
        let text = edits.to_text(SURFACE, Path::new("s.toml")).expect("text");
        let t = table(&text);
        assert_eq!(t["task"]["frame"].as_str(), Some("fixed"));
        assert!(t["task"].get("path").is_none(), "{text}");
        assert!(t["task"].get("orientation").is_none(), "{text}");
        assert_eq!(t["name"].as_str(), Some("s"));
        // The surface frame keeps the file's path and orientation.
        let edits = Edits {
            frame: Some(Frame::Surface),
            ..Edits::default()
        };
        let t = table(&edits.to_text(SURFACE, Path::new("s.toml")).expect("text"));
        assert_eq!(t["task"]["frame"].as_str(), Some("surface"));
        assert_eq!(t["task"]["orientation"].as_str(), Some("normal"));
        assert_eq!(t["task"]["path"]["speed"].as_float(), Some(0.05));
    }

    #[test]
    fn default_edits_are_empty() {
        assert!(Edits::default().is_empty());
        assert!(Edits::duration(None).is_empty());
        assert!(!Edits::duration(Some(1.0)).is_empty());
    }
}
