"""The SFT trainer of ``train`` when a label loss is on (``vision_label_loss_weight``,
``decoder_label_loss_weight``): each loss's head, its optimizer group, its DDP gradient average and its file in
every checkpoint. Imported only by ``train``, when one of the weights is above 0.
"""

from __future__ import annotations

from pathlib import Path

import torch
from trl import SFTTrainer

from drivemrp.vlm import decoder_label_loss as decoder_loss
from drivemrp.vlm.vision_label_loss import (HEAD_FILE, IGNORE_INDEX, InputsEmbedsCatcher, answer_label_indices,
                                            feature_width, image_slots, language_model_of, make_head,
                                            pooled_image_features)


class LabelLossSFTTrainer(SFTTrainer):
    """``SFTTrainer`` with the auxiliary label losses: on the pooled image features
    (:mod:`drivemrp.vlm.vision_label_loss`) and on the decoder's states at the answer positions
    (:mod:`drivemrp.vlm.decoder_label_loss`), each with its own head and weight (:meth:`setup_label_losses`)."""

    def setup_label_losses(self, *, vision_weight: float, decoder_weight: float, image_token_id: int,
                           seed: int) -> None:
        self.vision_label_weight = float(vision_weight)
        self.decoder_label_weight = float(decoder_weight)
        self.vision_label_image_token_id = int(image_token_id)
        decoder = language_model_of(self.model)
        width = feature_width(self.model)
        # name -> (head, checkpoint file); a head exists only where its weight is on.
        self.label_heads = {}
        self.vision_label_catcher = self.decoder_label_catcher = None
        if self.vision_label_weight > 0:
            self.label_heads["vision_label_loss"] = (make_head(width, seed=seed).to(self.model.device), HEAD_FILE)
            self.vision_label_catcher = InputsEmbedsCatcher(decoder)
        if self.decoder_label_weight > 0:
            head = make_head(width, seed=seed + 1, max_images=1).to(self.model.device)
            self.label_heads["decoder_label_loss"] = (head, decoder_loss.HEAD_FILE)
            self.decoder_label_catcher = decoder_loss.LastHiddenStateCatcher(decoder)

    @property
    def vision_label_head(self):
        return self.label_heads["vision_label_loss"][0]

    @property
    def decoder_label_head(self):
        return self.label_heads["decoder_label_loss"][0]

    def _label_head_parameters(self):
        return [parameter for head, _ in self.label_heads.values() for parameter in head.parameters()]

    def create_optimizer(self, model=None):
        optimizer = super().create_optimizer(model)
        # Added before the scheduler is made (create_optimizer_and_scheduler), so the schedule covers it too.
        optimizer.add_param_group({"params": self._label_head_parameters(), "weight_decay": 0.0,
                                   "lr": self.args.learning_rate})
        return optimizer

    def _label_terms(self, inputs):
        """{loss name: (weight, scalar)} for this forward pass's caught tensors."""
        embeds = self.vision_label_catcher.take() if self.vision_label_catcher else None
        hidden = self.decoder_label_catcher.take() if self.decoder_label_catcher else None
        if "labels" not in inputs:
            return {}
        targets = answer_label_indices(inputs["labels"], self.processing_class.tokenizer)
        if not bool((targets != IGNORE_INDEX).any()):
            return {}
        terms = {}
        if embeds is not None:
            slots = image_slots(inputs["input_ids"], self.vision_label_image_token_id)
            logits = self.vision_label_head(pooled_image_features(embeds.float(), slots))
            terms["vision_label_loss"] = (self.vision_label_weight, torch.nn.functional.cross_entropy(
                logits, targets, ignore_index=IGNORE_INDEX))
        if hidden is not None:
            positions = decoder_loss.answer_prediction_positions(inputs["labels"])
            terms["decoder_label_loss"] = (self.decoder_label_weight, decoder_loss.per_position_label_loss(
                hidden.float(), positions, targets, self.decoder_label_head))
        return terms

    def compute_loss(self, model, inputs, return_outputs=False, num_items_in_batch=None):
        result = super().compute_loss(model, inputs, return_outputs=return_outputs,
                                      num_items_in_batch=num_items_in_batch)
        if not model.training:   # eval runs without gradients: nothing was caught (TensorCatcher)
            return result
        extra = 0.0
        for name, (weight, term) in self._label_terms(inputs).items():
            self._metrics["train"][name].append(float(term.detach()))
            extra = extra + weight * term
        if isinstance(extra, float):
            return result
        # A per-micro-batch mean: where the trainer leaves gradient accumulation to the loss (it does when it
        # counts the batch's tokens), it is averaged over the accumulation steps, as TRL does its MoE aux loss.
        if num_items_in_batch is not None:
            extra = extra / max(1, getattr(self, "current_gradient_accumulation_steps", 1))
        if return_outputs:
            loss, outputs = result
            return loss + extra, outputs
        return result + extra

    def training_step(self, *args, **kwargs):
        loss = super().training_step(*args, **kwargs)
        # The heads are outside the DDP wrapper: average their gradients here (after every backward, which
        # stays right under gradient accumulation: the mean of the running sums is the running sum of the means).
        if self.args.world_size > 1 and torch.distributed.is_initialized():
            for parameter in self._label_head_parameters():
                if parameter.grad is not None:
                    torch.distributed.all_reduce(parameter.grad)   # SUM: gloo (CPU) has no AVG
                    parameter.grad /= self.args.world_size
        return loss

    def _save_checkpoint(self, model, trial):
        super()._save_checkpoint(model, trial)
        from safetensors.torch import save_file
        from transformers.trainer_utils import PREFIX_CHECKPOINT_DIR

        folder = Path(self._get_output_dir(trial=trial)) / f"{PREFIX_CHECKPOINT_DIR}-{self.state.global_step}"
        if self.is_world_process_zero() and folder.is_dir():
            for head, file_name in self.label_heads.values():
                save_file({k: v.detach().cpu().contiguous() for k, v in head.state_dict().items()},
                          str(folder / file_name))

    def _load_from_checkpoint(self, resume_from_checkpoint, model=None):
        super()._load_from_checkpoint(resume_from_checkpoint, model)
        from safetensors.torch import load_file

        for head, file_name in self.label_heads.values():
            path = Path(resume_from_checkpoint) / file_name
            if path.is_file():
                head.load_state_dict(load_file(str(path)))
