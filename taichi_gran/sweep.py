"""Parameter sweeps of one scene on a Dask cluster (``taichi-gran sweep``).

A sweep is the Cartesian product of a few scene keys' values × a number of seeds
(:func:`expand_grid`). :func:`run_sweep` submits one task per point to
``dask.distributed`` (a local cluster of worker processes by default, or any scheduler
by address); each task builds its :class:`~taichi_gran.simulation.Simulation` inside the
worker process, writes ``<out_dir>/<label>.h5``, optionally analyses it, and returns a
summary dict. The summaries are collected into ``<out_dir>/sweep.json`` as the tasks
finish, so an interrupted sweep keeps what finished, and a rerun skips every point whose
run file is already complete and continues an unfinished one from its checkpoint
(resumable sweeps).

Every worker initialises Taichi itself, lazily, at its first Simulation (nothing here
imports Taichi), and with one CPU thread unless the scene says otherwise: N workers on N
cores then do not oversubscribe. The engine's kernel is serial, so a run through Dask is
bit-identical to the same scene run directly.
"""
from __future__ import annotations

import contextlib
import copy
import hashlib
import itertools
import json
import logging
import math
import os
import re
import signal
import time
from pathlib import Path
from typing import Any, Callable, Iterable

import yaml

from .scene import NOT_THE_RUN, PLATE, SECTIONS, Scene, SceneError, load_yaml, resolve

log = logging.getLogger(__name__)

#: Top-level scene keys a sweep may set (``name`` is the sweep's label, never a parameter).
SETTABLE_TOP = list(SECTIONS) + ["species", "plate"]

_UNSAFE = re.compile(r"[^A-Za-z0-9._=+-]+")
_MAX_LABEL = 180  # stays well below the 255-byte file-name limit with ".h5"


# --------------------------------------------------------------------------- settings
def _split_top_level(text: str) -> list[str]:
    """Split at commas outside brackets, so ``system.box=[10,10],[12,12]`` gives two values."""
    items, depth, cur = [], 0, []
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            items.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    items.append("".join(cur))
    return items


def parse_value(text: str) -> Any:
    """One sweep value, read by the scene files' own YAML loader (:func:`~taichi_gran.scene.load_yaml`),
    so it means what it would mean in a scene file: ``0.8`` float, ``1`` int, ``true`` bool, and
    ``1e-3`` a float (PyYAML alone reads it as a string), inside lists and mappings too.

    Raises:
        SceneError: the text is not valid YAML (or has a duplicate key).
    """
    return load_yaml(text, source=f"sweep value {text!r}")


def parse_settings(items: Iterable[str]) -> dict[str, list]:
    """Parse ``--set KEY=V1,V2,...`` strings into ``{key: [values]}`` (typed, see :func:`parse_value`).

    Raises:
        SceneError: an item without ``=``, an empty key or value, or a key given twice.
    """
    settings: dict[str, list] = {}
    for item in items:
        key, sep, rhs = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise SceneError(f"--set {item!r}: expected KEY=V1,V2,... (e.g. system.phi=0.78,0.80)")
        if key in settings:
            raise SceneError(f"--set {key}: given twice; list all its values in one --set {key}=V1,V2,...")
        texts = _split_top_level(rhs)
        if not rhs.strip() or any(not t.strip() for t in texts):
            raise SceneError(f"--set {item!r}: empty value; expected KEY=V1,V2,...")
        settings[key] = [parse_value(t.strip()) for t in texts]
    return settings


