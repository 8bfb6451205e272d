//! `phongrt batch INPUTS... -o OUTDIR`: many scenes, one after another (each with all cores),
//! resumable (`--skip-existing`), splittable across a cluster's job scheduler (`--shard K/N`, `--tiles`).
//! The inputs become a sorted list of items ([`crate::cmd::batch::worklist`], job lists in [`crate::cmd::batch::joblist`]);
//! this module renders this shard's items and writes the summary ([`crate::cmd::batch::summary`]).
//!
//! Each output EXR carries `phongrt.batch.hash`: FNV-1a 64 over the phongrt version, the scene text,
//! the overrides and the bytes of every OBJ (and its MTL files, as [`crate::scene::mesh::mtl_paths`] lists
//! them) the scene names. `--skip-existing` skips an item whose output decodes completely and carries
//! the same hash, size (and tile).
//!
//! Faults: a scene that fails to load or render is reported and skipped. SIGINT/SIGTERM stop the batch
//! between image rows; nothing partial is written. Exit code 0: all done; 1: a scene failed;
//! 130: interrupted. The summary (a table on stdout, OUTDIR/summary.json and summary.csv; with a shard
//! of N > 1, summary.shard-K-of-N.json/.csv) is written in every case.

pub mod joblist;
pub mod join;
pub mod summary;
pub mod tiles;
pub mod worklist;

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::cmd::batch::joblist::Job;
use crate::cmd::batch::summary::{Record, Status, Summary, summary_names, table};
use crate::cmd::batch::tiles::{HASH_KEY, TileGrid};
use crate::cmd::batch::worklist::{Item, Shard, collect_jobs, expand, select_shard};
use crate::description::{ObjectKindDesc, SceneFile};
use crate::error::{Error, Result};
use crate::film;
use crate::render::{Hooks, Region, RenderOptions, render_region};
use crate::scene::Scene;
use crate::util::ui::BatchProgress;

/// What `phongrt batch` was asked to do.
#[derive(Clone, Debug, Default)]
pub struct BatchOptions {
    pub inputs: Vec<PathBuf>,
    pub outdir: PathBuf,
    pub skip_existing: bool,
    pub shard: Shard,
    pub tiles: Option<TileGrid>,
    pub threads: Option<usize>,
    /// `--size`, `--samples` and `--set`, applied to every scene before its job-list overrides.
    pub overrides: crate::description::Overrides,
}

pub use crate::util::hash::Fnv1a64;

/// Hashes a list of overrides: their count, then each key and value as its own length-prefixed
/// field, so that no two different lists (`--set 'a=1 b=2'` and `--set a=1 --set b=2`) run together.
fn hash_overrides(h: &mut Fnv1a64, tag: &[u8], list: &crate::description::Overrides) {
    h.field(tag);
    let pairs: Vec<(&str, &str)> = list.pairs().collect();
    h.field(&(pairs.len() as u64).to_le_bytes());
    for (key, value) in pairs {
        h.field(key.as_bytes());
        h.field(value.as_bytes());
    }
}

