"""An answer that names no risk gets the label sentence the model itself finds most likely.

Greedy generation can end without a label the parser reads (cut by ``max_new_tokens``, or a half-trained
model rambling). Then the answer is completed with the caption's fixed sentence, ``The risk is <label>.``
(after a ``#Trajectory risk:`` header if the answer has none), for the label whose sentence has the highest
log-likelihood under the model, given the prompt, the images and the answer so far: the five candidate
continuations are scored in one batch. The model still chooses; the sentence only puts its choice in the form
the metric reads. Each record says which answers were completed (``label_source``).
"""

from __future__ import annotations

from drivemrp.label_parser import parse_risk_label
from drivemrp.caption_format import SECTIONS
from drivemrp.risk_labels import LABEL_WORDS, LABELS_IN_ORDER

RISK_HEADER = SECTIONS[-1]   # the captions' own "#Trajectory risk:" header


def label_sentence(label: str) -> str:
    """The caption's closing sentence for ``label`` (the form the parser reads)."""
    return f"The risk is {LABEL_WORDS[label]}."


def completion_stem(answer: str) -> str:
    """The answer as the label sentence continues it: in its risk section, or after a new one."""
    answer = answer.rstrip()
    if RISK_HEADER.lower() in answer.lower():
        return answer + " "
    return (answer + "\n" if answer else "") + RISK_HEADER + " "


def _common_prefix_length(sequences: list[list[int]]) -> int:
    first = sequences[0]
    length = 0
    while all(len(s) > length and s[length] == first[length] for s in sequences):
        length += 1
    return length


def label_log_likelihoods(model, processor, row: dict, answer: str) -> dict[str, float]:
    """Sum of the log-probabilities of each label sentence's tokens after ``answer`` (the tokens the five
    candidates share are left out, so token merges at the boundary cannot favour one)."""
    import torch
    from PIL import Image

    prompt = processor.apply_chat_template(row["messages"], tokenize=False, add_generation_prompt=True)
    stem = prompt + completion_stem(answer)
    texts = [stem + label_sentence(label) for label in LABELS_IN_ORDER]
    images = [Image.open(p).convert("RGB") for p in row["images"]]
    kwargs = {"images": [images] * len(texts)} if images else {}
    tokenizer = processor.tokenizer
    side, tokenizer.padding_side = tokenizer.padding_side, "right"
    try:
        batch = processor(text=texts, padding=True, return_tensors="pt", **kwargs).to(model.device)
    finally:
        tokenizer.padding_side = side
    mask = batch["attention_mask"]
    ids = [batch["input_ids"][k][mask[k].bool()].tolist() for k in range(len(texts))]
    start = _common_prefix_length(ids)
    with torch.inference_mode():
        logits = model(**batch).logits.float()
    log_probs = torch.log_softmax(logits[:, :-1], dim=-1)            # position t predicts token t + 1
    scores = {}
    for k, label in enumerate(LABELS_IN_ORDER):
        targets = torch.tensor(ids[k][start:], device=log_probs.device)
        positions = torch.arange(start - 1, len(ids[k]) - 1, device=log_probs.device)
        scores[label] = float(log_probs[k, positions, targets].sum())
    return scores


def complete_unparsed(model, processor, rows: list[dict], answers: list[str]) -> list[tuple[str, str]]:
    """``(text, label_source)`` per answer: ``generated`` where the parser reads a label, else the answer
    completed with the most likely label sentence (``likelihood``)."""
    out = []
    for row, answer in zip(rows, answers, strict=True):
        if parse_risk_label(answer) is not None:
            out.append((answer, "generated"))
            continue
        scores = label_log_likelihoods(model, processor, row, answer)
        best = max(LABELS_IN_ORDER, key=lambda label: scores[label])
        out.append((completion_stem(answer) + label_sentence(best), "likelihood"))
    return out
