"""``drivemrp experiment generalization``: does a model trained on procedural scenes transfer to real ones?

The paper's zero-shot real-world experiment on public data, and the false-alarm rate on expert driving.

1. **In domain**: the tiny Qwen trained on a procedural dataset for a CPU budget, its own test split predicted
   and scored (``bench learnability``'s run, in ``OUT/in_domain/``; the dataset made there or ``--data``).
2. **Real scenes**: each ``--real`` folder exported by what it holds (``*.xml``: CommonRoad, every recorded car
   in turn as the ego; Argoverse 2 log or scenario folders: AV2; nuPlan log DBs ``*.db`` with their maps in
   ``<folder>/maps`` or ``$NUPLAN_MAPS_ROOT``) into ``OUT/real/<name>/scenes``, one anchor every
   ``--anchor-every-s`` (the shared recordings are seconds long). Scenes without a camera get the standard front
   camera and the synthetic front view (``front_view.virtual_camera``), as procedural scenes have; a nuPlan scene
   whose photo is absent gets the synthetic view through its own camera.
3. **A real-scene test set** per folder (``OUT/real/<name>/risk``): ``synth`` on its scenes, every sample in the
   test split, the five labels balanced where the scenes allow; ``--real-samples`` in all, shared by the
   folders in proportion to their scenes.
4. **Expert drives** per folder (``OUT/real/<name>/expert``): each scene's logged drive scored as driven
   (``synth`` with ``dataset.logged_only``). The drives the rules find no risk in are the expert set: a risky
   answer there is a false alarm. Those the rules find risky are counted and left out of the rate.
5. The **base model** (the tiny model before training) and the **fine-tuned** one predict every set
   (``OUT/preds/<model>/<set>.jsonl``), scored by ``drivemrp eval`` (``OUT/reports/<model>/<set>/``).
6. ``OUT/generalization.md`` in the layout of the paper's real-world table (rows: models; per set accuracy,
   macro recall, macro F1, ROUGE-L; the in-domain split beside them, so the transfer gap is one number; the
   false-alarm rate on expert drives) and ``OUT/generalization.json``.

Resumable: a finished training (same budget, data and seed) is kept, exports keep their finished files, datasets
made with the same settings are kept, predictions go on where they stopped.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

from drivemrp.atomic_io import atomic_write_text
from drivemrp.errors import DriveMRPError
from drivemrp.machine import describe_machine
from drivemrp.risk_labels import LABELS_IN_ORDER

MODELS = ("base", "fine-tuned")
MODEL_TITLES = {"base": "base model (the tiny Qwen before training)", "fine-tuned": "fine-tuned on procedural scenes"}
METRICS = ("accuracy", "macro_recall", "macro_f1", "rougeL")
METRIC_TITLES = {"accuracy": "Acc", "macro_recall": "Recall", "macro_f1": "F1", "rougeL": "ROUGE-L"}
NO_RISK = LABELS_IN_ORDER[0]
# The shared CommonRoad recordings are 4-6 s long, so a car gives one or two anchors a second apart; at one a
# second the four files and four AV2 logs cannot fill 1,000 samples with the labels balanced.
DEFAULT_ANCHOR_EVERY_S = 0.5


def real_kind(folder: Path) -> str:
    """``commonroad``, ``av2`` or ``nuplan`` by what ``folder`` holds; DriveMRPError naming what was expected."""
    if not folder.is_dir():
        raise DriveMRPError(f"--real {folder}: no such folder")
    if next(folder.rglob("*.xml"), None) is not None:
        return "commonroad"
    markers = ("city_SE3_egovehicle.feather", "annotations.feather", "annotations_with_ego.feather")
    if any(next(folder.rglob(name), None) is not None for name in markers) or \
            next(folder.rglob("scenario_*.parquet"), None) is not None:
        return "av2"
    if next(folder.rglob("*.db"), None) is not None:
        return "nuplan"
    raise DriveMRPError(f"--real {folder}: neither CommonRoad scenarios (*.xml), Argoverse 2 logs "
                        f"(city_SE3_egovehicle.feather, scenario_*.parquet) nor nuPlan log DBs (*.db)")


def nuplan_maps_root(folder: Path) -> Path:
    """A nuPlan --real folder's maps: ``<folder>/maps``, else ``$NUPLAN_MAPS_ROOT``."""
    if (folder / "maps").is_dir():
        return folder / "maps"
    if os.environ.get("NUPLAN_MAPS_ROOT"):
        return Path(os.environ["NUPLAN_MAPS_ROOT"])
    raise DriveMRPError(f"--real {folder}: nuPlan log DBs, but no maps: put them in {folder / 'maps'} or set "
                        f"NUPLAN_MAPS_ROOT")


