"""``phongrt batch`` as three steps that another engine can schedule: plan, one item, summary.

The steps are the library's own (the command runs the same three), so the files written, their
names, their ``phongrt.batch.hash`` and the summary are those of ``phongrt batch`` with the same
arguments: the command can resume (``--skip-existing``) what an engine started, and the other way
round. Options are the command's: ``skip_existing``, ``shard="K/N"``, ``tiles="RxC"``, ``threads``,
``size=(W, H)``, ``samples``, ``set``.

On Dask (``dask.distributed``; the same code on a LocalCluster or a real cluster's scheduler)::

    from dask.distributed import Client
    import phongrt.batch

    with Client("tcp://scheduler:8786") as client:          # or Client(LocalCluster(...))
        summary = phongrt.batch.run_on_dask(client, ["scenes"], "out", size=(64, 48))

Paths are sent to the workers as given: the workers need the same files at the same paths (a
shared file system and working folder, or absolute paths).
"""

import json
import os

from . import _phongrt, _set_list, _size


def _options(opts):
    o = dict(opts)
    o["size"] = _size(o.get("size"))
    o["set"] = _set_list(o.get("set"))
    allowed = {"skip_existing", "shard", "tiles", "threads", "size", "samples", "set"}
    unknown = set(o) - allowed
    if unknown:
        raise TypeError(f"unknown batch options: {sorted(unknown)}")
    return o


def _inputs(inputs):
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    return [os.fspath(i) for i in inputs]


def plan(inputs, outdir, **opts):
    """Step 1: checks the inputs (a bad one raises, nothing is rendered), creates ``outdir`` and
    returns this shard's items as ``[(scene, output), ...]`` in the batch's order."""
    items, _total = _phongrt.batch_plan(_inputs(inputs), os.fspath(outdir), **_options(opts))
    return items


def render_item(inputs, outdir, index, **opts):
    """Step 2: renders and writes item ``index`` of the plan (or skips it when up to date, with
    ``skip_existing``); returns its summary record (a dict; a failed scene is a record with
    ``status == "failed"`` and the error, as in a batch)."""
    return json.loads(_phongrt.batch_item(_inputs(inputs), os.fspath(outdir), int(index),
                                          **_options(opts)))


def write_summary(inputs, outdir, records, interrupted=False, **opts):
    """Step 3: writes ``summary.json`` and ``summary.csv`` (or the shard's names) from the records
    in the plan's order; returns the summary (summary.json as a dict)."""
    return json.loads(_phongrt.batch_summary(_inputs(inputs), os.fspath(outdir),
                                             [json.dumps(r) for r in records], interrupted,
                                             **_options(opts)))


def run_on_dask(client, inputs, outdir, **opts):
    """A whole batch on a ``dask.distributed`` client: the plan here, one task per item on the
    workers, the summary here. Returns the summary; raises nothing for failed scenes (see
    ``summary["counts"]``), as ``phongrt batch`` exits 1 for them."""
    inputs = _inputs(inputs)
    outdir = os.fspath(outdir)
    items = plan(inputs, outdir, **opts)
    futures = client.map(render_item, [inputs] * len(items), [outdir] * len(items),
                         range(len(items)), pure=False, **opts)
    records = client.gather(futures)
    return write_summary(inputs, outdir, records, **opts)


def frame_name(k):
    """The folder of frame ``k`` of a sweep: ``frame-000``, ``frame-001``, ..."""
    return f"frame-{k:03d}"


def render_frame(scene, outdir, k, frame_set, **opts):
    """One frame of a sweep: ``phongrt batch SCENE -o OUTDIR/frame-K --set ...`` (the frame's
    overrides after the batch's own), plan, item and summary in one task. Returns the summary."""
    o = dict(opts)
    o["set"] = _set_list(o.get("set")) + _set_list(frame_set)
    out = os.path.join(os.fspath(outdir), frame_name(k))
    items = plan([scene], out, **o)
    records = [render_item([scene], out, i, **o) for i in range(len(items))]
    return write_summary([scene], out, records, **o)


def sweep_on_dask(client, scene, outdir, frames, **opts):
    """A sweep of one scene (e.g. camera positions) on a ``dask.distributed`` client: frame ``k``
    (overrides ``frames[k]``, a dict or ``KEY=VALUE`` strings) is the batch
    ``phongrt batch SCENE -o OUTDIR/frame-K --set ...``, one task per frame. Returns the frames'
    summaries in order."""
    scene = os.fspath(scene)
    os.makedirs(os.fspath(outdir), exist_ok=True)
    futures = client.map(render_frame, [scene] * len(frames), [os.fspath(outdir)] * len(frames),
                         range(len(frames)), [_set_list(f) for f in frames], pure=False, **opts)
    return client.gather(futures)
