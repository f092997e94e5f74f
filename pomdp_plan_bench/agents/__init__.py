"""Reference agents: random, oracle, context-oracle and memoryless."""