def _set_path(data: dict, key: str, value: Any) -> None:
    """Set the dotted scene key ``key`` in the resolved scene mapping ``data`` (validated later by Scene)."""
    parts = key.split(".")
    top = parts[0]
    if top == "name":
        raise SceneError(f"sweep key {key!r}: the name is the sweep's label and cannot be swept; "
                         f"allowed top-level keys are {', '.join(SETTABLE_TOP)}")
    if top not in SETTABLE_TOP:
        raise SceneError(f"sweep key {key!r}: unknown section {top!r}; allowed are {', '.join(SETTABLE_TOP)}")
    if top == "species":
        names = [sp["name"] for sp in data["species"]]
        allowed = ", ".join(f"species.{k}.KEY or species.{n}.KEY" for k, n in enumerate(names))
        if len(parts) != 3:
            raise SceneError(f"sweep key {key!r}: a species key is species.<index or name>.<key>; allowed: {allowed}")
        ref = parts[1]
        if ref.isdigit() and int(ref) < len(names):
            idx = int(ref)
        elif ref in names:
            idx = names.index(ref)
        else:
            raise SceneError(f"sweep key {key!r}: no species {ref!r} (the scene has {len(names)}: "
                             f"{', '.join(f'{k} = {n}' for k, n in enumerate(names))})")
        data["species"][idx][parts[2]] = value
        return
    if len(parts) != 2:
        inner = SECTIONS[top] if top in SECTIONS else PLATE
        raise SceneError(f"sweep key {key!r}: expected {top}.KEY; allowed keys in {top} are {', '.join(inner)}")
    if data.get(top) is None:  # e.g. plate: null in the base scene; Scene fills the other defaults
        data[top] = {}
    data[top][parts[1]] = value


