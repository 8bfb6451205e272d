//! Changes to a scene description from the command line, applied before the scene is read.
//!
//! ```text
//! phongrt render scene.toml --size 64x48 --samples 4 --set camera.fov_y=20 \
//!     --set image.shading=gouraud --set 'light[1].diffuse=[1, 0, 0]' --set 'object[2].material="red"'
//! ```
//!
//! A key is a TOML path: table names and keys joined by dots, and `name[i]` for the i-th (0-based, in
//! file order) `[[name]]` table. A value is a TOML value (`20`, `[1, 0, 0]`, `"red"`, `true`); a bare
//! word that is not TOML (`gouraud`) is taken as a string. `--size WxH` is `image.width` and
//! `image.height`, `--samples N` is `image.samples`.
//!
//! Overrides change the parsed TOML tree, not the scene: a key that the file lacks is added, so every
//! rule of the format (unknown keys, types, ranges) applies to an override as to the file, and an error
//! in an override names the override (`--set camera.fov_y=500: ...`) instead of a line.

use std::ops::Range;

use toml::Spanned;
use toml::de::{DeArray, DeTable, DeValue};

/// One step of a key path: `light` or `light[1]`.
#[derive(Clone, Debug, PartialEq, Eq)]
struct Step {
    name: String,
    index: Option<usize>,
}

/// One override: where it came from (for messages and hashes), its key path and its value's text.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Override {
    origin: String,
    key: String,
    path: Vec<Step>,
    value: String,
}

/// The overrides of one run, in the order given (a later one wins over an earlier one).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Overrides {
    list: Vec<Override>,
}

impl Overrides {
    /// Adds `KEY=VALUE` as given to `--set`.
    pub fn set(&mut self, arg: &str) -> Result<(), String> {
        let (key, value) = arg
            .split_once('=')
            .ok_or_else(|| format!("--set {arg}: expected KEY=VALUE, e.g. camera.fov_y=20"))?;
        self.push(format!("--set {arg}"), key.trim(), value.trim())
    }

    /// `--samples N`.
    pub fn samples(&mut self, n: u32) {
        self.push(format!("--samples {n}"), "image.samples", &n.to_string())
            .expect("a fixed key path");
    }

    /// `--size WxH`.
    pub fn size(&mut self, width: u32, height: u32) {
        let origin = format!("--size {width}x{height}");
        self.push(origin.clone(), "image.width", &width.to_string())
            .expect("a fixed key path");
        self.push(origin, "image.height", &height.to_string())
            .expect("a fixed key path");
    }

    /// Adds `key = value` from somewhere other than the command line; `origin` names it in messages.
    pub fn add(&mut self, origin: &str, key: &str, value: &str) -> Result<(), String> {
        self.push(origin.to_string(), key, value)
    }

    fn push(&mut self, origin: String, key: &str, value: &str) -> Result<(), String> {
        let path = parse_path(key).map_err(|m| {
            // A hostile key can be megabytes long: the message shows its start.
            let shown: String = origin.chars().take(80).collect();
            let more = if shown.len() < origin.len() {
                "…"
            } else {
                ""
            };
            format!("{shown}{more}: {m}")
        })?;
        if value.is_empty() {
            return Err(format!("{origin}: the value is empty"));
        }
        self.list.push(Override {
            origin,
            key: key.to_string(),
            path,
            value: value.to_string(),
        });
        Ok(())
    }

    /// Adds `other`'s overrides after these (they win where both set a key).
    pub fn append(&mut self, other: &Overrides) {
        self.list.extend(other.list.iter().cloned());
    }

    /// Splits off the overrides of table `table` (`table.key=value`): their keys after the dot, values
    /// (a quoted TOML string unquoted) and origins, and the overrides that remain.
    pub fn split_table(&self, table: &str) -> (Vec<(String, String, String)>, Overrides) {
        let mut taken = Vec::new();
        let mut rest = Overrides::default();
        for o in &self.list {
            match o.key.strip_prefix(table).and_then(|k| k.strip_prefix('.')) {
                Some(k) => {
                    let v = o.value.trim();
                    let v = v
                        .strip_prefix('"')
                        .and_then(|v| v.strip_suffix('"'))
                        .unwrap_or(v);
                    taken.push((k.to_string(), v.to_string(), o.origin.clone()));
                }
                None => rest.list.push(o.clone()),
            }
        }
        (taken, rest)
    }

    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// The overrides as one line, `key=value` separated by spaces, in order: for hashes and headers.
    pub fn canonical(&self) -> String {
        let parts: Vec<String> = self
            .list
            .iter()
            .map(|o| format!("{}={}", o.key, o.value))
            .collect();
        parts.join(" ")
    }

