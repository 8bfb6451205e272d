//! `phongrt._phongrt`: the extension module under the Python package `phongrt` (python/phongrt/).
//!
//! A thin layer over the library: the description, overrides, compilation, render loop, explain and
//! batch steps are phongrt's own functions, called as the command line calls them. What is added
//! here is only what Python needs: the compiled scene kept between renders (with
//! [`Scene::recompile`], which shares the BVHs when the objects are unchanged), the GIL released
//! while work runs, Ctrl-C polled while a render runs, numpy arrays that take over the renderer's
//! buffers, and errors as Python exceptions.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

use numpy::ndarray::{Array2, Array3};
use numpy::{PyArray3, PyReadonlyArray3};
use pyo3::create_exception;
use pyo3::exceptions::{PyKeyboardInterrupt, PyMemoryError, PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use phongrt::aov::Aov;
use phongrt::cmd::batch::summary::Record;
use phongrt::cmd::batch::{BatchOptions, Plan};
use phongrt::description::{Overrides, SceneFile};
use phongrt::error::Error;
use phongrt::film::{self, Film};
use phongrt::render::{Hooks, RenderOptions, check_threads, render_interleaved};
use phongrt::scene::Scene;

create_exception!(
    _phongrt,
    SceneError,
    PyValueError,
    "A bad scene description or override: `file`, `line` (or None) and `key` (or None) say where."
);

/// A phongrt error as a Python exception: bad input is `SceneError` (a `ValueError`) with the file,
/// line and key as attributes, a bad argument `ValueError`, an I/O failure `OSError`, a memory limit
/// `MemoryError`, a stopped render `KeyboardInterrupt`.
fn py_err(py: Python<'_>, e: Error) -> PyErr {
    let text = e.to_string();
    match e {
        Error::Input { file, msg } => {
            let err = SceneError::new_err(text);
            let (line, key) = place_of(&msg);
            let v = err.value(py);
            let _ = v.setattr("file", file.display().to_string());
            let _ = v.setattr("line", line);
            let _ = v.setattr("key", key);
            let _ = v.setattr("detail", msg);
            err
        }
        Error::Usage(_) => PyValueError::new_err(text),
        Error::Io { source, .. } => PyOSError::new_err((source.raw_os_error().unwrap_or(0), text)),
        Error::Limit { .. } => PyMemoryError::new_err(text),
        Error::Interrupted(_) => PyKeyboardInterrupt::new_err(text),
        Error::Batch { .. } => PyOSError::new_err(text),
        Error::Threshold(_) => PyValueError::new_err(text),
    }
}

/// The line and the key an input error's message names: `line N: ...` or `--set KEY=VALUE: ...`
/// first, then the key as the message writes it (`` `image.samples` ``, `[camera]: fov_y ...`,
/// `light[0]: spot_cutoff ...`, `` unknown key `k` in `material[0]` ``).
fn place_of(msg: &str) -> (Option<usize>, Option<String>) {
    let mut rest = msg;
    let mut line = None;
    let mut key_of_override = None;
    if let Some(r) = msg.strip_prefix("line ") {
        let digits: String = r.chars().take_while(char::is_ascii_digit).collect();
        line = digits.parse().ok();
        rest = r[digits.len()..].trim_start_matches(':').trim_start();
    } else if let Some(r) = msg.strip_prefix("--set ") {
        if let Some((kv, after)) = r.split_once(": ") {
            key_of_override = kv.split_once('=').map(|(k, _)| k.trim().to_string());
            rest = after;
        }
    }
    let word = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect()
    };
    // `unknown key `k` in `table``.
    if let Some(r) = rest.strip_prefix("unknown key `") {
        let (k, after) = r.split_once('`').unwrap_or((r, ""));
        let table = after
            .strip_prefix(" in `")
            .and_then(|t| t.split_once('`'))
            .map(|(t, _)| t);
        let key = match table {
            Some(t) => format!("{t}.{k}"),
            None => k.to_string(),
        };
        return (line, Some(key));
    }
    // `` `image.samples`: ... ``
    if let Some(r) = rest.strip_prefix('`')
        && let Some((k, _)) = r.split_once('`')
    {
        return (line, Some(k.to_string()));
    }
    // `[camera]: fov_y must ...`, `light[0]: spot_cutoff must ...`, `object[2]: key `x` ...`.
    if let Some((table, after)) = rest.split_once(": ") {
        let table = match table.strip_prefix('[').and_then(|t| t.strip_suffix(']')) {
            Some(t) if !t.contains('[') => t,
            _ => table,
        };
        let is_table = !table.is_empty()
            && table
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "_[]".contains(c));
        if is_table {
            let named = match after.split('`').nth(1) {
                Some(q) => word(q),
                None => word(after),
            };
            let key = if named.is_empty() {
                table.to_string()
            } else {
                format!("{table}.{named}")
            };
            return (line, Some(key_of_override.unwrap_or(key)));
        }
    }
    (line, key_of_override)
}

