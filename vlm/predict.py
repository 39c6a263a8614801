"""``drivemrp predict``: batched greedy generation over a dataset split into a predictions JSONL.

Left-padded batches, ``max_new_tokens`` configurable, greedy by default. An answer that names no
risk the parser reads is completed with the label sentence the model finds most likely
(:mod:`drivemrp.vlm.label_completion`; ``label_completion=False`` keeps the bare answers).
Resumable: ids already in the output file are skipped and new records are
appended (one JSON object per line, flushed per batch). A record:
``{"id", "text", "model", "adapter", "label_source"}`` (the metric reads ``id`` and ``text``;
``label_source`` is ``generated`` or ``likelihood``).

Across processes and GPUs: ``accelerate launch [--num_processes N] -m drivemrp.vlm.predict ARGS`` (the
same arguments as ``drivemrp predict``). Process k of N predicts every N-th sample of the split from the
k-th on, on its own device, into its own shard file beside ``--out`` (``<out>.shard-KK-of-NN.jsonl``,
resumable like ``--out``); at the end the first process merges the shards into ``--out`` in split order,
each id exactly once, and removes them.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from drivemrp.atomic_io import atomic_write_text, drop_torn_tail, ensure_writable_dir
from drivemrp.config import config_to_dict
from drivemrp.dataset_format import split_index_path
from drivemrp.errors import DriveMRPError
from drivemrp.run_contract import claim_run, files_digest
from drivemrp.sentences import cut_at_repeated_sentence
from drivemrp.vlm.inputs import InputConfig, read_split_rows
from drivemrp.vlm.processors import has_processor_files, load_model, load_processor


def _done_ids(path: Path) -> set[str]:
    """Ids already predicted. A torn last line (a killed run) is cut off first, so its sample is predicted
    again and the next append starts on a fresh line; a line someone damaged is predicted again too."""
    return {record["id"] for record in _read_records(path)}


def model_identity(model_path: str) -> dict:
    """What a model folder is: its config and tokenizer contents and its weight files' names and sizes (a
    hub id without a local folder is its name)."""
    folder = Path(model_path)
    if not folder.is_dir():
        return {"hub_id": model_path}
    small = [p for p in folder.iterdir() if p.suffix == ".json" and p.is_file()]
    weights = sorted(p for p in folder.iterdir() if p.suffix in (".safetensors", ".bin") and p.is_file())
    return {"files": files_digest(small), "weights": {p.name: p.stat().st_size for p in weights}}


def prediction_fingerprint(model_path: str, adapter: str | None, data_dir: str, split: str, inputs: InputConfig,
                           max_new_tokens: int, dtype: str, label_completion: bool = True,
                           cut_repeats: bool = False) -> dict:
    """What decides a predictions file: the model and adapter (by content), the split file, the inputs and the
    generation settings. The batch size only changes speed and stays out."""
    adapter_files = {}
    if adapter:
        adapter_files = files_digest(p for p in Path(adapter).iterdir() if p.is_file())
    return {"model": model_path, "model_identity": model_identity(model_path), "adapter": adapter,
            "adapter_files": adapter_files, "split": split,
            "split_file": files_digest([split_index_path(data_dir, split)]), "inputs": config_to_dict(inputs),
            "max_new_tokens": max_new_tokens, "dtype": dtype, "decoding": "greedy",
            "label_completion": "likelihood" if label_completion else "none", "cut_repeats": cut_repeats}


def run_record_path(out_path: Path) -> Path:
    """``preds.jsonl`` -> ``preds.jsonl.run.json``: the run record beside a predictions file."""
    return out_path.with_name(out_path.name + ".run.json")


def check_adapter_matches(adapter: str, model) -> None:
    """Refuse an adapter trained for another base: its target modules or shapes would not fit."""
    config_path = Path(adapter) / "adapter_config.json"
    if not config_path.is_file():
        raise DriveMRPError(f"{adapter}: no adapter_config.json; expected a PEFT adapter folder (train/adapter)")
    config = json.loads(config_path.read_text(encoding="utf-8"))
    base = config.get("base_model_name_or_path")
    own = getattr(model.config, "_name_or_path", "")
    kinds = {getattr(model.config, "model_type", None)}
    if base and own and Path(base).name != Path(own).name:
        base_config = Path(base) / "config.json"
        if base_config.is_file():
            base_type = json.loads(base_config.read_text(encoding="utf-8")).get("model_type")
            if base_type not in kinds:
                raise DriveMRPError(f"{adapter}: trained for {base} ({base_type}), not for {own} "
                                    f"({model.config.model_type})")


def attach_adapter(model, adapter: str):
    from peft import PeftModel

    check_adapter_matches(adapter, model)
    try:
        return PeftModel.from_pretrained(model, adapter)
    except (RuntimeError, ValueError, KeyError) as exc:
        raise DriveMRPError(f"{adapter}: does not fit the base model ({type(exc).__name__}: "
                            f"{str(exc).splitlines()[0][:300]})") from None


def shard_path(out_path: Path, rank: int, world: int) -> Path:
    return out_path.with_name(f"{out_path.name}.shard-{rank:02d}-of-{world:02d}.jsonl")


class _ProcessGroup:
    """The processes of ``accelerate launch`` / torchrun (WORLD_SIZE > 1): rank, world, this process's device and a
    barrier. torch.distributed directly: Accelerate's PartialState starts no group for CPU processes."""

    def __init__(self):
        import torch
        import torch.distributed as dist

        self.dist = dist
        cuda = torch.cuda.is_available()
        if not dist.is_initialized():
            dist.init_process_group(backend="nccl" if cuda else "gloo")
        self.process_index, self.num_processes = dist.get_rank(), dist.get_world_size()
        local = int(os.environ.get("LOCAL_RANK", self.process_index))
        self.device = torch.device(f"cuda:{local}") if cuda else torch.device("cpu")
        if cuda:
            torch.cuda.set_device(self.device)

    def wait_for_everyone(self) -> None:
        self.dist.barrier()


