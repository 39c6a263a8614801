"""Model folders we write load in stock transformers, in an interpreter that never imports drivemrp: they name
only classes transformers has (Qwen2_5_VLProcessor, with a video processor entry), as a real Qwen2.5-VL
checkpoint does. Where torchvision is installed (a user's GPU machine, LLaMA-Factory's environment) stock
``AutoProcessor`` then builds the whole processor; here, without it, our loader reads the same files with the
image-only class."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.conftest import REPO_ROOT

_CLEAN = r"""
import importlib.util, json, sys
folder = sys.argv[1]
from transformers import AutoConfig, AutoImageProcessor, AutoModelForImageTextToText, AutoTokenizer
model = AutoModelForImageTextToText.from_pretrained(folder)
tokenizer = AutoTokenizer.from_pretrained(folder)
image_processor = AutoImageProcessor.from_pretrained(folder)
out = {"model": type(model).__name__, "config": AutoConfig.from_pretrained(folder).model_type,
       "image_processor": type(image_processor).__name__, "size": dict(image_processor.size),
       "image_pad": tokenizer.convert_tokens_to_ids("<|image_pad|>"),
       "drivemrp_imported": any(name.startswith("drivemrp") for name in sys.modules)}
if importlib.util.find_spec("torchvision") is not None:
    from transformers import AutoProcessor
    out["processor"] = type(AutoProcessor.from_pretrained(folder)).__name__
print(json.dumps(out))
"""


def _named_classes(folder):
    names = set()
    for path in folder.glob("*.json"):
        if path.name == "tokenizer.json":
            continue
        text = path.read_text()
        names.update(part.split('"')[0] for part in text.split('"processor_class": "')[1:])
    return names


def test_a_tiny_qwen_folder_loads_in_stock_transformers_without_drivemrp(tiny_models):
    folder = tiny_models["qwen2_5_vl"]
    assert _named_classes(folder) == {"Qwen2_5_VLProcessor"}
    assert "ImageOnly" not in "".join(p.read_text() for p in folder.glob("*.json") if p.name != "tokenizer.json")
    config = json.loads((folder / "processor_config.json").read_text())
    video, image = config["video_processor"], config["image_processor"]
    assert video["video_processor_type"] == "Qwen2VLVideoProcessor"
    assert (video["patch_size"], video["merge_size"], video["temporal_patch_size"]) == (
        image["patch_size"], image["merge_size"], image["temporal_patch_size"])
    # -I: isolated (no user site, no current folder on the path); run outside the repository.
    done = subprocess.run([sys.executable, "-I", "-c", _CLEAN, str(folder)], capture_output=True, text=True,
                          cwd=str(folder), timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    loaded = json.loads(done.stdout.strip().splitlines()[-1])
    assert loaded["model"] == "Qwen2_5_VLForConditionalGeneration" and loaded["config"] == "qwen2_5_vl"
    assert loaded["image_processor"].startswith("Qwen2VLImageProcessor")
    assert loaded["size"] == image["size"] and loaded["image_pad"] >= 0 and not loaded["drivemrp_imported"]
    if "processor" in loaded:
        assert loaded["processor"] == "Qwen2_5_VLProcessor"


def test_our_loader_reads_the_stock_files_and_saves_them_stock_again(tiny_models, tmp_path):
    from drivemrp.vlm.processors import load_processor

    processor = load_processor(str(tiny_models["qwen2_5_vl"]))
    assert hasattr(processor, "image_processor") and processor.chat_template
    processor.save_pretrained(tmp_path)                   # what train saves beside an adapter
    assert _named_classes(tmp_path) == {"Qwen2_5_VLProcessor"}
    again = load_processor(str(tmp_path))
    assert dict(again.image_processor.size) == dict(processor.image_processor.size)


def test_the_readmes_plain_trl_recipe_trains_on_our_data_without_drivemrp(tiny_models, dataset_dir, tmp_path):
    """scripts/recipes/train_with_trl.py (datasets + transformers + TRL + PEFT only) on the tiny LLaVA, whose
    stock processor needs no torchvision: two CPU steps, the adapter saved, drivemrp never imported."""
    script = REPO_ROOT / "scripts" / "recipes" / "train_with_trl.py"
    assert "drivemrp" not in "".join(line for line in script.read_text().splitlines(True)
                                     if line.lstrip().startswith(("import", "from")))
    out = tmp_path / "trl"
    done = subprocess.run([sys.executable, "-P", str(script), "--data", str(dataset_dir), "--model",
                           str(tiny_models["llava"]), "--out", str(out), "--max-steps", "2", "--cpu",
                           "--learning-rate", "1e-3"], capture_output=True, text=True, cwd=str(tmp_path), timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert (out / "adapter_model.safetensors").is_file() and (out / "adapter_config.json").is_file()
    assert "'loss'" in done.stdout + done.stderr or '"loss"' in done.stdout + done.stderr


def test_a_tiny_qwen_builds_without_token_id_warnings(dataset_dir, tmp_path, capfd):
    # Qwen's default bos / eos ids (151643 / 151645) lie outside the tiny vocabulary: transformers warned about
    # them on every 'vlm tiny', the first thing the quickstart prints.
    from drivemrp.vlm.tiny_models import build_tiny_model

    folder = build_tiny_model("qwen2_5_vl", tmp_path / "qwen", data_dir=dataset_dir, seed=0)
    captured = capfd.readouterr()
    assert "within the vocabulary" not in captured.err + captured.out
    config = json.loads((folder / "config.json").read_text())
    assert config["text_config"]["eos_token_id"] < config["text_config"]["vocab_size"]
