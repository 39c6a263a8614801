"""Synthesized batches on disk: one ``.npz`` per shard (the sim -> render contract).

Arrays under their dotted names (``label``, ``flags``, ``collision.min_distance_m``,
``trajectory.x_m`` ...) with a leading sample axis; ``__header__`` is UTF-8
JSON: format, schema version, label names, scene ids per sample, the future
time grid, the stats and the configs. Written atomically and byte-deterministically.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from drivemrp.atomic_io import atomic_write_bytes
from drivemrp.errors import DriveMRPError
from drivemrp.risk_labels import LABEL_NAMES
from drivemrp.sim.scene.files import HEADER_KEY, npz_bytes
from drivemrp.sim.synthesis.kernel import SynthBatch
from drivemrp.sim.synthesis.sample_values import check_sample_arrays

SYNTH_FORMAT = "drivemrp-synth"
SYNTH_SCHEMA_VERSION = 1


def write_synth_batch(path: str | Path, batch: SynthBatch, *, extra_header: dict | None = None) -> None:
    header = {"format": SYNTH_FORMAT, "schema_version": SYNTH_SCHEMA_VERSION,
              "labels": [LABEL_NAMES[k] for k in sorted(LABEL_NAMES)], "scene_ids": batch.scene_ids,
              "future_time_s": [float(t) for t in batch.future_time_s], "stats": batch.stats, **(extra_header or {})}
    arrays = dict(sorted(batch.arrays.items()))
    arrays[HEADER_KEY] = np.frombuffer(json.dumps(header, sort_keys=True).encode("utf-8"), dtype=np.uint8)
    atomic_write_bytes(path, npz_bytes(arrays))


def read_synth_batch(path: str | Path) -> tuple[SynthBatch, dict]:
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as archive:
            if HEADER_KEY not in archive.files:
                raise DriveMRPError(f"{path}: not a DriveMRP synthesis file (no '{HEADER_KEY}')")
            header = json.loads(archive[HEADER_KEY].tobytes().decode("utf-8"))
            arrays = {name: archive[name] for name in archive.files if name != HEADER_KEY}
    except FileNotFoundError:
        raise DriveMRPError(f"{path}: synthesis file not found") from None
    except (zipfile.BadZipFile, EOFError, ValueError, OSError, UnicodeDecodeError) as exc:
        raise DriveMRPError(f"{path}: unreadable or truncated synthesis file ({type(exc).__name__}: {exc})") from None
    if header.get("format") != SYNTH_FORMAT or header.get("schema_version") != SYNTH_SCHEMA_VERSION:
        raise DriveMRPError(f"{path}: format {header.get('format')!r} version {header.get('schema_version')!r}, "
                            f"expected {SYNTH_FORMAT!r} version {SYNTH_SCHEMA_VERSION}")
    check_sample_arrays(arrays, str(path))
    batch = SynthBatch(arrays=arrays, scene_ids=list(header["scene_ids"]),
                       future_time_s=np.asarray(header["future_time_s"], np.float32), stats=header["stats"])
    return batch, header
