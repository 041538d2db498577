"""Running jobs in parallel: the `Executor` interface, local worker processes, Ray actors, the retry policy,
torch DDP, device choice and memory checks."""
