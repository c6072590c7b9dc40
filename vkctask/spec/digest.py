"""A spec's identity in a log: its resolved YAML and the SHA-256 of its canonical JSON."""

from __future__ import annotations

import hashlib
import json
import weakref

from vkctask.spec.models import Spec

#: Digests known for a spec object without dumping it (:func:`remember`): ``id(spec)`` →
#: (a weak reference to that very object, its resolved YAML, its hash). Checked by identity,
#: so a copy of a spec (``model_copy``, a phase's spec, an unpickled one) never shares them.
_KNOWN: dict[int, tuple[weakref.ref[Spec], bytes, str]] = {}


def remember(spec: Spec, resolved: bytes, digest: str) -> None:
    """Record ``spec``'s :func:`resolved_yaml` and :func:`spec_hash`, computed before (the
    cache of validated specs, :mod:`vkctask.spec.cache`, keeps them with the spec), so that
    neither dumps the spec again (a dump builds pydantic's serializers of every spec model).
    """
    key = id(spec)
    _KNOWN[key] = (weakref.ref(spec, lambda _: _KNOWN.pop(key, None)), resolved, digest)


def _known(spec: Spec) -> tuple[bytes, str] | None:
    known = _KNOWN.get(id(spec))
    if known is None or known[0]() is not spec:
        return None
    return known[1], known[2]


def spec_hash(spec: Spec) -> str:
    """SHA-256 of the resolved spec (every default filled in), as canonical JSON."""
    known = _known(spec)
    if known is not None:
        return known[1]
    data = json.dumps(spec.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(data.encode()).hexdigest()


def resolved_yaml(spec: Spec) -> bytes:
    """The resolved spec (every default filled in) as YAML, in the spec's key order."""
    known = _known(spec)
    if known is not None:
        return known[0]
    import yaml  # not imported by a run whose spec comes from the cache with its digests

    out: bytes = yaml.safe_dump(spec.model_dump(mode="json"), sort_keys=False).encode()
    return out
