import json
import re

import numpy as np
import pytest

from drivemrp.cli import main
from drivemrp.eval.baselines import baseline_predictions, write_predictions
from drivemrp.eval.report import evaluate
from drivemrp.eval.risk_metrics import risk_metrics
from drivemrp.eval.synthetic_split import caption_for, write_synthetic_split
from drivemrp.eval.text_metrics import bertscore_f1, rouge_f1
from drivemrp.risk_labels import LABELS_IN_ORDER
from tests.image_checks import assert_drawn_png


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_risk_metrics_equal_scikit_learn_on_random_labels(seed):
    from sklearn.metrics import accuracy_score, f1_score, precision_recall_fscore_support, recall_score

    rng = np.random.default_rng(seed)
    true = [LABELS_IN_ORDER[i] for i in rng.integers(0, 5, 400)]
    predicted = [LABELS_IN_ORDER[i] if i < 5 else None for i in rng.integers(0, 6, 400)]
    as_str = [p if p is not None else "unparsed" for p in predicted]
    ours = risk_metrics(true, predicted)
    labels = list(LABELS_IN_ORDER)
    assert ours["accuracy"] == pytest.approx(100 * accuracy_score(true, as_str))
    assert ours["macro_recall"] == pytest.approx(100 * recall_score(true, as_str, labels=labels, average="macro",
                                                                    zero_division=0))
    assert ours["macro_f1"] == pytest.approx(100 * f1_score(true, as_str, labels=labels, average="macro",
                                                            zero_division=0))
    precision, recall, f1, support = precision_recall_fscore_support(true, as_str, labels=labels, average=None,
                                                                   zero_division=0)
    for i, label in enumerate(labels):
        assert ours["per_class"][label]["precision"] == pytest.approx(100 * precision[i])
        assert ours["per_class"][label]["recall"] == pytest.approx(100 * recall[i])
        assert ours["per_class"][label]["f1"] == pytest.approx(100 * f1[i])
        assert ours["per_class"][label]["support"] == support[i]
    assert ours["unparsed"] == sum(p is None for p in predicted)


def test_rouge_equals_rouge_score_called_directly():
    from rouge_score.rouge_scorer import RougeScorer

    predictions = ["the ego brakes hard behind the truck", "a pedestrian crosses", ""]
    references = ["the ego vehicle is braking hard behind a truck", "pedestrians crossing the road", "no risk"]
    ours = rouge_f1(predictions, references)
    scorer = RougeScorer(["rouge1", "rouge2", "rougeL"], use_stemmer=True)
    for i, (p, r) in enumerate(zip(predictions, references)):
        direct = scorer.score(r, p)
        for name in ("rouge1", "rouge2", "rougeL"):
            assert ours[name][i] == pytest.approx(direct[name].fmeasure)


def _lcs(a: list[str], b: list[str]) -> int:
    table = [[0] * (len(b) + 1) for _ in range(len(a) + 1)]
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            table[i + 1][j + 1] = table[i][j] + 1 if x == y else max(table[i][j + 1], table[i + 1][j])
    return table[-1][-1]


def test_rouge_l_is_the_whole_text_lcs_not_the_summary_level_one():
    """ROUGE-L over three-line captions, against an LCS written here (not the library): with the sections in
    another order the whole-text LCS covers one section, where ROUGE-Lsum would match all three."""
    reference = "#Scene description: wet road ahead\n#Trajectory analysis: slows from ten\n#Trajectory risk: no risk"
    prediction = "#Trajectory risk: no risk\n#Scene description: wet road ahead\n#Trajectory analysis: slows from ten"
    tokens = lambda text: re.sub(r"[^a-z0-9]+", " ", text.lower()).split()   # rouge-score's tokenizer, no stem change
    lcs = _lcs(tokens(prediction), tokens(reference))
    expected = 2 * lcs / (len(tokens(prediction)) + len(tokens(reference)))
    ours = rouge_f1([prediction], [reference])["rougeL"][0]
    assert ours == pytest.approx(expected, abs=1e-9)
    assert ours < 0.8          # the summary-level score of these two is 1.0


def test_bertscore_identical_is_one_and_empty_is_zero():
    scores = bertscore_f1(["the ego keeps its lane", "", "   "], ["the ego keeps its lane", "reference", "ref"])
    assert scores[0] == pytest.approx(1.0, abs=1e-4)
    assert scores[1] == 0.0 and scores[2] == 0.0
    different = bertscore_f1(["a truck overtakes on the left"], ["the ego brakes hard at the crosswalk"])
    assert 0.0 < different[0] < 0.95


