"""Read a predictions JSONL (``{"id": ..., "text": ...}`` per line), collecting every problem instead
of stopping at the first: a malformed or non-UTF-8 line (with its number), a missing field, a
duplicate id (the first one counts), an empty text, an id that is not in the split."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from drivemrp.errors import DriveMRPError


@dataclasses.dataclass
class Predictions:
    path: Path
    texts: dict[str, str]
    model: str | None
    problems: list[str]
    cut_at_repeat: set[str] = dataclasses.field(default_factory=set)   # ids predict --cut-repeats cut


def read_predictions(path: str | Path) -> Predictions:
    path = Path(path)
    try:
        raw_lines = path.read_bytes().split(b"\n")
    except FileNotFoundError:
        raise DriveMRPError(f"{path}: predictions file not found") from None
    except OSError as exc:
        raise DriveMRPError(f"{path}: cannot read ({exc.strerror or exc})") from None
    texts: dict[str, str] = {}
    problems: list[str] = []
    cut: set[str] = set()
    model = None
    for number, raw in enumerate(raw_lines, start=1):
        if not raw.strip():
            continue
        try:
            line = raw.decode("utf-8")
        except UnicodeDecodeError:
            problems.append(f"{path.name}:{number}: not UTF-8; line skipped")
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as exc:
            problems.append(f"{path.name}:{number}: malformed JSON ({exc.msg}); line skipped")
            continue
        if not isinstance(record, dict) or "id" not in record or "text" not in record:
            problems.append(f"{path.name}:{number}: expected an object with 'id' and 'text'; line skipped")
            continue
        sample_id, text = str(record["id"]), record["text"]
        if not isinstance(text, str):
            problems.append(f"{path.name}:{number}: 'text' of '{sample_id}' is not a string; counted as empty")
            text = ""
        if sample_id in texts:
            problems.append(f"{path.name}:{number}: duplicate id '{sample_id}'; the first one counts")
            continue
        if not text.strip():
            problems.append(f"{path.name}:{number}: empty text for '{sample_id}'")
        texts[sample_id] = text
        if record.get("cut_at_repeat") is True:
            cut.add(sample_id)
        model = model or record.get("model")
    return Predictions(path=path, texts=texts, model=model, problems=problems, cut_at_repeat=cut)
