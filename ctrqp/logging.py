"""rerun recordings of closed-loop runs (headless ``.rrd`` files, no viewer needed).

One timeline, ``step`` (the index of the recorded step, as in
:class:`~ctrqp.simulation.SimulationResult`: the state *after* step ``k``). Per controller
``<c>`` (its name with characters other than letters, digits, ``_`` and ``-`` replaced by
``_``, e.g. ``qp:osqp`` -> ``qp_osqp``):

==================================  =================  ======================================
entity path                         archetype          content
==================================  =================  ======================================
``<c>/world``                       ViewCoordinates    right-handed, z up (static)
``<c>/world/backbone``              LineStrips3D       the backbone ``p(s)`` (m)
``<c>/world/tip``                   Points3D           the tip
``<c>/world/tip_path``              LineStrips3D       the tip positions up to this step
``<c>/world/target``                Points3D           the current target ``p_d[k]``
``<c>/world/target_path``           LineStrips3D       the whole desired trajectory (static)
``<c>/world/obstacles``             Points3D           obstacle point clouds (static)
``<c>/world/closest_point``         Points3D           backbone point nearest an obstacle
``<c>/world/velocity_ellipsoid``    Ellipsoids3D       VME at the tip: centre = tip, half
                                                       sizes = ``scale`` x singular values of
                                                       ``Jp``, rotation = its left singular
                                                       vectors ``U`` (det +1)
``<c>/metrics/position_error``      Scalars            ``|p - p_d|`` (m)
``<c>/metrics/vmi`` ...             Scalars            every registered index
                                                       (:mod:`ctrqp.indices`): ``vmi``, ...,
                                                       ``stability``
``<c>/metrics/obstacle_distance``   Scalars            signed distance (m), with obstacles
``<c>/joints/velocity``             Scalars            ``q-dot`` (2n series, named
                                                       ``alpha_1`` ... ``beta_n``)
``<c>/joints/position``             Scalars            ``q`` (2n series)
``<c>/solver/time``                 Scalars            controller time per step (s)
``<c>/solver/active``               Scalars            number of active rows / constraints
``<c>/solver/guard``                Scalars            fraction of the step the joint-space
                                                       guard kept (< 1: a guard event)
``<c>/solver/snap``                 Scalars            1 at a snap event (branch jump)
==================================  =================  ======================================

The file carries a default layout (:func:`ctrqp.blueprint.default_blueprint`): a tab per
controller (3D view; position error, indices, joint velocities over time) and, with several
controllers, an overlay tab first.

Series names are logged once, statically, with ``SeriesLines``. Undefined values (NaN, e.g.
an oriented VMI without obstacles) are not logged. :func:`read_rrd` reads a file back with
rerun-sdk's own reader (``rerun.chunk.RrdReader``, rerun-sdk 0.41).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ctrqp.blueprint import default_blueprint
from ctrqp.indices import INDICES
from ctrqp.results import named_results

__all__ = [
    "DEFAULT_ELLIPSOID_SCALE",
    "entity_name",
    "log_result",
    "read_rrd",
    "record",
    "scalar_series",
    "velocity_ellipsoid",
]

DEFAULT_ELLIPSOID_SCALE = 0.02
"""Half size (m) drawn per unit singular value of ``Jp`` (m per rad or m per m)."""

METRICS = ("position_error", *INDICES, "obstacle_distance")
"""The series under ``<c>/metrics``: the position error, every registered index, the
clearance."""


def entity_name(controller: str) -> str:
    """The entity-path component of a controller name (``qp:osqp`` -> ``qp_osqp``)."""
    name = re.sub(r"[^A-Za-z0-9_-]", "_", str(controller))
    return name or "controller"


def _prefixes(names: list[str]) -> list[str]:
    """Distinct entity prefixes for controllers ``names`` (``_`` appended on a clash)."""
    used: list[str] = []
    for name in names:
        prefix = entity_name(name)
        while prefix in used:
            prefix += "_"
        used.append(prefix)
    return used


def velocity_ellipsoid(Jp: np.ndarray, scale: float = DEFAULT_ELLIPSOID_SCALE
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Half sizes (3,) and rotation quaternion ``[x, y, z, w]`` of the tip's velocity
    manipulability ellipsoid ``{Jp q-dot : |q-dot| <= 1}``, scaled by ``scale``: the axes are
    the left singular vectors of ``Jp`` (made a proper rotation), the half sizes ``scale``
    times its singular values."""
    from scipy.spatial.transform import Rotation

    U, s, _ = np.linalg.svd(np.asarray(Jp, dtype=float), full_matrices=True)
    if np.linalg.det(U) < 0:
        U = U.copy()
        U[:, 2] = -U[:, 2]
    half = scale * np.pad(s[:3], (0, max(0, 3 - len(s))))
    return half, Rotation.from_matrix(U).as_quat()  # scipy's order is (x, y, z, w)


