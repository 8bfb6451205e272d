//! `phongrt summary SHARDS... -o JOINED.json`: joins the summary.json files of a batch's shards
//! (`summary.shard-K-of-N.json`, or one unsharded `summary.json`) into one summary: every item with its
//! shard, counts over all of them, and the shards that are missing, have failed items or were
//! interrupted. The files must be of one batch (same batch id, shard count, tiles and phongrt version)
//! and name each shard once; otherwise it is an input error naming both files. The batch id is a hash
//! of the whole batch's sorted item list and settings ([`crate::cmd::batch::batch_id`]): shards run
//! after the scene list changed (even at an equal count), or shards of two batches, do not join. An
//! output listed twice, or fewer items than the batch has, is incomplete. The joined file is
//! serde_json's pretty layout, keys in name order.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::cmd::batch::summary::{Counts, Record, Status, Summary};
use crate::error::{Error, Result};

/// What [`join_summaries`] found: the shards present, missing and incomplete, and the joined JSON.
#[derive(Clone, Debug, PartialEq)]
pub struct Joined {
    pub shard_count: u32,
    pub present: Vec<u32>,
    pub missing: Vec<u32>,
    /// Shards with a failed item.
    pub failed: Vec<u32>,
    /// Shards stopped by a signal (interrupted or not-started items).
    pub interrupted: Vec<u32>,
    /// Items of the whole batch, as the shards' summaries state it, and items found.
    pub batch_items: Option<u64>,
    pub items: u64,
    /// Outputs listed by more than one item (sorted, each once).
    pub duplicated: Vec<String>,
    pub counts: Counts,
    pub json: String,
}

impl Joined {
    /// Every shard present and every item rendered or skipped.
    pub fn complete(&self) -> bool {
        self.missing.is_empty()
            && self.failed.is_empty()
            && self.interrupted.is_empty()
            && self.duplicated.is_empty()
            && self.batch_items.is_none_or(|n| n == self.items)
    }

    /// One paragraph for the terminal.
    pub fn describe(&self) -> String {
        let list = |v: &[u32]| {
            v.iter()
                .map(|k| k.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        };
        let counts: Vec<String> = Status::ALL
            .iter()
            .map(|&st| (st.name(), self.counts.get(st)))
            .filter(|(_, n)| *n > 0)
            .map(|(name, n)| format!("{n} {name}"))
            .collect();
        let mut s = format!(
            "{} of {} shards, {} items ({})",
            self.present.len(),
            self.shard_count,
            self.items,
            if counts.is_empty() {
                "none".to_string()
            } else {
                counts.join(", ")
            }
        );
        if let Some(n) = self.batch_items.filter(|&n| n != self.items) {
            s += &format!("; the batch has {n} items");
        }
        if !self.duplicated.is_empty() {
            s += &format!("; outputs listed twice: {}", self.duplicated.join(", "));
        }
        for (what, v) in [
            ("missing shards", &self.missing),
            ("shards with failed items", &self.failed),
            ("interrupted shards", &self.interrupted),
        ] {
            if !v.is_empty() {
                s += &format!("; {what}: {}", list(v));
            }
        }
        s
    }
}

/// The joined file: the shards' common fields, which shards were found, and every item with its shard.
#[derive(Serialize)]
struct JoinedFile<'a> {
    phongrt_version: &'a Option<String>,
    shards: ShardsFound<'a>,
    tiles: &'a Option<String>,
    batch_items: Option<u64>,
    batch_id: &'a Option<String>,
    counts: Counts,
    duplicated: &'a [String],
    items: Vec<JoinedItem<'a>>,
    complete: bool,
}

#[derive(Serialize)]
struct ShardsFound<'a> {
    count: u32,
    present: &'a [u32],
    missing: &'a [u32],
    failed: &'a [u32],
    interrupted: &'a [u32],
}

#[derive(Serialize)]
struct JoinedItem<'a> {
    shard: u32,
    #[serde(flatten)]
    item: &'a Record,
}

/// Reads one shard's summary.json.
fn read_summary(path: &Path) -> Result<Summary> {
    let text = crate::util::limits::read_regular_text(path, crate::util::limits::Kind::Summary)?;
    let s: Summary = serde_json::from_str(&text).map_err(|e| {
        let what = match e.classify() {
            serde_json::error::Category::Data => "not a phongrt batch summary",
            _ => "not a JSON summary",
        };
        Error::input(path, format!("{what}: {e}"))
    })?;
    if s.shard.count == 0 || s.shard.index >= s.shard.count {
        return Err(Error::input(
            path,
            "not a phongrt batch summary: shard.index must be below shard.count",
        ));
    }
    Ok(s)
}

/// A JSON value as it reads in a message (`"2x2"`, `null`).
fn json_text<T: Serialize>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_default()
}