def _bertscore_by_definition(candidate: str, reference: str, model_path: str, layer: int) -> float:
    """BERTScore F1 as Zhang et al. define it, from the model's own hidden states (transformers, not
    bert-score): greedy cosine matching of the tokens' layer-``layer`` embeddings, [CLS] / [SEP] left out,
    no idf, no rescaling."""
    import torch
    from transformers import AutoModel, AutoTokenizer

    tokenizer = AutoTokenizer.from_pretrained(model_path)
    model = AutoModel.from_pretrained(model_path).eval()

    def embed(text):
        batch = tokenizer(text, return_tensors="pt")
        with torch.no_grad():
            hidden = model(**batch, output_hidden_states=True).hidden_states[layer][0, 1:-1]
        return torch.nn.functional.normalize(hidden, dim=-1)

    c, r = embed(candidate), embed(reference)
    similarity = c @ r.T
    precision, recall = similarity.max(1).values.mean(), similarity.max(0).values.mean()
    return float(2 * precision * recall / (precision + recall))


def test_bertscore_equals_its_definition_on_the_default_model():
    from drivemrp.eval.text_metrics import DEFAULT_BERTSCORE_LAYERS, default_bertscore_model

    pairs = [("the ego brakes hard behind the truck", "the ego vehicle is braking hard behind a truck"),
             ("a truck overtakes on the left", "the ego brakes hard at the crosswalk")]
    ours = bertscore_f1([c for c, _ in pairs], [r for _, r in pairs])
    assert DEFAULT_BERTSCORE_LAYERS == 6          # all-MiniLM-L6-v2's last layer
    for score, (candidate, reference) in zip(ours, pairs):
        assert score == pytest.approx(_bertscore_by_definition(candidate, reference, default_bertscore_model(), 6),
                                      abs=1e-4)
    assert ours[0] > ours[1]


def test_several_methods_scored_in_one_call_equal_each_method_scored_alone():
    """evaluate embeds each reference once for all methods; every pair's score stays the one a call of its own
    gives, wherever the method's texts are empty, repeated or shared with another method."""
    from drivemrp.eval.text_metrics import bertscore_f1_of_methods

    references = ["the ego brakes hard behind the truck", "a cyclist crosses ahead", "the lane ends at the ramp"]
    methods = [["the ego brakes behind a truck", "", "the ramp lane ends"],
               ["risk: no risk"] * 3,
               ["a cyclist crosses ahead", "a cyclist crosses ahead", "   "]]
    together = bertscore_f1_of_methods(methods, references)
    for predictions, joint in zip(methods, together):
        assert joint == pytest.approx(bertscore_f1(predictions, references), abs=1e-5)
    assert together[0][1] == 0.0 and together[2][2] == 0.0
    assert together[2][1] == pytest.approx(1.0, abs=1e-5)   # a prediction equal to its reference


def test_risk_metrics_on_one_sample_and_on_none():
    one = risk_metrics(["collision"], ["collision"])
    assert one["accuracy"] == 100.0
    assert one["macro_recall"] == pytest.approx(20.0) and one["macro_f1"] == pytest.approx(20.0)  # 1 of 5 labels
    assert one["per_class"]["collision"] == {"precision": 100.0, "recall": 100.0, "f1": 100.0, "support": 1}
    # A label never predicted and never true: 0 everywhere (scikit-learn's zero_division=0), not NaN.
    assert one["per_class"]["no_risk"] == {"precision": 0.0, "recall": 0.0, "f1": 0.0, "support": 0}
    empty = risk_metrics([], [])
    assert empty["accuracy"] == 0.0 and empty["macro_f1"] == 0.0 and empty["unparsed"] == 0
    mixed = risk_metrics(["collision", "no_risk", "no_risk"], [None, "collision", "no_risk"])
    assert mixed["unparsed"] == 1 and mixed["per_class"]["collision"]["precision"] == 0.0
    assert mixed["confusion"]["columns_predicted"][-1] == "unparsed"
    assert mixed["confusion"]["matrix"][LABELS_IN_ORDER.index("collision")] == [0, 0, 0, 0, 0, 1]
    assert mixed["accuracy"] == pytest.approx(100 / 3)


@pytest.fixture
def dataset(tmp_path):
    write_synthetic_split(tmp_path / "data", "test", 25, seed=3)
    write_synthetic_split(tmp_path / "data", "train", 12, seed=4)
    return tmp_path / "data"


