import json
import os
import shutil
import subprocess
import sys

import pytest

from drivemrp.errors import ConfigError, DriveMRPError
from tests.conftest import REPO_ROOT
from tests.vlm.conftest import tiny_train_config


def _losses(summary):
    return [h["loss"] for h in summary["log_history"] if "loss" in h]


def test_tiny_qwen_loss_falls_and_adapter_predictions_match_the_merged_model(tiny_models, dataset_dir, tmp_path):
    from drivemrp.vlm.predict import merge_adapter, predict_split
    from drivemrp.vlm.train import train

    summary = train(tiny_train_config(tiny_models["qwen2_5_vl"], dataset_dir, tmp_path / "run"), use_cpu=True)
    losses = _losses(summary)
    assert losses[-1] < losses[0] - 0.5, losses                      # a clear drop at a high learning rate
    assert any("eval_loss" in h for h in summary["log_history"])
    adapter = tmp_path / "run" / "adapter"
    assert (adapter / "adapter_model.safetensors").is_file() and (tmp_path / "run" / "checkpoint-20").is_dir()

    out = tmp_path / "preds.jsonl"
    first = predict_split(str(tiny_models["qwen2_5_vl"]), str(dataset_dir), "test", out, adapter=str(adapter),
                          batch_size=3, max_new_tokens=24, progress=False)
    records = [json.loads(line) for line in out.read_text().splitlines()]
    split_ids = [json.loads(line)["id"] for line in (dataset_dir / "test.jsonl").read_text().splitlines()]
    assert sorted(r["id"] for r in records) == sorted(split_ids) and first["predicted"] == len(split_ids)
    assert all(r["adapter"] == str(adapter) and r["text"] for r in records)
    again = predict_split(str(tiny_models["qwen2_5_vl"]), str(dataset_dir), "test", out, adapter=str(adapter),
                          batch_size=3, max_new_tokens=24, progress=False)
    assert again["predicted"] == 0 and len(out.read_text().splitlines()) == len(split_ids)   # resumed, no repeats

    merged = merge_adapter(str(tiny_models["qwen2_5_vl"]), str(adapter), tmp_path / "merged")
    merged_out = tmp_path / "merged.jsonl"
    predict_split(str(merged), str(dataset_dir), "test", merged_out, batch_size=3, max_new_tokens=24, progress=False)
    by_id = {r["id"]: r["text"] for r in records}
    merged_records = [json.loads(line) for line in merged_out.read_text().splitlines()]
    assert all(by_id[r["id"]] == r["text"] for r in merged_records)


def test_resume_continues_from_the_last_checkpoint(tiny_models, dataset_dir, tmp_path):
    from drivemrp.vlm.train import train

    config = tiny_train_config(tiny_models["qwen2_5_vl"], dataset_dir, tmp_path / "run", "optim.max_steps=10",
                               "eval_split=")
    train(config, use_cpu=True)
    longer = tiny_train_config(tiny_models["qwen2_5_vl"], dataset_dir, tmp_path / "run", "optim.max_steps=14",
                               "eval_split=")
    summary = train(longer, use_cpu=True)
    assert summary["resumed_from"].endswith("checkpoint-10") and summary["global_step"] == 14


@pytest.mark.parametrize("arch", ["qwen2_5_vl", "llava"])
def test_loss_is_on_the_answer_only(arch, tiny_models, dataset_dir, tmp_path):
    from drivemrp.vlm.train import build_trainer

    trainer = build_trainer(tiny_train_config(tiny_models[arch], dataset_dir, tmp_path / "run"), use_cpu=True)
    batch = next(iter(trainer.get_train_dataloader()))
    tokenizer = trainer.processing_class.tokenizer
    image_token = trainer.model.config.image_token_id
    for ids, labels in zip(batch["input_ids"], batch["labels"], strict=True):
        supervised = labels != -100
        assert supervised.any()
        assert not (supervised & (ids == image_token)).any()            # no image placeholder is trained on
        text = tokenizer.decode(ids[supervised])
        assert text.startswith("#Scene description:") and "#Trajectory risk:" in text
        assert "Describe the scene" not in text                         # the prompt carries no label
        assert text.rstrip().endswith("<|im_end|>")


def test_llava_trains_and_predicts(tiny_models, dataset_dir, tmp_path):
    from drivemrp.vlm.predict import predict_split
    from drivemrp.vlm.train import train

    summary = train(tiny_train_config(tiny_models["llava"], dataset_dir, tmp_path / "run", "optim.max_steps=12",
                                      "eval_split="), use_cpu=True)
    losses = _losses(summary)
    assert losses[-1] < losses[0]
    result = predict_split(str(tiny_models["llava"]), str(dataset_dir), "val", tmp_path / "p.jsonl",
                           adapter=str(tmp_path / "run" / "adapter"), batch_size=4, max_new_tokens=12,
                           progress=False)
    assert result["predicted"] == result["total"] > 0


