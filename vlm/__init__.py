"""The VLM stage (torch, never JAX): dataset inputs, SFT training, batched prediction (to come)."""
