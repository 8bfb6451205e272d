//! Job lists for `phongrt batch`: any input that is not a `.toml` scene or a folder. One scene per
//! line, a path relative to the list's folder (in double quotes if it has spaces), then optional
//! `key=value` settings; `#` starts a comment, blank lines are skipped.
//!
//! ```text
//! # figures for chapter 3
//! figs/a.toml width=320 height=240 samples=4
//! "figs/with space.toml" shading=flat aovs=depth,normal output=ch3/flat.exr
//! ```
//!
//! `width`, `height`, `samples`, `shading` and `aovs` (comma-separated) are overrides of the
//! description keys `image.width` ... `image.aovs` ([`Overrides`], applied after the command line's
//! `--size`, `--samples` and `--set`); `output` is the output name relative to OUTDIR. Without it a
//! line's output is its path as written with `.toml` → `.exr` (its file name when the path is absolute
//! or climbs with `..`).

use std::path::{Component, Path, PathBuf};

use crate::description::overrides::Overrides;
use crate::error::{Error, Result};

/// One scene of the batch: a job-list line, or a scene named on the command line or found in a folder
/// (then without overrides).
#[derive(Clone, Debug)]
pub struct Job {
    pub scene: PathBuf,
    /// Output name relative to OUTDIR (ends in `.exr`).
    pub name: PathBuf,
    /// The line's overrides, as description keys.
    pub overrides: Overrides,
    /// The same overrides as the job list spells them, in a fixed order (`width=320 samples=4`): part
    /// of the output's hash and its `phongrt.batch.overrides` header. Empty without overrides.
    pub listed: String,
    /// Where the scene came from, for messages ("list.txt line 3", or the input path).
    pub origin: String,
}

impl Job {
    /// A scene without overrides.
    pub fn plain(scene: PathBuf, name: PathBuf, origin: String) -> Job {
        Job {
            scene,
            name,
            overrides: Overrides::default(),
            listed: String::new(),
            origin,
        }
    }
}

/// Whether `p` names a scene file (`.toml`, any case).
pub fn is_scene_path(p: &Path) -> bool {
    p.extension().is_some_and(|e| {
        ["toml", "gltf", "glb"]
            .iter()
            .any(|x| e.eq_ignore_ascii_case(x))
    })
}

/// A job list given where one scene is expected (`phongrt render LIST`): an input error that says
/// what the file is and which command reads it. A file with a scene's extension, or that does not
/// read as a job list of at least one scene, passes (the scene reader then says what is wrong).
pub fn refuse_job_list_as_scene(path: &Path, command: &str) -> Result<()> {
    if is_scene_path(path) || !path.is_file() {
        return Ok(());
    }
    match read_job_list(path) {
        Ok(jobs) if !jobs.is_empty() => Err(Error::input(
            path,
            format!(
                "this is a job list ({} scenes), not a scene: use `phongrt batch {} -o OUTDIR` to render it ({command} takes one scene file: .toml, .gltf or .glb)",
                jobs.len(),
                path.display()
            ),
        )),
        _ => Ok(()),
    }
}

/// The settings a line may give besides `output`, in the order [`Job::listed`] writes them, with the
/// description key each stands for.
const SETTINGS: [(&str, &str); 5] = [
    ("width", "image.width"),
    ("height", "image.height"),
    ("samples", "image.samples"),
    ("shading", "image.shading"),
    ("aovs", "image.aovs"),
];

/// One setting read from a line: its place in [`SETTINGS`], its value as the list spells it and as
/// the TOML value of the description key.
struct Setting {
    rank: usize,
    listed: String,
    toml: String,
}

/// Splits a job-list line into words: whitespace-separated, `"..."` quotes, `#` starts a comment.
fn words(line: &str) -> std::result::Result<Vec<String>, String> {
    let mut out = Vec::new();
    let mut chars = line.chars().peekable();
    loop {
        while chars.peek().is_some_and(|c| c.is_whitespace()) {
            chars.next();
        }
        let Some(&c) = chars.peek() else { break };
        if c == '#' {
            break;
        }
        let mut word = String::new();
        if c == '"' {
            chars.next();
            loop {
                match chars.next() {
                    Some('"') => break,
                    Some(ch) => word.push(ch),
                    None => return Err("unterminated quote".into()),
                }
            }
        } else {
            while let Some(&ch) = chars.peek() {
                if ch.is_whitespace() {
                    break;
                }
                word.push(ch);
                chars.next();
            }
        }
        out.push(word);
    }
    Ok(out)
}

/// Whether a path only descends (no root, no `..`).
fn is_plain(p: &Path) -> bool {
    p.components()
        .all(|c| matches!(c, Component::Normal(_) | Component::CurDir))
}

/// `p` without its `.` components.
fn normal_parts(p: &Path) -> PathBuf {
    p.components()
        .filter(|c| matches!(c, Component::Normal(_)))
        .collect()
}

