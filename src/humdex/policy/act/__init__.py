"""ACT (Action Chunking with Transformers): configuration, model, training, deployment."""
