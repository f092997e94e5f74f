"""MemoryMaze2D: procedural grid mazes seen through a 3x3 RGB window (POMDiffuser sec. 5.1, B.2).

Modules: `generator` (pure maze generation), `splits` (the fixed train / validation / test maps),
`core` (the numpy tables and episode start shared by both envs), `env` (`MemoryMaze2DEnv`),
`vector_env` (`MemoryMaze2DVectorEnv`, the native batched env), `render`.
"""
