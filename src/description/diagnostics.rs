//! Scene-file messages in TOML's words: every error names the key path (`light[1].diffuse`) and the
//! key's own line, says what was expected as TOML calls it (integer, float, string, boolean, array,
//! table), and suggests the nearest known key or value for a misspelling.
//!
//! serde and toml phrase errors for Rust types (`invalid type: string "600", expected u32`); this module
//! rewrites those phrasings and leaves any other message as it is, prefixed with the key path.

use std::ops::Range;

use toml::Spanned;
use toml::de::{DeTable, DeValue};

/// Where each key of a document sits: its path and the byte ranges of the key and its value.
#[derive(Clone, Debug, Default)]
pub struct KeyIndex {
    keys: Vec<KeyPlace>,
}

#[derive(Clone, Debug)]
struct KeyPlace {
    path: String,
    key: Range<usize>,
    value: Range<usize>,
}

impl KeyIndex {
    /// Indexes every key of `root`, depth first in the document's order.
    pub fn new(root: &DeTable) -> KeyIndex {
        let mut keys = Vec::new();
        index_table(root, "", &mut keys);
        KeyIndex { keys }
    }

    /// The path of the innermost key whose key or value contains byte `offset`.
    pub fn path_at(&self, offset: usize) -> Option<&str> {
        self.keys
            .iter()
            .filter(|k| contains(&k.key, offset) || contains(&k.value, offset))
            .max_by_key(|k| k.path.len())
            .map(|k| k.path.as_str())
    }

    /// The spans of key `path`'s name and of its value, e.g. for `light[1].spot_cutoff`.
    pub fn spans(&self, path: &str) -> Option<(Range<usize>, Range<usize>)> {
        self.keys
            .iter()
            .find(|k| k.path == path)
            .map(|k| (k.key.clone(), k.value.clone()))
    }

    /// The path of the table whose value span starts at `offset` (a `Spanned` table's start).
    pub fn table_at(&self, offset: usize) -> Option<&str> {
        self.keys
            .iter()
            .filter(|k| k.value.start == offset || contains(&k.value, offset))
            .max_by_key(|k| k.path.len())
            .map(|k| k.path.as_str())
    }
}

fn contains(r: &Range<usize>, offset: usize) -> bool {
    r.start <= offset && offset < r.end.max(r.start + 1)
}

fn index_table(table: &DeTable, prefix: &str, out: &mut Vec<KeyPlace>) {
    for (k, v) in table {
        let path = if prefix.is_empty() {
            k.get_ref().to_string()
        } else {
            format!("{prefix}.{}", k.get_ref())
        };
        out.push(KeyPlace {
            path: path.clone(),
            key: k.span(),
            value: v.span(),
        });
        index_value(v, &path, out);
    }
}

fn index_value(v: &Spanned<DeValue>, path: &str, out: &mut Vec<KeyPlace>) {
    match v.get_ref() {
        DeValue::Table(t) => index_table(t, path, out),
        DeValue::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                if let DeValue::Table(t) = item.get_ref() {
                    let here = format!("{path}[{i}]");
                    out.push(KeyPlace {
                        path: here.clone(),
                        key: item.span(),
                        value: item.span(),
                    });
                    index_table(t, &here, out);
                }
            }
        }
        _ => {}
    }
}

/// A serde/toml message about key `path` (None: the document itself) rewritten in TOML's words.
pub fn describe(message: &str, path: Option<&str>) -> String {
    let msg = message.trim();
    let at = |s: String| match path {
        Some(p) => format!("`{p}`: {s}"),
        None => s,
    };
    // serde's "invalid type: X, expected Y" and "invalid value: X, expected Y" read the same.
    let typed = ["invalid type: ", "invalid value: "]
        .iter()
        .find_map(|p| msg.strip_prefix(p))
        .and_then(|rest| rest.split_once(", expected "));
    if let Some((found, expected)) = typed {
        return at(format!(
            "expected {}, found {}",
            expected_words(expected),
            found_words(found)
        ));
    }
    if let Some(rest) = msg.strip_prefix("invalid length ")
        && let Some((n, expected)) = rest.split_once(", expected ")
    {
        return at(format!(
            "expected {}, found {n} element{}",
            expected_words(expected),
            if n == "1" { "" } else { "s" }
        ));
    }
    if let Some(rest) = msg.strip_prefix("unknown field ") {
        let names = backticked(rest);
        if let Some((unknown, known)) = names.split_first() {
            // The path found for the span is that of the unknown key itself: report its table.
            let table = path
                .and_then(|p| p.strip_suffix(unknown.as_str()))
                .map(|p| p.trim_end_matches('.'))
                .or(path)
                .filter(|p| !p.is_empty())
                .map(table_of)
                .unwrap_or_default();
            let whose = if table.is_empty() {
                "at the top level".to_string()
            } else {
                format!("in {table}")
            };
            return match nearest(unknown, known) {
                Some(best) => format!("unknown key `{unknown}` {whose}; did you mean `{best}`?"),
                None => format!(
                    "unknown key `{unknown}` {whose} (known keys: {})",
                    known.join(", ")
                ),
            };
        }
    }
    if let Some(rest) = msg.strip_prefix("unknown variant ") {
        let names = backticked(rest);
        if let Some((unknown, known)) = names.split_first() {
            let choices = known
                .iter()
                .map(|k| format!("\"{k}\""))
                .collect::<Vec<_>>()
                .join(", ");
            return at(match nearest(unknown, known) {
                Some(best) => {
                    format!("unknown value \"{unknown}\"; did you mean \"{best}\"? ({choices})")
                }
                None => format!("unknown value \"{unknown}\"; expected one of {choices}"),
            });
        }
    }
    if let Some(rest) = msg.strip_prefix("missing field ")
        && let Some(name) = backticked(rest).first()
    {
        return match path {
            Some(p) => format!("{} is missing the key `{name}`", table_of(p)),
            None if matches!(name.as_str(), "image" | "camera") => {
                format!("the scene has no [{name}] table")
            }
            None => format!("missing key `{name}`"),
        };
    }
    at(msg.to_string())
}

