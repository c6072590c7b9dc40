"""Loading the spec a command names, with its ``--set`` overrides and a command line's
``--duration``: the options' meaning without typer (:mod:`vkctask.cli.options` declares the
options themselves), so that ``vkc run``'s plain command lines (:mod:`vkctask.cli.fast`) load
their spec as typer's commands do without importing typer.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from vkctask.errors import SpecError, SpecIssue
from vkctask.spec import Spec, load_spec
from vkctask.spec.cache import load_spec_cached


def load_spec_from_cli(
    path: Path | str,
    sets: Sequence[str] | None,
    *,
    duration: float | None = None,
    cached: bool = True,
) -> Spec:
    """Load ``path`` with the ``--set`` overrides; raises :class:`SpecError` (printed by main).

    ``duration`` is a run length given on the command line (``vkc run --duration``): it is
    checked (:func:`duration_issues`) but does not replace ``simulation.duration``, so the
    spec keeps the strict validation of its own file (every ``expect:`` window and phase
    inside its run) and a shorter run reports what it did not reach, as
    ``pytest --vkc-duration`` does.

    ``cached``: a spec loaded before with the same inputs is read back from the cache of
    validated specs (:mod:`vkctask.spec.cache`; the same spec, the same errors); ``vkc
    validate`` passes ``False`` and validates every time.
    """
    overrides: list[str] = list(sets or ())
    try:
        load = load_spec_cached if cached else load_spec
        spec = load(path, overrides)
    except SpecError as err:
        if duration is None:
            raise
        raise SpecError([*err.issues, *duration_issues(duration, None)]) from None
    if duration is not None:
        issues = duration_issues(duration, spec.controller.rate_hz)
        if issues:
            raise SpecError(issues)
    return spec


def duration_issues(duration: float, rate_hz: float | None) -> list[SpecIssue]:
    """What is wrong with ``--duration duration`` for a controller at ``rate_hz`` (``None``:
    only the checks that need no spec): the rules of ``simulation.duration`` (> 0, at least
    one control tick), located at ``<--duration S>``.
    """
    where = f"<--duration {duration:g}>"
    if not math.isfinite(duration) or duration <= 0:
        return [SpecIssue(where, "", f"must be a finite time > 0 s (got {duration:g})")]
    if rate_hz is not None and round(duration * rate_hz) < 1:
        return [
            SpecIssue(
                where,
                "",
                f"must cover at least one control tick of 1/rate_hz = {1 / rate_hz:g} s "
                f"(got {duration:g} s)",
            )
        ]
    return []
