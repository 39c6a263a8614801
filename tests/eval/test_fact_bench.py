"""The fact score through the commands: ``bench facts`` on a synthesized dataset, its references reworded by the
local rewording server (an OpenAI-compatible endpoint), and ``eval``'s report keys and table columns."""

import importlib.util
import json
import re
import threading
from pathlib import Path

import pytest

from drivemrp.cli import main
from drivemrp.eval.dataset_split import read_split

REPO = Path(__file__).resolve().parents[2]


def _rewording_module():
    spec = importlib.util.spec_from_file_location("rewording_server", REPO / "scripts" / "rewording_server.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def rewording_url():
    server = _rewording_module().serve(0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_port}/v1"
    server.shutdown()


def _json_line(out: str) -> dict:
    return json.loads([line for line in out.splitlines() if line.startswith("{")][-1])


def test_bench_facts_scores_the_references_and_their_rewordings(dataset_dir, rewording_url, capsys):
    assert main(["bench", "facts", "--data", str(dataset_dir), "--rewrite-url", rewording_url, "--json"]) == 0
    result = _json_line(capsys.readouterr().out)
    assert result["num_samples"] == 40
    assert result["reference_fact_precision"] == 1.0 and result["reference_fact_recall"] == 1.0
    assert result["reference_unplaced"] == 0
    assert result["one_number_changed_loses_exactly_one_claim"] == 1.0 and result["one_number_changed_tried"] == 40
    reworded = result["reworded"]
    assert reworded["template_fallbacks"] == 0
    assert reworded["fact_precision"] >= 0.95 and reworded["fact_recall"] >= 0.95


def test_the_rewording_server_rewords_and_keeps_the_sections(dataset_dir):
    reword = _rewording_module().reword
    captions = [s.caption for split in ("train", "test") for s in read_split(dataset_dir, split)]
    reworded = [reword(c) for c in captions]
    assert sum(a.strip() != b.strip() for a, b in zip(captions, reworded)) > len(captions) // 2
    for text in reworded:
        assert [line.split(":")[0] for line in text.strip().splitlines()] == [
            "#Scene description", "#Trajectory analysis", "#Trajectory risk"]
    assert reword(captions[0]) == reword(captions[0])


def test_eval_reports_fact_precision_and_recall_per_method(dataset_dir, tmp_path, capsys):
    samples = read_split(dataset_dir, "test")
    own = tmp_path / "references.jsonl"
    own.write_text("".join(json.dumps({"id": s.sample_id, "text": s.caption}) + "\n" for s in samples))
    wrong = tmp_path / "wrong_numbers.jsonl"
    speeds = re.compile(r"(\d+\.\d)( to [\d.]+)? m/s(?!²)")  # every speed 5 m/s too high, the rest kept
    wrong.write_text("".join(json.dumps({"id": s.sample_id, "text": speeds.sub(
        lambda m: f"{float(m.group(1)) + 5:.1f}{m.group(2) or ''} m/s", s.caption)}) + "\n" for s in samples))
    out = tmp_path / "report"
    assert main(["eval", "--pred", str(own), "--pred", str(wrong), "--data", str(dataset_dir), "--split", "test",
                 "--out", str(out), "--no-bertscore"]) == 0
    report = json.loads((out / "report.json").read_text())
    methods = report["methods"]
    assert methods["references"]["fact_precision"] == 1.0 and methods["references"]["fact_recall"] == 1.0
    assert 0.0 < methods["wrong_numbers"]["fact_precision"] < 0.95
    assert methods["wrong_numbers"]["fact_recall"] < 1.0
    assert methods["references"]["per_sample"][0]["fact_precision"] == 1.0
    kinds = methods["wrong_numbers"]["fact_by_kind"]
    assert kinds["ego_speed"]["precision"] == 0.0 and kinds["braking"]["precision"] == 1.0
    markdown = (out / "report.md").read_text()
    assert "| Fact precision | Fact recall |" in markdown and "| 100.00 | 100.00 |" in markdown
    assert "Fact score by claim kind" in markdown
    assert "fact precision / recall 1.000 1.000" in capsys.readouterr().out