def test_report_compares_methods_and_lists_problems(dataset, tmp_path):
    rules = tmp_path / "rules.jsonl"
    write_predictions(baseline_predictions("rules", dataset, "test"), rules)
    records = baseline_predictions("random", dataset, "test", seed=1)
    lines = [json.dumps(r) for r in records[:20]]          # 5 samples missing
    lines.append(json.dumps({"id": "not-in-split", "text": "#Trajectory risk: safe"}))
    lines.append(json.dumps(records[0]))                  # duplicate
    lines.append('{"id": "broken", "text": ')             # malformed line
    lines.append(json.dumps({"id": records[1]["id"] + "x", "text": ""}))
    noisy = tmp_path / "noisy.jsonl"
    noisy.write_bytes(("\n".join(lines) + "\n").encode() + b'{"id": "latin", "text": "caf\xe9"}\n')
    report = evaluate([rules, noisy], dataset, "test", tmp_path / "report")
    assert report["methods"]["rules"]["accuracy"] == 100.0
    assert report["methods"]["rules"]["macro_f1"] == 100.0
    problems = " | ".join(report["methods"]["noisy"]["problems"])
    for fragment in ("noisy.jsonl:22: duplicate id", "noisy.jsonl:23: malformed JSON", "noisy.jsonl:25: not UTF-8",
                     "ids not in split", "5 samples of split 'test' have no prediction", "empty text"):
        assert fragment in problems, problems
    markdown = (tmp_path / "report" / "report.md").read_text()
    table = [line for line in markdown.splitlines() if line.startswith("| ") and "ROUGE-1" not in line
             and not line.startswith("| label") and "|---" not in line and line.split("|")[1].strip()
             in ("rules", "noisy")]
    assert [row.split("|")[1].strip() for row in table] == ["rules", "noisy"]
    for name in ("confusion_rules.png", "confusion_noisy.png", "per_class_f1.png"):
        assert_drawn_png(tmp_path / "report" / name)
    assert json.loads((tmp_path / "report" / "report.json").read_text())["bertscore_model"]


def test_the_report_counts_degenerate_answers_per_method(dataset, tmp_path):
    records = baseline_predictions("rules", dataset, "test")
    looping = [dict(r, text="#Scene description: " + "The ego's 1. " * 4 + "\n" + r["text"])
               if k % 5 == 0 else r for k, r in enumerate(records)]
    write_predictions(looping, tmp_path / "looping.jsonl")
    write_predictions(records, tmp_path / "clean.jsonl")
    report = evaluate([tmp_path / "looping.jsonl", tmp_path / "clean.jsonl"], dataset, "test", tmp_path / "r",
                      use_bertscore=False)
    assert report["methods"]["looping"]["degenerate_answers"] == len(range(0, len(records), 5))
    assert report["methods"]["clean"]["degenerate_answers"] == 0
    assert "Degenerate answers (one sentence written 3 or more times): 5" in (tmp_path / "r" / "report.md").read_text()


def test_the_report_counts_answers_predict_cut_at_a_repeat(dataset, tmp_path):
    records = baseline_predictions("rules", dataset, "test")
    marked = [dict(r, cut_at_repeat=k < 3) for k, r in enumerate(records)]
    marked.append(dict(records[0], id="not-in-the-split", cut_at_repeat=True))   # counted only within the split
    write_predictions(marked, tmp_path / "cut.jsonl")
    write_predictions(records, tmp_path / "plain.jsonl")
    report = evaluate([tmp_path / "cut.jsonl", tmp_path / "plain.jsonl"], dataset, "test", tmp_path / "r",
                      use_bertscore=False)
    assert report["methods"]["cut"]["cut_at_repeat"] == 3 and report["methods"]["plain"]["cut_at_repeat"] == 0
    markdown = (tmp_path / "r" / "report.md").read_text()
    assert markdown.count("cut where they began repeating a sentence (predict --cut-repeats): 3") == 1


def test_majority_and_random_baselines(dataset):
    majority = baseline_predictions("majority", dataset, "test")
    assert len({r["text"] for r in majority}) == 1
    first = baseline_predictions("random", dataset, "test", seed=5)
    again = baseline_predictions("random", dataset, "test", seed=5)
    other = baseline_predictions("random", dataset, "test", seed=6)
    assert first == again and first != other


def test_cli_baseline_then_eval(dataset, tmp_path, capsys):
    preds = tmp_path / "majority.jsonl"
    assert main(["baseline", "majority", "--data", str(dataset), "--out", str(preds)]) == 0
    assert main(["eval", "--pred", str(preds), "--data", str(dataset), "--out", str(tmp_path / "r"),
                 "--no-bertscore"]) == 0
    out = capsys.readouterr().out
    assert "majority: ROUGE-1" in out and "BERTScore -" in out
    assert main(["eval", "--pred", str(tmp_path / "absent.jsonl"), "--data", str(dataset),
                 "--out", str(tmp_path / "r")]) == 2
    assert main(["eval", "--pred", str(preds), "--data", str(tmp_path / "nodata"), "--out", str(tmp_path / "r")]) == 2


def test_caption_templates_parse_to_their_label():
    from drivemrp.label_parser import parse_risk_label

    rng = np.random.default_rng(0)
    for label in LABELS_IN_ORDER:
        assert parse_risk_label(caption_for(label, rng)) == label


def test_the_eval_side_never_imports_jax():
    import subprocess
    import sys

    code = ("import sys; import drivemrp.eval.report, drivemrp.eval.baselines; "
            "print('jax' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.stdout.strip() == "False", result.stderr
