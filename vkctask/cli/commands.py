"""Imports every command module so that each registers itself on :data:`vkctask.cli.app`."""

from vkctask.cli import version_cmd  # noqa: F401
