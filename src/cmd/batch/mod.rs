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

/// The hash that identifies a scene's output (see the module docs), as 16 hex digits.
/// `listed` is the job-list line's overrides ([`Job::listed`]), `set` the command line's.
pub fn job_hash(file: &SceneFile, listed: &str, set: &crate::description::Overrides) -> String {
    let mut h = Fnv1a64::default();
    h.field(b"phongrt-batch-v1");
    h.field(env!("CARGO_PKG_VERSION").as_bytes());
    h.field(file.text.as_bytes());
    h.field(listed.as_bytes());
    if !set.is_empty() {
        h.field(b"set");
        h.field(set.canonical().as_bytes());
    }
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
}

/// Step 1: everything that can be checked before rendering (exit code 2 on error); creates OUTDIR
/// and removes dead runs' temporary files of this shard's outputs and summaries.
pub fn plan(opts: &BatchOptions) -> Result<Plan> {
    crate::render::check_threads(opts.threads)?;
    crate::util::outputs::prepare_outdir(&opts.outdir)?;
    let jobs = collect_jobs(&opts.inputs)?;
    if jobs.is_empty() {
        return Err(Error::Usage(
            "batch: the inputs name no scene files (.toml)".into(),
        ));
    }
    let all = expand(&jobs, opts.tiles)?;
    let total = all.len();
    let items = select_shard(all, opts.shard);
    for item in &items {
        crate::util::outputs::remove_stale_temps(&opts.outdir.join(&item.output));
    }
    for summary in summary_names(opts.shard) {
        crate::util::outputs::remove_stale_temps(&opts.outdir.join(summary));
    }
    Ok(Plan { jobs, items, total })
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
    records: Vec<Record>,
    total: usize,
    interrupted: bool,
) -> Result<Summary> {
    let [json_name, csv_name] = summary_names(opts.shard);
    let json_path = opts.outdir.join(json_name);
    let csv_path = opts.outdir.join(csv_name);
    let summary = Summary::new(records, opts.shard, opts.tiles, interrupted, total);
    film::atomic_write(&json_path, |tmp| std::fs::write(tmp, summary.json()?))?;
    film::atomic_write(&csv_path, |tmp| std::fs::write(tmp, summary.csv()?))?;
    Ok(summary)
}

/// Runs a batch. `Ok(())` when every item was rendered or skipped.
pub fn run_batch(opts: &BatchOptions) -> Result<()> {
    // 1. Everything that can be checked before rendering (exit code 2 on error).
    let Plan { jobs, items, total } = plan(opts)?;
    crate::util::interrupt::install();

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
    if interrupted {
        ui.line("interrupted: stopped cleanly; finished outputs are complete, nothing partial was written");
    }

    // 3. Summary.
    print!("{}", table(&records));
    let summary = write_summary(opts, records, total, interrupted)?;
    let csv_path = opts.outdir.join(&summary_names(opts.shard)[1]);

    let c = &summary.counts;
    let (failed, done, all) = (c.failed, c.rendered + c.skipped, summary.items.len());
    if interrupted {
        return Err(Error::Batch {
            msg: format!(
                "interrupted: {done} of {all} items finished, {failed} failed; see {}",
                csv_path.display()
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
    Ok(())
}

/// Loads, checks, renders and writes one item; every failure ends up in the record.
fn run_item(job: &Job, item: &Item, opts: &BatchOptions, ui: &BatchProgress) -> Record {
    let t0 = Instant::now();
    let mut rec = Record::blank(&job.scene, &item.output, Status::Failed);
    let result = render_item(job, item, opts, ui, &mut rec);
    rec.seconds = t0.elapsed().as_secs_f64();
    match result {
        Ok(status) => rec.status = status,
        // A signal that stopped the item's loading or BVH build.
        Err(e @ Error::Interrupted(_)) => {
            rec.status = Status::Interrupted;
            rec.error = Some(e.to_string());
        }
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
    let hash = job_hash(&file, &job.listed, &opts.overrides);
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
