"""``drivemrp bench facts``: the fact score on a dataset's own reference captions, as written and reworded.

What it measures, on up to ``--num`` samples of a dataset written by ``synth``:

- the references scored against their own records: fact precision and recall must both be 1.0 (every claim a
  template writes is read, placed and true);
- one number changed per reference (a random number of its text, made clearly wrong): the share of references
  that lose exactly one true claim and make as many claims as before;
- with ``--rewrite-url``, the references reworded through that OpenAI-compatible endpoint (an LLM, or
  ``scripts/rewording_server.py``), scored the same way: how well the reader follows free wording;
- throughput: answers fact-scored per second, against ROUGE on the same pairs (the baseline in the same run).
"""

from __future__ import annotations

import random
import re
import tempfile
import time

from drivemrp.errors import DriveMRPError
from drivemrp.eval.dataset_split import ReferenceSample, read_split
from drivemrp.fact_score import aggregate, score_answer
from drivemrp.eval.text_metrics import rouge_f1
from drivemrp.machine import describe_machine, print_bench_report

_NUMBER = re.compile(r"(?<![\w.])\d+(?:\.\d+)?(?![\w.]*\d)")


def _samples(data_dir, splits: list[str], num: int) -> list[ReferenceSample]:
    samples: list[ReferenceSample] = []
    for split in splits:
        try:
            samples += read_split(data_dir, split)
        except DriveMRPError:
            continue
    samples = [s for s in samples if s.record.get("caption_source", "template") == "template"
               and "scene_facts" in s.record]
    if not samples:
        raise DriveMRPError(f"{data_dir}: no samples with template captions and scene_facts in splits {splits} "
                            "(write the dataset with this version's synth)")
    return samples[:num]


def one_number_changed(caption: str, rng: random.Random) -> str | None:
    """``caption`` with one of its numbers (drawn by ``rng``) made clearly wrong, its decimals kept."""
    numbers = list(_NUMBER.finditer(caption))
    if not numbers:
        return None
    m = rng.choice(numbers)
    decimals = len(m.group(0).split(".")[1]) if "." in m.group(0) else 0
    wrong = float(m.group(0)) * 1.6 + 9.0
    return caption[: m.start()] + f"{wrong:.{decimals}f}" + caption[m.end():]


def _changed_share(samples: list[ReferenceSample], seed: int) -> tuple[float, int]:
    rng = random.Random(seed)
    exact = tried = 0
    for s in samples:
        changed = one_number_changed(s.caption, rng)
        if changed is None:
            continue
        before, after = score_answer(s.caption, s.caption, s.record), score_answer(changed, s.caption, s.record)
        tried += 1
        exact += after.made == before.made and after.true == before.true - 1
    return (exact / tried if tried else 1.0), tried


def _reworded(samples: list[ReferenceSample], url: str) -> tuple[dict, int]:
    from drivemrp.render.caption_llm import CaptionRewriter
    from drivemrp.render.synth_config import CaptionLlmConfig

    with tempfile.TemporaryDirectory(prefix="drivemrp-bench-facts-") as cache:
        rewriter = CaptionRewriter(CaptionLlmConfig(url=url, retries=1, timeout_s=30.0), cache)
        scores, fallbacks = [], 0
        for s in samples:
            text, source = rewriter.rewrite(s.sample_id, s.caption, s.label)
            fallbacks += source == "template-fallback"
            scores.append(score_answer(text, s.caption, s.record))
    return aggregate(scores), fallbacks


def run_fact_bench(data_dir, *, splits: list[str], num: int, rewrite_url: str | None, seed: int,
                   as_json: bool) -> int:
    samples = _samples(data_dir, splits, num)
    captions = [s.caption for s in samples]
    start = time.perf_counter()
    scores = [score_answer(s.caption, s.caption, s.record) for s in samples]
    fact_s = time.perf_counter() - start
    start = time.perf_counter()
    rouge_f1(captions, captions)
    rouge_s = time.perf_counter() - start
    references = aggregate(scores)
    share, tried = _changed_share(samples, seed)
    result = {"benchmark": "facts", "machine": describe_machine(), "num_samples": len(samples),
              "reference_fact_precision": references["fact_precision"],
              "reference_fact_recall": references["fact_recall"], "reference_claims": references["fact_claims"],
              "reference_unplaced": references["fact_unplaced"],
              "one_number_changed_loses_exactly_one_claim": share, "one_number_changed_tried": tried,
              "answers_per_s": round(len(samples) / fact_s, 1), "rouge_answers_per_s": round(len(samples) / rouge_s, 1),
              "reworded": None}
    lines = [f"{len(samples)} reference captions: fact precision {references['fact_precision']:.4f}, "
             f"recall {references['fact_recall']:.4f} ({references['fact_claims']} claims, "
             f"{references['fact_unplaced']} unplaced)",
             f"one number changed: {share:.1%} of {tried} references lose exactly that claim",
             f"throughput: {result['answers_per_s']:.0f} answers/s fact-scored vs ROUGE {result['rouge_answers_per_s']:.0f}"
             f" answers/s on the same pairs ({result['answers_per_s'] / result['rouge_answers_per_s']:.2f}x)"]
    if rewrite_url:
        reworded, fallbacks = _reworded(samples, rewrite_url)
        result["reworded"] = {"url": rewrite_url, "fact_precision": reworded["fact_precision"],
                              "fact_recall": reworded["fact_recall"], "claims": reworded["fact_claims"],
                              "unplaced": reworded["fact_unplaced"], "template_fallbacks": fallbacks,
                              "by_kind": {k: [v["precision"], v["recall"]] for k, v in reworded["fact_by_kind"].items()}}
        lines.append(f"reworded through {rewrite_url}: fact precision {reworded['fact_precision']:.4f}, recall "
                     f"{reworded['fact_recall']:.4f} ({reworded['fact_claims']} claims, {reworded['fact_unplaced']} "
                     f"unplaced; {fallbacks} kept the template)")
    return print_bench_report(result, lines, as_json=as_json)
