"""Wrench scenarios: the signal ``h_v(t)`` fed to the admittance law, Eq. (4).

A scenario is sampled on the control grid ``t_k = k·dt`` once, before the run, so a tick only
reads a row of an array and the same spec always gives the same wrenches (noise included: it
is drawn from its own seeded generator, one sample per tick). Order of the 6 components:
``(fx, fy, fz, tx, ty, tz)`` in N and N·m, expressed at F_v.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vkctask.errors import ScenarioError
from vkctask.spec.models import (
    ConstantWrench,
    CsvWrench,
    NoiseWrench,
    RampWrench,
    SineWrench,
    Spec,
    StepWrench,
    SumWrench,
    WrenchSpec,
    ZeroWrench,
)
from vkctask.types import FloatArray


@dataclass(frozen=True)
class WrenchScenario:
    """A wrench sampled on the control grid: ``samples[k]`` is ``h_v(k·dt)``."""

    dt: float
    samples: FloatArray  # (n_ticks + 1, 6)

    def at_tick(self, k: int) -> FloatArray:
        return self.samples[min(k, len(self.samples) - 1)]


def _sample(w: WrenchSpec, t: FloatArray, base: Path | None, seed_offset: int) -> FloatArray:
    n = t.size
    tt = t[:, None]
    if isinstance(w, ZeroWrench):
        return np.zeros((n, 6))
    if isinstance(w, ConstantWrench):
        return np.tile(np.asarray(w.value, dtype=float), (n, 1))
    if isinstance(w, SineWrench):
        amp, f = np.asarray(w.amplitude), np.asarray(w.frequency)
        phase, off = np.asarray(w.phase), np.asarray(w.offset)
        return off + amp * np.sin(2.0 * np.pi * f * tt + phase)
    if isinstance(w, StepWrench):
        return np.where(tt >= w.time, np.asarray(w.value), np.asarray(w.before))
    if isinstance(w, RampWrench):
        s = np.clip((tt - w.t_start) / (w.t_end - w.t_start), 0.0, 1.0)
        return np.asarray(w.start) + s * (np.asarray(w.end) - np.asarray(w.start))
    if isinstance(w, NoiseWrench):
        rng = np.random.default_rng(w.seed + seed_offset)
        return rng.standard_normal((n, 6)) * np.asarray(w.std)
    if isinstance(w, SumWrench):
        total = np.zeros((n, 6))
        for k, part in enumerate(w.parts):
            total += _sample(part, t, base, seed_offset + 7919 * (k + 1))
        return total
    if isinstance(w, CsvWrench):
        path = Path(w.path) if base is None else base / w.path
        times, values = read_wrench_csv(path)
        return np.stack([np.interp(t, times, values[:, j]) for j in range(6)], axis=1)
    raise ScenarioError(f"unknown wrench type {type(w).__name__}")


def read_wrench_csv(path: Path) -> tuple[FloatArray, FloatArray]:
    """Read ``t, fx, fy, fz, tx, ty, tz`` rows (a header row is optional).

    Times must strictly increase; every value must be a finite number. Errors name the file
    and line.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ScenarioError(f"{path}: cannot read wrench file ({err.strerror})") from err
    rows: list[list[float]] = []
    for lineno, row in enumerate(csv.reader(text.splitlines()), start=1):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != 7:
            raise ScenarioError(
                f"{path}:{lineno}: expected 7 columns (t, fx, fy, fz, tx, ty, tz), got {len(row)}"
            )
        try:
            values = [float(c) for c in row]
        except ValueError as err:
            if lineno == 1 and not rows:
                continue  # a header row
            raise ScenarioError(f"{path}:{lineno}: not a number: {err}") from err
        if not all(np.isfinite(values)):
            raise ScenarioError(f"{path}:{lineno}: NaN or infinite value in {row}")
        if rows and values[0] <= rows[-1][0]:
            raise ScenarioError(
                f"{path}:{lineno}: time {values[0]} does not increase (previous {rows[-1][0]})"
            )
        rows.append(values)
    if len(rows) < 1:
        raise ScenarioError(f"{path}: no wrench samples")
    data = np.asarray(rows)
    return data[:, 0], data[:, 1:]


def wrench_scenario(spec: Spec, dt: float, duration: float) -> WrenchScenario:
    """Sample the spec's wrench on ``t_k = k·dt`` for ``0 ≤ t_k ≤ duration``."""
    n = round(duration / dt)
    t = np.arange(n + 1, dtype=np.float64) * dt
    base = spec.source.parent if spec.source is not None else None
    samples = _sample(spec.simulation.wrench, t, base, 0)
    bad = ~np.isfinite(samples)
    if bad.any():
        k = int(np.argwhere(bad)[0][0])
        raise ScenarioError(f"wrench scenario: non-finite value at t = {t[k]:g} s")
    return WrenchScenario(dt, np.ascontiguousarray(samples))