/// `--size`, `--samples`, then each `--set KEY=VALUE`, as the command line orders them.
fn push_overrides(
    ov: &mut Overrides,
    size: Option<(u32, u32)>,
    samples: Option<u32>,
    set: &[String],
) -> PyResult<()> {
    if let Some((w, h)) = size {
        ov.size(w, h);
    }
    if let Some(n) = samples {
        ov.samples(n);
    }
    for s in set {
        ov.set(s).map_err(PyValueError::new_err)?;
    }
    Ok(())
}

/// Runs `work` on a thread of its own with the GIL released, polling Python's signal handlers every
/// 20 ms meanwhile: a pending KeyboardInterrupt (or any error a handler raises) sets the flag the
/// render loop checks between bands of rows, waits for the render to stop, and is returned.
fn interruptible<T: Send>(
    py: Python<'_>,
    work: impl FnOnce(&AtomicBool) -> T + Send,
) -> PyResult<T> {
    let cancel = AtomicBool::new(false);
    let done = (Mutex::new(false), Condvar::new());
    std::thread::scope(|s| {
        let handle = s.spawn(|| {
            let out = work(&cancel);
            *done.0.lock().unwrap_or_else(|p| p.into_inner()) = true;
            done.1.notify_all();
            out
        });
        // Up to 20 ms without the GIL, or until the render ends.
        let wait = || {
            let guard = done.0.lock().unwrap_or_else(|p| p.into_inner());
            drop(
                done.1
                    .wait_timeout_while(guard, Duration::from_millis(20), |d| !*d),
            );
        };
        // (A panicking render never sets `done`; its thread is finished all the same.)
        let finished = || *done.0.lock().unwrap_or_else(|p| p.into_inner()) || handle.is_finished();
        let mut pending = None;
        loop {
            py.detach(wait);
            if finished() {
                break;
            }
            if let Err(e) = py.check_signals() {
                cancel.store(true, Ordering::SeqCst);
                pending = Some(e);
                while !finished() {
                    py.detach(wait);
                }
                break;
            }
        }
        let out = match handle.join() {
            Ok(out) => out,
            Err(_) => {
                return Err(PyOSError::new_err(
                    "internal error: the renderer panicked on this scene",
                ));
            }
        };
        match pending {
            Some(e) => Err(e),
            None => Ok(out),
        }
    })
}

/// A scene description, compiled once; renders and explanations with overrides recompile against
/// it, sharing its BVHs while the objects stay the same.
#[pyclass(name = "_Scene", module = "phongrt._phongrt", frozen)]
struct PyScene {
    /// The file (or `<string>` for TOML text: its relative paths are then relative to the working
    /// folder), as errors and the EXR header name it.
    path: PathBuf,
    from_text: bool,
    text: String,
    base: Overrides,
    scene: Scene,
    /// How long reading and compiling took, less the BVH build.
    load_time: Duration,
    /// Set by the first render of the scene as compiled (which reports the load and the build).
    rendered: AtomicBool,
}

impl PyScene {
    /// The description with the base overrides and then these, and the scene compiled from it
    /// (the base scene itself when nothing is added).
    fn configure(
        &self,
        py: Python<'_>,
        size: Option<(u32, u32)>,
        samples: Option<u32>,
        set: &[String],
        one_sample: bool,
    ) -> PyResult<(Overrides, SceneFile, Option<Scene>)> {
        let mut ov = self.base.clone();
        push_overrides(&mut ov, size, samples, set)?;
        let added = ov != self.base || one_sample;
        let (path, text) = (&self.path, self.text.clone());
        py.detach(|| {
            let mut file = SceneFile::parse_with(path, text, &ov)?;
            if one_sample {
                file.desc.image.samples = 1;
            }
            let scene = if added {
                Some(self.scene.recompile(&file)?)
            } else {
                None
            };
            Ok((ov, file, scene))
        })
        .map_err(|e| py_err(py, e))
    }
}

