"""The CLI starts fast: registering the commands (``vkc --help``, ``vkc validate``) imports
neither the plotting stack nor the QP stack; each command imports what it needs when run; a
command line that names a command registers only that one (``vkc run`` loads no other command
module, no typer for a plain command line, and no rich with ``--quiet``); a run loads the
log's read side (the ``expect:`` pass) only after its last tick, and whose log a writer
process writes, no MCAP records and no package-metadata parser at all before it; the ``vkc``
process runs OpenBLAS single-threaded, does not scan the installed packages for pydantic
plugins, and runs no garbage collection over its start-up."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from vkctask.cli import COMMANDS

SPEC = Path(__file__).resolve().parents[1] / "specs" / "pr2_fig5.yaml"


def test_registering_commands_imports_no_matplotlib_or_cvxpy() -> None:
    code = (
        "import sys, vkctask.cli.commands, vkctask.plot.catalog\n"
        "heavy = [m for m in ('matplotlib', 'cvxpy', 'daqp') if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_each_command_module_registers_the_command_it_is_listed_for() -> None:
    import vkctask.cli.commands  # noqa: F401  (registers every command)
    from vkctask.cli import COMMANDS, app

    assert sorted(c.name or "" for c in app.registered_commands) == sorted(COMMANDS)
    for name, module in COMMANDS.items():
        source = Path(sys.modules[module].__file__ or "").read_text()
        assert f'@app.command("{name}")' in source, (name, module)


def _vkc_in_process(args: list[str], env: dict[str, str], show: str) -> str:
    """Run ``vkc ARGS`` through the entry point in a fresh interpreter; print ``show``."""
    code = (
        "import os, sys\n"
        f"sys.argv = ['vkc', *{args!r}]\n"
        "from vkctask.launch import run as main\n"
        "try:\n"
        "    main()\n"
        "except SystemExit:\n"
        "    pass\n"
        f"print('shown:', {show})\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    return out.stdout.rsplit("shown:", 1)[1].strip()


def test_a_warm_vkc_run_imports_its_command_only_no_rich_no_scipy_linalg(tmp_path: Path) -> None:
    """A plain ``vkc run`` command line imports no other command's module, no rich (-q), no
    scipy.linalg once the stages are verified, and not typer either (``vkctask/cli/fast.py``:
    the command's body without typer's parse, nor its own typer module)."""
    env = {**os.environ, "VKCTASK_CACHE_DIR": str(tmp_path / "cache")}
    args = ["run", str(SPEC), "-q", "-d", "0.01", "-o", str(tmp_path / "r.mcap")]
    others = [m for n, m in COMMANDS.items() if n != "run"]
    never = [*others, "rich", "scipy.linalg", "typer", "vkctask.cli.run_cmd"]
    show = f"','.join(m for m in {never!r} if m in sys.modules)"
    assert "scipy.linalg" in _vkc_in_process(args, env, show)  # cold: cvxpy verifies the stages
    assert _vkc_in_process(args, env, show) == ""  # a later run of the spec
    # Without a command, every command is registered (the help lists them all).
    shown = _vkc_in_process(["--help"], env, show).split(",")
    assert shown[: len(others)] == others


def test_vkc_runs_with_single_threaded_blas_unless_told_otherwise() -> None:
    show = "os.environ.get('OPENBLAS_NUM_THREADS')"
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    assert _vkc_in_process(["version"], env, show) == "1"
    assert _vkc_in_process(["version"], {**env, "OPENBLAS_NUM_THREADS": "2"}, show) == "2"
    # numpy's pool really is one thread: the process has no thread but its own.
    threads = "open('/proc/self/status').read().split('Threads:')[1].split()[0]"
    if Path("/proc/self/status").exists():
        loaded = f"(__import__('numpy'), {threads})[1]"
        assert _vkc_in_process(["version"], env, loaded) == "1"
        if (os.cpu_count() or 1) >= 2:  # a pool of two where there are two cores
            two = {**env, "OPENBLAS_NUM_THREADS": "2"}
            assert _vkc_in_process(["version"], two, loaded) == "2"


def _probe_first_tick(probe: str, tmp_path: Path, after: str) -> str:
    """A script that runs a 0.02 s ``vkc run`` of the spec through the entry point's ``run``,
    executing ``probe`` (lines of a function body that append to ``seen``) at the first
    ``Controller.step`` only, and then ``after`` (lines that print what was seen)."""
    return (
        "import sys\n"
        "import vkctask.controller as c\n"
        "step, seen = c.Controller.step, []\n"
        "def first(self, *a, **k):\n"
        f"{probe}"
        "    c.Controller.step = step\n"
        "    return step(self, *a, **k)\n"
        "c.Controller.step = first\n"
        f"sys.argv = ['vkc', 'run', {str(SPEC)!r}, '-q', '-d', '0.02', '-o', "
        f"{str(tmp_path / 'r.mcap')!r}]\n"
        "from vkctask.launch import run as main\n"
        "try:\n"
        "    main()\n"
        "except SystemExit:\n"
        "    pass\n"
        f"{after}"
    )


def test_a_run_loads_the_logs_read_side_only_after_its_last_tick(tmp_path: Path) -> None:
    """The first tick waits for nothing a run needs only afterwards: the ``expect:`` pass
    loads after the loop; the log's reader (mcap's reader, msgspec) not at all, since the
    claims' series come back from the log's writer (``tests/expect/test_held_series.py``)."""
    env = {**os.environ, "VKCTASK_CACHE_DIR": str(tmp_path / "cache")}
    read_side = ["vkctask.expect", "vkctask.log.reader", "mcap.reader", "msgspec"]
    code = _probe_first_tick(
        f"    seen.extend(m for m in {read_side!r} if m in sys.modules)\n",
        tmp_path,
        "print('at the first tick:', ','.join(seen))\n"
        f"print('at the end:', ','.join(m for m in {read_side!r} if m in sys.modules))\n",
    )
    for _ in range(2):  # cold (the stages verified), then warm
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
        )
        lines = dict(line.split(":", 1) for line in out.stdout.splitlines() if ":" in line)
        assert lines["at the first tick"].strip() == ""
        assert lines["at the end"].strip() == "vkctask.expect"  # the claims were evaluated


def test_vkc_does_not_scan_for_pydantic_plugins_unless_told_otherwise(tmp_path: Path) -> None:
    show = "os.environ.get('PYDANTIC_DISABLE_PLUGINS')"
    env = {k: v for k, v in os.environ.items() if k != "PYDANTIC_DISABLE_PLUGINS"}
    assert _vkc_in_process(["version"], env, show) == "__all__"
    assert _vkc_in_process(["version"], {**env, "PYDANTIC_DISABLE_PLUGINS": ""}, show) == ""
    # validating a spec then never reads the installed packages' entry points
    args = ["validate", str(SPEC)]
    scanned = "sys.modules['pydantic.plugin._loader']._plugins is not None"
    assert _vkc_in_process(args, env, scanned) == "False"
    assert _vkc_in_process(args, {**env, "PYDANTIC_DISABLE_PLUGINS": ""}, scanned) == "True"


def test_a_warm_vkc_run_reads_its_spec_back_and_builds_no_spec_validator(tmp_path: Path) -> None:
    """The second ``vkc run`` of a spec reads it from the cache of validated specs: by its
    first tick no spec model has built its pydantic validator (``defer_build``), the spec was
    not validated, its YAML not composed (no PyYAML) and its URDF not parsed (no lxml); the
    first run did all of it.
    """
    env = {**os.environ, "VKCTASK_CACHE_DIR": str(tmp_path / "cache")}
    code = _probe_first_tick(
        "    from vkctask.spec.models import Spec, StageSpec\n"
        "    seen.extend([Spec.__pydantic_complete__, StageSpec.__pydantic_complete__,\n"
        "                 'lxml.etree' in sys.modules, 'yaml' in sys.modules])\n",
        tmp_path,
        "print('at the first tick:', seen)\n",
    )
    seen = []
    for _ in range(2):  # the spec's first run, then a warm one
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
        )
        seen.append(out.stdout.strip().splitlines()[-1])
    # the first run validated (Spec's validator built; the nested models' are built inline
    # in it) and parsed the URDF
    assert seen[0] == "at the first tick: [True, False, True, True]"
    assert seen[1] == "at the first tick: [False, False, False, False]"


def test_a_run_whose_log_a_writer_process_writes_imports_no_mcap_records_or_metadata_parser(
    tmp_path: Path,
) -> None:
    """By its first tick a warm ``vkc run`` (its log written by the writer process) has not
    imported mcap's records (the file is the writer's), :mod:`email`'s parser (daqp's version
    is read from its ``dist-info`` folder's name, not parsed from its metadata), nor the XML
    parser and the packaged-resource reader the scene is built with (in the writer).
    """
    env = {**os.environ, "VKCTASK_CACHE_DIR": str(tmp_path / "cache"), "VKC_LOG_PROCESS": "1"}
    never = ["mcap.records", "vkctask.log.mcap_file", "email.parser"]
    never += ["xml.etree.ElementTree", "importlib.resources"]  # the scene's, built by the writer
    assert _imported_by_the_first_tick(never, env, tmp_path) == []


def _imported_by_the_first_tick(never: list[str], env: dict[str, str], tmp_path: Path) -> list[str]:
    """Which of the modules ``never`` a warm run (after a cold one) has imported by its first
    tick."""
    code = _probe_first_tick(
        f"    seen.extend(m for m in {never!r} if m in sys.modules)\n",
        tmp_path,
        "print('at the first tick:', ','.join(seen))\n",
    )
    for _ in range(2):  # cold, then warm
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
        )
    last = out.stdout.strip().splitlines()[-1]
    assert last.startswith("at the first tick:"), out.stdout
    return [m for m in last.removeprefix("at the first tick:").strip().split(",") if m]


_GC_PROBE = (
    "    import gc\n"
    "    seen.extend([sum(g['collections'] for g in gc.get_stats()) - COLLECTIONS,\n"
    "                 gc.isenabled(), gc.get_freeze_count() > 0])\n"
)


@pytest.mark.parametrize("sigint", ["handled", "ignored"])
def test_a_run_collects_no_garbage_over_its_start_up_and_resumes_at_its_first_tick(
    tmp_path: Path, sigint: str
) -> None:
    """From launch to the first tick, no collection of any generation (its start-up's objects
    are the process's lasting ones); at the first tick the collector runs again, with them
    frozen: also when Ctrl-C's handler is not installed (SIGINT ignored, a background job)."""
    env = {**os.environ, "VKCTASK_CACHE_DIR": str(tmp_path / "cache")}
    code = _probe_first_tick(_GC_PROBE, tmp_path, "print('at the first tick:', seen)\n")
    # counted from the entry point on (the probe's own imports come before it)
    head = "import gc, signal\n" + (
        "signal.signal(signal.SIGINT, signal.SIG_IGN)\n" if sigint == "ignored" else ""
    )
    code = head + code.replace(
        "from vkctask.launch import run as main\n",
        "from vkctask.launch import run as main\n"
        "COLLECTIONS = sum(g['collections'] for g in gc.get_stats())\n",
    )
    for _ in range(2):  # cold (a long start-up: stages verified, kernels built), then warm
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
        )
        assert out.stdout.strip().splitlines()[-1] == "at the first tick: [0, True, True]"