def _joint_names(nq: int) -> list[str]:
    return [f"{'alpha' if k % 2 == 0 else 'beta'}_{k // 2 + 1}" for k in range(nq)]


def _points(obstacles) -> np.ndarray | None:
    if obstacles is None:
        return None
    if isinstance(obstacles, np.ndarray):
        return obstacles.reshape(-1, 3)
    clouds = [np.asarray(getattr(o, "points", o), dtype=float).reshape(-1, 3)
              for o in obstacles]
    return np.vstack(clouds) if clouds else None


def log_result(rec, result, *, obstacles=None, ellipsoid_scale: float = DEFAULT_ELLIPSOID_SCALE,
               prefix: str | None = None) -> str:
    """Log one :class:`~ctrqp.simulation.SimulationResult` to the recording stream ``rec``
    under ``prefix`` (default: :func:`entity_name` of its controller); returns the prefix.

    ``obstacles``: a list of obstacles (with ``.points``) or an ``M x 3`` array.
    """
    import rerun as rr

    base = prefix or entity_name(result.controller)
    world = f"{base}/world"
    nq = len(result.q0)
    names = _joint_names(nq)
    rec.log(world, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    if result.target is not None and len(result.target):
        rec.log(f"{world}/target_path", rr.LineStrips3D([result.target]), static=True)
    cloud = _points(obstacles)
    if cloud is not None and len(cloud):
        rec.log(f"{world}/obstacles", rr.Points3D(cloud, radii=0.0003), static=True)
    rec.log(f"{base}/joints/velocity", rr.SeriesLines(names=names), static=True)
    rec.log(f"{base}/joints/position", rr.SeriesLines(names=names), static=True)
    metrics = [name for name in METRICS if getattr(result, name) is not None
               and np.any(np.isfinite(np.asarray(getattr(result, name), dtype=float)))]
    for name in metrics:
        rec.log(f"{base}/metrics/{name}", rr.SeriesLines(names=[name]), static=True)
    rec.log(f"{base}/solver/time", rr.SeriesLines(names=["solve_time"]), static=True)
    rec.log(f"{base}/solver/active", rr.SeriesLines(names=["active"]), static=True)
    rec.log(f"{base}/solver/guard", rr.SeriesLines(names=["guard"]), static=True)
    rec.log(f"{base}/solver/snap", rr.SeriesLines(names=["snap"]), static=True)

    tips = np.asarray(result.tip, dtype=float).reshape(-1, 3)
    for k in range(result.steps):
        rec.set_time("step", sequence=k)
        if k < len(result.backbones):
            rec.log(f"{world}/backbone", rr.LineStrips3D([result.backbones[k]]))
        rec.log(f"{world}/tip", rr.Points3D([tips[k]], radii=0.0005))
        path = tips[:k + 1] if k > 0 else np.vstack([result.tip0, tips[:1]])
        rec.log(f"{world}/tip_path", rr.LineStrips3D([path]))
        rec.log(f"{world}/target", rr.Points3D([result.target[k]], radii=0.0005))
        if result.has_obstacles and np.all(np.isfinite(result.closest_point[k])):
            rec.log(f"{world}/closest_point", rr.Points3D([result.closest_point[k]],
                                                          radii=0.0005))
        if result.tip_jacobian is not None and k < len(result.tip_jacobian):
            half, quat = velocity_ellipsoid(result.tip_jacobian[k], ellipsoid_scale)
            rec.log(f"{world}/velocity_ellipsoid",
                    rr.Ellipsoids3D(half_sizes=[half], centers=[tips[k]],
                                    quaternions=[rr.Quaternion(xyzw=quat)]))
        for name in metrics:
            value = float(getattr(result, name)[k])
            if math.isfinite(value):
                rec.log(f"{base}/metrics/{name}", rr.Scalars(value))
        rec.log(f"{base}/joints/velocity", rr.Scalars(np.asarray(result.qdot[k], float)))
        rec.log(f"{base}/joints/position", rr.Scalars(np.asarray(result.q[k], float)))
        t = float(result.solve_time[k])
        if math.isfinite(t):
            rec.log(f"{base}/solver/time", rr.Scalars(t))
        rec.log(f"{base}/solver/active", rr.Scalars(float(result.n_active[k])))
        rec.log(f"{base}/solver/guard", rr.Scalars(float(result.guard[k])))
        rec.log(f"{base}/solver/snap", rr.Scalars(float(result.snap[k])))
    return base


def record(results, path: str | Path, *, obstacles=None,
           ellipsoid_scale: float = DEFAULT_ELLIPSOID_SCALE, application_id: str = "ctrqp",
           recording_name: str | None = None) -> Path:
    """Write one or several runs (a result, a list of results or a ``{name: result}`` map)
    to the ``.rrd`` file ``path`` and close it. Returns the path."""
    import rerun as rr

    items = named_results(results)
    path = Path(path)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(application_id)
    if recording_name or items:
        try:
            rec.send_recording_name(recording_name or items[0][1].scenario)
        except AttributeError:  # pragma: no cover - older / newer API
            pass
    prefixes = _prefixes([name for name, _ in items])
    has_obstacles = any(r.has_obstacles for _, r in items)
    rec.save(str(path), default_blueprint=default_blueprint(prefixes,
                                                            has_obstacles=has_obstacles))
    try:
        for prefix, (_, result) in zip(prefixes, items, strict=True):
            log_result(rec, result, obstacles=obstacles, ellipsoid_scale=ellipsoid_scale,
                       prefix=prefix)
        rec.flush()
    finally:
        rec.disconnect()
    return path


# =============================================================================== reading
def _column(batch, name: str) -> list:
    return batch.column(name).to_pylist()


def read_rrd(path: str | Path, *, entities: Iterable[str] | None = None
             ) -> dict[str, dict[str, Any]]:
    """Read an ``.rrd`` back with rerun-sdk's reader (``rerun.chunk.RrdReader``).

    Returns ``{entity_path: {"static": {column: value}, "step": [k, ...],
    column: [value per step, ...]}}`` with entity paths as rerun writes them (leading
    ``/``), columns named ``Archetype:field`` (e.g. ``Scalars:scalars``,
    ``LineStrips3D:strips``) and rows sorted by step. ``entities`` restricts the paths.
    """
    from rerun.chunk import RrdReader

    wanted = None if entities is None else {"/" + e.lstrip("/") for e in entities}
    rows: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    out: dict[str, dict[str, Any]] = {}
    for chunk in RrdReader(str(path)).stream():
        ent = str(chunk.entity_path)
        if wanted is not None and ent not in wanted:
            continue
        batch = chunk.to_record_batch()
        cols = [c for c in batch.schema.names if ":" in c and not c.startswith("rerun.")]
        entry = out.setdefault(ent, {"static": {}, "step": []})
        if chunk.is_static or "step" not in batch.schema.names:
            for c in cols:
                values = _column(batch, c)
                if values:
                    entry["static"][c] = values[-1]
            continue
        steps = _column(batch, "step")
        data = {c: _column(batch, c) for c in cols}
        lst = rows.setdefault(ent, [])
        for i, k in enumerate(steps):
            lst.append((int(k), {c: data[c][i] for c in cols}))
    for ent, lst in rows.items():
        lst.sort(key=lambda kv: kv[0])
        entry = out[ent]
        entry["step"] = [k for k, _ in lst]
        keys = sorted({c for _, d in lst for c in d})
        for c in keys:
            entry[c] = [d.get(c) for _, d in lst]
    return out


def scalar_series(data: Mapping[str, Mapping[str, Any]], entity: str) -> tuple[np.ndarray,
                                                                               np.ndarray]:
    """``(steps, values)`` of a Scalars entity from :func:`read_rrd` (values ``k x series``)."""
    e = data["/" + entity.lstrip("/")]
    vals = [np.asarray(v if v is not None else [np.nan], dtype=float)
            for v in e["Scalars:scalars"]]
    return np.asarray(e["step"], dtype=int), np.vstack(vals) if vals else np.zeros((0, 1))