def _export(folder: Path, kind: str, scenes_dir: Path, anchor_every_s: float, workers: int | None,
            progress: bool) -> None:
    from drivemrp.sim.sources.export_config import SceneExportConfig

    config = dataclasses.replace(SceneExportConfig(), anchor_every_s=anchor_every_s)
    if kind == "commonroad":
        from drivemrp.sim.sources.commonroad.export import export_commonroad

        export_commonroad(folder, scenes_dir, dataclasses.replace(config, commonroad_ego="all"), workers=workers,
                          progress=progress)
    elif kind == "av2":
        from drivemrp.sim.sources.av2.export import export_av2

        export_av2(folder, scenes_dir, config, workers=workers, progress=progress)
    else:
        from drivemrp.sim.sources.nuplan.export_job import export_nuplan

        export_nuplan(folder, nuplan_maps_root(folder), scenes_dir, config, workers=workers, progress=progress)


def _scene_count(scenes_dir: Path) -> int:
    from drivemrp.sim.scene.files import list_scene_files, scene_ids_of_files

    return sum(len(ids) for ids in scene_ids_of_files(list_scene_files(scenes_dir), skip_unreadable=True))


def _real_dataset(scenes_dir: Path, out: Path, *, num_samples: int, logged_only: bool, seed: int,
                  workers: int | None, progress: bool) -> Path:
    """A dataset of the scenes in ``scenes_dir``, every sample in the test split (synth resumes, and keeps, what an
    earlier run with the same settings made)."""
    from drivemrp.config import load_config
    from drivemrp.render.scene_sources import FolderSource
    from drivemrp.render.synth_config import SynthConfig
    from drivemrp.render.synth_job import run_synth

    overrides = [f"dataset.num_samples={num_samples}", "dataset.split_ratios=[0.0, 0.0, 1.0]", f"seed={seed}",
                 f"dataset.logged_only={'true' if logged_only else 'false'}", "dataset.work_units=4",
                 "dataset.missing_camera_image=synthetic", "front_view.virtual_camera=true"]
    if workers:
        overrides.append(f"workers={workers}")
    run_synth(load_config(SynthConfig, None, overrides), out, FolderSource(scenes_dir), progress=progress)
    return out


def _train(out_dir: Path, *, data: Path | None, num_samples: int, minutes: float | None, steps: int | None,
           seed: int, workers: int | None, max_test_samples: int, use_bertscore: bool, config_path: Path | None,
           overrides: list[str], progress: bool = True) -> dict:
    """The in-domain run (kept when made before with the same budget, data and seed)."""
    from drivemrp.experiments.learnability_bench import run_learnability

    folder = out_dir / "in_domain"
    fingerprint = {"data": str(data) if data else None, "num_samples": num_samples, "minutes": minutes,
                   "steps": steps, "seed": seed, "max_test_samples": max_test_samples, "overrides": list(overrides),
                   "config": str(config_path) if config_path else None}
    done = folder / "generalization_train.json"
    if done.is_file():
        kept = json.loads(done.read_text(encoding="utf-8"))
        if kept.get("fingerprint") == fingerprint:
            print(f"in-domain training: done before, kept ({folder})")
            return kept["result"]
    result = run_learnability(out_dir=folder, minutes=minutes, data=data, num_samples=num_samples,
                              arch="qwen2_5_vl", config_path=config_path, overrides=overrides, curve_points=1,
                              max_test_samples=max_test_samples, seed=seed, workers=workers,
                              use_bertscore=use_bertscore, steps=steps, progress=progress)
    atomic_write_text(done, json.dumps({"fingerprint": fingerprint, "result": result}, indent=1))
    return result


def _inputs(config_path: Path | None, overrides: list[str]):
    from drivemrp.config import load_config
    from drivemrp.vlm.train_config import TrainConfig

    return load_config(TrainConfig, config_path, list(overrides)).inputs