/// The hash that identifies a scene's output (see the module docs), as 16 hex digits.
/// `listed` is the job-list line's overrides ([`Job::overrides`]), `set` the command line's; every
/// key and value is a length-prefixed field of its own.
pub fn job_hash(
    file: &SceneFile,
    listed: &crate::description::Overrides,
    set: &crate::description::Overrides,
) -> String {
    let mut h = Fnv1a64::default();
    h.field(b"phongrt-batch-v2");
    h.field(env!("CARGO_PKG_VERSION").as_bytes());
    h.field(file.text.as_bytes());
    hash_overrides(&mut h, b"listed", listed);
    hash_overrides(&mut h, b"set", set);
    use crate::util::limits::{Kind, read_regular};
    // Whether the file was there to hash.
    let mut hash_file = |tag: &[u8], name: &str, path: &Path, kind: Kind| -> bool {
        h.field(tag);
        h.field(name.as_bytes());
        match read_regular(path, kind) {
            Ok(bytes) => {
                h.field(b"present");
                h.field(&bytes);
                true
            }
            Err(_) => {
                h.field(b"missing");
                false
            }
        }
    };
    for o in &file.desc.objects {
        let o = o.get_ref();
        if let (ObjectKindDesc::Gltf, Some(rel)) = (o.kind, &o.file) {
            hash_file(b"gltf", rel, &file.resolve(rel), Kind::Gltf);
            continue;
        }
        let (ObjectKindDesc::Mesh, Some(rel)) = (o.kind, &o.file) else {
            continue;
        };
        let obj_path = file.resolve(rel);
        if !hash_file(b"obj", rel, &obj_path, Kind::Obj) {
            continue;
        }
        for lib in crate::scene::mesh::mtl_paths(&obj_path).unwrap_or_default() {
            hash_file(b"mtl", &lib.name, &lib.path, Kind::Mtl);
        }
    }
    format!("{:016x}", h.0)
}

/// A batch's work, decided before anything renders: the jobs, this shard's items and the size of the
/// whole batch. [`run_batch`] is [`plan`], [`run_one`] for each item and [`write_summary`]; other
/// schedulers (the Python module's Dask example) call the three themselves, so that their outputs,
/// names and summaries are those of `phongrt batch`.
pub struct Plan {
    pub jobs: Vec<Job>,
    pub items: Vec<Item>,
    /// Items in the whole batch (all shards).
    pub total: usize,
    /// The whole batch's identity ([`batch_id`]), written into every shard's summary.
    pub id: String,
}

/// A path as it names the same file in every spelling of a plain relative path (`./a/b` and `a/b`).
fn plain_path(p: &Path) -> String {
    let parts: Vec<String> = p
        .components()
        .filter(|c| !matches!(c, std::path::Component::CurDir))
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    parts.join("/")
}

/// The identity of a batch, as 16 hex digits: FNV-1a 64 over length-prefixed fields: the phongrt
/// version, the shard count, the `--tiles` grid, the command line's overrides, and the whole batch's
/// items (all shards), sorted, each as its output name, tile, scene path and job-list overrides.
/// Every shard of one batch computes the same id; a changed scene list (even at an equal count),
/// other settings or another batch give another one.
pub fn batch_id(jobs: &[Job], all: &[Item], opts: &BatchOptions) -> String {
    let mut h = Fnv1a64::default();
    h.field(b"phongrt-batch-id-v1");
    h.field(env!("CARGO_PKG_VERSION").as_bytes());
    h.field(&opts.shard.count.to_le_bytes());
    h.field(
        opts.tiles
            .map(|g| g.to_string())
            .unwrap_or_default()
            .as_bytes(),
    );
    hash_overrides(&mut h, b"set", &opts.overrides);
    // (output, tile, job) of every item.
    type Key = (String, Option<(u32, u32)>, usize);
    let mut keys: Vec<Key> = all
        .iter()
        .map(|it| (plain_path(&it.output), it.tile, it.job))
        .collect();
    keys.sort();
    h.field(&(keys.len() as u64).to_le_bytes());
    for (output, tile, job) in keys {
        h.field(output.as_bytes());
        match tile {
            Some((r, c)) => {
                h.field(&r.to_le_bytes());
                h.field(&c.to_le_bytes());
            }
            None => h.field(b"whole"),
        }
        h.field(plain_path(&jobs[job].scene).as_bytes());
        hash_overrides(&mut h, b"listed", &jobs[job].overrides);
    }
    format!("{:016x}", h.0)
}

