"""``drivemrp bench train --full-size``: a random model at Qwen2.5-VL-7B-Instruct's published dimensions, in
bf16 with the paper's LoRA, on one GPU: training tokens/s and peak memory. (No weights are downloaded: the
config is written from the published sizes; the speed of a step does not depend on the weights' values.)

Inputs per sample: a 448 x 448 BEV and a 640 x 360 front view (256 + 230 visual tokens after the 2x2
merge at Qwen's 28-px grid) and about 400 text tokens, close to a DriveMRP sample.
"""

from __future__ import annotations

import time

from drivemrp.errors import DriveMRPError

QWEN2_5_VL_7B_TEXT = {"vocab_size": 152064, "hidden_size": 3584, "intermediate_size": 18944, "num_hidden_layers": 28,
                      "num_attention_heads": 28, "num_key_value_heads": 4, "max_position_embeddings": 128000,
                      "rms_norm_eps": 1e-6, "tie_word_embeddings": False,
                      "rope_parameters": {"rope_type": "default", "rope_theta": 1000000.0,
                                          "mrope_section": [16, 24, 24]}}
QWEN2_5_VL_7B_VISION = {"depth": 32, "hidden_size": 1280, "intermediate_size": 3420, "num_heads": 16,
                        "out_hidden_size": 3584, "fullatt_block_indexes": [7, 15, 23, 31], "window_size": 112,
                        "patch_size": 14, "spatial_merge_size": 2, "temporal_patch_size": 2}


def qwen2_5_vl_7b_config():
    from transformers import Qwen2_5_VLConfig

    return Qwen2_5_VLConfig(text_config=QWEN2_5_VL_7B_TEXT, vision_config=QWEN2_5_VL_7B_VISION,
                            image_token_id=151655, video_token_id=151656, vision_start_token_id=151652,
                            vision_end_token_id=151653)


def run_full_size_bench(*, batch_size: int = 1, steps: int = 5, lora_r: int = 64) -> dict:
    import torch
    from peft import LoraConfig, get_peft_model
    from transformers import Qwen2_5_VLForConditionalGeneration

    from drivemrp.vlm.train_config import LANGUAGE_MODEL_LINEARS

    if not torch.cuda.is_available():
        raise DriveMRPError("bench train --full-size needs a CUDA GPU (a 7B model in bf16 is ~16 GiB)")
    config = qwen2_5_vl_7b_config()
    config._attn_implementation = "sdpa"
    torch.manual_seed(0)
    with torch.device("cuda"):
        model = Qwen2_5_VLForConditionalGeneration(config).to(torch.bfloat16)
    model.gradient_checkpointing_enable()
    model.enable_input_require_grads()
    model = get_peft_model(model, LoraConfig(r=lora_r, lora_alpha=2 * lora_r, target_modules=LANGUAGE_MODEL_LINEARS,
                                             task_type="CAUSAL_LM"))
    optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-4)
    grids = torch.tensor([[1, 32, 32], [1, 26, 46]], device="cuda")          # 448x448 and 364x644 px, 14-px patches
    patches = int(grids.prod(-1).sum())
    visual_tokens = patches // 4
    text_tokens = 400
    ids = torch.randint(0, 150000, (batch_size, text_tokens + visual_tokens), device="cuda")
    ids[:, 10:10 + visual_tokens] = config.image_token_id
    pixel_values = torch.randn(batch_size * patches, 3 * 2 * 14 * 14, device="cuda", dtype=torch.bfloat16)
    batch = {"input_ids": ids, "attention_mask": torch.ones_like(ids), "labels": ids.clone(),
             "pixel_values": pixel_values, "image_grid_thw": grids.repeat(batch_size, 1)}
    torch.cuda.reset_peak_memory_stats()
    times = []
    for _ in range(steps + 1):
        torch.cuda.synchronize()
        start = time.perf_counter()
        loss = model(**batch).loss
        loss.backward()
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
        torch.cuda.synchronize()
        times.append(time.perf_counter() - start)
    step_s = sum(times[1:]) / steps
    tokens = batch_size * ids.shape[1]
    return {"model": "Qwen2.5-VL-7B dimensions, random weights, bf16, LoRA r=%d on the language model" % lora_r,
            "gpu": torch.cuda.get_device_name(0), "batch_size": batch_size, "tokens_per_sample": int(ids.shape[1]),
            "seconds_per_step": round(step_s, 3), "tokens_per_s": round(tokens / step_s, 1),
            "samples_per_s": round(batch_size / step_s, 2),
            "peak_memory_gib": round(torch.cuda.max_memory_allocated() / 2**30, 2),
            "parameters_billion": round(sum(p.numel() for p in model.parameters()) / 1e9, 2)}
