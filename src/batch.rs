//! `phongrt batch INPUTS... -o OUTDIR`: many scenes, one after another (each with all cores),
//! resumable (`--skip-existing`), splittable across a cluster's job scheduler (`--shard K/N`, `--tiles`).
//!
//! Inputs: a `.toml` file is a scene; a folder is searched recursively for `.toml` files (hidden entries
//! and symlinked folders are skipped); any other file is a job list: one scene per line, a path relative
//! to the list's folder (in double quotes if it has spaces), then optional overrides `key=value`:
//! `width`, `height`, `samples` and `output` (the output name, relative to OUTDIR). `#` starts a comment.
//!
//! Output names: OUTDIR/<path relative to the input, `.toml` → `.exr`>. A scene given directly on the
//! command line uses its file name; a scene in a folder its path inside the folder; a job-list line its
//! path as written (its file name when the path is absolute or climbs with `..`), unless `output=`
//! names it. Two scenes with one output name (compared case-insensitively) are an error.
//!
//! The work list is sorted by output name, then (with `--tiles RxC`) each scene is split into R·C tiles
//! in row-major order; item i of that list belongs to shard i mod N (`--shard K/N`, K 0-based).
//!
//! Each output EXR carries `phongrt.batch.hash`: FNV-1a 64 over the phongrt version, the scene text,
//! the overrides and the bytes of every OBJ (and its MTL files) the scene names. `--skip-existing`
//! skips an item whose output decodes completely and carries the same hash, size (and tile).
//!
//! Faults: a scene that fails to load or render is reported and skipped. SIGINT/SIGTERM stop the batch
//! between image rows; nothing partial is written. Exit code 0: all done; 1: a scene failed;
//! 130: interrupted. The summary (a table on stdout, OUTDIR/summary.json and summary.csv; with a shard
//! of N > 1, summary.shard-K-of-N.json/.csv) is written in every case.

use std::collections::HashMap;
use std::io::IsTerminal;
use std::path::{Component, Path, PathBuf};
use std::str::FromStr;
use std::time::Instant;

use crate::error::{Error, Result};
use crate::film;
use crate::render::{Hooks, Region, RenderOptions, render_region};
use crate::scene::Scene;
use crate::scene_file::{ObjectKindDesc, SceneFile};
use crate::tiles::{HASH_KEY, TileGrid, tile_name};

/// Per-scene overrides from a job list.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Overrides {
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub samples: Option<u32>,
    /// Replaces `[image] shading`.
    pub shading: Option<crate::scene_file::ShadingDesc>,
    /// Replaces `[image] aovs` (comma-separated in the list).
    pub aovs: Option<Vec<String>>,
}

impl Overrides {
    /// `width=320 height=240 samples=4` (only those set, always in this order).
    pub fn canonical(&self) -> String {
        let mut parts = Vec::new();
        for (k, v) in [
            ("width", self.width),
            ("height", self.height),
            ("samples", self.samples),
        ] {
            if let Some(v) = v {
                parts.push(format!("{k}={v}"));
            }
        }
        if let Some(m) = self.shading {
            parts.push(format!("shading={}", shading_name(m)));
        }
        if let Some(a) = &self.aovs {
            parts.push(format!("aovs={}", a.join(",")));
        }
        parts.join(" ")
    }
}

impl Overrides {
    /// Appends these job-list overrides to `set` (after the command line's), as the description
    /// keys they stand for; `origin` ("list.txt line 3") names them in messages.
    pub fn add_to(
        &self,
        set: &mut crate::scene_file::Overrides,
        origin: &str,
    ) -> std::result::Result<(), String> {
        let mut add = |key: &str, value: String| {
            set.add(
                &format!("{origin}: {}={value}", key.trim_start_matches("image.")),
                key,
                &value,
            )
        };
        if let Some(w) = self.width {
            add("image.width", w.to_string())?;
        }
        if let Some(h) = self.height {
            add("image.height", h.to_string())?;
        }
        if let Some(n) = self.samples {
            add("image.samples", n.to_string())?;
        }
        if let Some(m) = self.shading {
            add("image.shading", format!("\"{}\"", shading_name(m)))?;
        }
        if let Some(a) = &self.aovs {
            let quoted: Vec<String> = a.iter().map(|n| format!("{n:?}")).collect();
            add("image.aovs", format!("[{}]", quoted.join(", ")))?;
        }
        Ok(())
    }
}

fn shading_name(m: crate::scene_file::ShadingDesc) -> &'static str {
    match m {
        crate::scene_file::ShadingDesc::Flat => "flat",
        crate::scene_file::ShadingDesc::Gouraud => "gouraud",
        crate::scene_file::ShadingDesc::Phong => "phong",
    }
}