def _predict_and_score(model: str, trained: dict, data_dir: Path, name: str, out_dir: Path, inputs,
                       max_test_samples: int | None, use_bertscore: bool, progress: bool) -> dict:
    """One model on one dataset's test split: predictions (resumed where they stopped) and eval's scores."""
    from drivemrp.eval.report import evaluate
    from drivemrp.eval.split_view import split_view
    from drivemrp.vlm.predict import predict_split

    preds = out_dir / "preds" / model / f"{name}.jsonl"
    preds.parent.mkdir(parents=True, exist_ok=True)
    model_path = trained["base_model"] if model == "base" else trained["trained_model"]
    adapter = None if model == "base" else trained["adapter"]
    predict_split(model_path, str(data_dir), "test", preds, adapter=adapter, inputs=inputs, batch_size=8,
                  max_new_tokens=trained["max_new_tokens"], max_samples=max_test_samples, progress=progress)
    # Scored on the samples predicted (all of the split, or the first --max-test-samples).
    kept = {json.loads(line)["id"] for line in preds.read_text(encoding="utf-8").splitlines() if line.strip()}
    scored = split_view(data_dir, "test", kept, out_dir / "scored" / model / name)
    report = evaluate([preds], scored, "test", out_dir / "reports" / model / name, use_bertscore=use_bertscore)
    (scores,) = report["methods"].values()
    return {"predictions": str(preds), "samples": report["num_samples"], "per_sample": scores["per_sample"],
            **{metric: scores[metric] for metric in METRICS}}


def expert_false_alarms(per_sample: list[dict]) -> dict:
    """On expert drives: among those the rules find no risk in, the share answered with a risk."""
    calm = [s for s in per_sample if s["label"] == NO_RISK]
    alarms = sum(1 for s in calm if s["predicted"] is not None and s["predicted"] != NO_RISK)
    return {"expert_drives": len(calm), "false_alarms": alarms,
            "false_alarm_rate": alarms / len(calm) if calm else None,
            "risky_by_the_rules": len(per_sample) - len(calm)}


def pooled_scores(parts: list[dict]) -> dict:
    """Accuracy, macro recall and macro F1 over the samples of several test sets together (percent)."""
    from drivemrp.eval.risk_metrics import risk_metrics

    samples = [s for part in parts for s in part["per_sample"]]
    scores = risk_metrics([s["label"] for s in samples], [s["predicted"] for s in samples])
    total = sum(part["samples"] for part in parts)
    return {"samples": len(samples), "accuracy": scores["accuracy"], "macro_recall": scores["macro_recall"],
            "macro_f1": scores["macro_f1"],
            "rougeL": sum(part["rougeL"] * part["samples"] for part in parts) / total if total else None}


