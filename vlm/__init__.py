"""The VLM stage (torch, never JAX): dataset inputs, tiny offline models, SFT + LoRA training, batched prediction."""
