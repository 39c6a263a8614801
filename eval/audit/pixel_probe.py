"""The pixel probe: can a small CNN, trained from scratch for a fixed CPU budget, read the risk off the pictures?

A fixed architecture (a strided stem, then conv-BN-ReLU-pool blocks of 24-48-96-128 channels, global average
pooling, a linear head; light enough for a dozen epochs of 5,000 samples in 5 CPU minutes) over the BEV, the
front view, or both stacked as channels, each resized to ``size_px`` square. Trained with AdamW on the
train split in a fixed wall-clock budget (epochs of shuffled mini-batches until it runs out, the learning
rate falling linearly to zero as the clock runs), scored on val + test: accuracy, macro F1, per-label
recall, the confusion matrix (scikit-learn), and each test sample's predicted label index (``predicted``). It
is a probe of the data, not a model to ship: if it cannot learn a label in minutes, a VLM probably cannot see
it.
"""

from __future__ import annotations

import time

import numpy as np

from drivemrp.risk_labels import LABELS_IN_ORDER
from drivemrp.budget_schedule import budget_lr_factor

VIEWS = ("bev", "front", "both")


def load_pictures(paths_per_view: list[list], size_px: int) -> np.ndarray:
    """(N, 3 x views, S, S) uint8 from image files; a missing front view is black."""
    from PIL import Image

    out = np.zeros((len(paths_per_view), 3 * len(paths_per_view[0]), size_px, size_px), np.uint8)
    for i, paths in enumerate(paths_per_view):
        for v, path in enumerate(paths):
            if path is None or not path.is_file():
                continue
            with Image.open(path) as image:
                resized = image.convert("RGB").resize((size_px, size_px), Image.Resampling.BILINEAR)
            out[i, 3 * v:3 * v + 3] = np.asarray(resized).transpose(2, 0, 1)
    return out


def _network(in_channels: int, classes: int):
    import torch.nn as nn

    layers = [nn.Conv2d(in_channels, 24, 5, stride=2, padding=2, bias=False), nn.BatchNorm2d(24), nn.ReLU(inplace=True)]
    width = 24
    for out in (48, 96, 128):
        layers += [nn.Conv2d(width, out, 3, padding=1, bias=False), nn.BatchNorm2d(out), nn.ReLU(inplace=True),
                   nn.MaxPool2d(2)]
        width = out
    return nn.Sequential(*layers, nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Dropout(0.2), nn.Linear(width, classes))


def run_pixel_probe(train_x: np.ndarray, train_y: np.ndarray, test_x: np.ndarray, test_y: np.ndarray, *,
                    minutes: float | None = None, steps: int | None = None, seed: int = 0, batch_size: int = 32,
                    learning_rate: float = 2e-3) -> dict:
    """Train for ``minutes`` of wall clock (what a CPU budget buys) or for ``steps`` optimiser steps (the same
    result on any machine, however busy), then score; labels are indices into ``LABELS_IN_ORDER``."""
    if (minutes is None) == (steps is None):
        raise ValueError("run_pixel_probe: give one budget, minutes or steps")
    import torch
    from sklearn.metrics import accuracy_score, confusion_matrix, f1_score, recall_score

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = _network(train_x.shape[1], len(LABELS_IN_ORDER))
    optimiser = torch.optim.AdamW(model.parameters(), lr=learning_rate, weight_decay=1e-4)
    loss_fn = torch.nn.CrossEntropyLoss()

    def batch(x: np.ndarray) -> "torch.Tensor":
        return torch.from_numpy(x.astype(np.float32) / 127.5 - 1.0)

    start = time.perf_counter()
    budget_s = 60.0 * minutes if minutes is not None else 0.0

    def used_share(done: int) -> float:   # of the budget, by the clock or by the step count
        return done / steps if steps is not None else (time.perf_counter() - start) / budget_s

    epochs, done = 0, 0
    model.train()
    while used_share(done) < 1.0 or done == 0:
        order = rng.permutation(len(train_x))
        for first in range(0, len(order), batch_size):
            chosen = order[first:first + batch_size]
            if len(chosen) < 2:
                continue
            # The learning rate falls linearly to zero over the wall-clock budget (a budget-aware schedule):
            # at a constant rate the weights the clock happens to stop on were a noisy draw, and the same
            # data scored 0.44 or 0.64 from one run to the next.
            rate = learning_rate * budget_lr_factor(used_share(done), 1.0)
            for group in optimiser.param_groups:
                group["lr"] = rate
            optimiser.zero_grad()
            loss = loss_fn(model(batch(train_x[chosen])), torch.from_numpy(train_y[chosen]).long())
            loss.backward()
            optimiser.step()
            done += 1
            if used_share(done) >= 1.0:
                break
        epochs += 1
    model.eval()
    predicted = []
    with torch.inference_mode():
        for first in range(0, len(test_x), 128):
            predicted.append(model(batch(test_x[first:first + 128])).argmax(-1).numpy())
    predicted = np.concatenate(predicted) if predicted else np.zeros(0, int)
    labels = list(range(len(LABELS_IN_ORDER)))
    recall = recall_score(test_y, predicted, labels=labels, average=None, zero_division=0)
    return {"accuracy": float(accuracy_score(test_y, predicted)),
            "macro_f1": float(f1_score(test_y, predicted, labels=labels, average="macro", zero_division=0)),
            "recall": {LABELS_IN_ORDER[k]: float(r) for k, r in enumerate(recall)},
            "confusion": confusion_matrix(test_y, predicted, labels=labels).tolist(),
            "predicted": predicted.tolist(), "epochs": epochs, "steps": done,
            "train_minutes": round((time.perf_counter() - start) / 60, 3) if minutes is None else minutes,
            "samples_train": int(len(train_x)), "samples_test": int(len(test_x))}