def test_a_command_other_than_run_resumes_the_collector_once_the_cli_is_imported() -> None:
    show = "(__import__('gc').isenabled(), __import__('gc').get_freeze_count() > 0)"
    assert _vkc_in_process(["version"], dict(os.environ), show) == "(True, True)"


def test_a_warm_run_imports_no_package_metadata_while_pydantic_plugins_are_off(
    tmp_path: Path,
) -> None:
    """pydantic's plugin loader imports importlib.metadata (and email) only to scan for
    plugins; with them disabled (vkc's default) a stand-in answers for it
    (``vkctask.launch.skip_plugin_loader``), so a warm run's first tick waits for neither;
    with plugins enabled pydantic's own loader runs (the test above)."""
    env = {**os.environ, "VKCTASK_CACHE_DIR": str(tmp_path / "cache")}
    assert _imported_by_the_first_tick(["importlib.metadata", "email"], env, tmp_path) == []


def test_the_plugin_loader_stand_in_hands_over_to_pydantics_own_when_plugins_are_enabled() -> None:
    code = (
        "import os, sys\n"
        "os.environ['PYDANTIC_DISABLE_PLUGINS'] = '__all__'\n"
        "from vkctask import launch\n"
        "launch.skip_plugin_loader()\n"
        "import pydantic\n"
        "class M(pydantic.BaseModel):\n"
        "    x: int\n"
        "stand_in = sys.modules[launch.PLUGIN_LOADER]\n"
        "print(type(stand_in).__name__, M(x=1).x, 'importlib.metadata' in sys.modules)\n"
        "os.environ['PYDANTIC_DISABLE_PLUGINS'] = ''\n"
        "print(list(stand_in.get_plugins()), type(sys.modules[launch.PLUGIN_LOADER]).__name__,\n"
        "      sys.modules[launch.PLUGIN_LOADER]._plugins is not None)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.splitlines() == ["_NoPluginLoader 1 False", "[] module True"]
