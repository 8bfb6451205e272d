//! The work list of `phongrt batch`: inputs → jobs → items → this shard's items.
//!
//! Inputs: a `.toml` file is a scene; a folder is searched recursively for `.toml` files (hidden
//! entries and symlinked folders are skipped); any other file is a job list ([`crate::cmd::batch::joblist`]).
//! Output names: OUTDIR/<path relative to the input, `.toml` → `.exr`>. A scene given directly on the
//! command line uses its file name; a scene in a folder its path inside the folder; a job-list line
//! its own ([`crate::cmd::batch::joblist`]). Two items with one output name (compared case-insensitively) are an
//! error.
//!
//! The jobs are sorted by output name, then (with `--tiles RxC`) each is split into R·C tiles in
//! row-major order; item i of that list belongs to shard i mod N (`--shard K/N`, K 0-based).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use crate::cmd::batch::joblist::{Job, is_scene_path, read_job_list};
use crate::cmd::batch::tiles::{TileGrid, tile_name};
use crate::error::{Error, Result};

/// `--shard K/N`: the K-th (0-based) of N parts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Default for Shard {
    fn default() -> Self {
        Shard { index: 0, count: 1 }
    }
}

impl FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Shard, String> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| format!("expected K/N (e.g. 0/4), got '{s}'"))?;
        let k: u32 = k
            .trim()
            .parse()
            .map_err(|_| format!("K in K/N must be a whole number, got '{k}'"))?;
        let n: u32 = n
            .trim()
            .parse()
            .map_err(|_| format!("N in K/N must be a whole number, got '{n}'"))?;
        if n == 0 {
            return Err("N in K/N must be at least 1".into());
        }
        if k >= n {
            return Err(format!(
                "K in K/N is 0-based and must be below N: got {k}/{n} (shards are 0/{n} .. {}/{n})",
                n - 1
            ));
        }
        Ok(Shard { index: k, count: n })
    }
}

/// One unit of work: a scene, or one tile of it.
#[derive(Clone, Debug)]
pub struct Item {
    pub job: usize,
    pub tile: Option<(u32, u32)>,
    /// Output name relative to OUTDIR.
    pub output: PathBuf,
}

/// Reads the inputs into jobs sorted by output name.
pub fn collect_jobs(inputs: &[PathBuf]) -> Result<Vec<Job>> {
    let mut jobs = Vec::new();
    for input in inputs {
        let origin = input.display().to_string();
        if input.is_dir() {
            for rel in scan_folder(input)? {
                jobs.push(Job::plain(
                    input.join(&rel),
                    rel.with_extension("exr"),
                    origin.clone(),
                ));
            }
        } else if input.is_file() {
            if is_scene_path(input) {
                let file_name = input.file_name().map(PathBuf::from).unwrap_or_default();
                jobs.push(Job::plain(
                    input.clone(),
                    file_name.with_extension("exr"),
                    origin,
                ));
            } else {
                jobs.extend(read_job_list(input)?);
            }
        } else {
            return Err(Error::input(
                input,
                "no such scene file, folder or job list",
            ));
        }
    }
    jobs.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(jobs)
}

/// Every `.toml` below `dir`, as paths relative to it, sorted.
fn scan_folder(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut stack = vec![PathBuf::new()];
    while let Some(rel) = stack.pop() {
        let here = dir.join(&rel);
        let entries = std::fs::read_dir(&here)
            .map_err(|e| Error::input(&here, format!("cannot read folder: {e}")))?;
        for entry in entries {
            let entry =
                entry.map_err(|e| Error::input(&here, format!("cannot read folder: {e}")))?;
            let name = entry.file_name();
            if name.to_string_lossy().starts_with('.') {
                continue;
            }
            let child = rel.join(&name);
            let ft = entry
                .file_type()
                .map_err(|e| Error::input(here.join(&name), e.to_string()))?;
            if ft.is_dir() {
                stack.push(child);
            } else if child
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("toml"))
                && (ft.is_file() || (ft.is_symlink() && here.join(&name).is_file()))
            {
                out.push(child);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// The whole batch's items in order (sorted jobs, each split into tiles), checked for name collisions.
pub fn expand(jobs: &[Job], tiles: Option<TileGrid>) -> Result<Vec<Item>> {
    let mut items = Vec::new();
    for (j, job) in jobs.iter().enumerate() {
        match tiles {
            None => items.push(Item {
                job: j,
                tile: None,
                output: job.name.clone(),
            }),
            Some(g) => {
                for r in 0..g.rows {
                    for c in 0..g.cols {
                        items.push(Item {
                            job: j,
                            tile: Some((r, c)),
                            output: tile_name(&job.name, r, c),
                        });
                    }
                }
            }
        }
    }
    let mut seen: HashMap<String, usize> = HashMap::new();
    for item in &items {
        let key = name_key(&item.output);
        if let Some(&other) = seen.get(&key) {
            let (a, b) = (&jobs[other], &jobs[item.job]);
            return Err(Error::input(
                &b.scene,
                format!(
                    "output name {} collides with that of {} (from {}); rename one, or give it output= in a job list",
                    item.output.display(),
                    a.scene.display(),
                    a.origin
                ),
            ));
        }
        seen.insert(key, item.job);
    }
    // An output whose folder is another item's output (`x.exr` and `x.exr/y.exr`) cannot be written.
    for item in &items {
        for folder in item.output.ancestors().skip(1) {
            if folder.as_os_str().is_empty() {
                continue;
            }
            if let Some(&other) = seen.get(&name_key(folder)) {
                let (a, b) = (&jobs[other], &jobs[item.job]);
                return Err(Error::input(
                    &b.scene,
                    format!(
                        "output name {} needs a folder {}, which is the output of {} (from {}); rename one, or give it output= in a job list",
                        item.output.display(),
                        folder.display(),
                        a.scene.display(),
                        a.origin
                    ),
                ));
            }
        }
    }
    Ok(items)
}

/// An output name as file systems may compare it: Unicode NFC (macOS stores names decomposed, so
/// `café` typed as NFC and as NFD is one file there), then lower case (case-insensitive file
/// systems). The unicode-normalization crate does the normalisation: its tables follow the
/// Unicode standard, which is not something to copy by hand.
fn name_key(name: &Path) -> String {
    use unicode_normalization::UnicodeNormalization;
    name.to_string_lossy()
        .nfc()
        .collect::<String>()
        .to_lowercase()
}

/// The items of one shard: item i belongs to shard i mod N.
pub fn select_shard(items: Vec<Item>, shard: Shard) -> Vec<Item> {
    items
        .into_iter()
        .enumerate()
        .filter(|(i, _)| (*i as u64 % shard.count as u64) == shard.index as u64)
        .map(|(_, it)| it)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_parsing() {
        assert_eq!(
            "0/1".parse::<Shard>().unwrap(),
            Shard { index: 0, count: 1 }
        );
        assert_eq!(
            "2/3".parse::<Shard>().unwrap(),
            Shard { index: 2, count: 3 }
        );
        for bad in ["3/3", "1/0", "1", "a/2", "-1/2", "1/2/3"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }
}