def _distributed_state():
    """The process group under ``accelerate launch`` / torchrun (WORLD_SIZE > 1), else None."""
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1:
        return None
    return _ProcessGroup()


def _read_records(path: Path) -> list[dict]:
    records = []
    if path.is_file():
        drop_torn_tail(path)
        for raw in path.read_bytes().splitlines():
            try:
                record = json.loads(raw.decode("utf-8"))
            except ValueError:
                continue
            if isinstance(record, dict) and isinstance(record.get("id"), str):
                records.append(record)
    return records


def merge_prediction_shards(out_path: Path, split_ids: list[str], world: int) -> int:
    """``--out`` rewritten (atomically) from what it held and every shard file: split order, each id once; the
    shards removed. Returns how many ids are still missing (0 when every process finished)."""
    by_id: dict[str, dict] = {}
    shards = [shard_path(out_path, rank, world) for rank in range(world)]
    for source in (out_path, *shards):
        for record in _read_records(source):
            by_id.setdefault(record["id"], record)
    atomic_write_text(out_path, "".join(json.dumps(by_id[i], ensure_ascii=False) + "\n" for i in split_ids
                                        if i in by_id))
    for shard in shards:
        shard.unlink(missing_ok=True)
    return sum(1 for i in split_ids if i not in by_id)


def generate_texts(model, processor, rows: list[dict], *, max_new_tokens: int, do_sample: bool = False,
                   answer_prefixes: list[str] | None = None) -> list[str]:
    """Answers for a batch of prompt rows (``messages`` without the answer, ``images`` as paths). With
    ``answer_prefixes``, each answer is continued from its prefix (the text returned is the continuation)."""
    import torch
    from PIL import Image

    texts = [processor.apply_chat_template(row["messages"], tokenize=False, add_generation_prompt=True)
             for row in rows]
    if answer_prefixes is not None:
        texts = [text + prefix for text, prefix in zip(texts, answer_prefixes, strict=True)]
    images = [[Image.open(p).convert("RGB") for p in row["images"]] for row in rows]
    kwargs = {"images": images} if any(images) else {}
    batch = processor(text=texts, padding=True, return_tensors="pt", **kwargs).to(model.device)
    with torch.inference_mode():
        output = model.generate(**batch, max_new_tokens=max_new_tokens, do_sample=do_sample,
                                pad_token_id=processor.tokenizer.pad_token_id)
    new_tokens = output[:, batch["input_ids"].shape[1]:]
    return [t.strip() for t in processor.batch_decode(new_tokens, skip_special_tokens=True)]


def _check_numbers(batch_size: int, max_new_tokens: int, max_samples: int | None) -> None:
    """One line for the first bad number, before the split is read."""
    if batch_size < 1:
        raise DriveMRPError(f"--batch-size {batch_size}: expected an integer >= 1")
    if max_new_tokens < 1:
        raise DriveMRPError(f"--max-new-tokens {max_new_tokens}: expected an integer >= 1")
    if max_samples is not None and max_samples < 1:
        raise DriveMRPError(f"--max-samples {max_samples}: expected an integer >= 1")


def _check_outputs(out_path: Path, adapter: str | None) -> None:
    """One line for an unusable output or adapter, before the model is loaded."""
    if out_path.is_dir():
        raise DriveMRPError(f"{out_path}: is a folder; --out names the predictions file (e.g. preds.jsonl)")
    ensure_writable_dir(out_path.parent, "predictions folder")
    if adapter and not Path(adapter).is_dir():
        raise DriveMRPError(f"{adapter}: adapter folder not found")


