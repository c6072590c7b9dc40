"""Imports every command module so that each registers itself on :data:`vkctask.cli.app`."""

import vkctask.cli.check_cmd
import vkctask.cli.info_cmd
import vkctask.cli.plot_cmd  # noqa: F401
from vkctask.cli import (  # noqa: F401
    posture_cmd,
    robot_sim_cmd,
    run_cmd,
    schema_cmd,
    serve_cmd,
    sweep_cmd,
    validate_cmd,
    version_cmd,
)
