"""Wrench scenarios: the signal ``h_v(t)`` fed to the admittance law, Eq. (4).

A scenario is sampled on the control grid ``t_k = k·dt`` once, before the run, so a tick only
reads a row of an array and the same spec always gives the same wrenches (noise included: it
is drawn from its own seeded generator, one sample per tick). Order of the 6 components:
``(fx, fy, fz, tx, ty, tz)`` in N and N·m, expressed at F_v.
"""

from __future__ import annotations

from collections.abc import Callable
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
from vkctask.wrench_csv import read_wrench_csv

__all__ = ["WrenchScenario", "read_wrench_csv", "wrench_scenario"]


@dataclass(frozen=True)
class WrenchScenario:
    """A wrench sampled on the control grid: ``samples[k]`` is ``h_v(k·dt)``."""

    dt: float
    samples: FloatArray  # (n_ticks + 1, 6)

    def at_tick(self, k: int) -> FloatArray:
        """The wrench at control tick ``k`` (held after the last sample)."""
        out: FloatArray = self.samples[min(k, len(self.samples) - 1)]
        return out


def _sample(
    w: WrenchSpec, t: FloatArray, resolve: Callable[[str], Path], seed_offset: int
) -> FloatArray:
    n = t.size
    tt = t[:, None]
    if isinstance(w, ZeroWrench):
        return np.zeros((n, 6))
    if isinstance(w, ConstantWrench):
        return np.tile(np.asarray(w.value, dtype=float), (n, 1))
    if isinstance(w, SineWrench):
        amp, f = np.asarray(w.amplitude), np.asarray(w.frequency)
        phase, off = np.asarray(w.phase), np.asarray(w.offset)
        out: FloatArray = off + amp * np.sin(2.0 * np.pi * f * tt + phase)
        return out
    if isinstance(w, StepWrench):
        return np.where(tt >= w.time, np.asarray(w.value), np.asarray(w.before))
    if isinstance(w, RampWrench):
        s = np.clip((tt - w.t_start) / (w.t_end - w.t_start), 0.0, 1.0)
        ramp: FloatArray = np.asarray(w.start) + s * (np.asarray(w.end) - np.asarray(w.start))
        return ramp
    if isinstance(w, NoiseWrench):
        rng = np.random.default_rng(w.seed + seed_offset)
        noise: FloatArray = rng.standard_normal((n, 6)) * np.asarray(w.std)
        return noise
    if isinstance(w, SumWrench):
        total = np.zeros((n, 6))
        for k, part in enumerate(w.parts):
            total += _sample(part, t, resolve, seed_offset + 7919 * (k + 1))
        return total
    if isinstance(w, CsvWrench):
        times, values = read_wrench_csv(resolve(w.path))  # the file the spec checks read
        return np.stack([np.interp(t, times, values[:, j]) for j in range(6)], axis=1)
    raise ScenarioError(f"unknown wrench type {type(w).__name__}")


def wrench_scenario(spec: Spec, dt: float, duration: float) -> WrenchScenario:
    """Sample the spec's wrench on ``t_k = k·dt`` for ``0 ≤ t_k ≤ duration``."""
    n = round(duration / dt)
    t = np.arange(n + 1, dtype=np.float64) * dt
    samples = _sample(spec.simulation.wrench, t, spec.resolve, 0)
    bad = ~np.isfinite(samples)
    if bad.any():
        k = int(np.argwhere(bad)[0][0])
        raise ScenarioError(f"wrench scenario: non-finite value at t = {t[k]:g} s")
    return WrenchScenario(dt, np.ascontiguousarray(samples))


def wrench_period(w: WrenchSpec) -> float | None:
    """The period [s] of a periodic wrench, or ``None``.

    A sine wrench whose non-zero frequencies are all integer multiples of the lowest one
    repeats every ``1 / f_min`` (the paper's Fig. 4 wrench: 0.2 Hz on every axis, 5 s); any
    other wrench has no period here. The per-period metrics (``…period_cv``) use it.
    """
    if not isinstance(w, SineWrench):
        return None
    f = np.asarray(w.frequency, dtype=float)
    f = f[(f > 0.0) & (np.asarray(w.amplitude, dtype=float) != 0.0)]
    if f.size == 0:
        return None
    f0 = float(f.min())
    ratio = f / f0
    if not np.allclose(ratio, np.round(ratio), rtol=0.0, atol=1e-9):
        return None
    return 1.0 / f0