/// `[image]` for `image`, `` `light[1]` `` for the second `[[light]]`.
fn table_of(path: &str) -> String {
    if path.ends_with(']') {
        format!("`{path}`")
    } else {
        format!("[{path}]")
    }
}

/// The names between backticks in `s`, in order.
fn backticked(s: &str) -> Vec<String> {
    s.split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

/// The known name nearest to `word`, when it is near enough to be a likely misspelling.
pub fn nearest<'a>(word: &str, known: &'a [String]) -> Option<&'a str> {
    known
        .iter()
        .map(|k| (strsim::normalized_damerau_levenshtein(word, k), k))
        .filter(|(score, _)| *score >= 0.6)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, k)| k.as_str())
}

/// serde's name of an expected type → TOML's.
fn expected_words(expected: &str) -> String {
    let e = expected.trim();
    match e {
        "u8" | "u16" | "u32" | "u64" | "usize" => "a non-negative integer".into(),
        "i8" | "i16" | "i32" | "i64" | "isize" => "an integer".into(),
        "f32" | "f64" => "a number (integer or float)".into(),
        "a boolean" | "bool" => "a boolean (true or false)".into(),
        "a string" | "a borrowed string" => "a string".into(),
        "a sequence" => "an array".into(),
        _ => {
            if let Some(n) = e.strip_prefix("an array of length ") {
                return format!("an array of {n} numbers");
            }
            if e.starts_with("struct ") || e == "a map" {
                return "a table".into();
            }
            if e.starts_with("enum ") {
                return "a string".into();
            }
            e.to_string()
        }
    }
}

/// serde's description of a found value → TOML's.
fn found_words(found: &str) -> String {
    let f = found.trim();
    let quoted = |prefix: &str| {
        f.strip_prefix(prefix)
            .map(|v| v.trim().trim_matches('`').to_string())
    };
    if let Some(v) = quoted("string ") {
        return format!("a string ({v})");
    }
    if let Some(v) = quoted("integer ") {
        // serde names integers beyond 64 bits by their Rust type: "integer `1e20-ish` as i128".
        if let Some((digits, _)) = v.split_once("` as ") {
            return format!("an integer beyond 64 bits ({digits})");
        }
        return format!("an integer ({v})");
    }
    if let Some(v) = quoted("floating point ") {
        return format!("a float ({v})");
    }
    if let Some(v) = quoted("boolean ") {
        return format!("a boolean ({v})");
    }
    match f {
        "sequence" => "an array".into(),
        "map" => "a table".into(),
        _ => f.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integers_beyond_64_bits_are_named_plainly() {
        assert_eq!(
            describe(
                "invalid type: integer `99999999999999999999` as i128, expected u32",
                Some("image.width")
            ),
            "`image.width`: expected a non-negative integer, found an integer beyond 64 bits (99999999999999999999)"
        );
    }

    #[test]
    fn rust_type_names_become_toml_words() {
        assert_eq!(
            describe(
                "invalid type: string \"600\", expected u32",
                Some("image.width")
            ),
            "`image.width`: expected a non-negative integer, found a string (\"600\")"
        );
        assert_eq!(
            describe("invalid type: sequence, expected f64", Some("camera.fov_y")),
            "`camera.fov_y`: expected a number (integer or float), found an array"
        );
        assert_eq!(
            describe(
                "invalid length 2, expected an array of length 3",
                Some("light[0].position")
            ),
            "`light[0].position`: expected an array of 3 numbers, found 2 elements"
        );
        assert_eq!(
            describe(
                "invalid value: integer `-1`, expected u32",
                Some("image.samples")
            ),
            "`image.samples`: expected a non-negative integer, found an integer (-1)"
        );
    }

    #[test]
    fn misspellings_get_the_nearest_name() {
        assert_eq!(
            describe(
                "unknown field `shinyness`, expected one of `name`, `emission`, `ambient`, `diffuse`, `specular`, `shininess`",
                Some("material[0]")
            ),
            "unknown key `shinyness` in `material[0]`; did you mean `shininess`?"
        );
        assert_eq!(
            describe(
                "unknown variant `gourad`, expected one of `flat`, `gouraud`, `phong`",
                Some("image.shading")
            ),
            "`image.shading`: unknown value \"gourad\"; did you mean \"gouraud\"? (\"flat\", \"gouraud\", \"phong\")"
        );
        // Nothing near: the known keys are listed instead of a guess.
        let m = describe(
            "unknown field `zzz`, expected one of `width`, `height`",
            Some("image"),
        );
        assert_eq!(
            m,
            "unknown key `zzz` in [image] (known keys: width, height)"
        );
    }
}