@pytest.mark.slow   # multi-process; in the slow job (scripts/test.sh --slow) to keep the suite near 10 min
def test_two_cpu_processes_keep_identical_lora_weights(tiny_models, dataset_dir, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT), "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port", "29517",
               str(REPO_ROOT / "tests" / "vlm" / "ddp_check.py"), str(tiny_models["qwen2_5_vl"]), str(dataset_dir),
               str(tmp_path)]
    result = subprocess.run(command, cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    ranks = [json.loads((tmp_path / f"rank-{r}.json").read_text()) for r in (0, 1)]
    assert all(r["world_size"] == 2 for r in ranks)
    assert ranks[0]["first_batch"] != ranks[1]["first_batch"]          # different data on each rank
    assert ranks[0]["before"] == ranks[1]["before"]
    assert ranks[0]["after"] == ranks[1]["after"] != ranks[0]["before"]   # synchronised updates


def test_the_torch_side_never_imports_jax():
    code = ("import sys; import drivemrp.vlm.train, drivemrp.vlm.predict, drivemrp.vlm.tiny_models; "
            "import drivemrp.vlm.inputs; bad = [m for m in sys.modules if m == 'jax' or m.startswith('jax.')]; "
            "assert not bad, bad")
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_bad_inputs_are_clear(tiny_models, dataset_dir, tmp_path):
    from drivemrp.vlm.inputs import InputConfig, read_split_rows
    from drivemrp.vlm.predict import attach_adapter
    from drivemrp.vlm.processors import load_model, load_processor, resolve_precision
    from drivemrp.vlm.train import train

    with pytest.raises(DriveMRPError, match="dataset folder not found"):
        read_split_rows(tmp_path / "nothing", "train", InputConfig())
    broken = tmp_path / "broken"
    shutil.copytree(dataset_dir, broken)
    first = json.loads((broken / "train.jsonl").read_text().splitlines()[0])
    (broken / first["images"][0]).unlink()
    with pytest.raises(DriveMRPError, match=r"train.jsonl:1: image .*bev.png not found"):
        read_split_rows(broken, "train", InputConfig())
    no_processor = tmp_path / "no-processor"
    no_processor.mkdir()
    for name in ("config.json", "model.safetensors", "generation_config.json"):
        shutil.copy(tiny_models["qwen2_5_vl"] / name, no_processor / name)
    with pytest.raises(DriveMRPError, match="processor"):
        load_processor(str(no_processor))
    no_template = tmp_path / "no-template"
    shutil.copytree(tiny_models["llava"], no_template)
    (no_template / "chat_template.jinja").unlink()
    config = json.loads((no_template / "tokenizer_config.json").read_text())
    config.pop("chat_template", None)
    (no_template / "tokenizer_config.json").write_text(json.dumps(config))
    with pytest.raises(DriveMRPError, match="chat template"):
        load_processor(str(no_template))
    with pytest.raises(DriveMRPError, match="model folder not found"):
        load_model(str(tmp_path / "missing-model"))
    unknown = tmp_path / "unknown"
    unknown.mkdir()
    (unknown / "config.json").write_text(json.dumps({"model_type": "no_such_architecture"}))
    with pytest.raises(DriveMRPError, match="no_such_architecture"):
        load_model(str(unknown))
    run = tmp_path / "run"
    train(tiny_train_config(tiny_models["qwen2_5_vl"], dataset_dir, run, "optim.max_steps=2", "eval_split="),
          use_cpu=True)
    llava, _ = load_model(str(tiny_models["llava"]))
    with pytest.raises(DriveMRPError, match="trained for"):
        attach_adapter(llava, str(run / "adapter"))
    _, attention, notes = resolve_precision("bf16", "flash_attention_2")
    assert attention == "sdpa" and len(notes) == 2                   # both fallbacks said, not silent
    with pytest.raises(ConfigError, match="no trajectory at all"):
        tiny_train_config(tiny_models["qwen2_5_vl"], dataset_dir, run, "inputs.bev=false", "inputs.front_view=false")


def test_input_switches(dataset_dir):
    from drivemrp.vlm.inputs import InputConfig, read_split_rows

    both = read_split_rows(dataset_dir, "train", InputConfig())[0]
    assert [c["type"] for c in both["messages"][0]["content"]] == ["image", "image", "text"]
    bev_only = read_split_rows(dataset_dir, "train", InputConfig(front_view=False))[0]
    assert len(bev_only["images"]) == 1 and bev_only["images"][0].endswith("bev.png")
    numbers = read_split_rows(dataset_dir, "train", InputConfig(trajectory="waypoints"), with_answer=False)[0]
    assert all(p.endswith("_plain.png") for p in numbers["images"]) and len(numbers["messages"]) == 1
    prompt = numbers["messages"][0]["content"][-1]["text"]
    assert "(0.5, " in prompt and "(3.0, " in prompt and "drawn" not in prompt


def _vision_state(model):
    """The vision tower's and projector's weights by name (a copy), from a plain or PEFT-wrapped model."""
    from drivemrp.vlm.training_modes import vision_module_names

    base = model.get_base_model() if hasattr(model, "get_base_model") else model
    names = vision_module_names(base)
    assert names, type(base).__name__
    return {f"{prefix}.{key}": value.detach().clone() for prefix in names
            for key, value in base.get_submodule(prefix).state_dict().items()}


@pytest.mark.parametrize("arch, mode", [("qwen2_5_vl", "lora"), ("qwen2_5_vl", "lora_vision"),
                                        ("llava", "lora_vision"), ("qwen2_5_vl", "full")])
def test_the_vision_tower_learns_only_in_the_modes_that_train_it(arch, mode, tiny_models, dataset_dir, tmp_path):
    """The weights predict will use, read back from what training saved: under plain LoRA the vision tower and
    projector are the base model's, bit for bit; under lora_vision and full they moved."""
    import torch
    from transformers import AutoModelForImageTextToText

    from drivemrp.vlm.predict import attach_adapter
    from drivemrp.vlm.processors import load_model
    from drivemrp.vlm.train import train
    from drivemrp.vlm.training_modes import vision_module_names

    base, _ = load_model(str(tiny_models[arch]))
    before = _vision_state(base)
    summary = train(tiny_train_config(tiny_models[arch], dataset_dir, tmp_path / "run", f"mode={mode}",
                                      "optim.max_steps=4", "eval_split=", "optim.learning_rate=0.001"), use_cpu=True)
    if mode == "full":
        assert summary["adapter"] is None and (tmp_path / "run" / "model" / "config.json").is_file()
        trained = AutoModelForImageTextToText.from_pretrained(summary["predict_model"])
    else:
        fresh, _ = load_model(str(tiny_models[arch]))
        trained = attach_adapter(fresh, summary["adapter"]).merge_and_unload()
    after = _vision_state(trained)
    assert set(after) == set(before)
    assert summary["speed"]["tokens_per_s_per_process"] > 0
    changed = [name for name in before if not torch.equal(before[name], after[name])]
    if mode == "lora":
        assert changed == []
        assert summary["parameters"]["trainable"] < 0.2 * summary["parameters"]["total"]
    else:
        # Every weight matrix of the tower and projector moved (norms' and biases' may stay at zero grads).
        matrices = [name for name, value in before.items() if value.ndim >= 2]
        assert matrices and all(name in changed for name in matrices), sorted(set(matrices) - set(changed))
    assert vision_module_names(trained)


def test_the_adapters_processor_keeps_the_training_resolution(tiny_models, dataset_dir, tmp_path):
    """image_max_pixels is saved with the adapter (and a model merged from it) and predict resizes as training
    did: a BEV of 256 x 448 px becomes 144 tokens with the tiny default and fewer under a 35,840 px cap; CLIP's
    fixed size refuses a cap."""
    from drivemrp.vlm.processors import load_processor, tokens_per_image
    from drivemrp.vlm.train import train

    model = tiny_models["qwen2_5_vl"]
    assert tokens_per_image(load_processor(str(model)), 256, 448) == 144
    summary = train(tiny_train_config(model, dataset_dir, tmp_path / "run", "image_max_pixels=35840",
                                      "optim.max_steps=1", "eval_split="), use_cpu=True)
    assert summary["tokens_per_image"]["bev.png"] == tokens_per_image(load_processor(summary["adapter"]), 256, 448)
    assert summary["tokens_per_image"]["bev.png"] < 144
    # vlm merge keeps it too: the merged model reads the pictures at the size it was trained at.
    from drivemrp.vlm.predict import merge_adapter

    merged = merge_adapter(str(model), summary["adapter"], tmp_path / "merged")
    assert tokens_per_image(load_processor(str(merged)), 256, 448) == summary["tokens_per_image"]["bev.png"]
    from drivemrp.errors import DriveMRPError as Error

    with pytest.raises(Error, match="fixed size"):
        train(tiny_train_config(tiny_models["llava"], dataset_dir, tmp_path / "llava", "image_max_pixels=35840",
                                "optim.max_steps=1", "eval_split="), use_cpu=True)


def test_an_answer_without_a_label_is_completed_with_the_models_most_likely_label(tiny_models, dataset_dir):
    """The completion picks the label whose sentence the model scores highest, and that is what the parser then
    reads; the scores are the model's own: recomputed here one candidate at a time, without padding."""
    import torch
    from PIL import Image

    from drivemrp.label_parser import parse_risk_label
    from drivemrp.risk_labels import LABELS_IN_ORDER
    from drivemrp.vlm.inputs import InputConfig, read_split_rows
    from drivemrp.vlm.label_completion import (complete_unparsed, completion_stem, label_log_likelihoods,
                                               label_sentence)
    from drivemrp.vlm.processors import load_model, load_processor

    model, _ = load_model(str(tiny_models["qwen2_5_vl"]))
    model.eval()
    processor = load_processor(str(tiny_models["qwen2_5_vl"]))
    row = read_split_rows(dataset_dir, "test", InputConfig(), with_answer=False)[0]
    answer = "#Scene description: a road.\n#Trajectory analysis: it moves."
    scores = label_log_likelihoods(model, processor, row, answer)
    prompt = processor.apply_chat_template(row["messages"], tokenize=False, add_generation_prompt=True)
    images = [Image.open(p).convert("RGB") for p in row["images"]]
    stem_ids = processor(text=[prompt + completion_stem(answer) + "The risk is"], images=[images],
                         return_tensors="pt")["input_ids"][0].tolist()
    for label in LABELS_IN_ORDER:
        batch = processor(text=[prompt + completion_stem(answer) + label_sentence(label)], images=[images],
                          return_tensors="pt")
        ids = batch["input_ids"][0]
        with torch.inference_mode():
            log_probs = torch.log_softmax(model(**batch).logits[0].float(), -1)
        shared = next(k for k in range(len(ids)) if k >= len(stem_ids) or ids[k] != stem_ids[k])
        # Tokens after "The risk is" (shared by every candidate) only.
        expected = sum(float(log_probs[k - 1, ids[k]]) for k in range(shared, len(ids)))
        assert scores[label] == pytest.approx(expected, abs=1e-3), label
    (text, source), (kept, kept_source) = complete_unparsed(model, processor, [row, row],
                                                            [answer, "#Trajectory risk: it is safe."])
    best = max(LABELS_IN_ORDER, key=scores.get)
    assert source == "likelihood" and parse_risk_label(text) == best and text.startswith(answer)
    assert text.endswith("#Trajectory risk: " + label_sentence(best))
    assert (kept, kept_source) == ("#Trajectory risk: it is safe.", "generated")


def test_real_dimension_models_are_refused_for_what_has_none(tmp_path):
    from drivemrp.vlm.tiny_models import build_tiny_model

    with pytest.raises(DriveMRPError, match="only qwen2_5_vl has other dimensions"):
        build_tiny_model("llava", tmp_path / "m", dims="qwen2_5_vl_7b")
    with pytest.raises(DriveMRPError, match="expected one of tiny, tiny_wide, qwen2_5_vl_7b"):
        build_tiny_model("qwen2_5_vl", tmp_path / "m", dims="70b")
    assert not (tmp_path / "m").exists()


def test_the_wide_tiny_qwen_has_its_stated_widths_and_trains(dataset_dir, tmp_path):
    import torch
    from transformers import AutoConfig

    from drivemrp.vlm.tiny_models import TOY_WIDTHS, build_tiny_model
    from drivemrp.vlm.train import build_trainer

    path = build_tiny_model("qwen2_5_vl", tmp_path / "wide", data_dir=dataset_dir, seed=0, dims="tiny_wide")
    config = AutoConfig.from_pretrained(path)
    text, vision = config.text_config, config.vision_config
    assert (text.hidden_size, text.intermediate_size, vision.hidden_size, vision.intermediate_size) == \
        TOY_WIDTHS["tiny_wide"] == (128, 256, 64, 128)
    assert vision.out_hidden_size == text.hidden_size
    assert sum(text.rope_parameters["mrope_section"]) == text.hidden_size // text.num_attention_heads // 2
    trainer = build_trainer(tiny_train_config(path, dataset_dir, tmp_path / "run"), use_cpu=True)
    batch = next(iter(trainer.get_train_dataloader()))
    loss = trainer.model(**batch).loss
    assert torch.isfinite(loss) and loss.item() > 0
