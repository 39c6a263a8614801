"""``drivemrp review export``: the reviewed dataset, in the dataset folder's own layout.

Per sample, the final outcome of its live verdicts (``review_stats.final_outcome``): rejected samples
and (by default) samples two reviewers disagree on are left out; relabelled samples carry the human
label (``label``; ``labels`` made consistent with it, the rules' own flags kept as ``rule_labels``)
and a caption that says it: the reviewer's edit, or the template caption with its risk section
rewritten. Unreviewed samples are kept as they are (``export_undecided: keep``) or left out. Pictures
are hard-linked where the file system allows (copied otherwise). The folder appears whole or not at all.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import zlib
from collections import Counter
from pathlib import Path

from drivemrp.atomic_io import atomic_directory, atomic_write_text
from drivemrp.dataset_format import (CAPTION_FILE, METADATA_FILE, SPLITS, TRAJECTORY_FILE, iter_jsonl_records,
                                     record_json_text, sample_file, sample_folder, split_index_path)
from drivemrp.errors import DriveMRPError
from drivemrp.prompts import BevMarks
from drivemrp.caption_format import SECTIONS
from drivemrp.risk_labels import LABEL_NAMES, LABEL_WORDS, PRIORITY, primary_from_flags
from drivemrp.review.review_stats import final_outcome, review_statistics
from drivemrp.safe_paths import UnsafePathError

RISK_SECTION = SECTIONS[-1]   # the captions' own "#Trajectory risk:" header


def consistent_flags(rule_flags: dict, label: str) -> dict:
    """Flags whose primary label is ``label``: the rules' flags, ``label`` set, every higher-priority risk unset."""
    flags = {name: bool(value) for name, value in rule_flags.items()}
    if label == "no_risk":
        return {**{name: False for name in flags}, "no_risk": True}
    flags[label] = True
    for higher in PRIORITY:
        if LABEL_NAMES[higher] == label:
            break
        flags[LABEL_NAMES[higher]] = False
    flags["no_risk"] = False
    assert primary_from_flags(flags) == label
    return flags


def rewritten_caption(caption: str, record: dict, label: str, reason: str | None) -> str:
    """The caption with its risk section saying ``label``: the template's sentence where the rule values
    support the label (its flag fired), else the reviewer's judgement (and reason) in words."""
    from drivemrp.render.captions import explain_risk

    head, marker, _ = caption.partition(RISK_SECTION)
    if not marker:
        head = caption.rstrip("\n") + "\n"
    rng = random.Random(zlib.crc32(f"{record.get('id')}:{label}".encode()))
    if (record.get("labels") or {}).get(label) or label == "no_risk":
        risk = explain_risk({**record, "label": label}, rng)
    else:
        because = f" ({reason.strip().rstrip('.')})" if reason and reason.strip() else ""
        risk = f"A reviewer judged this plan as {LABEL_WORDS[label]}{because}. The risk is {LABEL_WORDS[label]}."
    return f"{head}{RISK_SECTION} {risk}\n"


def _link_or_copy(source: Path, target: Path) -> None:
    try:
        os.link(source, target)
    except OSError:
        shutil.copy2(source, target)


def _split_records(data_dir: Path) -> dict[str, dict]:
    records = {}
    for split in SPLITS:
        path = split_index_path(data_dir, split)
        if path.is_file():
            for _, record in iter_jsonl_records(path):
                records[record["id"]] = record
    return records


def _with_caption(record: dict, caption: str, label: str) -> dict:
    messages = [dict(message) for message in record.get("messages", [])]
    for message in messages:
        if message.get("role") == "assistant":
            message["content"] = [{"type": "text", "text": caption}]
    return {**record, "label": label, "messages": messages}


def check_export_folder(out_dir: Path, data_dir: Path) -> Path:
    """An export goes to a new or empty folder outside the dataset under review (inside it, the export would
    be read back as part of the dataset, or overwrite it)."""
    if out_dir.exists() and not out_dir.is_dir():
        raise DriveMRPError(f"{out_dir}: is a file; --out names a new folder for the export")
    if out_dir.exists() and any(out_dir.iterdir()):
        raise DriveMRPError(f"{out_dir}: exists and is not empty; export to a new folder (nothing is overwritten)")
    resolved, data = out_dir.resolve(), Path(data_dir).resolve()
    if resolved == data or data in resolved.parents:
        raise DriveMRPError(f"{out_dir}: is inside the dataset under review; export to a folder outside it")
    return out_dir


def _left_out(kind: str, value, config) -> str | None:
    """Why a sample with this outcome is left out of the export (None: it is exported)."""
    if kind == "undecided" and config.export_undecided == "drop":
        return "left out: not reviewed"
    if kind == "disagreement":
        return "left out: reviewers disagree"
    if kind == "decided" and value.decision == "reject":
        return "left out: rejected"
    return None