/// An output folder named like a file (`-o out.exr`) is almost always a mistake for `render -o`:
/// refused unless the folder already exists.
fn check_outdir_name(outdir: &Path) -> Result<()> {
    let file_like = outdir.extension().is_some_and(|e| {
        ["exr", "png", "json", "csv", "toml"]
            .iter()
            .any(|x| e.eq_ignore_ascii_case(x))
    });
    if file_like && !outdir.is_dir() {
        return Err(Error::input(
            outdir,
            "batch writes a folder of outputs and this looks like a file name; give a folder (e.g. -o out), or create the folder first if that name is meant",
        ));
    }
    Ok(())
}

/// The jobs and this shard's items, without touching OUTDIR.
pub fn plan_items(opts: &BatchOptions) -> Result<Plan> {
    let jobs = collect_jobs(&opts.inputs)?;
    if jobs.is_empty() {
        return Err(Error::Usage(
            "batch: the inputs name no scene files (.toml)".into(),
        ));
    }
    let all = expand(&jobs, opts.tiles)?;
    let total = all.len();
    let id = batch_id(&jobs, &all, opts);
    let items = select_shard(all, opts.shard);
    Ok(Plan {
        jobs,
        items,
        total,
        id,
    })
}

/// Step 1: everything that can be checked before rendering (exit code 2 on error); creates OUTDIR
/// and removes dead runs' temporary files of this shard's outputs and summaries (each folder read
/// once; a signal stops it, exit code 130).
pub fn plan(opts: &BatchOptions) -> Result<Plan> {
    crate::render::check_threads(opts.threads)?;
    check_outdir_name(&opts.outdir)?;
    crate::util::outputs::prepare_outdir(&opts.outdir)?;
    let plan = plan_items(opts)?;
    let mut outputs: Vec<PathBuf> = plan
        .items
        .iter()
        .map(|item| opts.outdir.join(&item.output))
        .collect();
    outputs.extend(
        summary_names(opts.shard)
            .iter()
            .map(|n| opts.outdir.join(n)),
    );
    crate::util::outputs::remove_stale_temps_of(&outputs)?;
    Ok(plan)
}

/// Step 2 for item `n` of the plan, without progress output: loads, checks, renders and writes it;
/// every failure ends up in the record.
pub fn run_one(plan: &Plan, n: usize, opts: &BatchOptions) -> Record {
    let item = &plan.items[n];
    let ui = BatchProgress::new(false, 1);
    run_item(&plan.jobs[item.job], item, opts, &ui)
}

/// Step 3: the summary of this shard's records (in the plan's order), written to OUTDIR's
/// summary.json and summary.csv (or their shard names).
pub fn write_summary(
    opts: &BatchOptions,
    plan: &Plan,
    records: Vec<Record>,
    interrupted: bool,
) -> Result<Summary> {
    let [json_name, csv_name] = summary_names(opts.shard);
    let json_path = opts.outdir.join(json_name);
    let csv_path = opts.outdir.join(csv_name);
    let summary = Summary {
        batch_id: Some(plan.id.clone()),
        ..Summary::new(records, opts.shard, opts.tiles, interrupted, plan.total)
    };
    film::atomic_write(&json_path, |tmp| std::fs::write(tmp, summary.json()?))?;
    film::atomic_write(&csv_path, |tmp| std::fs::write(tmp, summary.csv()?))?;
    Ok(summary)
}

/// A word as a POSIX shell reads it back: as it is when it holds only safe characters, else in
/// single quotes (a quote inside as `'\''`).
fn shell_word(w: &str) -> String {
    let safe = !w.is_empty()
        && w.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-+./=:,@%".contains(c));
    if safe {
        w.to_string()
    } else {
        format!("'{}'", w.replace('\'', "'\\''"))
    }
}

/// The command that resumes this batch: this process's own command line, with `--skip-existing`
/// added when it is not there.
fn resume_command() -> String {
    let mut words: Vec<String> = std::env::args_os()
        .map(|a| a.to_string_lossy().into_owned())
        .collect();
    if !words.iter().any(|w| w == "--skip-existing") {
        words.push("--skip-existing".into());
    }
    let words: Vec<String> = words.iter().map(|w| shell_word(w)).collect();
    words.join(" ")
}

