"""A view of a dataset folder whose split holds only some of its samples, for scoring methods on the same
samples when they predicted a part of the split (``--max-test-samples``)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path


def split_view(data_dir: Path, split: str, ids: set[str], folder: Path) -> Path:
    """``folder`` made a view of ``data_dir`` whose ``split`` file lists only ``ids`` (the sample folders, the
    metadata and the train split symlinked: the majority baseline reads the train labels)."""
    from drivemrp.dataset_format import iter_jsonl_records, split_index_path

    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    lines = []
    for _, record in iter_jsonl_records(split_index_path(data_dir, split)):
        if record["id"] in ids:
            lines.append(json.dumps(record))
    (folder / f"{split}.jsonl").write_text("".join(line + "\n" for line in lines), encoding="utf-8")
    (folder / split).symlink_to((data_dir / split).resolve(), target_is_directory=True)
    for name in ("metadata.json",) + (("train.jsonl", "train") if split != "train" else ()):
        source = data_dir / name
        if source.exists():
            (folder / name).symlink_to(source.resolve(), target_is_directory=source.is_dir())
    return folder