def predict_split(model_path: str, data_dir: str, split: str, out_path: str | Path, *, adapter: str | None = None,
                  inputs: InputConfig = InputConfig(), batch_size: int = 8, max_new_tokens: int = 256,
                  dtype: str = "fp32", max_samples: int | None = None, progress: bool = True,
                  label_completion: bool = True, cut_repeats: bool = False) -> dict:
    """Predict every sample of the split not yet in ``out_path``; returns counts and samples/s. With
    ``cut_repeats`` each answer ends before the first sentence it writes a second time (a decoding loop;
    no caption repeats a sentence), before any label completion."""
    _check_numbers(batch_size, max_new_tokens, max_samples)
    rows = read_split_rows(data_dir, split, inputs, with_answer=False, max_samples=max_samples)
    out_path = Path(out_path)
    _check_outputs(out_path, adapter)
    fingerprint = prediction_fingerprint(model_path, adapter, data_dir, split, inputs, max_new_tokens, dtype,
                                         label_completion, cut_repeats)
    if out_path.exists() and out_path.stat().st_size and not run_record_path(out_path).exists():
        raise DriveMRPError(f"{out_path}: predictions made without a run record (another tool or an older "
                            f"version); use another --out or remove it")
    state = _distributed_state()
    rank, world = (state.process_index, state.num_processes) if state is not None else (0, 1)
    if rank == 0:
        claim_run(run_record_path(out_path), fingerprint, owner=out_path, what="model, adapter or setting")
    if state is not None:
        state.wait_for_everyone()   # the run record is claimed (or refused) before any process writes
    target = shard_path(out_path, rank, world) if world > 1 else out_path
    done = _done_ids(out_path) | (_done_ids(target) if world > 1 else set())
    mine = rows[rank::world]
    todo = [row for row in mine if row["id"] not in done]
    # The adapter's own processor where training saved one: the images resized as in training.
    processor = load_processor(trained_processor_folder(model_path, adapter), padding_side="left")
    model, notes = load_model(model_path, dtype=dtype)
    if adapter:
        model = attach_adapter(model, adapter)
    if state is not None:
        model.to(state.device)
    model.eval()
    from tqdm import tqdm

    from drivemrp.vlm.label_completion import complete_unparsed

    start = time.perf_counter()
    completed = cut = 0
    with target.open("a", encoding="utf-8") as handle, tqdm(total=len(todo), unit="sample",
                                                            desc="predict" if world == 1 else f"predict {rank}",
                                                            disable=not progress, position=rank) as bar:
        for first in range(0, len(todo), batch_size):
            chunk = todo[first:first + batch_size]
            answers = generate_texts(model, processor, chunk, max_new_tokens=max_new_tokens)
            cuts = [cut_at_repeated_sentence(text) if cut_repeats else (text, False) for text in answers]
            answers = [text for text, _ in cuts]
            finished = (complete_unparsed(model, processor, chunk, answers) if label_completion
                        else [(text, "generated") for text in answers])
            for row, (text, source), (_, was_cut) in zip(chunk, finished, cuts, strict=True):
                completed += source == "likelihood"
                cut += was_cut
                handle.write(json.dumps({"id": row["id"], "text": text, "model": model_path, "adapter": adapter,
                                         "label_source": source, "cut_at_repeat": was_cut},
                                        ensure_ascii=False) + "\n")
            handle.flush()
            bar.update(len(chunk))
    seconds = time.perf_counter() - start
    missing = 0
    if state is not None:
        state.wait_for_everyone()
        if rank == 0:
            missing = merge_prediction_shards(out_path, [row["id"] for row in rows], world)
        state.wait_for_everyone()
        if missing:
            raise DriveMRPError(f"{out_path}: {missing} sample(s) missing after merging {world} shards")
    # Counts of this process's share (all of the split in one process).
    return {"predicted": len(todo), "label_completed": completed, "cut_at_repeat": cut,
            "already_done": len(mine) - len(todo),
            "total": len(rows), "rank": rank,
            "processes": world,
            "seconds": round(seconds, 2), "samples_per_s": round(len(todo) / seconds, 2) if seconds > 0 else 0.0,
            "fallbacks": notes, "out": str(out_path)}


def trained_processor_folder(model_path: str, adapter: str | None) -> str:
    """Where the processor the model was trained with lies: the adapter's folder where it has one (training saves
    it there with its image budget, so predict and a merged model see the pictures at the trained size), else
    the base model's."""
    return adapter if has_processor_files(adapter) else model_path


def merge_adapter(model_path: str, adapter: str, out_dir: str | Path, *, dtype: str = "fp32") -> Path:
    """Fold the LoRA into the base weights and save a plain model + processor (``drivemrp vlm merge``)."""
    model, _ = load_model(model_path, dtype=dtype)
    merged = attach_adapter(model, adapter).merge_and_unload()
    out_dir = Path(out_dir)
    merged.save_pretrained(out_dir)
    load_processor(trained_processor_folder(model_path, adapter)).save_pretrained(out_dir)
    return out_dir


if __name__ == "__main__":   # accelerate launch -m drivemrp.vlm.predict ARGS (the arguments of drivemrp predict)
    from drivemrp.cli import main

    sys.exit(main(["predict", *sys.argv[1:]]))