#[pymethods]
impl PyScene {
    /// Loads `path` (or parses `text`, named `path` in errors) with the overrides, and compiles it.
    #[new]
    #[pyo3(signature = (path, text=None, size=None, samples=None, set=Vec::new()))]
    fn new(
        py: Python<'_>,
        path: PathBuf,
        text: Option<String>,
        size: Option<(u32, u32)>,
        samples: Option<u32>,
        set: Vec<String>,
    ) -> PyResult<PyScene> {
        let mut base = Overrides::default();
        push_overrides(&mut base, size, samples, &set)?;
        let from_text = text.is_some();
        let (text, scene, load_time) = py
            .detach(|| -> phongrt::error::Result<(String, Scene, Duration)> {
                let t0 = Instant::now();
                let file = match text {
                    Some(t) => SceneFile::parse_with(&path, t, &base)?,
                    None => SceneFile::load_with(&path, &base)?,
                };
                let scene = Scene::compile(&file)?;
                let load = t0.elapsed().saturating_sub(scene.stats().build_time);
                Ok((file.text, scene, load))
            })
            .map_err(|e| py_err(py, e))?;
        Ok(PyScene {
            path,
            from_text,
            text,
            base,
            scene,
            load_time,
            rendered: AtomicBool::new(false),
        })
    }