def _table(rows: dict, sets: list[str], in_domain: dict) -> str:
    header = ["model", *(f"{s} {METRIC_TITLES[m]}" for s in ["in-domain", *sets, "real (all)"] for m in METRICS),
              "expert false alarms"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for model in MODELS:
        row = rows[model]
        cells = [MODEL_TITLES[model]]
        for part in [in_domain[model], *(row["sets"][s] for s in sets), row["real"]]:
            cells += ["" if part.get(m) is None else f"{part[m]:.2f}" for m in METRICS]
        alarms = row["expert"]
        cells.append("" if alarms["false_alarm_rate"] is None else
                     f"{100 * alarms['false_alarm_rate']:.1f} % of {alarms['expert_drives']}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def run_generalization(*, out_dir: Path, real: list[Path], data: Path | None, num_samples: int,
                       minutes: float | None, steps: int | None, real_samples: int, max_test_samples: int | None,
                       seed: int, workers: int | None, anchor_every_s: float = DEFAULT_ANCHOR_EVERY_S, use_bertscore: bool = True, config_path: Path | None = None,
                       overrides: list[str] = (), progress: bool = True) -> dict:
    """Every step of the module docstring; returns the result written to ``OUT/generalization.json``."""
    if not real:
        raise DriveMRPError("give at least one --real folder of real scenes (CommonRoad *.xml scenarios or "
                            "Argoverse 2 logs), or set DRIVEMRP_REAL_DATA")
    if not 0.1 <= anchor_every_s <= 600.0:
        raise DriveMRPError(f"--anchor-every-s {anchor_every_s}: expected 0.1 to 600 seconds")
    if real_samples < 5:
        raise DriveMRPError(f"--real-samples {real_samples}: expected at least 5 (one per label)")
    names = [folder.name for folder in real]
    if len(set(names)) != len(names):
        raise DriveMRPError(f"--real folders {names}: their names must differ (each names a test set)")
    kinds = [real_kind(folder) for folder in real]
    out_dir.mkdir(parents=True, exist_ok=True)
    trained = _train(out_dir, data=data, num_samples=num_samples, minutes=minutes, steps=steps, seed=seed,
                     workers=workers, max_test_samples=max_test_samples or 500, use_bertscore=use_bertscore,
                     config_path=config_path, overrides=list(overrides), progress=progress)
    inputs = _inputs(config_path, list(overrides))
    scene_dirs = {}
    for folder, kind in zip(real, kinds):
        scene_dirs[folder.name] = out_dir / "real" / folder.name / "scenes"
        _export(folder, kind, scene_dirs[folder.name], anchor_every_s, workers, progress)
    counts = {name: _scene_count(path) for name, path in scene_dirs.items()}
    if not sum(counts.values()):
        raise DriveMRPError(f"--real {', '.join(map(str, real))}: no scenes exported (see the errors.jsonl files "
                            f"under {out_dir / 'real'})")
    risk_sets, expert_sets = {}, {}
    for name, scenes_dir in scene_dirs.items():
        if not counts[name]:
            continue
        share = max(5, round(real_samples * counts[name] / sum(counts.values())))
        risk_sets[name] = _real_dataset(scenes_dir, out_dir / "real" / name / "risk", num_samples=share,
                                        logged_only=False, seed=seed, workers=workers, progress=progress)
        expert_sets[name] = _real_dataset(scenes_dir, out_dir / "real" / name / "expert",
                                          num_samples=max(min(counts[name], real_samples), 1), logged_only=True,
                                          seed=seed, workers=workers, progress=progress)
    in_domain_data = Path(trained["data"])
    rows = {}
    for model in MODELS:
        score = lambda data_dir, name: _predict_and_score(  # noqa: E731
            model, trained, data_dir, name, out_dir, inputs, max_test_samples, use_bertscore, progress)
        sets = {name: score(path, name) for name, path in risk_sets.items()}
        experts = [score(path, f"{name}-expert") for name, path in expert_sets.items()]
        in_domain = score(in_domain_data, "in-domain")
        alarms = expert_false_alarms([s for part in experts for s in part["per_sample"]])
        rows[model] = {"in_domain": in_domain, "sets": sets, "real": pooled_scores(list(sets.values())),
                       "expert": alarms}
    return _write(out_dir, rows, list(risk_sets), trained, counts)


def _write(out_dir: Path, rows: dict, sets: list[str], trained: dict, counts: dict) -> dict:
    def without_samples(part: dict) -> dict:
        return {k: v for k, v in part.items() if k != "per_sample"}

    tuned = rows["fine-tuned"]
    result = {
        "experiment": "generalization", "machine": describe_machine(), "test_sets": sets, "scenes": counts,
        "rows": {model: {"in_domain": without_samples(r["in_domain"]), "real": r["real"], "expert": r["expert"],
                         "sets": {s: without_samples(v) for s, v in r["sets"].items()}} for model, r in rows.items()},
        # the fine-tuned model's headline figures, as fractions
        "in_domain_accuracy": tuned["in_domain"]["accuracy"] / 100,
        "real_scene_accuracy": tuned["real"]["accuracy"] / 100, "real_scene_macro_f1": tuned["real"]["macro_f1"] / 100,
        "real_scene_samples": tuned["real"]["samples"],
        "expert_false_alarm_rate": tuned["expert"]["false_alarm_rate"],
        "expert_drives": tuned["expert"]["expert_drives"], "train_minutes": trained["train_minutes"],
        "train_steps": trained["global_step"], "table": str(out_dir / "generalization.md")}
    result["transfer_gap"] = result["in_domain_accuracy"] - result["real_scene_accuracy"]
    table = _table({m: {**r, "sets": r["sets"]} for m, r in rows.items()}, sets,
                   {m: r["in_domain"] for m, r in rows.items()})
    atomic_write_text(out_dir / "generalization.md",
                      "# Generalization: procedural training, real-scene tests\n\nAccuracy, macro recall, macro F1 "
                      "and ROUGE-L in percent on each test split; expert false alarms: the share of logged drives "
                      "the rules find no risk in that the model answers with a risk.\n\n" + table)
    atomic_write_text(out_dir / "generalization.json", json.dumps(result, indent=1))
    return result