/// Runs a batch. `Ok(())` when every item was rendered or skipped.
pub fn run_batch(opts: &BatchOptions) -> Result<()> {
    // 1. Everything that can be checked before rendering (exit code 2 on error). A signal during
    // the stale scan stops it.
    crate::util::interrupt::install();
    let plan = plan(opts)?;
    let (jobs, items) = (&plan.jobs, &plan.items);
    let total = plan.total;

    // 2. Render, one item after another.
    let ui = BatchProgress::new(std::io::stderr().is_terminal(), items.len() as u64);
    if opts.shard.count > 1 {
        ui.line(&format!(
            "shard {}/{}: {} of {total} items",
            opts.shard.index,
            opts.shard.count,
            items.len()
        ));
    }
    let mut records = Vec::with_capacity(items.len());
    for (n, item) in items.iter().enumerate() {
        let job = &jobs[item.job];
        if crate::util::interrupt::requested() {
            records.push(Record::blank(&job.scene, &item.output, Status::NotStarted));
            continue;
        }
        ui.start(&item.output.display().to_string());
        let rec = run_item(job, item, opts, &ui);
        ui.line(&format!("[{}/{}] {}", n + 1, items.len(), rec.describe()));
        ui.done(rec.mrays_per_s);
        records.push(rec);
    }
    ui.finish();
    let interrupted = crate::util::interrupt::requested();

    // 3. Summary: the files first (a failing stdout must not lose them), then the table (of the
    // items that started, when interrupted: the rest are counted).
    let shown: Vec<Record> = records
        .iter()
        .filter(|r| !interrupted || r.status != Status::NotStarted)
        .cloned()
        .collect();
    let summary = write_summary(opts, &plan, records, interrupted)?;
    let csv_path = opts.outdir.join(&summary_names(opts.shard)[1]);
    let printed = crate::util::ui::print_out(&table(&shown));

    let c = &summary.counts;
    let (failed, done, all) = (c.failed, c.rendered + c.skipped, summary.items.len());
    if interrupted {
        return Err(Error::Batch {
            msg: format!(
                "interrupted: stopped cleanly, nothing partial was written; {done} of {all} items finished ({} rendered, {} skipped, {failed} failed), {} interrupted, {} not started; see {}\nphongrt: resume with: {}",
                c.rendered,
                c.skipped,
                c.interrupted,
                c.not_started,
                csv_path.display(),
                resume_command()
            ),
            code: 130,
        });
    }
    if failed > 0 {
        return Err(Error::Batch {
            msg: format!("{failed} of {all} items failed; see {}", csv_path.display()),
            code: 1,
        });
    }
    printed
}

/// Loads, checks, renders and writes one item; every failure ends up in the record.
fn run_item(job: &Job, item: &Item, opts: &BatchOptions, ui: &BatchProgress) -> Record {
    let t0 = Instant::now();
    let mut rec = Record::blank(&job.scene, &item.output, Status::Failed);
    let result = render_item(job, item, opts, ui, &mut rec);
    rec.seconds = t0.elapsed().as_secs_f64();
    match result {
        Ok(status) => rec.status = status,
        Err(e) => {
            rec.status = Status::Failed;
            rec.error = Some(e.to_string());
        }
    }
    rec
}

