"""``drivemrp experiment compare``: the paper's Tables 1 / 3 from prediction files — several models, each
zero-shot and fine-tuned, scored by ``drivemrp eval`` on the same split and written in the paper's layout
(``comparison.md``, ``comparison.json``, with eval's full report beside them)."""

from __future__ import annotations

import json
import re
from pathlib import Path

from drivemrp.atomic_io import atomic_write_text
from drivemrp.errors import DriveMRPError
from drivemrp.eval.paper_tables import PAPER_ROWS, PAPER_SOURCE, markdown_table, metric_row

SETTINGS = ("zero-shot", "fine-tuned")
_ENTRY = re.compile(r"^(?P<model>[^=]+?):(?P<setting>zero-shot|fine-tuned)=(?P<path>.+)$")


def parse_entry(text: str) -> tuple[str, str, Path]:
    """``MODEL:SETTING=PATH`` -> ``(model, setting, path)``."""
    match = _ENTRY.match(text)
    if not match:
        raise DriveMRPError(f"--pred {text!r}: expected MODEL:SETTING=PATH with SETTING one of "
                            f"{', '.join(SETTINGS)} (e.g. Qwen2.5-VL-7B:zero-shot=runs/preds/qwen7b.jsonl)")
    path = Path(match["path"])
    if not path.is_file():
        raise DriveMRPError(f"--pred {text!r}: {path} not found")
    return match["model"].strip(), match["setting"], path


def run_comparison(entries: list[str], data_dir: Path, split: str, out_dir: Path, *, use_bertscore: bool = True,
                   quote_paper: bool = True) -> dict:
    from drivemrp.eval.report import evaluate

    parsed = [parse_entry(e) for e in entries]
    if not parsed:
        raise DriveMRPError("--pred: give at least one MODEL:SETTING=PATH")
    seen = set()
    for model, setting, _ in parsed:
        if (model, setting) in seen:
            raise DriveMRPError(f"--pred: {model} {setting} given twice")
        seen.add((model, setting))
    report = evaluate([p for _, _, p in parsed], data_dir, split, out_dir / "report", use_bertscore=use_bertscore)
    scores = list(report["methods"].values())
    # Rows grouped by model (in the order first named), zero-shot before fine-tuned, as the paper lists them.
    order = list(dict.fromkeys(model for model, _, _ in parsed))
    ranked = sorted(range(len(parsed)), key=lambda i: (order.index(parsed[i][0]), SETTINGS.index(parsed[i][1])))
    rows = [metric_row(f"{parsed[i][0]}, {parsed[i][1]}", scores[i]) for i in ranked]
    quoted = [PAPER_ROWS["zero-shot"], PAPER_ROWS["fine-tuned"]] if quote_paper else []
    table = markdown_table(rows, first_column="model", quoted=quoted)
    problems = {f"{parsed[i][0]}, {parsed[i][1]}": scores[i]["problems"] for i in ranked if scores[i]["problems"]}
    text = (f"# Zero-shot and fine-tuned models (the paper's Tables 1 / 3 layout)\n\nSplit `{split}` of "
            f"`{data_dir}`, {report['num_samples']} samples; every model scored on all of them (a missing answer "
            f"counts as wrong). Percent.\n\n{table}"
            + (f"\nQuoted rows: {PAPER_SOURCE} (its own data, a 7B model; cells the text does not state are "
               f"empty).\n" if quoted else "")
            + "".join(f"\n- {name}: {'; '.join(items)}" for name, items in problems.items()) + "\n")
    result = {"split": split, "data": str(data_dir), "num_samples": report["num_samples"], "rows": rows,
              "quoted": {"source": PAPER_SOURCE, "rows": quoted}, "problems": problems}
    atomic_write_text(out_dir / "comparison.md", text)
    atomic_write_text(out_dir / "comparison.json", json.dumps(result, indent=1))
    return result