def _export_sample(session, tmp: Path, split: str, sample_id: str, machine: str, kind: str, value, verdicts,
                   counts: Counter, relabelled: Counter):
    """One kept sample into ``tmp``: undecided ones linked whole, decided ones with their record and caption as
    the review left them. Returns (record, caption, label), or None where a file links out of the dataset."""
    source = sample_folder(session.data_dir, split, sample_id, where="the review index")
    try:   # every file resolved: one linking out of the dataset is neither read nor exported
        files = {item.name: sample_file(session.data_dir, split, sample_id, item.name, where="the review index")
                 for item in source.iterdir() if item.is_file()}
    except UnsafePathError:
        counts["left out: a file links outside the dataset"] += 1
        return None
    missing = [name for name in (TRAJECTORY_FILE, CAPTION_FILE) if name not in files]
    if missing:
        raise DriveMRPError(f"{source}: {missing[0]} missing; the sample cannot be exported")
    target = sample_folder(tmp, split, sample_id, where="the review index")
    target.mkdir(parents=True)
    record = json.loads(files[TRAJECTORY_FILE].read_text(encoding="utf-8"))
    caption = files[CAPTION_FILE].read_text(encoding="utf-8")
    for name, path in files.items():   # a sample nobody decided is linked whole, byte for byte
        if kind != "decided" or name not in (TRAJECTORY_FILE, CAPTION_FILE):
            _link_or_copy(path, target / name)
    if kind != "decided":
        counts["kept: not reviewed"] += 1
        return record, caption, machine
    label = value.label if value.decision == "relabel" else machine
    if value.caption is not None:
        caption = value.caption if value.caption.endswith("\n") else value.caption + "\n"
        counts["caption edited"] += 1
    elif label != machine:
        caption = rewritten_caption(caption, record, label, value.reason)
    if label != machine:
        relabelled[f"{machine} -> {label}"] += 1
        record["rule_labels"] = record.get("labels") or {}
        record["labels"] = consistent_flags(record["rule_labels"], label)
    record["label"] = label
    record["review"] = {"decision": value.decision, "machine_label": machine, "reviewers": sorted(verdicts),
                        "event_id": value.event_id, "time_utc": value.time_utc,
                        "caption_edited": value.caption is not None}
    counts["kept: reviewed"] += 1
    atomic_write_text(target / TRAJECTORY_FILE, record_json_text(record))
    atomic_write_text(target / CAPTION_FILE, caption)
    return record, caption, label


def _write_indexes(session, tmp: Path, summaries: list, new_records: dict, export: dict) -> None:
    """The split files, the LLaMA-Factory copy, metadata.json (with the review's statistics) and the gallery."""
    from drivemrp.render.dataset_layout import split_label_counts, write_llamafactory

    for split in SPLITS:
        text = "".join(json.dumps(r, sort_keys=True, ensure_ascii=False) + "\n"
                       for r in sorted(new_records[split], key=lambda r: r["id"]))
        atomic_write_text(split_index_path(tmp, split), text)
    write_llamafactory(tmp, summaries, marks=BevMarks.of_metadata(session.metadata))
    metadata = {**session.metadata, "num_samples": len(summaries), "counts": split_label_counts(summaries),
                "scenes_per_split": {split: len({s["scene_id"] for s in summaries if s["split"] == split})
                                     for split in SPLITS},
                "reviewed_from": {"dataset": str(session.data_dir),
                                  "dataset_digest": session.store.meta("dataset_digest")},
                "review": {**review_statistics(session), "export": export}}
    atomic_write_text(tmp / METADATA_FILE, json.dumps(metadata, indent=2, sort_keys=True))
    try:
        from drivemrp.render.dataset_layout import write_gallery

        write_gallery(tmp, summaries)
    except ImportError:   # no OpenCV in a review-only install: the gallery is a convenience
        pass


def export_reviewed(session, out_dir: str | Path) -> dict:
    """Write the reviewed dataset to ``out_dir`` (must not exist or be empty); returns the export summary."""
    out_dir = check_export_folder(Path(out_dir), session.data_dir)
    if out_dir.exists():
        out_dir.rmdir()
    config = session.config
    split_records = _split_records(session.data_dir)
    counts, relabelled, summaries, new_records = Counter(), Counter(), [], {split: [] for split in SPLITS}
    with atomic_directory(out_dir) as tmp:
        for position, sample_id in enumerate(session.index.ids):
            split, machine = str(session.index.split[position]), str(session.index.label[position])
            with session.lock:
                verdicts = session.state.live_verdicts(position)
            kind, value = final_outcome(verdicts, machine, config.export_disagreement)
            reason = _left_out(kind, value, config)
            if reason is not None:
                counts[reason] += 1
                continue
            exported = _export_sample(session, tmp, split, sample_id, machine, kind, value, verdicts, counts,
                                      relabelled)
            if exported is None:
                continue
            record, caption, label = exported
            new_records[split].append(_with_caption(split_records[sample_id], caption, label))
            summaries.append({"id": sample_id, "split": split, "label": label, "caption": caption,
                              "images": split_records[sample_id].get("images", []),
                              "scene_id": (record.get("scene") or {}).get("scene_id"),
                              "horizon_s": session.index.horizon_s})
        if not summaries:
            raise DriveMRPError(f"{session.data_dir}: the review leaves no sample to export")
        export = {"kept": len(summaries), **dict(sorted(counts.items())), "relabelled": dict(sorted(relabelled.items())),
                  "undecided_policy": config.export_undecided, "disagreement_policy": config.export_disagreement}
        _write_indexes(session, tmp, summaries, new_records, export)
    return export
