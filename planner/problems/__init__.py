"""One package per mission type (its kernel, problem and agents, output)."""
