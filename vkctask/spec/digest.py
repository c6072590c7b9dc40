"""A spec's identity in a log: its resolved YAML and the SHA-256 of its canonical JSON."""

from __future__ import annotations

import hashlib
import json

import yaml

from vkctask.spec.models import Spec


def spec_hash(spec: Spec) -> str:
    """SHA-256 of the resolved spec (every default filled in), as canonical JSON."""
    data = json.dumps(spec.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(data.encode()).hexdigest()


def resolved_yaml(spec: Spec) -> bytes:
    """The resolved spec (every default filled in) as YAML, in the spec's key order."""
    out: bytes = yaml.safe_dump(spec.model_dump(mode="json"), sort_keys=False).encode()
    return out