    /// Each override's key path and value text, in order: for hashes that keep every field apart
    /// (the one-line [`Overrides::canonical`] cannot tell `--set 'a=1 b=2'` from two `--set`s).
    pub fn pairs(&self) -> impl Iterator<Item = (&str, &str)> {
        self.list.iter().map(|o| (o.key.as_str(), o.value.as_str()))
    }

    /// Where override number `i` came from, e.g. `--set camera.fov_y=20`.
    pub fn origin(&self, i: usize) -> Option<&str> {
        self.list.get(i).map(|o| o.origin.as_str())
    }

    /// Applies the overrides to a parsed TOML document. Override `i`'s values get the span
    /// `base + i .. base + i + 1` (past the end of the file's text, so that a message about them can
    /// name the override instead of a line; see [`Overrides::origin`]).
    pub(crate) fn apply<'i>(&'i self, root: &mut DeTable<'i>, base: usize) -> Result<(), String> {
        for (i, o) in self.list.iter().enumerate() {
            let span = base + i..base + i + 1;
            let value = parse_value(&o.value, span.clone());
            set_path(root, &o.path, value, span).map_err(|m| format!("{}: {m}", o.origin))?;
        }
        Ok(())
    }
}

/// The most levels a `--set` key may have. The description's keys are at most four deep
/// (`object[0].gltf.camera`); the limit keeps a hostile key of 30,000 levels from building (and
/// later walking and dropping) a tree that deep, which overflows the stack.
pub const MAX_KEY_DEPTH: usize = 32;

/// `camera.fov_y`, `light[1].diffuse` → steps.
fn parse_path(key: &str) -> Result<Vec<Step>, String> {
    let depth = key.split('.').count();
    if depth > MAX_KEY_DEPTH {
        return Err(format!(
            "the key has {depth} levels; at most {MAX_KEY_DEPTH} are allowed"
        ));
    }
    let mut steps = Vec::new();
    for part in key.split('.') {
        let (name, index) = match part.split_once('[') {
            Some((name, rest)) => {
                let digits = rest
                    .strip_suffix(']')
                    .ok_or_else(|| format!("`{part}`: expected NAME[INDEX]"))?;
                let i: usize = digits
                    .parse()
                    .map_err(|_| format!("`{part}`: the index must be a number 0, 1, 2, ..."))?;
                (name, Some(i))
            }
            None => (part, None),
        };
        let ok = !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !ok {
            return Err(format!(
                "`{key}` is not a key path (expected e.g. camera.fov_y or light[1].diffuse)"
            ));
        }
        steps.push(Step {
            name: name.to_string(),
            index,
        });
    }
    Ok(steps)
}

/// A TOML value, or a bare word taken as a string; every span set to `span`.
fn parse_value(text: &str, span: Range<usize>) -> Spanned<DeValue<'_>> {
    match DeValue::parse(text) {
        Ok(v) => respan(v, &span),
        Err(_) => Spanned::new(span, DeValue::String(text.into())),
    }
}

/// `v` with its span and the spans of everything inside it replaced by `span`.
fn respan<'i>(v: Spanned<DeValue<'i>>, span: &Range<usize>) -> Spanned<DeValue<'i>> {
    let inner = match v.into_inner() {
        DeValue::Array(items) => {
            let mut out = DeArray::new();
            for item in items.iter() {
                out.push(respan(item.clone(), span));
            }
            DeValue::Array(out)
        }
        DeValue::Table(t) => {
            let mut out = DeTable::new();
            for (k, item) in t {
                out.insert(
                    Spanned::new(span.clone(), k.into_inner()),
                    respan(item, span),
                );
            }
            DeValue::Table(out)
        }
        other => other,
    };
    Spanned::new(span.clone(), inner)
}