/// Reads setting `k` = `v` (any key but `output`, which [`read_job_list`] reads itself).
fn setting(k: &str, v: &str) -> std::result::Result<Setting, String> {
    let rank = SETTINGS
        .iter()
        .position(|(name, _)| *name == k)
        .ok_or_else(|| {
            format!(
                "unknown override `{k}` (supported: width, height, samples, shading, aovs, output)"
            )
        })?;
    let count = |lo: u32, hi: u32| -> std::result::Result<String, String> {
        v.parse::<u32>()
            .ok()
            .filter(|n| (lo..=hi).contains(n))
            .map(|n| n.to_string())
            .ok_or_else(|| format!("{k} must be a whole number in {lo}..={hi}, got '{v}'"))
    };
    let (listed, toml) = match k {
        "width" | "height" => {
            let n = count(1, 1 << 20)?;
            (n.clone(), n)
        }
        "samples" => {
            let n = count(1, 65_536)?;
            (n.clone(), n)
        }
        "shading" => {
            if !["flat", "gouraud", "phong"].contains(&v) {
                return Err(format!("shading must be flat, gouraud or phong, got '{v}'"));
            }
            (v.to_string(), format!("\"{v}\""))
        }
        _ => {
            let names: Vec<&str> = v
                .split(',')
                .map(str::trim)
                .filter(|n| !n.is_empty())
                .collect();
            // Names are checked against the scene's lights when it is compiled.
            for n in &names {
                crate::aov::Aov::parse(n, usize::MAX).map_err(|m| format!("aovs: {m}"))?;
            }
            let quoted: Vec<String> = names.iter().map(|n| format!("{n:?}")).collect();
            (names.join(","), format!("[{}]", quoted.join(", ")))
        }
    };
    Ok(Setting { rank, listed, toml })
}

/// Reads a job list (see the module docs).
pub fn read_job_list(list: &Path) -> Result<Vec<Job>> {
    let text = crate::util::limits::read_regular_text(list, crate::util::limits::Kind::JobList)?;
    let base = list.parent().unwrap_or(Path::new(""));
    let mut jobs = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let lineno = i + 1;
        let err = |m: String| Error::input(list, format!("line {lineno}: {m}"));
        let w = words(line).map_err(err)?;
        let Some((path, rest)) = w.split_first() else {
            continue;
        };
        let mut settings: Vec<Setting> = Vec::new();
        let mut output: Option<PathBuf> = None;
        let mut seen: Vec<&str> = Vec::new();
        for kv in rest {
            let (k, v) = kv.split_once('=').ok_or_else(|| {
                err(format!(
                    "expected key=value after the scene path, got '{kv}'"
                ))
            })?;
            if seen.contains(&k) {
                return Err(err(format!("`{k}` is given twice")));
            }
            seen.push(k);
            if k == "output" {
                let p = PathBuf::from(v);
                if !is_plain(&p) || !p.extension().is_some_and(|e| e.eq_ignore_ascii_case("exr")) {
                    return Err(err(format!(
                        "output must be a relative path ending in .exr without '..', got '{v}'"
                    )));
                }
                output = Some(normal_parts(&p));
            } else {
                settings.push(setting(k, v).map_err(err)?);
            }
        }
        let rel = PathBuf::from(path);
        if !is_scene_path(&rel) {
            return Err(err(format!(
                "'{path}' is not a scene file (.toml, .gltf, .glb)"
            )));
        }
        let scene = if rel.is_absolute() {
            rel.clone()
        } else {
            base.join(&rel)
        };
        let name = output.unwrap_or_else(|| {
            let kept = if is_plain(&rel) {
                normal_parts(&rel)
            } else {
                rel.file_name().map(PathBuf::from).unwrap_or_default()
            };
            kept.with_extension("exr")
        });
        let origin = format!("{} line {lineno}", list.display());
        settings.sort_by_key(|s| s.rank);
        let mut overrides = Overrides::default();
        let mut listed = Vec::new();
        for s in &settings {
            let (short, key) = SETTINGS[s.rank];
            overrides
                .add(&format!("{origin}: {short}={}", s.toml), key, &s.toml)
                .map_err(err)?;
            listed.push(format!("{short}={}", s.listed));
        }
        jobs.push(Job {
            scene,
            name,
            overrides,
            listed: listed.join(" "),
            origin,
        });
    }
    Ok(jobs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_split_on_space_keep_quotes_and_stop_at_comments() {
        assert_eq!(
            words(r#"  "a b.toml" width=3 # c"#).unwrap(),
            vec!["a b.toml", "width=3"]
        );
        assert_eq!(words("# only a comment").unwrap(), Vec::<String>::new());
        assert!(words("\"open").is_err());
    }

    /// Settings are listed in a fixed order whatever the line's order, numbers as numbers, and each
    /// stands for its description key with a TOML value.
    #[test]
    fn settings_become_overrides_and_a_fixed_listing() {
        let dir = std::env::temp_dir().join(format!("phongrt-joblist-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let list = dir.join("list.txt");
        std::fs::write(
            &list,
            "a.toml aovs=depth,,normal shading=flat samples=04 width=320\n../b.toml\n",
        )
        .unwrap();
        let jobs = read_job_list(&list).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(jobs.len(), 2);
        assert_eq!(
            jobs[0].listed,
            "width=320 samples=4 shading=flat aovs=depth,normal"
        );
        assert_eq!(
            jobs[0].overrides.canonical(),
            r#"image.width=320 image.samples=4 image.shading="flat" image.aovs=["depth", "normal"]"#
        );
        assert_eq!(jobs[0].name, PathBuf::from("a.exr"));
        assert_eq!(jobs[1].name, PathBuf::from("b.exr"));
        assert!(jobs[1].overrides.is_empty() && jobs[1].listed.is_empty());
    }
}