    /// Renders with these overrides added; returns (rgba, layers or None, groups, stats, header,
    /// warnings). `rgba` is H×W×4 float32 and `layers` H×W×C float32 (the channels of `groups`,
    /// each `(name, first channel, channel count)`), both numpy arrays that own the render's buffers.
    #[pyo3(signature = (size=None, samples=None, set=Vec::new(), aovs=Vec::new(), threads=None))]
    #[allow(clippy::type_complexity)]
    fn render<'py>(
        &self,
        py: Python<'py>,
        size: Option<(u32, u32)>,
        samples: Option<u32>,
        set: Vec<String>,
        aovs: Vec<String>,
        threads: Option<usize>,
    ) -> PyResult<Bound<'py, PyList>> {
        check_threads(threads).map_err(|e| py_err(py, e))?;
        let t0 = Instant::now();
        let (ov, _file, recompiled) = self.configure(py, size, samples, &set, false)?;
        let compile_time = t0.elapsed();
        let scene = recompiled.as_ref().unwrap_or(&self.scene);
        let aovs = Aov::parse_list(aovs.iter().map(String::as_str), scene.lights().len())
            .map_err(|m| PyValueError::new_err(format!("aovs: {m}")))?;
        let warnings = phongrt::scene::lint::warnings(scene, &aovs);
        let im = scene.image();
        let layer_channels: usize = im
            .aovs
            .iter()
            .chain(&aovs)
            .map(|a| a.channels().len())
            .sum();
        phongrt::util::limits::check_memory(
            &self.path,
            &format!(
                "rendering {}x{} with {layer_channels} layer channels",
                im.width, im.height
            ),
            phongrt::util::limits::image_bytes(im.width, im.height, layer_channels, false),
        )
        .map_err(|e| py_err(py, e))?;
        let opts = RenderOptions {
            threads,
            progress: false,
            aovs,
            illustrate: None,
        };
        let rendered = interruptible(py, |cancel| {
            let hooks = Hooks {
                cancel: Some(cancel),
                on_row: None,
            };
            render_interleaved(scene, &opts, hooks)
        })?
        .map_err(|e| PyOSError::new_err(format!("cannot start worker threads: {e}")))?
        .ok_or_else(|| PyKeyboardInterrupt::new_err("render interrupted"))?;

        let (w, h) = (im.width as usize, im.height as usize);
        let rgba = Array2::from(rendered.film.rgba)
            .into_shape_with_order((h, w, 4))
            .expect("the film holds width × height pixels");
        let rgba = PyArray3::from_owned_array(py, rgba);
        let layers = &rendered.layers;
        let layer_array = if layers.channels == 0 {
            py.None()
        } else {
            let a = Array3::from_shape_vec((h, w, layers.channels), rendered.layers.data)
                .expect("the layers hold width × height × channels samples");
            PyArray3::from_owned_array(py, a).into_any().unbind()
        };
        let groups: Vec<(String, usize, usize)> = rendered.layers.groups;
        let names: Vec<String> = rendered.layers.names;

        let st = PyDict::new(py);
        let s = &rendered.stats;
        let ss = scene.stats();
        st.set_item("width", im.width)?;
        st.set_item("height", im.height)?;
        st.set_item("samples", im.samples)?;
        st.set_item("primary_rays", s.primary_rays)?;
        st.set_item("shadow_rays", s.shadow_rays)?;
        st.set_item("rays", s.rays())?;
        st.set_item("render_time", s.render_time.as_secs_f64())?;
        st.set_item("mrays_per_s", s.mrays_per_s())?;
        st.set_item("triangles", ss.triangles)?;
        // Loading and building as this render needed them: the scene's own on its first render
        // without overrides (nothing on later ones), else the recompilation's (no BVH build when
        // the objects are unchanged).
        let (load, build, reused) = match &recompiled {
            Some(r) => (
                compile_time.saturating_sub(r.stats().build_time),
                r.stats().build_time,
                self.scene.shares_bvh(r),
            ),
            None if !self.rendered.swap(true, Ordering::SeqCst) => {
                (self.load_time, ss.build_time, false)
            }
            None => (compile_time, Duration::ZERO, true),
        };
        st.set_item("load_time", load.as_secs_f64())?;
        st.set_item("build_time", build.as_secs_f64())?;
        st.set_item("bvh_reused", reused)?;

        let mut header = film::header(
            (!self.from_text).then_some(self.path.as_path()),
            Some(im.samples),
        );
        // A glTF scene's source file, its hash and the camera used, as the command writes them.
        header.extend(scene.provenance().iter().cloned());
        if !ov.is_empty() {
            header.push(("phongrt.overrides".to_string(), ov.canonical()));
        }
        let out = PyList::empty(py);
        out.append(rgba)?;
        out.append(layer_array)?;
        out.append(groups)?;
        out.append(names)?;
        out.append(st)?;
        out.append(header)?;
        out.append(warnings)?;
        Ok(out)
    }

    /// `explain --json` of pixel (x, y) with these overrides added (one sample per pixel, as the
    /// command evaluates it), as the JSON text.
    #[pyo3(signature = (x, y, size=None, set=Vec::new()))]
    fn explain(
        &self,
        py: Python<'_>,
        x: u32,
        y: u32,
        size: Option<(u32, u32)>,
        set: Vec<String>,
    ) -> PyResult<String> {
        let (_ov, file, scene) = self.configure(py, size, None, &set, true)?;
        let scene = scene.expect("one sample per pixel is always a recompilation");
        let kinds = phongrt::cmd::explain::light_kinds(&file);
        let e = py
            .detach(|| phongrt::cmd::explain::explain(&scene, &kinds, x, y))
            .map_err(|e| py_err(py, e))?;
        Ok(phongrt::cmd::explain::json(&e))
    }

    /// The description's path as given (`<string>` for TOML text).
    #[getter]
    fn path(&self) -> String {
        self.path.display().to_string()
    }

    /// Image width, height and samples of the compiled description.
    #[getter]
    fn image(&self) -> (u32, u32, u32) {
        let im = self.scene.image();
        (im.width, im.height, im.samples)
    }

    #[getter]
    fn lights(&self) -> usize {
        self.scene.lights().len()
    }

    #[getter]
    fn triangles(&self) -> usize {
        self.scene.stats().triangles
    }

    /// Seconds the first load and BVH build took.
    #[getter]
    fn load_time(&self) -> f64 {
        self.load_time.as_secs_f64()
    }

    #[getter]
    fn build_time(&self) -> f64 {
        self.scene.stats().build_time.as_secs_f64()
    }
}