/// Sets `path` in `root` to `value`, creating plain tables on the way; `[[name]]` tables must exist.
fn set_path<'i>(
    root: &mut DeTable<'i>,
    path: &[Step],
    value: Spanned<DeValue<'i>>,
    span: Range<usize>,
) -> Result<(), String> {
    let (last, parents) = path.split_last().expect("a path has at least one step");
    let mut table = root;
    let mut here = String::new();
    for step in parents {
        table = child_table(table, step, &here, &span)?;
        if !here.is_empty() {
            here.push('.');
        }
        here.push_str(&step_name(step));
    }
    match last.index {
        None => {
            table.insert(Spanned::new(span, last.name.clone().into()), value);
            Ok(())
        }
        Some(i) => {
            let item = table
                .get_mut(last.name.as_str())
                .ok_or_else(|| format!("there is no `{}` here to index", last.name))?;
            match item.get_mut() {
                DeValue::Array(a) if i < a.len() => {
                    if let Some(slot) = a.get_mut(i) {
                        *slot = value;
                    }
                    Ok(())
                }
                DeValue::Array(a) => Err(format!(
                    "`{}` has {} elements (0..{}), so [{i}] does not exist",
                    last.name,
                    a.len(),
                    a.len()
                )),
                _ => Err(format!("`{}` is not an array", last.name)),
            }
        }
    }
}

fn step_name(step: &Step) -> String {
    match step.index {
        Some(i) => format!("{}[{i}]", step.name),
        None => step.name.clone(),
    }
}

/// The table `step` names inside `table`.
fn child_table<'t, 'i>(
    table: &'t mut DeTable<'i>,
    step: &Step,
    here: &str,
    span: &Range<usize>,
) -> Result<&'t mut DeTable<'i>, String> {
    let inside = if here.is_empty() {
        String::new()
    } else {
        format!(" in `{here}`")
    };
    if !table.contains_key(step.name.as_str()) {
        if let Some(i) = step.index {
            return Err(format!(
                "the scene has no [[{}]] tables, so `{}[{i}]` does not exist",
                step.name, step.name
            ));
        }
        table.insert(
            Spanned::new(span.clone(), step.name.clone().into()),
            Spanned::new(span.clone(), DeValue::Table(DeTable::new())),
        );
    }
    let item = table
        .get_mut(step.name.as_str())
        .expect("present or just inserted");
    let item = match step.index {
        Some(i) => match item.get_mut() {
            DeValue::Array(a) => {
                let n = a.len();
                match a.get_mut(i) {
                    Some(x) => x,
                    None => {
                        return Err(format!(
                            "the scene has {n} [[{}]] table{} (indices 0..{n}), so `{}[{i}]` does not exist",
                            step.name,
                            if n == 1 { "" } else { "s" },
                            step.name
                        ));
                    }
                }
            }
            _ => return Err(format!("`{}`{inside} is not an array", step.name)),
        },
        None => {
            if let DeValue::Array(a) = item.get_ref() {
                let of_tables = a
                    .iter()
                    .next()
                    .is_some_and(|x| matches!(x.get_ref(), DeValue::Table(_)));
                return Err(if of_tables {
                    format!(
                        "`{}` is a list of [[{}]] tables: say which, e.g. `{}[0]`",
                        step.name, step.name, step.name
                    )
                } else {
                    format!(
                        "`{}`{inside} is a value (an array), not a table: set it whole, e.g. `{}=[1, 2, 3]`",
                        step.name,
                        step_name(step)
                    )
                });
            }
            item
        }
    };
    match item.get_mut() {
        DeValue::Table(t) => Ok(t),
        _ => Err(format!(
            "`{}`{inside} is a value, not a table",
            step_name(step)
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_parse_and_bad_paths_are_refused() {
        assert_eq!(
            parse_path("light[1].diffuse").unwrap(),
            vec![
                Step {
                    name: "light".into(),
                    index: Some(1)
                },
                Step {
                    name: "diffuse".into(),
                    index: None
                }
            ]
        );
        for bad in ["", "a..b", "light[x].diffuse", "light[1", "a b", ".x"] {
            assert!(parse_path(bad).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn bare_words_become_strings_and_toml_values_keep_their_type() {
        let v = parse_value("gouraud", 10..11);
        assert!(matches!(v.get_ref(), DeValue::String(s) if s == "gouraud"));
        assert_eq!(v.span(), 10..11);
        let v = parse_value("[1, 0, 0]", 10..11);
        match v.get_ref() {
            DeValue::Array(a) => {
                assert_eq!(a.len(), 3);
                assert!(a.iter().all(|x| x.span() == (10..11)));
            }
            _ => panic!("not an array"),
        }
        assert!(matches!(
            parse_value("20", 0..1).get_ref(),
            DeValue::Integer(_)
        ));
        assert!(matches!(
            parse_value("\"red\"", 0..1).get_ref(),
            DeValue::String(s) if s == "red"
        ));
    }
}
