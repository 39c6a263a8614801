"""The same review in Label Studio: tasks (JSON) and a labeling config (XML) out, its export back in.

Out (``review export --format label-studio``): one task per sample with ``data`` (sample id, image
URLs, caption, machine label, rule values in words, the sample's fingerprint) and the machine label as
a prediction (pre-annotation), plus ``labeling_config.xml`` with the controls the import reads:
``verdict`` (accept / reject), ``risk`` (the five labels), ``reason`` and ``caption_edit`` (text).

In (``review import --format label-studio FILE``): Label Studio's JSON export (a list of tasks, each
with ``annotations``: ``result`` items of ``from_name`` / ``value``, ``completed_by``, ``created_at``,
``was_cancelled``). Each annotation becomes one decision event from reviewer ``ls:<annotator>``:
reject, relabel (risk differs from the machine label) or accept. An annotation already imported is
not imported twice; one on a sample that changed since the tasks were written is refused and counted.
"""

from __future__ import annotations

import json
from pathlib import Path
from xml.sax.saxutils import quoteattr

from drivemrp.atomic_io import atomic_write_text
from drivemrp.dataset_format import BEV_IMAGE, FRONT_VIEW_IMAGE
from drivemrp.errors import DriveMRPError
from drivemrp.risk_labels import LABELS_IN_ORDER
from drivemrp.review.sample_index import read_sample_files
from drivemrp.review.sample_view import rule_rows
from drivemrp.review.session import ReviewRefused

TASKS_FILE = "label_studio_tasks.json"
CONFIG_FILE = "labeling_config.xml"
MODEL_VERSION = "drivemrp-rules"


def labeling_config(reject_reasons: tuple[str, ...]) -> str:
    risks = "\n".join(f'    <Choice value={quoteattr(name)}/>' for name in LABELS_IN_ORDER)
    hint = "; ".join(reject_reasons)
    return f"""<View>
  <Header value="$sample_id"/>
  <Image name="bev" value="$bev" zoom="true"/>
  <Image name="front_view" value="$front_view" zoom="true"/>
  <Text name="caption" value="$caption"/>
  <Text name="rules" value="$rules"/>
  <Header value="Verdict"/>
  <Choices name="verdict" toName="bev" choice="single" required="true">
    <Choice value="accept"/>
    <Choice value="reject"/>
  </Choices>
  <Header value="Risk label (machine label: $machine_label)"/>
  <Choices name="risk" toName="bev" choice="single">
{risks}
  </Choices>
  <Header value={quoteattr("Reject reason (e.g. " + hint + ")")}/>
  <TextArea name="reason" toName="bev" maxSubmissions="1"/>
  <Header value="Corrected caption (optional)"/>
  <TextArea name="caption_edit" toName="caption" maxSubmissions="1"/>
</View>
"""


def export_label_studio(session, out_dir: str | Path, *, image_url_prefix: str) -> dict:
    """Write ``label_studio_tasks.json`` and ``labeling_config.xml`` into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tasks = []
    for position in session.queue.order:   # tasks in review order: doubt first
        position = int(position)
        sample_id, split = session.index.ids[position], str(session.index.split[position])
        trajectory, caption = read_sample_files(session.data_dir, split, sample_id, where="the review index")
        record = json.loads(trajectory)
        machine = str(session.index.label[position])
        data = {"sample_id": sample_id, "split": split, "machine_label": machine,
                "fingerprint": session.index.fingerprint[position],
                "bev": f"{image_url_prefix}{split}/{sample_id}/{BEV_IMAGE}",
                "front_view": f"{image_url_prefix}{split}/{sample_id}/{FRONT_VIEW_IMAGE}",
                "caption": caption.decode("utf-8"),
                "rules": "\n".join(row["text"] for row in rule_rows(record.get("rules") or {},
                                                                    session.index.thresholds))}
        tasks.append({"data": data, "predictions": [{"model_version": MODEL_VERSION, "result": [
            {"from_name": "risk", "to_name": "bev", "type": "choices", "value": {"choices": [machine]}}]}]})
    atomic_write_text(out_dir / TASKS_FILE, json.dumps(tasks, indent=1, ensure_ascii=False))
    atomic_write_text(out_dir / CONFIG_FILE, labeling_config(session.config.reject_reasons))
    return {"tasks": len(tasks), "tasks_file": str(out_dir / TASKS_FILE), "config_file": str(out_dir / CONFIG_FILE)}


def _annotator(annotation: dict) -> str:
    who = annotation.get("completed_by")
    if isinstance(who, dict):
        who = who.get("email") or who.get("username") or who.get("id")
    text = "".join(c if c.isalnum() or c in "._@+-" else "-" for c in str(who if who is not None else "unknown"))
    return f"ls:{text[:60]}"


def _read_result(result: list) -> dict:
    """{from_name: value} for the controls the import reads."""
    found = {}
    for item in result or []:
        if not isinstance(item, dict):
            continue
        value = item.get("value") or {}
        if item.get("from_name") in ("verdict", "risk") and value.get("choices"):
            found[item["from_name"]] = value["choices"][0]
        elif item.get("from_name") in ("reason", "caption_edit") and value.get("text"):
            text = value["text"]
            found[item["from_name"]] = "\n".join(text) if isinstance(text, list) else str(text)
    return found


def import_label_studio(session, path: str | Path) -> dict:
    """Read a Label Studio JSON export into the review log; returns counts (imported, skipped, refused)."""
    path = Path(path)
    try:
        tasks = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DriveMRPError(f"{path}: not found") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DriveMRPError(f"{path}: not JSON ({exc}); expected Label Studio's JSON export (a list of tasks)") \
            from None
    if not isinstance(tasks, list):
        raise DriveMRPError(f"{path}: expected a list of tasks (Label Studio's JSON export), got "
                            f"{type(tasks).__name__}")
    done = {event.note for event in session.store.events() if event.origin == "label-studio"}
    counts = {"imported": 0, "already imported": 0, "cancelled or empty": 0, "refused": 0}
    problems = []
    for number, task in enumerate(tasks):
        data = (task or {}).get("data") or {}
        sample_id = data.get("sample_id")
        for annotation in (task or {}).get("annotations") or []:
            marker = f"label-studio annotation {annotation.get('id')} of task {task.get('id', number)}"
            if marker in done:
                counts["already imported"] += 1
                continue
            found = _read_result(annotation.get("result"))
            if annotation.get("was_cancelled") or "verdict" not in found:
                counts["cancelled or empty"] += 1
                continue
            try:
                position = session.position(sample_id)
                machine = str(session.index.label[position])
                risk = found.get("risk", machine)
                if found["verdict"] == "reject":
                    decision, label = "reject", None
                elif risk != machine:
                    decision, label = "relabel", risk
                else:
                    decision, label = "accept", None
                session.decide(sample_id, reviewer=_annotator(annotation), decision=decision, label=label,
                               reason=found.get("reason") or ("rejected in Label Studio" if decision == "reject"
                                                              else None),
                               caption=found.get("caption_edit"), note=marker,
                               fingerprint=data.get("fingerprint"), origin="label-studio",
                               time_utc=annotation.get("created_at"))
                counts["imported"] += 1
                done.add(marker)
            except ReviewRefused as exc:
                counts["refused"] += 1
                problems.append(f"{path}: task {number} ({sample_id!r}): {exc}")
    return {**counts, "problems": problems}
