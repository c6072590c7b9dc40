"""Imports every command module so that each registers itself on :data:`vkctask.cli.app`."""

from vkctask.cli import schema_cmd, validate_cmd, version_cmd  # noqa: F401
