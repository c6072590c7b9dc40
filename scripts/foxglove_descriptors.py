"""Write the protobuf schemas vkctask ships from Foxglove's own SDK (``foxglove-sdk``, in the
``test`` extra): ``vkctask/log/foxglove/FrameTransforms.fds``, the serialized
``google.protobuf.FileDescriptorSet`` of ``foxglove.FrameTransforms`` (``/tf``'s MCAP schema
data, :mod:`vkctask.log.protobuf`), byte for byte as the SDK gives it.

    python scripts/foxglove_descriptors.py [--check]

``--check`` compares instead of writing (exit 1 when the shipped file differs);
``tests/log/test_protobuf.py`` makes the same comparison.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "vkctask" / "log" / "foxglove"


def schemas() -> dict[str, bytes]:
    """File name → descriptor set bytes, from foxglove-sdk."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from foxglove import messages

    schema = messages.FrameTransforms.get_schema()
    assert schema.name == "foxglove.FrameTransforms" and schema.encoding == "protobuf"
    return {"FrameTransforms.fds": bytes(schema.data)}


def main() -> int:
    """Write (or with --check compare) every shipped descriptor set."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare, do not write")
    args = ap.parse_args()
    status = 0
    for name, data in schemas().items():
        path = OUT / name
        if args.check:
            same = path.exists() and path.read_bytes() == data
            print(f"{path}: {'the same' if same else 'DIFFERS'}")
            status |= not same
        else:
            path.write_bytes(data)
            print(f"wrote {path} ({len(data)} bytes)")
    return status


if __name__ == "__main__":
    sys.exit(main())
