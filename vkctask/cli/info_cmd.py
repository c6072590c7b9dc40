"""``vkc info LOG [--json]``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from vkctask.cli import app
from vkctask.log import METADATA_NAME, LogReader
from vkctask.log.layout import layout_path


def describe(log: LogReader) -> dict[str, Any]:
    """What ``vkc info`` shows, as plain data."""
    meta = log.metadata.get(METADATA_NAME, {})
    counts = log.topics()
    schemas = log.schema_names()
    media = log.attachment_media_types
    return {
        "file": str(log.path),
        "spec_name": meta.get("spec_name"),
        "spec_hash": meta.get("spec_hash"),
        "vkctask_version": meta.get("vkctask_version"),
        "truncated": log.truncated,
        "start_time": log.start_time,
        "end_time": log.end_time,
        "duration": log.duration,
        "message_count": log.message_count,
        "topics": {
            topic: {"messages": counts[topic], "schema": schemas.get(topic, "")}
            for topic in sorted(counts)
        },
        "metadata": log.metadata,
        "attachments": {
            name: {"media_type": media[name], "bytes": len(data)}
            for name, data in sorted(log.attachments.items())
        },
        "writer": log.library,
        "foxglove_layout": str(layout_path()),
    }


def _text(info: dict[str, Any]) -> str:
    lines = [f"file: {info['file']}"]
    spec = info["spec_name"] or "(unknown)"
    digest = f" (hash {info['spec_hash']})" if info["spec_hash"] else ""
    lines.append(f"spec: {spec}{digest}")
    if info["truncated"]:
        lines.append(
            "recovered from truncation: yes (no valid summary/footer; "
            "read up to the last complete chunk)"
        )
    else:
        lines.append("recovered from truncation: no")
    lines.append(
        f"duration: {info['duration']:.3f} s (t = {info['start_time']:.3f} … "
        f"{info['end_time']:.3f} s), {info['message_count']} messages"
    )
    lines.append("topics:")
    if not info["topics"]:
        lines.append("  (none)")
    width = max((len(t) for t in info["topics"]), default=0)
    for topic, t in info["topics"].items():
        lines.append(f"  {topic:<{width}}  {t['messages']:>8}  {t['schema']}")
    lines.append("metadata:")
    if not info["metadata"]:
        lines.append("  (none)")
    for name, values in info["metadata"].items():
        lines.append(f"  {name}:")
        lines += [f"    {k}: {v}" for k, v in values.items()]
    lines.append("attachments:")
    if not info["attachments"]:
        lines.append("  (none)")
    for name, a in info["attachments"].items():
        lines.append(f"  {name} ({a['media_type']}, {a['bytes']} bytes)")
    if info["writer"]:
        lines.append(f"writer: {info['writer']}")
    lines.append(
        "view in Foxglove: open this file (Open local file), then Layout → Import from file: "
        f"{info['foxglove_layout']}"
    )
    return "\n".join(lines)


@app.command("info")
def info(
    log: Annotated[
        Path,
        typer.Argument(metavar="LOG", help="The run log (.mcap).", show_default=False),
    ],
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the information as one JSON object.")
    ] = False,
) -> None:
    """Describe a run log: topics (message counts, schemas), duration, metadata, attachments.

    Also says which spec (name and hash) the run came from, whether the file was recovered
    from truncation (a run that was killed before it could finalize its log), and how to view
    it in Foxglove with the layout vkctask ships (3D scene, the paper's plots, constraints).

    Exit codes: 0 described · 1 not a readable run log (one error line) · 2 usage error
    """
    data = describe(LogReader(log))
    typer.echo(json.dumps(data, indent=2) if as_json else _text(data))