fn render_item(
    job: &Job,
    item: &Item,
    opts: &BatchOptions,
    ui: &BatchProgress,
    rec: &mut Record,
) -> Result<Status> {
    // Read, apply overrides, hash.
    let mut set = opts.overrides.clone();
    set.append(&job.overrides);
    let file = SceneFile::load_with(&job.scene, &set)?;
    let im = &file.desc.image;
    let (w, h, spp) = (im.width, im.height, im.samples);
    rec.width = Some(w);
    rec.height = Some(h);
    rec.samples = Some(spp);
    let hash = job_hash(&file, &job.overrides, &opts.overrides);
    rec.hash = Some(hash.clone());

    // The region and the header.
    let mut header = film::header(Some(&job.scene), Some(spp));
    header.push((HASH_KEY.to_string(), hash.clone()));
    header.extend(file.provenance.iter().cloned());
    if !job.listed.is_empty() {
        header.push(("phongrt.batch.overrides".to_string(), job.listed.clone()));
    }
    let (region, place) = match (item.tile, opts.tiles) {
        (Some((r, c)), Some(grid)) => {
            if w > 0 && h > 0 {
                grid.check(w, h).map_err(|m| Error::input(&job.scene, m))?;
            }
            (grid.region(r, c, w, h), grid.placement(r, c, w, h))
        }
        _ => (Region::full(w, h), film::Placement::default()),
    };
    if item.tile.is_some() {
        rec.tile = Some(region.into());
    }
    let out_path = opts.outdir.join(&item.output);

    // Up to date?
    if opts.skip_existing && up_to_date(&out_path, &hash, region, &place) {
        return Ok(Status::Skipped);
    }

    // Compile, render (a panic in the renderer fails this scene only), write.
    let scene = Scene::compile(&file)?;
    for w in crate::scene::lint::warnings(&scene, &[]) {
        ui.line(&format!("warning: {}: {w}", job.scene.display()));
    }
    let render_opts = RenderOptions {
        threads: opts.threads,
        progress: false,
        ..Default::default()
    };
    ui.scene_rows(region.height as u64);
    let on_row = || ui.row_done();
    let hooks = Hooks {
        cancel: Some(&crate::util::interrupt::CANCEL),
        on_row: Some(&on_row),
    };
    let rendered = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        render_region(&scene, &render_opts, region, hooks)
    }));
    let (film_out, stats) = match rendered {
        Ok(Ok(Some(r))) => r,
        Ok(Ok(None)) => return Ok(Status::Interrupted),
        Ok(Err(e)) => return Err(Error::Usage(format!("cannot start worker threads: {e}"))),
        Err(_) => {
            return Err(Error::input(
                &job.scene,
                "internal error: the renderer panicked on this scene",
            ));
        }
    };
    rec.rays = stats.rays();
    rec.mrays_per_s = Some(stats.mrays_per_s());
    rec.nonfinite_pixels = film_out.nonfinite_pixels() as u64;
    if let Some(dir) = out_path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    film::stage_exr_placed(&out_path, &film_out, &header, &place)?.commit()?;
    Ok(Status::Rendered)
}

/// Whether `path` is a complete output of this item: it decodes, has the item's size, R, G, B and A,
/// the same hash, and the same tile placement (data and display windows, tile attributes) or none.
fn up_to_date(path: &Path, hash: &str, region: Region, place: &film::Placement) -> bool {
    if !path.is_file() {
        return false;
    }
    let Ok(data) = film::read_exr(path) else {
        return false;
    };
    let get = |k: &str| {
        data.attributes
            .iter()
            .find(|(a, _)| a == k)
            .map(|(_, v)| v.as_str())
    };
    let n = region.width as usize * region.height as usize;
    data.width == region.width as usize
        && data.height == region.height as usize
        && ["R", "G", "B", "A"]
            .iter()
            .all(|c| data.channel(c).is_some_and(|v| v.len() == n))
        && get(HASH_KEY) == Some(hash)
        && film::read_place(path).is_ok_and(|p| {
            crate::cmd::batch::tiles::placed_as(&p, place, region.width, region.height)
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a64_known_vectors() {
        // Published FNV-1a 64 test vectors.
        let hash = |s: &[u8]| {
            let mut h = Fnv1a64::default();
            h.bytes(s);
            h.0
        };
        assert_eq!(hash(b""), 0xcbf29ce484222325);
        assert_eq!(hash(b"a"), 0xaf63dc4c8601ec8c);
        assert_eq!(hash(b"foobar"), 0x85944171f73967e8);
    }
}