/// Joins the shards' summaries (see the module docs).
pub fn join_summaries(inputs: &[PathBuf]) -> Result<Joined> {
    if inputs.is_empty() {
        return Err(Error::Usage("summary: no summary.json files given".into()));
    }
    let mut shards: Vec<Summary> = Vec::new();
    for path in inputs {
        if crate::util::interrupt::requested() {
            return Err(Error::Interrupted(
                "interrupted: nothing was written".into(),
            ));
        }
        let s = read_summary(path)?;
        if let Some(first) = shards.first() {
            let differs = |what: &str, a: String, b: String| {
                Error::input(
                    path,
                    format!(
                        "is a summary of another batch than {}: {what} {a} vs {b}",
                        inputs[0].display()
                    ),
                )
            };
            if s.shard.count != first.shard.count {
                let (a, b) = (s.shard.count, first.shard.count);
                return Err(differs("shard count", a.to_string(), b.to_string()));
            }
            if s.tiles != first.tiles {
                let (a, b) = (json_text(&s.tiles), json_text(&first.tiles));
                return Err(differs("tiles", a, b));
            }
            if s.batch_id != first.batch_id {
                let (a, b) = (json_text(&s.batch_id), json_text(&first.batch_id));
                return Err(differs(
                    "batch id (another scene list or other settings)",
                    a,
                    b,
                ));
            }
            if s.phongrt_version != first.phongrt_version {
                let (a, b) = (
                    json_text(&s.phongrt_version),
                    json_text(&first.phongrt_version),
                );
                return Err(differs("phongrt version", a, b));
            }
            if let (Some(a), Some(b)) = (s.batch_items, first.batch_items)
                && a != b
            {
                return Err(differs("batch items", a.to_string(), b.to_string()));
            }
        }
        if let Some(k) = shards.iter().position(|o| o.shard.index == s.shard.index) {
            return Err(Error::input(
                path,
                format!(
                    "shard {} is given twice (also {})",
                    s.shard.index,
                    inputs[k].display()
                ),
            ));
        }
        shards.push(s);
    }
    let first = &shards[0];
    let count = first.shard.count;
    let batch_items = first.batch_items;
    let mut present: Vec<u32> = shards.iter().map(|s| s.shard.index).collect();
    present.sort_unstable();
    let missing: Vec<u32> = (0..count).filter(|k| !present.contains(k)).collect();
    let shards_where = |stopped: bool, statuses: &[Status]| -> Vec<u32> {
        let mut v: Vec<u32> = shards
            .iter()
            .filter(|s| {
                (stopped && s.interrupted) || s.items.iter().any(|it| statuses.contains(&it.status))
            })
            .map(|s| s.shard.index)
            .collect();
        v.sort_unstable();
        v
    };
    let failed = shards_where(false, &[Status::Failed]);
    let interrupted = shards_where(true, &[Status::Interrupted, Status::NotStarted]);
    let mut items: Vec<JoinedItem> = shards
        .iter()
        .flat_map(|s| {
            s.items.iter().map(|item| JoinedItem {
                shard: s.shard.index,
                item,
            })
        })
        .collect();
    items.sort_by(|a, b| (&a.item.output, a.shard).cmp(&(&b.item.output, b.shard)));
    let counts = Counts::of(items.iter().map(|it| it.item.status));
    let mut duplicated: Vec<String> = items
        .windows(2)
        .filter(|w| w[0].item.output == w[1].item.output)
        .map(|w| w[0].item.output.clone())
        .collect();
    duplicated.dedup();
    let mut joined = Joined {
        shard_count: count,
        present,
        missing,
        failed,
        interrupted,
        batch_items,
        items: items.len() as u64,
        duplicated,
        counts,
        json: String::new(),
    };
    let file = JoinedFile {
        phongrt_version: &first.phongrt_version,
        shards: ShardsFound {
            count,
            present: &joined.present,
            missing: &joined.missing,
            failed: &joined.failed,
            interrupted: &joined.interrupted,
        },
        tiles: &first.tiles,
        batch_items,
        batch_id: &first.batch_id,
        counts,
        duplicated: &joined.duplicated,
        items,
        complete: joined.complete(),
    };
    // Through a `Value`, whose objects keep their keys in name order.
    let value = serde_json::to_value(&file).map_err(|e| Error::Usage(e.to_string()))?;
    let text = serde_json::to_string_pretty(&value).map_err(|e| Error::Usage(e.to_string()))?;
    joined.json = text + "\n";
    Ok(joined)
}

/// `phongrt summary`: joins the shards' summaries into `output` (written atomically), prints what it
/// found, and fails (exit code 1) when a shard is missing, failed or was interrupted. SIGINT, SIGTERM
/// and SIGHUP stop it before the output is committed: nothing is written, exit code 130.
pub fn run_summary(inputs: &[PathBuf], output: &Path) -> Result<()> {
    crate::util::interrupt::install();
    crate::util::outputs::check_output(output, "json")?;
    let interrupted = || Error::Interrupted("interrupted: nothing was written".into());
    let joined = join_summaries(inputs)?;
    if crate::util::interrupt::requested() {
        return Err(interrupted());
    }
    let staged = crate::film::stage_bytes(output, joined.json.as_bytes())?;
    if crate::util::interrupt::requested() {
        return Err(interrupted());
    }
    staged.commit()?;
    crate::util::ui::print_out_line(&joined.describe())?;
    if joined.complete() {
        Ok(())
    } else {
        Err(Error::Batch {
            msg: format!(
                "the batch is incomplete: {}; see {}",
                joined.describe(),
                output.display()
            ),
            code: 1,
        })
    }
}
