"""Vendor Foxglove's official JSON schemas of the well-known messages the case logs carry.

The Python ``foxglove-sdk`` wheel ships these types as protobuf descriptors only (its
``get_schema()`` answers encoding ``protobuf``); the JSON schemas Foxglove generates from the same
definitions ship in the npm package ``@foxglove/schemas`` (module ``@foxglove/schemas/jsonschema``).
This script fetches that package with ``npm pack``, reads the schemas with Node.js and writes them,
unchanged, to ``quadstudy/foxglove/schemas/<title>.json``. Run it (needs node and npm) to move to
another version; the files are committed, so neither is needed to write or test logs.

    python scripts/vendor_foxglove_schemas.py
"""

from __future__ import annotations

import json
import subprocess
import tarfile
import tempfile
from pathlib import Path

PACKAGE = "@foxglove/schemas@2.1.0"
NAMES = ("FrameTransform", "PoseInFrame", "SceneUpdate")
TARGET = Path(__file__).resolve().parents[1] / "quadstudy" / "foxglove" / "schemas"

_DUMP = (
    "const s = require(process.argv[1]); console.log(JSON.stringify(process.argv.slice(2).map(n => s[n])));"
)


def fetch_schemas(package: str = PACKAGE, names: tuple[str, ...] = NAMES) -> list[dict]:
    """The JSON schemas ``names`` as the npm ``package`` exports them from ``jsonschema.js``."""
    with tempfile.TemporaryDirectory() as folder:
        tarball = subprocess.run(
            ["npm", "pack", "--silent", package], cwd=folder, check=True, capture_output=True, text=True
        ).stdout.split()[-1]
        with tarfile.open(Path(folder) / tarball) as archive:
            archive.extractall(folder, filter="data")
        module = Path(folder) / "package" / "jsonschema.js"
        text = subprocess.run(
            ["node", "-e", _DUMP, str(module), *names], check=True, capture_output=True, text=True
        ).stdout
    schemas = json.loads(text)
    missing = [name for name, schema in zip(names, schemas, strict=False) if schema is None]
    if missing:
        raise SystemExit(f"{package} has no JSON schema {', '.join(missing)}")
    return schemas


def main() -> None:
    TARGET.mkdir(parents=True, exist_ok=True)
    for schema in fetch_schemas():
        path = TARGET / f"{schema['title']}.json"
        path.write_text(json.dumps(schema, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
