"""Networks: ``mlp`` (vector observations), ``seed_ddpg`` (seed 003 listings 1-2), ``atari`` (conv torsos)."""