def _fmt_value(value: Any) -> str:
    """A short text for a value in a label (lists joined with 'x', YAML spelling for bools)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "x".join(_fmt_value(v) for v in value)
    return str(value)


def _sanitise(label: str) -> str:
    """A file-name-safe label: [A-Za-z0-9._=+-] only, bounded length (hash suffix if cut)."""
    safe = _UNSAFE.sub("_", label).strip("._") or "point"
    if len(safe) > _MAX_LABEL:
        digest = hashlib.sha1(safe.encode()).hexdigest()[:10]
        safe = f"{safe[:_MAX_LABEL - 12]}__{digest}"
    return safe


def expand_grid(base: Scene, settings: dict[str, list], seeds: int = 1) -> list[tuple[str, Scene]]:
    """The sweep's points: the Cartesian product of ``settings`` values × ``seeds`` seeds.

    Seed ``s`` (0 ≤ s < ``seeds``) sets ``system.seed`` to the point's seed + s (the point's
    seed is the base scene's, or the swept ``system.seed`` value). Each point is validated
    as a whole :class:`Scene`, with ``name`` set to its label,
    ``<base name>__<key>=<value>__...__seed=<seed>`` (sanitised for file names), and
    ``output.file`` set to ``<label>.h5``.

    Each point starts from the base scene *as written* (not its resolved form), so defaults
    that derive from other keys follow the swept values: a ``kt`` the base left to its default
    is 2/7 of a swept ``kn``.

    Args:
        base: the scene every point starts from.
        settings: dotted scene key → list of values, e.g. ``{"system.phi": [0.78, 0.8],
            "species.0.drag": [10, 50]}`` (``species.<index or name>.<key>``).
        seeds: seeds per parameter point (≥ 1).

    Returns:
        list of (label, Scene), in the order of the product (last key and seed fastest).

    Raises:
        SceneError: a bad key path or value (the message names the key and what is
            allowed), an empty value list, or two points that would be the same run.
    """
    if not isinstance(seeds, int) or isinstance(seeds, bool) or seeds < 1:
        raise SceneError(f"seeds = {seeds!r}: must be an integer >= 1")
    settings = dict(settings)
    for key, values in settings.items():
        if not isinstance(values, (list, tuple)) or not values:
            raise SceneError(f"sweep key {key!r}: needs a non-empty list of values, got {values!r}")
        texts = [yaml.safe_dump(v) for v in values]
        dup = next((v for v, t in zip(values, texts) if texts.count(t) > 1), None)
        if dup is not None:
            raise SceneError(f"sweep key {key!r}: value {dup!r} is given twice")
    keys = list(settings)
    base_name = base["name"] or "scene"
    points: list[tuple[str, Scene]] = []
    seen_labels: dict[str, int] = {}
    seen_runs: dict[str, str] = {}
    for combo in itertools.product(*(settings[k] for k in keys)):
        data = base.as_written
        if "species" not in data:  # species keys address the resolved list
            data["species"] = copy.deepcopy(base.data["species"])
        for key, value in zip(keys, combo):
            _set_path(data, key, copy.deepcopy(value))
        desc = ", ".join(f"{k}={v!r}" for k, v in zip(keys, combo))
        # validate the parameter point once (its seed does not change validity)
        try:
            point = Scene(copy.deepcopy(data), source=f"sweep point {desc or base_name}")
        except SceneError as e:
            problems = str(e).split("\n")[1:]  # (resolve's message: a heading, then one problem a line)
            if len(problems) == 1:  # one line: the point, the problem, where it came from
                raise SceneError(f"sweep point {desc or base_name}: {problems[0].strip()} (from the --set "
                                 f"values of {', '.join(keys)})") from None
            raise SceneError(f"{e}\n(from the sweep settings {', '.join(keys)}; fix the --set values)") from None
        if seeds > 1 and point["initial"]["source"] != "packing":
            raise SceneError(f"seeds = {seeds}: the runs of a scene whose initial.source is "
                             f"'{point['initial']['source']}' start from the same file and nothing in them is "
                             f"random, so every seed would be the same run; use seeds = 1")
        seed0 = point["system"]["seed"]
        for s in range(seeds):
            d = copy.deepcopy(point.data)
            d["system"]["seed"] = seed0 + s
            raw = "__".join([base_name] + [f"{k}={_fmt_value(v)}" for k, v in zip(keys, combo)]
                            + [f"seed={seed0 + s}"])
            label = _sanitise(raw)
            if label in seen_labels:  # two values that sanitise alike: keep file names unique
                seen_labels[label] += 1
                label = f"{label}__{seen_labels[label]}"
            seen_labels.setdefault(label, 1)
            d["name"] = label
            d["output"]["file"] = f"{label}.h5"
            fingerprint = yaml.safe_dump({k: v for k, v in d.items() if k not in ("name", "output")},
                                         sort_keys=True)
            if fingerprint in seen_runs:
                raise SceneError(f"sweep points {seen_runs[fingerprint]} and {label} are the same run "
                                 f"(a value given twice, or system.seed swept together with seeds > 1 "
                                 f"overlapping)")
            seen_runs[fingerprint] = label
            points.append((label, Scene(d, source=label)))
    return points


def _parameters(label_scene: Scene, keys: Iterable[str]) -> dict[str, Any]:
    """The swept keys' values (as resolved by Scene) and the seed of one point."""
    out = {}
    d = label_scene.data
    for key in keys:
        parts = key.split(".")
        if parts[0] == "species":
            names = [sp["name"] for sp in d["species"]]
            idx = int(parts[1]) if parts[1].isdigit() else names.index(parts[1])
            out[key] = d["species"][idx][parts[2]]
        else:
            out[key] = d[parts[0]][parts[1]]
    out["system.seed"] = d["system"]["seed"]
    return out


# --------------------------------------------------------------------------- worker side
def _jsonable(obj: Any) -> Any:
    """Plain JSON types: numpy scalars/arrays → Python, NaN/inf → None (strict JSON has no NaN)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "tolist"):  # numpy scalar or array
        return _jsonable(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _analyze(path: str) -> tuple[dict | None, str | None]:
    """analyze_file's summary, or (None, message) when the run is too short to analyse."""
    from .analysis import analyze_file

    try:
        return _jsonable(analyze_file(path)), None
    except Exception as e:  # an analysis problem must not turn a complete run into a failed point
        return None, f"{type(e).__name__}: {e}"