/// One scene of the batch.
#[derive(Clone, Debug)]
pub struct Job {
    pub scene: PathBuf,
    /// Output name relative to OUTDIR (ends in `.exr`).
    pub name: PathBuf,
    pub overrides: Overrides,
    /// Where the scene came from, for messages ("list.txt line 3", or the input path).
    pub origin: String,
}

/// `--shard K/N`: the K-th (0-based) of N parts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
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
    pub overrides: crate::scene_file::Overrides,
}

/// One unit of work: a scene, or one tile of it.
#[derive(Clone, Debug)]
pub struct Item {
    pub job: usize,
    pub tile: Option<(u32, u32)>,
    /// Output name relative to OUTDIR.
    pub output: PathBuf,
}

/// Reads the inputs into jobs sorted by output name; checks names for collisions.
pub fn collect_jobs(inputs: &[PathBuf]) -> Result<Vec<Job>> {
    let mut jobs = Vec::new();
    for input in inputs {
        if input.is_dir() {
            for rel in scan_folder(input)? {
                jobs.push(Job {
                    scene: input.join(&rel),
                    name: rel.with_extension("exr"),
                    overrides: Overrides::default(),
                    origin: input.display().to_string(),
                });
            }
        } else if input.is_file() {
            if is_toml(input) {
                let file_name = input.file_name().map(PathBuf::from).unwrap_or_default();
                jobs.push(Job {
                    scene: input.clone(),
                    name: file_name.with_extension("exr"),
                    overrides: Overrides::default(),
                    origin: input.display().to_string(),
                });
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

fn is_toml(p: &Path) -> bool {
    p.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"))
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
            } else if is_toml(&child)
                && (ft.is_file() || (ft.is_symlink() && here.join(&name).is_file()))
            {
                out.push(child);
            }
        }
    }
    out.sort();
    Ok(out)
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

/// Reads a job list (see the module docs).
pub fn read_job_list(list: &Path) -> Result<Vec<Job>> {
    let text = crate::limits::read_regular_text(list, crate::limits::Kind::JobList)?;
    let base = list.parent().unwrap_or(Path::new(""));
    let mut jobs = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let lineno = i + 1;
        let err = |m: String| Error::input(list, format!("line {lineno}: {m}"));
        let w = words(line).map_err(err)?;
        let Some((path, rest)) = w.split_first() else {
            continue;
        };
        let mut ov = Overrides::default();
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
            let count = |lo: u32, hi: u32| -> Result<u32> {
                v.parse::<u32>()
                    .ok()
                    .filter(|n| (lo..=hi).contains(n))
                    .ok_or_else(|| {
                        err(format!(
                            "{k} must be a whole number in {lo}..={hi}, got '{v}'"
                        ))
                    })
            };
            match k {
                "width" => ov.width = Some(count(1, 1 << 20)?),
                "height" => ov.height = Some(count(1, 1 << 20)?),
                "samples" => ov.samples = Some(count(1, 65_536)?),
                "output" => {
                    let p = PathBuf::from(v);
                    let plain = p
                        .components()
                        .all(|c| matches!(c, Component::Normal(_) | Component::CurDir));
                    if !plain || !p.extension().is_some_and(|e| e.eq_ignore_ascii_case("exr")) {
                        return Err(err(format!(
                            "output must be a relative path ending in .exr without '..', got '{v}'"
                        )));
                    }
                    output = Some(
                        p.components()
                            .filter(|c| matches!(c, Component::Normal(_)))
                            .collect(),
                    );
                }
                "shading" => {
                    ov.shading = Some(match v {
                        "flat" => crate::scene_file::ShadingDesc::Flat,
                        "gouraud" => crate::scene_file::ShadingDesc::Gouraud,
                        "phong" => crate::scene_file::ShadingDesc::Phong,
                        _ => {
                            return Err(err(format!(
                                "shading must be flat, gouraud or phong, got '{v}'"
                            )));
                        }
                    })
                }
                "aovs" => {
                    let names: Vec<String> = v
                        .split(',')
                        .map(str::trim)
                        .filter(|n| !n.is_empty())
                        .map(String::from)
                        .collect();
                    // Names are checked against the scene's lights when it is compiled.
                    for n in &names {
                        crate::aov::Aov::parse(n, usize::MAX)
                            .map_err(|m| err(format!("aovs: {m}")))?;
                    }
                    ov.aovs = Some(names);
                }
                _ => {
                    return Err(err(format!(
                        "unknown override `{k}` (supported: width, height, samples, shading, aovs, output)"
                    )));
                }
            }
        }
        let rel = PathBuf::from(path);
        let scene = if rel.is_absolute() {
            rel.clone()
        } else {
            base.join(&rel)
        };
        if !is_toml(&rel) {
            return Err(err(format!("'{path}' is not a scene file (.toml)")));
        }
        let name = output.unwrap_or_else(|| {
            let plain = rel
                .components()
                .all(|c| matches!(c, Component::Normal(_) | Component::CurDir));
            if plain {
                rel.components()
                    .filter(|c| matches!(c, Component::Normal(_)))
                    .collect::<PathBuf>()
                    .with_extension("exr")
            } else {
                rel.file_name()
                    .map(PathBuf::from)
                    .unwrap_or_default()
                    .with_extension("exr")
            }
        });
        jobs.push(Job {
            scene,
            name,
            overrides: ov,
            origin: format!("{} line {lineno}", list.display()),
        });
    }
    Ok(jobs)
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
        let key = item.output.to_string_lossy().to_lowercase();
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
    Ok(items)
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

/// FNV-1a, 64 bit (stable across Rust versions and platforms, unlike `DefaultHasher`).
#[derive(Clone, Copy, Debug)]
pub struct Fnv1a64(pub u64);

impl Default for Fnv1a64 {
    fn default() -> Self {
        Fnv1a64(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a64 {
    pub fn bytes(&mut self, data: &[u8]) {
        for &b in data {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// A length-prefixed field, so that field boundaries cannot shift.
    pub fn field(&mut self, data: &[u8]) {
        self.bytes(&(data.len() as u64).to_le_bytes());
        self.bytes(data);
    }
}

/// The hash that identifies a scene's output (see the module docs), as 16 hex digits.
pub fn job_hash(
    file: &SceneFile,
    overrides: &Overrides,
    set: &crate::scene_file::Overrides,
) -> String {
    let mut h = Fnv1a64::default();
    h.field(b"phongrt-batch-v1");
    h.field(env!("CARGO_PKG_VERSION").as_bytes());
    h.field(file.text.as_bytes());
    h.field(overrides.canonical().as_bytes());
    if !set.is_empty() {
        h.field(b"set");
        h.field(set.canonical().as_bytes());
    }
    use crate::limits::{Kind, read_regular};
    let mut hash_file = |tag: &[u8], name: &str, path: &Path, kind: Kind| -> Option<Vec<u8>> {
        h.field(tag);
        h.field(name.as_bytes());
        match read_regular(path, kind) {
            Ok(bytes) => {
                h.field(b"present");
                h.field(&bytes);
                Some(bytes)
            }
            Err(_) => {
                h.field(b"missing");
                None
            }
        }
    };
    for o in &file.desc.objects {
        let o = o.get_ref();
        let (ObjectKindDesc::Mesh, Some(rel)) = (o.kind, &o.file) else {
            continue;
        };
        let obj_path = file.resolve(rel);
        let Some(bytes) = hash_file(b"obj", rel, &obj_path, Kind::Obj) else {
            continue;
        };
        // MTL libraries named by the OBJ, resolved against the OBJ's folder.
        let text = String::from_utf8_lossy(&bytes);
        let obj_dir = obj_path.parent().unwrap_or(Path::new("")).to_path_buf();
        for line in text.lines() {
            let Some(rest) = line.trim_start().strip_prefix("mtllib") else {
                continue;
            };
            if !rest.starts_with(char::is_whitespace) {
                continue;
            }
            let mut names: Vec<&str> = vec![rest.trim()];
            names.extend(rest.split_whitespace());
            names.dedup();
            for n in names {
                let p = obj_dir.join(n);
                if p.is_file() {
                    hash_file(b"mtl", n, &p, Kind::Mtl);
                }
            }
        }
    }
    format!("{:016x}", h.0)
}

/// Status of one item in the summary.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    Rendered,
    Skipped,
    Failed,
    Interrupted,
    NotStarted,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::Rendered => "rendered",
            Status::Skipped => "skipped",
            Status::Failed => "failed",
            Status::Interrupted => "interrupted",
            Status::NotStarted => "not-started",
        }
    }
}

/// One row of the summary.
#[derive(Clone, Debug)]
pub struct Record {
    pub scene: String,
    pub output: String,
    /// Full image size and samples, once the scene file was read.
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub samples: Option<u32>,
    pub tile: Option<Region>,
    /// Wall time of the item: load, build, render and write.
    pub seconds: f64,
    pub rays: u64,
    /// Rays per second of the render itself (not load or write), in millions.
    pub mrays_per_s: Option<f64>,
    /// Pixels whose R, G, B or A came out infinite or NaN.
    pub nonfinite_pixels: u64,
    pub status: Status,
    pub error: Option<String>,
    pub hash: Option<String>,
}

/// Runs a batch. `Ok(())` when every item was rendered or skipped.
pub fn run_batch(opts: &BatchOptions) -> Result<()> {
    crate::cli::check_threads(opts.threads)?;
    // 1. Everything that can be checked before rendering (exit code 2 on error).
    crate::outputs::prepare_outdir(&opts.outdir)?;
    let jobs = collect_jobs(&opts.inputs)?;
    if jobs.is_empty() {
        return Err(Error::Usage(
            "batch: the inputs name no scene files (.toml)".into(),
        ));
    }
    let all = expand(&jobs, opts.tiles)?;
    let total = all.len();
    let items = select_shard(all, opts.shard);
    crate::interrupt::install();
    for item in &items {
        crate::outputs::remove_stale_temps(&opts.outdir.join(&item.output));
    }
    for summary in summary_names(opts.shard) {
        crate::outputs::remove_stale_temps(&opts.outdir.join(summary));
    }

    // 2. Render, one item after another.
    let ui = Ui::new(std::io::stderr().is_terminal(), items.len() as u64);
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
        if crate::interrupt::requested() {
            records.push(blank_record(job, item, Status::NotStarted));
            continue;
        }
        ui.start(&item.output.display().to_string());
        let rec = run_item(job, item, opts, &ui);
        ui.line(&format!("[{}/{}] {}", n + 1, items.len(), describe(&rec)));
        ui.done(rec.mrays_per_s);
        records.push(rec);
    }
    ui.finish();
    let interrupted = crate::interrupt::requested();
    if interrupted {
        ui.line("interrupted: stopped cleanly; finished outputs are complete, nothing partial was written");
    }

    // 3. Summary.
    print!("{}", table(&records));
    let [json_name, csv_name] = summary_names(opts.shard);
    let json_path = opts.outdir.join(json_name);
    let csv_path = opts.outdir.join(csv_name);
    let json = summary_json(&records, opts, interrupted, total);
    film::atomic_write(&json_path, |tmp| std::fs::write(tmp, json.as_bytes()))?;
    let csv = summary_csv(&records);
    film::atomic_write(&csv_path, |tmp| std::fs::write(tmp, csv.as_bytes()))?;

    let count = |s: Status| records.iter().filter(|r| r.status == s).count();
    let failed = count(Status::Failed);
    let done = count(Status::Rendered) + count(Status::Skipped);
    if interrupted {
        return Err(Error::Batch {
            msg: format!(
                "interrupted: {done} of {} items finished, {failed} failed; see {}",
                records.len(),
                csv_path.display()
            ),
            code: 130,
        });
    }
    if failed > 0 {
        return Err(Error::Batch {
            msg: format!(
                "{failed} of {} items failed; see {}",
                records.len(),
                csv_path.display()
            ),
            code: 1,
        });
    }
    Ok(())
}

/// The summary's file names in OUTDIR: `summary.json` and `.csv`, or per shard of N > 1
/// `summary.shard-K-of-N.json` and `.csv`.
fn summary_names(shard: Shard) -> [String; 2] {
    let stem = if shard.count > 1 {
        format!("summary.shard-{}-of-{}", shard.index, shard.count)
    } else {
        "summary".to_string()
    };
    [format!("{stem}.json"), format!("{stem}.csv")]
}

fn blank_record(job: &Job, item: &Item, status: Status) -> Record {
    Record {
        scene: job.scene.display().to_string(),
        output: item.output.display().to_string(),
        width: None,
        height: None,
        samples: None,
        tile: None,
        seconds: 0.0,
        rays: 0,
        mrays_per_s: None,
        nonfinite_pixels: 0,
        status,
        error: None,
        hash: None,
    }
}

/// Loads, checks, renders and writes one item; every failure ends up in the record.
fn run_item(job: &Job, item: &Item, opts: &BatchOptions, ui: &Ui) -> Record {
    let t0 = Instant::now();
    let mut rec = blank_record(job, item, Status::Failed);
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
    ui: &Ui,
    rec: &mut Record,
) -> Result<Status> {
    // Read, apply overrides, hash.
    let ov = &job.overrides;
    let mut set = opts.overrides.clone();
    ov.add_to(&mut set, &job.origin)
        .map_err(|m| Error::input(&job.scene, m))?;
    let file = SceneFile::load_with(&job.scene, &set)?;
    let im = &file.desc.image;
    let (w, h, spp) = (im.width, im.height, im.samples);
    rec.width = Some(w);
    rec.height = Some(h);
    rec.samples = Some(spp);
    let hash = job_hash(&file, ov, &opts.overrides);
    rec.hash = Some(hash.clone());

    // The region and the header.
    let mut header = film::header(Some(&job.scene), Some(spp));
    header.push((HASH_KEY.to_string(), hash.clone()));
    if !ov.canonical().is_empty() {
        header.push(("phongrt.batch.overrides".to_string(), ov.canonical()));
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
        rec.tile = Some(region);
    }
    let out_path = opts.outdir.join(&item.output);

    // Up to date?
    if opts.skip_existing && up_to_date(&out_path, &hash, region, &place) {
        return Ok(Status::Skipped);
    }

    // Compile, render (a panic in the renderer fails this scene only), write.
    let scene = Scene::compile(&file)?;
    for w in crate::lint::warnings(&scene, &[]) {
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
        cancel: Some(&crate::interrupt::CANCEL),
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
        && film::read_place(path)
            .is_ok_and(|p| crate::tiles::placed_as(&p, place, region.width, region.height))
}

fn resolution(r: &Record) -> String {
    match (r.width, r.height, r.tile) {
        (Some(w), Some(h), None) => format!("{w}x{h}"),
        (Some(w), Some(h), Some(t)) => {
            format!("{}x{}+{}+{} of {w}x{h}", t.width, t.height, t.x0, t.y0)
        }
        _ => "-".to_string(),
    }
}

fn describe(r: &Record) -> String {
    if r.status == Status::Failed {
        return format!(
            "{}: failed: {}",
            r.scene,
            r.error.as_deref().unwrap_or("unknown error")
        );
    }
    let mut s = format!("{}: {} {}", r.scene, r.status.name(), r.output);
    if let (Some(_), Some(spp)) = (r.width, r.samples) {
        s += &format!(" ({}, {spp} spp, {:.2} s", resolution(r), r.seconds);
        if let Some(m) = r.mrays_per_s {
            s += &format!(", {m:.2} Mrays/s");
        }
        s += ")";
        if r.nonfinite_pixels > 0 {
            s += &format!(
                "; warning: {} pixels are infinite or NaN",
                r.nonfinite_pixels
            );
        }
    }
    s
}

/// The summary table for stdout.
pub fn table(records: &[Record]) -> String {
    let head = [
        "scene",
        "resolution",
        "samples",
        "seconds",
        "Mrays/s",
        "output",
        "status",
    ];
    let rows: Vec<[String; 7]> = records
        .iter()
        .map(|r| {
            [
                r.scene.clone(),
                resolution(r),
                r.samples.map_or("-".into(), |s| s.to_string()),
                if r.status == Status::NotStarted {
                    "-".into()
                } else {
                    format!("{:.3}", r.seconds)
                },
                r.mrays_per_s.map_or("-".into(), |m| format!("{m:.2}")),
                r.output.clone(),
                r.status.name().to_string(),
            ]
        })
        .collect();
    let mut width = head.map(|h| h.chars().count());
    for row in &rows {
        for (i, c) in row.iter().enumerate() {
            width[i] = width[i].max(c.chars().count());
        }
    }
    let numeric = [false, false, true, true, true, false, false];
    let fmt_row = |cells: &[String]| -> String {
        let mut line = String::new();
        for (i, c) in cells.iter().enumerate() {
            let pad = width[i] - c.chars().count();
            if i > 0 {
                line.push_str("  ");
            }
            if numeric[i] {
                line.push_str(&" ".repeat(pad));
                line.push_str(c);
            } else {
                line.push_str(c);
                if i + 1 < cells.len() {
                    line.push_str(&" ".repeat(pad));
                }
            }
        }
        line.push('\n');
        line
    };
    let mut out = fmt_row(&head.map(String::from));
    out += &fmt_row(&width.map(|w| "-".repeat(w)));
    for row in &rows {
        out += &fmt_row(row);
    }
    out
}

/// A JSON string literal.
pub fn json_str(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 || c == '\u{2028}' || c == '\u{2029}' => {
                out.push_str(&format!("\\u{:04x}", c as u32))
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

fn json_opt<T: ToString>(v: Option<T>) -> String {
    v.map_or("null".to_string(), |v| v.to_string())
}

/// A finite f64 as a JSON number.
fn json_f64(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.6}")
    } else {
        "null".to_string()
    }
}

/// `summary.json`: the batch options, counts by status and one object per item.
/// `batch_items` is the number of items of the whole batch (all shards), so that joining the shards'
/// summaries can tell a complete set.
pub fn summary_json(
    records: &[Record],
    opts: &BatchOptions,
    interrupted: bool,
    batch_items: usize,
) -> String {
    let mut s = String::from("{\n");
    s += &format!(
        "  \"phongrt_version\": {},\n",
        json_str(env!("CARGO_PKG_VERSION"))
    );
    s += &format!(
        "  \"shard\": {{\"index\": {}, \"count\": {}}},\n",
        opts.shard.index, opts.shard.count
    );
    s += &format!("  \"batch_items\": {batch_items},\n");
    s += &format!(
        "  \"tiles\": {},\n",
        opts.tiles
            .map_or("null".to_string(), |g| json_str(&g.to_string()))
    );
    s += &format!("  \"interrupted\": {interrupted},\n");
    let statuses = [
        Status::Rendered,
        Status::Skipped,
        Status::Failed,
        Status::Interrupted,
        Status::NotStarted,
    ];
    let counts: Vec<String> = statuses
        .iter()
        .map(|&st| {
            format!(
                "{}: {}",
                json_str(st.name()),
                records.iter().filter(|r| r.status == st).count()
            )
        })
        .collect();
    s += &format!("  \"counts\": {{{}}},\n", counts.join(", "));
    s += "  \"items\": [";
    for (i, r) in records.iter().enumerate() {
        s += if i == 0 { "\n" } else { ",\n" };
        let tile = r.tile.map_or("null".to_string(), |t| {
            format!(
                "{{\"x\": {}, \"y\": {}, \"width\": {}, \"height\": {}}}",
                t.x0, t.y0, t.width, t.height
            )
        });
        s += &format!(
            "    {{\"scene\": {}, \"output\": {}, \"status\": {}, \"width\": {}, \"height\": {}, \"samples\": {}, \"tile\": {tile}, \"seconds\": {}, \"rays\": {}, \"mrays_per_s\": {}, \"nonfinite_pixels\": {}, \"hash\": {}, \"error\": {}}}",
            json_str(&r.scene),
            json_str(&r.output),
            json_str(r.status.name()),
            json_opt(r.width),
            json_opt(r.height),
            json_opt(r.samples),
            json_f64(r.seconds),
            r.rays,
            r.mrays_per_s.map_or("null".to_string(), json_f64),
            r.nonfinite_pixels,
            r.hash.as_deref().map_or("null".to_string(), json_str),
            r.error.as_deref().map_or("null".to_string(), json_str),
        );
    }
    s += if records.is_empty() {
        "]\n}\n"
    } else {
        "\n  ]\n}\n"
    };
    s
}

/// A CSV field (RFC 4180 quoting).
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// `summary.csv`: one row per item.
pub fn summary_csv(records: &[Record]) -> String {
    let mut s = String::from(
        "scene,output,status,width,height,samples,tile_x,tile_y,tile_width,tile_height,seconds,rays,mrays_per_s,hash,error,nonfinite_pixels\n",
    );
    let opt = |v: Option<u32>| v.map_or(String::new(), |v| v.to_string());
    for r in records {
        let cells = [
            csv_field(&r.scene),
            csv_field(&r.output),
            r.status.name().to_string(),
            opt(r.width),
            opt(r.height),
            opt(r.samples),
            opt(r.tile.map(|t| t.x0)),
            opt(r.tile.map(|t| t.y0)),
            opt(r.tile.map(|t| t.width)),
            opt(r.tile.map(|t| t.height)),
            format!("{:.6}", r.seconds),
            r.rays.to_string(),
            r.mrays_per_s.map_or(String::new(), |m| format!("{m:.6}")),
            r.hash.clone().unwrap_or_default(),
            csv_field(r.error.as_deref().unwrap_or("")),
            r.nonfinite_pixels.to_string(),
        ];
        s += &cells.join(",");
        s.push('\n');
    }
    s
}

/// Progress on stderr: two bars (the batch, the current scene's rows) on a terminal, plain lines
/// otherwise.
struct Ui {
    bars: Option<(
        indicatif::MultiProgress,
        indicatif::ProgressBar,
        indicatif::ProgressBar,
    )>,
}

impl Ui {
    fn new(terminal: bool, items: u64) -> Ui {
        let bars = terminal.then(|| {
            let multi = indicatif::MultiProgress::new();
            let batch = multi.add(indicatif::ProgressBar::new(items));
            if let Ok(st) = indicatif::ProgressStyle::with_template(
                "batch {bar:30} {pos}/{len} scenes, ETA {eta} {msg}",
            ) {
                batch.set_style(st);
            }
            let scene = multi.add(indicatif::ProgressBar::new(1));
            if let Ok(st) = indicatif::ProgressStyle::with_template(
                "scene {bar:30} {percent:>3}% rows, ETA {eta} {msg}",
            ) {
                scene.set_style(st);
            }
            (multi, batch, scene)
        });
        Ui { bars }
    }

    fn line(&self, msg: &str) {
        match &self.bars {
            Some((multi, _, _)) => {
                let _ = multi.println(format!("phongrt: {msg}"));
            }
            None => eprintln!("phongrt: {msg}"),
        }
    }

    fn start(&self, name: &str) {
        if let Some((_, _, scene)) = &self.bars {
            scene.set_message(name.to_string());
            scene.set_length(1);
            scene.reset();
        }
    }

    fn scene_rows(&self, rows: u64) {
        if let Some((_, _, scene)) = &self.bars {
            scene.set_length(rows);
            scene.reset();
        }
    }

    fn row_done(&self) {
        if let Some((_, _, scene)) = &self.bars {
            scene.inc(1);
        }
    }

    fn done(&self, mrays: Option<f64>) {
        if let Some((_, batch, _)) = &self.bars {
            batch.inc(1);
            if let Some(m) = mrays {
                batch.set_message(format!("(last {m:.2} Mrays/s)"));
            }
        }
    }

    fn finish(&self) {
        if let Some((multi, batch, scene)) = &self.bars {
            scene.finish_and_clear();
            batch.finish_and_clear();
            let _ = multi.clear();
        }
    }
}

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
    /// Items by status name, in [`Status`] order.
    pub counts: Vec<(&'static str, u64)>,
    pub json: String,
}

impl Joined {
    /// Every shard present and every item rendered or skipped.
    pub fn complete(&self) -> bool {
        self.missing.is_empty()
            && self.failed.is_empty()
            && self.interrupted.is_empty()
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
        let counts: Vec<String> = self
            .counts
            .iter()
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

/// Joins the `summary.json` files of a batch's shards (`summary.shard-K-of-N.json`, or one unsharded
/// `summary.json`) into one summary: every item with its shard, counts over all of them, and the
/// shards that are missing, have failed items or were interrupted. The files must be of one batch
/// (same shard count, tiles and phongrt version) and name each shard once; otherwise it is an input
/// error.
pub fn join_summaries(inputs: &[PathBuf]) -> Result<Joined> {
    use serde_json::Value;
    if inputs.is_empty() {
        return Err(Error::Usage("summary: no summary.json files given".into()));
    }
    struct Shard {
        index: u32,
        interrupted: bool,
        items: Vec<serde_json::Map<String, Value>>,
    }
    let mut shards: Vec<Shard> = Vec::new();
    let mut first: Option<(PathBuf, u32, Value, Value, Option<u64>)> = None;
    for path in inputs {
        let text = crate::limits::read_regular_text(path, crate::limits::Kind::Summary)?;
        let v: Value = serde_json::from_str(&text)
            .map_err(|e| Error::input(path, format!("not a JSON summary: {e}")))?;
        let bad = |what: &str| Error::input(path, format!("not a phongrt batch summary: {what}"));
        let u32_at = |ptr: &str| {
            v.pointer(ptr)
                .and_then(Value::as_u64)
                .and_then(|n| u32::try_from(n).ok())
        };
        let index = u32_at("/shard/index").ok_or_else(|| bad("no shard.index"))?;
        let count = u32_at("/shard/count")
            .filter(|&c| c >= 1 && index < c)
            .ok_or_else(|| bad("no shard.count above shard.index"))?;
        let tiles = v.get("tiles").cloned().unwrap_or(Value::Null);
        let version = v.get("phongrt_version").cloned().unwrap_or(Value::Null);
        let batch_items = v.get("batch_items").and_then(Value::as_u64);
        let items = v
            .get("items")
            .and_then(Value::as_array)
            .ok_or_else(|| bad("no items list"))?
            .iter()
            .map(|it| {
                it.as_object()
                    .cloned()
                    .ok_or_else(|| bad("an item is not an object"))
            })
            .collect::<Result<Vec<_>>>()?;
        match &first {
            None => first = Some((path.clone(), count, tiles, version, batch_items)),
            Some((p0, c0, t0, v0, n0)) => {
                let differs = |what: &str, a: String, b: String| {
                    Error::input(
                        path,
                        format!(
                            "is a summary of another batch than {}: {what} {a} vs {b}",
                            p0.display()
                        ),
                    )
                };
                if count != *c0 {
                    return Err(differs("shard count", count.to_string(), c0.to_string()));
                }
                if tiles != *t0 {
                    return Err(differs("tiles", tiles.to_string(), t0.to_string()));
                }
                if version != *v0 {
                    return Err(differs(
                        "phongrt version",
                        version.to_string(),
                        v0.to_string(),
                    ));
                }
                if batch_items.is_some() && n0.is_some() && batch_items != *n0 {
                    return Err(differs("batch items", json_opt(batch_items), json_opt(*n0)));
                }
            }
        }
        if let Some(k) = shards.iter().position(|s| s.index == index) {
            return Err(Error::input(
                path,
                format!(
                    "shard {index} is given twice (also {})",
                    inputs[k].display()
                ),
            ));
        }
        shards.push(Shard {
            index,
            interrupted: v.get("interrupted").and_then(Value::as_bool) == Some(true),
            items,
        });
    }
    let (_, count, tiles, version, batch_items) = first.expect("one input at least");
    let status_of = |it: &serde_json::Map<String, Value>| {
        it.get("status")
            .and_then(Value::as_str)
            .unwrap_or("")
            .to_string()
    };
    let mut present: Vec<u32> = shards.iter().map(|s| s.index).collect();
    present.sort_unstable();
    let missing: Vec<u32> = (0..count).filter(|k| !present.contains(k)).collect();
    let shard_with = |names: &[&str]| -> Vec<u32> {
        let mut v: Vec<u32> = shards
            .iter()
            .filter(|s| {
                s.items
                    .iter()
                    .any(|it| names.contains(&status_of(it).as_str()))
            })
            .map(|s| s.index)
            .collect();
        v.sort_unstable();
        v
    };
    let failed = shard_with(&[Status::Failed.name()]);
    let mut interrupted = shard_with(&[Status::Interrupted.name(), Status::NotStarted.name()]);
    for s in &shards {
        if s.interrupted && !interrupted.contains(&s.index) {
            interrupted.push(s.index);
        }
    }
    interrupted.sort_unstable();
    let mut items: Vec<(u32, serde_json::Map<String, Value>)> = shards
        .iter()
        .flat_map(|s| s.items.iter().map(move |it| (s.index, it.clone())))
        .collect();
    let output_of = |it: &serde_json::Map<String, Value>| {
        it.get("output")
            .and_then(Value::as_str)
            .unwrap_or("")
            .to_string()
    };
    items.sort_by_key(|(k, it)| (output_of(it), *k));
    let statuses = [
        Status::Rendered,
        Status::Skipped,
        Status::Failed,
        Status::Interrupted,
        Status::NotStarted,
    ];
    let counts: Vec<(&'static str, u64)> = statuses
        .iter()
        .map(|st| {
            (
                st.name(),
                items
                    .iter()
                    .filter(|(_, it)| status_of(it) == st.name())
                    .count() as u64,
            )
        })
        .collect();

    let ints = |v: &[u32]| Value::from(v.iter().map(|&k| Value::from(k)).collect::<Vec<_>>());
    let mut out = serde_json::Map::new();
    out.insert("phongrt_version".into(), version);
    out.insert(
        "shards".into(),
        serde_json::json!({
            "count": count,
            "present": ints(&present),
            "missing": ints(&missing),
            "failed": ints(&failed),
            "interrupted": ints(&interrupted),
        }),
    );
    out.insert("tiles".into(), tiles);
    out.insert(
        "batch_items".into(),
        batch_items.map_or(Value::Null, Value::from),
    );
    let mut counts_obj = serde_json::Map::new();
    for (name, n) in &counts {
        counts_obj.insert((*name).into(), Value::from(*n));
    }
    out.insert("counts".into(), Value::Object(counts_obj));
    let joined_items: Vec<Value> = items
        .iter()
        .map(|(k, it)| {
            let mut it = it.clone();
            it.insert("shard".into(), Value::from(*k));
            Value::Object(it)
        })
        .collect();
    let n_items = joined_items.len() as u64;
    out.insert("items".into(), Value::from(joined_items));
    let mut joined = Joined {
        shard_count: count,
        present,
        missing,
        failed,
        interrupted,
        batch_items,
        items: n_items,
        counts,
        json: String::new(),
    };
    out.insert("complete".into(), Value::from(joined.complete()));
    joined.json =
        serde_json::to_string_pretty(&Value::Object(out)).expect("JSON of JSON values") + "\n";
    Ok(joined)
}

/// `phongrt summary`: joins the shards' summaries into `output` (written atomically), prints what it
/// found, and fails (exit code 1) when a shard is missing, failed or was interrupted.
pub fn run_summary(inputs: &[PathBuf], output: &Path) -> Result<()> {
    let joined = join_summaries(inputs)?;
    film::atomic_write(output, |tmp| std::fs::write(tmp, joined.json.as_bytes()))?;
    println!("{}", joined.describe());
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

    #[test]
    fn job_list_words_and_escaping() {
        assert_eq!(
            words(r#"  "a b.toml" width=3 # c"#).unwrap(),
            vec!["a b.toml", "width=3"]
        );
        assert_eq!(words("# only a comment").unwrap(), Vec::<String>::new());
        assert!(words("\"open").is_err());
        assert_eq!(json_str("a\"b\\c\nd\u{1}"), r#""a\"b\\c\nd\u0001""#);
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("say \"hi\""), "\"say \"\"hi\"\"\"");
        assert_eq!(csv_field("plain"), "plain");
    }
}
