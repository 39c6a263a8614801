"""Optional caption rewrite through any OpenAI-compatible chat endpoint (``POST {url}/chat/completions``).

The template caption goes in with an instruction to reword it without
changing a fact, a number or the section headers; the answer is accepted only
if it still has the three sections and the same label in its risk section
(else the template is kept). Retries with backoff, a timeout per call, the
key from an environment variable only, and a cache (one JSON file per sample
id) so a rerun never asks twice. Any failure falls back to the template and is
counted, never fatal.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from drivemrp.atomic_io import atomic_write_text
from drivemrp.chat_endpoint import ChatEndpoint, EndpointError, backoff_s
from drivemrp.caption_format import SECTIONS
from drivemrp.risk_labels import LABEL_WORDS
from drivemrp.safe_paths import check_safe_name
from drivemrp.render.synth_config import CaptionLlmConfig

_INSTRUCTION = ("Rewrite the following driving-risk analysis in fluent, varied English. Keep the three section "
                "headers exactly ({headers}), keep every number, identifier and fact, and end the last section "
                "with the same risk. Answer with the rewritten text only.")


def keeps_sections_and_label(text: str, label: str) -> bool:
    """All three section headers in order, and the label's words in the risk section."""
    positions = [text.find(section) for section in SECTIONS]
    if min(positions) < 0 or positions != sorted(positions):
        return False
    return LABEL_WORDS[label] in text[positions[-1]:].lower()


class CaptionRewriter:
    def __init__(self, config: CaptionLlmConfig, cache_dir: str | Path):
        self.config = config
        self.cache_dir = Path(cache_dir)
        api_key = os.environ.get(config.api_key_env, "") if config.api_key_env else ""
        self.endpoint = ChatEndpoint(config.url, api_key=api_key, timeout_s=config.timeout_s)

    def _cache_path(self, sample_id: str) -> Path:
        return self.cache_dir / f"{check_safe_name(sample_id, what='sample id', where=str(self.cache_dir))}.json"

    def _cached(self, sample_id: str) -> str | None:
        path = self._cache_path(sample_id)
        try:
            return json.loads(path.read_text(encoding="utf-8"))["caption"]
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def _ask(self, caption: str) -> str:
        body = {"model": self.config.model, "temperature": self.config.temperature,
                "messages": [{"role": "system", "content": _INSTRUCTION.format(headers=", ".join(SECTIONS))},
                             {"role": "user", "content": caption}]}
        return self.endpoint.complete(body).strip() + "\n"

    def rewrite(self, sample_id: str, caption: str, label: str) -> tuple[str, str]:
        """``(text, source)``: source is 'llm', 'llm-cache' or 'template-fallback'."""
        cached = self._cached(sample_id)
        if cached is not None:
            return cached, "llm-cache"
        for attempt in range(self.config.retries + 1):
            try:
                text = self._ask(caption)
            except EndpointError:
                if attempt < self.config.retries:
                    time.sleep(backoff_s(attempt, base_s=0.2, cap_s=2.0))
                continue
            if keeps_sections_and_label(text, label):
                atomic_write_text(self._cache_path(sample_id), json.dumps({"id": sample_id, "caption": text}))
                return text, "llm"
        return caption, "template-fallback"