def run_point(task: dict) -> dict:
    """Run one sweep point (the Dask task; runs in a worker process).

    Args:
        task: plain mapping with ``label``, ``scene`` (resolved scene dict), ``path``
            (run file), ``cycles`` (None: the scene's), ``analyze``, ``overwrite``,
            ``parameters``.

    Returns:
        dict: the point's summary; ``status`` is ``'complete'``, ``'failed: <message>'`` (a
        failed simulation never raises out of the task, so the sweep goes on), ``'interrupted:
        <signal> at step S'`` (the sweep was stopped: checkpoint written) or ``'pending'`` (it
        was stopped before this point started; its file is untouched).
    """
    from .simulation import RunInterrupted, Simulation, SimulationError
    from .sweep_stop import StopPoll

    t0 = time.perf_counter()
    summary = {"label": task["label"], "path": task["path"], "parameters": task["parameters"],
               "status": "running", "skipped": False, "cycles": task["cycles"], "steps": None,
               "wall_s": None, "steps_per_s": None, "analysis": None, "analysis_error": None,
               "worker_pid": os.getpid()}
    stop = StopPoll(task.get("stop_file"))
    if stop() is not None:  # the sweep was stopped before this point started: leave it as it is
        summary["status"] = "pending"
        return _jsonable(summary)
    sim = None
    step0 = 0  # the step this call starts from (a resumed point's checkpoint step)
    try:
        scene = Scene.from_dict(task["scene"], source=task["label"])
        cycles = scene["output"]["cycles"] if task["cycles"] is None else int(task["cycles"])
        summary["cycles"] = cycles
        if task.get("resume"):  # an unfinished run of this point: continue it from its checkpoint
            # the task's engine (run_sweep's one thread / serial structure), not the file's
            sim = Simulation.from_checkpoint(task["path"], engine=scene["engine"])
            step0 = int(sim.state.step)
            # to the sweep's cycles in all, as `resume` goes to the run's target (Simulation.steps_left)
            sim.run(steps=sim.steps_left(cycles), out=task["path"], append=True, stop=stop)
        else:
            sim = Simulation(scene)  # initialises Taichi in this worker on its first point
            sim.run(cycles=cycles, out=task["path"], overwrite=task["overwrite"], stop=stop)
        summary["status"] = "complete"
    except RunInterrupted as e:  # the sweep was stopped: checkpoint written, the file says 'interrupted'
        summary["status"] = f"interrupted: {signal.Signals(e.signum).name} at step {e.step}"
    except (SimulationError, SceneError) as e:
        summary["status"] = f"failed: {e}"
    except Exception as e:  # anything else (disk full, a file in the way) fails this point only
        summary["status"] = f"failed: {type(e).__name__}: {e}"
    if sim is not None:
        summary["steps"] = int(sim.state.step)
        # kernel-time rate of the steps this call ran, the number `taichi-gran run` reports
        summary["steps_per_s"] = (sim.state.step - step0) / sim.wall_time if sim.wall_time > 0 else None
    if summary["status"] == "complete" and task["analyze"]:
        summary["analysis"], summary["analysis_error"] = _analyze(task["path"])
    summary["wall_s"] = time.perf_counter() - t0
    return _jsonable(summary)


# --------------------------------------------------------------------------- driver side
def _same_run(stored: dict, scene_data: dict) -> bool:
    """Whether a stored resolved scene describes the same run as ``scene_data``.

    The stored scene is resolved again first, so a file written before a new scene key
    existed (its default then fills in) still matches; engine settings (threads, arch,
    structure) change the trajectory in round-off only and are not compared.
    """
    try:
        stored = resolve(stored, "stored scene")
    except SceneError:
        return False
    return _trajectory_keys(stored) == _trajectory_keys(scene_data)


def _trajectory_keys(data: dict) -> dict:
    """The scene without what does not make another run (the engine and :data:`~taichi_gran.scene.NOT_THE_RUN`;
    a resumed run keeps its own file's values, so it stays bit-identical)."""
    out = {k: v for k, v in data.items() if k != "engine"}
    out["integration"] = {k: v for k, v in data["integration"].items() if k not in NOT_THE_RUN}
    return out


