"""The chunk CRC (MCAP's CRC-32 of a chunk's uncompressed records, zlib's CRC-32): the native
kernel ``vkctask/native/crc32.c`` (carry-less multiplication where the CPU has it, tables
elsewhere) equals ``zlib.crc32`` bit for bit, for every length and starting value, and the
writer's files keep CRCs that vkctask's and mcap's readers check.
"""

from __future__ import annotations

import ctypes
import os
import random
import zlib
from pathlib import Path

import numpy as np
import pytest

from vkctask import native
from vkctask.log import LogReader, LogWriter, mcap_file

ON_CI = os.environ.get("CI", "").lower() == "true"

#: Lengths around every path's edges: the tables' 8-byte steps, the folding's 64-byte
#: start and 16-byte blocks, and longer runs.
LENGTHS = [
    *range(0, 200),
    255, 256, 257, 511, 512, 513, 1023, 1024, 1025, 4095, 4096, 4097,
    65535, 65536, 65537, 219_097, 1 << 20,
]  # fmt: skip


def _kernel() -> ctypes.CDLL:
    lib = native.load("crc32")
    if lib is None:
        if ON_CI:
            pytest.fail("the crc32 kernel must load under CI=true")
        pytest.skip("no C compiler: the crc32 kernel is not built")
    for name in ("vkc_crc32", "vkc_crc32_tables"):
        fn = getattr(lib, name)
        fn.restype = ctypes.c_uint32
        fn.argtypes = [ctypes.c_void_p, ctypes.c_int64, ctypes.c_uint32]
    lib.vkc_crc32_simd.restype = ctypes.c_int64
    return lib


def test_the_kernel_is_zlibs_crc32_for_every_length_start_and_alignment() -> None:
    if not native.enabled("crc32"):
        pytest.skip("native kernels are off (VKCTASK_NATIVE=0)")
    lib = _kernel()
    rng = random.Random(10)
    data = np.frombuffer(rng.randbytes((1 << 20) + 64), dtype=np.uint8)
    base = data.ctypes.data
    checked = 0
    for n in LENGTHS + [rng.randrange(1 << 20) for _ in range(40)]:
        for start in (0, 1, 0xFFFFFFFF, rng.getrandbits(32)):
            off = rng.randrange(16)  # any alignment of the first byte
            want = zlib.crc32(data[off : off + n].tobytes(), start)
            assert lib.vkc_crc32(base + off, n, start) == want, (n, start, off)
            assert lib.vkc_crc32_tables(base + off, n, start) == want, (n, start, off)
            checked += 1
    assert checked == 4 * (len(LENGTHS) + 40)
    # runs of one byte value (zeros, ones) and a chained CRC (zlib's running form)
    for fill in (0x00, 0xFF):
        buf = bytes([fill]) * 4099
        assert lib.vkc_crc32(buf, len(buf), 0) == zlib.crc32(buf)
    a, b = data[:777].tobytes(), data[777:5000].tobytes()
    assert lib.vkc_crc32(b, len(b), lib.vkc_crc32(a, len(a), 0)) == zlib.crc32(a + b)


def test_the_folding_runs_where_the_cpu_has_it() -> None:
    if not native.enabled("crc32"):
        pytest.skip("native kernels are off (VKCTASK_NATIVE=0)")
    lib = _kernel()
    flags = ""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        flags = next((ln for ln in cpuinfo.read_text().splitlines() if ln.startswith("flags")), "")
    words = set(flags.split())
    if os.uname().machine == "x86_64" and {"pclmulqdq", "sse4_1"} <= words:
        assert lib.vkc_crc32_simd() == 1
    elif not words:
        pytest.skip("no /proc/cpuinfo to say what the CPU has")


def test_chunk_crc_is_zlibs_on_both_paths() -> None:
    data = random.Random(3).randbytes(300_000)
    want = zlib.crc32(data)
    assert mcap_file.chunk_crc(data) == want
    with native.numpy_path("crc32"):
        assert mcap_file.chunk_crc(data) == want
    assert mcap_file.chunk_crc(b"") == 0


def test_a_written_log_keeps_crcs_both_readers_check(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    path = tmp_path / "x.mcap"
    with LogWriter(path, chunk_size=4096) as log:
        for k in range(400):
            log.write("/events", k * 0.01, {"kind": "warning", "stage": None, "message": f"m{k}"})
    with path.open("rb") as f:  # mcap's reader checks every chunk's CRC as it decompresses it
        reader = make_reader(f, validate_crcs=True)
        assert sum(1 for _ in reader.iter_messages()) == 400
    assert len(LogReader(path).messages("/events")) == 400  # vkctask's checks them too
