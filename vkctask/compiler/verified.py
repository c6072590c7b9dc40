"""Which stage layouts were verified against their cvxpy problem: once per layout, cached.

A stage's cvxpy problem is its definition (:class:`~vkctask.compiler.qp.CompiledQP`: built,
DPP-checked) and :meth:`~vkctask.compiler.direct.DirectQP.verify` holds the hand-laid-out
fast path equal to it. Building it is most of a run's start-up: importing cvxpy (~0.9 s on an
idle machine, scipy.stats included), building and canonicalising two problems, solving the
samples. Its outcome depends only on the stage's template (variable blocks and their weights,
row groups with their sense, size and slack weight) and on the code that lays out both
problems. So a :class:`~vkctask.compiler.stage.Stage` verifies a template the first time it
meets it and records the template's :func:`fingerprint` here; a later build of the same
template (the next run of the spec, a study's other runs, a ``--set`` that changes only
gains or targets) lays out the fast path alone and builds the cvxpy problem only when it is
needed: the reference path, a solver other than DAQP, the diagnosis of a failed tick.

The fingerprint covers the template, the versions of cvxpy, DAQP and numpy, and the source of
the modules that build the two problems, so any change there verifies again. The cache is a
folder of empty files named by fingerprint: ``$VKCTASK_CACHE_DIR``, else
``$XDG_CACHE_HOME/vkctask``, else ``~/.cache/vkctask`` (``verified/`` inside). A cache that
cannot be written only means verifying every time. ``VKCTASK_VERIFY=always`` ignores it
(``vkc validate`` verifies every time too).
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from functools import cache
from pathlib import Path

from vkctask.cache import ENV_DIR as ENV_DIR  # re-exported: the tests set it by this name
from vkctask.cache import cache_root
from vkctask.compiler.qp import QPTemplate

ENV_VERIFY = "VKCTASK_VERIFY"
_ALWAYS: list[bool] = []  # verify_always() nesting


@contextmanager
def verify_always() -> Iterator[None]:
    """Within the block, every stage build verifies, whatever the cache holds (``vkc validate``)."""
    _ALWAYS.append(True)
    try:
        yield
    finally:
        _ALWAYS.pop()


def cache_dir() -> Path:
    """The folder that records verified fingerprints (see the module doc)."""
    return cache_root() / "verified"


def installed_version(name: str) -> str:
    """The installed version of the distribution ``name`` whose top-level module is ``name``
    (``"none"`` if it is not installed), without importing it: the ``<name>-<version>.dist-info``
    folder beside the module ``import name`` would load (how pip installs a wheel), else what
    :func:`importlib.metadata.version` says. ``importlib.metadata`` finds a distribution by
    searching every folder of ``sys.path`` and parsing its ``METADATA`` file: ~5 ms a name on
    a warm run's start-up (three names, measured).
    """
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        return "none"
    origin = Path(spec.origin)
    folder = origin.parent.parent if spec.submodule_search_locations else origin.parent
    prefix = f"{name}-"
    try:
        found = [
            e.name[len(prefix) : -len(".dist-info")]
            for e in os.scandir(folder)
            if e.name.startswith(prefix) and e.name.endswith(".dist-info")
        ]
    except OSError:
        found = []
    if len(found) == 1 and found[0] and "-" not in found[0]:
        return found[0]
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return "none"


@cache
def _code_digest() -> str:
    """The versions and sources that decide how a template becomes its two problems."""
    from vkctask.compiler import direct, qp

    h = hashlib.sha256()
    for dist in ("cvxpy", "daqp", "numpy"):
        h.update(f"{dist}={installed_version(dist)};".encode())
    for module in (qp, direct):
        h.update(Path(str(module.__file__)).read_bytes())
    h.update(Path(__file__).read_bytes())
    return h.hexdigest()


def _hex(x: float | None) -> str | None:
    """``x`` exactly, as text (``None`` stays ``None``)."""
    return None if x is None else float(x).hex()


def fingerprint(template: QPTemplate) -> str:
    """A digest of everything the verification of ``template`` depends on."""
    layout = {
        "name": template.name,
        "blocks": [[name, size] for name, size in template.blocks],
        "quadratic": [float(x).hex() for x in template.quadratic],
        "groups": [
            [
                g.name,
                g.rows,
                g.sense,
                None if g.slack_weight is None else float(g.slack_weight).hex(),
            ]
            for g in template.groups
        ],
    }
    text = json.dumps(layout, sort_keys=True) + _code_digest()
    return hashlib.sha256(text.encode()).hexdigest()


def is_verified(template: QPTemplate) -> bool:
    """True if ``template`` was verified before (and ``VKCTASK_VERIFY`` is not ``always``)."""
    if _ALWAYS or os.environ.get(ENV_VERIFY, "").lower() == "always":
        return False
    return (cache_dir() / fingerprint(template)).is_file()


def mark_verified(template: QPTemplate) -> None:
    """Record that ``template`` was verified (silently nothing if the cache is not writable)."""
    folder = cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / fingerprint(template)).touch()
    except OSError:
        pass
