"""The students' networks: the paper's (`models.VisuomotorPolicy`) and the policy classes beyond it (`diffusion`,
`chunking`). Each shares its observation encoder (`models.FrameStudent`) and plugs into the one training loop through its `training_loss` and into
acting through `actions`, which may return a chunk of future actions."""
