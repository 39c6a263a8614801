"""report.md renders ids, model names and problems from prediction files as text, never as links or images."""

from __future__ import annotations

import json
import re

from drivemrp.eval.report import _md_code, _md_link, _md_text, evaluate
from drivemrp.eval.synthetic_split import write_synthetic_split


def test_markdown_helpers_neutralise_crafted_text():
    assert "](" not in _md_text("![x](http://evil.example/a.png)").replace("\\]\\(", "")
    assert _md_text("a_b") == "a\\_b"
    assert _md_code("a`b") == "`` a`b ``"
    assert _md_link("my dir/confusion_x.png") == "<my dir/confusion_x.png>"


def test_a_crafted_prediction_id_does_not_become_an_image(tmp_path):
    rows = write_synthetic_split(tmp_path / "data", "test", 5)
    crafted = "![pwn](http://evil.example/t.png)"
    preds = tmp_path / "preds.jsonl"
    lines = [json.dumps({"id": sid, "text": "#Trajectory risk: no risk", "model": crafted}) for sid, _ in rows]
    lines.append(json.dumps({"id": crafted, "text": "#Trajectory risk: collision"}))
    preds.write_text("\n".join(lines) + "\n")
    evaluate([preds], tmp_path / "data", "test", tmp_path / "my report", use_bertscore=False)
    text = (tmp_path / "my report" / "report.md").read_text()
    outside_code = re.sub(r"(`+).*?\1", "", text)  # code spans render literally
    assert "](http://evil" not in outside_code and "![pwn]" not in outside_code
    assert "evil.example" in text  # shown, as literal text
