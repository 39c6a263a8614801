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

import datetime
import json
from pathlib import Path
from xml.sax.saxutils import quoteattr

from drivemrp.atomic_io import atomic_write_text
from drivemrp.dataset_format import BEV_IMAGE, FRONT_VIEW_IMAGE
from drivemrp.errors import DriveMRPError
from drivemrp.risk_labels import LABELS_IN_ORDER
from drivemrp.review.reviewed_export import check_export_folder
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
    """Write ``label_studio_tasks.json`` and ``labeling_config.xml`` into ``out_dir`` (a new or empty folder
    outside the dataset: an earlier export is never overwritten)."""
    out_dir = check_export_folder(Path(out_dir), session.data_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DriveMRPError(f"{out_dir}: cannot create the export folder ({exc.strerror or exc})") from None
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


VERDICTS = ("accept", "reject")


class _Malformed(Exception):
    """A task or annotation the import cannot read; the message names the field and what was expected."""


def _choice(value, control: str) -> str:
    if not isinstance(value, dict):
        raise _Malformed(f"'{control}' value is {type(value).__name__}, expected an object with 'choices'")
    choices = value.get("choices")
    if isinstance(choices, str):   # a lone choice written as a string means that choice
        choices = [choices]
    if not (isinstance(choices, list) and len(choices) == 1 and isinstance(choices[0], str)):
        raise _Malformed(f"'{control}' choices {choices!r}: expected exactly one choice")
    return choices[0]


def _text(value, control: str) -> str | None:
    text = value.get("text") if isinstance(value, dict) else None
    if text is None or text == [] or text == "":
        return None
    if isinstance(text, list) and all(isinstance(line, str) for line in text):
        return "\n".join(text)
    if isinstance(text, str):
        return text
    raise _Malformed(f"'{control}' text {text!r}: expected a string or a list of strings")


def _read_result(result) -> dict:
    """{control: value} for the controls the import reads, each checked against what the config allows."""
    if result is None:
        return {}
    if not isinstance(result, list):
        raise _Malformed(f"'result' is {type(result).__name__}, expected a list of result items")
    found = {}
    for item in result:
        if not isinstance(item, dict):
            raise _Malformed(f"a 'result' item is {type(item).__name__}, expected an object")
        control = item.get("from_name")
        if control in ("verdict", "risk"):
            found[control] = _choice(item.get("value"), control)
        elif control in ("reason", "caption_edit"):
            text = _text(item.get("value"), control)
            if text is not None:
                found[control] = text
    if "verdict" in found and found["verdict"] not in VERDICTS:
        raise _Malformed(f"verdict {found['verdict']!r}: expected one of {', '.join(VERDICTS)}")
    if "risk" in found and found["risk"] not in LABELS_IN_ORDER:
        raise _Malformed(f"risk {found['risk']!r}: expected one of {', '.join(LABELS_IN_ORDER)}")
    return found


def _created_at(annotation: dict) -> str | None:
    """The annotation's time as the store writes times (UTC, ISO 8601), or None (then: the import's time)."""
    value = annotation.get("created_at")
    if value is None:
        return None
    try:
        moment = datetime.datetime.fromisoformat(value) if isinstance(value, str) else None
    except ValueError:
        moment = None
    if moment is None:
        raise _Malformed(f"created_at {value!r}: expected an ISO 8601 time such as 2026-12-17T10:00:00Z")
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=datetime.timezone.utc)
    return moment.astimezone(datetime.timezone.utc).isoformat(timespec="milliseconds")


def _marker(task: dict, number: int, annotation: dict, position: int) -> str:
    """What identifies an annotation across imports: its id, else its place in its task."""
    ident = annotation.get("id")
    which = f"{ident}" if isinstance(ident, (int, str)) and str(ident) else f"#{position} (no id)"
    return f"label-studio annotation {which} of task {task.get('id', number)}"


def _tasks(path: Path) -> list:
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
    return tasks


def _annotations_of(task, number: int) -> tuple[dict, list]:
    """``(data, annotations)`` of one task, or _Malformed naming the field."""
    if not isinstance(task, dict):
        raise _Malformed(f"task {number} is {type(task).__name__}, expected an object")
    data, annotations = task.get("data") or {}, task.get("annotations") or []
    if not isinstance(data, dict):
        raise _Malformed(f"task {number}: 'data' is {type(data).__name__}, expected an object")
    if not isinstance(annotations, list):
        raise _Malformed(f"task {number}: 'annotations' is {type(annotations).__name__}, expected a list")
    return data, annotations


def _decision(found: dict, machine: str) -> tuple[str, str | None]:
    risk = found.get("risk", machine)
    if found["verdict"] == "reject":
        return "reject", None
    return ("relabel", risk) if risk != machine else ("accept", None)


def import_label_studio(session, path: str | Path) -> dict:
    """Read a Label Studio JSON export into the review log; returns counts (imported, skipped, refused,
    malformed) and a problem line per refused or malformed annotation."""
    path = Path(path)
    tasks = _tasks(path)
    done = {event.note for event in session.store.events() if event.origin == "label-studio"}
    counts = {"imported": 0, "already imported": 0, "cancelled or empty": 0, "refused": 0, "malformed": 0}
    problems = []
    for number, task in enumerate(tasks):
        try:
            data, annotations = _annotations_of(task, number)
        except _Malformed as exc:
            counts["malformed"] += 1
            problems.append(f"{path}: {exc}")
            continue
        for position, annotation in enumerate(annotations):
            outcome = _import_one(session, path, number, task, data, position, annotation, done)
            counts[outcome[0]] += 1
            problems += outcome[1:]
    return {**counts, "problems": problems}


def _import_one(session, path: Path, number: int, task: dict, data: dict, position: int, annotation,
                done: set[str]) -> tuple[str, ...]:
    """One annotation into the log: ``(count key, *problem lines)``."""
    sample_id = data.get("sample_id")
    where = f"{path}: task {number} ({sample_id!r}), annotation {position}"
    if not isinstance(annotation, dict):
        return "malformed", f"{where}: is {type(annotation).__name__}, expected an object"
    marker = _marker(task, number, annotation, position)
    if marker in done:
        return ("already imported",)
    try:
        found = _read_result(annotation.get("result"))
        time_utc = _created_at(annotation)
    except _Malformed as exc:
        return "malformed", f"{where}: {exc}"
    if annotation.get("was_cancelled") or "verdict" not in found:
        return ("cancelled or empty",)
    try:
        machine = str(session.index.label[session.position(sample_id)])
        decision, label = _decision(found, machine)
        session.decide(sample_id, reviewer=_annotator(annotation), decision=decision, label=label,
                       reason=found.get("reason") or ("rejected in Label Studio" if decision == "reject" else None),
                       caption=found.get("caption_edit"), note=marker, fingerprint=data.get("fingerprint"),
                       origin="label-studio", time_utc=time_utc)
    except ReviewRefused as exc:
        return "refused", f"{path}: task {number} ({sample_id!r}): {exc}"
    done.add(marker)
    return ("imported",)
