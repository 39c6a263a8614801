"""``drivemrp bench eval``: every metric for N samples, against the unbatched BERTScore baseline.

Target (issue 7): 2,000 samples in <= 60 s on 2 cores, BERTScore batched with the model loaded once.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from drivemrp.dataset_format import CAPTION_FILE
from drivemrp.eval.baselines import write_predictions
from drivemrp.eval.report import evaluate
from drivemrp.eval.synthetic_split import caption_for, write_synthetic_split
from drivemrp.eval.text_metrics import bertscore_f1
from drivemrp.machine import describe_machine, print_bench_report


def run_eval_bench(*, num_samples: int, as_json: bool) -> int:
    import torch

    torch.set_num_threads(max(1, (describe_machine()["cores"] or 1)))
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory(prefix="drivemrp-bench-eval-") as folder:
        rows = write_synthetic_split(folder, "test", num_samples, seed=1)
        records = [{"id": sid, "text": caption_for(label if rng.random() < 0.7 else "no_risk", rng)}
                   for sid, label in rows]
        write_predictions(records, Path(folder) / "preds.jsonl")
        bertscore_f1(["warm up"], ["warm up"])  # load the model once, outside the timing
        start = time.perf_counter()
        report = evaluate([Path(folder) / "preds.jsonl"], folder, "test", Path(folder) / "report")
        seconds = time.perf_counter() - start
        subset = records[:50]
        texts = [r["text"] for r in subset]
        refs = [(Path(folder) / "test" / r["id"] / CAPTION_FILE).read_text() for r in subset]
        start = time.perf_counter()
        for prediction, reference in zip(texts, refs):
            bertscore_f1([prediction], [reference], batch_size=1)
        unbatched_per_sample = (time.perf_counter() - start) / len(subset)
        start = time.perf_counter()
        bertscore_f1(texts, refs)
        batched_per_sample = (time.perf_counter() - start) / len(subset)
    machine = describe_machine()
    result = {"benchmark": "eval", "machine": machine, "num_samples": num_samples, "seconds": round(seconds, 2),
              "samples_per_s": round(num_samples / seconds, 1), "target_seconds_for_2000": 60.0,
              "projected_seconds_for_2000": round(seconds * 2000 / num_samples, 1),
              "bertscore_unbatched_ms_per_sample": round(1000 * unbatched_per_sample, 2),
              "bertscore_batched_ms_per_sample": round(1000 * batched_per_sample, 2),
              "speedup_batched_bertscore": round(unbatched_per_sample / batched_per_sample, 1),
              "accuracy": round(report["methods"]["preds"]["accuracy"], 2)}
    return print_bench_report(result, [
        f"every metric (ROUGE, BERTScore, risk), report and plots for {num_samples} samples: {seconds:.1f} s "
        f"({result['samples_per_s']:.0f} samples/s; target: 2,000 in 60 s)",
        f"BERTScore per sample: batched {result['bertscore_batched_ms_per_sample']} ms vs one at a time "
        f"{result['bertscore_unbatched_ms_per_sample']} ms ({result['speedup_batched_bertscore']}x)"], as_json=as_json)
