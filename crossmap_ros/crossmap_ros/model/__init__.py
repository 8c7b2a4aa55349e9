"""Models (torch): the CrossMap Transformer (cmt), CrossMap Speaker (speaker), the Seq2Seq baseline
(seq2seq), their configs (config), MiniLM tokenizer/embeddings (language), safetensors checkpoints
(checkpoint) and the robot-side NavigationPolicy (inference)."""