/// Writes the EXR the command line would: `rgba` (H×W×4) and the layer channels `names` of `layers`
/// (H×W×C) with the header strings, staged and renamed into place.
#[pyfunction]
#[pyo3(signature = (path, rgba, layers, names, header))]
fn write_exr(
    py: Python<'_>,
    path: PathBuf,
    rgba: PyReadonlyArray3<'_, f32>,
    layers: Option<PyReadonlyArray3<'_, f32>>,
    names: Vec<String>,
    header: Vec<(String, String)>,
) -> PyResult<()> {
    // Every failure here is of the output path or the disk: OSError (not SceneError).
    let os_err = |e: Error| PyOSError::new_err(e.to_string());
    phongrt::util::outputs::check_output(&path, "exr").map_err(os_err)?;
    let a = rgba.as_array();
    let (h, w, c) = a.dim();
    if c != 4 {
        return Err(PyValueError::new_err("rgba must be H×W×4"));
    }
    let mut film = Film::new(w as u32, h as u32);
    for (p, px) in film.rgba.iter_mut().enumerate() {
        let (y, x) = (p / w, p % w);
        *px = [a[[y, x, 0]], a[[y, x, 1]], a[[y, x, 2]], a[[y, x, 3]]];
    }
    if let Some(l) = &layers {
        let l = l.as_array();
        if l.dim().0 != h || l.dim().1 != w || l.dim().2 != names.len() {
            return Err(PyValueError::new_err("layers must be H×W×len(names)"));
        }
        for (ch, name) in names.iter().enumerate() {
            let plane: Vec<f32> = l
                .slice(numpy::ndarray::s![.., .., ch])
                .iter()
                .copied()
                .collect();
            film.add_layer(name, plane).map_err(PyValueError::new_err)?;
        }
    }
    py.detach(|| film::write_exr(&path, &film, &header))
        .map_err(os_err)
}

/// The batch options from the arguments the Python functions take (those of `phongrt batch`).
#[allow(clippy::too_many_arguments)]
fn batch_options(
    inputs: Vec<PathBuf>,
    outdir: PathBuf,
    skip_existing: bool,
    shard: Option<&str>,
    tiles: Option<&str>,
    threads: Option<usize>,
    size: Option<(u32, u32)>,
    samples: Option<u32>,
    set: &[String],
) -> PyResult<BatchOptions> {
    let mut overrides = Overrides::default();
    push_overrides(&mut overrides, size, samples, set)?;
    Ok(BatchOptions {
        inputs,
        outdir,
        skip_existing,
        shard: match shard {
            Some(s) => s
                .parse()
                .map_err(|m: String| PyValueError::new_err(format!("shard: {m}")))?,
            None => Default::default(),
        },
        tiles: match tiles {
            Some(t) => Some(
                t.parse()
                    .map_err(|m: String| PyValueError::new_err(format!("tiles: {m}")))?,
            ),
            None => None,
        },
        threads,
        overrides,
    })
}

/// The plan without its side effects (for a worker running one item).
fn plan_quietly(opts: &BatchOptions) -> phongrt::error::Result<Plan> {
    phongrt::cmd::batch::plan_items(opts)
}

/// `phongrt batch`'s step 1: checks the inputs, creates OUTDIR, and lists this shard's items as
/// (scene, output) in the batch's order; also the size of the whole batch.
#[pyfunction]
#[pyo3(signature = (inputs, outdir, skip_existing=false, shard=None, tiles=None, threads=None, size=None, samples=None, set=Vec::new()))]
#[allow(clippy::too_many_arguments)]
fn batch_plan(
    py: Python<'_>,
    inputs: Vec<PathBuf>,
    outdir: PathBuf,
    skip_existing: bool,
    shard: Option<&str>,
    tiles: Option<&str>,
    threads: Option<usize>,
    size: Option<(u32, u32)>,
    samples: Option<u32>,
    set: Vec<String>,
) -> PyResult<(Vec<(String, String)>, usize)> {
    let opts = batch_options(
        inputs,
        outdir,
        skip_existing,
        shard,
        tiles,
        threads,
        size,
        samples,
        &set,
    )?;
    let plan = py
        .detach(|| phongrt::cmd::batch::plan(&opts))
        .map_err(|e| py_err(py, e))?;
    let items = plan
        .items
        .iter()
        .map(|it| {
            (
                plan.jobs[it.job].scene.display().to_string(),
                it.output.display().to_string(),
            )
        })
        .collect();
    Ok((items, plan.total))
}