def _existing_status(path: Path, scene_data: dict, cycles: int) -> tuple[str, str | None]:
    """What is at ``path``: ('missing'|'complete'|'resumable'|'incomplete'|'different', reason).

    'resumable' is an unfinished run of the same scene with a checkpoint (continued, not
    rerun); 'different' is a complete run of another scene or length: not skipped and not
    silently replaced (only ``overwrite`` replaces it).
    """
    from .runfile import RunFile, checkpoint_groups

    if not path.exists():
        return "missing", None
    try:
        with RunFile(path) as run:  # refuses damaged frames: rerun it
            status, stored, nframes = run.status, run.scene_data(), run.n_frames
            has_checkpoint = bool(checkpoint_groups(run.h5))  # a complete slot (or the linked one)
    except Exception:
        return "incomplete", None  # unreadable (a writer killed mid-flush): rerun it
    want = cycles * scene_data["output"]["frames_per_cycle"] + 1
    if status != "complete":
        resumable = has_checkpoint and nframes <= want and _same_run(stored, scene_data)
        return ("resumable" if resumable else "incomplete"), None
    if not _same_run(stored, scene_data):
        return "different", "exists as a complete run of a different scene"
    if nframes != want:
        return "different", f"exists as a complete run with {nframes} frames, not the {want} asked for"
    return "complete", None


