"""The dataset folder's names, in one place (docs/reference/dataset-format.md).

::

    <data>/metadata.json
    <data>/{train,val,test}.jsonl                  one record per sample (id, images, messages)
    <data>/{train,val,test}/<sample_id>/bev.png, front_view.png, trajectory.json, caption.txt

Every stage that reads or writes a dataset (render, vlm, eval) builds its paths
here, so a sample id or image path from a file can never point outside the
dataset folder (:mod:`drivemrp.safe_paths`). No JAX, no torch.
"""

from __future__ import annotations

import json
from pathlib import Path

from drivemrp.safe_paths import check_safe_name, resolve_inside

SPLITS = ("train", "val", "test")
METADATA_FILE = "metadata.json"
BEV_IMAGE = "bev.png"
FRONT_VIEW_IMAGE = "front_view.png"
PLAIN_SUFFIX = "_plain"      # bev_plain.png / front_view_plain.png: the same pictures without the trajectory
TRAJECTORY_FILE = "trajectory.json"
CAPTION_FILE = "caption.txt"
LLAMAFACTORY_FOLDER = "llamafactory"
GALLERY_IMAGE = "gallery.png"


def record_json_text(record: dict) -> str:
    """A sample's ``trajectory.json`` text: one top-level key per line (sorted), each value compact JSON.

    Why not ``json.dumps(indent=...)``: any indent runs Python's pure-Python encoder, 3.5x slower than the C
    one, and writing the record was a tenth of a render worker's time; a key per line still reads and diffs.
    """
    lines = [f"{json.dumps(key)}: {json.dumps(record[key], sort_keys=True, allow_nan=False)}" for key in sorted(record)]
    return "{\n " + ",\n ".join(lines) + "\n}"


def plain_image_name(image_name: str) -> str:
    """``bev.png`` -> ``bev_plain.png``."""
    stem, dot, suffix = image_name.rpartition(".")
    return f"{stem}{PLAIN_SUFFIX}{dot}{suffix}"


def check_split(split: str) -> str:
    if split not in SPLITS:
        raise ValueError(f"split {split!r}: expected one of {', '.join(SPLITS)}")
    return split


def split_index_path(data_dir: str | Path, split: str) -> Path:
    """``<data>/<split>.jsonl``."""
    return Path(data_dir) / f"{check_split(split)}.jsonl"


def sample_image_paths(split: str, sample_id: str, front_view: bool) -> list[str]:
    """The image paths a split record lists, relative to the dataset folder."""
    names = [BEV_IMAGE] + ([FRONT_VIEW_IMAGE] if front_view else [])
    return [f"{check_split(split)}/{sample_id}/{name}" for name in names]


def sample_folder(data_dir: str | Path, split: str, sample_id: object, *, where: str) -> Path:
    """``<data>/<split>/<sample_id>``; the id must be a safe name (``where`` names the file that gave it)."""
    check_safe_name(sample_id, what="sample id", where=where)
    return Path(data_dir) / check_split(split) / str(sample_id)


def sample_file(data_dir: str | Path, split: str, sample_id: object, name: str, *, where: str) -> Path:
    """``<data>/<split>/<sample_id>/<name>`` resolved: a link that leads out of the dataset folder is refused
    (UnsafePathError), so nothing outside it is read, served or exported as a sample's file."""
    folder = sample_folder(data_dir, split, sample_id, where=where)
    return resolve_inside(data_dir, f"{folder.parent.name}/{folder.name}/{name}",
                          what=f"file {name!r} of sample '{sample_id}'", where=where)


def dataset_file(data_dir: str | Path, relative: str, *, what: str, where: str) -> Path:
    """A path read from a dataset file (e.g. an image in a split record), resolved inside the dataset folder."""
    return resolve_inside(data_dir, relative, what=what, where=where)


def iter_jsonl_records(path: str | Path):
    """Yield ``(line_number, record)`` for each non-blank line of a JSONL file; a line that is not UTF-8 or
    not a JSON object is a one-line :class:`DriveMRPError` naming ``path:line``."""
    import json

    from drivemrp.errors import DriveMRPError

    path = Path(path)
    try:
        raw_lines = path.read_bytes().split(b"\n")
    except FileNotFoundError:
        raise DriveMRPError(f"{path}: file not found") from None
    except OSError as exc:
        raise DriveMRPError(f"{path}: cannot read ({exc.strerror or exc})") from None
    for number, raw in enumerate(raw_lines, start=1):
        if not raw.strip():
            continue
        try:
            record = json.loads(raw.decode("utf-8"))
        except UnicodeDecodeError as exc:
            raise DriveMRPError(f"{path}:{number}: not UTF-8 (byte {exc.start}); expected one JSON object "
                                f"per line") from None
        except json.JSONDecodeError as exc:
            raise DriveMRPError(f"{path}:{number}: malformed JSON ({exc.msg}); expected one JSON object "
                                f"per line") from None
        if not isinstance(record, dict):
            raise DriveMRPError(f"{path}:{number}: expected a JSON object, got {type(record).__name__}")
        yield number, record