/// `phongrt batch`'s step 2 for item `index` of the plan: renders and writes it (or skips it), and
/// returns its summary record as JSON. Failures of the scene are in the record, as in a batch.
#[pyfunction]
#[pyo3(signature = (inputs, outdir, index, skip_existing=false, shard=None, tiles=None, threads=None, size=None, samples=None, set=Vec::new()))]
#[allow(clippy::too_many_arguments)]
fn batch_item(
    py: Python<'_>,
    inputs: Vec<PathBuf>,
    outdir: PathBuf,
    index: usize,
    skip_existing: bool,
    shard: Option<&str>,
    tiles: Option<&str>,
    threads: Option<usize>,
    size: Option<(u32, u32)>,
    samples: Option<u32>,
    set: Vec<String>,
) -> PyResult<String> {
    let opts = batch_options(
        inputs,
        outdir,
        skip_existing,
        shard,
        tiles,
        threads,
        size,
        samples,
        &set,
    )?;
    let plan = py
        .detach(|| plan_quietly(&opts))
        .map_err(|e| py_err(py, e))?;
    if index >= plan.items.len() {
        return Err(PyValueError::new_err(format!(
            "item {index} of a shard of {} items",
            plan.items.len()
        )));
    }
    let record = py.detach(|| phongrt::cmd::batch::run_one(&plan, index, &opts));
    serde_json::to_string(&record).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// `phongrt batch`'s step 3: writes summary.json and summary.csv (or the shard's names) of the
/// records (JSON, in the plan's order); returns summary.json's text.
#[pyfunction]
#[pyo3(signature = (inputs, outdir, records, interrupted=false, skip_existing=false, shard=None, tiles=None, threads=None, size=None, samples=None, set=Vec::new()))]
#[allow(clippy::too_many_arguments)]
fn batch_summary(
    py: Python<'_>,
    inputs: Vec<PathBuf>,
    outdir: PathBuf,
    records: Vec<String>,
    interrupted: bool,
    skip_existing: bool,
    shard: Option<&str>,
    tiles: Option<&str>,
    threads: Option<usize>,
    size: Option<(u32, u32)>,
    samples: Option<u32>,
    set: Vec<String>,
) -> PyResult<String> {
    let opts = batch_options(
        inputs,
        outdir,
        skip_existing,
        shard,
        tiles,
        threads,
        size,
        samples,
        &set,
    )?;
    let records: Vec<Record> = records
        .iter()
        .map(|r| serde_json::from_str(r))
        .collect::<Result<_, _>>()
        .map_err(|e| PyValueError::new_err(format!("records: {e}")))?;
    let plan = py
        .detach(|| plan_quietly(&opts))
        .map_err(|e| py_err(py, e))?;
    let summary = py
        .detach(|| phongrt::cmd::batch::write_summary(&opts, &plan, records, interrupted))
        .map_err(|e| py_err(py, e))?;
    let json = summary
        .json()
        .map_err(|e| PyOSError::new_err(e.to_string()))?;
    Ok(String::from_utf8_lossy(&json).into_owned())
}

/// Reads an EXR's channels (name → H×W float32) and header strings, with phongrt's reader.
#[pyfunction]
fn read_exr<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyList>> {
    let data = py
        .detach(|| film::read_exr(Path::new(&path)))
        .map_err(|e| py_err(py, e))?;
    let channels = PyDict::new(py);
    for (name, plane) in data.channels {
        let a = Array2::from_shape_vec((data.height, data.width), plane)
            .expect("a channel holds width × height samples");
        channels.set_item(name, numpy::PyArray2::from_owned_array(py, a))?;
    }
    let out = PyList::empty(py);
    out.append(channels)?;
    out.append(data.attributes)?;
    Ok(out)
}

#[pymodule]
fn _phongrt(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("SceneError", m.py().get_type::<SceneError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<PyScene>()?;
    m.add_function(wrap_pyfunction!(write_exr, m)?)?;
    m.add_function(wrap_pyfunction!(read_exr, m)?)?;
    m.add_function(wrap_pyfunction!(batch_plan, m)?)?;
    m.add_function(wrap_pyfunction!(batch_item, m)?)?;
    m.add_function(wrap_pyfunction!(batch_summary, m)?)?;
    Ok(())
}