def _write_json(path: Path, doc: dict) -> None:
    """Write atomically (temp file + rename), so an interrupt never leaves half a sweep.json."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1, allow_nan=False))
    os.replace(tmp, path)


def _load_previous(path: Path) -> dict[str, dict]:
    """Summaries of an earlier sweep.json, by label (empty if absent or unreadable)."""
    try:
        doc = json.loads(path.read_text())
        return {p["label"]: p for p in doc.get("points", []) if isinstance(p, dict) and "label" in p}
    except (OSError, ValueError, AttributeError):
        return {}


def run_sweep(base: Scene, settings: dict[str, list], seeds: int = 1, out_dir: str | os.PathLike = "runs/sweep",
              cycles: int | None = None, client=None, scheduler: str | None = None, n_workers: int = 2,
              analyze: bool = True, overwrite: bool = False,
              callback: Callable[[dict], None] | None = None) -> list[dict]:
    """Run every point of a sweep on ``dask.distributed`` and collect the summaries.

    One task per point (see :func:`run_point`); tasks get plain dicts, never Scene objects.
    Points whose run file is already complete (same scene, same length) are skipped unless
    ``overwrite``; a file an earlier sweep left unfinished (``running`` or ``failed``) is
    resumed from its last complete checkpoint when it is the same scene and has one, and
    rerun from the start otherwise (no complete checkpoint, another scene, unreadable).
    ``out_dir/sweep.json`` is rewritten as each point finishes.

    Args:
        base: the base scene.
        settings: dotted key → values (see :func:`expand_grid`).
        seeds: seeds per parameter point.
        out_dir: folder for ``<label>.h5`` and ``sweep.json`` (must be visible to the
            workers under the same absolute path when a remote scheduler is used).
        cycles: driving periods per run (None: each scene's ``output.cycles``).
        client: an existing ``distributed.Client`` (left open).
        scheduler: a scheduler address, used when no client is given (the Client made for
            it is closed at the end; the cluster is not touched).
        n_workers: worker processes of the local cluster made when neither client nor
            scheduler is given (one thread each; closed at the end).
        analyze: run :func:`~taichi_gran.analysis.analyze_file` on each complete run.
        overwrite: rerun and replace points whose files exist.
        callback: called in this process with each summary as its point finishes (or is skipped).

    Returns:
        list[dict]: one summary per point, in grid order: label, path, parameters, status
        ('complete' or 'failed: <message>'), skipped, cycles, steps, wall_s (the whole task:
        set-up, compile, run, analysis), steps_per_s (of the steps this task ran, in the step
        kernel; a resumed point's earlier steps are not counted), analysis
        (analyze_file's summary or None), analysis_error, worker_pid.

    Raises:
        SceneError: bad settings (nothing is run).
        ValueError: bad cycles or n_workers.
    """
    if cycles is not None and (not isinstance(cycles, int) or cycles < 0):
        raise ValueError(f"cycles = {cycles!r}: must be an integer >= 0")
    if client is None and scheduler is None and (not isinstance(n_workers, int) or n_workers < 1):
        raise ValueError(f"n_workers = {n_workers!r}: must be an integer >= 1")
    points = expand_grid(base, settings, seeds)
    out = Path(out_dir).expanduser().resolve()  # workers may not share this process's cwd
    out.mkdir(parents=True, exist_ok=True)
    json_path = out / "sweep.json"
    previous = _load_previous(json_path)

    keys = list(settings)
    summaries: dict[str, dict] = {}
    tasks: list[dict] = []
    for label, scene in points:
        data = copy.deepcopy(scene.data)
        if data["engine"]["threads"] is None:  # one Taichi thread per worker process: no oversubscription
            data["engine"]["threads"] = 1
        if data["engine"]["structure"] == "split":  # the workers already use every core, one system each
            data["engine"]["structure"] = "serial"
            data["engine"]["threads"] = 1
        n_cycles = data["output"]["cycles"] if cycles is None else cycles
        path = out / f"{label}.h5"
        params = _jsonable(_parameters(scene, keys))
        task = {"label": label, "scene": data, "path": str(path), "cycles": n_cycles, "analyze": bool(analyze),
                "overwrite": bool(overwrite), "parameters": params, "resume": False}
        state, reason = ("missing", None) if overwrite else _existing_status(path, data, n_cycles)
        task["resume"] = state == "resumable"
        if state == "complete":
            summaries[label] = _skipped_summary(task, previous.get(label), analyze)
        elif state == "different":
            summaries[label] = _summary_stub(task, f"failed: {path}: {reason}; pass overwrite (or another "
                                                   f"out folder) to replace it")
        else:
            task["overwrite"] = task["overwrite"] or state == "incomplete"
            summaries[label] = _summary_stub(task, "pending")
            tasks.append(task)
    order = [label for label, _ in points]
    meta = {"base": base["name"], "settings": _jsonable(settings), "seeds": seeds, "cycles": cycles,
            "out_dir": str(out)}

    def flush():
        _write_json(json_path, dict(meta, points=[summaries[lb] for lb in order]))

    flush()
    if callback is not None:
        for label in order:
            if summaries[label]["status"] != "pending":
                callback(summaries[label])
    if tasks:
        _submit_all(tasks, summaries, flush, callback, client, scheduler, n_workers)
    return [summaries[lb] for lb in order]


def _summary_stub(task: dict, status: str) -> dict:
    return {"label": task["label"], "path": task["path"], "parameters": task["parameters"], "status": status,
            "skipped": False, "cycles": task["cycles"], "steps": None, "wall_s": None, "steps_per_s": None,
            "analysis": None, "analysis_error": None, "worker_pid": None}


def _skipped_summary(task: dict, prev: dict | None, analyze: bool) -> dict:
    """Summary of a point already complete on disk: the earlier sweep's, else rebuilt from the file."""
    if prev is not None and prev.get("status") == "complete" and (prev.get("analysis") or not analyze):
        s = dict(prev)
    else:
        s = _summary_stub(task, "complete")
        if analyze:
            s["analysis"], s["analysis_error"] = _analyze(task["path"])
    s.update(skipped=True, parameters=task["parameters"], path=task["path"])
    return s


#: seconds between two progress lines while no point finishes
PROGRESS_SECONDS = 60.0
#: seconds between two looks at the futures (and at a signal that came in)
_WAIT_SECONDS = 0.25


class _Progress:
    """Progress log lines of a sweep: points finished / running / left and the ETA, after every
    finished point and every :data:`PROGRESS_SECONDS` (logger ``taichi_gran.sweep``, INFO)."""

    def __init__(self, total: int, slots: int):
        self.total, self.slots = total, max(1, slots)
        self.finished = self.failed = 0
        self.start = self.last = time.monotonic()

    def point_done(self, summary: dict) -> None:
        self.finished += 1
        self.failed += not str(summary.get("status", "")).startswith(("complete", "interrupted", "pending"))
        self.line()

    def tick(self) -> None:
        if time.monotonic() - self.last >= PROGRESS_SECONDS:
            self.line()

    def line(self) -> None:
        from .progress import _duration

        now = time.monotonic()
        self.last = now
        unfinished = self.total - self.finished
        running = min(self.slots, unfinished)
        rate = self.finished / (now - self.start) if now > self.start else 0.0
        eta = _duration(unfinished / rate) if rate > 0 else "?"
        failed = f" ({self.failed} failed)" if self.failed else ""
        log.info("sweep: %d/%d points finished%s, %d running, %d left, ETA %s", self.finished, self.total, failed,
                 running, unfinished - running, eta)


def local_client(n_workers: int):
    """A Dask client of a new local cluster of ``n_workers`` worker processes, one thread each (each
    worker has its own Taichi runtime and GIL), whose workers note SIGINT/SIGTERM/SIGHUP instead of
    dying with a traceback (:class:`~taichi_gran.sweep_stop.NoteSignals`: the driver stops the points).
    The sweep's and ``reproduce``'s cluster; :func:`close_client` closes it."""
    from distributed import Client, LocalCluster

    from .sweep_stop import NoteSignals

    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None)
    try:
        client = Client(cluster)
        client.register_plugin(NoteSignals(), name=NoteSignals.name)
    except BaseException:
        cluster.close()
        raise
    return client


def close_client(client) -> None:
    """Close a client and the local cluster :func:`local_client` made for it (if any)."""
    cluster = client.cluster
    client.close()
    if cluster is not None:
        cluster.close()


def _submit_all(tasks, summaries, flush, callback, client, scheduler, n_workers) -> None:
    """Submit the tasks, fill ``summaries`` as they finish, and close what was opened here.

    SIGINT, SIGTERM and SIGHUP (in the main thread) stop the sweep cleanly: the driver writes a
    stop file that every running point reads after its chunk (it checkpoints and returns
    ``interrupted``; points not started return ``pending`` untouched), waits for them, writes
    ``sweep.json`` and raises :class:`~taichi_gran.run_control.SweepInterrupted`. A second
    Ctrl-C stops at once (the points keep their last checkpoints).
    """
    from distributed import Client

    from .run_control import StopSignals, SweepInterrupted

    out = Path(tasks[0]["path"]).parent
    stop_file = out / f".sweep-stop-{os.getpid()}-{time.time_ns()}"
    for task in tasks:
        task["stop_file"] = str(stop_file)
    own_client = None
    try:
        with StopSignals() as signals:
            if client is None:
                own_client = local_client(n_workers) if scheduler is None else Client(scheduler)
                client = own_client
            futures = {}
            for task in tasks:
                # pure=False: a rerun of the same point is a new run, never a cached result
                fut = client.submit(run_point, task, key=f"taichi_gran-sweep-{task['label']}-{time.time_ns()}",
                                    pure=False, retries=0)
                futures[fut] = task
            progress = _Progress(len(tasks), sum(client.nthreads().values()) or n_workers)
            remaining = dict(futures)
            while remaining:
                if signals.signum is not None and not stop_file.exists():
                    stop_file.write_text(str(signals.signum))  # the running points checkpoint and return
                done = [f for f in remaining if f.done()]
                if not done:
                    progress.tick()
                    time.sleep(_WAIT_SECONDS)
                    continue
                for fut in done:
                    task = remaining.pop(fut)
                    try:
                        summary = fut.result()
                    except Exception as e:  # the worker died (segfault, memory) or the task was lost
                        summary = _summary_stub(task, f"failed: worker error: {type(e).__name__}: {e}")
                    summaries[task["label"]] = summary
                    flush()  # after every point: an interrupted sweep keeps what finished
                    if callback is not None and summary["status"] != "pending":
                        callback(summary)
                    progress.point_done(summary)
            if signals.signum is not None:
                states = [summaries[t["label"]]["status"] for t in tasks]
                stopped = sum(st.startswith("interrupted") for st in states)
                waiting = sum(st == "pending" for st in states)
                raise SweepInterrupted(signals.signum, f"sweep stopped: {stopped} running point(s) checkpointed "
                                                       f"and marked interrupted, {waiting} not started, in "
                                                       f"{out / 'sweep.json'}; rerun the same sweep to continue")
    finally:
        with contextlib.suppress(OSError):
            stop_file.unlink()
        if own_client is not None:
            close_client(own_client)


# --------------------------------------------------------------------------- CLI
def _line(s: dict) -> str:
    """One line per finished point: label, status, steps/s, OP and τ."""
    status = " ".join(s["status"].split())  # a Taichi error message spans many lines
    if len(status) > 300:
        status = status[:297] + "..."
    parts = [s["label"], status + (" (skipped: already complete)" if s.get("skipped") else "")]
    if s.get("steps_per_s") and s["status"] == "complete":
        parts.append(f"{s['steps_per_s']:,.0f} steps/s")
    a = s.get("analysis")
    if a:
        op, tau = a.get("op"), a.get("tau")
        parts.append(f"OP = {op:.4g}" if op is not None else "OP = n/a")
        parts.append(f"tau = {tau:.4g}" if tau is not None else f"tau = n/a ({a.get('tau_status', '')})")
    return "  ".join(parts)


def sweep_from_cli(args, emit: Callable[[str], None] | None = None) -> int:
    """``taichi-gran sweep``: run the sweep and report one line per finished point.

    Args:
        args: argparse namespace with scene, set, seeds, out, cycles, scheduler, workers
            (and optionally overwrite, analyze).
        emit: called with the line of each finished point (the CLI prints it on stdout);
            None logs it (logger ``taichi_gran.sweep``, level INFO).

    Returns:
        int: 0 if every point is complete, 3 if any failed.

    Raises:
        SceneError: bad scene or --set (the CLI exits 2).
        ValueError: bad --cycles, --seeds or --workers.
    """
    base = Scene.from_yaml(args.scene)
    settings = parse_settings(args.set or [])
    if args.seeds is None or args.seeds < 1:
        raise ValueError(f"--seeds = {args.seeds}: must be >= 1")
    if args.cycles is not None and args.cycles < 0:
        raise ValueError(f"--cycles = {args.cycles}: must be >= 0")
    if args.scheduler is None and args.workers < 1:
        raise ValueError(f"--workers = {args.workers}: must be >= 1")
    n = len(expand_grid(base, settings, args.seeds))  # validates before any cluster starts
    where = args.scheduler or f"a local cluster of {args.workers} worker processes"
    log.info("sweep of %s: %d points on %s -> %s", base["name"], n, where, args.out)

    def report(s):
        if emit is None:
            log.info("%s", _line(s))
        else:
            emit(_line(s))

    results = run_sweep(base, settings, seeds=args.seeds, out_dir=args.out, cycles=args.cycles,
                        scheduler=args.scheduler, n_workers=args.workers,
                        analyze=getattr(args, "analyze", True), overwrite=getattr(args, "overwrite", False),
                        callback=report)
    failed = [s for s in results if s["status"] != "complete"]
    log.info("sweep done: %d complete, %d failed; summaries in %s", len(results) - len(failed), len(failed),
             Path(args.out) / "sweep.json")
    return 3 if failed else 0
